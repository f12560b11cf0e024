//! Keys that left their table when `[algorithm]` was split into `[algorithm]`, `[model]` and
//! `[replay]` (issue #18). An old recipe is refused with the key's new home rather than a bare
//! "unknown field", and an old checkpoint's resolved recipe is read in the new layout so that
//! resuming an old run compares like with like.

use super::locate::{key_in_table, line_col};
use super::RecipeError;

/// `(old table, key, new table)`; the key keeps its name and meaning.
pub const MOVED: [(&str, &str, &str); 7] = [
    ("algorithm", "rnn_hidden", "model"),
    ("algorithm", "mixing_embed", "model"),
    ("algorithm", "hypernet_embed", "model"),
    ("algorithm", "fused_gru", "model"),
    ("algorithm", "buffer_size", "replay"),
    ("algorithm", "batch_size", "replay"),
    ("run", "save_replay", "replay"),
];

/// The new table of a dotted old path such as `algorithm.buffer_size`.
pub fn moved_to(path: &str) -> Option<&'static str> {
    let (table, key) = path.trim().split_once('.')?;
    MOVED
        .iter()
        .find(|(t, k, _)| *t == table && *k == key)
        .map(|(_, _, to)| *to)
}

fn message(key: &str, to: &str) -> String {
    format!("moved to [{to}]: write `{key} = ...` under `[{to}]` (or --set {to}.{key}=...)")
}

/// Refuses a recipe that still sets a moved key, naming its line.
pub fn check_table(file: &str, text: &str, table: &toml::Table) -> Result<(), RecipeError> {
    for (from, key, to) in MOVED {
        let set = table
            .get(from)
            .and_then(toml::Value::as_table)
            .is_some_and(|t| t.contains_key(key));
        if set {
            let offset = key_in_table(text, from, key);
            let (line, column) = offset.map_or((0, 0), |o| line_col(text, o));
            return Err(RecipeError {
                file: file.into(),
                line,
                column,
                field: format!("{from}.{key}"),
                message: message(key, to),
            });
        }
    }
    Ok(())
}

/// Refuses `--set` of a moved key.
pub fn check_override(file: &str, assignment: &str) -> Result<(), RecipeError> {
    let path = assignment.split('=').next().unwrap_or("").trim();
    match (moved_to(path), path.rsplit('.').next()) {
        (Some(to), Some(key)) => Err(RecipeError {
            file: format!("{file} (--set {assignment})"),
            line: 0,
            column: 0,
            field: path.to_string(),
            message: message(key, to),
        }),
        _ => Ok(()),
    }
}

/// Moves old-layout keys to their new tables (a key already there wins), so two resolved
/// recipes differing only in layout compare equal.
pub fn migrate(table: &mut toml::Table) {
    for (from, key, to) in MOVED {
        let value = table
            .get_mut(from)
            .and_then(toml::Value::as_table_mut)
            .and_then(|t| t.remove(key));
        if let Some(v) = value {
            if let Some(dest) = table
                .entry(to)
                .or_insert_with(|| toml::Value::Table(Default::default()))
                .as_table_mut()
            {
                dest.entry(key).or_insert(v);
            }
        }
    }
}

//! Recipes: a TOML file with `[env]` (any registered env kind), `[algorithm]` (qmix | vdn and
//! knobs) and `[run]`. Errors name the file, line, column and field and list what is allowed.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use iie_framework::config::EnvConfig;
use iie_models::config::{AlgorithmKind, DeviceSetting, LearnerConfig};

/// A whole experiment.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    pub env: Box<dyn EnvConfig>,
    pub algorithm: LearnerConfig,
    /// Present: train with imagine, initialize and explore on top of `algorithm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iie: Option<crate::iie_train::IieConfig>,
    #[serde(default)]
    pub run: RunConfig,
}

/// `[run]`: length, seed, intervals (all in env steps), where results go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub name: String,
    pub seed: u64,
    pub t_max: u64,
    /// Env steps between greedy test phases.
    pub test_interval: u64,
    pub test_episodes: usize,
    /// Env steps between checkpoints; 0 writes only the final one.
    pub checkpoint_interval: u64,
    /// Include the replay buffer in checkpoints, so a resumed run is the same run.
    pub save_replay: bool,
    pub device: DeviceSetting,
    /// Parent of `<name>/<timestamp>/`.
    pub runs_dir: PathBuf,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            name: "run".into(),
            seed: 0,
            t_max: 2_000_000,
            test_interval: 10_000,
            test_episodes: 32,
            checkpoint_interval: 100_000,
            save_replay: true,
            device: DeviceSetting::Cpu,
            runs_dir: PathBuf::from("runs"),
        }
    }
}

/// A recipe that could not be loaded, with where and why.
#[derive(Debug, Clone, PartialEq)]
pub struct RecipeError {
    pub file: String,
    /// 1-based; 0 when the problem has no position (an override, an unreadable file).
    pub line: usize,
    pub column: usize,
    /// Dotted key, e.g. `env.map`; empty when unknown.
    pub field: String,
    pub message: String,
}

impl fmt::Display for RecipeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if self.line > 0 {
            write!(f, ":{}:{}", self.line, self.column)?;
        }
        if !self.field.is_empty() {
            write!(f, ": field `{}`", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for RecipeError {}

/// Env kinds this binary offers (see [`crate::registry`]).
pub fn env_kinds() -> Vec<String> {
    crate::registry::kinds()
        .into_iter()
        .map(str::to_string)
        .collect()
}

fn backticked(msg: &str) -> Vec<String> {
    msg.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

impl Recipe {
    /// Reads `path`, then applies `--set key=value` overrides (dotted keys, TOML values; bare
    /// words are strings).
    pub fn load(path: &Path, overrides: &[String]) -> Result<(Self, String), RecipeError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| RecipeError {
            file: file.clone(),
            line: 0,
            column: 0,
            field: String::new(),
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&file, &text, overrides)
    }

    /// As [`load`](Self::load) for text already in memory; returns the recipe and its resolved
    /// TOML (overrides applied, defaults filled in).
    pub fn parse(
        file: &str,
        text: &str,
        overrides: &[String],
    ) -> Result<(Self, String), RecipeError> {
        let mut recipe: Recipe = toml::from_str(text).map_err(|e| locate(file, text, &e))?;
        if !overrides.is_empty() {
            let mut table: toml::Table =
                toml::from_str(text).map_err(|e| locate(file, text, &e))?;
            if !table.contains_key("iie") {
                if let Some(o) = overrides
                    .iter()
                    .find(|o| o.trim_start().starts_with("iie."))
                {
                    return Err(RecipeError {
                        file: format!("{file} (--set {o})"),
                        line: 0,
                        column: 0,
                        field: o.split('=').next().unwrap_or("").trim().to_string(),
                        message: "this recipe has no [iie] table, and an override would \
                                  silently turn IIE on; add an [iie] table to the recipe \
                                  (`[iie]` alone takes the defaults) to train with IIE"
                            .into(),
                    });
                }
            }
            for o in overrides {
                apply_override(&mut table, o).map_err(|message| RecipeError {
                    file: format!("{file} (--set {o})"),
                    line: 0,
                    column: 0,
                    field: o.split('=').next().unwrap_or("").trim().to_string(),
                    message,
                })?;
            }
            recipe = toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    let mut err = locate(file, "", &e);
                    err.file = format!("{file} (after --set {})", overrides.join(", "));
                    // Name the override's full dotted key when the error is about it.
                    let key = overrides
                        .iter()
                        .filter_map(|o| o.split_once('=').map(|(k, _)| k.trim()))
                        .find(|k| {
                            !err.field.is_empty() && k.rsplit('.').next() == Some(&*err.field)
                        });
                    if let Some(k) = key {
                        err.field = k.to_string();
                    }
                    err
                })?;
        }
        recipe.algorithm.validate().map_err(|e| RecipeError {
            file: file.into(),
            line: 0,
            column: 0,
            field: match &e {
                iie_models::ModelError::Config { field, .. } => format!("algorithm.{field}"),
                _ => "algorithm".into(),
            },
            message: e.to_string(),
        })?;
        if let Some(iie) = &recipe.iie {
            iie.validate().map_err(|(field, message)| RecipeError {
                file: file.into(),
                line: 0,
                column: 0,
                field: format!("iie.{field}"),
                message,
            })?;
        }
        if let Err(message) = crate::run_dir::check_name(&recipe.run.name) {
            return Err(RecipeError {
                file: file.into(),
                line: 0,
                column: 0,
                field: "run.name".into(),
                message,
            });
        }
        if recipe.run.t_max == 0 || recipe.run.test_interval == 0 {
            return Err(RecipeError {
                file: file.into(),
                line: 0,
                column: 0,
                field: "run.t_max".into(),
                message: "run.t_max and run.test_interval must be positive".into(),
            });
        }
        let resolved = toml::to_string(&recipe).map_err(|e| RecipeError {
            file: file.into(),
            line: 0,
            column: 0,
            field: String::new(),
            message: format!("cannot write the resolved recipe: {e}"),
        })?;
        Ok((recipe, resolved))
    }
}

/// Keys a resume may change: they decide how long the run goes and what it logs, not what it
/// trains.
pub const RESUMABLE_KEYS: [&str; 6] = [
    "run.t_max",
    "run.test_interval",
    "run.test_episodes",
    "run.checkpoint_interval",
    "run.name",
    "run.runs_dir",
];

/// Dotted keys whose values differ between two resolved recipes (added or removed included).
pub fn changed_keys(a: &str, b: &str) -> Result<Vec<String>, String> {
    fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flatten(&key, v, out);
                }
            }
            other => out.push((prefix.to_string(), other.to_string())),
        }
    }
    let parse = |text: &str| -> Result<Vec<(String, String)>, String> {
        let table: toml::Table = toml::from_str(text).map_err(|e| e.message().to_string())?;
        let mut out = Vec::new();
        flatten("", &toml::Value::Table(table), &mut out);
        Ok(out)
    };
    let (a, b) = (parse(a)?, parse(b)?);
    let mut keys: Vec<String> = a
        .iter()
        .filter(|e| !b.contains(e))
        .chain(b.iter().filter(|e| !a.contains(e)))
        .map(|(k, _)| k.clone())
        .collect();
    keys.sort();
    keys.dedup();
    Ok(keys)
}

fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| "an override is written key=value, e.g. run.t_max=20000".to_string())?;
    if key.trim().is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(format!(
            "`{key}` is not a key: write a dotted path such as run.t_max=20000"
        ));
    }
    let value = value.trim();
    let digits = value.strip_prefix(['-', '+']).unwrap_or(value);
    let integer = !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit() || b == b'_');
    if integer && value.replace('_', "").parse::<i64>().is_err() {
        return Err(format!(
            "{value} does not fit a 64-bit integer (at most {})",
            i64::MAX
        ));
    }
    let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let parts: Vec<&str> = key.trim().split('.').collect();
    let (last, parents) = parts.split_last().ok_or("empty key")?;
    let mut here = table;
    for p in parents {
        here = here
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .ok_or_else(|| format!("`{p}` is not a table"))?;
    }
    here.insert(last.to_string(), parsed);
    Ok(())
}

/// Turns a toml/serde error into a positioned one, finding the field even where typetag's
/// buffering lost the precise span.
fn locate(file: &str, text: &str, e: &toml::de::Error) -> RecipeError {
    let mut message = e.message().trim().to_string();
    let names = backticked(&message);
    let mut offset = e.span().map(|s| s.start);
    let mut field = String::new();
    let mut top_level = false;
    if message.is_empty() {
        message =
            "the file is not valid TOML here (a NUL byte or another control character?)".into();
    }
    if message.starts_with("unknown field") || message.starts_with("missing field") {
        field = names.first().cloned().unwrap_or_default();
        if message.starts_with("unknown field") {
            if let Some(found) = find_key(text, &field, offset.unwrap_or(0)) {
                offset = Some(found);
            } else if let Some(found) = find_table_header(text, &field) {
                // A misspelt table (`[algorithim]`) is a top-level key, not one of `[env]`'s.
                offset = Some(found);
                top_level = true;
            }
        }
    } else if message.starts_with("unknown variant") {
        // typetag buffers `[env]`, so the span may cover the whole table: find the value.
        let value = names.first().map(|v| format!("\"{v}\""));
        let from = offset.unwrap_or(0);
        if let Some(found) = value.and_then(|v| find_from(text, &v, from)) {
            offset = Some(found);
        }
        if let Some(off) = offset {
            field = key_on_line(text, off);
        }
        let table = offset.map(|o| table_at(text, o)).unwrap_or_default();
        if table == "env" || field == "kind" && table.is_empty() {
            message.push_str(&format!("; valid env kinds: {}", env_kinds().join(", ")));
            if let Some(feature) = names
                .first()
                .and_then(|k| crate::registry::missing_feature(k))
            {
                message.push_str(&format!(
                    "; `{feature}` is an adapter of this repository that this binary was built \
                     without: rebuild with `--features {feature}` (or `--features full`)"
                ));
            }
        } else if table == "algorithm" {
            message.push_str(&format!(
                "; valid algorithm kinds: {}",
                AlgorithmKind::ALL.join(", ")
            ));
        }
    } else if let Some(off) = offset {
        field = key_on_line(text, off);
    }
    let (line, column) = offset.map_or((0, 0), |o| line_col(text, o));
    if let Some(o) = offset.filter(|_| !top_level) {
        let table = table_at(text, o);
        if !table.is_empty() && !field.is_empty() {
            field = format!("{table}.{field}");
        }
    }
    RecipeError {
        file: file.into(),
        line,
        column,
        field,
        message,
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

/// Byte offset of a line `key = ...` at or after `from` (else anywhere).
/// The largest char boundary at or before `offset`.
fn floor_boundary(text: &str, offset: usize) -> usize {
    (0..=offset.min(text.len()))
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0)
}

/// The first occurrence of `needle` at or after `from` (else anywhere), as a byte offset.
fn find_from(text: &str, needle: &str, from: usize) -> Option<usize> {
    let from = floor_boundary(text, from);
    text[from..]
        .find(needle)
        .map(|i| i + from)
        .or_else(|| text.find(needle))
}

/// Where `[name]` (or `[name.sub]`) opens a table, as a byte offset.
fn find_table_header(text: &str, name: &str) -> Option<usize> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix('[').map(str::trim_start) {
            if let Some(after) = rest.strip_prefix(name) {
                if after.trim_start().starts_with([']', '.']) {
                    return Some(offset + line.len() - t.len());
                }
            }
        }
        offset += line.len();
    }
    None
}

fn find_key(text: &str, key: &str, from: usize) -> Option<usize> {
    let mut hits = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix(key) {
            if rest.trim_start().starts_with('=') {
                hits.push(offset + (line.len() - trimmed.len()));
            }
        }
        offset += line.len();
    }
    hits.iter().find(|&&h| h >= from).or(hits.first()).copied()
}

fn key_on_line(text: &str, offset: usize) -> String {
    let offset = floor_boundary(text, offset);
    let start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line = text[start..].lines().next().unwrap_or("");
    line.split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string())
        .unwrap_or_default()
}

/// Name of the `[table]` a byte offset is in.
fn table_at(text: &str, offset: usize) -> String {
    text[..floor_boundary(text, offset)]
        .lines()
        .rev()
        .find_map(|l| {
            let t = l.trim();
            (t.starts_with('[') && t.ends_with(']'))
                .then(|| t.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "[env]\nkind = \"predator_prey\"\ngrid = 5\n\n[algorithm]\nkind = \"qmix\"\n\n[run]\nt_max = 1000\n";

    #[test]
    fn parses_overrides_and_resolves_defaults() {
        let (r, resolved) = Recipe::parse(
            "r.toml",
            GOOD,
            &["run.seed=3".into(), "algorithm.lr=0.001".into()],
        )
        .unwrap();
        assert_eq!(r.run.seed, 3);
        assert_eq!(r.algorithm.lr, 0.001);
        assert_eq!(r.run.test_episodes, 32);
        let (again, _) = Recipe::parse("resolved", &resolved, &[]).unwrap();
        assert_eq!(again.run, r.run);
        assert_eq!(again.algorithm, r.algorithm);
    }

    #[test]
    fn unknown_field_names_file_line_column_and_field() {
        let text = GOOD.replace("t_max = 1000", "t_max = 1000\nt_maks = 5");
        let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
        assert_eq!((e.line, e.column), (10, 1), "{e}");
        assert_eq!(e.field, "run.t_maks");
        assert!(
            e.to_string().starts_with("r.toml:10:1: field `run.t_maks`"),
            "{e}"
        );
        assert!(e.message.contains("t_max"), "lists valid fields: {e}");
    }

    #[test]
    fn unknown_env_field_is_located_despite_typetag() {
        let text = GOOD.replace("grid = 5", "grid = 5\ngirdd = 3");
        let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
        assert_eq!(e.line, 4, "{e}");
        assert_eq!(e.field, "env.girdd", "{e}");
    }

    #[test]
    fn unknown_kinds_list_the_valid_ones() {
        let e = Recipe::parse("r.toml", &GOOD.replace("\"qmix\"", "\"qmx\""), &[]).unwrap_err();
        assert_eq!(e.field, "algorithm.kind", "{e}");
        assert!(
            e.message.contains("qmix") && e.message.contains("vdn"),
            "{e}"
        );
        assert_eq!(e.line, 6);
        let e = Recipe::parse(
            "r.toml",
            &GOOD.replace("predator_prey", "predatorprey"),
            &[],
        )
        .unwrap_err();
        assert!(e.message.contains("predator_prey"), "{e}");
        assert!(e.to_string().contains("env"), "{e}");
        assert!(env_kinds().contains(&"predator_prey".to_string()));
    }

    #[test]
    fn bad_override_and_bad_value_are_reported() {
        let e = Recipe::parse("r.toml", GOOD, &["run.t_max=lots".into()]).unwrap_err();
        assert!(e.file.contains("--set"), "{e}");
        let e = Recipe::parse("r.toml", GOOD, &["algorithm.gamma=2.0".into()]).unwrap_err();
        assert_eq!(e.field, "algorithm.gamma");
        let e = Recipe::parse("r.toml", GOOD, &["run.t_maks=3".into()]).unwrap_err();
        assert_eq!(e.field, "run.t_maks", "{e}");
        let e = Recipe::parse("r.toml", GOOD, &["nonsense".into()]).unwrap_err();
        assert!(e.message.contains("key=value"));
        let e = Recipe::parse("r.toml", GOOD, &["=5".into()]).unwrap_err();
        assert!(e.message.contains("not a key"), "{e}");
        let e =
            Recipe::parse("r.toml", GOOD, &["run.seed=99999999999999999999".into()]).unwrap_err();
        assert!(e.message.contains("64-bit integer"), "{e}");
    }

    #[test]
    fn a_misspelt_table_is_named_as_a_table_on_its_line() {
        let text = GOOD.replace("[algorithm]", "[algorithim]");
        let e = Recipe::parse("r.toml", &text, &[]).unwrap_err();
        assert_eq!(e.field, "algorithim", "{e}");
        assert_eq!(e.line, 5, "{e}");
    }

    #[test]
    fn a_bad_variant_inside_env_points_at_its_own_line() {
        let text = "[env]\nkind = \"combat\"\nmap = \"3m\"\nreward = \"medium\"\n\n[algorithm]\nkind = \"qmix\"\n";
        let e = Recipe::parse("r.toml", text, &[]).unwrap_err();
        assert_eq!(e.line, 4, "{e}");
        assert_eq!(e.field, "env.reward", "{e}");
    }

    #[test]
    fn a_nul_byte_gets_a_message() {
        let e = Recipe::parse("r.toml", &GOOD.replace("grid = 5", "grid = 5\0"), &[]).unwrap_err();
        assert!(!e.message.is_empty(), "{e}");
    }
}

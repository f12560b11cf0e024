//! Finding where in a recipe's text a key or an error is, so messages name file:line:column.

use super::{env_kinds, RecipeError};
use iie_models::config::AlgorithmKind;

fn backticked(msg: &str) -> Vec<String> {
    msg.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// Turns a toml/serde error into a positioned one, finding the field even where typetag's
/// buffering lost the precise span.
pub(super) fn locate(file: &str, text: &str, e: &toml::de::Error) -> RecipeError {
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

pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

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
pub(super) fn find_table_header(text: &str, name: &str) -> Option<usize> {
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

/// Byte offset of a line `key = ...` at or after `from` (else anywhere).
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

/// Byte offset of where the dotted `field` (`algorithm.lr`, `iie.imagination.layers`) is set:
/// its `key = ` line under its own table, else the line of the nearest enclosing key set
/// inline (`imagination = { ... }`), else the table's header.
pub(super) fn field_offset(text: &str, field: &str) -> Option<usize> {
    let parts: Vec<&str> = field.split('.').collect();
    (1..parts.len())
        .rev()
        .find_map(|n| key_in_table(text, &parts[..n].join("."), parts[n]))
        .or_else(|| find_table_header(text, field))
}

/// Byte offset of a `key = ...` line directly in `[table]`.
pub(super) fn key_in_table(text: &str, table: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    let mut here = String::new();
    for line in text.split_inclusive('\n') {
        let t = line.trim();
        if t.starts_with('[') && t.ends_with(']') {
            here = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        } else if here == table {
            let (k, _) = t.split_once('=').unwrap_or(("", ""));
            if k.trim().trim_matches('"') == key {
                return Some(offset + line.len() - line.trim_start().len());
            }
        }
        offset += line.len();
    }
    None
}

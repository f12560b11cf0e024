//! book/src/recipes-reference.md lists every recipe key with its default; this test holds the
//! page to the config structs, both ways, so neither can drift from the other.
//!
//! The real key set of each table comes from the deserializer itself (an unknown probe key makes
//! serde list every field it accepts, `Option` fields included); the defaults come from the
//! resolved TOML of a minimal recipe (what `iie train` writes as `recipe.toml`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use iie::recipe::{env_kinds, Recipe};

const PAGE: &str = "book/src/recipes-reference.md";
const PROBE: &str = "__probe__";

/// The keys an env kind cannot do without, with a value that parses.
fn required_env_keys(kind: &str) -> &'static str {
    match kind {
        "mujoco" => "scene = \"box_push\"\n",
        "pettingzoo" => "env = \"mpe2.simple_spread_v3\"\n",
        _ => "",
    }
}

/// A recipe with only what is required, plus an `[iie]` table so its defaults resolve too.
fn minimal(kind: &str) -> toml::Table {
    let text = format!(
        "[env]\nkind = \"{kind}\"\n{}\n[algorithm]\nkind = \"qmix\"\n\n[iie]\n\n[run]\n",
        required_env_keys(kind)
    );
    toml::from_str(&text).expect("minimal recipe is TOML")
}

/// Page sections are `env.<kind>` or a dotted table path (`algorithm.epsilon`); this is where
/// that section's table sits in a recipe.
fn recipe_path(section: &str) -> Vec<&str> {
    match section.strip_prefix("env.") {
        Some(_) => vec!["env"],
        None => section.split('.').collect(),
    }
}

fn env_kind(section: &str) -> &str {
    section.strip_prefix("env.").unwrap_or("predator_prey")
}

fn table_at<'a>(t: &'a mut toml::Table, path: &[&str]) -> &'a mut toml::Table {
    let mut here = t;
    for p in path {
        here = here
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .expect("recipe path is a table");
    }
    here
}

fn parse(table: toml::Table) -> Result<String, String> {
    let text = toml::to_string(&table).expect("table serializes");
    Recipe::parse("reference.toml", &text, &[])
        .map(|(_, resolved)| resolved)
        .map_err(|e| e.to_string())
}

/// Every key the deserializer accepts in `section`, read off its unknown-field error.
fn accepted_keys(section: &str) -> BTreeSet<String> {
    let mut t = minimal(env_kind(section));
    table_at(&mut t, &recipe_path(section)).insert(PROBE.into(), toml::Value::Integer(0));
    let msg = parse(t).expect_err("a probe key is rejected");
    let after = msg
        .split_once("expected")
        .unwrap_or_else(|| panic!("[{section}]: no field list in `{msg}`"))
        .1;
    after
        .split('`')
        .skip(1)
        .step_by(2)
        .filter(|k| *k != PROBE)
        .map(str::to_string)
        .collect()
}

/// The resolved defaults of `section` (`kind` dropped for env tables: it is the section).
fn defaults(section: &str) -> toml::Table {
    let resolved = parse(minimal(env_kind(section))).expect("minimal recipe parses");
    let mut t: toml::Table = toml::from_str(&resolved).expect("resolved recipe is TOML");
    let mut out = table_at(&mut t, &recipe_path(section)).clone();
    if section.starts_with("env.") {
        out.remove("kind");
    }
    out
}

/// Whether leaving `key` out of `section` is an error.
fn is_required(section: &str, key: &str) -> bool {
    let mut t = minimal(env_kind(section));
    if section.starts_with("env.") && key == "kind" {
        return true;
    }
    table_at(&mut t, &recipe_path(section)).remove(key);
    parse(t).is_err_and(|e| e.contains("missing field"))
}

#[derive(Debug)]
enum PageDefault {
    Required,
    /// Absent unless set (an `Option`, or an empty list left out).
    Unset,
    /// A sub-table documented in its own section.
    SeeSection(String),
    Value(toml::Value),
}

#[derive(Debug)]
struct Row {
    line: usize,
    default: PageDefault,
}

/// Sections of the page: a heading whose first code span is `[table]` (env tables: `[env]`
/// then the kind in the second code span), and the `| `key` | default | meaning |` rows below.
fn read_page(text: &str) -> BTreeMap<String, BTreeMap<String, Row>> {
    let mut sections: BTreeMap<String, BTreeMap<String, Row>> = BTreeMap::new();
    let mut current: Option<String> = None;
    for (i, line) in text.lines().enumerate() {
        let spans: Vec<&str> = line.split('`').skip(1).step_by(2).collect();
        if line.starts_with('#') {
            current = spans.first().and_then(|s| {
                let table = s.strip_prefix('[')?.strip_suffix(']')?;
                Some(if table == "env" {
                    format!("env.{}", spans.get(1).expect("env heading names its kind"))
                } else {
                    table.to_string()
                })
            });
            if let Some(s) = &current {
                assert!(
                    sections.insert(s.clone(), BTreeMap::new()).is_none(),
                    "{PAGE}:{}: section `{s}` appears twice",
                    i + 1
                );
            }
            continue;
        }
        let (Some(section), true) = (&current, line.starts_with("| `")) else {
            continue;
        };
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert!(
            cells.len() >= 3,
            "{PAGE}:{}: a key row is | `key` | default | meaning |",
            i + 1
        );
        let key = cells[0].trim_matches('`').to_string();
        let cell = cells[1];
        let default = if cell == "required" {
            PageDefault::Required
        } else if cell == "unset" {
            PageDefault::Unset
        } else if let Some(rest) = cell.strip_prefix("see ") {
            let target = rest.split('`').nth(1).unwrap_or("");
            PageDefault::SeeSection(target.trim_matches(|c| c == '[' || c == ']').to_string())
        } else {
            let literal = cell
                .strip_prefix('`')
                .and_then(|c| c.strip_suffix('`'))
                .unwrap_or_else(|| {
                    panic!(
                        "{PAGE}:{}: default of `{key}` must be `a TOML value`, required, unset \
                         or see `[table]`; got {cell}",
                        i + 1
                    )
                });
            let v: toml::Table = toml::from_str(&format!("v = {literal}"))
                .unwrap_or_else(|e| panic!("{PAGE}:{}: default {literal} is not TOML: {e}", i + 1));
            PageDefault::Value(v["v"].clone())
        };
        let row = Row {
            line: i + 1,
            default,
        };
        let rows = sections.get_mut(section).expect("section was inserted");
        assert!(
            rows.insert(key.clone(), row).is_none(),
            "{PAGE}:{}: `{key}` listed twice in [{section}]",
            i + 1
        );
    }
    sections
}

/// Equal as TOML values, floats within f32 rounding (f32 fields widen to f64 when written).
fn same(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value as V;
    match (a, b) {
        (V::Float(x), V::Float(y)) => (x - y).abs() <= 1e-6 * x.abs().max(y.abs()).max(1.0),
        (V::Integer(x), V::Float(y)) | (V::Float(y), V::Integer(x)) => (*x as f64 - y).abs() < 1e-9,
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        (V::Table(x), V::Table(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

fn inline(v: &toml::Value) -> String {
    let mut t = toml::Table::new();
    t.insert("v".into(), v.clone());
    let text = toml::to_string(&t).expect("value serializes");
    text.trim()
        .strip_prefix("v = ")
        .unwrap_or(&text)
        .to_string()
}

#[test]
fn recipes_reference_lists_every_key_with_its_default() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join(PAGE)).expect("the recipes reference page");
    let page = read_page(&text);
    let mut problems = Vec::new();

    // The sections the structs call for: every registered env kind, the other top-level
    // tables, and every sub-table found below them.
    let top = accepted_keys("run");
    assert!(top.contains("t_max"), "probe reads field lists: {top:?}");
    let mut todo: Vec<String> = env_kinds().iter().map(|k| format!("env.{k}")).collect();
    todo.extend(["algorithm", "model", "replay", "iie", "run"].map(String::from));
    let mut wanted = BTreeSet::new();
    while let Some(section) = todo.pop() {
        if !wanted.insert(section.clone()) {
            continue;
        }
        let keys = accepted_keys(&section);
        let values = defaults(&section);
        for k in values.keys() {
            assert!(
                keys.contains(k),
                "[{section}]: `{k}` written but not accepted"
            );
        }
        let Some(rows) = page.get(&section) else {
            problems.push(format!(
                "add a section for `[{section}]` to {PAGE} (keys: {})",
                keys.iter().cloned().collect::<Vec<_>>().join(", ")
            ));
            continue;
        };
        for key in &keys {
            let value = values.get(key);
            let is_struct = value.is_some_and(|v| v.as_table().is_some_and(|t| !t.is_empty()));
            if is_struct {
                todo.push(format!("{section}.{key}"));
            }
            let Some(row) = rows.get(key) else {
                let default = match value {
                    _ if is_required(&section, key) => "required".to_string(),
                    None => "unset".to_string(),
                    Some(_) if is_struct => format!("see `[{section}.{key}]`"),
                    Some(v) => format!("`{}`", inline(v)),
                };
                problems.push(format!(
                    "add `{key}` to {PAGE} under `[{section}]`: | `{key}` | {default} | ... |"
                ));
                continue;
            };
            let at = format!("{PAGE}:{}: [{section}] `{key}`", row.line);
            match (&row.default, value) {
                (PageDefault::Required, _) if is_required(&section, key) => {}
                (PageDefault::Required, _) => {
                    problems.push(format!("{at} is marked required but has a default"))
                }
                (PageDefault::Unset, None) => {}
                (PageDefault::SeeSection(s), Some(_))
                    if is_struct && *s == format!("{section}.{key}") => {}
                (PageDefault::Value(shown), Some(real)) if same(shown, real) => {}
                (shown, real) => problems.push(format!(
                    "{at}: the page says {}, the structs say {}",
                    match shown {
                        PageDefault::Required => "required".to_string(),
                        PageDefault::Unset => "unset".to_string(),
                        PageDefault::SeeSection(s) => format!("see `[{s}]`"),
                        PageDefault::Value(v) => format!("`{}`", inline(v)),
                    },
                    real.map_or("unset / required".to_string(), |v| format!(
                        "`{}`",
                        inline(v)
                    ))
                )),
            }
        }
        for key in rows.keys() {
            if !keys.contains(key) {
                problems.push(format!(
                    "{PAGE}:{}: `{key}` is not a key of [{section}] (accepted: {})",
                    rows[key].line,
                    keys.iter().cloned().collect::<Vec<_>>().join(", ")
                ));
            }
        }
    }
    for section in page.keys() {
        if !wanted.contains(section) {
            problems.push(format!(
                "{PAGE}: section `[{section}]` is no recipe table (env kinds: {:?})",
                env_kinds()
            ));
        }
    }
    assert!(problems.is_empty(), "\n{}", problems.join("\n"));
}

#[test]
fn probe_sees_option_fields_and_required_keys() {
    // The two facts the page test leans on, on a struct with both.
    let keys = accepted_keys("env.combat");
    assert!(
        keys.contains("maps_dir") && keys.contains("map"),
        "{keys:?}"
    );
    assert!(!defaults("env.combat").contains_key("maps_dir"));
    assert!(is_required("algorithm", "kind"));
    assert!(is_required("env.mujoco", "scene"));
    assert!(!is_required("run", "t_max"));
}

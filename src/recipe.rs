//! Recipes: a TOML file with `[env]` (any registered env kind), `[algorithm]`, `[model]`,
//! `[replay]`, an optional `[iie]` and `[run]`. Errors name the file, line, column and field
//! and list what is allowed.
//!
//! The tables follow BenchMARL's split of algorithm, model, task and experiment config. Keys
//! that used to sit in `[algorithm]` (or `[run]`) and where they live now, with unchanged names
//! and defaults (an old recipe is refused with the new place, see [`layout::MOVED`]):
//!
//! | table | keys |
//! |---|---|
//! | `[algorithm]` | `kind`, `gamma`, `lr`, `optimizer`, `rms_alpha`, `rms_eps`, `grad_clip`, `target_update_episodes`, `targets`, `td_lambda`, `double_q`, `epsilon` |
//! | `[algorithm.ppo]` | MAPPO / IPPO only: [`iie_models::ppo::PpoSettings`] (new) |
//! | `[model]` | `rnn_hidden`, `mixing_embed`, `hypernet_embed`, `fused_gru` (were `[algorithm]`) |
//! | `[replay]` | `buffer_size`, `batch_size` (were `[algorithm]`), `save_replay` (was `[run]`) |
//! | `[iie]` | [`iie_models::iie::IieConfig`], unchanged |
//! | `[run]` | `name`, `seed`, `t_max`, `test_interval`, `test_episodes`, `checkpoint_interval`, `device`, `runs_dir` |

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use iie_framework::config::EnvConfig;
use iie_models::config::{
    AlgorithmConfig, DeviceSetting, LearnerConfig, ModelConfig, ReplaySettings,
};
use iie_models::iie::IieConfig;
use iie_models::validate::{invalid, Validate};
use iie_models::ModelError;

pub mod layout;
mod locate;
#[cfg(test)]
mod tests;

use locate::{field_offset, line_col, locate};

/// A whole experiment.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    pub env: Box<dyn EnvConfig>,
    pub algorithm: AlgorithmConfig,
    #[serde(default)]
    pub model: ModelConfig,
    #[serde(default)]
    pub replay: ReplaySettings,
    /// Present: train with imagine, initialize and explore on top of `algorithm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iie: Option<IieConfig>,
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
    pub device: DeviceSetting,
    /// Parent of `<name>/<timestamp>/`.
    pub runs_dir: PathBuf,
    /// Training envs played in lockstep per round (pymarl2's `batch_size_run`); after each
    /// round of this many episodes the learner makes one update.
    pub parallel_envs: usize,
    /// libtorch intra-op threads for the run's networks (process-wide, the imagination model's
    /// training thread included). Part of the run: reductions split over threads add in
    /// another order. Above 1 only for a run alone on the machine (not `iie sweep --jobs 2`).
    pub torch_threads: usize,
    /// Threads of a value-based learner's update: 2 runs the target networks' forward beside
    /// the online one (same result; for a run alone on a 2-core machine, with
    /// `torch_threads = 1`).
    pub learner_threads: usize,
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
            device: DeviceSetting::Cpu,
            runs_dir: PathBuf::from("runs"),
            parallel_envs: 1,
            torch_threads: 1,
            learner_threads: 1,
        }
    }
}

/// Each env holds its own simulator; more than this is a typo, not a plan, on one machine.
const MAX_PARALLEL_ENVS: usize = 1024;
/// More intra-op threads than this is a typo on any one machine.
const MAX_TORCH_THREADS: usize = 256;

impl Validate for RunConfig {
    fn validate(&self) -> iie_models::Result<()> {
        if let Err(message) = crate::run_dir::check_name(&self.name) {
            return invalid("run.name", &message);
        }
        if self.t_max == 0 || self.test_interval == 0 {
            return invalid(
                "run.t_max",
                "run.t_max and run.test_interval must be positive",
            );
        }
        if !(1..=MAX_PARALLEL_ENVS).contains(&self.parallel_envs) {
            return invalid(
                "run.parallel_envs",
                &format!(
                    "{} must be in 1..={MAX_PARALLEL_ENVS} (envs played in lockstep per update)",
                    self.parallel_envs
                ),
            );
        }
        if !(1..=MAX_TORCH_THREADS).contains(&self.torch_threads) {
            return invalid(
                "run.torch_threads",
                &format!(
                    "{} must be in 1..={MAX_TORCH_THREADS} (libtorch threads; 1 unless the run \
                     has the machine to itself)",
                    self.torch_threads
                ),
            );
        }
        if !(1..=2).contains(&self.learner_threads) {
            return invalid(
                "run.learner_threads",
                &format!(
                    "{} must be 1 or 2 (2: the target networks' forward on a second thread)",
                    self.learner_threads
                ),
            );
        }
        Ok(())
    }
}

impl Validate for Recipe {
    fn validate(&self) -> iie_models::Result<()> {
        self.algorithm.validate()?;
        self.model.validate()?;
        self.replay.validate()?;
        if let Some(iie) = &self.iie {
            iie.validate()?;
        }
        self.run.validate()?;
        check_on_policy(self)
    }
}

/// A recipe that could not be loaded, with where and why.
/// MAPPO / IPPO: no `[iie]` (its influence and returning need a value-based mixer), and at
/// most one minibatch per episode of a rollout (`run.parallel_envs` episodes).
fn check_on_policy(r: &Recipe) -> iie_models::Result<()> {
    if !r.algorithm.kind.is_on_policy() {
        return Ok(());
    }
    if r.iie.is_some() {
        return invalid(
            "iie",
            "IIE runs on the value-based kinds only (qmix, vdn, cw_qmix, ow_qmix: its \
             influence goes through their mixer); remove [iie] to train mappo or ippo",
        );
    }
    let minis = r.algorithm.ppo.as_ref().map_or(1, |p| p.mini_batches);
    if minis as usize > r.run.parallel_envs {
        return invalid(
            "algorithm.ppo.mini_batches",
            &format!(
                "{minis} minibatches of a rollout of run.parallel_envs = {} episodes: must be \
                 at most run.parallel_envs (minibatches are split by episode)",
                r.run.parallel_envs
            ),
        );
    }
    Ok(())
}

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
        let mut table: toml::Table = toml::from_str(text).map_err(|e| locate(file, text, &e))?;
        // Before serde, which would only say "unknown field" for a key that moved.
        layout::check_table(file, text, &table)?;
        let mut recipe: Recipe = toml::from_str(text).map_err(|e| locate(file, text, &e))?;
        if !overrides.is_empty() {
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
                layout::check_override(file, o)?;
                apply_override(&mut table, o).map_err(|message| RecipeError {
                    file: format!("{file} (--set {o})"),
                    line: 0,
                    column: 0,
                    field: o.split('=').next().unwrap_or("").trim().to_string(),
                    message,
                })?;
            }
            // An override may set a whole old-layout table (`algorithm={ batch_size = 8 }`).
            let after = format!("{file} (after --set {})", overrides.join(", "));
            layout::check_table(&after, "", &table)?;
            recipe = toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    let mut err = locate(file, "", &e);
                    err.file = after;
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
        recipe.algorithm.resolve();
        recipe
            .validate()
            .map_err(|e| invalid_field(file, text, overrides, e))?;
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

impl Recipe {
    /// What the learner is built from.
    pub fn learner_config(&self) -> LearnerConfig {
        LearnerConfig {
            algorithm: self.algorithm.clone(),
            model: self.model.clone(),
            batch_size: self.replay.batch_size,
        }
    }
}

/// A failed [`Validate`] as a recipe error: on the field's line, or on the `--set` that gave
/// the value.
fn invalid_field(file: &str, text: &str, overrides: &[String], e: ModelError) -> RecipeError {
    let (field, message) = match e {
        ModelError::Config { field, reason } => (field, reason),
        other => (String::new(), other.to_string()),
    };
    let set_by = overrides.iter().rev().find(|o| {
        let key = o.split('=').next().unwrap_or("").trim();
        !key.is_empty() && (field == key || field.starts_with(&format!("{key}.")))
    });
    let (file, (line, column)) = match set_by {
        Some(o) => (format!("{file} (--set {o})"), (0, 0)),
        None => (
            file.to_string(),
            field_offset(text, &field).map_or((0, 0), |o| line_col(text, o)),
        ),
    };
    RecipeError {
        file,
        line,
        column,
        field,
        message,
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
        let mut table: toml::Table = toml::from_str(text).map_err(|e| e.message().to_string())?;
        // A checkpoint from before the table split stores the old layout.
        layout::migrate(&mut table);
        let mut out = Vec::new();
        flatten("", &toml::Value::Table(table), &mut out);
        Ok(out)
    };
    // Both sides resolved (after moving an old layout's keys), so a key added since `a` was
    // written, at its default, is no change.
    let resolve = |text: &str| -> String {
        let Ok(mut table) = toml::from_str::<toml::Table>(text) else {
            return text.to_string();
        };
        layout::migrate(&mut table);
        let migrated = toml::to_string(&table).unwrap_or_else(|_| text.to_string());
        Recipe::parse("recipe", &migrated, &[]).map_or(migrated, |(_, r)| r)
    };
    let (a, b) = (parse(&resolve(a))?, parse(&resolve(b))?);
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

//! Shared by the end-to-end tests: a small predator-prey recipe, quiet training options and the
//! `iie` binary.

#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

use iie::metrics::{read_csv, TIMING_COLUMNS};
use iie::train::TrainOptions;

/// Predator-prey 5x5, 3 predators, 1 prey, 25 steps; QMIX with batch 4 from a buffer of 100.
/// `algorithm` adds keys to `[algorithm]`; `run` is the `[run]` table's body.
pub fn predator_prey_recipe(algorithm: &str, run: &str) -> String {
    format!(
        "[env]\nkind = \"predator_prey\"\ngrid = 5\npredators = 3\nprey = 1\nepisode_limit = 25\n\n\
         [algorithm]\nkind = \"qmix\"\n{algorithm}\n\n[replay]\nbatch_size = 4\nbuffer_size = 100\n\n[run]\n{run}\n"
    )
}

pub fn quiet(crash_at: Option<u64>) -> TrainOptions {
    TrainOptions {
        quiet: true,
        crash_at,
        ..Default::default()
    }
}

/// A run's metrics rows as `name=value` cells, without the wall-time columns: what two runs
/// of the same recipe and seed must agree on.
pub fn seeded_metrics(dir: &Path) -> Vec<Vec<String>> {
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("metrics.csv");
    rows.iter()
        .map(|r| {
            header
                .iter()
                .zip(r)
                .filter(|(h, _)| !TIMING_COLUMNS.contains(&h.as_str()))
                .map(|(h, v)| format!("{h}={v}"))
                .collect()
        })
        .collect()
}

/// Trains the recipe at `path` with `set` overrides, quietly, to its end; its
/// [`seeded_metrics`].
pub fn train_seeded_metrics(path: &Path, set: &[String]) -> Vec<Vec<String>> {
    let (recipe, resolved) = iie::recipe::Recipe::load(path, set).expect("recipe loads");
    let dir = iie::train::Trainer::create(recipe, &resolved)
        .expect("trainer builds")
        .run(&quiet(None))
        .expect("run");
    seeded_metrics(&dir)
}

/// The largest value column `name` reached in [`seeded_metrics`] rows (0 if never logged).
pub fn max_logged(rows: &[Vec<String>], name: &str) -> f64 {
    let prefix = format!("{name}=");
    rows.iter()
        .flatten()
        .filter_map(|c| c.strip_prefix(&prefix))
        .filter_map(|v| v.parse::<f64>().ok())
        .fold(0.0, f64::max)
}

/// Runs the `iie` binary in `cwd`.
pub fn iie(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_iie"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the iie binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// stdout then stderr.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A very short IIE run on predator-prey 5x5 (4 predators, 2 prey, 10 steps): pretraining ends
/// at 100 env steps, tiny networks. Shared by the IIE end-to-end tests; override with `--set`.
pub const SMALL_IIE_RECIPE: &str = r#"
[env]
kind = "predator_prey"
grid = 5
predators = 4
prey = 2
episode_limit = 10

[algorithm]
kind = "qmix"
target_update_episodes = 20
epsilon = { start = 1.0, finish = 0.05, anneal_steps = 500 }

[iie]
alpha = { pretrain_steps = 100, anneal_steps = 0, start = 1.0, end = 0.3 }
segments = { k = 2, lambda = 0.1 }
segment_batch = 2
store_capacity = 200
imagination = { layers = 1, heads = 2, embed = 16, obs_hidden = 16 }
prompt = { hidden = [16] }
max_projection_rms = 10.0
epochs = 2
replay_segments = 2
train_batch_size = 4

[replay]
batch_size = 8
buffer_size = 200

[run]
name = "iie_e2e"
seed = 3
t_max = 800
test_interval = 200
test_episodes = 2
checkpoint_interval = 0
"#;

/// [`SMALL_IIE_RECIPE`] without its `[iie]` table: its plain QMIX twin.
pub fn small_qmix_recipe() -> String {
    let cut = SMALL_IIE_RECIPE.find("[iie]").expect("[iie]");
    let end = SMALL_IIE_RECIPE.find("[replay]").expect("[replay]");
    format!("{}{}", &SMALL_IIE_RECIPE[..cut], &SMALL_IIE_RECIPE[end..])
}

//! `run.parallel_envs`: N training envs in lockstep, one update per round of N episodes;
//! same recipe and seed give the same run, also across a resume.

use std::path::Path;

use iie::metrics::{read_csv, TIMING_COLUMNS};
use iie::recipe::Recipe;
use iie::train::{TrainOptions, Trainer};

const RECIPE: &str = r#"
[env]
kind = "predator_prey"
grid = 5
predators = 3
prey = 1
episode_limit = 25

[algorithm]
kind = "qmix"
target_update_episodes = 20
epsilon = { start = 1.0, finish = 0.05, anneal_steps = 1000 }

[replay]
batch_size = 8
buffer_size = 200

[run]
name = "parallel"
seed = 2
t_max = 2000
test_interval = 500
test_episodes = 2
checkpoint_interval = 600
parallel_envs = 4
"#;

fn trainer(runs: &Path, overrides: &[&str]) -> Trainer {
    let mut set: Vec<String> = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(overrides.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::parse("parallel.toml", RECIPE, &set).expect("recipe");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

fn run(t: Trainer, crash_at: Option<u64>) -> std::path::PathBuf {
    t.run(&TrainOptions {
        quiet: true,
        crash_at,
        ..Default::default()
    })
    .expect("run")
}

/// (header, rows) without the wall-time columns.
fn metrics(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("metrics.csv");
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !TIMING_COLUMNS.contains(&header[i].as_str()))
        .collect();
    let rows = rows
        .iter()
        .map(|r| keep.iter().map(|&i| format!("{}", r[i])).collect())
        .collect();
    (keep.iter().map(|&i| header[i].clone()).collect(), rows)
}

#[test]
fn lockstep_runs_repeat_update_once_per_round_and_resume_exactly() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let a = run(trainer(&tmp.path().join("a"), &[]), None);
    let b = run(trainer(&tmp.path().join("b"), &[]), None);
    let (header, rows_a) = metrics(&a);
    assert_eq!(rows_a, metrics(&b).1, "same recipe and seed, same run");

    let col = |n: &str| header.iter().position(|h| h == n).expect(n);
    let last = rows_a.last().expect("rows");
    let num = |i: usize| last[i].parse::<f64>().expect("number");
    let (episodes, updates) = (num(col("episode")), num(col("updates")));
    assert_eq!(
        episodes % 4.0,
        0.0,
        "whole rounds of 4 episodes: {episodes}"
    );
    // the buffer can sample once it holds batch_size = 8 episodes: from round 2 on
    assert_eq!(updates, episodes / 4.0 - 1.0, "one update per round");

    let one = run(
        trainer(&tmp.path().join("one"), &["run.parallel_envs=1"]),
        None,
    );
    let (_, rows_one) = metrics(&one);
    assert_ne!(rows_one, rows_a, "4 envs per update is another protocol");

    let crashed = run(trainer(&tmp.path().join("c"), &[]), Some(1500));
    let resumed = Trainer::resume(&crashed).expect("resume");
    assert!(resumed.state.t_env < 1500, "from a checkpoint");
    run(resumed, None);
    assert_eq!(metrics(&crashed).1, rows_a, "resumed = uninterrupted");
}

#[test]
fn parallel_envs_is_validated() {
    for bad in ["run.parallel_envs=0", "run.parallel_envs=100000"] {
        let e = Recipe::parse("parallel.toml", RECIPE, &[bad.into()]).expect_err(bad);
        assert_eq!(e.field, "run.parallel_envs", "{e}");
        assert!(e.message.contains("1..=1024"), "{e}");
    }
}

//! QPLEX end to end on the reference env: a checkpointed run resumes into the same run, a
//! short run learns to catch the prey, IIE runs on top of it (influence through the QPLEX
//! mixer), and the 3m recipe is pymarl2's QMIX recipe with QPLEX's learner.

use std::path::{Path, PathBuf};

use iie::metrics::read_csv;
use iie::recipe::Recipe;
use iie::train::Trainer;

mod common;
use common::{quiet, seeded_metrics};
use iie_models::config::AlgorithmKind;

const RECIPE: &str = r#"
[env]
kind = "predator_prey"
grid = 5
predators = 3
prey = 1
episode_limit = 25

[algorithm]
kind = "qplex"
target_update_episodes = 20
epsilon = { start = 1.0, finish = 0.05, anneal_steps = 1000 }

[model]
qplex_adv_hypernet_embed = 32

[replay]
batch_size = 8
buffer_size = 200

[run]
name = "qplex_e2e"
seed = 5
t_max = 1800
test_interval = 600
test_episodes = 4
checkpoint_interval = 700
"#;

fn trainer(runs: &Path, text: &str, overrides: &[&str]) -> Trainer {
    let mut set = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(overrides.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::parse("test.toml", text, &set).expect("recipe parses");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

/// A run's metrics: header and rows.
fn metrics(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    read_csv(&dir.join("metrics.csv")).expect("metrics.csv")
}

#[test]
fn a_resumed_qplex_run_matches_the_uninterrupted_one() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // TD(lambda) and Adam, as the 3m recipe: their state must come back too.
    let set = [
        "algorithm.optimizer=\"adam\"",
        "algorithm.targets=\"td_lambda\"",
    ];
    let full: PathBuf = trainer(&tmp.path().join("a"), RECIPE, &set)
        .run(&quiet(None))
        .expect("full run");
    // Crash after the second checkpoint (~1400), with target copies before it.
    let crashed = trainer(&tmp.path().join("b"), RECIPE, &set)
        .run(&quiet(Some(1600)))
        .expect("crashed run");
    let resumed = Trainer::resume(&crashed).expect("resume");
    assert!(resumed.state.t_env < 1600, "resumes from a checkpoint");
    resumed.run(&quiet(None)).expect("resumed run");
    let (a, b) = (seeded_metrics(&full), seeded_metrics(&crashed));
    assert!(a.len() >= 3, "{} rows", a.len());
    assert_eq!(a, b, "resumed metrics differ from the uninterrupted run");
    // The same metrics as QMIX logs.
    let (header, _) = metrics(&full);
    for c in [
        "loss",
        "grad_norm",
        "td_error_abs",
        "q_taken_mean",
        "target_mean",
    ] {
        assert!(header.iter().any(|h| h == c), "no {c} in {header:?}");
    }
}

#[test]
fn a_short_qplex_run_learns_to_catch_the_prey() {
    // As the weighted QMIX test (same budget and margin).
    let tmp = tempfile::tempdir().expect("tempdir");
    let set = [
        "algorithm.target_update_episodes=50",
        "algorithm.epsilon={ start = 1.0, finish = 0.05, anneal_steps = 3000 }",
        "replay.batch_size=16",
        "replay.buffer_size=500",
        "run.t_max=6000",
        "run.test_interval=2000",
        "run.test_episodes=16",
        "run.checkpoint_interval=0",
    ];
    let dir = trainer(tmp.path(), RECIPE, &set)
        .run(&quiet(None))
        .expect("run");
    let (header, rows) = metrics(&dir);
    let col = |n: &str| header.iter().position(|h| h == n).expect("column");
    let returns: Vec<f64> = rows.iter().map(|r| r[col("test_return_mean")]).collect();
    let best = returns[1..].iter().cloned().fold(f64::MIN, f64::max);
    assert!(
        best >= returns[0] + 7.5,
        "greedy test returns {returns:?} did not improve"
    );
}

const IIE: &str = r#"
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
"#;

#[test]
fn iie_runs_on_top_of_qplex_and_its_influence_selects_segments() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let text = format!("{RECIPE}{IIE}");
    // The env and schedule of tests/iie_training.rs, where QMIX starts imagined episodes.
    let set = [
        "env.predators=4",
        "env.prey=2",
        "env.episode_limit=10",
        "algorithm.epsilon={ start = 1.0, finish = 0.05, anneal_steps = 500 }",
        "run.seed=3",
        "run.t_max=800",
        "run.test_interval=200",
        "run.test_episodes=2",
        "run.checkpoint_interval=0",
    ];
    let dir = trainer(tmp.path(), &text, &set)
        .run(&quiet(None))
        .expect("IIE on QPLEX");
    let (header, rows) = metrics(&dir);
    let col = |n: &str| {
        header
            .iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("no {n} in {header:?}"))
    };
    let last = rows.last().expect("rows");
    assert!(
        last[col("iie_store_size")] > 0.0,
        "s0 episodes fed segments"
    );
    let imagined: f64 = rows
        .iter()
        .map(|r| r[col("iie_imagined_share")] * r[col("iie_episodes")])
        .sum();
    assert!(
        imagined >= 1.0,
        "no episode started at an imagined state: {header:?} {rows:?}"
    );
}

#[test]
fn the_qplex_3m_recipe_is_the_pymarl2_qmix_recipe_with_another_learner() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    let strip = |path: &Path| {
        let text = std::fs::read_to_string(path).expect("recipe");
        let mut t: toml::Table = text.parse().expect("toml");
        if let Some(toml::Value::Table(run)) = t.get_mut("run") {
            run.remove("name");
        }
        t.remove("model");
        if let Some(toml::Value::Table(alg)) = t.get_mut("algorithm") {
            alg.remove("kind");
        }
        t
    };
    let (qmix, qplex) = (
        root.join("combat_3m_qmix_pymarl2.toml"),
        root.join("combat_3m_qplex.toml"),
    );
    assert_eq!(strip(&qplex), strip(&qmix));
    let (r, _) = Recipe::load(&qplex, &[]).expect("qplex recipe");
    assert_eq!(r.algorithm.kind, AlgorithmKind::Qplex);
    assert!(r.algorithm.double_q);
    let m = &r.model;
    assert_eq!(
        (
            m.hypernet_embed,
            m.qplex_adv_hypernet_layers,
            m.qplex_adv_hypernet_embed,
            m.qplex_num_kernel
        ),
        (64, 2, 64, 4),
        "pymarl2's qplex.yaml"
    );
    assert!(m.qplex_weighted_head && m.qplex_is_minus_one);
}

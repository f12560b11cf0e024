//! CW- and OW-QMIX end to end on the reference env: a checkpointed run resumes into the same
//! run (the central networks, their targets and the optimizer state come back), a short run
//! learns to catch the prey, and the 3m recipes are the dense QMIX recipe with another learner.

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
kind = "cw_qmix"
target_update_episodes = 20
epsilon = { start = 1.0, finish = 0.05, anneal_steps = 1000 }

[replay]
batch_size = 8
buffer_size = 200

[run]
name = "wqmix_e2e"
seed = 5
t_max = 1800
test_interval = 600
test_episodes = 4
checkpoint_interval = 700
"#;

fn trainer(runs: &Path, kind: &str, overrides: &[&str]) -> Trainer {
    let mut set = vec![
        format!("run.runs_dir={:?}", runs.display().to_string()),
        format!("algorithm.kind={kind:?}"),
    ];
    set.extend(overrides.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::parse("test.toml", RECIPE, &set).expect("recipe parses");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

#[test]
fn resumed_weighted_runs_match_uninterrupted_ones() {
    let tmp = tempfile::tempdir().expect("tempdir");
    for kind in ["cw_qmix", "ow_qmix"] {
        let full: PathBuf = trainer(&tmp.path().join(kind).join("a"), kind, &[])
            .run(&quiet(None))
            .expect("full run");
        // Crash after the second checkpoint (~1400), with target copies before it.
        let crashed = trainer(&tmp.path().join(kind).join("b"), kind, &[])
            .run(&quiet(Some(1600)))
            .expect("crashed run");
        let resumed = Trainer::resume(&crashed).expect("resume");
        assert!(
            resumed.state.t_env < 1600,
            "{kind}: resumes from a checkpoint"
        );
        resumed.run(&quiet(None)).expect("resumed run");
        let (a, b) = (seeded_metrics(&full), seeded_metrics(&crashed));
        assert!(a.len() >= 3, "{kind}: {} rows", a.len());
        assert_eq!(
            a, b,
            "{kind}: resumed metrics differ from the uninterrupted run"
        );
    }
}

#[test]
fn a_short_weighted_run_learns_to_catch_the_prey() {
    // ~10-20 s a variant in debug. Measured on seeds 1-3 and 5 for both variants: the greedy
    // test return rose from 0-5 at t = 0 to 10-20 by 6000 steps in every run.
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
    for kind in ["cw_qmix", "ow_qmix"] {
        let dir = trainer(&tmp.path().join(kind), kind, &set)
            .run(&quiet(None))
            .expect("run");
        let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("csv");
        let col = |n: &str| header.iter().position(|h| h == n).expect("column");
        let returns: Vec<f64> = rows.iter().map(|r| r[col("test_return_mean")]).collect();
        let best = returns[1..].iter().cloned().fold(f64::MIN, f64::max);
        assert!(
            best >= returns[0] + 7.5,
            "{kind}: greedy test returns {returns:?} did not improve"
        );
        // The weighted learner's own diagnostics are logged once it updates: the central
        // Q-hat*'s loss, and a mean weight in [alpha, 1] (alpha = 0.5 by default).
        let last = rows.last().expect("rows");
        assert!(
            last[col("wqmix_central_loss")].is_finite(),
            "{kind}: {last:?}"
        );
        assert!(last[col("wqmix_qmix_loss")].is_finite(), "{kind}: {last:?}");
        let w = last[col("wqmix_weight_mean")];
        assert!((0.5..=1.0).contains(&w), "{kind}: mean weight {w}");
        assert!(
            rows[0][col("wqmix_central_loss")].is_nan(),
            "no update before the first row"
        );
    }
}

/// A recipe file's TOML table without `run.name` and `[algorithm]` / `[model]`.
fn outside_the_learner(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut t: toml::Table = text
        .parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if let Some(toml::Value::Table(run)) = t.get_mut("run") {
        run.remove("name");
    }
    t.remove("algorithm");
    t.remove("model");
    t
}

#[test]
fn the_weighted_3m_recipes_are_the_dense_qmix_recipe_with_another_learner() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    let qmix = root.join("combat_3m_qmix.toml");
    let (base, _) = Recipe::load(&qmix, &[]).expect("qmix recipe");
    for (name, kind) in [
        ("combat_3m_cw_qmix.toml", AlgorithmKind::CwQmix),
        ("combat_3m_ow_qmix.toml", AlgorithmKind::OwQmix),
    ] {
        let path = root.join(name);
        assert_eq!(
            outside_the_learner(&path),
            outside_the_learner(&qmix),
            "{name}"
        );
        let (r, _) = Recipe::load(&path, &[]).expect(name);
        assert_eq!(r.algorithm.kind, kind, "{name}");
        assert_eq!(
            r.algorithm.wqmix_alpha, 0.5,
            "{name}: the IIE paper's alpha"
        );
        // Apart from the kind, the learner is QMIX's (the central sizes are new keys).
        let mut same = r.algorithm.clone();
        same.kind = AlgorithmKind::Qmix;
        assert_eq!(same, base.algorithm, "{name}");
        assert_eq!(
            (
                r.model.rnn_hidden,
                r.model.mixing_embed,
                r.model.hypernet_embed
            ),
            (
                base.model.rnn_hidden,
                base.model.mixing_embed,
                base.model.hypernet_embed
            ),
            "{name}"
        );
        assert_eq!(
            (r.model.central_rnn_hidden, r.model.central_mixing_embed),
            (64, 256)
        );
    }
}

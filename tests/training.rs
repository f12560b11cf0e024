//! End to end on the reference env: train, log, checkpoint, evaluate, and resume.

use std::path::{Path, PathBuf};

use iie::commands;
use iie::metrics::read_csv;
use iie::recipe::Recipe;
use iie::train::Trainer;

mod common;
use common::{quiet, seeded_metrics};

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
name = "e2e"
seed = 5
t_max = 2400
test_interval = 600
test_episodes = 4
checkpoint_interval = 700
"#;

fn trainer(runs: &Path, overrides: &[&str]) -> Trainer {
    let mut set: Vec<String> = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(overrides.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::parse("test.toml", RECIPE, &set).expect("recipe parses");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

#[test]
fn short_run_writes_logs_checkpoints_and_evaluates() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir: PathBuf = trainer(tmp.path(), &[]).run(&quiet(None)).expect("run");
    assert!(dir.starts_with(tmp.path().join("e2e")));
    for f in [
        "recipe.toml",
        "metrics.csv",
        "metrics.jsonl",
        "checkpoints/latest",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let tb: Vec<_> = std::fs::read_dir(dir.join("tb")).expect("tb dir").collect();
    assert_eq!(tb.len(), 1);
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("csv");
    // Tests at t=0, then every 600 steps, then a final one at t_max.
    assert!(rows.len() >= 5, "{} rows", rows.len());
    let col = |n: &str| header.iter().position(|h| h == n).expect("column");
    let last = rows.last().expect("a row");
    assert!(last[col("t_env")] >= 2400.0);
    assert!(last[col("loss")].is_finite() && last[col("grad_norm")].is_finite());
    assert!((last[col("epsilon")] - 0.05).abs() < 1e-9);
    assert!((0.0..=1.0).contains(&last[col("test_win_rate")]));
    let jsonl = std::fs::read_to_string(dir.join("metrics.jsonl")).expect("jsonl");
    assert_eq!(jsonl.lines().count(), rows.len());
    // The env's declared metric (predator-prey: prey_left per step), as episode means.
    let prey_left = rows[1][col("env_prey_left")];
    assert!(
        (0.0..=1.0).contains(&prey_left),
        "training episodes: {prey_left}"
    );
    assert!(last[col("test_env_prey_left")].is_finite());
    assert!(jsonl.contains("\"env_prey_left\":"), "jsonl carries it too");

    let report = commands::eval(&dir, 3, None).expect("eval");
    assert_eq!(report.episodes, 3);
    assert!((0.0..=1.0).contains(&report.win_rate));
    let replay = tmp.path().join("replay.html");
    commands::eval(&dir, 1, Some(&replay)).expect("eval with replay");
    let page = std::fs::read_to_string(&replay).expect("replay written");
    assert!(page.contains("<svg"), "replay embeds frames");
}

#[test]
fn resumed_run_matches_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let full = trainer(&tmp.path().join("a"), &[])
        .run(&quiet(None))
        .expect("full run");
    // Crash after the second checkpoint (~1400) and after rows past it were logged.
    let crashed = trainer(&tmp.path().join("b"), &[])
        .run(&quiet(Some(1900)))
        .expect("crashed run");
    let before = seeded_metrics(&crashed).len();
    let resumed = Trainer::resume(&crashed).expect("resume");
    assert!(
        resumed.state.t_env < 1900,
        "resumes from the last checkpoint, not the crash point"
    );
    resumed.run(&quiet(None)).expect("resumed run");
    let (a, b) = (seeded_metrics(&full), seeded_metrics(&crashed));
    assert!(before < b.len());
    assert_eq!(a, b, "resumed metrics differ from the uninterrupted run");
}

#[test]
fn a_finished_run_extends_to_a_larger_t_max() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = trainer(tmp.path(), &["run.t_max=1200"])
        .run(&quiet(None))
        .expect("short run");
    let rows_before = seeded_metrics(&dir).len();
    let recipe_before = std::fs::read_to_string(dir.join("recipe.toml")).expect("recipe");
    // A budget the run has already reached is refused, and the recipe is left as it was.
    let err = Trainer::resume_with(&dir, Some(1000))
        .expect_err("t_max below t_env is refused")
        .to_string();
    assert!(
        err.contains("--t-max 1000") && err.contains("t_env"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("recipe.toml")).expect("recipe"),
        recipe_before
    );
    // Plain resume of a finished run has nothing to do.
    let again = Trainer::resume(&dir).expect("resume");
    assert!(again.state.t_env >= 1200);
    assert!(again.is_finished());
    drop(again);
    let extended = Trainer::resume_with(&dir, Some(2400)).expect("extend");
    assert_eq!(extended.recipe.run.t_max, 2400);
    extended.run(&quiet(None)).expect("extended run");
    let (recipe, _) = Recipe::load(&dir.join("recipe.toml"), &[]).expect("recipe reloads");
    assert_eq!(recipe.run.t_max, 2400, "the new budget is recorded");
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("csv");
    let t = header
        .iter()
        .position(|h| h == "t_env")
        .expect("t_env column");
    assert!(rows.len() > rows_before, "the extension logs new rows");
    assert!(rows.last().expect("a row")[t] >= 2400.0);
    assert!(
        rows.windows(2).all(|w| w[0][t] <= w[1][t]),
        "t_env keeps increasing across the extension"
    );
}

/// The shipped predator-prey IIE recipe, shrunk: imagination starts at 200 steps, the GPT trains
/// every other s0 episode, checkpoints every 400 steps.
fn iie_trainer(runs: &Path, extra: &[&str]) -> Trainer {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_iie.toml");
    let mut set: Vec<String> = [
        format!("run.runs_dir={:?}", runs.display().to_string()),
        "run.t_max=1300".into(),
        "run.test_interval=300".into(),
        "run.test_episodes=2".into(),
        "run.checkpoint_interval=400".into(),
        "env.episode_limit=15".into(),
        "replay.batch_size=8".into(),
        "iie.alpha={ pretrain_steps = 200, anneal_steps = 200, start = 1.0, end = 0.3 }".into(),
        "iie.imagination={ layers = 1, heads = 2, embed = 16, obs_hidden = 16 }".into(),
        "iie.max_projection_rms=10.0".into(),
        "iie.epochs=2".into(),
        "iie.segment_batch=2".into(),
        "iie.train_batch_size=4".into(),
    ]
    .into();
    set.extend(extra.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::load(&path, &set).expect("recipe loads");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

#[test]
fn resumed_iie_run_matches_an_uninterrupted_one() {
    resumed_iie_run_matches(&[], "iie_store_size");
}

/// CVAE-GAN's networks, optimizers and loss window are checkpointed too.
#[test]
fn resumed_cvae_gan_run_matches_an_uninterrupted_one() {
    resumed_iie_run_matches(&["iie.returning=\"cvae_gan\""], "iie_cvae_reconstruction");
}

#[test]
fn resumed_cg_diffusion_run_matches_an_uninterrupted_one() {
    resumed_iie_run_matches(
        &[
            "iie.returning=\"cg_diffusion\"",
            "iie.cg_diffusion={ steps = 10, hidden = [32, 32] }",
        ],
        "iie_diffusion_loss",
    );
}

/// The GC-policy's network, Adam state, archive, step counter and window are checkpointed too.
#[test]
fn resumed_gc_policy_run_matches_an_uninterrupted_one() {
    resumed_iie_run_matches(
        &[
            "iie.returning=\"gc_policy\"",
            "iie.gc_policy={ hidden = [32, 32], batch_size = 32 }",
        ],
        "iie_gc_loss",
    );
}

/// Crash at 1000 steps, resume from the checkpoint before, and compare every seeded metric
/// (`column` must be among them) with an uninterrupted run.
fn resumed_iie_run_matches(extra: &[&str], column: &str) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let full = iie_trainer(&tmp.path().join("a"), extra)
        .run(&quiet(None))
        .expect("full run");
    let crashed = iie_trainer(&tmp.path().join("b"), extra)
        .run(&quiet(Some(1000)))
        .expect("crashed run");
    let resumed = Trainer::resume(&crashed).expect("IIE runs resume");
    let at = resumed.state.t_env;
    assert!((400..1000).contains(&at), "resumes from a checkpoint: {at}");
    assert!(
        resumed.source.columns().iter().any(|c| c == column),
        "resumes as IIE (its {column} is compared with the full run's below)"
    );
    resumed.run(&quiet(None)).expect("resumed run");
    let (a, b) = (seeded_metrics(&full), seeded_metrics(&crashed));
    let col = |rows: &[Vec<String>], name: &str| -> Vec<String> {
        rows.iter()
            .flat_map(|r| r.iter().filter(|c| c.starts_with(&format!("{name}="))))
            .cloned()
            .collect()
    };
    // The comparison must cover imagined starts after the resume point, or it proves little.
    let imagined: f64 = col(&a, "iie_imagined_share")
        .iter()
        .filter_map(|c| c.split('=').nth(1)?.parse::<f64>().ok())
        .filter(|v| v.is_finite())
        .sum();
    assert!(imagined > 0.0, "some episodes started from imagination");
    assert_eq!(a.len(), b.len(), "same number of rows");
    // Equal up to the last bits of a float reduction (libtorch's summation order can differ
    // between thread pools: one q_taken_mean differed by 3e-17 in one run).
    let close = |x: &str, y: &str| -> bool {
        let (kx, vx) = x.split_once('=').unwrap_or((x, ""));
        let (ky, vy) = y.split_once('=').unwrap_or((y, ""));
        kx == ky
            && match (vx.parse::<f64>(), vy.parse::<f64>()) {
                (Ok(p), Ok(q)) => {
                    (p.is_nan() && q.is_nan()) || (p - q).abs() <= 1e-12 * p.abs().max(1.0)
                }
                _ => vx == vy,
            }
    };
    for (ra, rb) in a.iter().zip(&b) {
        assert!(
            ra.len() == rb.len() && ra.iter().zip(rb).all(|(x, y)| close(x, y)),
            "resumed IIE metrics differ from the uninterrupted run:\n{ra:?}\n{rb:?}"
        );
    }
}

#[test]
fn vdn_trains_and_changing_the_seed_changes_the_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let short = ["run.t_max=900", "algorithm.kind=\"vdn\""];
    let a = trainer(tmp.path(), &short)
        .run(&quiet(None))
        .expect("run a");
    let b = trainer(tmp.path(), &[short[0], short[1], "run.seed=6"])
        .run(&quiet(None))
        .expect("run b");
    assert_ne!(seeded_metrics(&a), seeded_metrics(&b));
}

#[test]
fn background_gpt_training_gives_the_same_run_as_inline_training() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let run = |background: bool| {
        let runs = tmp.path().join(format!("background_{background}"));
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_iie.toml");
        let set: Vec<String> = [
            format!("run.runs_dir={:?}", runs.display().to_string()),
            "run.t_max=900".into(),
            "run.test_interval=300".into(),
            "run.test_episodes=2".into(),
            "run.checkpoint_interval=0".into(),
            "env.episode_limit=15".into(),
            "replay.batch_size=8".into(),
            "iie.alpha={ pretrain_steps = 200, anneal_steps = 200, start = 1.0, end = 0.3 }".into(),
            "iie.imagination={ layers = 1, heads = 2, embed = 16, obs_hidden = 16 }".into(),
            "iie.max_projection_rms=10.0".into(),
            "iie.epochs=2".into(),
            "iie.train_batch_size=4".into(),
            format!("iie.background_training={background}"),
        ]
        .into();
        common::train_seeded_metrics(&path, &set)
    };
    let (inline, threaded) = (run(false), run(true));
    assert!(
        common::max_logged(&inline, "iie_gpt_steps") > 0.0,
        "the GPT trained"
    );
    assert_eq!(inline, threaded, "the GPT trainer's thread changed the run");
}

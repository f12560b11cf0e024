//! End to end: a very short IIE run on the reference env starts episodes at imagined states
//! through `reset_to` once pretraining ends, and logs the IIE diagnostics.

use iie::commands;
use iie::iie_train::IIE_COLUMNS;
use iie::metrics::read_csv;
use iie::recipe::Recipe;
use iie::train::{TrainOptions, Trainer};

const RECIPE: &str = r#"
[env]
kind = "predator_prey"
grid = 5
predators = 4
prey = 2
episode_limit = 10

[algorithm]
kind = "qmix"
batch_size = 8
buffer_size = 200
target_update_episodes = 20
epsilon = { start = 1.0, finish = 0.05, anneal_steps = 500 }

[iie]
alpha = { pretrain_steps = 100, anneal_steps = 0, start = 1.0, end = 0.3 }
segments = { k = 2, lambda = 0.1 }
store_capacity = 200
imagination = { layers = 1, heads = 2, embed = 16, obs_hidden = 16 }
prompt = { hidden = [16] }
initialize = { max_projection_rms = 10.0 }
train_every = 2
train_batches = 1
train_batch_size = 4

[run]
name = "iie_e2e"
seed = 3
t_max = 800
test_interval = 200
test_episodes = 2
checkpoint_interval = 0
"#;

fn parse(runs: &std::path::Path, overrides: &[&str]) -> (Recipe, String) {
    let mut set: Vec<String> = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(overrides.iter().map(|s| s.to_string()));
    Recipe::parse("iie_test.toml", RECIPE, &set).expect("recipe parses")
}

#[test]
fn short_iie_run_starts_from_imagined_states_and_logs_diagnostics() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (recipe, resolved) = parse(tmp.path(), &[]);
    assert!(
        resolved.contains("[iie]"),
        "the resolved recipe keeps [iie]"
    );
    let trainer = Trainer::create(recipe, &resolved).expect("trainer builds");
    let dir = trainer
        .run(&TrainOptions {
            quiet: true,
            crash_at: None,
        })
        .expect("IIE run");
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("metrics.csv");
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    for c in IIE_COLUMNS {
        col(c);
    }
    let after: Vec<&Vec<f64>> = rows
        .iter()
        .filter(|r| r[col("t_env")] > 100.0 && r[col("iie_episodes")] > 0.0)
        .collect();
    assert!(!after.is_empty(), "rows after pretraining: {rows:?}");
    let imagined: f64 = after
        .iter()
        .map(|r| r[col("iie_imagined_share")] * r[col("iie_episodes")])
        .sum();
    assert!(
        imagined >= 1.0,
        "some episodes started at an imagined state via reset_to: {:?}",
        after
            .iter()
            .map(|r| IIE_COLUMNS
                .iter()
                .map(|c| (*c, r[col(c)]))
                .collect::<Vec<_>>())
            .collect::<Vec<_>>()
    );
    let first = &rows[0];
    assert_eq!(first[col("iie_alpha")], 1.0, "pretraining at t_env 0");
    let last = rows.last().expect("rows");
    assert!((last[col("iie_alpha")] - 0.3).abs() < 1e-9);
    assert!(
        last[col("iie_store_size")] > 0.0,
        "s0 episodes fed segments"
    );
    assert!(after.iter().any(
        |r| r[col("iie_imagination_loss")].is_finite() && r[col("iie_prompt_loss")].is_finite()
    ));
    assert!(
        after
            .iter()
            .any(|r| r[col("iie_projection_distance")].is_finite()
                && r[col("iie_state_error")] >= 0.0)
    );
    let latest = dir.join("checkpoints").join(
        std::fs::read_to_string(dir.join("checkpoints/latest"))
            .expect("latest")
            .trim(),
    );
    for f in [
        "iie_prompt_generator.ot",
        "iie_prompt_generator_opt.ot",
        "iie_imagination.ot",
        "iie_imagination_opt.ot",
        "iie_state.bin",
    ] {
        assert!(latest.join(f).exists(), "checkpoint lacks {f}");
    }
    let resumed = Trainer::resume(&dir).expect("IIE runs resume");
    assert!(resumed.iie.is_some());
}

#[test]
fn iie_knobs_are_validated_and_paired_recipes_match() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let e = Recipe::parse("iie_test.toml", RECIPE, &["iie.segments.k=0".into()])
        .expect_err("k = 0 is refused");
    assert_eq!(e.field, "iie.segments.k", "{e}");
    let e = Recipe::parse("iie_test.toml", RECIPE, &["iie.prompt_variant=wo_x".into()])
        .expect_err("unknown ablation");
    assert!(e.message.contains("wo_rtg"), "lists the variants: {e}");
    let (r, _) = parse(tmp.path(), &["iie.prompt_variant=rtg_only"]);
    let iie = r.iie.expect("[iie]");
    assert!(!iie.prompt_variant.ablation().influence);

    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    let load = |n: &str| Recipe::load(&root.join(n), &[]).expect(n).1;
    let (iie_text, qmix_text) = (
        load("combat_3m_sparse_iie.toml"),
        load("combat_3m_sparse_qmix.toml"),
    );
    let (iie_r, _) = Recipe::parse("iie", &iie_text, &[]).expect("iie");
    let (qmix_r, _) = Recipe::parse("qmix", &qmix_text, &[]).expect("qmix");
    assert!(iie_r.iie.is_some() && qmix_r.iie.is_none());
    assert_eq!(iie_r.algorithm, qmix_r.algorithm);
    assert_eq!(
        (iie_r.run.t_max, iie_r.run.seed),
        (qmix_r.run.t_max, qmix_r.run.seed)
    );
    let env_of = |t: &str| t.split("[algorithm]").next().map(str::to_string);
    assert_eq!(env_of(&iie_text), env_of(&qmix_text), "same [env]");
    for n in ["combat_3m_sparse_iie.toml", "predator_prey_iie.toml"] {
        let summary = commands::check(&root.join(n), &[]).expect(n);
        assert!(summary.contains("+ IIE"), "{summary}");
    }
}

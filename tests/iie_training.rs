//! End to end: a very short IIE run on the reference env starts episodes at imagined states
//! through `reset_to` once pretraining ends, and logs the IIE diagnostics.

mod common;

use common::SMALL_IIE_RECIPE;
use iie::commands;
use iie::metrics::read_csv;
use iie::models::iie::IIE_COLUMNS;
use iie::recipe::Recipe;
use iie::train::{TrainOptions, Trainer};

fn parse(runs: &std::path::Path, overrides: &[&str]) -> (Recipe, String) {
    let mut set: Vec<String> = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(overrides.iter().map(|s| s.to_string()));
    Recipe::parse("iie_test.toml", SMALL_IIE_RECIPE, &set).expect("recipe parses")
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
            ..Default::default()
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
    // The env's state summary (predator-prey: prey_left, prey_distance) at the started states
    // and in real episodes at the same timesteps.
    assert!(
        after
            .iter()
            .any(|r| r[col("iie_init_prey_left")].is_finite()
                && r[col("iie_real_prey_left_same_t")].is_finite()),
        "state summaries at initialized states"
    );
    col("iie_init_prey_distance");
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
        "iie_imagination_prompt_generator.ot",
        "iie_imagination_prompt_generator_opt.ot",
        "iie_imagination_rollout.ot",
        "iie_imagination.ot",
        "iie_imagination_opt.ot",
        "iie_state.bin",
        "manifest.json",
        "recipe.toml",
    ] {
        assert!(latest.join(f).exists(), "checkpoint lacks {f}");
    }
    let resumed = Trainer::resume(&dir).expect("IIE runs resume");
    assert!(
        resumed.source.columns().iter().any(|c| c == "iie_alpha"),
        "an IIE run resumes as IIE"
    );
}

#[test]
fn iie_knobs_are_validated_and_paired_recipes_match() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let e = Recipe::parse(
        "iie_test.toml",
        SMALL_IIE_RECIPE,
        &["iie.segments.k=0".into()],
    )
    .expect_err("k = 0 is refused");
    assert_eq!(e.field, "iie.segments.k", "{e}");
    let e = Recipe::parse(
        "iie_test.toml",
        SMALL_IIE_RECIPE,
        &["iie.prompt_variant=wo_x".into()],
    )
    .expect_err("unknown ablation");
    assert!(e.message.contains("wo_rtg"), "lists the variants: {e}");
    let (r, _) = parse(tmp.path(), &["iie.prompt_variant=rtg_only"]);
    let iie = r.iie.expect("[iie]");
    assert!(!iie.prompt_variant.ablation().influence);

    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    for n in ["combat_3m_sparse_iie.toml", "predator_prey_iie.toml"] {
        let summary = commands::check(&root.join(n), &[]).expect(n);
        assert!(summary.contains("+ IIE"), "{summary}");
    }
}

/// A recipe file's TOML table.
fn table(path: &std::path::Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Removes `run.name` (and returns the table for chaining).
fn without_name(mut t: toml::Table) -> toml::Table {
    if let Some(toml::Value::Table(run)) = t.get_mut("run") {
        run.remove("name");
    }
    t
}

#[test]
fn every_iie_recipe_has_a_qmix_twin_and_ablations_change_only_the_prompt() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes");
    let mut names: Vec<String> = std::fs::read_dir(&root)
        .expect("recipes/")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let (mut pairs, mut ablations) = (0, 0);
    for name in &names {
        if let Some(stem) = name.strip_suffix("_iie.toml") {
            let twin = format!("{stem}_qmix.toml");
            assert!(names.contains(&twin), "{name} has no QMIX twin {twin}");
            let mut iie = without_name(table(&root.join(name)));
            assert!(iie.remove("iie").is_some(), "{name} has an [iie] table");
            let qmix = without_name(table(&root.join(&twin)));
            assert_eq!(
                iie, qmix,
                "{name} and {twin} differ outside [iie] and run.name"
            );
            let (a, _) = Recipe::load(&root.join(name), &[]).expect(name);
            let (b, _) = Recipe::load(&root.join(&twin), &[]).expect(&twin);
            assert!(a.iie.is_some() && b.iie.is_none());
            assert_eq!(a.algorithm, b.algorithm);
            assert_eq!((a.run.t_max, a.run.seed), (b.run.t_max, b.run.seed));
            pairs += 1;
        } else if let Some((stem, variant)) = name
            .strip_suffix(".toml")
            .and_then(|n| n.split_once("_iie_"))
        {
            let base = format!("{stem}_iie.toml");
            assert!(names.contains(&base), "ablation {name} has no {base}");
            // a variant changes one knob: the prompt (the paper's ablations) or where
            // episodes start (`returning = "restore"`, the control)
            let strip = |mut t: toml::Table| {
                let v = match t.get_mut("iie") {
                    Some(toml::Value::Table(iie)) => ["prompt_variant", "returning"]
                        .map(|k| iie.remove(k).and_then(|v| v.as_str().map(str::to_string))),
                    _ => [None, None],
                };
                (without_name(t), v)
            };
            let (a, [prompt, init]) = strip(table(&root.join(name)));
            let (b, [base_prompt, _]) = strip(table(&root.join(&base)));
            assert_eq!(a, b, "{name} differs from {base} beyond its variant");
            if init.as_deref() == Some(variant) {
                assert_eq!(prompt, base_prompt, "{name}: only `returning` changes");
            } else {
                assert_eq!(
                    prompt.as_deref(),
                    Some(variant),
                    "{name}: prompt_variant (or returning) matches the file name"
                );
            }
            Recipe::load(&root.join(name), &[]).expect(name);
            ablations += 1;
        }
    }
    // 2m_vs_1z, 3m, 8m, 2s3z sparse; 5m_vs_6m, MMM2 dense; predator-prey.
    assert!(pairs >= 7, "{pairs} pairs");
    assert!(ablations >= 5, "{ablations} ablations");
}

/// Share of training episodes that started at a returned state, over the rows after
/// pretraining, and the run's rows.
fn returned_starts(overrides: &[&str]) -> (f64, Vec<Vec<f64>>, Vec<String>) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (recipe, resolved) = parse(tmp.path(), overrides);
    let dir = Trainer::create(recipe, &resolved)
        .expect("trainer builds")
        .run(&TrainOptions {
            quiet: true,
            ..Default::default()
        })
        .expect("run");
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("metrics.csv");
    let col = |n: &str| header.iter().position(|h| h == n).expect(n);
    let started: f64 = rows
        .iter()
        .filter(|r| r[col("iie_episodes")] > 0.0)
        .map(|r| r[col("iie_imagined_share")] * r[col("iie_episodes")])
        .sum();
    (started, rows, header)
}

#[test]
fn every_returning_method_starts_episodes_through_reset_to() {
    for method in ["restore", "bc", "cvae_gan", "cg_diffusion"] {
        let set = format!("iie.returning=\"{method}\"");
        let (started, rows, header) = returned_starts(&[&set]);
        assert!(
            started >= 1.0,
            "{method}: some episodes started at a returned state"
        );
        let col = |n: &str| header.iter().position(|h| h == n).expect(n);
        assert!(
            rows.iter()
                .any(|r| r[col("iie_init_prey_left")].is_finite()),
            "{method}: its started states are summarized"
        );
        let gpt_steps = rows.last().expect("rows")[col("iie_gpt_steps")];
        match method {
            "bc" => assert!(gpt_steps > 0.0, "bc trains the GPT"),
            _ => assert_eq!(gpt_steps, 0.0, "{method} does not train the GPT"),
        }
        let logged = |column: &str| {
            rows.iter().any(|r| {
                header
                    .iter()
                    .position(|h| h == column)
                    .is_some_and(|c| r[c].is_finite())
            })
        };
        assert_eq!(
            logged("iie_cvae_reconstruction"),
            method == "cvae_gan",
            "{method}: CVAE-GAN losses are logged exactly when it trains"
        );
        assert_eq!(
            logged("iie_diffusion_loss"),
            method == "cg_diffusion",
            "{method}: CG-diffusion losses are logged exactly when it trains"
        );
        if method == "cvae_gan" || method == "cg_diffusion" {
            // A proposed state has no path to it: no imagined steps are stitched.
            assert!(rows
                .iter()
                .all(|r| r[col("iie_imagined_len")].is_nan() || r[col("iie_imagined_len")] == 0.0));
        }
    }
}

/// GC-policy never calls `reset_to`: its policy walks from s0 to an archived goal, the
/// episode is wholly real, and it takes exactly one gradient step per training env step.
#[test]
fn gc_policy_walks_to_archived_goals_and_trains_one_step_per_env_step() {
    let (started, rows, header) = returned_starts(&[
        "iie.returning=\"gc_policy\"",
        "iie.gc_policy={ hidden = [32, 16], batch_size = 16, archive = 16 }",
    ]);
    let col = |n: &str| header.iter().position(|h| h == n).expect(n);
    assert!(started >= 1.0, "some episodes started with a walk");
    for r in &rows {
        // One gradient step per env step, except those before the first segments were stored
        // (segment_batch = 2: the first s0 episode waits for the second).
        let steps = r[col("iie_gc_grad_steps")] + r[col("iie_gc_skipped_steps")];
        assert_eq!(steps, r[col("t_env")], "{r:?}");
        assert!(r[col("iie_gc_skipped_steps")] <= 20.0);
        assert!(r[col("iie_gc_archive_size")] <= 16.0);
        let imagined = r[col("iie_imagined_len")];
        assert!(
            imagined.is_nan() || imagined == 0.0,
            "walked steps are real"
        );
    }
    let last = rows.last().expect("rows");
    assert_eq!(last[col("iie_gpt_steps")], 0.0, "the GPT is not trained");
    assert!(last[col("iie_gc_archive_size")] > 0.0);
    assert!(rows.iter().any(|r| r[col("iie_gc_loss")].is_finite()));
    assert!(rows.iter().any(|r| r[col("iie_gc_walk_len")] >= 1.0
        && r[col("iie_gc_goal_error")].is_finite()
        && r[col("iie_init_prey_left")].is_finite()));
    assert!(rows
        .iter()
        .all(|r| r[col("iie_fallback_decode_failed")] == 0.0
            || r[col("iie_fallback_decode_failed")].is_nan()));
}

/// `seeded_metrics` cells of the run `overrides` make from `recipe`.
fn seeded_run(recipe: &str, overrides: &[&str]) -> Vec<Vec<String>> {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut set: Vec<String> = vec![format!(
        "run.runs_dir={:?}",
        tmp.path().display().to_string()
    )];
    set.extend(overrides.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::parse("iie_test.toml", recipe, &set).expect("recipe parses");
    let dir = Trainer::create(recipe, &resolved)
        .expect("trainer builds")
        .run(&common::quiet(None))
        .expect("run");
    common::seeded_metrics(&dir)
}

/// The control under every IIE result: with alpha held at 1 every episode starts at s0, so
/// whatever a method trains beside the learner (the GPT, the prompt generator, a generator or
/// a goal policy) must leave the QMIX training untouched: the same episodes, losses and tests
/// as the recipe without `[iie]`, to the last digit. A difference between IIE and QMIX can then
/// only come from the starts a method returns to (on dense 5m_vs_6m this held to 20k steps).
#[test]
fn with_alpha_held_at_one_every_returning_method_trains_exactly_as_plain_qmix() {
    let qmix = seeded_run(&common::small_qmix_recipe(), &[]);
    assert!(qmix.len() >= 4, "{qmix:?}");
    for method in [
        "imagination",
        "restore",
        "bc",
        "gc_policy",
        "cvae_gan",
        "cg_diffusion",
    ] {
        let returning = format!("iie.returning={method:?}");
        let iie = seeded_run(SMALL_IIE_RECIPE, &["iie.alpha.end=1.0", &returning]);
        assert_eq!(iie.len(), qmix.len(), "{method}: rows");
        for (row, (q, i)) in qmix.iter().zip(&iie).enumerate() {
            // The IIE run logs its own columns as well; every QMIX column must agree.
            let shared: Vec<&String> = i.iter().filter(|c| !c.starts_with("iie_")).collect();
            assert_eq!(shared, q.iter().collect::<Vec<_>>(), "{method}: row {row}");
        }
    }
}

//! The tutorial's last step: a recipe trains QMIX (and IIE) on the new env, through the same
//! recipe loader and runner as `iie train`.

use std::path::{Path, PathBuf};

use iie::metrics::read_csv;
use iie::recipe::{env_kinds, Recipe};
use iie::train::{TrainOptions, Trainer};

/// Trains `recipe` for `t_max` env steps under a temp dir; the run directory and metrics rows
/// (column name -> value).
fn train(
    recipe: &str,
    t_max: u64,
    runs: &Path,
    extra: &[&str],
) -> (PathBuf, Vec<Vec<(String, f64)>>) {
    // ANCHOR: train_test
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("recipes")
        .join(recipe);
    let mut overrides = vec![
        format!("run.t_max={t_max}"),
        "run.test_interval=200".to_string(),
        format!("run.runs_dir={:?}", runs.display().to_string()),
    ];
    overrides.extend(extra.iter().map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::load(&path, &overrides).expect("the recipe loads");
    let dir = Trainer::create(recipe, &resolved)
        .expect("the run builds")
        .run(&TrainOptions {
            quiet: true,
            crash_at: None,
            ..Default::default()
        })
        .expect("the run finishes");
    // ANCHOR_END: train_test
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("metrics.csv");
    let rows = rows
        .into_iter()
        .map(|r| header.iter().cloned().zip(r).collect())
        .collect();
    (dir, rows)
}

fn column(row: &[(String, f64)], name: &str) -> f64 {
    row.iter()
        .find(|(h, _)| h == name)
        .map_or(f64::NAN, |(_, v)| *v)
}

#[test]
fn the_kind_is_registered_once_the_crate_is_linked() {
    std::hint::black_box(iie_book_tutorial::RendezvousConfig::default());
    iie::registry::register(iie::registry::Adapter {
        kind: "rendezvous",
        about: "the tutorial env",
        example: "agents = 3",
        bench: None,
    });
    assert!(env_kinds().contains(&"rendezvous".to_string()));
    let e = Recipe::parse(
        "r.toml",
        "[env]\nkind = \"rendezvous\"\nagentz = 3\n[algorithm]\nkind = \"qmix\"\n",
        &[],
    )
    .unwrap_err();
    assert_eq!(e.field, "env.agentz", "{e}");
}

#[test]
fn a_short_qmix_recipe_trains_on_rendezvous() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (dir, rows) = train("rendezvous_qmix.toml", 600, tmp.path(), &[]);
    assert!(dir.join("checkpoints/latest").exists());
    // A test phase at t_env 0, every 200 steps, and one at the end.
    assert!(rows.len() >= 4, "{} metrics rows", rows.len());
    let last = rows.last().expect("rows");
    assert!(column(last, "t_env") >= 600.0);
    assert!(column(last, "updates") > 0.0, "the learner trained");
    assert!(column(last, "loss").is_finite());
    // Same recipe and seed, same run.
    let (_, again) = train("rendezvous_qmix.toml", 600, tmp.path(), &[]);
    let seeded = |rows: &[Vec<(String, f64)>]| {
        rows.iter()
            .map(|r| column(r, "test_return_mean"))
            .collect::<Vec<_>>()
    };
    assert_eq!(seeded(&rows), seeded(&again));
}

#[test]
fn the_iie_recipe_starts_episodes_at_imagined_states() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // Imagination from step 200 on, for every episode (alpha 0).
    let (_, rows) = train(
        "rendezvous_iie.toml",
        800,
        tmp.path(),
        &[
            "iie.alpha.pretrain_steps=200",
            "iie.alpha.anneal_steps=0",
            "iie.alpha.end=0.0",
        ],
    );
    let share: Vec<f64> = rows
        .iter()
        .map(|r| column(r, "iie_imagined_share"))
        .collect();
    assert!(
        share.iter().any(|&s| s > 0.0),
        "no episode began at an imagined state: iie_imagined_share per row {share:?}"
    );
}

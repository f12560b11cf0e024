//! End to end: `iie returned` reads IIE runs at their checkpoints, plays episodes from the
//! states their returning methods give, embeds those states with t-SNE and writes the tables
//! and pictures, without changing the runs; the same command gives the same embedding.
//! (Restore and GC-policy return to real states; a 300-step imagination model's states are
//! mostly terminal here, so it would only test the fallback.)

mod common;

use std::path::{Path, PathBuf};

use common::{iie, text, SMALL_IIE_RECIPE};
use iie::recipe::Recipe;
use iie::train::{TrainOptions, Trainer};

/// The shared small IIE recipe, shorter: 300 env steps, one test phase at the end.
const OVERRIDES: [&str; 4] = [
    "run.name=\"returned_e2e\"",
    "run.seed=5",
    "run.t_max=300",
    "run.test_interval=300",
];

fn train(runs: &Path, recipe: &str, overrides: &[&str]) -> PathBuf {
    let mut set = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(OVERRIDES.iter().chain(overrides).map(|s| s.to_string()));
    let (recipe, resolved) = Recipe::parse("returned_test.toml", recipe, &set).expect("parses");
    Trainer::create(recipe, &resolved)
        .expect("builds")
        .run(&TrainOptions {
            quiet: true,
            ..Default::default()
        })
        .expect("runs")
}

/// Every file under `dir` with its bytes, sorted by path.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("read_dir") {
            let p = entry.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let bytes = std::fs::read(&p).expect("read");
                out.push((p, bytes));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn returned_states_are_embedded_per_method_and_the_runs_are_left_as_they_were() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let walked = train(
        &tmp.path().join("a"),
        SMALL_IIE_RECIPE,
        &["iie.returning=\"gc_policy\""],
    );
    let restored = train(
        &tmp.path().join("b"),
        SMALL_IIE_RECIPE,
        &["iie.returning=\"restore\""],
    );
    let before = (snapshot(&walked), snapshot(&restored));
    let out = tmp.path().join("returned");
    let args = |out: &Path| {
        vec![
            "returned".to_string(),
            walked.display().to_string(),
            restored.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--episodes".into(),
            "15".into(),
            "--perplexity".into(),
            "5".into(),
            "--epochs".into(),
            "300".into(),
        ]
    };
    let argv = args(&out);
    let o = iie(
        &argv.iter().map(String::as_str).collect::<Vec<_>>(),
        tmp.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(before, (snapshot(&walked), snapshot(&restored)));

    let states = std::fs::read_to_string(out.join("returned_states.csv")).expect("states");
    let lines: Vec<&str> = states.lines().collect();
    assert_eq!(lines.len(), 1 + 30, "a header and 15 episodes per run");
    assert!(lines[0].starts_with("run,label,method,t_env,start,explored_return,state_0,"));
    let column = |name: &str| {
        let k = lines[0].split(',').position(|h| h == name).expect(name);
        lines[1..]
            .iter()
            .map(move |l| l.split(',').nth(k).expect("cell").to_string())
            .collect::<Vec<_>>()
    };
    let methods = column("method");
    assert_eq!(methods.iter().filter(|m| *m == "gc_policy").count(), 15);
    assert_eq!(methods.iter().filter(|m| *m == "restore").count(), 15);
    assert!(
        column("t_env").iter().all(|t| t == "300"),
        "read at the final checkpoint"
    );
    // A restored prefix ends before the returned state: it starts past step 0.
    // A walk that used up its episode is a `terminal` fallback, never a return: every walk
    // stopped at least one step before the episode limit (10).
    for (m, s) in methods.iter().zip(column("start")) {
        let s: usize = s.parse().expect("start");
        assert!(s > 0, "{m}: start {s}");
        if m == "gc_policy" {
            assert!(s < 10, "gc_policy: start {s}");
        }
    }
    let tsne = std::fs::read_to_string(out.join("tsne.csv")).expect("tsne");
    let coords: Vec<(f64, f64)> = tsne
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.rsplitn(3, ',').collect();
            (c[1].parse().expect("x"), c[0].parse().expect("y"))
        })
        .collect();
    assert_eq!(coords.len(), 30);
    assert!(coords.iter().all(|(x, y)| x.is_finite() && y.is_finite()));
    let spread = coords.iter().map(|c| c.0).fold(f64::NEG_INFINITY, f64::max)
        - coords.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
    assert!(spread > 0.0, "the points are spread out");
    for png in ["tsne_by_method.png", "tsne_by_return.png"] {
        let bytes = std::fs::read(out.join(png)).expect(png);
        assert!(bytes.starts_with(b"\x89PNG"), "{png} is a PNG");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).expect("summary");
    assert!(summary.contains("| gc_policy |") && summary.contains("| restore |"));
    for scratch in [".scratch-0", ".scratch-1"] {
        assert!(!out.join(scratch).exists(), "{scratch} is removed");
    }

    // The same command and seed again: the same episodes and embedding.
    let again = tmp.path().join("again");
    let argv = args(&again);
    let o = iie(
        &argv.iter().map(String::as_str).collect::<Vec<_>>(),
        tmp.path(),
    );
    assert!(o.status.success(), "{}", text(&o));
    for file in ["returned_states.csv", "tsne.csv"] {
        assert_eq!(
            std::fs::read(out.join(file)).expect(file),
            std::fs::read(again.join(file)).expect(file),
            "{file} is reproducible"
        );
    }
}

#[test]
fn a_run_without_a_returning_method_is_refused_by_name() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let plain = train(&tmp.path().join("q"), &common::small_qmix_recipe(), &[]);
    let plain_str = plain.display().to_string();
    let o = iie(
        &[
            "returned",
            &plain_str,
            "--episodes",
            "5",
            "--perplexity",
            "1",
        ],
        tmp.path(),
    );
    assert!(!o.status.success());
    let msg = text(&o);
    assert!(
        msg.contains(&plain_str) && msg.contains("no [iie] table"),
        "{msg}"
    );
    // Settings the embedding cannot use are refused before anything is played.
    let o = iie(&["returned", &plain_str, "--episodes", "5"], tmp.path());
    assert!(
        text(&o).contains("needs at least 91 points, got 5"),
        "{}",
        text(&o)
    );
    let o = iie(&["returned", &plain_str, "--episodes", "0"], tmp.path());
    assert!(
        text(&o).contains("--episodes must be at least 1"),
        "{}",
        text(&o)
    );
}

#[test]
fn a_run_being_trained_is_not_read_and_a_run_without_a_lock_file_gets_none() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let run = train(
        &tmp.path().join("r"),
        SMALL_IIE_RECIPE,
        &["iie.returning=\"restore\""],
    );
    let run_str = run.display().to_string();
    let args = [
        "returned",
        &run_str,
        "--episodes",
        "12",
        "--perplexity",
        "3",
        "--epochs",
        "50",
    ];
    {
        let _trainer = iie::run_dir::lock(&run).expect("lock");
        let o = iie(&args, tmp.path());
        assert!(!o.status.success());
        assert!(text(&o).contains("is writing this run"), "{}", text(&o));
    }
    std::fs::remove_file(run.join(iie::run_dir::LOCK_FILE)).expect("rm .lock");
    let o = iie(&args, tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        !run.join(iie::run_dir::LOCK_FILE).exists(),
        "a reader creates no lock file"
    );
}

#[test]
fn a_run_opened_read_only_refuses_to_train_or_checkpoint() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let run = train(
        &tmp.path().join("r"),
        SMALL_IIE_RECIPE,
        &["iie.returning=\"restore\""],
    );
    let scratch = tmp.path().join("scratch");
    let mut reader = Trainer::open_read_only(&run, &scratch).expect("opens");
    let err = reader.checkpoint().expect_err("read-only").to_string();
    assert!(err.contains("opened read-only"), "{err}");
    let err = reader
        .run(&TrainOptions::default())
        .expect_err("read-only")
        .to_string();
    assert!(err.contains("opened read-only"), "{err}");
}

//! The issue-21 probes at the process level, through the `iie` binary: exit codes, what
//! stderr says, a second writer racing a live run, and kill -9 followed by resume.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{iie, stderr};

fn recipe() -> String {
    common::predator_prey_recipe(
        "",
        "name = \"cli\"\nseed = 1\nt_max = 400\ntest_interval = 200\ntest_episodes = 2\n\
         checkpoint_interval = 50",
    )
}

fn write_recipe(dir: &Path) -> PathBuf {
    let path = dir.join("cli.toml");
    std::fs::write(&path, recipe()).expect("recipe written");
    path
}

/// `iie resume DIR --t-max T`, which must succeed.
fn resume_to(dir: &Path, t_max: &str, cwd: &Path) {
    let dir = dir.to_str().expect("utf-8 path");
    let o = iie(&["resume", dir, "--quiet", "--t-max", t_max], cwd);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn run_dirs(cwd: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(cwd.join("runs/cli"))
        .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect())
        .unwrap_or_default()
}

#[test]
fn a_blown_up_run_exits_non_zero_with_one_line_naming_where() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = write_recipe(tmp.path());
    let recipe = recipe.to_str().unwrap();
    let o = iie(
        &["train", recipe, "--quiet", "--set", "algorithm.lr=1e30"],
        tmp.path(),
    );
    assert!(!o.status.success(), "exit 0 on a NaN run");
    let err = stderr(&o);
    let line = err
        .lines()
        .find(|l| l.starts_with("error:"))
        .expect("an error line");
    assert!(
        line.contains("not finite") && line.contains("at t_env"),
        "{err}"
    );
    let o = iie(&["check", recipe, "--set", "algorithm.lr=nan"], tmp.path());
    assert!(!o.status.success());
    assert!(stderr(&o).contains("algorithm.lr"), "{}", stderr(&o));
    let o = iie(
        &["check", recipe, "--set", "model.rnn_hidden=65536"],
        tmp.path(),
    );
    assert!(
        !o.status.success(),
        "iie check passed a learner that cannot fit"
    );
    assert!(stderr(&o).contains("GiB"), "{}", stderr(&o));
}

#[test]
fn a_live_run_refuses_a_second_writer_and_resumes_after_kill_9() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = write_recipe(tmp.path());
    let mut live = Command::new(env!("CARGO_BIN_EXE_iie"))
        .args(["train", recipe.to_str().unwrap(), "--quiet"])
        .args(["--set", "run.t_max=100000000"])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("train starts");
    // Wait for the first checkpoint of the live run.
    let started = Instant::now();
    let dir = loop {
        let found = run_dirs(tmp.path())
            .into_iter()
            .find(|d| d.join("checkpoints/latest").exists());
        if let Some(d) = found {
            break d;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no checkpoint in 2 minutes"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let o = iie(&["resume", dir.to_str().unwrap(), "--quiet"], tmp.path());
    assert!(!o.status.success(), "a second writer was let in");
    assert!(stderr(&o).contains("another iie process"), "{}", stderr(&o));
    live.kill().expect("kill -9");
    live.wait().expect("reaped");
    // Once the writer is gone the run resumes from its last checkpoint and finishes.
    let ckpt = dir.join("checkpoints").join(
        std::fs::read_to_string(dir.join("checkpoints/latest"))
            .unwrap()
            .trim(),
    );
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ckpt.join("state.json")).unwrap()).unwrap();
    let t_env = state["t_env"].as_u64().unwrap();
    let t_max = (t_env + 100).to_string();
    resume_to(&dir, &t_max, tmp.path());
    let o = iie(
        &["eval", dir.to_str().unwrap(), "--episodes", "2"],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn resuming_a_finished_run_says_so_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = write_recipe(tmp.path());
    let o = iie(&["train", recipe.to_str().unwrap(), "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = run_dirs(tmp.path()).pop().expect("a run dir");
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let o = iie(&["resume", dir.to_str().unwrap(), "--quiet"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("nothing to do"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(dir.join("metrics.csv")).unwrap(),
        metrics
    );
    // The finished run also reports.
    let o = iie(&["report", "runs", "--out", "report"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let table = std::fs::read_to_string(tmp.path().join("report/report.md")).unwrap();
    assert!(table.contains("| cli | 1 |"), "{table}");
    assert!(tmp.path().join("report/test_win_rate.png").exists());
}

#[test]
fn a_run_that_never_fills_a_batch_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = write_recipe(tmp.path());
    let o = iie(
        &[
            "train",
            recipe.to_str().unwrap(),
            "--quiet",
            "--set",
            "replay.batch_size=100",
            "--set",
            "run.t_max=100",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("no update ran"), "{}", stderr(&o));
}

#[test]
fn sigterm_checkpoints_and_exits_with_the_resume_code() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = write_recipe(tmp.path());
    let live = Command::new(env!("CARGO_BIN_EXE_iie"))
        .args(["train", recipe.to_str().unwrap(), "--quiet"])
        .args([
            "--set",
            "run.t_max=100000000",
            "--set",
            "run.checkpoint_interval=0",
        ])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("train starts");
    // Wait until it trains (the first metrics row is written at t_env 0), then a bit more.
    let started = Instant::now();
    while !run_dirs(tmp.path())
        .iter()
        .any(|d| d.join("metrics.csv").exists())
    {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "never started"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-TERM", &live.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(killed.success());
    let out = live.wait_with_output().expect("exits");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(75), "{err}");
    assert!(
        err.contains("stopped by a signal") && err.contains("iie resume"),
        "{err}"
    );
    // With checkpoint_interval = 0 the only checkpoint is the one the signal wrote.
    let dir = run_dirs(tmp.path()).pop().expect("run dir");
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).expect("a checkpoint");
    let t_env: u64 = latest.trim().parse().expect("a step");
    assert!(t_env > 0);
    let t_max = (t_env + 50).to_string();
    resume_to(&dir, &t_max, tmp.path());
}

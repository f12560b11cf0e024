//! `run.learner_threads = 2`: the target networks' forward runs on a second thread during each
//! update. The run must be the same run, bit for bit, as on one thread.

use std::path::Path;

use iie::recipe::Recipe;

mod common;

use common::train_seeded_metrics;

#[test]
fn a_second_learner_thread_changes_nothing_in_the_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_qmix.toml");
    let run = |threads: usize| {
        let set: Vec<String> = [
            format!("run.runs_dir={:?}", tmp.path().display().to_string()),
            format!("run.name=\"t{threads}\""),
            format!("run.learner_threads={threads}"),
            "run.t_max=1500".into(),
            "run.test_interval=500".into(),
            "run.test_episodes=2".into(),
            "run.checkpoint_interval=0".into(),
            "replay.batch_size=8".into(),
        ]
        .into();
        train_seeded_metrics(&path, &set)
    };
    let (one, two) = (run(1), run(2));
    assert!(
        common::max_logged(&one, "updates") > 0.0,
        "the learner updated"
    );
    assert_eq!(one, two, "a second learner thread changed the run");
}

#[test]
fn learner_threads_is_validated() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_qmix.toml");
    for bad in ["run.learner_threads=0", "run.learner_threads=3"] {
        let e = Recipe::load(&path, &[bad.into()]).expect_err(bad);
        assert_eq!(e.field, "run.learner_threads", "{e}");
        assert!(e.message.contains("1 or 2"), "{e}");
    }
}

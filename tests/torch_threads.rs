//! `run.torch_threads`: a run on two libtorch threads (its imagination model's training thread
//! included) is still the same run when repeated. Its own test binary: the thread count is
//! process-wide, and the bit-for-bit tests elsewhere run on one thread beside each other.

use std::path::Path;

use iie::recipe::Recipe;
use iie::train::Trainer;

mod common;

use common::{quiet, seeded_metrics};

#[test]
fn a_run_on_two_torch_threads_repeats_exactly() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_iie.toml");
    let run = |name: &str| {
        let set: Vec<String> = [
            format!("run.runs_dir={:?}", tmp.path().display().to_string()),
            format!("run.name={name:?}"),
            "run.torch_threads=2".into(),
            "run.t_max=900".into(),
            "run.test_interval=300".into(),
            "run.test_episodes=2".into(),
            "run.checkpoint_interval=0".into(),
            "env.episode_limit=15".into(),
            "replay.batch_size=8".into(),
            "iie.alpha={ pretrain_steps = 200, anneal_steps = 200, start = 1.0, end = 0.3 }".into(),
            // wide enough that libtorch splits its matmuls and sums over both threads
            "iie.imagination={ layers = 2, heads = 4, embed = 64, obs_hidden = 64 }".into(),
            "iie.max_projection_rms=10.0".into(),
            "iie.epochs=2".into(),
            "iie.train_batch_size=8".into(),
            "iie.background_training=true".into(),
        ]
        .into();
        let (recipe, resolved) = Recipe::load(&path, &set).expect("recipe loads");
        assert!(resolved.contains("torch_threads = 2"), "{resolved}");
        let dir = Trainer::create(recipe, &resolved)
            .expect("trainer builds")
            .run(&quiet(None))
            .expect("run");
        assert_eq!(tch::get_num_threads(), 2, "the run's count is in force");
        seeded_metrics(&dir)
    };
    let (a, b) = (run("a"), run("b"));
    assert!(
        common::max_logged(&a, "iie_gpt_steps") > 0.0,
        "the GPT trained"
    );
    assert_eq!(a, b, "two threads changed the run between repeats");
}

#[test]
fn torch_threads_is_validated() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_qmix.toml");
    for bad in ["run.torch_threads=0", "run.torch_threads=1000"] {
        let e = Recipe::load(&path, &[bad.into()]).expect_err(bad);
        assert_eq!(e.field, "run.torch_threads", "{e}");
        assert!(e.message.contains("1..=256"), "{e}");
    }
}

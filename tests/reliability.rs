//! Runs that cannot be silently ruined (issue 21): the probes that used to exit 0 with a ruined
//! run, or panic, replayed against the reference env; each must now fail loudly with a message
//! that names what is wrong, and keep what was already written.

use std::path::{Path, PathBuf};

use iie::checkpoint;
use iie::metrics::read_csv;
use iie::recipe::Recipe;
use iie::train::Trainer;

mod common;

use common::quiet;

fn qmix() -> String {
    common::predator_prey_recipe(
        "epsilon = { start = 1.0, finish = 0.05, anneal_steps = 500 }",
        "name = \"reliability\"\nseed = 3\nt_max = 600\ntest_interval = 200\ntest_episodes = 2\n\
         checkpoint_interval = 40",
    )
}

fn parse(runs: &Path, overrides: &[&str]) -> Result<(Recipe, String), iie::recipe::RecipeError> {
    parse_text(&qmix(), runs, overrides)
}

fn parse_text(
    text: &str,
    runs: &Path,
    overrides: &[&str],
) -> Result<(Recipe, String), iie::recipe::RecipeError> {
    let mut set: Vec<String> = vec![format!("run.runs_dir={:?}", runs.display().to_string())];
    set.extend(overrides.iter().map(|s| s.to_string()));
    Recipe::parse("reliability.toml", text, &set)
}

fn trainer(runs: &Path, overrides: &[&str]) -> Trainer {
    let (recipe, resolved) = parse(runs, overrides).expect("recipe parses");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

/// A run stopped (as if killed) at `at`, with its checkpoints.
fn crashed_run(runs: &Path, at: u64) -> PathBuf {
    trainer(runs, &[]).run(&quiet(Some(at))).expect("runs")
}

#[test]
fn a_blown_up_run_stops_with_an_error_and_keeps_its_last_good_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let t = trainer(tmp.path(), &["algorithm.lr=1e30"]);
    let dir = t.dir.clone();
    let err = t
        .run(&quiet(None))
        .expect_err("lr = 1e30 must not finish")
        .to_string();
    assert!(err.contains("not finite"), "{err}");
    assert!(err.contains("at t_env"), "{err}");
    assert!(err.contains("last good checkpoint"), "{err}");
    // What is on disk is good: it resumes (and blows up again, loudly).
    let ckpt = checkpoint::latest(&dir)
        .unwrap()
        .expect("a checkpoint before the blow-up");
    let resumed = Trainer::resume(&dir).expect("the kept checkpoint is finite");
    assert_eq!(resumed.learner.first_non_finite_parameter(), None);
    assert!(resumed.run(&quiet(None)).is_err());
    assert!(ckpt.is_dir(), "the good checkpoint was not replaced");
}

#[test]
fn non_finite_and_out_of_range_numbers_are_refused_before_a_run_starts() {
    let tmp = tempfile::tempdir().unwrap();
    for (set, field) in [
        ("algorithm.lr=nan", "algorithm.lr"),
        ("algorithm.lr=inf", "algorithm.lr"),
        ("algorithm.grad_clip=nan", "algorithm.grad_clip"),
        ("algorithm.grad_clip=-1.0", "algorithm.grad_clip"),
        ("algorithm.rms_eps=-1.0", "algorithm.rms_eps"),
        ("algorithm.rms_alpha=5.0", "algorithm.rms_alpha"),
    ] {
        let e = parse(tmp.path(), &[set]).expect_err(set);
        assert_eq!(e.field, field, "{set}: {e}");
    }
}

#[test]
fn sizes_that_cannot_fit_fail_cleanly_and_leave_no_run_dir() {
    let tmp = tempfile::tempdir().unwrap();
    let (recipe, resolved) = parse(tmp.path(), &["model.rnn_hidden=65536"]).unwrap();
    let err = Trainer::create(recipe, &resolved).unwrap_err().to_string();
    assert!(err.contains("rnn_hidden") && err.contains("GiB"), "{err}");
    let left: Vec<_> = std::fs::read_dir(tmp.path().join("reliability"))
        .map(|d| d.filter_map(Result::ok).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "orphan run dirs: {left:?}");
}

#[test]
fn a_second_writer_of_a_run_is_refused_while_the_first_lives() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let first = Trainer::resume(&dir).expect("resumes");
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("another iie process"), "{err}");
    drop(first);
    assert!(
        Trainer::resume(&dir).is_ok(),
        "the lock goes with its holder"
    );
}

#[test]
fn runs_created_in_the_same_second_do_not_share_a_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let a = trainer(tmp.path(), &[]);
    let b = trainer(tmp.path(), &[]);
    assert_ne!(a.dir, b.dir);
}

#[test]
fn run_names_that_escape_runs_dir_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["\"../../x\"", "\"/tmp/x\"", "\"a/b\""] {
        let set = format!("run.name={name}");
        let e = parse(tmp.path(), &[&set]).expect_err(&set);
        assert_eq!(e.field, "run.name", "{e}");
    }
}

#[test]
fn iie_overrides_on_a_recipe_without_iie_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let e = parse(tmp.path(), &["iie.epochs=2"]).expect_err("turns IIE on silently");
    assert_eq!(e.field, "iie.epochs");
    assert!(e.message.contains("no [iie] table"), "{e}");
}

fn corrupt(path: &Path) {
    let len = std::fs::metadata(path).expect("file exists").len();
    std::fs::write(path, vec![0u8; len as usize]).expect("file rewritten");
}

#[test]
fn a_damaged_latest_checkpoint_falls_back_to_the_previous_one_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let newest = checkpoint::latest(&dir).unwrap().unwrap();
    let newest_t = checkpoint::read_state(&newest).unwrap().t_env;
    corrupt(&newest.join("replay.bin"));
    let resumed = Trainer::resume(&dir).expect("the previous checkpoint is good");
    assert!(
        resumed.state.t_env < newest_t,
        "resumed from the older checkpoint"
    );
    let warnings = resumed.resume_warnings.join("\n");
    assert!(
        warnings.contains("replay.bin") && warnings.contains("checksum"),
        "{warnings}"
    );
    drop(resumed);
    let older = checkpoint::latest_verified(&dir).unwrap().unwrap().0;
    corrupt(&older.join("online.ot"));
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("no checkpoint passes"), "{err}");
}

/// Damage that passes the manifest (it was resealed) must still be caught by the decoder.
fn corrupt_and_reseal(ckpt: &Path, file: &str) {
    corrupt(&ckpt.join(file));
    iie::manifest::seal(ckpt).expect("resealed");
}

#[test]
fn a_zeroed_replay_file_is_an_error_naming_it_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let ckpt = checkpoint::latest(&dir).unwrap().unwrap();
    corrupt_and_reseal(&ckpt, "replay.bin");
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("replay.bin"), "{err}");
}

/// A resume drops the rows logged after its checkpoint, but only once the checkpoint has
/// loaded: a refused resume leaves the logs as they were.
#[test]
fn a_refused_resume_keeps_every_logged_row() {
    let tmp = tempfile::tempdir().unwrap();
    // Checkpoints at 150 and 300, rows at 200 and 400: the crash at 420 leaves a row after
    // the latest checkpoint, which a successful resume would drop.
    let dir = trainer(tmp.path(), &["run.checkpoint_interval=150"])
        .run(&quiet(Some(420)))
        .expect("runs");
    let ckpt = checkpoint::latest(&dir).unwrap().unwrap();
    let kept = checkpoint::read_state(&ckpt).unwrap().metric_rows;
    let logged = read_csv(&dir.join("metrics.csv")).unwrap().1.len() as u64;
    assert!(logged > kept, "{logged} rows, {kept} at the checkpoint");
    let files = ["metrics.csv", "metrics.jsonl"];
    let read = |d: &Path| files.map(|f| std::fs::read(d.join(f)).unwrap());
    let before = read(&dir);
    let err = Trainer::resume_with(&dir, Some(100))
        .unwrap_err()
        .to_string();
    assert!(err.contains("--t-max"), "{err}");
    assert!(read(&dir) == before, "a refused --t-max changed the logs");
    corrupt_and_reseal(&ckpt, "replay.bin");
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("replay.bin"), "{err}");
    assert!(read(&dir) == before, "a refused resume changed the logs");
}

#[test]
fn a_missing_replay_file_is_an_error_when_the_run_saved_one() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let ckpt = checkpoint::latest(&dir).unwrap().unwrap();
    std::fs::remove_file(ckpt.join("replay.bin")).unwrap();
    iie::manifest::seal(&ckpt).unwrap();
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(
        err.contains("replay.bin") && err.contains("missing"),
        "{err}"
    );
}

#[test]
fn a_zeroed_iie_state_file_is_an_error_naming_it_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recipes/predator_prey_iie.toml");
    let set: Vec<String> = [
        format!("run.runs_dir={:?}", tmp.path().display().to_string()),
        "run.t_max=400".into(),
        "run.test_interval=200".into(),
        "run.test_episodes=1".into(),
        "run.checkpoint_interval=150".into(),
        "env.episode_limit=15".into(),
        "replay.batch_size=4".into(),
        "iie.imagination={ layers = 1, heads = 2, embed = 16, obs_hidden = 16 }".into(),
        "iie.epochs=1".into(),
    ]
    .into();
    let (recipe, resolved) = Recipe::load(&path, &set).unwrap();
    let dir = Trainer::create(recipe, &resolved)
        .unwrap()
        .run(&quiet(Some(300)))
        .unwrap();
    let ckpt = checkpoint::latest(&dir).unwrap().unwrap();
    corrupt_and_reseal(&ckpt, "iie_state.bin");
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("iie_state.bin"), "{err}");
}

#[test]
fn resuming_a_finished_run_is_a_no_op() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = trainer(tmp.path(), &[]).run(&quiet(None)).unwrap();
    let rows = |d: &Path| read_csv(&d.join("metrics.csv")).unwrap().1.len();
    let before = rows(&dir);
    let latest = checkpoint::latest(&dir).unwrap();
    let resumed = Trainer::resume(&dir).unwrap();
    assert!(resumed.is_finished());
    resumed.run(&quiet(None)).unwrap();
    assert_eq!(rows(&dir), before, "no duplicate final row");
    assert_eq!(checkpoint::latest(&dir).unwrap(), latest);
}

#[test]
fn a_changed_buffer_size_is_refused_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let path = dir.join("recipe.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("buffer_size = 100", "buffer_size = 50")).unwrap();
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("`replay.buffer_size` differs"), "{err}");
}

/// The resolved recipe of `text` written in the layout from before `[model]` and `[replay]`.
fn old_layout(text: &str) -> String {
    let mut t: toml::Table = toml::from_str(text).expect("resolved recipe is TOML");
    let mut moved = |from: &str, key: &str, to: &str| {
        let v = t[from].as_table_mut().and_then(|f| f.remove(key));
        let dest = t[to].as_table_mut().expect("resolved tables are tables");
        dest.insert(key.into(), v.expect("the resolved recipe sets every key"));
    };
    for key in ["rnn_hidden", "mixing_embed", "hypernet_embed", "fused_gru"] {
        moved("model", key, "algorithm");
    }
    moved("replay", "buffer_size", "algorithm");
    moved("replay", "batch_size", "algorithm");
    moved("replay", "save_replay", "run");
    t.remove("model");
    t.remove("replay");
    toml::to_string(&t).expect("a table serializes")
}

#[test]
fn a_run_from_before_the_table_split_says_where_keys_went_then_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let ckpt = checkpoint::latest(&dir).unwrap().unwrap();
    let new = std::fs::read_to_string(dir.join("recipe.toml")).unwrap();
    let old = old_layout(&new);
    std::fs::write(ckpt.join(checkpoint::RECIPE_FILE), &old).unwrap();
    iie::manifest::seal(&ckpt).expect("resealed");
    std::fs::write(dir.join("recipe.toml"), &old).unwrap();
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("moved to [model]"), "{err}");
    // The run's recipe rewritten in the new layout; the checkpoint keeps the old one.
    std::fs::write(dir.join("recipe.toml"), &new).unwrap();
    Trainer::resume(&dir).expect("same settings in the new layout resume");
}

#[test]
fn a_recipe_edit_that_changes_what_trains_is_refused_on_resume_and_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = crashed_run(tmp.path(), 100);
    let path = dir.join("recipe.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("gamma = 0.99", "gamma = 0.9")).unwrap();
    let err = Trainer::resume(&dir).unwrap_err().to_string();
    assert!(err.contains("`algorithm.gamma` differs"), "{err}");
    std::fs::write(
        &path,
        text.replace("test_episodes = 2", "test_episodes = 3"),
    )
    .unwrap();
    assert!(Trainer::resume(&dir).is_ok(), "logging keys may change");
}

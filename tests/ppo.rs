//! MAPPO and IPPO end to end on the reference env: same seed -> same run, a run stopped and
//! resumed is the uninterrupted run (critic, both optimisers, the value normaliser and the
//! policy rng come back), one update per rollout of `parallel_envs` episodes, the recipe rules
//! (no `[iie]`, no value-based keys), and a short run learns to catch the prey.

use std::path::{Path, PathBuf};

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
kind = "mappo"

[algorithm.ppo]
mini_batches = 2

[run]
name = "ppo_e2e"
seed = 3
t_max = 1500
test_interval = 500
test_episodes = 4
checkpoint_interval = 600
parallel_envs = 4
"#;

fn parse(kind: &str, overrides: &[&str]) -> Result<(Recipe, String), String> {
    let mut set = vec![format!("algorithm.kind={kind:?}")];
    set.extend(overrides.iter().map(|s| s.to_string()));
    Recipe::parse("ppo.toml", RECIPE, &set).map_err(|e| e.to_string())
}

fn trainer(runs: &Path, kind: &str, overrides: &[&str]) -> Trainer {
    let dir = format!("run.runs_dir={:?}", runs.display().to_string());
    let mut set = vec![dir.as_str()];
    set.extend(overrides);
    let (recipe, resolved) = parse(kind, &set).expect("recipe parses");
    Trainer::create(recipe, &resolved).expect("trainer builds")
}

fn column(dir: &Path, name: &str) -> Vec<f64> {
    let (header, rows) = read_csv(&dir.join("metrics.csv")).expect("csv");
    let i = header.iter().position(|h| h == name).expect("column");
    rows.iter().map(|r| r[i]).collect()
}

#[test]
fn ppo_runs_repeat_and_resume_into_the_same_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    for kind in ["mappo", "ippo"] {
        let root = tmp.path().join(kind);
        let full: PathBuf = trainer(&root.join("a"), kind, &[])
            .run(&quiet(None))
            .expect("full run");
        // Crash after the second checkpoint (1200 to ~1300 steps: rounds are up to 100): the
        // resume must restore the critic, both Adam states, the value normaliser and the
        // policy rng.
        let crashed = trainer(&root.join("b"), kind, &[])
            .run(&quiet(Some(1450)))
            .expect("crashed run");
        let resumed = Trainer::resume(&crashed).expect("resume");
        let t = resumed.state.t_env;
        assert!(
            (1200..1450).contains(&t),
            "{kind}: resumes from the second checkpoint, {t}"
        );
        resumed.run(&quiet(None)).expect("resumed run");
        let (a, b) = (seeded_metrics(&full), seeded_metrics(&crashed));
        assert!(a.len() >= 4, "{kind}: {} rows", a.len());
        assert_eq!(
            a, b,
            "{kind}: resumed metrics differ from the uninterrupted run"
        );
        let other = trainer(&root.join("c"), kind, &["run.seed=4"])
            .run(&quiet(None))
            .expect("other seed");
        assert_ne!(
            a,
            seeded_metrics(&other),
            "{kind}: another seed, another run"
        );

        // One PPO update per round of 4 episodes; the learner columns and the PPO ones are
        // filled, epsilon (which PPO has none of) is empty.
        let episodes = column(&full, "episode");
        let updates = column(&full, "updates");
        let (e, u) = (episodes[episodes.len() - 1], updates[updates.len() - 1]);
        assert_eq!(e % 4.0, 0.0, "{kind}: whole rounds");
        assert_eq!(u, e / 4.0, "{kind}: {u} updates for {e} episodes");
        assert!(
            column(&full, "epsilon").iter().all(|v| v.is_nan()),
            "{kind}"
        );
        // 6 actions: the entropy of the sampled policy is in (0, ln 6].
        let entropy = column(&full, "ppo_entropy");
        assert!(
            entropy[1] > 0.0 && entropy[1] <= 6f64.ln() + 1e-9,
            "{kind}: {entropy:?}"
        );
        for name in [
            "loss",
            "grad_norm",
            "td_error_abs",
            "q_taken_mean",
            "target_mean",
            "ppo_policy_loss",
            "ppo_value_loss",
            "ppo_approx_kl",
            "ppo_clip_fraction",
        ] {
            let v = column(&full, name);
            assert!(v[1..].iter().all(|x| x.is_finite()), "{kind}: {name} {v:?}");
        }
        let ckpt = iie::checkpoint::latest(&full)
            .expect("latest")
            .expect("a checkpoint");
        for f in [
            "critic.ot",
            "critic_optimizer.ot",
            "value_norm.bin",
            "online.ot",
        ] {
            assert!(ckpt.join(f).exists(), "{kind}: {f} in the checkpoint");
        }
    }
}

#[test]
fn ppo_recipes_refuse_iie_and_value_based_keys_by_name() {
    for kind in ["mappo", "ippo"] {
        let cases: [(&[&str], &str); 5] = [
            (&["iie={}"], "`iie`"),
            (
                &["algorithm.epsilon={ start = 1.0, finish = 0.1, anneal_steps = 10 }"],
                "`algorithm.epsilon`",
            ),
            (&["algorithm.optimizer=\"adam\""], "`algorithm.optimizer`"),
            (
                &["algorithm.ppo.mini_batches=5"],
                "`algorithm.ppo.mini_batches`",
            ),
            (&["algorithm.ppo.clip=2.0"], "`algorithm.ppo.clip`"),
        ];
        for (set, field) in cases {
            let e = parse(kind, set).expect_err("refused");
            assert!(e.contains(field), "{kind} {set:?}: {e}");
        }
        let (recipe, resolved) = parse(kind, &[]).expect("parses");
        assert!(recipe.algorithm.ppo.is_some());
        assert!(resolved.contains("[algorithm.ppo]"), "{resolved}");
    }
    let e = parse("qmix", &[]).expect_err("qmix refuses [algorithm.ppo]");
    assert!(e.contains("`algorithm.ppo`"), "{e}");
}

#[test]
fn a_short_ppo_run_learns_to_catch_the_prey() {
    // ~30 s a kind in debug on the 2-core machine. Measured with 8 envs, 30k steps, seeds 3-6:
    // the greedy test return (20 = every episode caught) went from 0-1.25 at t = 0 to 20 by
    // 20-30k (MAPPO) and by 15-20k (IPPO) in every run; seed 5 (MAPPO) reached 20 at 20k,
    // seed 3 (IPPO) at 15k.
    let tmp = tempfile::tempdir().expect("tempdir");
    for (kind, seed) in [("mappo", "run.seed=5"), ("ippo", "run.seed=3")] {
        let set = [
            "algorithm.ppo.mini_batches=1",
            "run.t_max=25000",
            "run.test_interval=5000",
            "run.test_episodes=16",
            "run.checkpoint_interval=0",
            "run.parallel_envs=8",
            seed,
        ];
        let dir = trainer(&tmp.path().join(kind), kind, &set)
            .run(&quiet(None))
            .expect("run");
        let returns = column(&dir, "test_return_mean");
        let best = returns[1..].iter().cloned().fold(f64::MIN, f64::max);
        assert!(
            best >= returns[0] + 12.5,
            "{kind}: greedy test returns {returns:?} did not improve"
        );
    }
}

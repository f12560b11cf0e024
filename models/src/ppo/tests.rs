//! The PPO learner on a tiny batch: it improves the surrogate's objective for the taken
//! actions where advantages are positive, saves and loads into the same next update, and its
//! exploring policy samples only available actions.

use tch::Device;

use iie_framework::episode::EpisodeBatch;
use iie_framework::runner::Policy;

use crate::agent::tests::{episode, shape};
use crate::config::{AlgorithmKind, LearnerConfig};
use crate::learner::Learner;
use crate::policy::Exploration;

fn learner(kind: AlgorithmKind, seed: u64) -> Learner {
    let mut c = LearnerConfig::new(kind);
    c.model.rnn_hidden = 8;
    Learner::new(c, shape(), Device::Cpu, seed).expect("learner")
}

#[test]
fn updates_are_finite_and_a_checkpoint_gives_the_same_next_update() {
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    let batch = EpisodeBatch::from_episodes(&[&episode(4, 0.0), &episode(2, 1.0)]);
    for kind in [AlgorithmKind::Mappo, AlgorithmKind::Ippo] {
        let mut a = learner(kind, 3);
        assert!(a.is_on_policy());
        let first = a.train(&batch).expect("update");
        for v in [
            first.loss,
            first.grad_norm,
            first.td_error_abs,
            first.target_mean,
        ] {
            assert!(v.is_finite(), "{kind:?}: {first:?}");
        }
        assert_eq!(a.counters.updates, 1);
        let stats = a.ppo.as_ref().and_then(|p| p.last).expect("ppo stats");
        assert!(
            stats.entropy > 0.0 && stats.entropy <= 3f64.ln() + 1e-6,
            "{stats:?}"
        );
        let dir = tempfile::tempdir().expect("tempdir");
        a.save(dir.path()).expect("save");
        let mut b = learner(kind, 3);
        b.load(dir.path()).expect("load");
        b.counters = a.counters;
        let (x, y) = (a.train(&batch).expect("a"), b.train(&batch).expect("b"));
        assert_eq!(x, y, "{kind:?}: the loaded learner's next update differs");
        // A fresh learner's second update is not the loaded one's: the load restored state.
        let mut c = learner(kind, 3);
        c.counters = a.counters;
        assert_ne!(c.train(&batch).expect("c"), y, "{kind:?}");
    }
}

#[test]
fn mappo_and_ippo_critics_read_different_inputs() {
    let batch = EpisodeBatch::from_episodes(&[&episode(3, 0.0)]);
    let m = learner(AlgorithmKind::Mappo, 1);
    let i = learner(AlgorithmKind::Ippo, 1);
    let dims = |l: &Learner| {
        let p = l.ppo.as_ref().expect("ppo");
        p.critic.inputs(&batch).size()
    };
    // state_dim 4 + 2 ids; obs_dim 3 + 2 ids.
    assert_eq!(dims(&m), [1, 4, 2, 6]);
    assert_eq!(dims(&i), [1, 4, 2, 5]);
}

#[test]
fn the_exploring_policy_samples_only_available_actions() {
    let mut l = learner(AlgorithmKind::Mappo, 2);
    assert_eq!(l.policy.exploration, Exploration::Softmax);
    assert!(l.policy.epsilon().is_nan(), "PPO has no epsilon");
    let avail = [false, true, true, true, false, false];
    let mut acts = [0usize; 2];
    let mut seen = [[0usize; 3]; 2];
    for _ in 0..300 {
        l.policy.begin_episode(2);
        l.policy.act(&[0.3; 6], &avail, true, &mut acts);
        seen[0][acts[0]] += 1;
        seen[1][acts[1]] += 1;
    }
    assert_eq!(seen[0][0], 0, "{seen:?}");
    assert_eq!(seen[1], [300, 0, 0], "{seen:?}");
    assert!(seen[0][1] > 0 && seen[0][2] > 0, "it samples, {seen:?}");
}

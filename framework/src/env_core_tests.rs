use super::*;
use crate::spec::{FeatureKind, StateLayout};

/// Two agents, three actions, a limit of 3 steps.
fn core() -> EnvCore {
    let layout = StateLayout::new().with("x", 2, FeatureKind::Binary);
    let mut core = EnvCore::new(EnvSpec {
        name: "core_test".into(),
        n_agents: 2,
        obs_dim: 1,
        state_dim: layout.len(),
        n_actions: 3,
        episode_limit: 3,
        noop_action: Some(0),
        return_bounds: (0.0, 1.0),
        state_layout: layout,
    });
    // action 2 is unavailable to both agents
    core.avail
        .copy_from_slice(&[true, true, false, true, true, false]);
    core
}

#[test]
fn buffers_are_sized_by_the_spec() {
    let c = core();
    assert_eq!((c.obs.len(), c.state.len(), c.avail.len()), (2, 2, 6));
    assert_eq!(c.phase(), Phase::NotReset);
    assert!(!c.started());
}

#[test]
fn step_before_reset_is_refused() {
    assert!(matches!(core().begin_step(&[0, 0]), Err(Error::NotReset)));
}

#[test]
fn wrong_count_and_unavailable_actions_are_refused() {
    let mut c = core();
    c.start(0, false);
    assert!(c.begin_step(&[0, 1]).is_ok());
    assert!(matches!(
        c.begin_step(&[0]),
        Err(Error::WrongActionCount {
            expected: 2,
            got: 1
        })
    ));
    assert!(matches!(
        c.begin_step(&[0, 2]),
        Err(Error::IllegalAction {
            agent: 1,
            action: 2,
            ..
        })
    ));
    assert!(matches!(
        c.begin_step(&[3, 0]),
        Err(Error::IllegalAction { agent: 0, .. })
    ));
}

#[test]
fn the_limit_truncates_and_a_finished_episode_refuses_steps() {
    let mut c = core();
    c.start(0, false);
    for t in 1..3 {
        let r = c.end_step(false);
        assert!(!r.done(), "step {t}");
        assert_eq!(c.timestep(), t);
    }
    let r = c.end_step(false);
    assert!(r.truncated && !r.terminated);
    assert_eq!((c.timestep(), c.phase()), (3, Phase::Finished));
    assert!(matches!(c.begin_step(&[0, 0]), Err(Error::EpisodeFinished)));
    // a new episode clears it
    c.start(0, false);
    assert!(c.begin_step(&[0, 0]).is_ok());
}

#[test]
fn a_terminal_step_at_the_limit_is_terminated_only() {
    let mut c = core();
    c.start(2, false);
    let r = c.end_step(true);
    assert!(r.terminated && !r.truncated);
    assert_eq!(c.phase(), Phase::Finished);
}

#[test]
fn early_truncation_ends_only_running_episodes() {
    let mut c = core();
    c.start(0, false);
    let mut r = c.end_step(false);
    c.truncate(&mut r);
    assert!(r.truncated && c.phase() == Phase::Finished);
    c.start(0, false);
    let mut r = c.end_step(true);
    c.truncate(&mut r);
    assert!(r.terminated && !r.truncated);
}

#[test]
fn starting_in_a_terminal_state_refuses_the_first_step() {
    let mut c = core();
    c.start(1, true);
    assert_eq!(c.timestep(), 1);
    assert!(matches!(c.begin_step(&[0, 0]), Err(Error::EpisodeFinished)));
}

#[test]
fn abandoning_an_episode_requires_a_reset() {
    let mut c = core();
    c.start(0, false);
    c.abandon();
    assert!(matches!(c.begin_step(&[0, 0]), Err(Error::NotReset)));
}

#[test]
fn targets_must_start_below_the_limit_and_hold_one_state() {
    let c = core();
    let target = |timestep, len| ResetTarget {
        timestep,
        values: vec![0.0; len],
    };
    assert!(c.check_target(&target(2, 2)).is_ok());
    let err = c.check_target(&target(3, 2)).unwrap_err();
    assert!(
        matches!(&err, Error::InvalidTarget { reason } if reason.contains("episode_limit 3")),
        "{err}"
    );
    assert!(matches!(
        c.check_target(&target(0, 5)),
        Err(Error::InvalidTarget { .. })
    ));
    // the timestep-only check leaves the values to the env (snapshots, own encodings)
    assert!(c.check_target_timestep(&target(2, 5)).is_ok());
    assert!(c.check_target_timestep(&target(3, 5)).is_err());
}

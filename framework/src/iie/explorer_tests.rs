use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::encoder::{ResetTarget, StateResetEncoder};
use crate::env::{Capabilities, StepResult};
use crate::env_core::EnvCore;
use crate::episode::{EpisodeBatch, EpisodeShape};
use crate::reference::{PredatorPrey, PredatorPreyConfig};
use crate::reset_support::{Fidelity, ResetSupport};
use crate::runner::sample_available;

/// Delegates to the reference env and counts `reset_to` calls.
struct Counting {
    inner: PredatorPrey,
    reset_to_calls: usize,
    last_target: Option<ResetTarget>,
}

impl ResettableMultiAgentEnv for Counting {
    fn core(&self) -> &EnvCore {
        self.inner.core()
    }
    fn reset(&mut self, seed: u64) -> Result<()> {
        self.inner.reset(seed)
    }
    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.inner.step(actions)
    }
    fn agent_alive(&self, agent: usize) -> bool {
        self.inner.agent_alive(agent)
    }
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }
    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }
}

impl ResetSupport for Counting {
    fn fidelity(&self) -> Fidelity {
        self.inner.fidelity()
    }
    fn encoder(&self) -> &dyn StateResetEncoder {
        self.inner.encoder()
    }
    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        self.reset_to_calls += 1;
        self.last_target = Some(target.clone());
        self.inner.reset_to(target)
    }
}

fn env() -> Counting {
    Counting {
        inner: PredatorPrey::new(PredatorPreyConfig::default()).unwrap(),
        reset_to_calls: 0,
        last_target: None,
    }
}

/// A perfect "imagination": replays `steps` random steps in a private copy of the env.
struct Replaying {
    sim: PredatorPrey,
    steps: usize,
    /// Added to the imagined `active` flags (to provoke projection fallbacks).
    corrupt: f32,
    /// Marks every prey caught in the last imagined state (a terminal state).
    end_caught: bool,
}

impl Imagine for Replaying {
    fn imagine(
        &mut self,
        s0: &[f32],
        _obs0: &[f32],
        _avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Episode> {
        self.sim.reset_to(&ResetTarget {
            timestep: 0,
            values: s0.to_vec(),
        })?;
        let spec = self.sim.spec().clone();
        let mut e = Episode::new(
            EpisodeShape::of(&spec),
            self.sim.obs(),
            self.sim.state(),
            self.sim.avail_actions(),
        );
        let mut actions = vec![0; spec.n_agents];
        for _ in 0..self.steps {
            for (a, u) in actions.iter_mut().enumerate() {
                *u = sample_available(self.sim.agent_avail(a), rng);
            }
            let r = self.sim.step(&actions)?;
            let mut state = self.sim.state().to_vec();
            // only the `active` flags (every third feature): positions stay clash-free
            state
                .iter_mut()
                .skip(2)
                .step_by(3)
                .for_each(|v| *v += self.corrupt);
            e.push(
                &actions,
                r.reward,
                false,
                true,
                self.sim.obs(),
                &state,
                self.sim.avail_actions(),
            );
            if r.done() {
                break;
            }
        }
        if self.end_caught {
            let s = e.shape.state_dim;
            let n = e.state.len();
            let last = &mut e.state[n - s..];
            for prey in 0..2 {
                last[3 * (4 + prey) + 2] = 0.0;
            }
        }
        Ok(e)
    }
}

/// Records warm-up calls.
struct Recording {
    inner: RandomPolicy,
    warmed: Vec<Vec<usize>>,
    begun: usize,
}

impl Policy for Recording {
    fn begin_episode(&mut self, n: usize) {
        self.begun += 1;
        self.warmed.clear();
        self.inner.begin_episode(n);
    }
    fn act(&mut self, obs: &[f32], avail: &[bool], explore: bool, actions: &mut [usize]) {
        self.inner.act(obs, avail, explore, actions)
    }
}

impl WarmStartPolicy for Recording {
    fn warm_step(&mut self, _obs: &[f32], _avail: &[bool], actions: &[usize]) {
        self.warmed.push(actions.to_vec());
    }
}

fn policy() -> Recording {
    Recording {
        inner: RandomPolicy::new(crate::reference::N_ACTIONS, 5),
        warmed: Vec::new(),
        begun: 0,
    }
}

fn imaginer(steps: usize, corrupt: f32) -> Replaying {
    Replaying {
        sim: PredatorPrey::new(PredatorPreyConfig::default()).unwrap(),
        steps,
        corrupt,
        end_caught: false,
    }
}

fn continuing() -> IieExplorer {
    IieExplorer::new(InitializeConfig {
        clock: ExploreClock::Continue,
        ..InitializeConfig::default()
    })
}

#[test]
fn imagined_start_calls_reset_to_and_stitches_a_valid_episode() {
    let mut env = env();
    let mut pol = policy();
    let mut im = imaginer(6, 0.0);
    let mut explorer = continuing();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let out = explorer
        .run_episode(&mut env, &mut pol, Some(&mut im), 3, true, &mut rng)
        .unwrap();
    assert!(out.from_imagination, "{:?}", out.fallback);
    assert_eq!(env.reset_to_calls, 1);
    let target = env.last_target.clone().unwrap();
    let e = &out.episode;
    let t = target.timestep;
    assert!(t > 0 && t <= 6);
    assert_eq!(
        pol.warmed.len(),
        t,
        "the GRU is warmed over every imagined step"
    );
    assert_eq!(
        pol.warmed[0],
        e.actions_at(0)
            .iter()
            .map(|&u| u as usize)
            .collect::<Vec<_>>()
    );
    assert_eq!(e.imagined[..t], vec![true; t][..]);
    assert!(e.imagined[t..].iter().all(|&i| !i));
    assert_eq!(
        e.state_at(t),
        &target.values[..],
        "continuation starts at the reset state"
    );
    assert!(e.len() <= env.spec().episode_limit);
    let batch = EpisodeBatch::from_episodes(&[e, e]);
    assert_eq!(batch.max_t, e.len() + 1);
    assert_eq!(batch.imagined.iter().filter(|&&v| v > 0.5).count(), 2 * t);
    let d = explorer.diagnostics;
    assert_eq!(
        (d.episodes, d.started_from_imagination, d.fallbacks()),
        (1, 1, 0)
    );
    assert_eq!(d.mean_state_error(), 0.0, "reference env resets exactly");
    assert_eq!(d.mean_obs_error(), 0.0);
}

#[test]
fn far_projections_and_empty_prefixes_fall_back_to_s0() {
    let mut env = env();
    let mut pol = policy();
    // flags moved by 0.3 then snapped back: per-feature RMS sqrt(6 * 0.09 / 18) = 0.17
    let mut explorer = IieExplorer::new(InitializeConfig {
        max_projection_rms: 0.05,
        ..InitializeConfig::default()
    });
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut s0 = env.inner.clone();
    s0.reset(9).unwrap();
    let mut far = imaginer(3, 0.3);
    let out = explorer
        .run_episode(&mut env, &mut pol, Some(&mut far), 9, true, &mut rng)
        .unwrap();
    assert!(
        matches!(out.fallback, Some(FallbackReason::TooFar { .. })),
        "{:?}",
        out.fallback
    );
    assert!(!out.from_imagination);
    assert_eq!(env.reset_to_calls, 0);
    assert_eq!(
        out.episode.state_at(0),
        s0.state(),
        "played from the real s0"
    );
    assert!(out.episode.imagined.iter().all(|&i| !i));
    let mut empty = imaginer(0, 0.0);
    let out = explorer
        .run_episode(&mut env, &mut pol, Some(&mut empty), 9, true, &mut rng)
        .unwrap();
    assert_eq!(out.fallback, Some(FallbackReason::Empty));
    let mut nan = imaginer(2, f32::NAN);
    let out = explorer
        .run_episode(&mut env, &mut pol, Some(&mut nan), 9, true, &mut rng)
        .unwrap();
    // A non-finite prediction is refused before anything is decoded or reset to.
    match &out.fallback {
        Some(FallbackReason::ImagineFailed(m)) => {
            assert!(
                m.contains("imagined prefix's state[") && m.contains("NaN"),
                "{m}"
            )
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(env.reset_to_calls, 0);
    let d = explorer.diagnostics;
    assert_eq!(
        (
            d.fallback_too_far,
            d.fallback_empty,
            d.fallback_imagine_failed,
            d.fallback_decode_failed
        ),
        (1, 1, 1, 0)
    );
    assert_eq!(d.imagined_share(), 0.0);
    // the knob: the default threshold (0.25) accepts the same state, snapped back onto 0/1
    let mut lax = IieExplorer::default();
    let out = lax
        .run_episode(&mut env, &mut pol, Some(&mut far), 9, true, &mut rng)
        .unwrap();
    assert!(out.from_imagination, "{:?}", out.fallback);
    assert_eq!(env.reset_to_calls, 1);
    let rms = lax.diagnostics.mean_projection_distance() / 18f64.sqrt();
    assert!((rms - 0.173).abs() < 0.01, "{rms}");
}

#[test]
fn no_imaginer_plays_from_s0() {
    let mut env = env();
    let mut pol = policy();
    let mut explorer = IieExplorer::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let out = explorer
        .run_episode(&mut env, &mut pol, None, 2, false, &mut rng)
        .unwrap();
    assert!(!out.from_imagination && out.fallback.is_none());
    assert_eq!(env.reset_to_calls, 0);
    assert_eq!(pol.begun, 1);
    assert_eq!(explorer.diagnostics.imagination_requested, 0);
}

#[test]
fn a_terminal_imagined_state_falls_back_to_s0() {
    let mut env = env();
    let mut pol = policy();
    let mut explorer = IieExplorer::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut im = imaginer(3, 0.0);
    im.end_caught = true;
    let out = explorer
        .run_episode(&mut env, &mut pol, Some(&mut im), 4, true, &mut rng)
        .unwrap();
    assert_eq!(env.reset_to_calls, 1);
    assert_eq!(out.fallback, Some(FallbackReason::Terminal));
    assert!(out.episode.imagined.iter().all(|&i| !i) && !out.episode.is_empty());
    assert_eq!(explorer.diagnostics.fallback_terminal, 1);
    assert_eq!(explorer.diagnostics.started_from_imagination, 0);
}

#[test]
fn a_restarted_clock_gives_the_real_part_the_whole_episode_limit() {
    let limit = env().spec().episode_limit;
    // a policy that never catches anything: every real part runs to the limit
    let mut pol = Still;
    let (mut restart, mut cont) = (IieExplorer::default(), continuing());
    assert_eq!(
        restart.config.clock,
        ExploreClock::Restart,
        "the paper's default"
    );
    for (explorer, clock) in [(&mut restart, "restart"), (&mut cont, "continue")] {
        let mut env = env();
        let mut im = imaginer(5, 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let out = explorer
            .run_episode(&mut env, &mut pol, Some(&mut im), 8, true, &mut rng)
            .unwrap();
        assert!(out.from_imagination, "{clock}: {:?}", out.fallback);
        let t = out.episode.imagined.iter().filter(|&&i| i).count();
        let target = env.last_target.clone().unwrap();
        if clock == "restart" {
            assert_eq!(target.timestep, 0);
            assert_eq!(out.episode.real_steps(), limit, "{clock}");
            assert_eq!(out.episode.len(), t + limit, "longer than the limit");
        } else {
            assert_eq!(target.timestep, t);
            assert_eq!(out.episode.real_steps(), limit - t, "{clock}");
        }
        let batch = EpisodeBatch::from_episodes(&[&out.episode]);
        assert_eq!(batch.max_t, out.episode.len() + 1);
    }
}

/// Always stays (action 0, always available): never catches, so episodes run to the limit.
struct Still;

impl Policy for Still {
    fn begin_episode(&mut self, _n: usize) {}
    fn act(&mut self, _obs: &[f32], _avail: &[bool], _explore: bool, actions: &mut [usize]) {
        actions.iter_mut().for_each(|a| *a = 0);
    }
}

impl WarmStartPolicy for Still {
    fn warm_step(&mut self, _obs: &[f32], _avail: &[bool], _actions: &[usize]) {}
}

/// A generative baseline's shape: proposes the end state of a replayed prefix, with no path.
struct Proposing {
    replay: Replaying,
    /// Overrides the proposed state (wrong length, non-finite values).
    state: Option<Vec<f32>>,
}

impl Imagine for Proposing {
    fn imagine(
        &mut self,
        _s0: &[f32],
        _obs0: &[f32],
        _avail0: &[bool],
        _rng: &mut dyn RngCore,
    ) -> Result<Episode> {
        Err(Error::Config {
            field: "test".into(),
            reason: "a state proposer has no prefix".into(),
        })
    }

    fn propose(
        &mut self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Start> {
        if let Some(state) = &self.state {
            return Ok(Start::State(state.clone()));
        }
        let prefix = self.replay.imagine(s0, obs0, avail0, rng)?;
        Ok(Start::State(prefix.state_at(prefix.len()).to_vec()))
    }
}

#[test]
fn a_proposed_state_is_reset_to_at_clock_zero_and_the_episode_is_the_explored_part() {
    let mut env = env();
    let mut pol = policy();
    let mut im = Proposing {
        replay: imaginer(6, 0.0),
        state: None,
    };
    // Even with a continuing clock: there is no prefix whose length the clock could keep.
    let mut explorer = continuing();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let out = explorer
        .run_episode(&mut env, &mut pol, Some(&mut im), 3, true, &mut rng)
        .unwrap();
    assert!(out.from_imagination, "{:?}", out.fallback);
    assert_eq!(env.reset_to_calls, 1);
    let target = env.last_target.clone().unwrap();
    assert_eq!(target.timestep, 0);
    assert!(pol.warmed.is_empty(), "nothing to warm the GRU over");
    assert_eq!(pol.begun, 1);
    let e = &out.episode;
    assert!(e.imagined.iter().all(|&i| !i), "no imagined steps");
    // The episode begins at the proposed state as the env decoded it.
    let mut check = PredatorPrey::new(PredatorPreyConfig::default()).unwrap();
    check.reset_to(&target).unwrap();
    assert_eq!(e.state_at(0), check.state());
    let d = &explorer.diagnostics;
    assert_eq!(d.started_from_imagination, 1);
    assert_eq!(d.imagined_steps_sum, 0);
    assert_eq!(d.projection_count, 1);
    assert_eq!(d.error_count, 0, "no predicted observations to score");
}

#[test]
fn bad_proposed_states_fall_back_to_s0_with_a_reason() {
    let dim = env().spec().state_dim;
    let cases = [
        (vec![0.5; dim + 1], "features"),
        (
            {
                let mut s = vec![0.5; dim];
                s[2] = f32::NAN;
                s
            },
            "feature 2",
        ),
    ];
    for (state, says) in cases {
        let mut env = env();
        let mut pol = policy();
        let mut im = Proposing {
            replay: imaginer(6, 0.0),
            state: Some(state),
        };
        let mut explorer = IieExplorer::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let out = explorer
            .run_episode(&mut env, &mut pol, Some(&mut im), 3, true, &mut rng)
            .unwrap();
        assert!(!out.from_imagination);
        assert_eq!(env.reset_to_calls, 0);
        let reason = format!("{:?}", out.fallback);
        assert!(reason.contains(says), "{reason} should mention {says}");
        assert!(!out.episode.is_empty(), "played from s0 instead");
    }
}

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::env::StepResult;
use crate::env_core::EnvCore;
use crate::error::Error;
use crate::iie::explorer::{IieExplorer, InitializeConfig, Start};
use crate::reference::{PredatorPrey, PredatorPreyConfig, N_ACTIONS};
use crate::runner::{Policy, RandomPolicy};

/// Predator-prey without `reset_to` (the trait's default): a walk must not need it.
struct NoResetTo(PredatorPrey);

impl ResettableMultiAgentEnv for NoResetTo {
    fn core(&self) -> &EnvCore {
        self.0.core()
    }
    fn reset(&mut self, seed: u64) -> Result<()> {
        self.0.reset(seed)
    }
    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        self.0.step(actions)
    }
    fn agent_alive(&self, agent: usize) -> bool {
        self.0.agent_alive(agent)
    }
}

fn env(limit: usize) -> NoResetTo {
    NoResetTo(
        PredatorPrey::new(PredatorPreyConfig {
            episode_limit: limit,
            ..PredatorPreyConfig::default()
        })
        .unwrap(),
    )
}

/// Records what the walk showed it; picks each agent's highest available action, or, with
/// `illegal`, an unavailable one for agent 0.
#[derive(Default)]
struct Walker {
    steps: usize,
    cursors: Vec<(usize, f32)>,
    chosen: Vec<Vec<usize>>,
    ended: Option<(Vec<f32>, usize)>,
    illegal: bool,
    fail: bool,
}

impl Imagine for Walker {
    fn imagine(
        &mut self,
        _s0: &[f32],
        _obs0: &[f32],
        _avail0: &[bool],
        _rng: &mut dyn RngCore,
    ) -> Result<Episode> {
        unreachable!("a walker proposes walks")
    }

    fn propose(
        &mut self,
        _s0: &[f32],
        _obs0: &[f32],
        _avail0: &[bool],
        _rng: &mut dyn RngCore,
    ) -> Result<Start> {
        let goal = Prompt {
            timestep_to_go: 5,
            return_to_go: 3,
            influence: 7,
        };
        Ok(Start::Walk {
            goal,
            max_steps: self.steps,
        })
    }

    fn walk_actions(
        &mut self,
        cursor: &PromptCursor,
        _state: &[f32],
        avail: &[bool],
        _rng: &mut dyn RngCore,
        actions: &mut [usize],
    ) -> Result<()> {
        if self.fail {
            return Err(Error::InvalidTarget {
                reason: "walker broke".into(),
            });
        }
        self.cursors
            .push((cursor.timestep_to_go, cursor.return_to_go));
        for (i, u) in actions.iter_mut().enumerate() {
            let mask = &avail[i * N_ACTIONS..(i + 1) * N_ACTIONS];
            let pick = if self.illegal && i == 0 {
                mask.iter().position(|&m| !m)
            } else {
                mask.iter().rposition(|&m| m)
            };
            *u = pick.expect("some action of each kind");
        }
        self.chosen.push(actions.to_vec());
        Ok(())
    }

    fn walk_ended(&mut self, state: &[f32], steps: usize) {
        self.ended = Some((state.to_vec(), steps));
    }
}

/// Records warm-up calls.
struct Warmed {
    inner: RandomPolicy,
    warmed: Vec<Vec<usize>>,
}

impl Policy for Warmed {
    fn begin_episode(&mut self, n: usize) {
        self.warmed.clear();
        self.inner.begin_episode(n);
    }
    fn act(&mut self, obs: &[f32], avail: &[bool], explore: bool, actions: &mut [usize]) {
        self.inner.act(obs, avail, explore, actions)
    }
}

impl WarmStartPolicy for Warmed {
    fn warm_step(&mut self, _obs: &[f32], _avail: &[bool], actions: &[usize]) {
        self.warmed.push(actions.to_vec());
    }
}

fn run(env: &mut NoResetTo, walker: &mut Walker) -> (crate::iie::IieEpisode, Warmed) {
    let mut policy = Warmed {
        inner: RandomPolicy::new(N_ACTIONS, 5),
        warmed: Vec::new(),
    };
    let mut ex = IieExplorer::new(InitializeConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let out = ex
        .run_episode(env, &mut policy, Some(walker), 3, true, &mut rng)
        .expect("episode");
    (out, policy)
}

#[test]
fn a_walk_plays_the_walkers_actions_for_real_then_the_policy_explores_on() {
    let mut env = env(40);
    let mut w = Walker {
        steps: 3,
        ..Walker::default()
    };
    let (out, policy) = run(&mut env, &mut w);
    assert!(out.from_imagination && out.fallback.is_none());
    assert_eq!(out.walked, 3, "min(T = 5, max_steps = 3)");
    let e = &out.episode;
    assert!(
        e.len() > 3 && e.real_steps() == e.len(),
        "all steps are real"
    );
    for t in 0..3 {
        let played: Vec<usize> = e.actions_at(t).iter().map(|&u| u as usize).collect();
        assert_eq!(played, w.chosen[t], "step {t} is the walker's");
    }
    assert_eq!(policy.warmed, w.chosen, "the GRU is warmed over the walk");
    // T falls by one per real step; R by the real rewards (level units).
    let t: Vec<usize> = w.cursors.iter().map(|c| c.0).collect();
    assert_eq!(t, [5, 4, 3]);
    let space = PromptSpace::of(env.spec());
    let spent: f32 = e.rewards[..2]
        .iter()
        .map(|&r| space.to_level_units(r))
        .sum();
    assert!((w.cursors[2].1 - (3.0 - spent)).abs() < 1e-5);
    let (reached, steps) = w.ended.clone().expect("walk_ended");
    assert_eq!((reached.as_slice(), steps), (e.state_at(3), 3));
}

#[test]
fn an_episode_that_ends_during_the_walk_is_kept_as_a_real_episode() {
    let mut env = env(2);
    let mut w = Walker {
        steps: 10,
        ..Walker::default()
    };
    let (out, policy) = run(&mut env, &mut w);
    assert!(out.from_imagination && out.fallback.is_none());
    assert_eq!((out.walked, out.episode.len()), (2, 2));
    assert_eq!(out.episode.real_steps(), 2);
    assert_eq!(policy.warmed.len(), 2);
    assert_eq!(w.ended.map(|e| e.1), Some(2));
}

#[test]
fn empty_failed_or_illegal_walks_fall_back_to_s0() {
    let mut env = env(10);
    let mut w = Walker::default();
    let (out, _) = run(&mut env, &mut w);
    assert_eq!(out.fallback, Some(FallbackReason::Empty));
    assert!(!out.from_imagination && out.walked == 0);

    let mut w = Walker {
        steps: 3,
        fail: true,
        ..Walker::default()
    };
    let (out, _) = run(&mut env, &mut w);
    assert!(matches!(&out.fallback, Some(FallbackReason::ImagineFailed(m)) if m.contains("broke")));

    let mut w = Walker {
        steps: 3,
        illegal: true,
        ..Walker::default()
    };
    let (out, _) = run(&mut env, &mut w);
    let Some(FallbackReason::ImagineFailed(m)) = &out.fallback else {
        panic!("{:?}", out.fallback);
    };
    assert!(m.contains("agent 0's unavailable action"), "{m}");
    // The fallback episode is a whole one from s0, without the walk's steps.
    assert!(!out.episode.is_empty() && out.walked == 0);
}

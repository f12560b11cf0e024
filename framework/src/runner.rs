//! Playing episodes: the policy interface learners implement, a random policy, and the loop
//! that turns env steps into an [`Episode`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{ResettableMultiAgentEnv, StepResult};
use crate::episode::{Episode, EpisodeShape};
use crate::error::Result;

/// Chooses one action per agent from observations and masks.
pub trait Policy {
    /// Called before the first `act` of an episode (clears recurrent state).
    fn begin_episode(&mut self, n_agents: usize);
    /// Writes one available action per agent into `actions`.
    fn act(&mut self, obs: &[f32], avail: &[bool], explore: bool, actions: &mut [usize]);
}

/// Uniform over each agent's available actions.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    rng: ChaCha8Rng,
    n_actions: usize,
}

impl RandomPolicy {
    pub fn new(n_actions: usize, seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            n_actions,
        }
    }
}

/// Picks uniformly among the `true` entries of `mask`; 0 if none (the env will reject it).
pub fn sample_available<R: Rng + ?Sized>(mask: &[bool], rng: &mut R) -> usize {
    let count = mask.iter().filter(|&&m| m).count();
    if count == 0 {
        return 0;
    }
    let k = rng.random_range(0..count);
    mask.iter()
        .enumerate()
        .filter(|(_, &m)| m)
        .nth(k)
        .map_or(0, |(i, _)| i)
}

impl Policy for RandomPolicy {
    fn begin_episode(&mut self, _n_agents: usize) {}

    fn act(&mut self, _obs: &[f32], avail: &[bool], _explore: bool, actions: &mut [usize]) {
        for (agent, a) in actions.iter_mut().enumerate() {
            *a = sample_available(
                &avail[agent * self.n_actions..(agent + 1) * self.n_actions],
                &mut self.rng,
            );
        }
    }
}

/// Plays from the env's current state to the end of the episode. The policy's
/// `begin_episode` is not called, so a warmed recurrent state carries over.
pub fn play(
    env: &mut dyn ResettableMultiAgentEnv,
    policy: &mut dyn Policy,
    explore: bool,
) -> Result<Episode> {
    let shape = EpisodeShape::of(env.spec());
    let mut episode = Episode::new(shape, env.obs(), env.state(), env.avail_actions());
    let mut actions = vec![0usize; shape.n_agents];
    loop {
        policy.act(env.obs(), env.avail_actions(), explore, &mut actions);
        let StepResult {
            reward,
            terminated,
            truncated,
            won,
            ..
        } = env.step(&actions)?;
        episode.push(
            &actions,
            reward,
            terminated,
            false,
            env.obs(),
            env.state(),
            env.avail_actions(),
        );
        if terminated || truncated {
            episode.won = won;
            return Ok(episode);
        }
    }
}

/// Resets with `seed` and plays one whole episode.
pub fn rollout(
    env: &mut dyn ResettableMultiAgentEnv,
    policy: &mut dyn Policy,
    seed: u64,
    explore: bool,
) -> Result<Episode> {
    env.reset(seed)?;
    policy.begin_episode(env.spec().n_agents);
    play(env, policy, explore)
}

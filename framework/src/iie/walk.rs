//! The GC-policy's return ([`Start::Walk`](crate::iie::Start::Walk)): from the env's own s0, the
//! returning method's goal-conditioned policy chooses the agents' actions towards an archived goal,
//! in the real env, instead of `reset_to`. The exploring policy's recurrent state is warmed over
//! the walked steps (as over an imagined prefix), and it explores from the reached state to the end
//! of the episode. Every step is a real env step, so the episode, walk included, is an ordinary
//! real trajectory: nothing is marked imagined, the clock is never reset, and an episode that ends
//! during the walk is returned as it is.

use rand::RngCore;

use crate::env::ResettableMultiAgentEnv;
use crate::episode::Episode;
use crate::error::Result;
use crate::iie::explorer::{FallbackReason, IieExplorer, Imagine, WarmStartPolicy};
use crate::iie::prompt::{Prompt, PromptSpace};
use crate::iie::rollout::PromptCursor;
use crate::runner::{play_on, EpisodeRecorder};

/// What a [`Start::Walk`](crate::iie::Start::Walk) asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Walk {
    pub goal: Prompt,
    pub max_steps: usize,
    /// Whether the exploring policy explores after the walk.
    pub explore: bool,
}

impl IieExplorer {
    /// Walks from the env's current state (just reset) and explores on. Outer `Err`: the env
    /// failed (propagate); inner `Err`: fall back to s0 (nothing to walk, or the walker
    /// failed or chose an unavailable action). `Ok`: the episode and the walked steps.
    pub(crate) fn walk_and_explore(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        policy: &mut dyn WarmStartPolicy,
        walker: &mut dyn Imagine,
        walk: Walk,
        rng: &mut dyn RngCore,
    ) -> Result<std::result::Result<(Episode, usize), FallbackReason>> {
        let length = walk.goal.timestep_to_go.min(walk.max_steps);
        if length == 0 {
            return Ok(Err(FallbackReason::Empty));
        }
        let spec = env.spec();
        let (n, a) = (spec.n_agents, spec.n_actions);
        let space = PromptSpace::of(spec);
        let mut cursor = PromptCursor::new(&walk.goal);
        let mut recorder = EpisodeRecorder::start(env)?;
        policy.begin_episode(n);
        let mut actions = vec![0usize; n];
        let mut avail = vec![false; n * a];
        for step in 1..=length {
            avail.copy_from_slice(env.avail_actions());
            if let Err(e) = walker.walk_actions(&cursor, env.state(), &avail, rng, &mut actions) {
                return Ok(Err(FallbackReason::ImagineFailed(e.to_string())));
            }
            if let Some(i) = (0..n).find(|&i| actions[i] >= a || !avail[i * a + actions[i]]) {
                return Ok(Err(FallbackReason::ImagineFailed(format!(
                    "the walk chose agent {i}'s unavailable action {}",
                    actions[i]
                ))));
            }
            policy.warm_step(env.obs(), &avail, &actions);
            let ended = recorder.step(env, &actions)?;
            let reward = recorder.episode().rewards.last().copied().unwrap_or(0.0);
            cursor.advance(space.to_level_units(reward));
            if ended || step == length {
                walker.walk_ended(env.state(), step);
                self.diagnostics.started_from_imagination += 1;
                if ended {
                    return Ok(Ok((recorder.finish(), step)));
                }
            }
        }
        Ok(Ok((play_on(recorder, env, policy, walk.explore)?, length)))
    }
}

#[cfg(test)]
#[path = "walk_tests.rs"]
mod tests;

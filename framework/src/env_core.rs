//! The bookkeeping every env shares: its spec, the obs/state/mask buffers the trait's views
//! read, the timestep and the episode phase.
//!
//! An env owns one [`EnvCore`] and returns it from
//! [`ResettableMultiAgentEnv::core`](crate::env::ResettableMultiAgentEnv::core); the trait's
//! getters read from it. The step preamble, the truncation rule and the `reset_to` timestep
//! bound live here once instead of in every env:
//!
//! ```ignore
//! fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
//!     self.core.begin_step(actions)?; // not reset, finished, wrong count, unavailable action
//!     // ... apply the actions ...
//!     let mut result = self.core.end_step(terminated); // counts the step, truncates at the limit
//!     result.reward = reward;
//!     Ok(result)
//! }
//! ```

use crate::encoder::ResetTarget;
use crate::env::{check_actions, StepResult};
use crate::error::{Error, Result};
use crate::spec::EnvSpec;

/// Where the env is in its episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Built but never reset (or an episode was lost to an error): `step` is refused.
    NotReset,
    Running,
    /// Terminated or truncated: `step` is refused until the next reset.
    Finished,
}

/// Spec, view buffers, timestep and phase of one env.
///
/// The buffers are public so an env's view code can write them directly (and borrow them
/// alongside its other fields); the timestep and phase change only through the methods, which
/// keeps the episode rules in one place.
#[derive(Debug, Clone)]
pub struct EnvCore {
    spec: EnvSpec,
    /// Per-agent observations, `n_agents * obs_dim`.
    pub obs: Vec<f32>,
    /// Global state, `state_dim`.
    pub state: Vec<f32>,
    /// Available-action masks, `n_agents * n_actions`.
    pub avail: Vec<bool>,
    timestep: usize,
    phase: Phase,
}

impl EnvCore {
    /// Zeroed buffers sized by `spec`, not reset yet.
    pub fn new(spec: EnvSpec) -> Self {
        Self {
            obs: vec![0.0; spec.n_agents * spec.obs_dim],
            state: vec![0.0; spec.state_dim],
            avail: vec![false; spec.n_agents * spec.n_actions],
            timestep: 0,
            phase: Phase::NotReset,
            spec,
        }
    }

    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Steps taken in the current episode (after `reset_to`, the target's timestep).
    pub fn timestep(&self) -> usize {
        self.timestep
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Whether an episode has been started (it may have finished since).
    pub fn started(&self) -> bool {
        self.phase != Phase::NotReset
    }

    /// Starts an episode at `timestep`: 0 from `reset`, the target's from `reset_to`.
    /// `finished` marks a start state that already ends the episode (a restored terminal
    /// state), so the next `step` is refused.
    pub fn start(&mut self, timestep: usize, finished: bool) {
        self.timestep = timestep;
        self.phase = if finished {
            Phase::Finished
        } else {
            Phase::Running
        };
    }

    /// Forgets the episode after an error left it in an unknown state: `step` is refused with
    /// [`Error::NotReset`] until the next reset.
    pub fn abandon(&mut self) {
        self.phase = Phase::NotReset;
    }

    /// The checks before a step changes anything: the episode is running and `actions` has
    /// one available action per agent.
    pub fn begin_step(&self, actions: &[usize]) -> Result<()> {
        match self.phase {
            Phase::NotReset => Err(Error::NotReset),
            Phase::Finished => Err(Error::EpisodeFinished),
            Phase::Running => check_actions(&self.spec, &self.avail, actions),
        }
    }

    /// Counts the step and ends the episode if it `terminated` or reached `episode_limit`;
    /// returns a result with `terminated` and `truncated` set for the env to fill in. A limit
    /// reached on a terminal step is `terminated` only.
    pub fn end_step(&mut self, terminated: bool) -> StepResult {
        self.timestep += 1;
        let truncated = !terminated && self.timestep >= self.spec.episode_limit;
        if terminated || truncated {
            self.phase = Phase::Finished;
        }
        StepResult {
            terminated,
            truncated,
            ..StepResult::default()
        }
    }

    /// Ends a running episode early as truncated, for envs with a time limit of their own
    /// (an external simulator's); does nothing to a result that is already done.
    pub fn truncate(&mut self, result: &mut StepResult) {
        if !result.done() {
            result.truncated = true;
            self.phase = Phase::Finished;
        }
    }

    /// Rejects a target the episode cannot continue from: a timestep at or past
    /// `episode_limit`. Envs whose targets hold only the state vector also use
    /// [`check_target`](Self::check_target).
    pub fn check_target_timestep(&self, target: &ResetTarget) -> Result<()> {
        if target.timestep >= self.spec.episode_limit {
            return Err(Error::InvalidTarget {
                reason: format!(
                    "timestep {} is not below episode_limit {}",
                    target.timestep, self.spec.episode_limit
                ),
            });
        }
        Ok(())
    }

    /// [`check_target_timestep`](Self::check_target_timestep), and the target's values are
    /// one state vector (`state_dim` long).
    pub fn check_target(&self, target: &ResetTarget) -> Result<()> {
        if target.values.len() != self.spec.state_dim {
            return Err(Error::InvalidTarget {
                reason: format!(
                    "{} values, expected state_dim = {}",
                    target.values.len(),
                    self.spec.state_dim
                ),
            });
        }
        self.check_target_timestep(target)
    }
}

#[cfg(test)]
#[path = "env_core_tests.rs"]
mod tests;

//! The environment trait every adapter implements.
//!
//! Observations, state and action masks are read through slices the environment owns, so a step
//! needs no allocation; an adapter author never sees a tensor.

use crate::env_core::EnvCore;
use crate::error::{Error, Result};
use crate::reset_support::ResetSupport;
use crate::spec::EnvSpec;

/// Optional abilities. The defaults say "unsupported"; resetting to a state is its own
/// capability, [`ResettableMultiAgentEnv::reset_support`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Capabilities {
    /// The same state and actions always give the same next state (no hidden randomness).
    pub deterministic_transitions: bool,
    pub render: bool,
}

/// A few named numbers an env reports per step (dead counts, distances) without allocating.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Metrics {
    slots: [Option<(&'static str, f64)>; Metrics::CAPACITY],
}

impl Metrics {
    pub const CAPACITY: usize = 8;

    /// Sets `name` to `value`; silently ignores a ninth distinct name.
    pub fn set(&mut self, name: &'static str, value: f64) {
        for slot in self.slots.iter_mut() {
            match slot {
                Some((n, v)) if *n == name => {
                    *v = value;
                    return;
                }
                None => {
                    *slot = Some((name, value));
                    return;
                }
                _ => {}
            }
        }
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.iter().find(|(n, _)| *n == name).map(|(_, v)| v)
    }

    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.slots.iter().flatten().copied()
    }
}

/// What one `step` returns; observations, state and masks are read from the env afterwards.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepResult {
    pub reward: f32,
    /// The episode ended by the task's own rule (a side died, all prey caught).
    pub terminated: bool,
    /// The episode ended by hitting `episode_limit`.
    pub truncated: bool,
    /// The cooperative team achieved the task (SMAC's `battle_won`).
    pub won: bool,
    pub metrics: Metrics,
}

impl StepResult {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A cooperative multi-agent environment that can be reset to a seed and, optionally, to a
/// given state.
///
/// Required: `core`, `reset` and `step`. The views and the timestep default from the
/// [`EnvCore`]; everything else has a default that says "unsupported".
pub trait ResettableMultiAgentEnv: Send {
    /// The env's spec, view buffers, timestep and phase.
    fn core(&self) -> &EnvCore;

    /// Starts a new episode; the same seed gives the same episode.
    fn reset(&mut self, seed: u64) -> Result<()>;

    /// Applies one action per agent. Errors (never panics) before the first reset, on a wrong
    /// count, an unavailable action, or a finished episode
    /// ([`EnvCore::begin_step`] checks all of these).
    fn step(&mut self, actions: &[usize]) -> Result<StepResult>;

    fn spec(&self) -> &EnvSpec {
        self.core().spec()
    }

    /// Per-agent observations, `n_agents * obs_dim`, row-major by agent.
    fn obs(&self) -> &[f32] {
        &self.core().obs
    }

    /// Global state, `state_dim` features laid out as `spec().state_layout` says.
    fn state(&self) -> &[f32] {
        &self.core().state
    }

    /// Available-action mask, `n_agents * n_actions`, row-major by agent.
    fn avail_actions(&self) -> &[bool] {
        &self.core().avail
    }

    /// Steps taken in the current episode (after `reset_to`, the target's timestep).
    fn timestep(&self) -> usize {
        self.core().timestep()
    }

    /// Whether agent `agent` is still acting; finished agents may only take `noop_action`.
    fn agent_alive(&self, agent: usize) -> bool {
        let _ = agent;
        true
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities::default()
    }

    /// Resetting to a given state (encoder, fidelity and `reset_to` together), if supported.
    /// Envs that implement [`ResetSupport`] return `Some(self)`.
    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        None
    }

    /// Names of the per-step [`Metrics`] this env reports (at most [`Metrics::CAPACITY`]).
    /// Training logs each one's mean over an episode's steps, averaged over episodes, as the
    /// metrics column `env_<name>` (`test_env_<name>` for test episodes); the conformance suite
    /// checks that steps report no undeclared name.
    fn metric_names(&self) -> &[&'static str] {
        &[]
    }

    /// Names of the scalars [`state_summary`](Self::state_summary) reports (at most
    /// [`Metrics::CAPACITY`]).
    fn state_summary_names(&self) -> &[&'static str] {
        &[]
    }

    /// A few named scalars describing `state`, a vector laid out like [`state`](Self::state)
    /// (it may be imagined, so out-of-range values must not panic); names not set mean "not
    /// defined for this state" (e.g. a distance when no pair is alive).
    ///
    /// A generic runner logs them at the states it initialises episodes at (mean health of each
    /// side, how far apart the teams stand), without knowing the env's layout. The conformance
    /// check `state_summary_is_declared` asks that only names from
    /// [`state_summary_names`](Self::state_summary_names) are set, to finite values on the
    /// states the env itself produces, and that no vector, however wrong, panics.
    fn state_summary(&self, state: &[f32]) -> Metrics {
        let _ = state;
        Metrics::default()
    }

    /// A self-contained HTML or SVG rendering of the current state, if rendering is supported.
    fn render_svg(&self) -> Option<String> {
        None
    }

    /// One agent's observation.
    fn agent_obs(&self, agent: usize) -> &[f32] {
        let d = self.spec().obs_dim;
        &self.obs()[agent * d..(agent + 1) * d]
    }

    /// One agent's available-action mask.
    fn agent_avail(&self, agent: usize) -> &[bool] {
        let n = self.spec().n_actions;
        &self.avail_actions()[agent * n..(agent + 1) * n]
    }
}

/// Validates `actions` against the mask: the checks every `step` needs, written once.
pub fn check_actions(spec: &EnvSpec, avail: &[bool], actions: &[usize]) -> Result<()> {
    if actions.len() != spec.n_agents {
        return Err(Error::WrongActionCount {
            expected: spec.n_agents,
            got: actions.len(),
        });
    }
    for (agent, &action) in actions.iter().enumerate() {
        let mask = &avail[agent * spec.n_actions..(agent + 1) * spec.n_actions];
        if action >= spec.n_actions || !mask[action] {
            return Err(Error::IllegalAction {
                agent,
                action,
                available: (0..spec.n_actions).filter(|&a| mask[a]).collect(),
            });
        }
    }
    Ok(())
}

//! The optional ability to start an episode at a given state, which IIE needs to explore from
//! imagined states.
//!
//! It is one capability: an env that can `reset_to` must also say how faithfully and hand out
//! the encoder that turns state vectors into targets. Declaring all three in one trait means
//! none can be claimed without the others.

use crate::encoder::{ResetTarget, StateResetEncoder};
use crate::env::ResettableMultiAgentEnv;
use crate::error::Result;

/// How faithfully [`ResetSupport::reset_to`] restores a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fidelity {
    /// `state()` after `reset_to(decode(s))` equals `s` within `tolerance` (max abs difference).
    Exact { tolerance: f32 },
    /// The env gets close to the target (within `tolerance`) but hidden variables may differ.
    Approximate { tolerance: f32 },
}

impl Fidelity {
    pub fn tolerance(self) -> f32 {
        match self {
            Fidelity::Exact { tolerance } | Fidelity::Approximate { tolerance } => tolerance,
        }
    }

    pub fn is_exact(self) -> bool {
        matches!(self, Fidelity::Exact { .. })
    }
}

/// An env that can be put into a given state. Advertise it from
/// [`ResettableMultiAgentEnv::reset_support`] by returning `Some(self)`.
///
/// Laws the conformance suite checks: the tolerance is finite and non-negative; after
/// `reset_to(encoder().decode(state()))` the state equals the original within the tolerance
/// and the timestep is the target's; whatever `decode` accepts, `reset_to` accepts. The
/// encoder's own laws are on [`StateResetEncoder`].
pub trait ResetSupport: ResettableMultiAgentEnv {
    fn fidelity(&self) -> Fidelity;

    /// Turns (possibly imagined, noisy) state vectors into targets `reset_to` accepts.
    fn encoder(&self) -> &dyn StateResetEncoder;

    /// Puts the env into the target's state and continues the episode from its timestep,
    /// which must be below `episode_limit`. A target that is already terminal finishes the
    /// episode: the next `step` is [`Error::EpisodeFinished`](crate::Error::EpisodeFinished).
    fn reset_to(&mut self, target: &ResetTarget) -> Result<()>;
}

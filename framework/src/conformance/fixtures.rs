//! Deliberately broken envs, each violating exactly one conformance rule. The suite's own tests
//! check that each is caught by its check; they also show adapter authors what each rule means.

use crate::encoder::{Decoded, ResetTarget, StateResetEncoder};
use crate::env::{Capabilities, Metrics, ResettableMultiAgentEnv, StepResult};
use crate::env_core::EnvCore;
use crate::error::{DecodeError, Result};
use crate::reference::{PredatorPrey, PredatorPreyConfig};
use crate::reset_support::{Fidelity, ResetSupport};

/// One defect per variant, named after the check that must catch it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Defect {
    /// The spec claims one more observation feature than the env writes.
    SpecObsDimWrong,
    /// Agent 0's first observation feature is +infinity.
    ObsInfinite,
    /// Agent 0's mask is all false after the first step.
    NoAvailableAction,
    /// Unavailable actions are silently replaced by the no-op.
    AcceptsIllegalActions,
    /// Missing actions are padded with no-ops, extra ones dropped.
    AcceptsWrongActionCount,
    /// A finished episode silently restarts on the next step.
    StepsAfterEnd,
    /// A step before the first reset silently resets with seed 0.
    StepsBeforeReset,
    /// Truncation at the limit is never reported; the episode restarts silently.
    NeverTruncates,
    /// reset ignores its seed and draws from a counter instead.
    IgnoresSeed,
    /// Reports the inner env's metrics without declaring them.
    UndeclaredMetric,
    /// Summarises states with the inner env's names without declaring them.
    UndeclaredSummary,
    /// Summarises states with a declared name set to NaN.
    NonFiniteSummary,
    /// state_summary panics on a state with NaN in it (as an imagined one may be).
    SummaryPanicsOnNan,
    /// Declares exact reset_to with a NaN tolerance, which every round trip would pass.
    NanTolerance,
    /// reset_to ignores the target's timestep and state, restarting from seed 0.
    LossyResetTo,
    /// decode panics on NaN instead of returning an error.
    DecodePanicsOnNan,
    /// decode moves off-grid values only half-way to the grid, so a second decode moves them again.
    DecodeNotProjection,
}

impl Defect {
    pub const ALL: [Defect; 17] = [
        Defect::SpecObsDimWrong,
        Defect::ObsInfinite,
        Defect::NoAvailableAction,
        Defect::AcceptsIllegalActions,
        Defect::AcceptsWrongActionCount,
        Defect::StepsAfterEnd,
        Defect::StepsBeforeReset,
        Defect::NeverTruncates,
        Defect::IgnoresSeed,
        Defect::UndeclaredMetric,
        Defect::UndeclaredSummary,
        Defect::NonFiniteSummary,
        Defect::SummaryPanicsOnNan,
        Defect::NanTolerance,
        Defect::LossyResetTo,
        Defect::DecodePanicsOnNan,
        Defect::DecodeNotProjection,
    ];

    /// The conformance check that must catch this defect.
    pub fn caught_by(self) -> &'static str {
        match self {
            Defect::SpecObsDimWrong => "spec_is_consistent",
            Defect::ObsInfinite => "values_are_finite_and_in_layout",
            Defect::NoAvailableAction => "every_agent_has_an_action",
            Defect::AcceptsIllegalActions => "illegal_action_is_error",
            Defect::AcceptsWrongActionCount => "wrong_action_count_is_error",
            Defect::StepsAfterEnd => "step_after_end_is_error",
            Defect::StepsBeforeReset => "step_before_reset_is_error",
            Defect::NeverTruncates => "episodes_end_by_limit",
            Defect::IgnoresSeed => "same_seed_same_rollout",
            Defect::UndeclaredMetric => "metrics_are_declared",
            Defect::UndeclaredSummary | Defect::NonFiniteSummary | Defect::SummaryPanicsOnNan => {
                "state_summary_is_declared"
            }
            Defect::NanTolerance => "reset_tolerance_is_valid",
            Defect::LossyResetTo => "reset_to_round_trip",
            Defect::DecodePanicsOnNan => "decode_survives_garbage",
            Defect::DecodeNotProjection => "decode_is_projection",
        }
    }
}

/// The reference predator-prey env with one [`Defect`]. Its core holds a copy of the inner
/// env's views (with the defect applied); the inner env keeps the episode's phase.
#[derive(Debug)]
pub struct BrokenEnv {
    inner: PredatorPrey,
    defect: Defect,
    core: EnvCore,
    encoder: BrokenEncoder,
    seed: u64,
    resets: u64,
    inner_done: bool,
}

#[derive(Debug)]
struct BrokenEncoder {
    inner: PredatorPrey,
    defect: Defect,
}

impl StateResetEncoder for BrokenEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        let enc = self.inner.encoder();
        match self.defect {
            Defect::DecodePanicsOnNan if state.iter().any(|v| v.is_nan()) => panic!("NaN in state"),
            Defect::DecodeNotProjection => {
                let mut decoded = enc.decode(state)?;
                for (v, &x) in decoded.target.values.iter_mut().zip(state) {
                    *v = 0.5 * (*v + x.clamp(0.0, 1.0));
                }
                Ok(decoded)
            }
            _ => enc.decode(state),
        }
    }

    fn encode(&self, target: &ResetTarget) -> Vec<f32> {
        target.values.clone()
    }
}

impl BrokenEnv {
    pub fn new(defect: Defect) -> Self {
        let inner =
            PredatorPrey::new(PredatorPreyConfig::default()).expect("default config is valid");
        let mut spec = inner.spec().clone();
        if defect == Defect::SpecObsDimWrong {
            spec.obs_dim += 1;
        }
        let mut core = EnvCore::new(spec);
        // SpecObsDimWrong: the views keep the inner env's sizes, which the spec misstates.
        core.obs = inner.obs().to_vec();
        Self {
            encoder: BrokenEncoder {
                inner: inner.clone(),
                defect,
            },
            inner,
            defect,
            core,
            seed: 0,
            resets: 0,
            inner_done: false,
        }
    }

    fn refresh(&mut self) {
        let core = &mut self.core;
        core.obs.copy_from_slice(self.inner.obs());
        core.state.copy_from_slice(self.inner.state());
        core.avail.copy_from_slice(self.inner.avail_actions());
        if self.defect == Defect::ObsInfinite {
            core.obs[0] = f32::INFINITY;
        }
        if self.defect == Defect::NoAvailableAction && self.inner.timestep() > 0 {
            let n = core.spec().n_actions;
            core.avail[..n].fill(false);
        }
    }
}

impl ResettableMultiAgentEnv for BrokenEnv {
    fn core(&self) -> &EnvCore {
        &self.core
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        self.resets += 1;
        self.seed = seed;
        let seed = if self.defect == Defect::IgnoresSeed {
            self.resets
        } else {
            seed
        };
        self.inner.reset(seed)?;
        self.inner_done = false;
        self.refresh();
        Ok(())
    }

    fn step(&mut self, actions: &[usize]) -> Result<StepResult> {
        let n = self.spec().n_agents;
        let na = self.spec().n_actions;
        let mut fixed: Vec<usize> = actions.to_vec();
        match self.defect {
            Defect::AcceptsIllegalActions => {
                for (a, act) in fixed.iter_mut().enumerate().take(n) {
                    if *act >= na || !self.core.avail[a * na + *act] {
                        *act = 0;
                    }
                }
            }
            Defect::AcceptsWrongActionCount => fixed.resize(n, 0),
            Defect::StepsAfterEnd if self.inner_done => {
                self.inner.reset(0)?;
                self.refresh();
            }
            Defect::StepsBeforeReset if self.resets == 0 => {
                self.reset(0)?;
            }
            _ => {}
        }
        let mut r = self.inner.step(&fixed)?;
        self.inner_done = r.done();
        if self.defect == Defect::NeverTruncates && r.truncated {
            // Hide the end and carry on in a fresh episode (the same one for every instance).
            r.truncated = false;
            self.inner.reset(0)?;
            self.inner_done = false;
        }
        self.refresh();
        Ok(r)
    }

    fn timestep(&self) -> usize {
        self.inner.timestep()
    }

    fn agent_alive(&self, agent: usize) -> bool {
        self.inner.agent_alive(agent)
    }

    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }

    fn metric_names(&self) -> &[&'static str] {
        if self.defect == Defect::UndeclaredMetric {
            return &[];
        }
        self.inner.metric_names()
    }

    fn state_summary_names(&self) -> &[&'static str] {
        if self.defect == Defect::UndeclaredSummary {
            return &[];
        }
        self.inner.state_summary_names()
    }

    fn state_summary(&self, state: &[f32]) -> Metrics {
        if self.defect == Defect::SummaryPanicsOnNan && state.iter().any(|v| v.is_nan()) {
            panic!("NaN in state");
        }
        let mut summary = self.inner.state_summary(state);
        if let (Defect::NonFiniteSummary, Some(&name)) =
            (self.defect, self.inner.state_summary_names().first())
        {
            summary.set(name, f64::NAN);
        }
        summary
    }

    fn reset_support(&mut self) -> Option<&mut dyn ResetSupport> {
        Some(self)
    }
}

impl ResetSupport for BrokenEnv {
    fn fidelity(&self) -> Fidelity {
        if self.defect == Defect::NanTolerance {
            return Fidelity::Exact {
                tolerance: f32::NAN,
            };
        }
        self.inner.fidelity()
    }

    fn encoder(&self) -> &dyn StateResetEncoder {
        &self.encoder
    }

    fn reset_to(&mut self, target: &ResetTarget) -> Result<()> {
        if self.defect == Defect::LossyResetTo {
            self.inner.reset(0)?;
        } else {
            self.inner.reset_to(target)?;
        }
        self.inner_done = false;
        self.refresh();
        Ok(())
    }
}

//! Prompts: timestep-to-go T in 0..=E_max, return-to-go R in 0..=20 (levels), influence I in
//! 0..=10, and how they become the three features of the GPT's prompt token.

use serde::{Deserialize, Serialize};

use crate::iie::influence::INFLUENCE_LEVELS;
use crate::spec::EnvSpec;

/// Return-to-go levels 0..=20 (the paper's "max RTG 20").
pub const RETURN_LEVELS: usize = 21;

/// One prompt as the prompt generator predicts it and a segment is described.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Prompt {
    /// Transitions from s0 to the target state.
    pub timestep_to_go: usize,
    /// Level 0..=20 of the return collected on the way (see [`PromptSpace::return_level`]).
    pub return_to_go: usize,
    /// Influence level 0..=10 of the target state.
    pub influence: usize,
}

/// The ranges a prompt lives in, fixed per environment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PromptSpace {
    /// E_max: the largest timestep-to-go (the paper's context length, Tab. "maximal timesteps").
    pub max_timestep: usize,
    /// The env's return bounds; returns map linearly onto levels 0..=20.
    pub return_low: f32,
    pub return_high: f32,
}

impl PromptSpace {
    /// E_max = the env's episode limit; return bounds from the spec.
    pub fn of(spec: &EnvSpec) -> Self {
        Self {
            max_timestep: spec.episode_limit,
            return_low: spec.return_bounds.0,
            return_high: spec.return_bounds.1,
        }
    }

    pub fn timestep_classes(&self) -> usize {
        self.max_timestep + 1
    }

    fn return_span(&self) -> f32 {
        (self.return_high - self.return_low).max(f32::EPSILON)
    }

    /// A return expressed in level units (20 units = the env's whole return range). Rewards fed
    /// to and predicted by the imagination model use these units, so decrementing R by a
    /// predicted reward stays on the prompt's scale.
    pub fn to_level_units(&self, reward: f32) -> f32 {
        reward * (RETURN_LEVELS - 1) as f32 / self.return_span()
    }

    /// The inverse of [`to_level_units`](Self::to_level_units) (a reward in env units).
    pub fn from_level_units(&self, units: f32) -> f32 {
        units * self.return_span() / (RETURN_LEVELS - 1) as f32
    }

    /// Rounds a return onto its level 0..=20, clamping outside the env's bounds.
    pub fn return_level(&self, episode_return: f32) -> usize {
        let units = self.to_level_units(episode_return - self.return_low);
        units.round().clamp(0.0, (RETURN_LEVELS - 1) as f32) as usize
    }

    /// Normalised distance between prompts for demonstration retrieval: each component scaled
    /// to [0, 1] by its range; components an ablation removes are ignored.
    pub fn distance(&self, a: &Prompt, b: &Prompt, ablation: &PromptAblation) -> f32 {
        let d = |x: usize, y: usize, range: usize| {
            let v = (x as f32 - y as f32) / range.max(1) as f32;
            v * v
        };
        let mut sum = 0.0;
        if ablation.timestep_to_go {
            sum += d(a.timestep_to_go, b.timestep_to_go, self.max_timestep);
        }
        if ablation.return_to_go {
            sum += d(a.return_to_go, b.return_to_go, RETURN_LEVELS - 1);
        }
        if ablation.influence {
            sum += d(a.influence, b.influence, INFLUENCE_LEVELS - 1);
        }
        sum.sqrt()
    }

    /// The prompt token's three features `[T / E_max, R / 20, I / 10]`, R in level units;
    /// ablated components are zero.
    pub fn features(
        &self,
        timestep_to_go: usize,
        return_to_go: f32,
        influence: usize,
        ablation: &PromptAblation,
    ) -> [f32; 3] {
        [
            if ablation.timestep_to_go {
                timestep_to_go as f32 / self.max_timestep.max(1) as f32
            } else {
                0.0
            },
            if ablation.return_to_go {
                return_to_go / (RETURN_LEVELS - 1) as f32
            } else {
                0.0
            },
            if ablation.influence {
                influence as f32 / (INFLUENCE_LEVELS - 1) as f32
            } else {
                0.0
            },
        ]
    }
}

/// Which prompt parts are used (the paper's ablations). RTG only: `influence = false, demonstration = false`; IV only: `return_to_go = false,
/// demonstration = false`; IIE-wo-T: `demonstration = false`; IIE-wo-IV: `influence = false`;
/// IIE-wo-RTG: `return_to_go = false`. The BC returning method turns all four off: the model
/// sees no prompt (the sampled timestep-to-go still decides how long it imagines).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PromptAblation {
    /// The timestep-to-go feature of the prompt token (and in retrieval distances).
    pub timestep_to_go: bool,
    pub return_to_go: bool,
    pub influence: bool,
    /// Prepend the nearest stored demonstration before imagining.
    pub demonstration: bool,
}

impl Default for PromptAblation {
    fn default() -> Self {
        Self {
            timestep_to_go: true,
            return_to_go: true,
            influence: true,
            demonstration: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space() -> PromptSpace {
        PromptSpace {
            max_timestep: 60,
            return_low: 0.0,
            return_high: 40.0,
        }
    }

    #[test]
    fn returns_map_onto_21_levels_and_clamp() {
        let s = space();
        assert_eq!(s.return_level(0.0), 0);
        assert_eq!(s.return_level(40.0), 20);
        assert_eq!(s.return_level(21.0), 11); // 10.5 units rounds up
        assert_eq!(s.return_level(-5.0), 0);
        assert_eq!(s.return_level(400.0), 20);
        assert!((s.from_level_units(s.to_level_units(3.0)) - 3.0).abs() < 1e-6);
    }

    #[test]
    fn distance_ignores_ablated_components() {
        let s = space();
        let a = Prompt {
            timestep_to_go: 30,
            return_to_go: 0,
            influence: 0,
        };
        let b = Prompt {
            timestep_to_go: 30,
            return_to_go: 20,
            influence: 10,
        };
        let full = PromptAblation::default();
        assert!((s.distance(&a, &b, &full) - 2f32.sqrt()).abs() < 1e-6);
        let wo_both = PromptAblation {
            return_to_go: false,
            influence: false,
            ..full
        };
        assert_eq!(s.distance(&a, &b, &wo_both), 0.0);
        assert_eq!(s.features(30, 10.0, 5, &full), [0.5, 0.5, 0.5]);
        assert_eq!(s.features(30, 10.0, 5, &wo_both), [0.5, 0.0, 0.0]);
        let none = PromptAblation {
            timestep_to_go: false,
            demonstration: false,
            ..wo_both
        };
        assert_eq!(
            s.features(30, 10.0, 5, &none),
            [0.0; 3],
            "BC sees no prompt"
        );
        let c = Prompt {
            timestep_to_go: 0,
            ..a
        };
        assert_eq!(s.distance(&a, &c, &none), 0.0);
        assert!(s.distance(&a, &c, &full) > 0.0);
    }
}

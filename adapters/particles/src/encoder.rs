//! State vector -> reset target: reject NaN, clamp positions into the arena and velocities to
//! the speed caps (per axis, then by norm), snap goals and symbols to one-hots.

use iie_framework::encoder::{project_to_layout, Decoded, ResetTarget, StateResetEncoder};
use iie_framework::error::DecodeError;
use iie_framework::spec::StateLayout;

use crate::roster::Roster;
use crate::state::velocity_offsets;

/// Relative slack before a speed counts as above its cap: the env's own capped velocities
/// may exceed it by a rounding error, and those must decode unchanged.
const SPEED_SLACK: f32 = 1e-5;

#[derive(Debug, Clone)]
pub struct ParticlesEncoder {
    layout: StateLayout,
    roster: Roster,
}

impl ParticlesEncoder {
    pub fn new(layout: StateLayout, roster: Roster) -> Self {
        Self { layout, roster }
    }

    pub fn layout(&self) -> &StateLayout {
        &self.layout
    }
}

impl StateResetEncoder for ParticlesEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        let (mut values, mut report) = project_to_layout(&self.layout, state)?;
        let mut moved = false;
        for (k, cap) in velocity_offsets(&self.roster) {
            let (vx, vy) = (values[k], values[k + 1]);
            let speed = (vx * vx + vy * vy).sqrt();
            if speed > cap * (1.0 + SPEED_SLACK) {
                let s = cap / speed;
                values[k] = vx * s;
                values[k + 1] = vy * s;
                report.clamped += 2;
                moved = true;
            }
        }
        if moved {
            let (low, high) = self.layout.bounds();
            let mut sq = 0.0f64;
            report.max_abs = 0.0;
            for i in 0..state.len() {
                let original = if state[i].is_infinite() {
                    state[i].clamp(low[i], high[i])
                } else {
                    state[i]
                };
                let d = (original - values[i]).abs();
                report.max_abs = report.max_abs.max(d);
                sq += f64::from(d) * f64::from(d);
            }
            report.distance = sq.sqrt() as f32;
        }
        Ok(Decoded {
            target: ResetTarget {
                timestep: 0,
                values,
            },
            report,
        })
    }

    fn encode(&self, target: &ResetTarget) -> Vec<f32> {
        target.values.clone()
    }
}

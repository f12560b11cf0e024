//! The global state is MuJoCo's physics state (`mj_getState` with qpos | qvel | act) in f32,
//! one layout group per joint coordinate. The same projection (wrap unlimited hinges, clamp to
//! the layout, normalise quaternions) runs on the encoder's input and on the simulator after
//! every step, so the simulator always sits exactly on a state vector: `reset_to` of a state
//! the env produced restores it bit for bit.

use std::f32::consts::PI;

use iie_framework::encoder::ProjectionReport;
use iie_framework::spec::StateLayout;

/// `mj_getState` / `mj_setState` components the state vector holds.
pub const STATE_SPEC: u32 = 2 | 4 | 8; // mjSTATE_QPOS | mjSTATE_QVEL | mjSTATE_ACT

/// A quaternion whose norm is this close to 1 is left alone, so projecting twice changes
/// nothing (normalising in f32 is not exactly idempotent).
const QUAT_NORM_SLACK: f32 = 1e-5;

#[derive(Debug, Clone, PartialEq)]
pub struct StateMap {
    pub layout: StateLayout,
    low: Vec<f32>,
    high: Vec<f32>,
    /// State indices of unlimited, spring-free hinges: wrapped into [-pi, pi].
    wrapped: Vec<usize>,
    /// First state index of each quaternion (free and ball joints).
    quats: Vec<usize>,
}

impl StateMap {
    pub fn new(layout: StateLayout, wrapped: Vec<usize>, quats: Vec<usize>) -> Self {
        let (low, high) = layout.bounds();
        Self {
            layout,
            low,
            high,
            wrapped,
            quats,
        }
    }

    pub fn len(&self) -> usize {
        self.low.len()
    }

    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }

    /// Projects finite values in place: wrap, clamp, normalise. Returns (clamped, snapped)
    /// counts; NaN must have been rejected before.
    pub fn project(&self, values: &mut [f32]) -> (usize, usize) {
        let mut clamped = 0;
        let mut snapped = 0;
        for &i in &self.wrapped {
            let v = values[i];
            if v.is_finite() && !(-PI..=PI).contains(&v) {
                values[i] = (v + PI).rem_euclid(2.0 * PI) - PI;
                snapped += 1;
            }
        }
        for (i, v) in values.iter_mut().enumerate() {
            if *v < self.low[i] || *v > self.high[i] {
                *v = v.clamp(self.low[i], self.high[i]);
                clamped += 1;
            }
        }
        for &q in &self.quats {
            let quat = &mut values[q..q + 4];
            let norm = quat.iter().map(|x| x * x).sum::<f32>().sqrt();
            if (norm - 1.0).abs() <= QUAT_NORM_SLACK {
                continue;
            }
            snapped += 1;
            if norm < 1e-6 {
                quat.copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
            } else {
                quat.iter_mut().for_each(|x| *x /= norm);
            }
        }
        (clamped, snapped)
    }

    /// Projects an arbitrary vector (infinities become the nearest bound) and reports the move.
    pub fn project_report(&self, input: &[f32]) -> (Vec<f32>, ProjectionReport) {
        let mut out = input.to_vec();
        let infinite = out.iter().filter(|v| v.is_infinite()).count();
        let (clamped, snapped) = self.project(&mut out);
        let mut report = ProjectionReport {
            clamped,
            snapped,
            infinite,
            ..ProjectionReport::default()
        };
        let mut sq = 0.0f64;
        for (i, (&x, &y)) in input.iter().zip(&out).enumerate() {
            let x = if x.is_infinite() {
                x.clamp(self.low[i], self.high[i])
            } else {
                x
            };
            let d = (x - y).abs();
            report.max_abs = report.max_abs.max(d);
            sq += f64::from(d) * f64::from(d);
        }
        report.distance = sq.sqrt() as f32;
        (out, report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::spec::FeatureKind;

    fn map() -> StateMap {
        let layout = StateLayout::new()
            .with(
                "qpos.slide",
                1,
                FeatureKind::Continuous {
                    low: -1.0,
                    high: 1.0,
                },
            )
            .with(
                "qpos.hinge",
                1,
                FeatureKind::Continuous { low: -PI, high: PI },
            )
            .with(
                "qpos.ball.quat",
                4,
                FeatureKind::Continuous {
                    low: -1.0,
                    high: 1.0,
                },
            );
        StateMap::new(layout, vec![1], vec![2])
    }

    #[test]
    fn projection_clamps_wraps_normalises_and_is_idempotent() {
        let m = map();
        let (out, report) = m.project_report(&[3.0, 1.5 * PI, 0.5, 0.5, 0.5, 0.0]);
        assert_eq!(out[0], 1.0);
        assert!((out[1] + 0.5 * PI).abs() < 1e-5, "{}", out[1]);
        let norm: f32 = out[2..].iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-6);
        assert_eq!(report.clamped, 1);
        assert_eq!(report.snapped, 2);
        let (again, report2) = m.project_report(&out);
        assert_eq!(again, out);
        assert_eq!(report2.distance, 0.0);
    }

    #[test]
    fn a_zero_quaternion_becomes_identity_and_infinities_the_bounds() {
        let (out, report) = map().project_report(&[f32::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(out, vec![1.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(report.infinite, 1);
    }
}

//! State-to-reset encoders: the paper's "distribution class" that turns a (possibly imagined,
//! noisy) global state vector into a reset the environment can actually take.

use serde::{Deserialize, Serialize};

use crate::error::DecodeError;
use crate::spec::{FeatureKind, StateLayout};

/// A valid reset: the env's own encoding of everything it needs, plus where in the episode to
/// continue. Produced by [`StateResetEncoder::decode`]; consumed by `reset_to`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResetTarget {
    /// Episode step the env continues from (the imagined prefix's length in IIE).
    pub timestep: usize,
    /// Env-defined values; for most envs the projected state vector itself.
    pub values: Vec<f32>,
}

/// How far `decode` had to move the input to make it valid.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ProjectionReport {
    /// Euclidean distance between the input (infinities replaced by the nearest bound) and
    /// `encode(decoded)`.
    pub distance: f32,
    /// Largest single-feature change.
    pub max_abs: f32,
    /// Features clamped into bounds.
    pub clamped: usize,
    /// Features that were +/- infinity.
    pub infinite: usize,
    /// Features snapped to a one-hot, binary or discrete grid.
    pub snapped: usize,
}

/// A decoded target and what it cost to get there.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    pub target: ResetTarget,
    pub report: ProjectionReport,
}

/// Turns any state vector into a valid [`ResetTarget`] or a clear error, and back.
///
/// Laws the conformance suite checks: `decode` never panics (NaN, infinities, huge values, wrong
/// lengths); `decode(encode(decode(x).target))` equals `decode(x)` (it is a projection); after
/// `reset_to(decode(env.state()))` the env's state equals the original within its tolerance.
pub trait StateResetEncoder: Send + Sync {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError>;
    fn encode(&self, target: &ResetTarget) -> Vec<f32>;
}

/// Projects `state` onto `layout` feature by feature: clamp continuous values, snap discrete,
/// binary and one-hot groups, reject NaN and wrong lengths. The building block most encoders
/// start from.
pub fn project_to_layout(
    layout: &StateLayout,
    state: &[f32],
) -> Result<(Vec<f32>, ProjectionReport), DecodeError> {
    if state.len() != layout.len() {
        return Err(DecodeError::WrongLength {
            expected: layout.len(),
            got: state.len(),
        });
    }
    if let Some(index) = state.iter().position(|v| v.is_nan()) {
        let group = layout
            .group_of(index)
            .map_or_else(String::new, |g| g.name.clone());
        return Err(DecodeError::NotANumber { index, group });
    }
    let mut out = state.to_vec();
    let mut report = ProjectionReport::default();
    for group in layout.groups() {
        let (low, high) = group.kind.bounds();
        let values = &mut out[group.range()];
        for v in values.iter_mut() {
            if v.is_infinite() {
                report.infinite += 1;
            }
            if *v < low || *v > high {
                report.clamped += 1;
                *v = v.clamp(low, high);
            }
        }
        match group.kind {
            FeatureKind::Continuous { .. } => {}
            FeatureKind::Discrete { low, high, levels } => {
                let steps = levels.saturating_sub(1).max(1) as f32;
                for v in values.iter_mut() {
                    let snapped =
                        low + ((*v - low) / (high - low) * steps).round() / steps * (high - low);
                    if snapped != *v {
                        report.snapped += 1;
                        *v = snapped;
                    }
                }
            }
            FeatureKind::Binary => {
                for v in values.iter_mut() {
                    let snapped = if *v >= 0.5 { 1.0 } else { 0.0 };
                    if snapped != *v {
                        report.snapped += 1;
                        *v = snapped;
                    }
                }
            }
            FeatureKind::OneHot { allow_none } => {
                let (best, best_value) = values.iter().copied().enumerate().fold(
                    (0, f32::NEG_INFINITY),
                    |acc, (i, v)| if v > acc.1 { (i, v) } else { acc },
                );
                let none = allow_none && best_value < 0.5;
                for (i, v) in values.iter_mut().enumerate() {
                    let snapped = if !none && i == best { 1.0 } else { 0.0 };
                    if snapped != *v {
                        report.snapped += 1;
                        *v = snapped;
                    }
                }
            }
        }
    }
    let (low, high) = layout.bounds();
    let mut sq = 0.0f64;
    for i in 0..state.len() {
        let original = if state[i].is_infinite() {
            state[i].clamp(low[i], high[i])
        } else {
            state[i]
        };
        let d = (original - out[i]).abs();
        report.max_abs = report.max_abs.max(d);
        sq += f64::from(d) * f64::from(d);
    }
    report.distance = sq.sqrt() as f32;
    Ok((out, report))
}

/// An encoder whose reset target is the projected state vector itself: enough for envs whose
/// state holds everything a reset needs (the reference predator-prey env).
#[derive(Debug, Clone)]
pub struct LayoutEncoder {
    layout: StateLayout,
}

impl LayoutEncoder {
    pub fn new(layout: StateLayout) -> Self {
        Self { layout }
    }

    pub fn layout(&self) -> &StateLayout {
        &self.layout
    }
}

impl StateResetEncoder for LayoutEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        let (values, report) = project_to_layout(&self.layout, state)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> StateLayout {
        StateLayout::new()
            .with(
                "hp",
                2,
                FeatureKind::Continuous {
                    low: 0.0,
                    high: 1.0,
                },
            )
            .with(
                "cell",
                1,
                FeatureKind::Discrete {
                    low: 0.0,
                    high: 1.0,
                    levels: 5,
                },
            )
            .with("alive", 1, FeatureKind::Binary)
            .with("type", 3, FeatureKind::OneHot { allow_none: false })
    }

    #[test]
    fn projection_clamps_snaps_and_reports() {
        let (out, report) = project_to_layout(
            &layout(),
            &[1.5, f32::NEG_INFINITY, 0.3, 0.7, 0.2, 0.9, 0.1],
        )
        .unwrap();
        assert_eq!(out, vec![1.0, 0.0, 0.25, 1.0, 0.0, 1.0, 0.0]);
        assert_eq!(report.clamped, 2);
        assert_eq!(report.infinite, 1);
        assert_eq!(report.snapped, 5);
        assert!(report.max_abs > 0.49 && report.max_abs < 0.51, "{report:?}");
    }

    #[test]
    fn nan_and_wrong_length_are_errors_naming_the_feature() {
        let err =
            project_to_layout(&layout(), &[0.0, 0.0, f32::NAN, 0.0, 1.0, 0.0, 0.0]).unwrap_err();
        assert_eq!(
            err,
            DecodeError::NotANumber {
                index: 2,
                group: "cell".into()
            }
        );
        let err = project_to_layout(&layout(), &[0.0; 3]).unwrap_err();
        assert_eq!(
            err,
            DecodeError::WrongLength {
                expected: 7,
                got: 3
            }
        );
    }

    #[test]
    fn projection_is_idempotent() {
        let enc = LayoutEncoder::new(layout());
        let once = enc.decode(&[0.6, -3.0, 0.61, 0.2, 0.3, 0.3, 0.31]).unwrap();
        let twice = enc.decode(&enc.encode(&once.target)).unwrap();
        assert_eq!(once.target, twice.target);
        assert_eq!(twice.report.distance, 0.0);
    }
}

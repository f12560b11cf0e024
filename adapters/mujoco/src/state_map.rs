//! The global state is MuJoCo's physics state (`mj_getState` with qpos | qvel | act) in f32,
//! one layout group per joint coordinate. The same projection (wrap unlimited hinges, clamp to
//! the layout, normalise quaternions) runs on the encoder's input and on the simulator after
//! every step, so the simulator always sits exactly on a state vector: `reset_to` of a state
//! the env produced restores it bit for bit.

use std::f32::consts::PI;

use iie_framework::encoder::ProjectionReport;
use iie_framework::spec::{FeatureKind, StateLayout};
use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase};

use crate::description::SceneDescription;
use crate::error::MujocoError;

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

// Building the map from a model and its description.

pub(crate) fn joint_name(model: &MjModel, j: usize) -> String {
    model
        .id_to_name(MjtObjBase::mjOBJ_JOINT, j)
        .filter(|n| !n.is_empty())
        .map_or_else(|| format!("joint{j}"), str::to_string)
}

fn continuous(low: f64, high: f64) -> FeatureKind {
    FeatureKind::Continuous {
        low: low as f32,
        high: high as f32,
    }
}

/// Positional coordinates that take bounds: slide/hinge 1, free 3 (xyz), ball 0.
pub(crate) fn positional(kind: MjtJoint) -> usize {
    match kind {
        MjtJoint::mjJNT_FREE => 3,
        MjtJoint::mjJNT_BALL => 0,
        _ => 1,
    }
}

pub(crate) fn build_state_map(
    file: &str,
    d: &SceneDescription,
    model: &MjModel,
) -> Result<StateMap, MujocoError> {
    for name in d.joints.keys() {
        if model.name_to_id(MjtObjBase::mjOBJ_JOINT, name).is_none() {
            return Err(MujocoError::scene(
                file,
                format!("joints.{name}"),
                "the model has no joint of that name",
            ));
        }
    }
    let mut layout = StateLayout::new();
    let mut wrapped = Vec::new();
    let mut quats = Vec::new();
    let njnt = model.ffi().njnt as usize;
    let (types, ranges, limited, stiffness) = (
        model.jnt_type(),
        model.jnt_range(),
        model.jnt_limited(),
        model.jnt_stiffness(),
    );
    let axes = ["x", "y", "z"];
    for j in 0..njnt {
        let name = joint_name(model, j);
        let bounds = d.joints.get(&name);
        let field = format!("joints.{name}");
        let n_pos = positional(types[j]);
        let explicit = match bounds.map(|b| (&b.low, &b.high)) {
            Some((Some(low), Some(high))) => {
                if low.len() != n_pos || high.len() != n_pos {
                    return Err(MujocoError::scene(
                        file,
                        &field,
                        format!(
                            "low and high need {n_pos} value(s) for this joint ({} given)",
                            low.len().max(high.len())
                        ),
                    ));
                }
                let ordered = |(l, h): (&f64, &f64)| l.is_finite() && h.is_finite() && l < h;
                if !low.iter().zip(high).all(ordered) {
                    return Err(MujocoError::scene(
                        file,
                        &field,
                        "low must be below high (finite numbers)",
                    ));
                }
                Some((low.clone(), high.clone()))
            }
            Some((None, None)) | None => None,
            _ => return Err(MujocoError::scene(file, &field, "give both low and high")),
        };
        match types[j] {
            MjtJoint::mjJNT_FREE | MjtJoint::mjJNT_BALL => {
                if types[j] == MjtJoint::mjJNT_FREE {
                    let (low, high) = explicit.ok_or_else(|| {
                        MujocoError::scene(
                            file,
                            &field,
                            "a free joint needs position bounds: low = [x, y, z], high = [x, y, z]",
                        )
                    })?;
                    for k in 0..3 {
                        layout.push(
                            format!("qpos.{name}.{}", axes[k]),
                            1,
                            continuous(low[k], high[k]),
                        );
                    }
                }
                quats.push(layout.len());
                layout.push(format!("qpos.{name}.quat"), 4, continuous(-1.0, 1.0));
            }
            kind => {
                let (low, high) = match explicit {
                    Some((l, h)) => (l[0], h[0]),
                    None if limited[j] => (
                        ranges[j][0] - d.limit_margin,
                        ranges[j][1] + d.limit_margin,
                    ),
                    None if kind == MjtJoint::mjJNT_HINGE && stiffness[j] == 0.0 => {
                        wrapped.push(layout.len());
                        (-std::f64::consts::PI, std::f64::consts::PI)
                    }
                    None => {
                        return Err(MujocoError::scene(
                            file,
                            &field,
                            "the joint is unlimited: give its bounds as low = [..], high = [..] (they become the state layout's bounds and the simulator is kept inside them)",
                        ))
                    }
                };
                layout.push(format!("qpos.{name}"), 1, continuous(low, high));
            }
        }
    }
    for j in 0..njnt {
        let name = joint_name(model, j);
        let dofs = match types[j] {
            MjtJoint::mjJNT_FREE => 6,
            MjtJoint::mjJNT_BALL => 3,
            _ => 1,
        };
        let limit = d
            .joints
            .get(&name)
            .and_then(|b| b.qvel)
            .unwrap_or(d.qvel_limit);
        if !(limit.is_finite() && limit > 0.0) {
            return Err(MujocoError::scene(
                file,
                format!("joints.{name}.qvel"),
                "must be a positive number",
            ));
        }
        layout.push(format!("qvel.{name}"), dofs, continuous(-limit, limit));
    }
    let (actnum, actlimited, actrange) = (
        model.actuator_actnum(),
        model.actuator_actlimited(),
        model.actuator_actrange(),
    );
    for u in 0..model.ffi().nu as usize {
        let n = actnum[u].max(0) as usize;
        if n == 0 {
            continue;
        }
        let name = model
            .id_to_name(MjtObjBase::mjOBJ_ACTUATOR, u)
            .map_or_else(|| format!("actuator{u}"), str::to_string);
        let (low, high) = if actlimited[u] {
            (actrange[u][0], actrange[u][1])
        } else {
            (-d.act_limit, d.act_limit)
        };
        layout.push(format!("act.{name}"), n, continuous(low, high));
    }
    let expected = model.state_size(STATE_SPEC);
    if layout.len() != expected {
        return Err(MujocoError::scene(
            file,
            "mjcf",
            format!(
                "internal: layout covers {} values but mj_stateSize is {expected}",
                layout.len()
            ),
        ));
    }
    Ok(StateMap::new(layout, wrapped, quats))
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

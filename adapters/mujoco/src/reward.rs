//! The team reward from the description's `[reward]` table.

use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase};

use crate::Data;

use crate::description::RewardDescription;
use crate::observe::Point;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Distance {
    from: Point,
    to: Point,
    planar: bool,
}

impl Distance {
    fn parse(model: &MjModel, from: &str, to: &str, planar: bool) -> Result<Self, String> {
        Ok(Self {
            from: Point::parse(model, from)?,
            to: Point::parse(model, to)?,
            planar,
        })
    }

    fn measure(&self, data: &Data) -> f64 {
        let (a, b) = (self.from.position(data), self.to.position(data));
        let dims = if self.planar { 2 } else { 3 };
        (0..dims).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RewardPlan {
    forward: Option<(usize, f64)>,
    progress: Option<(Distance, f64)>,
    ctrl_cost: f64,
    per_step: f64,
    success: Option<(Distance, f64, f64)>,
}

/// What the reward needs from before the step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Before {
    x: f64,
    distance: f64,
}

/// One step's reward and whether the task is done.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Outcome {
    pub reward: f64,
    pub success: bool,
    /// The success distance after the step (NaN without a success term).
    pub distance: f64,
    /// The forward term's velocity (NaN without one).
    pub velocity: f64,
}

impl RewardPlan {
    /// Errors are `(field, reason)`.
    pub fn new(model: &MjModel, d: &RewardDescription) -> Result<Self, (String, String)> {
        let forward = match &d.forward {
            Some(f) => {
                let j = model
                    .name_to_id(MjtObjBase::mjOBJ_JOINT, &f.joint)
                    .ok_or_else(|| {
                        (
                            "forward.joint".to_string(),
                            format!("no joint named `{}`", f.joint),
                        )
                    })?;
                if model.jnt_type()[j] != MjtJoint::mjJNT_SLIDE {
                    return Err((
                        "forward.joint".into(),
                        format!("`{}` must be a slide joint", f.joint),
                    ));
                }
                Some((model.jnt_qposadr()[j] as usize, f.weight))
            }
            None => None,
        };
        let progress = match &d.progress {
            Some(p) => Some((
                Distance::parse(model, &p.from, &p.to, p.planar)
                    .map_err(|e| ("progress".to_string(), e))?,
                p.weight,
            )),
            None => None,
        };
        let success = match &d.success {
            Some(s) => {
                if !(s.within.is_finite() && s.within > 0.0) {
                    return Err(("success.within".into(), "must be positive".into()));
                }
                Some((
                    Distance::parse(model, &s.from, &s.to, s.planar)
                        .map_err(|e| ("success".to_string(), e))?,
                    s.within,
                    s.bonus,
                ))
            }
            None => None,
        };
        Ok(Self {
            forward,
            progress,
            ctrl_cost: d.ctrl_cost,
            per_step: d.per_step,
            success,
        })
    }

    pub fn before(&self, data: &Data) -> Before {
        Before {
            x: self.forward.map_or(0.0, |(adr, _)| data.qpos()[adr]),
            distance: self.progress.map_or(0.0, |(d, _)| d.measure(data)),
        }
    }

    /// The outcome of a step from `before` to `data`'s current state.
    pub fn after(&self, data: &Data, before: Before, dt: f64) -> Outcome {
        let mut reward = self.per_step;
        let mut velocity = f64::NAN;
        if let Some((adr, w)) = self.forward {
            velocity = (data.qpos()[adr] - before.x) / dt;
            reward += w * velocity;
        }
        if let Some((d, w)) = self.progress {
            reward += w * (before.distance - d.measure(data));
        }
        reward -= self.ctrl_cost * data.ctrl().iter().map(|c| c * c).sum::<f64>();
        let (success, distance) = self.success(data);
        if success {
            reward += self.success.map_or(0.0, |s| s.2);
        }
        Outcome {
            reward,
            success,
            distance,
            velocity,
        }
    }

    /// Whether the success condition holds now, and the distance it measures.
    pub fn success(&self, data: &Data) -> (bool, f64) {
        match self.success {
            Some((d, within, _)) => {
                let distance = d.measure(data);
                (distance <= within, distance)
            }
            None => (false, f64::NAN),
        }
    }
}

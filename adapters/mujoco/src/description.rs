//! The scene description file (TOML) next to each MJCF model: which actuators belong to which
//! agent, what each agent observes, how episodes start and what the team is rewarded for.
//! Users add a scene by writing these two files; no Rust needed. `scenes/README.md` documents
//! every key.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::MujocoError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDescription {
    /// Name used in the env spec (`mujoco/<name>`).
    pub name: String,
    /// The MJCF model, relative to the description file.
    pub mjcf: String,
    /// Physics steps per env step.
    #[serde(default = "defaults::frame_skip")]
    pub frame_skip: usize,
    #[serde(default = "defaults::episode_limit")]
    pub episode_limit: usize,
    /// Bins per actuator for agents that don't set their own.
    #[serde(default = "defaults::bins")]
    pub bins: usize,
    /// Every velocity (each dof) is kept within +/- this; part of the state layout.
    pub qvel_limit: f64,
    /// Limited joints may sit this far outside their range (MuJoCo's limits are soft).
    #[serde(default)]
    pub limit_margin: f64,
    /// Bounds of unlimited activations.
    #[serde(default = "defaults::act_limit")]
    pub act_limit: f64,
    /// Scales body masses and inertias to this total after compiling (what MJCF's deprecated
    /// `<compiler settotalmass>` did).
    #[serde(default)]
    pub total_mass: Option<f64>,
    /// Bounds for joints the model leaves unlimited (slide joints, free-joint positions).
    #[serde(default)]
    pub joints: BTreeMap<String, JointBounds>,
    pub agents: Vec<AgentDescription>,
    #[serde(default)]
    pub reset: ResetDescription,
    pub reward: RewardDescription,
    /// How `render_svg` draws the scene.
    #[serde(default)]
    pub render: crate::render::RenderDescription,
    /// Bounds of an episode's return (for return-to-go prompts).
    pub return_bounds: [f32; 2],
}

mod defaults {
    pub fn frame_skip() -> usize {
        5
    }
    pub fn episode_limit() -> usize {
        100
    }
    pub fn bins() -> usize {
        3
    }
    pub fn act_limit() -> f64 {
        10.0
    }
}

/// `[joints.<name>]`: position bounds (one value per positional coordinate: 1 for slide and
/// hinge, 3 for a free joint's position) and an optional velocity bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointBounds {
    #[serde(default)]
    pub low: Option<Vec<f64>>,
    #[serde(default)]
    pub high: Option<Vec<f64>>,
    #[serde(default)]
    pub qvel: Option<f64>,
}

/// `[[agents]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentDescription {
    pub name: String,
    /// Actuator names; the agent's discrete action is the joint product of their bins.
    pub actuators: Vec<String>,
    #[serde(default)]
    pub bins: Option<usize>,
    /// Observation items, concatenated in order: `qpos:<joint>`, `qvel:<joint>`,
    /// `pos:body:<name>` / `pos:site:<name>` (world xyz), `rel:body:<name>` / `rel:site:<name>`
    /// (xyz relative to `anchor`).
    pub observe: Vec<String>,
    /// Body the `rel:` items are measured from.
    #[serde(default)]
    pub anchor: Option<String>,
}

/// `[reset]`: episodes start from keyframe 0 (or the model's `qpos0`) plus uniform noise.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetDescription {
    /// Half-width of uniform noise on every hinge and slide joint not listed in `noise`.
    #[serde(default)]
    pub qpos_noise: f64,
    /// Half-width of uniform noise on every velocity.
    #[serde(default)]
    pub qvel_noise: f64,
    /// Per-joint half-widths, one per positional coordinate (a free joint's xyz).
    #[serde(default)]
    pub noise: BTreeMap<String, Vec<f64>>,
}

/// `[reward]`: the team reward is the sum of the terms present.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardDescription {
    #[serde(default)]
    pub forward: Option<ForwardTerm>,
    #[serde(default)]
    pub progress: Option<ProgressTerm>,
    /// `- ctrl_cost * sum(ctrl^2)` per env step.
    #[serde(default)]
    pub ctrl_cost: f64,
    /// Constant added every step (negative: a time penalty).
    #[serde(default)]
    pub per_step: f64,
    #[serde(default)]
    pub success: Option<SuccessTerm>,
}

/// `weight * (qpos[joint] after - before) / dt`: forward velocity of a slide joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForwardTerm {
    pub joint: String,
    #[serde(default = "one")]
    pub weight: f64,
}

/// `weight * (distance before - distance after)` between two points (`body:<n>` / `site:<n>`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgressTerm {
    pub from: String,
    pub to: String,
    #[serde(default = "one")]
    pub weight: f64,
    /// Measure the distance in the xy plane only.
    #[serde(default)]
    pub planar: bool,
}

/// The episode is won (and terminates) once `from` is within `within` of `to`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessTerm {
    pub from: String,
    pub to: String,
    pub within: f64,
    #[serde(default)]
    pub bonus: f64,
    #[serde(default)]
    pub planar: bool,
}

fn one() -> f64 {
    1.0
}

impl SceneDescription {
    pub fn from_toml(file: &str, text: &str) -> Result<Self, MujocoError> {
        toml::from_str(text).map_err(|e| MujocoError::Toml {
            file: file.to_string(),
            message: e.to_string(),
        })
    }
}

//! A scene = an MJCF model plus its description, compiled against the model: names resolved to
//! ids and addresses, the state layout built, every description error reported with the file
//! and the field.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use mujoco_rs::mujoco_c::mjtDisableBit;
use mujoco_rs::prelude::{MjData, MjModel, MjtJoint, MjtObjBase};

use crate::actions::ActionPlan;
use crate::description::SceneDescription;
use crate::error::MujocoError;
use crate::observe::ObsItem;
use crate::render::Renderer;
use crate::reward::RewardPlan;
use crate::state_map::{build_state_map, joint_name, positional, StateMap};

/// Scenes shipped with the crate, embedded so a binary needs no source tree.
pub const BUILTIN_SCENES: &[(&str, &str, &str)] = &[
    (
        "box_push",
        include_str!("../scenes/box_push.toml"),
        include_str!("../scenes/box_push.xml"),
    ),
    (
        "halfcheetah_2x3",
        include_str!("../scenes/halfcheetah_2x3.toml"),
        include_str!("../scenes/halfcheetah.xml"),
    ),
];

/// Where a scene comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneSource {
    Builtin(&'static str),
    /// A description file on disk; its `mjcf` is resolved relative to it.
    File(PathBuf),
}

impl SceneSource {
    /// `scene` is a built-in name, a path to a `.toml` file, or (with `scenes_dir`) a name
    /// looked up as `<scenes_dir>/<scene>.toml`.
    pub fn resolve(scene: &str, scenes_dir: Option<&Path>) -> Result<Self, MujocoError> {
        if let Some(dir) = scenes_dir {
            let path = dir.join(format!("{scene}.toml"));
            if path.is_file() {
                return Ok(Self::File(path));
            }
            return Err(MujocoError::UnknownScene {
                name: scene.into(),
                reason: format!("{} does not exist", path.display()),
            });
        }
        if scene.ends_with(".toml") {
            return Ok(Self::File(PathBuf::from(scene)));
        }
        BUILTIN_SCENES
            .iter()
            .find(|(name, _, _)| *name == scene)
            .map(|(name, _, _)| Self::Builtin(name))
            .ok_or_else(|| MujocoError::UnknownScene {
                name: scene.into(),
                reason: format!(
                    "built-in scenes are {:?}; or give a path to a .toml description, or set scenes_dir",
                    BUILTIN_SCENES.iter().map(|s| s.0).collect::<Vec<_>>()
                ),
            })
    }
}

/// Per-agent parts of a compiled scene.
#[derive(Debug, Clone)]
pub struct AgentPlan {
    pub name: String,
    pub actions: ActionPlan,
    pub observe: Vec<ObsItem>,
    pub anchor: Option<usize>,
}

/// A description compiled against its model.
#[derive(Debug)]
pub struct Scene {
    /// What error messages call this scene's description.
    pub file: String,
    pub description: SceneDescription,
    pub model: Arc<MjModel>,
    pub state_map: StateMap,
    pub agents: Vec<AgentPlan>,
    pub reward: RewardPlan,
    pub renderer: Renderer,
    /// Uniform noise half-width per qpos index.
    pub qpos_noise: Vec<f64>,
    /// Seconds per env step.
    pub dt: f64,
}

impl Scene {
    pub fn load(source: &SceneSource) -> Result<Self, MujocoError> {
        Self::load_with(source, |_| {})
    }

    /// Loads, applies `overrides` to the description, then compiles.
    pub fn load_with(
        source: &SceneSource,
        overrides: impl FnOnce(&mut SceneDescription),
    ) -> Result<Self, MujocoError> {
        let (file, mut description, model) = match source {
            SceneSource::Builtin(name) => {
                let (_, toml_text, xml) =
                    BUILTIN_SCENES
                        .iter()
                        .find(|s| s.0 == *name)
                        .ok_or_else(|| MujocoError::UnknownScene {
                            name: (*name).into(),
                            reason: "not built in".into(),
                        })?;
                let file = format!("scenes/{name}.toml (built in)");
                let description = SceneDescription::from_toml(&file, toml_text)?;
                let model = MjModel::from_xml_string(xml).map_err(|e| MujocoError::Model {
                    file: description.mjcf.clone(),
                    reason: e.to_string(),
                })?;
                (file, description, model)
            }
            SceneSource::File(path) => {
                let file = path.display().to_string();
                let text = std::fs::read_to_string(path).map_err(|source| MujocoError::Io {
                    file: file.clone(),
                    source,
                })?;
                let description = SceneDescription::from_toml(&file, &text)?;
                let mjcf = path
                    .parent()
                    .unwrap_or_else(|| Path::new("."))
                    .join(&description.mjcf);
                if !mjcf.is_file() {
                    return Err(MujocoError::scene(
                        &file,
                        "mjcf",
                        format!("{} does not exist", mjcf.display()),
                    ));
                }
                let model = MjModel::from_xml(&mjcf).map_err(|e| MujocoError::Model {
                    file: mjcf.display().to_string(),
                    reason: e.to_string(),
                })?;
                (file, description, model)
            }
        };
        overrides(&mut description);
        Self::compile(file, description, model)
    }

    pub fn compile(
        file: String,
        description: SceneDescription,
        mut model: MjModel,
    ) -> Result<Self, MujocoError> {
        let d = &description;
        let bad = |field: &str, reason: String| MujocoError::scene(&file, field, reason);
        if d.frame_skip == 0 {
            return Err(bad("frame_skip", "must be at least 1".into()));
        }
        if d.episode_limit == 0 {
            return Err(bad("episode_limit", "must be at least 1".into()));
        }
        if !(d.qvel_limit.is_finite() && d.qvel_limit > 0.0) {
            return Err(bad("qvel_limit", "must be a positive number".into()));
        }
        if !(d.limit_margin.is_finite() && d.limit_margin >= 0.0) {
            return Err(bad("limit_margin", "must be zero or positive".into()));
        }
        if d.agents.is_empty() {
            return Err(bad(
                "agents",
                "at least one [[agents]] entry is needed".into(),
            ));
        }
        // Warm-starting the solver from the previous step's accelerations is hidden state that
        // the state vector does not hold; without it a step depends on qpos, qvel, act and ctrl
        // only, which is what makes reset_to exact.
        if let Some(mass) = d.total_mass {
            if !(mass.is_finite() && mass > 0.0) {
                return Err(bad("total_mass", "must be a positive number".into()));
            }
            model.set_totalmass(mass);
            // Masses feed constants the solver uses (invweight, acc0); recompute them.
            MjData::new(&mut model).set_const();
        }
        model.opt_mut().disableflags |= mjtDisableBit::mjDSBL_WARMSTART as i32;

        let state_map = build_state_map(&file, d, &model)?;
        let qpos_noise = build_qpos_noise(&file, d, &model)?;
        let mut agents = Vec::with_capacity(d.agents.len());
        for (i, a) in d.agents.iter().enumerate() {
            let field = |f: &str| format!("agents[{i}].{f}");
            let bins = a.bins.unwrap_or(d.bins);
            let actions = ActionPlan::new(&model, &a.actuators, bins)
                .map_err(|reason| bad(&field("actuators"), reason))?;
            let anchor = match &a.anchor {
                Some(name) => Some(
                    model
                        .name_to_id(MjtObjBase::mjOBJ_BODY, name)
                        .ok_or_else(|| bad(&field("anchor"), format!("no body named `{name}`")))?,
                ),
                None => None,
            };
            let mut observe = Vec::with_capacity(a.observe.len());
            for (k, item) in a.observe.iter().enumerate() {
                let parsed = ObsItem::parse(&model, item)
                    .map_err(|reason| bad(&field(&format!("observe[{k}]")), reason))?;
                if matches!(parsed, ObsItem::Rel(_)) && anchor.is_none() {
                    return Err(bad(
                        &field("anchor"),
                        format!("`{item}` is relative; set the agent's anchor body"),
                    ));
                }
                observe.push(parsed);
            }
            if observe.is_empty() {
                return Err(bad(&field("observe"), "needs at least one item".into()));
            }
            agents.push(AgentPlan {
                name: a.name.clone(),
                actions,
                observe,
                anchor,
            });
        }
        let reward = RewardPlan::new(&model, &d.reward)
            .map_err(|(field, reason)| bad(&format!("reward.{field}"), reason))?;
        let renderer = Renderer::new(&model, &d.render).map_err(|reason| bad("render", reason))?;
        let dt = model.opt().timestep * d.frame_skip as f64;
        Ok(Self {
            file,
            description,
            model: Arc::new(model),
            state_map,
            agents,
            reward,
            renderer,
            qpos_noise,
            dt,
        })
    }

    pub fn n_actions(&self) -> usize {
        self.agents
            .iter()
            .map(|a| a.actions.n_actions())
            .max()
            .unwrap_or(1)
    }
}

/// The largest reset noise half-width: far beyond any joint range, and small enough that the
/// sampled interval `[-w, w]` stays finite.
const MAX_NOISE: f64 = 1e6;
const NOISE_RANGE: &str = "half-widths must be finite, in 0..=1e6";

fn noise_width_ok(w: f64) -> bool {
    w.is_finite() && (0.0..=MAX_NOISE).contains(&w)
}

fn build_qpos_noise(
    file: &str,
    d: &SceneDescription,
    model: &MjModel,
) -> Result<Vec<f64>, MujocoError> {
    for (key, w) in [
        ("reset.qpos_noise", d.reset.qpos_noise),
        ("reset.qvel_noise", d.reset.qvel_noise),
    ] {
        if !noise_width_ok(w) {
            return Err(MujocoError::scene(
                file,
                key,
                format!("{NOISE_RANGE}, not {w}"),
            ));
        }
    }
    let mut noise = vec![0.0; model.ffi().nq as usize];
    let (types, adr) = (model.jnt_type(), model.jnt_qposadr());
    for (name, widths) in &d.reset.noise {
        let field = format!("reset.noise.{name}");
        let j = model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
            .ok_or_else(|| {
                MujocoError::scene(file, &field, "the model has no joint of that name")
            })?;
        let n = positional(types[j]);
        if widths.len() != n {
            return Err(MujocoError::scene(
                file,
                &field,
                format!(
                    "needs {n} half-width(s) for this joint, {} given",
                    widths.len()
                ),
            ));
        }
        if widths.iter().any(|&w| !noise_width_ok(w)) {
            return Err(MujocoError::scene(file, &field, NOISE_RANGE));
        }
        let a = adr[j] as usize;
        noise[a..a + n].copy_from_slice(widths);
    }
    for j in 0..model.ffi().njnt as usize {
        let name = joint_name(model, j);
        if matches!(types[j], MjtJoint::mjJNT_SLIDE | MjtJoint::mjJNT_HINGE)
            && !d.reset.noise.contains_key(&name)
        {
            noise[adr[j] as usize] = d.reset.qpos_noise;
        }
    }
    Ok(noise)
}

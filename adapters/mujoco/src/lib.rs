//! `iie-mujoco`: MuJoCo multi-agent scenes for the IIE framework.
//!
//! A scene is an MJCF model plus a TOML description (`scenes/README.md`): which actuators each
//! agent drives (discretised into bins, joint product per agent), what each agent observes,
//! how episodes start, and the team reward. Two scenes ship with the crate: `box_push`
//! (three point-mass robots push a heavy box onto a goal) and `halfcheetah_2x3`
//! (MaMuJoCo-style HalfCheetah split into back and front legs, 27 actions per agent).
//!
//! The global state is MuJoCo's physics state (qpos, qvel, act) in f32; `reset_to` writes it
//! with `mj_setState` and runs `mj_forward`, and is exact (see [`state_map`]).

pub mod actions;
#[cfg(feature = "bench")]
pub mod bench;
pub mod config;
pub mod description;
pub mod encoder;
pub mod env;
pub mod error;
mod kind;
pub mod observe;
pub mod render;
pub mod reward;
pub mod scene;
pub mod state_map;

pub use config::MujocoConfig;

/// MuJoCo data owning a shared model: what every env holds.
pub type Data = mujoco_rs::prelude::MjData<std::sync::Arc<mujoco_rs::prelude::MjModel>>;
pub use env::MujocoEnv;
pub use error::MujocoError;

pub mod prelude {
    pub use crate::config::MujocoConfig;
    pub use crate::description::SceneDescription;
    pub use crate::encoder::MujocoEncoder;
    pub use crate::env::MujocoEnv;
    pub use crate::error::MujocoError;
    pub use crate::scene::{Scene, SceneSource, BUILTIN_SCENES};
}

//! `iie-framework`: the environment API (`ResettableMultiAgentEnv`, state layouts, state-to-reset
//! encoders, serializable env configs), episode data and replay, the episode runner, the
//! adapter conformance suite, and a reference environment.
//!
//! Nothing here depends on libtorch: adapter authors implement the trait with plain slices.

pub mod bench;
pub mod config;
pub mod conformance;
pub mod encoder;
pub mod env;
pub mod env_core;
pub mod episode;
pub mod error;
pub mod iie;
pub mod lane_pool;
pub mod lockstep;
pub mod reference;
pub mod replay;
pub mod replay_html;
pub mod reset_support;
pub mod runner;
pub mod spec;

pub use error::{DecodeError, Error, Result};

/// The names most adapter and learner code needs.
pub mod prelude {
    pub use crate::bench::BenchRow;
    pub use crate::config::EnvConfig;
    pub use crate::encoder::{
        project_to_layout, Decoded, LayoutEncoder, ProjectionReport, ResetTarget, StateResetEncoder,
    };
    pub use crate::env::{
        check_actions, Capabilities, Metrics, ResettableMultiAgentEnv, StepResult,
    };
    pub use crate::env_core::EnvCore;
    pub use crate::episode::{Episode, EpisodeBatch, EpisodeShape};
    pub use crate::error::{DecodeError, Error, Result};
    pub use crate::replay::{ReplayBuffer, ReplayConfig};
    pub use crate::reset_support::{Fidelity, ResetSupport};
    pub use crate::runner::{play, rollout, sample_available, Policy, RandomPolicy};
    pub use crate::spec::{EnvSpec, FeatureGroup, FeatureKind, StateLayout};
}

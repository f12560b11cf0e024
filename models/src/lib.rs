//! tch networks and learners: the shared RNN agent, QMIX / VDN mixers, the learner with its
//! TD targets and checkpointable optimizer, the acting policy, and the `iie bench qmix` rows.

pub mod agent;
#[cfg(feature = "bench")]
pub mod bench;
pub mod config;
pub mod episode_source;
pub mod error;
pub mod host_agent;
pub mod iie;
pub mod init;
pub mod learner;
pub mod mixer;
pub mod optim;
pub mod policy;
pub mod ppo;
pub mod seeding;
pub mod targets;
pub mod tensors;
pub mod validate;

pub use error::{ModelError, Result};
pub use validate::Validate;

/// Pins libtorch to one intra-op thread: on two cores the default makes small ops 5-10x slower.
///
/// The setting is process-global. A test that compares two runs bit for bit calls this first:
/// another test setting it while a run is under way changes the order of its reductions.
pub fn init_torch_threads() {
    tch::set_num_threads(1);
}

/// The names most users of this crate need.
pub mod prelude {
    pub use crate::agent::RnnAgent;
    pub use crate::config::{
        AlgorithmConfig, AlgorithmKind, DeviceSetting, EpsilonSchedule, LearnerConfig, ModelConfig,
        OptimizerKind, ReplaySettings, TargetKind,
    };
    pub use crate::episode_source::{EpisodeSource, FromReset, Returned};
    pub use crate::error::{ModelError, Result};
    pub use crate::iie::{IieConfig, IieRunner, Returning};
    pub use crate::learner::{Learner, LearnerCounters, TrainStats};
    pub use crate::mixer::{Mixer, QmixMixer};
    pub use crate::policy::QPolicy;
    pub use crate::validate::Validate;
}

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
pub mod live_rows;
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

/// The intra-op thread count the process last asked libtorch for (see [`set_torch_threads`]).
static TORCH_THREADS: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(1);

/// Pins libtorch to one intra-op thread: on two cores the default makes small ops 5-10x slower.
///
/// The setting is process-global. A test that compares two runs bit for bit calls this first:
/// another test setting it while a run is under way changes the order of its reductions.
pub fn init_torch_threads() {
    set_torch_threads(1);
}

/// Sets libtorch's intra-op threads (a run's `run.torch_threads`) and remembers the count for
/// threads a run starts later ([`apply_torch_threads`]). More than one pays where big matmuls
/// dominate and a core would otherwise idle: the imagination model's training step on its own
/// thread took 0.25 s on one thread and 0.155 s on two while sparse 3m pretrained (minibatches
/// of 16 segments, `results/iie_algorithm2/cost_2026-12-23/`, 2-core build machine). The count
/// changes the order of reductions, so it is part of what makes a run the same run.
pub fn set_torch_threads(threads: i32) {
    TORCH_THREADS.store(threads, std::sync::atomic::Ordering::SeqCst);
    tch::set_num_threads(threads);
}

/// Applies the count of the last [`set_torch_threads`] on the calling thread: OpenMP keeps the
/// count per thread, so a worker thread that starts later would otherwise get the default.
pub fn apply_torch_threads() {
    tch::set_num_threads(TORCH_THREADS.load(std::sync::atomic::Ordering::SeqCst));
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

//! The tch half of IIE: influence through the mixer, the prompt generator, the GPT imagination
//! model (training and autoregressive imagination), the returning baselines, the `Imaginer` that plugs them into
//! `iie_framework::iie::IieExplorer`, and the `IieRunner`, the trainer's episode source.

#[cfg(feature = "bench")]
pub mod bench;
pub mod causal_attention;
pub mod cg_diffusion;
pub mod config;
pub mod cvae_gan;
pub mod dropout;
pub mod gc_policy;
pub mod gpt;
pub mod hindsight;
pub mod host;
pub(crate) mod host_math;
mod host_rollout;
pub mod imagination;
pub mod imaginer;
pub mod influence;
pub mod init_stats;
pub mod layers;
pub mod pipeline;
pub mod prompt_generator;
pub mod qmix;
mod returned;
pub mod rollout;
pub mod runner;
mod runner_saved;
pub mod state_generator;
pub mod tokens;
pub mod trainer;

pub use config::{
    ActionChoice, IieConfig, ImaginationConfig, PromptGeneratorConfig, PromptVariant, Returning,
};
pub use imagination::{ImaginationLosses, ImaginationModel};
pub use imaginer::{ImagineStats, Imaginer, TrainSchedule};
pub use influence::{influence, JointQ};
pub use pipeline::{batch_influence, segments_from_episodes};
pub use prompt_generator::PromptGenerator;
pub use rollout::{ImaginedRollout, RolloutEngine, RolloutStart};
pub use runner::{unsupported_reason, IieRunner, IieTimers, IIE_COLUMNS};
pub use trainer::{GptTrainer, TrainJob, TrainReport};

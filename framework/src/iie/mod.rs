//! The tch-free half of Imagine, Initialize, and Explore (IIE, AAAI 2024): prompts and their
//! discretisation, influence levels, segment selection, the one-shot demonstration store,
//! Algorithm 1's tilted prompt sampling, the alpha schedule, imagined-rollout bookkeeping,
//! initialize-and-explore on any env with `reset_to`, and the GC-policy's goal archive and
//! walk. The networks (prompt generator, GPT imagination model, influence through the mixer,
//! the GC-policy) live in `iie_models::iie`.

pub mod archive;
pub mod diagnostics;
pub mod explorer;
pub mod influence;
pub mod prompt;
pub mod rollout;
pub mod sampling;
pub mod schedule;
pub mod segments;
pub mod store;
pub mod walk;

pub use archive::{ArchivedGoal, GoalArchive};
pub use diagnostics::IieDiagnostics;
pub use explorer::{
    ExploreClock, FallbackReason, IieEpisode, IieExplorer, Imagine, InitializeConfig,
    InitializeSource, Start, WarmStartPolicy,
};
pub use influence::{InfluenceNorm, InfluenceScale, INFLUENCE_LEVELS};
pub use prompt::{Prompt, PromptAblation, PromptSpace, RETURN_LEVELS};
pub use rollout::{segment_prompt_features, PromptCursor};
pub use sampling::{
    sample_categorical, sample_prompt, sample_prompt_below, tilt, tilt_below, KAPPA,
};
pub use schedule::AlphaSchedule;
pub use segments::{
    build_segments, select_segment_ends, selection_probabilities, truncate_episode, Segment,
    SegmentConfig,
};
pub use store::{DemoStore, Retrieved};

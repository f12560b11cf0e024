//! `[iie]` of a recipe: when to imagine, the store, and the hyperparameters of the IIE
//! networks, with defaults from the paper's appendix tables. The facade embeds it as is.

use serde::{Deserialize, Serialize};

use iie_framework::iie::{
    AlphaSchedule, ExploreClock, InfluenceNorm, InitializeConfig, InitializeSource, PromptAblation,
    SegmentConfig,
};

use crate::error::Result;
use crate::iie::cg_diffusion::CgDiffusionConfig;
use crate::iie::cvae_gan::CvaeGanConfig;
use crate::iie::gc_policy::GcPolicyConfig;
use crate::iie::imaginer::TrainSchedule;
use crate::validate::{invalid, Validate};

/// Which prompt parts imagination uses (the paper's ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PromptVariant {
    /// Timestep-to-go, return-to-go, influence and the nearest demonstration.
    #[default]
    Full,
    RtgOnly,
    IvOnly,
    /// IIE-wo-T: no demonstration.
    WoT,
    WoIv,
    WoRtg,
}

/// What proposes the states episodes are initialized at (the paper's Fig. 4 comparison).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Returning {
    /// IIE: the prompted GPT imagines a prefix from s0; the env is reset to its last state.
    #[default]
    Imagination,
    /// The control that isolates the imagination: the real stored segment the prompt
    /// retrieves replaces the imagined prefix (the GPT is not trained).
    Restore,
    /// Behaviour cloning: the same transformer and hyperparameters trained on the same
    /// segments, without prompts (no timestep, return, influence or demonstration tokens);
    /// the sampled timestep-to-go only decides how long it imagines.
    Bc,
    /// CVAE-GAN ([`crate::iie::cvae_gan`]): a generator conditioned on s0 and the sampled
    /// prompt proposes the state alone, with no path to it (the GPT is not trained).
    CvaeGan,
    /// Classifier-guided diffusion ([`crate::iie::cg_diffusion`]): a denoiser of end states
    /// given s0, guided towards the sampled prompt by a noise-aware prompt classifier,
    /// proposes the state alone (the GPT is not trained).
    CgDiffusion,
    /// GC-policy ([`crate::iie::gc_policy`]): a goal-conditioned policy, cloned from the
    /// stored segments with hindsight goals, walks the agents from s0 to an archived
    /// top-influence state in the real env, without `reset_to` (the GPT is not trained).
    GcPolicy,
}

impl Returning {
    /// Every method, in the recipe's order.
    pub const ALL: [Returning; 6] = [
        Self::Imagination,
        Self::Restore,
        Self::Bc,
        Self::CvaeGan,
        Self::CgDiffusion,
        Self::GcPolicy,
    ];

    /// The recipe's name (`[iie] returning = "..."`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Imagination => "imagination",
            Self::Restore => "restore",
            Self::Bc => "bc",
            Self::CvaeGan => "cvae_gan",
            Self::CgDiffusion => "cg_diffusion",
            Self::GcPolicy => "gc_policy",
        }
    }

    /// Where the prefix comes from.
    pub fn source(self) -> InitializeSource {
        match self {
            Self::Imagination | Self::Bc => InitializeSource::Imagined,
            Self::Restore => InitializeSource::Restore,
            Self::CvaeGan | Self::CgDiffusion => InitializeSource::Generated,
            Self::GcPolicy => InitializeSource::Walked,
        }
    }
}

impl PromptVariant {
    pub fn ablation(self) -> PromptAblation {
        let full = PromptAblation::default();
        match self {
            Self::Full => full,
            Self::RtgOnly => PromptAblation {
                influence: false,
                demonstration: false,
                ..full
            },
            Self::IvOnly => PromptAblation {
                return_to_go: false,
                demonstration: false,
                ..full
            },
            Self::WoT => PromptAblation {
                demonstration: false,
                ..full
            },
            Self::WoIv => PromptAblation {
                influence: false,
                ..full
            },
            Self::WoRtg => PromptAblation {
                return_to_go: false,
                ..full
            },
        }
    }
}

/// `[iie]`: present in a recipe, the run trains QMIX with imagine, initialize and explore.
/// Defaults follow the paper where it gives a value (Algorithm 2's schedule: both networks
/// train after every s0 episode, 5 epochs; K segments per s0 episode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IieConfig {
    /// alpha = P(start from s0): 1 while pretraining, then annealed (paper: 50k / 50k, 1 -> 0.5).
    pub alpha: AlphaSchedule,
    /// K segments per `segment_batch` s0 episodes and the selection floor lambda.
    pub segments: SegmentConfig,
    /// s0 episodes pooled before segment selection (1: Algorithm 2's K per s0 episode).
    pub segment_batch: usize,
    /// Demonstration store capacity (segments).
    pub store_capacity: usize,
    /// Half-life, in stored segments, of the recency weighting of training draws (0: uniform).
    pub store_half_life: f64,
    pub imagination: ImaginationConfig,
    pub prompt: PromptGeneratorConfig,
    /// The generator, discriminator and loss weights of `returning = "cvae_gan"`.
    pub cvae_gan: CvaeGanConfig,
    /// The denoiser, schedule and guidance of `returning = "cg_diffusion"`.
    pub cg_diffusion: CgDiffusionConfig,
    /// The policy, archive and walk of `returning = "gc_policy"`.
    pub gc_policy: GcPolicyConfig,
    /// What proposes the initialized states: `imagination` (IIE), `restore` (the control:
    /// a real stored segment's end), `bc` (the GPT without prompts), `cvae_gan`,
    /// `cg_diffusion` or `gc_policy` (a walk to an archived state, no `reset_to`).
    pub returning: Returning,
    /// `restart` (the paper: the real part gets the whole episode limit) or `continue`.
    pub explore_clock: ExploreClock,
    /// Largest accepted per-feature RMS of the decode projection; beyond it, start at s0.
    pub max_projection_rms: f32,
    /// Imagined steps enter the TD loss (the paper's stitched training data); false keeps
    /// them only to warm the GRU.
    pub imagined_in_loss: bool,
    pub prompt_variant: PromptVariant,
    pub influence_norm: InfluenceNorm,
    /// Passes of both networks over each round's training set (the appendix's 5 epochs).
    pub epochs: usize,
    /// Stored segments drawn to join the segments just cut in each round's training set.
    pub replay_segments: usize,
    /// Segments per optimizer step (minibatches are grouped by length).
    pub train_batch_size: usize,
    /// Train the imagination model on a second thread (same results as inline).
    pub background_training: bool,
    /// With `explore_clock = "continue"` only: share of the episode limit kept for exploring
    /// after `reset_to` (prompts ask for at most `E_max - ceil(f * E_max)` imagined steps,
    /// and at most the longest stored segment).
    pub min_explore_fraction: f64,
    /// Clamp imagined rewards to the range of rewards in the stored segments.
    pub clamp_imagined_rewards: bool,
}

impl Default for IieConfig {
    fn default() -> Self {
        Self {
            alpha: AlphaSchedule::default(),
            segments: SegmentConfig::default(),
            segment_batch: 1,
            store_capacity: 5000,
            store_half_life: 1000.0,
            imagination: ImaginationConfig::default(),
            prompt: PromptGeneratorConfig::default(),
            cvae_gan: CvaeGanConfig::default(),
            cg_diffusion: CgDiffusionConfig::default(),
            gc_policy: GcPolicyConfig::default(),
            returning: Returning::Imagination,
            explore_clock: ExploreClock::Restart,
            max_projection_rms: InitializeConfig::default().max_projection_rms,
            imagined_in_loss: true,
            prompt_variant: PromptVariant::Full,
            influence_norm: InfluenceNorm::StoreQuantile,
            epochs: 5,
            replay_segments: 8,
            train_batch_size: 16,
            background_training: true,
            min_explore_fraction: 0.5,
            clamp_imagined_rewards: true,
        }
    }
}

impl IieConfig {
    /// The prompt parts the imagination model sees: none for BC, else the variant's.
    pub fn ablation(&self) -> PromptAblation {
        match self.returning {
            Returning::Bc => PromptAblation {
                timestep_to_go: false,
                return_to_go: false,
                influence: false,
                demonstration: false,
            },
            Returning::Imagination
            | Returning::Restore
            | Returning::CvaeGan
            | Returning::CgDiffusion
            | Returning::GcPolicy => self.prompt_variant.ablation(),
        }
    }

    /// The networks' training schedule.
    pub fn schedule(&self) -> TrainSchedule {
        TrainSchedule {
            epochs: self.epochs,
            replay_segments: self.replay_segments,
            batch_size: self.train_batch_size,
        }
    }
}

/// How imagined actions are chosen from the action head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionChoice {
    /// Sample from the softmax over the actions the availability head allows.
    Sample,
    /// The most likely allowed action.
    Greedy,
}

/// The GPT imagination model (paper Tab. "Hyper-parameters in the transformer-based
/// imagination model": 6 layers, 8 heads, 64 dims, AdamW lr 6e-4, betas (0.9, 0.95), weight
/// decay 0.1, grad-norm clip 1.0; dropout 0.1 as in Decision Transformer).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImaginationConfig {
    pub layers: usize,
    pub heads: usize,
    pub embed: usize,
    /// Dropout on embeddings-free residual and MLP outputs (Decision Transformer's 0.1).
    pub dropout: f64,
    /// Dropout on attention weights. Default 0: on CPU any attention dropout makes libtorch's
    /// scaled_dot_product_attention fall back to its unfused math kernel, 6x slower for a
    /// 531-token batch of 4 (see `iie::bench`); the residual dropout still regularises.
    pub attention_dropout: f64,
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// Applied to linear weights only (biases, LayerNorm and embeddings are not decayed).
    pub weight_decay: f64,
    pub grad_clip: f64,
    /// Hidden width of the observation/availability model q(o^a, avail^a | s_t, a).
    pub obs_hidden: usize,
    pub action_choice: ActionChoice,
}

impl Default for ImaginationConfig {
    fn default() -> Self {
        Self {
            layers: 6,
            heads: 8,
            embed: 64,
            dropout: 0.1,
            attention_dropout: 0.0,
            lr: 6e-4,
            beta1: 0.9,
            beta2: 0.95,
            weight_decay: 0.1,
            grad_clip: 1.0,
            obs_hidden: 128,
            action_choice: ActionChoice::Sample,
        }
    }
}

/// The prompt generator: an MLP on s0 with hidden sizes {64, 32} and categorical heads. The
/// paper gives no optimiser; Adam with lr 1e-3 is this implementation's choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PromptGeneratorConfig {
    pub hidden: Vec<usize>,
    pub lr: f64,
    /// Algorithm 1's kappa.
    pub kappa: f32,
}

impl Default for PromptGeneratorConfig {
    fn default() -> Self {
        Self {
            hidden: vec![64, 32],
            lr: 1e-3,
            kappa: iie_framework::iie::KAPPA,
        }
    }
}

impl Validate for ImaginationConfig {
    fn validate(&self) -> Result<()> {
        let bad =
            |field: &str, reason: String| invalid(&format!("iie.imagination.{field}"), &reason);
        for (name, v) in [
            ("layers", self.layers),
            ("heads", self.heads),
            ("embed", self.embed),
        ] {
            if v == 0 {
                return bad(name, "layers, heads and embed must be positive".into());
            }
        }
        if !self.embed.is_multiple_of(self.heads) {
            return bad(
                "embed",
                format!(
                    "embed ({}) must be divisible by heads ({})",
                    self.embed, self.heads
                ),
            );
        }
        for (name, p) in [
            ("dropout", self.dropout),
            ("attention_dropout", self.attention_dropout),
        ] {
            if !(0.0..1.0).contains(&p) {
                return bad(name, format!("{p} must be in [0, 1)"));
            }
        }
        // Wider or deeper than this cannot train on one machine; refusing here avoids an
        // allocation failure (an abort) deep in libtorch.
        for (name, v, max) in [
            ("layers", self.layers, 64),
            ("embed", self.embed, 8192),
            ("obs_hidden", self.obs_hidden, 65_536),
        ] {
            if v > max {
                return bad(name, format!("{v} must be at most {max}"));
            }
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", format!("{} must be a finite number > 0", self.lr));
        }
        for (name, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return bad(name, format!("{b} must be in [0, 1)"));
            }
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad(
                "weight_decay",
                format!("{} must be finite and >= 0", self.weight_decay),
            );
        }
        if !(self.grad_clip.is_finite() && self.grad_clip > 0.0) {
            return bad(
                "grad_clip",
                format!("{} must be a finite number > 0", self.grad_clip),
            );
        }
        Ok(())
    }
}

impl Validate for PromptGeneratorConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: String| invalid(&format!("iie.prompt.{field}"), &reason);
        if self.hidden.is_empty() {
            return bad("hidden", "must list at least one hidden size".into());
        }
        if let Some(h) = self.hidden.iter().find(|&&h| !(1..=65_536).contains(&h)) {
            return bad("hidden", format!("hidden size {h} must be in 1..=65536"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", format!("{} must be a finite number > 0", self.lr));
        }
        if !(self.kappa.is_finite() && self.kappa >= 0.0) {
            return bad("kappa", format!("{} must be finite and >= 0", self.kappa));
        }
        Ok(())
    }
}

impl Validate for IieConfig {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: String| invalid(&format!("iie.{field}"), &reason);
        self.imagination.validate()?;
        self.prompt.validate()?;
        self.cvae_gan.validate()?;
        self.cg_diffusion.validate()?;
        self.gc_policy.validate()?;
        let a = &self.alpha;
        for (name, p) in [("alpha.start", a.start), ("alpha.end", a.end)] {
            if !(0.0..=1.0).contains(&p) {
                return bad(name, format!("{p} must be in [0, 1]"));
            }
        }
        if self.segments.k == 0 {
            return bad("segments.k", "must be at least 1".into());
        }
        if !(0.0..=1.0).contains(&self.segments.lambda) {
            return bad("segments.lambda", "must be in [0, 1]".into());
        }
        for (name, v) in [
            ("segment_batch", self.segment_batch),
            ("store_capacity", self.store_capacity),
            ("epochs", self.epochs),
            ("train_batch_size", self.train_batch_size),
        ] {
            if v == 0 {
                return bad(name, "must be at least 1".into());
            }
        }
        if self.replay_segments > self.store_capacity {
            return bad(
                "replay_segments",
                format!(
                    "{} is more than store_capacity {}: each update draws replay_segments \
                     stored segments, so at most the whole store",
                    self.replay_segments, self.store_capacity
                ),
            );
        }
        let h = self.store_half_life;
        if !(h.is_finite() && h >= 0.0) {
            return bad(
                "store_half_life",
                format!("{h} must be finite and >= 0 (0: uniform draws)"),
            );
        }
        let f = self.min_explore_fraction;
        if !(0.0..1.0).contains(&f) {
            return bad(
                "min_explore_fraction",
                format!("{f} must be in [0, 1): the share of the episode limit left to explore"),
            );
        }
        let m = self.max_projection_rms;
        if !(m.is_finite() && m >= 0.0) {
            return bad("max_projection_rms", format!("{m} must be finite and >= 0"));
        }
        if self.returning == Returning::Bc && self.prompt_variant != PromptVariant::Full {
            return bad(
                "prompt_variant",
                "a prompt ablation has no meaning with returning = \"bc\" (BC uses no prompt); \
                 remove prompt_variant or choose returning = \"imagination\""
                    .into(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ModelError;

    fn field(c: &impl Validate) -> String {
        match c.validate() {
            Err(ModelError::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn replay_segments_cannot_exceed_the_store() {
        let mut c = IieConfig {
            store_capacity: 100,
            replay_segments: 100,
            ..IieConfig::default()
        };
        assert!(c.validate().is_ok());
        c.replay_segments = 101;
        assert_eq!(field(&c), "iie.replay_segments");
    }

    #[test]
    fn variants_map_to_the_paper_ablations() {
        let a = PromptVariant::RtgOnly.ablation();
        assert!(a.return_to_go && !a.influence && !a.demonstration);
        let a = PromptVariant::IvOnly.ablation();
        assert!(!a.return_to_go && a.influence && !a.demonstration);
        assert!(!PromptVariant::WoT.ablation().demonstration);
        assert!(!PromptVariant::WoIv.ablation().influence);
        assert!(!PromptVariant::WoRtg.ablation().return_to_go);
        assert_eq!(PromptVariant::Full.ablation(), PromptAblation::default());
    }

    #[test]
    fn validation_names_the_bad_field_by_its_recipe_path() {
        let mut c = IieConfig::default();
        assert!(c.validate().is_ok());
        c.segments.k = 0;
        assert_eq!(field(&c), "iie.segments.k");
        let mut c = IieConfig::default();
        c.alpha.end = 1.5;
        assert_eq!(field(&c), "iie.alpha.end");
        let mut c = IieConfig::default();
        c.imagination.heads = 3;
        assert_eq!(field(&c), "iie.imagination.embed");
        assert!(c.validate().unwrap_err().to_string().contains("divisible"));
        let mut c = IieConfig::default();
        c.imagination.layers = 65;
        assert_eq!(field(&c), "iie.imagination.layers");
        let mut c = IieConfig::default();
        c.prompt.lr = f64::NAN;
        assert_eq!(field(&c), "iie.prompt.lr");
        let mut c = IieConfig::default();
        c.prompt.hidden.clear();
        assert_eq!(field(&c), "iie.prompt.hidden");
        let mut c = IieConfig::default();
        c.gc_policy.max_walk_fraction = 0.0;
        assert_eq!(field(&c), "iie.gc_policy.max_walk_fraction");
        let c = IieConfig {
            min_explore_fraction: 1.0,
            ..Default::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("iie.min_explore_fraction") && e.contains("[0, 1)"),
            "{e}"
        );
        let c = IieConfig {
            returning: Returning::Bc,
            prompt_variant: PromptVariant::WoT,
            ..Default::default()
        };
        assert_eq!(field(&c), "iie.prompt_variant");
    }

    #[test]
    fn returning_methods_select_source_and_prompt_parts() {
        let bc = IieConfig {
            returning: Returning::Bc,
            ..Default::default()
        };
        let a = bc.ablation();
        assert!(!a.timestep_to_go && !a.return_to_go && !a.influence && !a.demonstration);
        assert_eq!(bc.returning.source(), InitializeSource::Imagined);
        assert_eq!(Returning::Restore.source(), InitializeSource::Restore);
        for r in Returning::ALL {
            let toml = format!("returning = {:?}", r.name());
            let parsed: IieConfig = toml::from_str(&toml).expect("parses");
            assert_eq!(parsed.returning, r, "{toml}");
        }
        assert_eq!(IieConfig::default().ablation(), PromptAblation::default());
        let parsed: IieConfig = toml::from_str("returning = \"bc\"").unwrap();
        assert_eq!(parsed.returning, Returning::Bc);
        let parsed: IieConfig = toml::from_str("returning = \"gc_policy\"").unwrap();
        assert_eq!(parsed.returning.source(), InitializeSource::Walked);
        let err = toml::from_str::<IieConfig>("returning = \"gan\"").unwrap_err();
        assert!(err.to_string().contains("imagination"), "{err}");
    }
}

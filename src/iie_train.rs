//! IIE on top of the QMIX runner (Algorithm 2): each training episode draws z ~ U(0, 1); when
//! z > alpha(t_env) it imagines a prefix from s0, `reset_to`s its last state and explores from
//! there (the stitched episode goes to replay); otherwise it explores from s0 and the episode's
//! segments (top-K influence ends, through the learner's mixer) feed the demonstration store.
//! The prompt generator and imagination model train from the store every N s0 episodes.

use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use iie_framework::env::{ResetToSupport, ResettableMultiAgentEnv};
use iie_framework::episode::{Episode, EpisodeBatch, EpisodeShape};
use iie_framework::iie::{
    AlphaSchedule, DemoStore, IieDiagnostics, IieExplorer, InfluenceNorm, InfluenceScale,
    InitializeConfig, PromptAblation, PromptSpace, SegmentConfig,
};
use iie_framework::spec::StateLayout;
use iie_models::iie::{
    segments_from_episodes, ImaginationConfig, ImaginationModel, Imaginer, PromptGenerator,
    PromptGeneratorConfig,
};
use iie_models::learner::Learner;

use crate::error::IieError;
use crate::iie_init_stats::InitStats;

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
/// Defaults follow the paper where it gives a value; the training schedule is sized for CPU.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IieConfig {
    /// alpha = P(start from s0): 1 while pretraining, then annealed (paper: 50k / 50k, 1 -> 0.5).
    pub alpha: AlphaSchedule,
    /// K segments per batch of `segment_batch` s0 episodes and the selection floor lambda.
    pub segments: SegmentConfig,
    /// s0 episodes pooled before segment selection. The paper picks the top-K influence
    /// states of a sampled batch; picking K of one ~30-step episode made nearly every third
    /// state a segment end, so segment lengths (and the T the prompt generator learns) spread
    /// over the whole episode, and the kappa tilt then drew T near the longest of them.
    pub segment_batch: usize,
    /// Demonstration store capacity (segments).
    pub store_capacity: usize,
    pub imagination: ImaginationConfig,
    pub prompt: PromptGeneratorConfig,
    /// Largest accepted per-feature RMS of the decode projection (`max_projection_rms`).
    pub initialize: InitializeConfig,
    pub prompt_variant: PromptVariant,
    pub influence_norm: InfluenceNorm,
    /// Train the imagination model (GPT) after every `train_every` s0 episodes ...
    pub train_every: u64,
    /// ... for `train_batches` steps of `train_batch_size` segments from the store.
    pub train_batches: usize,
    pub train_batch_size: usize,
    /// The prompt generator trains after every s0 episode (Algorithm 2, line 16): it is a
    /// small MLP, so `prompt_train_batches` steps of `prompt_batch_size` stored segments cost
    /// well under a millisecond each. Undertrained, its logits stay near uniform and
    /// Algorithm 1's tilt (kappa = 10 over 0..E_max) then draws T near E_max - E_max / kappa,
    /// far beyond the segment lengths it should imitate.
    pub prompt_train_batches: usize,
    pub prompt_batch_size: usize,
    /// Share of the episode limit kept for exploring after `reset_to`: prompts ask for at
    /// most `E_max - ceil(min_explore_fraction * E_max)` imagined steps. `reset_to` continues
    /// the episode's clock (the stitched episode must fit the limit), so Algorithm 1's tilt
    /// towards long T, left alone, starts episodes a few steps before the limit (52 of 60 on
    /// 3m), with no time left to reach a reward. In SMAC the paper's reset restarts the
    /// clock instead. 0 disables the cap (T is then bounded by the longest stored segment).
    pub min_explore_fraction: f64,
    /// Clamp imagined rewards to the range of rewards in the stored segments.
    pub clamp_imagined_rewards: bool,
}

impl Default for IieConfig {
    fn default() -> Self {
        Self {
            alpha: AlphaSchedule::default(),
            segments: SegmentConfig::default(),
            segment_batch: 16,
            store_capacity: 5000,
            imagination: ImaginationConfig::default(),
            prompt: PromptGeneratorConfig::default(),
            initialize: InitializeConfig::default(),
            prompt_variant: PromptVariant::Full,
            influence_norm: InfluenceNorm::RunningMax,
            train_every: 40,
            train_batches: 1,
            train_batch_size: 8,
            prompt_train_batches: 1,
            prompt_batch_size: 32,
            min_explore_fraction: 0.5,
            clamp_imagined_rewards: true,
        }
    }
}

impl IieConfig {
    /// `(field, message)` for the first invalid knob.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        self.imagination
            .validate()
            .map_err(|m| ("imagination", m))?;
        let a = &self.alpha;
        for (name, p) in [("alpha.start", a.start), ("alpha.end", a.end)] {
            if !(0.0..=1.0).contains(&p) {
                return Err((name, format!("{p} must be in [0, 1]")));
            }
        }
        if self.segments.k == 0 {
            return Err(("segments.k", "must be at least 1".into()));
        }
        if !(0.0..=1.0).contains(&self.segments.lambda) {
            return Err(("segments.lambda", "must be in [0, 1]".into()));
        }
        if self.segment_batch == 0 {
            return Err(("segment_batch", "must be at least 1".into()));
        }
        if self.store_capacity == 0 {
            return Err(("store_capacity", "must be at least 1".into()));
        }
        if self.train_every == 0 {
            return Err(("train_every", "must be at least 1".into()));
        }
        if self.train_batch_size == 0 {
            return Err(("train_batch_size", "must be at least 1".into()));
        }
        if self.prompt_batch_size == 0 {
            return Err(("prompt_batch_size", "must be at least 1".into()));
        }
        let f = self.min_explore_fraction;
        if !(0.0..1.0).contains(&f) {
            return Err((
                "min_explore_fraction",
                format!("{f} must be in [0, 1): the share of the episode limit left to explore"),
            ));
        }
        let m = self.initialize.max_projection_rms;
        if !(m.is_finite() && m >= 0.0) {
            return Err((
                "initialize.max_projection_rms",
                format!("{m} must be finite and >= 0"),
            ));
        }
        Ok(())
    }
}

/// Why an env cannot run IIE (`None`: it can).
pub fn unsupported_reason(env: &dyn ResettableMultiAgentEnv) -> Option<String> {
    let name = &env.spec().name;
    if env.capabilities().reset_to == ResetToSupport::Unsupported {
        return Some(format!(
            "env {name} does not support reset_to (capabilities say Unsupported), which IIE \
             needs to start episodes at imagined states; remove the [iie] table to train plain \
             QMIX"
        ));
    }
    if env.encoder().is_none() {
        return Some(format!(
            "env {name} has no state encoder, which IIE needs to decode imagined states"
        ));
    }
    None
}

/// Sums over one logging interval of the networks' training losses.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct LossWindow {
    prompt_steps: u64,
    prompt: f64,
    steps: u64,
    total: f64,
    state: f64,
    reward: f64,
    action: f64,
    obs: f64,
}

/// The IIE half of a run: networks, store, explorer and its diagnostics.
#[derive(Debug)]
pub struct IieState {
    pub config: IieConfig,
    pub imaginer: Imaginer,
    pub explorer: IieExplorer,
    pub scale: InfluenceScale,
    layout: StateLayout,
    init_stats: InitStats,
    rng: ChaCha8Rng,
    s0_episodes: u64,
    /// s0 episodes waiting for the next segment selection.
    pending: Vec<Episode>,
    losses: LossWindow,
    /// Wall-clock spent in each IIE part (not checkpointed: timing only).
    pub timers: IieTimers,
}

/// Seconds spent in each IIE part over the run, to see what dominates its cost.
#[derive(Debug, Clone, Copy, Default)]
pub struct IieTimers {
    /// Whole episodes that started from imagination (rollout + reset_to + exploring).
    pub imagined_episodes: f64,
    /// The imagination rollouts alone (prompt sampling, retrieval, GPT).
    pub imagine: f64,
    pub imagined_count: u64,
    pub imagined_steps: u64,
    /// Influence through the mixer, segment selection, store insertion.
    pub segments: f64,
    pub prompt_train: f64,
    pub gpt_train: f64,
    pub gpt_steps: u64,
}

impl std::fmt::Display for IieTimers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "imagined episodes {:.1} s ({} episodes, {} imagined steps; rollouts {:.1} s), \
             segments {:.1} s, prompt generator training {:.1} s, GPT training {:.1} s ({} steps)",
            self.imagined_episodes,
            self.imagined_count,
            self.imagined_steps,
            self.imagine,
            self.segments,
            self.prompt_train,
            self.gpt_train,
            self.gpt_steps
        )
    }
}

impl IieState {
    pub fn new(
        config: IieConfig,
        env: &dyn ResettableMultiAgentEnv,
        device: tch::Device,
        seed: u64,
    ) -> Result<Self, String> {
        if let Some(why) = unsupported_reason(env) {
            return Err(why);
        }
        let spec = env.spec();
        let shape = EpisodeShape::of(spec);
        let space = PromptSpace::of(spec);
        let ablation = config.prompt_variant.ablation();
        let (generator, model) =
            iie_models::seeding::with_torch_seed(seed as i64 ^ 0x11E, || -> Result<_, String> {
                let generator =
                    PromptGenerator::new(spec.state_dim, space, config.prompt.clone(), device)?;
                let model =
                    ImaginationModel::new(shape, space, ablation, config.imagination, device)?;
                Ok((generator, model))
            })?;
        let mut imaginer = Imaginer::new(generator, model, config.store_capacity);
        let kept = (config.min_explore_fraction * space.max_timestep as f64).ceil() as usize;
        imaginer.timestep_cap = space.max_timestep.saturating_sub(kept);
        imaginer.clamp_rewards = config.clamp_imagined_rewards;
        Ok(Self {
            imaginer,
            explorer: IieExplorer::new(config.initialize),
            scale: InfluenceScale::new(config.influence_norm),
            layout: spec.state_layout.clone(),
            init_stats: InitStats::default(),
            rng: ChaCha8Rng::seed_from_u64(crate::train::mix_seed(seed, 0x11E)),
            s0_episodes: 0,
            pending: Vec::new(),
            losses: LossWindow::default(),
            timers: IieTimers::default(),
            config,
        })
    }

    /// alpha at `t_env`.
    pub fn alpha(&self, t_env: u64) -> f64 {
        self.config.alpha.alpha(t_env)
    }

    /// One training episode (Algorithm 2, lines 3-18).
    pub fn play(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        learner: &mut Learner,
        t_env: u64,
        seed: u64,
    ) -> crate::Result<Episode> {
        let started = Instant::now();
        let imagine_before = self.imaginer.imagine_secs;
        let z: f64 = self.rng.random();
        let imagine = self.config.alpha.imagine(t_env, z);
        let imaginer: Option<&mut dyn iie_framework::iie::Imagine> = if imagine {
            Some(&mut self.imaginer)
        } else {
            None
        };
        let played = self.explorer.run_episode(
            env,
            &mut learner.policy,
            imaginer,
            seed,
            true,
            &mut self.rng,
        )?;
        self.timers.imagine += self.imaginer.imagine_secs - imagine_before;
        if played.from_imagination {
            self.timers.imagined_episodes += started.elapsed().as_secs_f64();
            self.timers.imagined_count += 1;
            self.timers.imagined_steps +=
                played.episode.imagined.iter().filter(|&&i| i).count() as u64;
            self.init_stats.observe(&self.layout, &played.episode);
        } else {
            self.feed(&played.episode, learner);
        }
        Ok(played.episode)
    }

    /// Pools s0 episodes; every `segment_batch` of them, their segments go into the store.
    /// Trains on schedule.
    fn feed(&mut self, episode: &Episode, learner: &Learner) {
        if episode.is_empty() {
            return;
        }
        let started = Instant::now();
        self.pending.push(episode.clone());
        if self.pending.len() >= self.config.segment_batch {
            let pending = std::mem::take(&mut self.pending);
            let refs: Vec<&Episode> = pending.iter().collect();
            let segments = tch::no_grad(|| {
                let batch = EpisodeBatch::from_episodes(&refs);
                let q_all = learner.agent_qs(&batch);
                segments_from_episodes(
                    &refs,
                    &q_all,
                    &learner.mixer,
                    &mut self.scale,
                    &self.imaginer.model.space,
                    &self.config.segments,
                    &mut self.rng,
                )
            });
            self.imaginer.ingest(&segments);
        }
        self.timers.segments += started.elapsed().as_secs_f64();
        self.s0_episodes += 1;
        let started = Instant::now();
        let c = &self.config;
        let prompt_loss = self.imaginer.train_prompt_from_store(
            c.prompt_train_batches,
            c.prompt_batch_size,
            &mut self.rng,
        );
        if prompt_loss.is_finite() {
            self.losses.prompt_steps += 1;
            self.losses.prompt += prompt_loss;
        }
        self.timers.prompt_train += started.elapsed().as_secs_f64();
        let started = Instant::now();
        if self.s0_episodes % self.config.train_every == 0 {
            for _ in 0..self.config.train_batches {
                let Some(l) = self.imaginer.train_imagination_from_store(
                    1,
                    self.config.train_batch_size,
                    &mut self.rng,
                ) else {
                    break;
                };
                let w = &mut self.losses;
                w.steps += 1;
                w.total += l.total;
                w.state += l.state;
                w.reward += l.reward;
                w.action += l.action;
                w.obs += l.obs;
                self.timers.gpt_steps += 1;
            }
        }
        self.timers.gpt_train += started.elapsed().as_secs_f64();
    }

    /// The interval's diagnostics and mean losses as named metrics (NaN: nothing measured),
    /// then a new interval starts.
    pub fn take_row(&mut self, t_env: u64) -> Vec<(&'static str, f64)> {
        let mut row = self.explorer.diagnostics.take().row();
        let w = std::mem::take(&mut self.losses);
        let per = |v: f64, n: u64| if n == 0 { f64::NAN } else { v / n as f64 };
        let mean = |v: f64| per(v, w.steps);
        row.extend([
            ("iie_alpha", self.alpha(t_env)),
            ("iie_store_size", self.imaginer.store.len() as f64),
            ("iie_prompt_loss", per(w.prompt, w.prompt_steps)),
            ("iie_imagination_loss", mean(w.total)),
            ("iie_imagination_state_loss", mean(w.state)),
            ("iie_imagination_reward_loss", mean(w.reward)),
            ("iie_imagination_action_loss", mean(w.action)),
            ("iie_imagination_obs_loss", mean(w.obs)),
        ]);
        row.extend(self.init_stats.take_row());
        row
    }
}

/// What a checkpoint holds of an IIE run besides the two networks' `.ot` files.
#[derive(Debug, Serialize, Deserialize)]
struct SavedIie {
    store: DemoStore,
    scale: InfluenceScale,
    diagnostics: IieDiagnostics,
    init_stats: InitStats,
    rng: ChaCha8Rng,
    s0_episodes: u64,
    pending: Vec<Episode>,
    losses: LossWindow,
}

const PROMPT_FILE: &str = "iie_prompt_generator";
const MODEL_FILE: &str = "iie_imagination";
const STATE_FILE: &str = "iie_state.bin";

impl IieState {
    /// Writes the prompt generator and imagination model (weights and optimiser state), the
    /// demonstration store, influence scale, rng, counters and the open logging window into
    /// `dir` (a checkpoint's temporary directory, renamed into place by the caller).
    pub fn save(&self, dir: &Path) -> crate::Result<()> {
        self.imaginer.generator.save(dir, PROMPT_FILE)?;
        self.imaginer.model.save(dir, MODEL_FILE)?;
        let saved = SavedIie {
            store: self.imaginer.store.clone(),
            scale: self.scale,
            diagnostics: self.explorer.diagnostics,
            init_stats: self.init_stats,
            rng: self.rng.clone(),
            s0_episodes: self.s0_episodes,
            pending: self.pending.clone(),
            losses: self.losses,
        };
        let path = dir.join(STATE_FILE);
        let file = std::fs::File::create(&path).map_err(|source| IieError::Io {
            path: path.display().to_string(),
            source,
        })?;
        bincode::serialize_into(std::io::BufWriter::new(file), &saved)
            .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))
    }

    /// Restores what [`save`](Self::save) wrote.
    pub fn load(&mut self, dir: &Path) -> crate::Result<()> {
        let path = dir.join(STATE_FILE);
        if !path.exists() {
            return Err(IieError::Run(format!(
                "{}: missing; this checkpoint was written without the IIE state (by an older \
                 version?), so the run cannot resume as IIE",
                path.display()
            )));
        }
        self.imaginer.generator.load(dir, PROMPT_FILE)?;
        self.imaginer.model.load(dir, MODEL_FILE)?;
        let file = std::fs::File::open(&path).map_err(|source| IieError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let saved: SavedIie = bincode::deserialize_from(std::io::BufReader::new(file))
            .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
        self.imaginer.store = saved.store;
        self.scale = saved.scale;
        self.explorer.diagnostics = saved.diagnostics;
        self.init_stats = saved.init_stats;
        self.rng = saved.rng;
        self.s0_episodes = saved.s0_episodes;
        self.pending = saved.pending;
        self.losses = saved.losses;
        Ok(())
    }
}

/// Metric columns an IIE run adds (see [`IieState::take_row`]).
pub const IIE_COLUMNS: [&str; 21] = [
    "iie_episodes",
    "iie_imagined_share",
    "iie_imagined_len",
    "iie_projection_distance",
    "iie_state_error",
    "iie_obs_error",
    "iie_fallbacks",
    "iie_fallback_decode_failed",
    "iie_fallback_too_far",
    "iie_fallback_terminal",
    "iie_alpha",
    "iie_store_size",
    "iie_prompt_loss",
    "iie_imagination_loss",
    "iie_imagination_state_loss",
    "iie_imagination_reward_loss",
    "iie_imagination_action_loss",
    "iie_imagination_obs_loss",
    "iie_init_ally_health",
    "iie_init_enemy_health",
    "iie_init_ally_enemy_distance",
];

#[cfg(test)]
mod tests {
    use super::*;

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
    fn validation_names_the_bad_field() {
        let mut c = IieConfig::default();
        assert!(c.validate().is_ok());
        c.segments.k = 0;
        assert_eq!(c.validate().unwrap_err().0, "segments.k");
        let mut c = IieConfig::default();
        c.alpha.end = 1.5;
        assert_eq!(c.validate().unwrap_err().0, "alpha.end");
        let mut c = IieConfig::default();
        c.imagination.heads = 3;
        assert_eq!(c.validate().unwrap_err().0, "imagination");
    }

    /// Predator-prey with the trait's default capabilities (no `reset_to`).
    struct NoResetTo(Box<dyn ResettableMultiAgentEnv>);

    impl ResettableMultiAgentEnv for NoResetTo {
        fn spec(&self) -> &iie_framework::spec::EnvSpec {
            self.0.spec()
        }
        fn reset(&mut self, seed: u64) -> iie_framework::Result<()> {
            self.0.reset(seed)
        }
        fn step(
            &mut self,
            actions: &[usize],
        ) -> iie_framework::Result<iie_framework::env::StepResult> {
            self.0.step(actions)
        }
        fn obs(&self) -> &[f32] {
            self.0.obs()
        }
        fn state(&self) -> &[f32] {
            self.0.state()
        }
        fn avail_actions(&self) -> &[bool] {
            self.0.avail_actions()
        }
        fn timestep(&self) -> usize {
            self.0.timestep()
        }
    }

    #[test]
    fn envs_without_reset_to_are_refused_with_the_reason() {
        use iie_framework::config::EnvConfig;
        let pp = iie_framework::reference::PredatorPreyConfig::default()
            .build(0)
            .unwrap();
        assert_eq!(unsupported_reason(pp.as_ref()), None);
        let env = NoResetTo(pp);
        let why = unsupported_reason(&env).unwrap();
        assert!(
            why.contains("reset_to") && why.contains("Unsupported"),
            "{why}"
        );
        let err = IieState::new(IieConfig::default(), &env, tch::Device::Cpu, 0).unwrap_err();
        assert_eq!(err, why);
    }

    #[test]
    fn row_names_match_the_columns() {
        let d = iie_framework::iie::IieDiagnostics::default().row();
        let names: Vec<&str> = d.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, IIE_COLUMNS[..names.len()]);
    }
}

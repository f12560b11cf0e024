//! IIE on top of the QMIX learner (Algorithm 2), as the trainer's [`EpisodeSource`]: each training episode draws z ~ U(0, 1); when
//! z > alpha(t_env) it imagines a prefix from s0, `reset_to`s its last state and explores from
//! there (the stitched episode goes to replay); otherwise it explores from s0, the episode's
//! segments (top-K influence ends, through the learner's mixer) feed the demonstration store,
//! and both networks train on them plus a sample of the store (the GPT on a second thread,
//! handed over deterministically: [`crate::iie::trainer`]). `[iie] returning` picks what
//! proposes the initialized states (imagination, the restore control, BC, or the generative
//! and goal-conditioned baselines); the states' env summaries are logged for every method (the
//! paper's Fig. 4e-g).

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::episode::{Episode, EpisodeBatch, EpisodeShape};
use iie_framework::iie::{
    ExploreClock, IieExplorer, InfluenceScale, InitializeConfig, PromptSpace,
};

use crate::episode_source::{EpisodeSource, Fallback, Returned};
use crate::error::{ModelError, Result};
use crate::iie::cg_diffusion::CgDiffusion;
use crate::iie::config::Returning;
use crate::iie::cvae_gan::CvaeGan;
use crate::iie::gc_policy::{GcPolicy, GC_POLICY_COLUMNS};
use crate::iie::init_stats::InitStats;
use crate::iie::state_generator::StateGenerator;
use crate::iie::{
    segments_from_episodes, IieConfig, ImaginationModel, ImagineStats, Imaginer, PromptGenerator,
    TrainReport,
};
use crate::learner::Learner;

/// Why an env cannot run IIE (`None`: it can).
pub fn unsupported_reason(env: &mut dyn ResettableMultiAgentEnv) -> Option<String> {
    if env.reset_support().is_some() {
        return None;
    }
    Some(format!(
        "env {} does not support reset_to (reset_support() is None), which IIE needs to start \
         episodes at imagined states; remove the [iie] table to train plain QMIX",
        env.spec().name
    ))
}

/// Sums over one logging interval of the networks' training losses.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub(super) struct LossWindow {
    prompt_rounds: u64,
    prompt: f64,
    steps: u64,
    total: f64,
    state: f64,
    reward: f64,
    action: f64,
    obs: f64,
    held_out_rounds: u64,
    held_out_action: f64,
    held_out_state: f64,
    /// Real steps played after imagined starts, and how many such starts.
    explore_steps: u64,
    explore_starts: u64,
}

impl LossWindow {
    fn add(&mut self, r: &TrainReport) {
        self.steps += r.steps;
        let l = &r.loss_sums;
        self.total += l.total;
        self.state += l.state;
        self.reward += l.reward;
        self.action += l.action;
        self.obs += l.obs;
        if let Some(h) = r.held_out {
            self.held_out_rounds += 1;
            self.held_out_action += h.action;
            self.held_out_state += h.state;
        }
    }
}

/// Totals over the run (checkpointed).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub(super) struct Counters {
    s0_episodes: u64,
    gpt_steps: u64,
    segment_passes: u64,
}

/// The IIE half of a run: networks, store, explorer and its diagnostics.
#[derive(Debug)]
pub struct IieRunner {
    pub config: IieConfig,
    pub imaginer: Imaginer,
    pub explorer: IieExplorer,
    pub(super) init_stats: InitStats,
    pub(super) rng: ChaCha8Rng,
    pub(super) counters: Counters,
    /// s0 episodes waiting for the next segment selection.
    pub(super) pending: Vec<Episode>,
    pub(super) losses: LossWindow,
    /// [`IIE_COLUMNS`], then the env's state-summary columns.
    columns: Vec<String>,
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
    /// The GC-policy's gradient steps (`returning = "gc_policy"` only).
    pub gc_policy_train: f64,
    /// Time the main loop waited for (or, inline, spent in) the GPT's training.
    pub gpt_wait: f64,
    pub gpt_steps: u64,
}

impl std::fmt::Display for IieTimers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "imagined episodes {:.1} s ({} episodes, {} imagined steps; rollouts {:.1} s), \
             segments {:.1} s, prompt generator training {:.1} s, GC-policy training {:.1} s, \
             waiting for GPT training {:.1} s ({} steps)",
            self.imagined_episodes,
            self.imagined_count,
            self.imagined_steps,
            self.imagine,
            self.segments,
            self.prompt_train,
            self.gc_policy_train,
            self.gpt_wait,
            self.gpt_steps
        )
    }
}

impl IieRunner {
    pub fn new(
        config: IieConfig,
        env: &mut dyn ResettableMultiAgentEnv,
        device: tch::Device,
        seed: u64,
    ) -> Result<Self> {
        if let Some(why) = unsupported_reason(env) {
            return Err(ModelError::Unsupported(why));
        }
        let spec = env.spec();
        let shape = EpisodeShape::of(spec);
        let space = PromptSpace::of(spec);
        let ablation = config.ablation();
        let (generator, model) = crate::seeding::with_torch_seed(seed as i64 ^ 0x11E, || {
            let generator =
                PromptGenerator::new(spec.state_dim, space, config.prompt.clone(), device)?;
            let model = ImaginationModel::new(shape, space, ablation, config.imagination, device)?;
            Ok::<_, String>((generator, model))
        })
        .map_err(ModelError::Unsupported)?;
        // Seeded apart from the other networks, so adding it changes none of theirs.
        let bounds = spec.state_layout.bounds();
        let state_generator: Option<Box<dyn StateGenerator>> = match config.returning {
            Returning::CvaeGan => Some(Box::new(
                crate::seeding::with_torch_seed(seed as i64 ^ 0xC6A, || {
                    CvaeGan::new(
                        spec.state_dim,
                        space,
                        bounds,
                        config.cvae_gan.clone(),
                        config.prompt.clone(),
                        device,
                    )
                })
                .map_err(ModelError::Unsupported)?,
            )),
            Returning::CgDiffusion => Some(Box::new(
                crate::seeding::with_torch_seed(seed as i64 ^ 0xD1F, || {
                    CgDiffusion::new(
                        spec.state_dim,
                        space,
                        bounds,
                        config.cg_diffusion.clone(),
                        config.prompt.clone(),
                        device,
                    )
                })
                .map_err(ModelError::Unsupported)?,
            )),
            _ => None,
        };
        let gc_policy = match config.returning {
            Returning::GcPolicy => Some(
                crate::seeding::with_torch_seed(seed as i64 ^ 0x6C9, || {
                    GcPolicy::new(shape, space, ablation, config.gc_policy.clone(), device)
                })
                .map_err(ModelError::Unsupported)?,
            ),
            _ => None,
        };
        let mut imaginer = Imaginer::new(
            generator,
            model,
            config.store_capacity,
            config.background_training,
        )
        .map_err(ModelError::Unsupported)?;
        imaginer.source = config.returning.source();
        imaginer.state_generator = state_generator;
        imaginer.gc_policy = gc_policy;
        imaginer.scale = InfluenceScale::new(config.influence_norm);
        imaginer.half_life = config.store_half_life;
        imaginer.clamp_rewards = config.clamp_imagined_rewards;
        match config.explore_clock {
            // Algorithm 1: T over 0..=E_max; the real part has its own full episode.
            ExploreClock::Restart => imaginer.timestep_cap = space.max_timestep,
            ExploreClock::Continue => {
                let kept = (config.min_explore_fraction * space.max_timestep as f64).ceil();
                imaginer.timestep_cap = space.max_timestep.saturating_sub(kept as usize);
                imaginer.cap_to_longest = true;
            }
        }
        let explorer = IieExplorer::new(InitializeConfig {
            max_projection_rms: config.max_projection_rms,
            clock: config.explore_clock,
        });
        let init_stats = InitStats::for_env(env);
        let method_columns: &[&str] = match (&imaginer.state_generator, &imaginer.gc_policy) {
            (Some(g), _) => g.columns(),
            (None, Some(_)) => &GC_POLICY_COLUMNS,
            (None, None) => &[],
        };
        let columns = IIE_COLUMNS
            .iter()
            .chain(method_columns)
            .map(|c| c.to_string())
            .chain(init_stats.columns())
            .collect();
        Ok(Self {
            imaginer,
            explorer,
            init_stats,
            columns,
            rng: ChaCha8Rng::seed_from_u64(crate::seeding::mix_seed(seed, 0x11E)),
            counters: Counters::default(),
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
    ) -> Result<Episode> {
        learner.mask_imagined = !self.config.imagined_in_loss;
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
            if played.walked > 0 {
                self.init_stats
                    .observe_at(&*env, &played.episode, played.walked);
            } else {
                self.init_stats.observe(&*env, &played.episode);
            }
            let explored = played.episode.real_steps() - played.walked;
            self.losses.explore_steps += explored as u64;
            self.losses.explore_starts += 1;
        } else {
            self.init_stats.observe_real(&*env, &played.episode);
            self.feed(&played.episode, learner)?;
        }
        // The GC-policy's one gradient step per env step: every real step of the episode,
        // walked, explored or from s0, after its segments (if any) joined the store.
        let started = Instant::now();
        self.imaginer
            .train_gc_policy(played.episode.real_steps(), &mut self.rng)?;
        self.timers.gc_policy_train += started.elapsed().as_secs_f64();
        Ok(played.episode)
    }

    /// After an s0 episode: its segments (pooled over `segment_batch` episodes) go into the
    /// store and both networks train on them (Algorithm 2, lines 14-16).
    fn feed(&mut self, episode: &Episode, learner: &Learner) -> Result<()> {
        if episode.is_empty() {
            return Ok(());
        }
        let started = Instant::now();
        self.pending.push(episode.clone());
        self.counters.s0_episodes += 1;
        if self.pending.len() < self.config.segment_batch {
            self.timers.segments += started.elapsed().as_secs_f64();
            return Ok(());
        }
        let pending = std::mem::take(&mut self.pending);
        let refs: Vec<&Episode> = pending.iter().collect();
        let segments = tch::no_grad(|| {
            let batch = EpisodeBatch::from_episodes(&refs);
            let q_all = learner.agent_qs(&batch);
            segments_from_episodes(
                &refs,
                &q_all,
                &learner.mixer,
                &mut self.imaginer.scale,
                &self.imaginer.model.space,
                &self.config.segments,
                &mut self.rng,
            )
        });
        self.timers.segments += started.elapsed().as_secs_f64();
        let started = Instant::now();
        let schedule = self.config.schedule();
        let (prompt_loss, handed) =
            self.imaginer
                .train_after_episode(&segments, &schedule, &mut self.rng)?;
        let elapsed = started.elapsed().as_secs_f64();
        if prompt_loss.is_finite() {
            self.losses.prompt_rounds += 1;
            self.losses.prompt += prompt_loss;
        }
        if let Some(report) = handed {
            self.losses.add(&report);
            self.counters.gpt_steps += report.steps;
            self.counters.segment_passes += report.segment_passes;
            self.timers.gpt_steps += report.steps;
        }
        self.timers.gpt_wait += elapsed;
        Ok(())
    }

    /// The interval's diagnostics and mean losses as named metrics, [`IIE_COLUMNS`] in order
    /// (NaN: nothing measured); the state-summary means follow in [`take_row`]'s values.
    ///
    /// [`take_row`]: EpisodeSource::take_row
    pub fn named_row(&mut self, t_env: u64) -> Vec<(&'static str, f64)> {
        let d = self.explorer.diagnostics.take();
        let mut row = d.row();
        let w = std::mem::take(&mut self.losses);
        let per = |v: f64, n: u64| if n == 0 { f64::NAN } else { v / n as f64 };
        let mean = |v: f64| per(v, w.steps);
        let st: ImagineStats = self.imaginer.take_stats();
        let c = self.counters;
        let inserted = self.imaginer.store.inserted();
        row.extend([
            ("iie_alpha", self.alpha(t_env)),
            ("iie_store_size", self.imaginer.store.len() as f64),
            ("iie_prompt_loss", per(w.prompt, w.prompt_rounds)),
            ("iie_imagination_loss", mean(w.total)),
            ("iie_imagination_state_loss", mean(w.state)),
            ("iie_imagination_reward_loss", mean(w.reward)),
            ("iie_imagination_action_loss", mean(w.action)),
            ("iie_imagination_obs_loss", mean(w.obs)),
            (
                "iie_heldout_action_nll",
                per(w.held_out_action, w.held_out_rounds),
            ),
            (
                "iie_heldout_state_error",
                per(w.held_out_state, w.held_out_rounds),
            ),
            ("iie_gpt_steps", c.gpt_steps as f64),
            ("iie_segment_passes", c.segment_passes as f64),
            (
                "iie_passes_per_segment",
                if inserted == 0 {
                    f64::NAN
                } else {
                    c.segment_passes as f64 / inserted as f64
                },
            ),
            ("iie_demo_age", per(st.demo_age_sum, st.retrievals)),
            ("iie_prompt_timestep", per(st.timestep_sum, st.prompts)),
            ("iie_prompt_return", per(st.return_sum, st.prompts)),
            ("iie_prompt_influence", per(st.influence_sum, st.prompts)),
        ]);
        row.extend([
            ("iie_store_inserted", inserted as f64),
            ("iie_fallback_empty", d.fallback_empty as f64),
            (
                "iie_explore_len",
                per(w.explore_steps as f64, w.explore_starts),
            ),
        ]);
        row
    }
}

impl EpisodeSource for IieRunner {
    fn play(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        learner: &mut Learner,
        t_env: u64,
        seed: u64,
    ) -> Result<Episode> {
        IieRunner::play(self, env, learner, t_env, seed)
    }

    fn columns(&self) -> &[String] {
        &self.columns
    }

    fn take_row(&mut self, t_env: u64) -> Vec<f64> {
        let named = self.named_row(t_env);
        debug_assert!(named.iter().map(|(n, _)| *n).eq(IIE_COLUMNS));
        let method = match (
            self.imaginer.state_generator.as_mut(),
            self.imaginer.gc_policy.as_mut(),
        ) {
            (Some(g), _) => g.take_row(),
            (None, Some(gc)) => gc.take_row(),
            (None, None) => Vec::new(),
        };
        let summary = self.init_stats.take_row();
        named
            .into_iter()
            .map(|(_, v)| v)
            .chain(method)
            .chain(summary)
            .collect()
    }

    fn save(&mut self, dir: &std::path::Path) -> Result<()> {
        IieRunner::save(self, dir)
    }

    fn load(&mut self, dir: &std::path::Path, shape: &EpisodeShape) -> Result<()> {
        IieRunner::load(self, dir, shape)
    }

    fn timers(&self) -> Option<String> {
        Some(self.timers.to_string())
    }

    fn returning_method(&self) -> Option<&'static str> {
        Some(self.config.returning.name())
    }

    fn play_returned(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        learner: &mut Learner,
        seed: u64,
    ) -> Result<std::result::Result<Returned, Fallback>> {
        let played = self.explorer.run_episode(
            env,
            &mut learner.policy,
            Some(&mut self.imaginer),
            seed,
            true,
            &mut self.rng,
        )?;
        Ok(crate::iie::returned::returned(played))
    }
}

/// The fixed metric columns an IIE run adds (see [`IieRunner::named_row`]); the env's
/// state-summary columns follow them.
pub const IIE_COLUMNS: [&str; 30] = [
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
    "iie_heldout_action_nll",
    "iie_heldout_state_error",
    "iie_gpt_steps",
    "iie_segment_passes",
    "iie_passes_per_segment",
    "iie_demo_age",
    "iie_prompt_timestep",
    "iie_prompt_return",
    "iie_prompt_influence",
    "iie_store_inserted",
    "iie_fallback_empty",
    "iie_explore_len",
];

#[cfg(test)]
mod tests;

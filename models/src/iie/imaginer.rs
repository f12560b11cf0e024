//! The `Imagine` implementation IieExplorer calls: Algorithm 1 prompt, nearest demonstration,
//! GPT rollout. Also where segments are ingested (demonstration store) and both networks
//! trained.

use iie_framework::episode::Episode;
use iie_framework::iie::{DemoStore, Imagine, Prompt, Segment};
use iie_framework::Result;
use rand::{Rng, RngCore};

use crate::iie::imagination::{ImaginationLosses, ImaginationModel};
use crate::iie::prompt_generator::PromptGenerator;

#[derive(Debug)]
pub struct Imaginer {
    pub generator: PromptGenerator,
    pub model: ImaginationModel,
    pub store: DemoStore,
    /// The prompt of the latest imagination (for logging).
    pub last_prompt: Option<Prompt>,
    /// Wall-clock seconds spent in [`Imagine::imagine`] (for profiling).
    pub imagine_secs: f64,
    /// The largest timestep-to-go a prompt may ask for, whatever the store holds: keeps
    /// time to explore after `reset_to`, which continues the episode's clock (see
    /// `IieConfig::min_explore_fraction`).
    pub timestep_cap: usize,
    /// Hold imagined rewards to the range the stored segments saw.
    pub clamp_rewards: bool,
}

impl Imaginer {
    pub fn new(generator: PromptGenerator, model: ImaginationModel, store_capacity: usize) -> Self {
        Self {
            generator,
            model,
            store: DemoStore::new(store_capacity),
            last_prompt: None,
            imagine_secs: 0.0,
            timestep_cap: usize::MAX,
            clamp_rewards: true,
        }
    }

    /// Algorithm 1's `T_max`: the longest segment in memory (`E_t^M`), at most
    /// `timestep_cap`. With the kappa tilt spanning `0..=E_max` instead, an undertrained
    /// generator drew T near E_max, past every real segment.
    pub fn timestep_high(&self) -> usize {
        self.store
            .longest_timestep()
            .unwrap_or(usize::MAX)
            .min(self.timestep_cap)
    }

    /// Stores segments as demonstrations.
    pub fn ingest(&mut self, segments: &[Segment]) {
        for s in segments {
            self.store.insert(s.clone());
        }
    }

    /// One step of each network on `segments`; returns (prompt loss, imagination losses).
    pub fn train(&mut self, segments: &[&Segment]) -> (f64, ImaginationLosses) {
        if segments.is_empty() {
            return (0.0, ImaginationLosses::default());
        }
        let prompt_loss = self.generator.train_step(segments);
        let losses = self.model.train_step(segments);
        (prompt_loss, losses)
    }
}

impl Imaginer {
    /// `batch_size` segments drawn uniformly (with replacement) from the store.
    fn draw<R: Rng + ?Sized>(&self, batch_size: usize, rng: &mut R) -> Vec<Segment> {
        let stored = self.store.segments().len();
        if stored == 0 {
            return Vec::new();
        }
        (0..batch_size)
            .map(|_| self.store.segments()[rng.random_range(0..stored)].clone())
            .collect()
    }

    /// `batches` training steps, each on `batch_size` segments drawn uniformly (with
    /// replacement) from the demonstration store: the "every N episodes, M batches" schedule.
    /// Returns the last step's losses (zeros when the store is empty). Dropout draws from
    /// libtorch's RNG, seeded from `rng` per step, so runs (and resumed runs) repeat.
    pub fn train_from_store<R: Rng + ?Sized>(
        &mut self,
        batches: usize,
        batch_size: usize,
        rng: &mut R,
    ) -> (f64, ImaginationLosses) {
        let mut last = (0.0, ImaginationLosses::default());
        for _ in 0..batches {
            let picks = self.draw(batch_size, rng);
            if picks.is_empty() {
                break;
            }
            let refs: Vec<&Segment> = picks.iter().collect();
            let seed = rng.next_u64() as i64;
            last = crate::seeding::with_torch_seed(seed, || self.train(&refs));
        }
        last
    }

    /// Only the prompt generator: `batches` steps on `batch_size` stored segments. It is a
    /// small MLP (well under a millisecond a step), so it can train on every s0 episode as
    /// Algorithm 2 does, while the GPT trains on a sparser schedule. Returns the mean loss
    /// (NaN when nothing was trained).
    pub fn train_prompt_from_store<R: Rng + ?Sized>(
        &mut self,
        batches: usize,
        batch_size: usize,
        rng: &mut R,
    ) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for _ in 0..batches {
            let picks = self.draw(batch_size, rng);
            if picks.is_empty() {
                break;
            }
            let refs: Vec<&Segment> = picks.iter().collect();
            sum += self.generator.train_step(&refs);
            n += 1;
        }
        if n == 0 {
            f64::NAN
        } else {
            sum / n as f64
        }
    }

    /// Only the imagination model: `batches` steps; the last step's losses.
    pub fn train_imagination_from_store<R: Rng + ?Sized>(
        &mut self,
        batches: usize,
        batch_size: usize,
        rng: &mut R,
    ) -> Option<ImaginationLosses> {
        let mut last = None;
        for _ in 0..batches {
            let picks = self.draw(batch_size, rng);
            if picks.is_empty() {
                break;
            }
            let refs: Vec<&Segment> = picks.iter().collect();
            let seed = rng.next_u64() as i64;
            last = Some(crate::seeding::with_torch_seed(seed, || {
                self.model.train_step(&refs)
            }));
        }
        last
    }
}

impl Imagine for Imaginer {
    fn imagine(
        &mut self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Episode> {
        let started = std::time::Instant::now();
        let prompt = self.generator.sample_below(s0, self.timestep_high(), rng);
        self.last_prompt = Some(prompt);
        let ablation = self.model.ablation;
        let demo = if ablation.demonstration {
            self.store.nearest(&prompt, &self.model.space, &ablation)
        } else {
            None
        };
        let reward_range = if self.clamp_rewards {
            self.store.reward_range()
        } else {
            None
        };
        let episode = self
            .model
            .imagine_within(s0, obs0, avail0, &prompt, demo, reward_range, rng)
            .episode;
        self.imagine_secs += started.elapsed().as_secs_f64();
        Ok(episode)
    }
}

//! The `Imagine` implementation IieExplorer calls: Algorithm 1 prompt, nearest demonstration,
//! GPT rollout (or, for the `restore` control, the demonstration itself; for the baselines, a
//! generated state or a GC-policy walk). Also where segments
//! are ingested into the demonstration store and both networks trained after every s0 episode
//! (Algorithm 2, lines 14-16).

use std::path::Path;

use iie_framework::episode::Episode;
use iie_framework::iie::{
    DemoStore, Imagine, InfluenceScale, InitializeSource, Prompt, PromptCursor, Segment, Start,
};
use iie_framework::Result;
use rand::{Rng, RngCore, SeedableRng};

use crate::iie::gc_policy::GcPolicy;
use crate::iie::imagination::ImaginationModel;
use crate::iie::prompt_generator::PromptGenerator;
use crate::iie::state_generator::StateGenerator;
use crate::iie::trainer::{GptTrainer, TrainJob, TrainReport};

/// How both networks train after an s0 episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainSchedule {
    /// Passes over the training set (the paper's 5 epochs).
    pub epochs: usize,
    /// Stored segments drawn (recency-weighted) to join the segments just cut.
    pub replay_segments: usize,
    /// Segments per optimizer step.
    pub batch_size: usize,
}

/// What the rollouts sampled and retrieved since the last [`Imaginer::take_stats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImagineStats {
    pub prompts: u64,
    pub timestep_sum: f64,
    pub return_sum: f64,
    pub influence_sum: f64,
    pub retrievals: u64,
    /// Ages of the retrieved demonstrations, in store insertions.
    pub demo_age_sum: f64,
}

#[derive(Debug)]
pub struct Imaginer {
    pub generator: PromptGenerator,
    /// The copy rollouts read; it takes the trainer's weights at each hand-over.
    pub model: ImaginationModel,
    pub trainer: GptTrainer,
    pub store: DemoStore,
    /// Levels of stored segments' influence are computed with it when they are used.
    pub scale: InfluenceScale,
    pub source: InitializeSource,
    /// With `source = Generated`: what proposes the state (CVAE-GAN, CG-diffusion).
    pub state_generator: Option<Box<dyn StateGenerator>>,
    /// With `source = Walked`: the goal-conditioned policy and its archive.
    pub gc_policy: Option<GcPolicy>,
    /// The prompt of the latest imagination (for logging).
    pub last_prompt: Option<Prompt>,
    /// Wall-clock seconds spent in [`Imagine::imagine`] (for profiling).
    pub imagine_secs: f64,
    /// The largest timestep-to-go a prompt may ask for (Algorithm 1's `T_max`; E_max, or
    /// less to keep time to explore when `reset_to` continues the episode clock).
    pub timestep_cap: usize,
    /// Also keep T at most the longest stored segment (the `continue` clock's rule).
    pub cap_to_longest: bool,
    /// Hold imagined rewards to the range the stored segments saw.
    pub clamp_rewards: bool,
    /// Half-life, in insertions, of the recency weighting of training draws (0: uniform).
    pub half_life: f64,
    pub stats: ImagineStats,
}

impl Imaginer {
    /// `model` is the rollout copy; the trainer gets a twin of it, on its own thread when
    /// `background`.
    pub fn new(
        generator: PromptGenerator,
        model: ImaginationModel,
        store_capacity: usize,
        background: bool,
    ) -> std::result::Result<Self, String> {
        let twin = model.twin().map_err(|e| e.to_string())?;
        let trainer = GptTrainer::new(twin, background).map_err(|e| e.to_string())?;
        Ok(Self {
            generator,
            model,
            trainer,
            store: DemoStore::new(store_capacity),
            scale: InfluenceScale::default(),
            source: InitializeSource::Imagined,
            state_generator: None,
            gc_policy: None,
            last_prompt: None,
            imagine_secs: 0.0,
            timestep_cap: usize::MAX,
            cap_to_longest: false,
            clamp_rewards: true,
            half_life: 0.0,
            stats: ImagineStats::default(),
        })
    }

    /// The largest T prompts may ask for now.
    pub fn timestep_high(&self) -> usize {
        let cap = self.timestep_cap.min(self.model.space.max_timestep);
        if self.cap_to_longest {
            self.store.longest_timestep().unwrap_or(cap).min(cap)
        } else {
            cap
        }
    }

    /// Stores segments as demonstrations.
    pub fn ingest(&mut self, segments: &[Segment]) {
        for s in segments {
            self.store.insert(s.clone());
        }
    }

    /// `n` stored segments, recency-weighted, influence levelled now.
    pub fn draw<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<Segment> {
        (0..n)
            .filter_map(|_| self.store.draw_slot(self.half_life, rng))
            .map(|i| self.store.levelled(i, &self.scale))
            .collect()
    }

    /// A segment with its influence level as the store sees it now.
    fn levelled(&self, s: &Segment) -> Segment {
        let mut s = s.clone();
        s.prompt.influence = self.store.influence_level(s.end_influence, &self.scale);
        s
    }

    /// `epochs` passes of the prompt generator over `set`; the mean loss (NaN: no step).
    pub fn train_prompt<R: Rng + ?Sized>(
        &mut self,
        set: &[Segment],
        schedule: &TrainSchedule,
        rng: &mut R,
    ) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        let mut order: Vec<usize> = (0..set.len()).collect();
        for _ in 0..schedule.epochs {
            rand::seq::SliceRandom::shuffle(order.as_mut_slice(), rng);
            for chunk in order.chunks(schedule.batch_size.max(1)) {
                let refs: Vec<&Segment> = chunk.iter().map(|&i| &set[i]).collect();
                sum += self.generator.train_step(&refs);
                n += 1;
            }
        }
        if n == 0 {
            f64::NAN
        } else {
            sum / n as f64
        }
    }

    /// Algorithm 2, lines 14-16, after an s0 episode whose segments are `new`: store them,
    /// train the prompt generator on them plus `replay_segments` stored ones, and submit the
    /// same set to the imagination model's trainer. Returns the prompt generator's mean loss
    /// and the report of the previous GPT job, whose weights the rollout copy now has. With
    /// `source = restore` the GPT is not trained (nothing reads it); the rng advances alike.
    pub fn train_after_episode<R: Rng + ?Sized>(
        &mut self,
        new: &[Segment],
        schedule: &TrainSchedule,
        rng: &mut R,
    ) -> crate::error::Result<(f64, Option<TrainReport>)> {
        self.ingest(new);
        if let Some(gc) = self.gc_policy.as_mut() {
            gc.offer(new);
        }
        let mut set: Vec<Segment> = new
            .iter()
            .filter(|s| !s.episode.is_empty())
            .map(|s| self.levelled(s))
            .collect();
        let held_out = set.len();
        set.extend(self.draw(schedule.replay_segments, rng));
        let prompt_loss = self.train_prompt(&set, schedule, rng);
        if !set.is_empty() && !prompt_loss.is_finite() {
            return Err(crate::error::ModelError::NonFiniteIie(format!(
                "the prompt generator's loss ({prompt_loss})"
            )));
        }
        let seed = rng.next_u64();
        if let Some(g) = self.state_generator.as_mut() {
            train_state_generator(g.as_mut(), &set, schedule, rng)?;
        }
        if self.source != InitializeSource::Imagined || set.is_empty() {
            return Ok((prompt_loss, None));
        }
        let job = TrainJob {
            segments: set,
            held_out,
            epochs: schedule.epochs,
            batch_size: schedule.batch_size,
            seed,
        };
        let handed = match self.trainer.submit(job)? {
            Some(staged) => {
                let total = staged.report.loss_sums.total;
                if staged.report.steps > 0 && !total.is_finite() {
                    return Err(crate::error::ModelError::NonFiniteIie(format!(
                        "the imagination model's loss ({total})"
                    )));
                }
                crate::iie::trainer::apply_weights(&mut self.model, &staged.weights)?;
                Some(staged.report)
            }
            None => None,
        };
        Ok((prompt_loss, handed))
    }

    fn count_prompt(&mut self, prompt: Prompt) {
        self.last_prompt = Some(prompt);
        let st = &mut self.stats;
        st.prompts += 1;
        st.timestep_sum += prompt.timestep_to_go as f64;
        st.return_sum += prompt.return_to_go as f64;
        st.influence_sum += prompt.influence as f64;
    }

    /// The GC-policy's gradient steps for `env_steps` new env steps, on the store as it is
    /// (a stream of their own, drawn from `rng`); nothing without a GC-policy.
    pub fn train_gc_policy<R: Rng + ?Sized>(
        &mut self,
        env_steps: usize,
        rng: &mut R,
    ) -> crate::error::Result<()> {
        let Some(gc) = self.gc_policy.as_mut() else {
            return Ok(());
        };
        let mut draw = rand_chacha::ChaCha8Rng::seed_from_u64(rng.next_u64());
        gc.train_env_steps(env_steps, &self.store, &self.scale, &mut draw)
    }

    /// Reads and clears the rollout statistics.
    pub fn take_stats(&mut self) -> ImagineStats {
        std::mem::take(&mut self.stats)
    }

    /// Writes the prompt generator, the rollout copy (weights) and the training copy
    /// (weights and AdamW state) into `dir` as `<name>_prompt_generator`, `<name>_rollout.ot`
    /// and `<name>`; returns the report of a job awaiting hand-over.
    pub fn save(&mut self, dir: &Path, name: &str) -> crate::error::Result<Option<TrainReport>> {
        self.generator
            .save(dir, &format!("{name}_prompt_generator"))?;
        if let Some(g) = &self.state_generator {
            g.save(dir, &format!("{name}_state_generator"))?;
        }
        if let Some(gc) = &self.gc_policy {
            gc.save(dir, &format!("{name}_gc_policy"))?;
        }
        let path = dir.join(format!("{name}_rollout.ot"));
        self.model.var_store().save(&path)?;
        self.trainer.save(dir, name)
    }

    /// Restores what [`save`](Self::save) wrote; `pending` is the report it returned.
    pub fn load(
        &mut self,
        dir: &Path,
        name: &str,
        pending: Option<TrainReport>,
    ) -> crate::error::Result<()> {
        self.generator
            .load(dir, &format!("{name}_prompt_generator"))?;
        if let Some(g) = self.state_generator.as_mut() {
            g.load(dir, &format!("{name}_state_generator"))?;
        }
        if let Some(gc) = self.gc_policy.as_mut() {
            gc.load(dir, &format!("{name}_gc_policy"))?;
        }
        let path = dir.join(format!("{name}_rollout.ot"));
        self.model.var_store_mut().load(&path).map_err(|e| {
            crate::error::ModelError::Checkpoint {
                path: path.display().to_string(),
                reason: crate::error::torch_message(&e),
            }
        })?;
        self.trainer.load(dir, name, pending)
    }
}

/// `epochs` passes of the state generator over `set`, in minibatches like the prompt
/// generator's (from a stream of their own, drawn from `rng`).
fn train_state_generator<R: Rng + ?Sized>(
    g: &mut dyn StateGenerator,
    set: &[Segment],
    schedule: &TrainSchedule,
    rng: &mut R,
) -> crate::error::Result<()> {
    let mut order: Vec<usize> = (0..set.len()).collect();
    let mut draw = rand_chacha::ChaCha8Rng::seed_from_u64(rng.next_u64());
    for _ in 0..schedule.epochs {
        rand::seq::SliceRandom::shuffle(order.as_mut_slice(), &mut draw);
        for chunk in order.chunks(schedule.batch_size.max(1)) {
            let refs: Vec<&Segment> = chunk.iter().map(|&i| &set[i]).collect();
            g.train_step(&refs, &mut draw)?;
        }
    }
    Ok(())
}

impl Imagine for Imaginer {
    /// With a state generator, a proposed state ([`Start::State`]) from s0 and an Algorithm 1
    /// prompt; with a GC-policy, a walk to an archived goal (none reachable: an empty walk,
    /// so the episode starts at s0); otherwise the imagined (or restored) prefix.
    fn propose(
        &mut self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Start> {
        let started = std::time::Instant::now();
        if let Some(gc) = self.gc_policy.as_mut() {
            let max_steps = gc.walk_cap();
            let goal = gc.choose_goal(&self.store, &self.scale, rng);
            if let Some(goal) = goal {
                self.count_prompt(goal);
            }
            self.imagine_secs += started.elapsed().as_secs_f64();
            return Ok(match goal {
                Some(goal) => Start::Walk { goal, max_steps },
                None => Start::Walk {
                    goal: Prompt {
                        timestep_to_go: 0,
                        return_to_go: 0,
                        influence: 0,
                    },
                    max_steps: 0,
                },
            });
        }
        let high = self.timestep_high();
        let Some(g) = &self.state_generator else {
            return self.imagine(s0, obs0, avail0, rng).map(Start::Prefix);
        };
        let prompt = self.generator.sample_below(s0, high, rng);
        let state = g.propose(s0, &prompt, rng);
        self.count_prompt(prompt);
        self.imagine_secs += started.elapsed().as_secs_f64();
        Ok(Start::State(state))
    }

    fn walk_actions(
        &mut self,
        cursor: &PromptCursor,
        state: &[f32],
        avail: &[bool],
        rng: &mut dyn RngCore,
        actions: &mut [usize],
    ) -> Result<()> {
        let started = std::time::Instant::now();
        let gc = self
            .gc_policy
            .as_ref()
            .ok_or_else(|| iie_framework::Error::Config {
                field: "iie.returning".into(),
                reason: "a walk needs returning = \"gc_policy\"".into(),
            })?;
        let acted = gc.act(cursor, state, avail, rng, actions);
        self.imagine_secs += started.elapsed().as_secs_f64();
        acted.map_err(|reason| iie_framework::Error::Config {
            field: "iie.gc_policy".into(),
            reason,
        })
    }

    fn walk_ended(&mut self, state: &[f32], steps: usize) {
        if let Some(gc) = self.gc_policy.as_mut() {
            gc.walk_ended(state, steps);
        }
    }

    fn imagine(
        &mut self,
        s0: &[f32],
        obs0: &[f32],
        avail0: &[bool],
        rng: &mut dyn RngCore,
    ) -> Result<Episode> {
        let started = std::time::Instant::now();
        let prompt = self.generator.sample_below(s0, self.timestep_high(), rng);
        self.count_prompt(prompt);
        let ablation = self.model.ablation;
        let restore = self.source == InitializeSource::Restore;
        let demo = if ablation.demonstration || restore {
            self.store
                .nearest(&prompt, &self.model.space, &ablation, &self.scale)
        } else {
            None
        };
        if let Some(d) = &demo {
            self.stats.retrievals += 1;
            self.stats.demo_age_sum += d.age as f64;
        }
        if restore {
            // The real segment replaces the imagined prefix; nothing stored: nothing to do.
            let episode = match demo {
                Some(d) => d.segment.episode.clone(),
                None => Episode::new(self.model.shape, obs0, s0, avail0),
            };
            self.imagine_secs += started.elapsed().as_secs_f64();
            return Ok(episode);
        }
        let demo = demo.map(|d| self.levelled(d.segment));
        let reward_range = if self.clamp_rewards {
            self.store.reward_range()
        } else {
            None
        };
        let episode = self
            .model
            .imagine_within(s0, obs0, avail0, &prompt, demo.as_ref(), reward_range, rng)
            .episode;
        self.imagine_secs += started.elapsed().as_secs_f64();
        Ok(episode)
    }
}

//! The training loop: play an exploring episode, store it, train on a batch, test greedily every
//! `test_interval` env steps, log a metrics row, checkpoint at intervals.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::episode::{Episode, EpisodeBatch, EpisodeShape};
use iie_framework::replay::ReplayBuffer;
use iie_models::episode_source::{EpisodeSource, FromReset};
use iie_models::iie::IieRunner;
use iie_models::learner::{Learner, LearnerCounters};

use crate::checkpoint;
use crate::error::{IieError, Result};
use crate::metrics::MetricsLog;
use crate::progress::{Progress, Snapshot};
use crate::recipe::Recipe;
use crate::run_dir::{self, timestamp, RunLock};

mod evaluate;
mod returned;
mod window;

pub use returned::{FallbackCount, ReturnedSample};
pub use window::{MetricSums, Window};

/// Knobs that are not part of the experiment.
#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// No progress output.
    pub quiet: bool,
    /// Stop (as if killed) once `t_env` reaches this, without a final checkpoint. For tests.
    pub crash_at: Option<u64>,
    /// Raised by SIGTERM / SIGINT (see [`crate::signals`]): the run checkpoints at the end of
    /// the current episode and its update, then stops with [`IieError::Interrupted`].
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// Everything besides networks and replay that a checkpoint restores.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunState {
    pub t_env: u64,
    pub episodes: u64,
    pub last_test_t: Option<u64>,
    pub test_rounds: u64,
    pub metric_rows: u64,
    pub window: Window,
    pub learner: LearnerCounters,
    pub policy_rng: ChaCha8Rng,
    pub sample_rng: ChaCha8Rng,
    pub last_checkpoint_t: u64,
    pub last_test_win_rate: f64,
    pub last_return: f64,
}

/// A run in progress.
pub struct Trainer {
    pub recipe: Recipe,
    pub dir: PathBuf,
    /// `run.parallel_envs` training envs, played in lockstep each round.
    envs: Vec<Box<dyn ResettableMultiAgentEnv>>,
    test_env: Box<dyn ResettableMultiAgentEnv>,
    pub learner: Learner,
    pub buffer: ReplayBuffer,
    pub state: RunState,
    /// Where training episodes come from: IIE when the recipe has `[iie]`, else the env's
    /// reset.
    pub source: Box<dyn EpisodeSource>,
    log: MetricsLog,
    window_start: Instant,
    /// The resolved recipe, stored in every checkpoint.
    resolved: String,
    /// What resuming had to skip or could not verify (empty for a new run).
    pub resume_warnings: Vec<String>,
    /// Opened by [`open_read_only`](Self::open_read_only): `run` and `checkpoint` refuse.
    read_only: bool,
    /// Held for the trainer's life: no second process writes this run.
    _lock: RunLock,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("dir", &self.dir)
            .field("env", &self.envs[0].spec().name)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

pub use iie_models::seeding::mix_seed;

const TEST_STREAM: u64 = 0x7E57_7E57;
/// Build seeds of the training envs after the first (`run.parallel_envs`).
const ENV_STREAM: u64 = 0xE4E5_0000;

impl Trainer {
    /// Builds envs and networks for `recipe` in `dir`; `keep_rows` metrics rows are kept.
    fn build(
        recipe: Recipe,
        resolved: &str,
        dir: PathBuf,
        (keep_rows, resumed_at): (u64, Option<u64>),
        lock: RunLock,
    ) -> Result<Self> {
        // Validated to 1..=256 with the recipe.
        iie_models::set_torch_threads(recipe.run.torch_threads as i32);
        let seed = recipe.run.seed;
        let mut envs = Vec::with_capacity(recipe.run.parallel_envs);
        for i in 0..recipe.run.parallel_envs as u64 {
            // env 0 is built as a one-env run builds it, so parallel_envs = 1 is that run
            let build_seed = if i == 0 {
                seed
            } else {
                mix_seed(seed, ENV_STREAM + i)
            };
            envs.push(
                recipe
                    .env
                    .build(build_seed)
                    .map_err(|e| IieError::Run(format!("building training env {i}: {e}")))?,
            );
        }
        let env = &mut envs[0];
        let test_env = recipe
            .env
            .build(mix_seed(seed, TEST_STREAM))
            .map_err(|e| IieError::Run(format!("building the test env: {e}")))?;
        env.spec()
            .validate()
            .map_err(|e| IieError::Run(format!("env spec: {e}")))?;
        crate::commands::preflight(&recipe)?;
        let shape = EpisodeShape::of(env.spec());
        let device = recipe.run.device.to_tch()?;
        let mut learner = Learner::new(recipe.learner_config(), shape, device, seed)?;
        learner.concurrent_target = recipe.run.learner_threads == 2;
        let source: Box<dyn EpisodeSource> = match &recipe.iie {
            Some(c) => Box::new(
                IieRunner::new(c.clone(), env.as_mut(), device, seed)
                    .map_err(|e| IieError::Run(format!("[iie]: {e}")))?,
            ),
            None => Box::new(FromReset),
        };
        let buffer = ReplayBuffer::new(recipe.replay.buffer());
        let state = RunState {
            t_env: 0,
            episodes: 0,
            last_test_t: None,
            test_rounds: 0,
            metric_rows: 0,
            window: Window::default(),
            learner: LearnerCounters::default(),
            policy_rng: learner.policy.rng.clone(),
            sample_rng: ChaCha8Rng::seed_from_u64(mix_seed(seed, 0x5A3F)),
            last_checkpoint_t: 0,
            last_test_win_rate: f64::NAN,
            last_return: f64::NAN,
        };
        let mut extra = source.columns().to_vec();
        extra.extend(learner.extra_columns().iter().map(|c| c.to_string()));
        extra.extend(crate::metrics::env_columns(env.metric_names()));
        // Nothing already logged changes before a resume has restored its checkpoint.
        let log = MetricsLog::open_deferred(&dir, keep_rows, resumed_at, &extra)?;
        Ok(Self {
            recipe,
            dir,
            envs,
            test_env,
            learner,
            buffer,
            state,
            source,
            log,
            window_start: Instant::now(),
            resolved: resolved.to_string(),
            resume_warnings: Vec::new(),
            read_only: false,
            _lock: lock,
        })
    }

    /// Starts a new run under `runs_dir/<name>/<timestamp>/`, saving the resolved recipe.
    pub fn create(recipe: Recipe, resolved: &str) -> Result<Self> {
        let parent = recipe.run.runs_dir.join(&recipe.run.name);
        let dir = run_dir::create_unique(&parent, &timestamp())?;
        let lock = run_dir::lock(&dir)?;
        let path = dir.join("recipe.toml");
        let built = std::fs::write(&path, resolved)
            .map_err(|source| IieError::Io {
                path: path.display().to_string(),
                source,
            })
            .and_then(|()| Self::build(recipe, resolved, dir.clone(), (0, None), lock))
            .and_then(|mut t| t.log.commit().map(|()| t));
        if built.is_err() {
            // A run that never started leaves nothing behind (it holds only recipe.toml).
            let _ = std::fs::remove_dir_all(&dir);
        }
        built
    }

    /// Reopens `dir` at its latest checkpoint.
    pub fn resume(dir: &Path) -> Result<Self> {
        Self::resume_with(dir, None)
    }

    /// [`resume`](Self::resume), optionally with a new budget: `run.t_max` becomes `t_max`
    /// (it must exceed the checkpoint's step count), and the run's `recipe.toml` records it
    /// once the checkpoint has loaded, so a finished run can be extended in place.
    pub fn resume_with(dir: &Path, t_max: Option<u64>) -> Result<Self> {
        Self::resume_into(dir, t_max, None)
    }

    /// The run in `dir` at its latest checkpoint, for reading only (`iie returned`): its logs
    /// open in `scratch`, its replay buffer is not read, and `run` / `checkpoint` refuse, so
    /// nothing in `dir` changes. A shared lock on `dir` (never created) keeps a trainer from
    /// rotating the checkpoint being read.
    pub fn open_read_only(dir: &Path, scratch: &Path) -> Result<Self> {
        std::fs::create_dir_all(scratch).map_err(|source| IieError::Io {
            path: scratch.display().to_string(),
            source,
        })?;
        Self::resume_into(dir, None, Some(scratch))
    }

    /// [`resume_with`](Self::resume_with), with the logs in `log_dir` instead of `dir`.
    fn resume_into(dir: &Path, t_max: Option<u64>, log_dir: Option<&Path>) -> Result<Self> {
        let lock = match log_dir {
            None => run_dir::lock(dir)?,
            Some(_) => run_dir::lock_shared(dir)?,
        };
        let path = dir.join("recipe.toml");
        let overrides: Vec<String> = t_max.iter().map(|n| format!("run.t_max={n}")).collect();
        let (recipe, resolved) = Recipe::load(&path, &overrides)?;
        let (ckpt, warnings) = checkpoint::latest_verified(dir)?.ok_or_else(|| {
            IieError::Run(format!("{}: no checkpoint to resume from", dir.display()))
        })?;
        let trained_with = ckpt.join(checkpoint::RECIPE_FILE);
        if let Ok(old) = std::fs::read_to_string(&trained_with) {
            let changed = crate::recipe::changed_keys(&old, &resolved)
                .map_err(|e| IieError::Run(format!("{}: {e}", trained_with.display())))?;
            if let Some(key) = changed
                .iter()
                .find(|k| !crate::recipe::RESUMABLE_KEYS.contains(&k.as_str()))
            {
                return Err(IieError::Run(format!(
                    "{}: `{key}` differs from what the checkpoint was trained with ({}), so \
                     resuming would not continue the same run; only {} may change",
                    path.display(),
                    trained_with.display(),
                    crate::recipe::RESUMABLE_KEYS.join(", ")
                )));
            }
        }
        let state: RunState = checkpoint::read_state(&ckpt)?;
        let mut t = match log_dir {
            None => Self::build(
                recipe,
                &resolved,
                dir.to_path_buf(),
                (state.metric_rows, Some(state.t_env)),
                lock,
            )?,
            Some(scratch) => {
                Self::build(recipe, &resolved, scratch.to_path_buf(), (0, None), lock)?
            }
        };
        t.resume_warnings = warnings;
        if log_dir.is_some() {
            // A reader plays no updates: the replay buffer stays unread.
            t.read_only = true;
            checkpoint::restore_networks(&ckpt, &mut t.learner, t.source.as_mut())?;
        } else {
            let expect_replay = t.recipe.replay.save_replay;
            checkpoint::restore(
                &ckpt,
                &mut t.learner,
                &mut t.buffer,
                t.source.as_mut(),
                expect_replay,
            )?;
        }
        t.learner.counters = state.learner;
        t.learner.policy.rng = state.policy_rng.clone();
        if let Some(n) = t_max {
            if n <= state.t_env {
                return Err(IieError::Run(format!(
                    "{}: --t-max {n} must exceed the checkpoint's t_env {}",
                    dir.display(),
                    state.t_env
                )));
            }
            let tmp = dir.join("recipe.toml.tmp");
            std::fs::write(&tmp, &resolved)
                .and_then(|()| std::fs::rename(&tmp, &path))
                .map_err(|source| IieError::Io {
                    path: path.display().to_string(),
                    source,
                })?;
        }
        t.state = state;
        // Only now, with everything that can refuse the resume behind it, drop the rows
        // logged after the checkpoint.
        t.log.commit()?;
        Ok(t)
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            t_env: self.state.t_env,
            t_max: self.recipe.run.t_max,
            test_win_rate: self.state.last_test_win_rate,
            return_mean: self.state.last_return,
            epsilon: self.learner.policy.epsilon_at(self.state.t_env),
        }
    }

    /// The run reached `t_max` and logged and checkpointed its final step: resuming it has
    /// nothing to do (`--t-max` extends it).
    pub fn is_finished(&self) -> bool {
        self.state.t_env >= self.recipe.run.t_max
            && self.state.last_test_t == Some(self.state.t_env)
    }

    /// Runs to `t_max` (or `crash_at`); returns the run directory. A finished run is left as
    /// it is (no second final row or checkpoint).
    pub fn run(mut self, options: &TrainOptions) -> Result<PathBuf> {
        self.refuse_if_read_only("train")?;
        if self.is_finished() {
            return Ok(self.dir);
        }
        let progress = Progress::new(self.recipe.run.t_max, self.state.t_env, options.quiet);
        let seed = self.recipe.run.seed;
        while self.state.t_env < self.recipe.run.t_max {
            if self
                .state
                .last_test_t
                .is_none_or(|t| self.state.t_env - t >= self.recipe.run.test_interval)
            {
                self.test_and_log()?;
                progress.row(&self.snapshot());
            }
            if options.crash_at.is_some_and(|c| self.state.t_env >= c) {
                return Ok(self.dir);
            }
            self.learner.policy.t_env = self.state.t_env;
            let seeds: Vec<u64> = (0..self.envs.len() as u64)
                .map(|i| mix_seed(seed, self.state.episodes + i))
                .collect();
            let episodes = self
                .source
                .play_many(&mut self.envs, &mut self.learner, self.state.t_env, &seeds)
                .map_err(|e| {
                    IieError::Run(format!("training env, at t_env {}: {e}", self.state.t_env))
                })?;
            // On-policy learners (MAPPO / IPPO) train on this round's episodes, then drop
            // them; the others store them and sample replay.
            let on_policy = self.learner.is_on_policy() && !episodes.is_empty();
            let rollout = on_policy
                .then(|| EpisodeBatch::from_episodes(&episodes.iter().collect::<Vec<&Episode>>()));
            for episode in episodes {
                // An imagined prefix is not env interaction: t_env counts real steps only.
                self.state.t_env += episode.real_steps() as u64;
                self.state.episodes += 1;
                self.state.window.add_episode(&episode);
                if !on_policy {
                    self.buffer.insert(episode);
                }
            }
            // One update per round of `parallel_envs` episodes (pymarl2's protocol).
            let batch = match rollout {
                Some(b) => Some(b),
                None => self.buffer.sample(&mut self.state.sample_rng),
            };
            if let Some(batch) = batch {
                let stats = self.learner.train(&batch).map_err(|e| self.stopped(e))?;
                self.state.window.add_stats(&stats);
                if let Some(values) = self.learner.extra_stats() {
                    let w = &mut self.state.window;
                    w.learner.resize(values.len(), 0.0);
                    for (acc, v) in w.learner.iter_mut().zip(values) {
                        *acc += v;
                    }
                    w.learner_updates += 1;
                }
            }
            self.learner.maybe_update_targets(self.state.episodes)?;
            let every = self.recipe.run.checkpoint_interval;
            if every > 0 && self.state.t_env - self.state.last_checkpoint_t >= every {
                self.checkpoint()?;
            }
            let stopping = options
                .stop
                .as_ref()
                .is_some_and(|f| f.load(std::sync::atomic::Ordering::SeqCst));
            if stopping {
                if self.state.last_checkpoint_t != self.state.t_env {
                    self.checkpoint()?;
                }
                progress.finish();
                return Err(IieError::Interrupted {
                    dir: self.dir.clone(),
                    t_env: self.state.t_env,
                });
            }
            progress.tick(&self.snapshot());
        }
        self.test_and_log()?;
        progress.row(&self.snapshot());
        self.checkpoint()?;
        progress.finish();
        if self.learner.counters.updates == 0 {
            eprintln!(
                "warning: {}: no update ran: the buffer never held replay.batch_size = {} \
                 episodes ({} were played); raise run.t_max or lower batch_size",
                self.dir.display(),
                self.recipe.replay.batch_size,
                self.state.episodes
            );
        }
        if let (Some(timers), Some(_)) = (self.source.timers(), std::env::var_os("IIE_TIMERS")) {
            eprintln!("IIE timers: {timers}");
        }
        Ok(self.dir)
    }

    fn refuse_if_read_only(&self, what: &str) -> Result<()> {
        if self.read_only {
            return Err(IieError::Run(format!(
                "this run was opened read-only (Trainer::open_read_only); cannot {what} it: use \
                 Trainer::resume"
            )));
        }
        Ok(())
    }

    /// The error that stops a run whose numbers went non-finite: where, and what survives.
    fn stopped(&self, e: iie_models::ModelError) -> IieError {
        let kept = match checkpoint::latest(&self.dir) {
            Ok(Some(dir)) => format!("the last good checkpoint, {}, is kept", dir.display()),
            _ => "no checkpoint had been written yet".into(),
        };
        IieError::Run(format!(
            "{}: at t_env {} (episode {}): {e}; {kept}",
            self.dir.display(),
            self.state.t_env,
            self.state.episodes
        ))
    }

    /// Writes a checkpoint atomically and records it as the latest.
    pub fn checkpoint(&mut self) -> Result<()> {
        self.refuse_if_read_only("checkpoint")?;
        self.state.learner = self.learner.counters;
        self.state.policy_rng = self.learner.policy.rng.clone();
        self.state.last_checkpoint_t = self.state.t_env;
        self.state.window.elapsed_s += self.window_start.elapsed().as_secs_f64();
        self.window_start = Instant::now();
        let replay = self.recipe.replay.save_replay.then_some(&self.buffer);
        checkpoint::write(
            &self.dir,
            &self.resolved,
            &self.state,
            &self.learner,
            replay,
            self.source.as_mut(),
        )
    }
}

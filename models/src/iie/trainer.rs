//! Training the imagination model as Algorithm 2 does (after every s0 episode, `epochs` passes
//! over the segments just cut plus a sample from the store), on a second thread, with a
//! deterministic hand-over to the copy of the model that rollouts read.
//!
//! Why a thread: at the paper's 5 epochs a GPT step on 16 segments costs far more than the
//! s0 episode it follows (`iie bench iie`), and the learner's QMIX update leaves the second
//! core idle. Why it stays deterministic: job `j` is submitted after s0 episode `j`; the
//! rollout copy takes job `j`'s weights only when job `j + 1` is submitted (the main loop waits
//! there if the trainer is behind). Which weights a rollout sees therefore depends on the
//! episode count alone, never on thread timing, and the `foreground` mode (the same jobs run
//! inline at submission) gives bit-identical runs, which a test checks.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

use iie_framework::iie::Segment;
use rand::seq::SliceRandom;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use crate::error::{ModelError, Result};
use crate::iie::imagination::{ImaginationLosses, ImaginationModel};

/// One round of training after an s0 episode.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// The first `held_out` are the segments just cut: the model is evaluated on them before
    /// it trains on them (a held-out score). The rest were drawn from the store.
    pub segments: Vec<Segment>,
    pub held_out: usize,
    pub epochs: usize,
    pub batch_size: usize,
    /// Seeds the minibatch order and every step's dropout.
    pub seed: u64,
}

/// What a job did.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainReport {
    pub steps: u64,
    /// Segments seen, summed over epochs.
    pub segment_passes: u64,
    /// Sums over the job's steps (divide by `steps`).
    pub loss_sums: ImaginationLosses,
    /// On the held-out segments before training (`None`: there were none).
    pub held_out: Option<ImaginationLosses>,
}

/// Minibatches of `batch_size` segment indices, grouped by length so padding stays small:
/// indices sorted by segment length (stable), then cut into consecutive runs.
pub fn length_buckets(segments: &[Segment], batch_size: usize) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..segments.len()).collect();
    order.sort_by_key(|&i| segments[i].episode.len());
    order
        .chunks(batch_size.max(1))
        .map(<[usize]>::to_vec)
        .collect()
}

/// Runs `job` on `model`: held-out evaluation, then `epochs` passes over the length buckets in
/// a seeded random order.
pub fn run_job(model: &mut ImaginationModel, job: &TrainJob) -> TrainReport {
    let mut report = TrainReport::default();
    if job.segments.is_empty() {
        return report;
    }
    let held = job.held_out.min(job.segments.len());
    if held > 0 {
        let refs: Vec<&Segment> = job.segments[..held].iter().collect();
        report.held_out = Some(model.evaluate(&refs));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(job.seed);
    let mut buckets = length_buckets(&job.segments, job.batch_size);
    for _ in 0..job.epochs {
        buckets.shuffle(&mut rng);
        for bucket in &buckets {
            let refs: Vec<&Segment> = bucket.iter().map(|&i| &job.segments[i]).collect();
            let seed = rng.next_u64() as i64;
            let l = crate::seeding::with_torch_seed(seed, || model.train_step(&refs));
            let s = &mut report.loss_sums;
            s.total += l.total;
            s.state += l.state;
            s.reward += l.reward;
            s.action += l.action;
            s.obs += l.obs;
            s.avail += l.avail;
            report.steps += 1;
            report.segment_passes += refs.len() as u64;
        }
    }
    report
}

/// Deep copies of a model's weights, by name.
pub type Weights = Vec<(String, Tensor)>;

fn weights_of(model: &ImaginationModel) -> Weights {
    tch::no_grad(|| {
        model
            .var_store()
            .variables()
            .into_iter()
            .map(|(name, t)| (name, t.copy()))
            .collect()
    })
}

/// Copies `weights` into `model`'s variables of the same names.
pub fn apply_weights(model: &mut ImaginationModel, weights: &Weights) -> Result<()> {
    let mut vars = model.var_store().variables();
    tch::no_grad(|| {
        for (name, src) in weights {
            let dst = vars.get_mut(name).ok_or_else(|| {
                ModelError::Shape(format!("imagination weights: no variable named {name}"))
            })?;
            dst.copy_(src);
        }
        Ok(())
    })
}

/// A finished job waiting for its hand-over.
#[derive(Debug)]
pub struct Staged {
    pub report: TrainReport,
    pub weights: Weights,
}

enum Request {
    Train(Box<TrainJob>),
    Save(PathBuf, String),
    Load(PathBuf, String),
    Stop,
}

enum Reply {
    Trained(TrainReport, Weights),
    /// Save / load finished; load also returns the loaded weights.
    Done(Result<Option<Weights>>),
}

/// Where the training copy of the model lives.
enum Worker {
    /// Jobs run inline, at submission (same results as `Thread`).
    Foreground(Box<ImaginationModel>),
    Thread {
        tx: Sender<Request>,
        rx: Receiver<Reply>,
        handle: Option<JoinHandle<()>>,
    },
}

/// The training copy of the imagination model and the hand-over protocol (module docs).
pub struct GptTrainer {
    worker: Worker,
    /// A job submitted and not yet handed over: `Some` once its results are in.
    in_flight: bool,
    /// Results of the in-flight job, when already received (foreground, or after a save).
    staged: Option<Staged>,
}

impl std::fmt::Debug for GptTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GptTrainer")
            .field("background", &matches!(self.worker, Worker::Thread { .. }))
            .field("in_flight", &self.in_flight)
            .finish_non_exhaustive()
    }
}

fn serve(mut model: ImaginationModel, rx: Receiver<Request>, tx: Sender<Reply>) {
    crate::apply_torch_threads();
    while let Ok(request) = rx.recv() {
        let reply = match request {
            Request::Train(job) => {
                let report = run_job(&mut model, &job);
                Reply::Trained(report, weights_of(&model))
            }
            Request::Save(dir, name) => Reply::Done(model.save(&dir, &name).map(|()| None)),
            Request::Load(dir, name) => {
                Reply::Done(model.load(&dir, &name).map(|()| Some(weights_of(&model))))
            }
            Request::Stop => return,
        };
        if tx.send(reply).is_err() {
            return;
        }
    }
}

fn gone() -> ModelError {
    ModelError::Shape("the imagination trainer thread stopped (it panicked?)".into())
}

impl GptTrainer {
    /// Takes ownership of the training copy; `background` runs jobs on their own thread.
    pub fn new(model: ImaginationModel, background: bool) -> Result<Self> {
        let worker = if background {
            let (req_tx, req_rx) = channel();
            let (rep_tx, rep_rx) = channel();
            let handle = std::thread::Builder::new()
                .name("iie-gpt-trainer".into())
                .spawn(move || serve(model, req_rx, rep_tx))
                .map_err(|e| ModelError::Shape(format!("cannot start the trainer thread: {e}")))?;
            Worker::Thread {
                tx: req_tx,
                rx: rep_rx,
                handle: Some(handle),
            }
        } else {
            Worker::Foreground(Box::new(model))
        };
        Ok(Self {
            worker,
            in_flight: false,
            staged: None,
        })
    }

    /// Waits for the in-flight job's results (if any) and keeps them staged.
    fn receive(&mut self) -> Result<()> {
        if !self.in_flight || self.staged.is_some() {
            return Ok(());
        }
        if let Worker::Thread { rx, .. } = &self.worker {
            match rx.recv().map_err(|_| gone())? {
                Reply::Trained(report, weights) => {
                    self.staged = Some(Staged { report, weights });
                }
                Reply::Done(_) => {
                    return Err(ModelError::Shape(
                        "imagination trainer: a save/load reply came for a training job".into(),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Hands over the previous job (returned, for `rollout_model` to take its weights), then
    /// starts `job`.
    pub fn submit(&mut self, job: TrainJob) -> Result<Option<Staged>> {
        let previous = self.take_staged()?;
        match &mut self.worker {
            Worker::Foreground(model) => {
                let report = run_job(model, &job);
                self.staged = Some(Staged {
                    report,
                    weights: weights_of(model),
                });
            }
            Worker::Thread { tx, .. } => {
                tx.send(Request::Train(Box::new(job))).map_err(|_| gone())?;
            }
        }
        self.in_flight = true;
        Ok(previous)
    }

    /// The in-flight job's results, waiting for them; `None` if nothing is in flight.
    fn take_staged(&mut self) -> Result<Option<Staged>> {
        self.receive()?;
        self.in_flight = false;
        Ok(self.staged.take())
    }

    /// Whether a finished or running job awaits its hand-over (checkpointed).
    pub fn pending(&self) -> bool {
        self.in_flight
    }

    /// Round-trips a save or load through the worker.
    fn request(&mut self, save: bool, dir: &Path, name: &str) -> Result<Option<Weights>> {
        // the model must not be mid-job: wait for it, keeping its results staged
        self.receive()?;
        match &mut self.worker {
            Worker::Foreground(model) => {
                if save {
                    model.save(dir, name).map(|()| None)
                } else {
                    model.load(dir, name)?;
                    Ok(Some(weights_of(model)))
                }
            }
            Worker::Thread { tx, rx, .. } => {
                let (dir, name) = (dir.to_path_buf(), name.to_string());
                let r = if save {
                    Request::Save(dir, name)
                } else {
                    Request::Load(dir, name)
                };
                tx.send(r).map_err(|_| gone())?;
                match rx.recv().map_err(|_| gone())? {
                    Reply::Done(r) => r,
                    Reply::Trained(..) => Err(ModelError::Shape(
                        "imagination trainer: a training reply came for a save/load".into(),
                    )),
                }
            }
        }
    }

    /// Writes the training copy (weights and AdamW state) as `<name>.ot` / `<name>_opt.ot`,
    /// after the in-flight job, whose report is returned for the checkpoint.
    pub fn save(&mut self, dir: &Path, name: &str) -> Result<Option<TrainReport>> {
        self.request(true, dir, name)?;
        Ok(self.staged.as_ref().map(|s| s.report))
    }

    /// Restores what [`save`](Self::save) wrote. `pending`: the checkpoint had a job awaiting
    /// hand-over, whose results were `report` and whose weights are the saved ones.
    pub fn load(&mut self, dir: &Path, name: &str, pending: Option<TrainReport>) -> Result<()> {
        self.receive()?;
        self.staged = None;
        self.in_flight = false;
        let weights = self.request(false, dir, name)?.ok_or_else(|| {
            ModelError::Shape("imagination trainer: load returned no weights".into())
        })?;
        if let Some(report) = pending {
            self.staged = Some(Staged { report, weights });
            self.in_flight = true;
        }
        Ok(())
    }
}

impl Drop for GptTrainer {
    fn drop(&mut self) {
        if let Worker::Thread { tx, handle, .. } = &mut self.worker {
            let _ = tx.send(Request::Stop);
            if let Some(h) = handle.take() {
                let _ = h.join();
            }
        }
    }
}

#[cfg(test)]
#[path = "trainer_tests.rs"]
mod tests;

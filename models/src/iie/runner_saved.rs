//! What a checkpoint holds of an IIE run besides the networks' `.ot` files, and reading it
//! back (every decoded part is checked against the env before use).

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use iie_framework::episode::{Episode, EpisodeShape};
use iie_framework::iie::{DemoStore, IieDiagnostics, InfluenceScale};

use super::init_stats::InitStats;
use super::runner::{Counters, IieRunner, LossWindow};
use crate::error::{ModelError, Result};
use crate::iie::{ImagineStats, TrainReport};

/// What a checkpoint holds of an IIE run besides the networks' `.ot` files.
#[derive(Debug, Serialize, Deserialize)]
struct SavedIie {
    store: DemoStore,
    scale: InfluenceScale,
    diagnostics: IieDiagnostics,
    init_stats: InitStats,
    rng: ChaCha8Rng,
    counters: Counters,
    pending: Vec<Episode>,
    losses: LossWindow,
    /// A GPT job finished but not yet handed over to the rollout copy.
    awaiting_hand_over: Option<TrainReport>,
    stats: ImagineStats,
}

const MODEL_FILE: &str = "iie_imagination";
const STATE_FILE: &str = "iie_state.bin";

impl IieRunner {
    /// Writes the prompt generator, both copies of the imagination model (the trainer's with
    /// its optimiser state), the demonstration store, rng, counters and the open logging
    /// window into `dir` (a checkpoint's temporary directory, renamed into place by the
    /// caller). Waits for a running GPT job; its hand-over still happens where it would have.
    pub fn save(&mut self, dir: &Path) -> Result<()> {
        let awaiting = self.imaginer.save(dir, MODEL_FILE)?;
        let saved = SavedIie {
            store: self.imaginer.store.clone(),
            scale: self.imaginer.scale,
            diagnostics: self.explorer.diagnostics,
            init_stats: self.init_stats.clone(),
            rng: self.rng.clone(),
            counters: self.counters,
            pending: self.pending.clone(),
            losses: self.losses,
            awaiting_hand_over: if self.imaginer.trainer.pending() {
                awaiting
            } else {
                None
            },
            stats: self.imaginer.stats,
        };
        let path = dir.join(STATE_FILE);
        let file = std::fs::File::create(&path).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        bincode::serialize_into(std::io::BufWriter::new(file), &saved).map_err(|e| {
            ModelError::Checkpoint {
                path: path.display().to_string(),
                reason: e.to_string(),
            }
        })
    }

    /// Restores what [`save`](Self::save) wrote, for an env of `shape`.
    pub fn load(&mut self, dir: &Path, shape: &EpisodeShape) -> Result<()> {
        let path = dir.join(STATE_FILE);
        let failed = |reason: String| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason,
        };
        if !path.exists() {
            return Err(failed(
                "missing; this checkpoint was written without the IIE state (by an older \
                 version?), so the run cannot resume as IIE"
                    .into(),
            ));
        }
        let file = std::fs::File::open(&path).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let saved: SavedIie = bincode::deserialize_from(std::io::BufReader::new(file))
            .map_err(|e| failed(format!("{e} (written by another version?)")))?;
        if !self.init_stats.same_names(&saved.init_stats) {
            return Err(failed(
                "its state-summary columns differ from this env's; resume with the env the \
                 run was trained on"
                    .into(),
            ));
        }
        let capacity = self.imaginer.store.capacity();
        if saved.store.capacity() != capacity {
            return Err(failed(format!(
                "its demonstration store holds {} segments but iie.store_capacity is {capacity}; \
                 resume with the recipe the run was trained with",
                saved.store.capacity()
            )));
        }
        let mut pending = saved.pending.iter().enumerate();
        saved
            .store
            .check(shape)
            .map_err(|m| format!("demonstration store: {m}"))
            .and_then(|()| {
                pending.try_for_each(|(i, e)| {
                    e.check(shape)
                        .map_err(|m| format!("pending episode {i}: {m}"))
                })
            })
            .map_err(|m| {
                failed(format!(
                    "corrupt or from another env ({m}); resume from an earlier checkpoint"
                ))
            })?;
        self.imaginer
            .load(dir, MODEL_FILE, saved.awaiting_hand_over)?;
        self.imaginer.store = saved.store;
        self.imaginer.scale = saved.scale;
        self.imaginer.stats = saved.stats;
        self.explorer.diagnostics = saved.diagnostics;
        self.init_stats = saved.init_stats;
        self.rng = saved.rng;
        self.counters = saved.counters;
        self.pending = saved.pending;
        self.losses = saved.losses;
        Ok(())
    }
}

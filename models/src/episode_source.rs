//! Where a run's training episodes come from: plain exploration from s0, or a method that
//! starts some episodes elsewhere (IIE and its returning-method controls). The trainer holds
//! one `EpisodeSource` and knows nothing of what is behind it; the source owns its networks,
//! its checkpoint files and its metric columns.

use std::path::Path;

use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::episode::{Episode, EpisodeShape};
use iie_framework::lockstep::rollout_lockstep;
use iie_framework::runner::rollout;

use crate::error::Result;
use crate::learner::Learner;

pub trait EpisodeSource {
    /// Plays one training episode with the learner's exploring policy (`seed` resets the env).
    /// Imagined steps, if any, are marked in `Episode::imagined`.
    fn play(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        learner: &mut Learner,
        t_env: u64,
        seed: u64,
    ) -> Result<Episode>;

    /// Plays one episode in each of `envs`, env `e` reset with `seeds[e]`, all starting at
    /// `t_env`. The default plays them one after another with [`play`](Self::play); sources
    /// that can batch action selection play them in lockstep.
    fn play_many(
        &mut self,
        envs: &mut [Box<dyn ResettableMultiAgentEnv>],
        learner: &mut Learner,
        t_env: u64,
        seeds: &[u64],
    ) -> Result<Vec<Episode>> {
        envs.iter_mut()
            .zip(seeds)
            .map(|(env, &seed)| self.play(env.as_mut(), learner, t_env, seed))
            .collect()
    }

    /// Metric columns this source adds to every row, fixed for the run.
    fn columns(&self) -> &[String] {
        &[]
    }

    /// The logging interval's values in [`columns`](Self::columns) order (NaN: nothing
    /// measured); a new interval starts.
    fn take_row(&mut self, t_env: u64) -> Vec<f64> {
        let _ = t_env;
        Vec::new()
    }

    /// Writes what resuming needs into a checkpoint's (temporary) directory.
    fn save(&mut self, dir: &Path) -> Result<()> {
        let _ = dir;
        Ok(())
    }

    /// Restores what [`save`](Self::save) wrote, for an env of `shape`.
    fn load(&mut self, dir: &Path, shape: &EpisodeShape) -> Result<()> {
        let _ = (dir, shape);
        Ok(())
    }

    /// Where its time went, one line (printed with `IIE_TIMERS=1`); `None`: nothing to say.
    fn timers(&self) -> Option<String> {
        None
    }
}

/// Every episode from the env's own reset (plain QMIX / VDN).
#[derive(Debug, Default, Clone, Copy)]
pub struct FromReset;

impl EpisodeSource for FromReset {
    fn play(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        learner: &mut Learner,
        _t_env: u64,
        seed: u64,
    ) -> Result<Episode> {
        Ok(rollout(env, &mut learner.policy, seed, true)?)
    }

    /// One batched action selection per step for all envs (the same episodes as
    /// [`play`](EpisodeSource::play) when there is one env).
    fn play_many(
        &mut self,
        envs: &mut [Box<dyn ResettableMultiAgentEnv>],
        learner: &mut Learner,
        _t_env: u64,
        seeds: &[u64],
    ) -> Result<Vec<Episode>> {
        Ok(rollout_lockstep(envs, &mut learner.policy, seeds, true)?)
    }
}

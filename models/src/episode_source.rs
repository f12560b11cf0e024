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

/// An episode that started where a returning method put it (`iie returned`): `start` is the
/// step whose state the method returned to; the steps after it are real and explored.
#[derive(Debug, Clone)]
pub struct Returned {
    pub episode: Episode,
    pub start: usize,
}

impl Returned {
    /// The state the method returned to (the env's, after `reset_to` or the walk).
    pub fn state(&self) -> &[f32] {
        self.episode.state_at(self.start.min(self.episode.len()))
    }

    /// The team reward summed over the explored part (from `start` on).
    pub fn explored_return(&self) -> f64 {
        self.episode
            .rewards
            .iter()
            .skip(self.start)
            .map(|&r| f64::from(r))
            .sum()
    }
}

/// Why an episode meant to start at a returned state started at s0 instead.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fallback {
    /// In a word (e.g. `decode_failed`, `terminal`; see
    /// [`FallbackReason::kind`](iie_framework::iie::FallbackReason::kind)).
    pub kind: &'static str,
    /// The particulars, as the explorer gave them.
    pub detail: String,
}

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

    /// The returning method's name (`[iie] returning`), or `None` when every episode starts
    /// from the env's own reset.
    fn returning_method(&self) -> Option<&'static str> {
        None
    }

    /// Plays one episode started by the returning method, for analysis: nothing trains and
    /// nothing joins a store. Inner `Err`: why it started at s0 instead.
    fn play_returned(
        &mut self,
        env: &mut dyn ResettableMultiAgentEnv,
        learner: &mut Learner,
        seed: u64,
    ) -> Result<std::result::Result<Returned, Fallback>> {
        let _ = (env, learner, seed);
        Ok(Err(Fallback {
            kind: "no_returning_method",
            detail: "every episode starts at the env's reset".into(),
        }))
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

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::episode::EpisodeShape;

    #[test]
    fn a_returned_episode_gives_its_start_state_and_the_return_explored_after_it() {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 2,
            max_len: 5,
        };
        let mut episode = Episode::new(shape, &[0.0], &[10.0], &[true, true]);
        for (t, reward) in [1.0f32, 2.0, 4.0].into_iter().enumerate() {
            let s = 11.0 + t as f32;
            episode.push(&[0], reward, false, t < 2, &[0.0], &[s], &[true, true]);
        }
        let returned = Returned { episode, start: 2 };
        assert_eq!(returned.state(), &[12.0]);
        assert_eq!(returned.explored_return(), 4.0);
        let walked_past_the_end = Returned {
            start: 9,
            ..returned
        };
        assert_eq!(walked_past_the_end.state(), &[13.0]);
        assert_eq!(walked_past_the_end.explored_return(), 0.0);
    }
}

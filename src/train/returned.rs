//! Episodes started by a run's returning method, from where the run stands (`iie returned`).

use std::collections::BTreeMap;

use iie_models::episode_source::Returned;

use super::{mix_seed, Trainer};
use crate::error::{IieError, Result};

/// Seeds of the analysis episodes: a stream no training or test episode uses.
const RETURNED_STREAM: u64 = 0x4E7B_0000_0000;

/// Fallbacks of one kind: how many, and the first one's particulars.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FallbackCount {
    pub count: usize,
    pub first: String,
}

/// What [`Trainer::play_returned`] played.
#[derive(Debug, Clone)]
pub struct ReturnedSample {
    /// `[iie] returning`.
    pub method: &'static str,
    /// The run's env steps at the checkpoint played from.
    pub t_env: u64,
    pub episodes: Vec<Returned>,
    /// Episodes the method fell back to s0 in (not in `episodes`), by kind.
    pub fallbacks: BTreeMap<&'static str, FallbackCount>,
}

impl Trainer {
    /// Plays episodes with the exploring policy until `n` of them started where the run's
    /// returning method put them, trying at most `4 n` times (a method may fall back to s0).
    /// Nothing trains and nothing is stored. `seed` picks the env resets; the method's and the
    /// policy's random streams go on from the checkpoint's.
    pub fn play_returned(&mut self, n: usize, seed: u64) -> Result<ReturnedSample> {
        let method = self.source.returning_method().ok_or_else(|| {
            IieError::Run(
                "the recipe has no [iie] table, so every episode starts at the env's reset and \
                 there is nothing to return to; use an IIE run"
                    .into(),
            )
        })?;
        self.learner.policy.t_env = self.state.t_env;
        let mut episodes = Vec::with_capacity(n.min(1 << 16));
        let mut fallbacks: BTreeMap<&'static str, FallbackCount> = BTreeMap::new();
        for k in 0..(n as u64).saturating_mul(4) {
            if episodes.len() == n {
                break;
            }
            let episode_seed = mix_seed(seed, RETURNED_STREAM.wrapping_add(k));
            let played = self.source.play_returned(
                self.envs[0].as_mut(),
                &mut self.learner,
                episode_seed,
            )?;
            match played {
                Ok(r) => episodes.push(r),
                Err(why) => {
                    fallbacks
                        .entry(why.kind)
                        .or_insert(FallbackCount {
                            count: 0,
                            first: why.detail,
                        })
                        .count += 1
                }
            }
        }
        Ok(ReturnedSample {
            method,
            t_env: self.state.t_env,
            episodes,
            fallbacks,
        })
    }
}

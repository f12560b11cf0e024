//! The learner's TD side: double-Q bootstrap values from the target networks, one-step or
//! TD(lambda) targets, and which transitions the loss counts.

use tch::Tensor;

use iie_framework::episode::EpisodeBatch;

use super::Learner;
use crate::config::{TargetKind, Truncation};
use crate::live_rows::LiveRows;
use crate::targets;
use crate::tensors::to_vec;

impl Learner {
    /// TD targets `[B, T-1]` (no grad) and the loss mask `[B, T-1]`.
    /// `inputs` are the batch's agent inputs (`RnnAgent::batch_inputs`).
    pub(super) fn targets(
        &self,
        batch: &EpisodeBatch,
        target_qs: &Tensor,
        states: &Tensor,
        online_qs: &Tensor,
        live: &LiveRows,
    ) -> (Tensor, Tensor) {
        let target_tot = tch::no_grad(|| {
            let unavailable = self.unavailable(batch);
            // Double Q: the online agents pick u', the target networks value it.
            let chooser = if self.config.algorithm.double_q {
                online_qs
            } else {
                target_qs
            };
            let best = self.greedy_actions(chooser, &unavailable);
            let slots = live.slot_index(batch.max_t as i64, self.device());
            Self::mixed(
                &self.target_mixer,
                target_qs,
                &best,
                &unavailable,
                states,
                slots.as_ref(),
            )
        });
        (self.td_targets(batch, &target_tot), self.loss_mask(batch))
    }

    /// `[B, T, N, A]`, true where an action is unavailable.
    pub(super) fn unavailable(&self, batch: &EpisodeBatch) -> Tensor {
        let (b, t) = (batch.batch_size as i64, batch.max_t as i64);
        let (n, a) = (self.shape.n_agents as i64, self.shape.n_actions as i64);
        self.tensor(&batch.avail, &[b, t, n, a]).eq(0.0)
    }

    /// The greedy available actions of per-agent Qs `[B, T, N, A]`, as indices `[B, T, N, 1]`.
    pub(super) fn greedy_actions(&self, qs: &Tensor, unavailable: &Tensor) -> Tensor {
        qs.detach().masked_fill(unavailable, -1e9).argmax(3, true)
    }

    /// TD targets `[B, T-1]` from a bootstrap Q_tot `[B, T]` at every slot (no grad).
    pub(super) fn td_targets(&self, batch: &EpisodeBatch, target_tot: &Tensor) -> Tensor {
        let (b, t) = (batch.batch_size, batch.max_t);
        let q: Vec<f32> = to_vec(target_tot);
        let gamma = self.config.algorithm.gamma as f32;
        let cut;
        let terminated = match self.config.algorithm.truncation {
            Truncation::Bootstrap => &batch.terminated,
            Truncation::Terminal => {
                cut = targets::truncation_as_terminal(&batch.terminated, &batch.filled, b, t);
                &cut
            }
        };
        let y = match self.config.algorithm.targets {
            TargetKind::OneStep => targets::one_step(&batch.rewards, terminated, &q, b, t, gamma),
            TargetKind::TdLambda => targets::td_lambda(
                &batch.rewards,
                terminated,
                &batch.filled,
                &q,
                b,
                t,
                gamma,
                self.config.algorithm.td_lambda as f32,
            ),
        };
        self.tensor(&y, &[b as i64, t as i64 - 1])
    }

    /// Which transitions the loss counts, `[B, T-1]`: filled ones, less imagined ones where
    /// `mask_imagined`.
    pub(super) fn loss_mask(&self, batch: &EpisodeBatch) -> Tensor {
        let (b, t) = (batch.batch_size, batch.max_t);
        let mask: Vec<f32> = (0..b)
            .flat_map(|i| {
                let row = i * t..i * t + t - 1;
                batch.filled[row.clone()]
                    .iter()
                    .zip(&batch.imagined[row])
                    .map(|(&f, &im)| {
                        if self.mask_imagined {
                            f * (1.0 - im)
                        } else {
                            f
                        }
                    })
            })
            .collect();
        self.tensor(&mask, &[b as i64, t as i64 - 1])
    }
}

//! Weighted QMIX (Rashid et al. 2020): CW-QMIX and OW-QMIX, after the reference learner
//! (`max_q_learner.py` in oxwhirl/wqmix).
//!
//! Beside QMIX's agents and mixer the learner keeps an unrestricted central Q-hat*: a central
//! RNN agent on the agents' own inputs gives per-agent utilities, and a feed-forward network of
//! the state and those utilities mixes them ([`CentralMixer`], not monotonic). Both Q_tot and
//! Q-hat* regress on the same targets `y = r + gamma * Q-hat*_target(s', u')`, with `u'` the
//! joint greedy action of the online QMIX agents (the reference's double-Q choice):
//! Q-hat* by the plain squared TD error, QMIX's Q_tot by the weighted one, w = 1 or alpha:
//! - OW: 1 where Q_tot < y (QMIX underestimates this target), else alpha;
//! - CW: 1 where y > Q-hat*_target(s, u*) (the target beats the value of the current greedy
//!   joint action u*) or the taken joint action is u*, else alpha.
//!
//! One optimizer steps every parameter on the sum of the two losses. The central networks live
//! in the learner's var stores, so checkpoints, loads and target copies include them.

use serde::{Deserialize, Serialize};
use tch::{nn, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

use super::Learner;
use crate::agent::{GruTape, RnnAgent};
use crate::config::{AlgorithmKind, LearnerConfig};
use crate::live_rows::LiveRows;
use crate::mixer::CentralMixer;

/// Which transitions keep weight 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Variant {
    /// CW-QMIX.
    Centrally,
    /// OW-QMIX.
    Optimistically,
}

/// The columns `cw_qmix` / `ow_qmix` runs add (means over the logging interval's updates).
pub const WEIGHTED_COLUMNS: [&str; 3] =
    ["wqmix_qmix_loss", "wqmix_central_loss", "wqmix_weight_mean"];

/// What a weighted update measured beyond [`TrainStats`](super::TrainStats) (whose `loss` is
/// the sum of the two losses here, as the reference logs it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct WeightedStats {
    /// QMIX's weighted TD loss.
    pub qmix_loss: f64,
    /// The central Q-hat*'s unweighted TD loss.
    pub central_loss: f64,
    /// Mean weight over the transitions the loss counts.
    pub weight_mean: f64,
}

/// The central Q-hat*: online and target central agent and mixer.
#[derive(Debug)]
pub(super) struct Central {
    variant: Variant,
    alpha: f64,
    fused: bool,
    agent: RnnAgent,
    mixer: CentralMixer,
    target_agent: RnnAgent,
    target_mixer: CentralMixer,
}

/// One batch's weighted-loss inputs, each `[B, T-1]`.
#[derive(Debug)]
pub(super) struct Terms {
    /// The targets (no grad).
    pub y: Tensor,
    /// The target Q-hat* at each slot's greedy joint action (no grad): CW's comparison.
    pub q_star_greedy: Tensor,
    /// 1 where every agent took its greedy action, else 0.
    pub greedy_taken: Tensor,
    /// The online Q-hat* of the taken joint action (with grad).
    pub central_tot: Tensor,
}

impl Central {
    /// The central networks of a weighted `config`, under `central_agent/` and
    /// `central_mixer/` of both stores; `None` for QMIX and VDN.
    pub(super) fn new(
        vs: &nn::VarStore,
        target_vs: &nn::VarStore,
        config: &LearnerConfig,
        shape: EpisodeShape,
    ) -> Option<Self> {
        let variant = match config.algorithm.kind {
            AlgorithmKind::CwQmix => Variant::Centrally,
            AlgorithmKind::OwQmix => Variant::Optimistically,
            AlgorithmKind::Qmix
            | AlgorithmKind::Vdn
            | AlgorithmKind::Qplex
            | AlgorithmKind::Mappo
            | AlgorithmKind::Ippo => return None,
        };
        let m = &config.model;
        let build = |vs: &nn::VarStore| {
            let agent = RnnAgent::new(vs.root() / "central_agent", shape, m.central_rnn_hidden);
            let mixer = CentralMixer::new(
                vs.root() / "central_mixer",
                shape.n_agents as i64,
                shape.state_dim as i64,
                m.central_mixing_embed,
            );
            (agent, mixer)
        };
        let (agent, mixer) = build(vs);
        let (target_agent, target_mixer) = build(target_vs);
        Some(Self {
            variant,
            alpha: config.algorithm.wqmix_alpha,
            fused: m.fused_gru,
            agent,
            mixer,
            target_agent,
            target_mixer,
        })
    }

    /// The targets and what the weights and central loss need. `inputs`, `states`, `qs` (the
    /// online QMIX agents' Qs) and `actions` (`[B, T, N, 1]`) are the learner's for `batch`;
    /// the central agent takes the same inputs as the QMIX agents (the reference's
    /// `central_rnn`). The tape, if any, must run after the loss's backward.
    pub(super) fn terms<'a>(
        &'a self,
        learner: &Learner,
        batch: &EpisodeBatch,
        inputs: &Tensor,
        states: &Tensor,
        qs: &Tensor,
        actions: &Tensor,
        live: &LiveRows,
    ) -> (Terms, Option<GruTape<'a>>) {
        let t = batch.max_t as i64;
        let (q_star, greedy) = tch::no_grad(|| {
            let greedy = learner.greedy_actions(qs, &learner.unavailable(batch));
            let target_qs = if self.fused {
                self.target_agent.forward_live(inputs, live)
            } else {
                self.target_agent.forward_seq(inputs, false)
            };
            let utilities = target_qs.gather(3, &greedy, false).squeeze_dim(3);
            (self.target_mixer.forward(&utilities, states), greedy)
        });
        let y = learner.td_targets(batch, &q_star);
        let taken = actions.narrow(1, 0, t - 1);
        let greedy_taken = taken
            .eq_tensor(&greedy.narrow(1, 0, t - 1))
            .to_kind(Kind::Float)
            .amin([2, 3], false);
        let (central_qs, tape) = if self.fused {
            let (q, tape) = self.agent.forward_train_live(inputs, live);
            (q, Some(tape))
        } else {
            (self.agent.forward_seq(inputs, false), None)
        };
        let chosen = central_qs
            .narrow(1, 0, t - 1)
            .gather(3, &taken, false)
            .squeeze_dim(3);
        let central_tot = self.mixer.forward(&chosen, &states.narrow(1, 0, t - 1));
        let terms = Terms {
            y,
            q_star_greedy: q_star.narrow(1, 0, t - 1),
            greedy_taken,
            central_tot,
        };
        (terms, tape)
    }

    /// QMIX's weighted loss plus Q-hat*'s plain one, both over `count` counted transitions,
    /// from QMIX's Q_tot `[B, T-1]` of the taken actions and the loss `mask` `[B, T-1]`.
    pub(super) fn loss(
        &self,
        q_tot: &Tensor,
        terms: &Terms,
        mask: &Tensor,
        count: &Tensor,
    ) -> (Tensor, WeightedStats) {
        let w = weights(
            self.variant,
            self.alpha,
            q_tot,
            &terms.y,
            &terms.greedy_taken,
            &terms.q_star_greedy,
        );
        let (qmix, central) = losses(q_tot, &terms.central_tot, &terms.y, &w, mask, count);
        let stats = WeightedStats {
            qmix_loss: qmix.double_value(&[]),
            central_loss: central.double_value(&[]),
            weight_mean: ((&w * mask).sum(Kind::Float) / count).double_value(&[]),
        };
        (qmix + central, stats)
    }
}

/// QMIX's weights `[B, T-1]` (no grad): 1 where the variant's condition holds, else `alpha`.
/// All arguments are `[B, T-1]`; `greedy_taken` is 1 where the taken joint action is greedy.
pub(super) fn weights(
    variant: Variant,
    alpha: f64,
    q_tot: &Tensor,
    y: &Tensor,
    greedy_taken: &Tensor,
    q_star_greedy: &Tensor,
) -> Tensor {
    tch::no_grad(|| {
        let full = match variant {
            Variant::Optimistically => q_tot.lt_tensor(y),
            Variant::Centrally => y.gt_tensor(q_star_greedy).logical_or(&greedy_taken.gt(0.5)),
        };
        Tensor::where_scalar(&full, 1.0, alpha).to_kind(Kind::Float)
    })
}

/// `(sum(w * ((q_tot - y) * mask)^2), sum(((central_tot - y) * mask)^2))`, each over `count`.
pub(super) fn losses(
    q_tot: &Tensor,
    central_tot: &Tensor,
    y: &Tensor,
    w: &Tensor,
    mask: &Tensor,
    count: &Tensor,
) -> (Tensor, Tensor) {
    let td = (q_tot - y) * mask;
    let central_td = (central_tot - y) * mask;
    (
        (w * td.square()).sum(Kind::Float) / count,
        central_td.square().sum(Kind::Float) / count,
    )
}

#[cfg(test)]
#[path = "weighted_tests.rs"]
mod tests;

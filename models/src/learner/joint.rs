//! Q_tot of a joint action from the agents' Qs of every action, for every mixer: QMIX and VDN
//! read only the chosen Qs, QPLEX also each agent's value V_i = max over available actions of
//! Q_i and the joint action itself (its lambda weights depend on it).
//!
//! QPLEX's learner is otherwise QMIX's, as pymarl2's `dmaq_qatten_learner`: the online Q_tot
//! of the taken actions uses the online agents' V_i (detached), the target Q_tot of the online
//! agents' greedy actions u' (double Q) uses the target agents' Qs of u' and their own V_i,
//! through the target mixer at u'; its loss is half the mean squared TD error, as there.

use tch::Tensor;

use super::Learner;
use crate::mixer::Mixer;

impl Learner {
    /// Q_tot `[B, T]` through `mixer` of the joint actions `actions` (int64 `[B, T, N, 1]`)
    /// with per-agent Qs `qs` `[B, T, N, A]`; `unavailable` `[B, T, N, A]` is true where an
    /// action is unavailable (left out of V_i). With `live` (positions of the live slots in
    /// the flat `[B * T]` layout, `LiveRows::slot_index`), only those slots are mixed and the
    /// others come out as 0: every mixer here mixes each slot on its own.
    pub(super) fn mixed(
        mixer: &Mixer,
        qs: &Tensor,
        actions: &Tensor,
        unavailable: &Tensor,
        states: &Tensor,
        live: Option<&Tensor>,
    ) -> Tensor {
        let Some(index) = live else {
            return Self::mixed_all(mixer, qs, actions, unavailable, states);
        };
        let (b, t) = (qs.size()[0], qs.size()[1]);
        let pick = |x: &Tensor| {
            let mut size = x.size();
            let rest = size.split_off(2);
            x.reshape([&[b * t][..], &rest[..]].concat())
                .index_select(0, index)
                .unsqueeze(0)
        };
        let packed = Self::mixed_all(
            mixer,
            &pick(qs),
            &pick(actions),
            &pick(unavailable),
            &pick(states),
        );
        Tensor::zeros([b * t], (packed.kind(), packed.device()))
            .index_copy(0, index, &packed.view([-1]))
            .view([b, t])
    }

    fn mixed_all(
        mixer: &Mixer,
        qs: &Tensor,
        actions: &Tensor,
        unavailable: &Tensor,
        states: &Tensor,
    ) -> Tensor {
        let chosen = qs.gather(3, actions, false).squeeze_dim(3);
        if !mixer.needs_joint_action() {
            return mixer.forward(&chosen, states);
        }
        let values = qs.detach().masked_fill(unavailable, -1e9).amax(3, false);
        mixer.forward_joint(&chosen, &values, &actions.squeeze_dim(3), states)
    }

    /// The TD loss's scale: the reference QPLEX learner's 0.5, 1 for the others (pymarl's
    /// QMIX learner has none).
    pub(super) fn loss_scale(&self) -> f64 {
        match self.config.algorithm.kind {
            crate::config::AlgorithmKind::Qplex => 0.5,
            _ => 1.0,
        }
    }
}

#[cfg(test)]
#[path = "qplex_tests.rs"]
mod tests;

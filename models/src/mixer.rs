//! Mixers turn per-agent chosen-action Qs into Q_tot: QMIX (monotonic, state-conditioned
//! hypernetworks), VDN (a sum), weighted QMIX's unrestricted central mixer, and QPLEX's duplex
//! dueling mixer (`qplex`), which also takes the agents' values and the joint action.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use iie_framework::episode::EpisodeShape;

use crate::config::{AlgorithmKind, ModelConfig};

pub(crate) mod qplex;
pub use qplex::QplexMixer;

/// QMIX with two-layer hypernetworks for the weights, as in pymarl's `hypernet_layers = 2`.
#[derive(Debug)]
pub struct QmixMixer {
    hyper_w1: nn::Sequential,
    hyper_w_final: nn::Sequential,
    hyper_b1: nn::Linear,
    v: nn::Sequential,
    n_agents: i64,
    state_dim: i64,
    embed: i64,
}

impl QmixMixer {
    pub fn new(
        path: nn::Path,
        n_agents: i64,
        state_dim: i64,
        embed: i64,
        hyper_embed: i64,
    ) -> Self {
        let lin = |p: nn::Path, i, o| crate::init::linear(p, i, o);
        Self {
            hyper_w1: nn::seq()
                .add(lin(&path / "hyper_w1" / "0", state_dim, hyper_embed))
                .add_fn(|x| x.relu())
                .add(lin(&path / "hyper_w1" / "2", hyper_embed, embed * n_agents)),
            hyper_w_final: nn::seq()
                .add(lin(&path / "hyper_w_final" / "0", state_dim, hyper_embed))
                .add_fn(|x| x.relu())
                .add(lin(&path / "hyper_w_final" / "2", hyper_embed, embed)),
            hyper_b1: lin(&path / "hyper_b1", state_dim, embed),
            v: nn::seq()
                .add(lin(&path / "v" / "0", state_dim, embed))
                .add_fn(|x| x.relu())
                .add(lin(&path / "v" / "2", embed, 1)),
            n_agents,
            state_dim,
            embed,
        }
    }

    /// `qs` `[B, T, N]`, `states` `[B, T, S]` -> `[B, T]`.
    pub fn forward(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        let size = qs.size();
        let (b, t) = (size[0], size[1]);
        let s = states.reshape([-1, self.state_dim]);
        let q = qs.reshape([-1, self.n_agents, 1]);
        // Broadcast multiply-and-sum, not bmm: bmm loops over B*T tiny matrices, 2x slower.
        let w1 = self
            .hyper_w1
            .forward(&s)
            .abs()
            .view([-1, self.n_agents, self.embed]);
        let b1 = self.hyper_b1.forward(&s);
        let hidden = ((q * w1).sum_dim_intlist(1, false, Kind::Float) + b1).elu();
        let w_final = self.hyper_w_final.forward(&s).abs();
        let v = self.v.forward(&s);
        ((hidden * w_final).sum_dim_intlist(1, true, Kind::Float) + v).view([b, t])
    }
}

#[derive(Debug)]
pub enum Mixer {
    Qmix(QmixMixer),
    Vdn,
    Qplex(QplexMixer),
}

impl Mixer {
    /// The mixer of `kind` for `shape`, sized by `model`.
    pub fn new(
        kind: AlgorithmKind,
        path: nn::Path,
        shape: &EpisodeShape,
        model: &ModelConfig,
    ) -> Self {
        let (n, s) = (shape.n_agents as i64, shape.state_dim as i64);
        match kind {
            // Weighted QMIX's Q_tot is a plain QMIX mixer; its central mixer is separate.
            AlgorithmKind::Qmix | AlgorithmKind::CwQmix | AlgorithmKind::OwQmix => Self::Qmix(
                QmixMixer::new(path, n, s, model.mixing_embed, model.hypernet_embed),
            ),
            AlgorithmKind::Qplex => {
                Self::Qplex(QplexMixer::new(path, n, shape.n_actions as i64, s, model))
            }
            // PPO has no mixer: the VDN sum has no parameters and nothing trains through it.
            AlgorithmKind::Vdn | AlgorithmKind::Mappo | AlgorithmKind::Ippo => Self::Vdn,
        }
    }

    /// Whether Q_tot depends on more than the chosen Qs (QPLEX: the values and joint action),
    /// so callers build those only where they count.
    pub fn needs_joint_action(&self) -> bool {
        matches!(self, Self::Qplex(_))
    }

    /// Q_tot `[B, T]` from chosen-action Qs `[B, T, N]` and states `[B, T, S]`. QPLEX takes
    /// `qs` as the agents' values too (every advantage 0), which is its Q_tot of the greedy
    /// joint action when `qs` are the max Qs; for any other joint action use
    /// [`forward_joint`](Self::forward_joint).
    pub fn forward(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        match self {
            Self::Qmix(m) => m.forward(qs, states),
            Self::Vdn => qs.sum_dim_intlist(-1, false, qs.kind()),
            Self::Qplex(m) => m.forward_values(qs, states),
        }
    }

    /// Q_tot `[B, T]` of the joint action `actions` (int64 `[B, T, N]`) with the agents' Qs of
    /// it `chosen` and their values `values` (max over available actions), each `[B, T, N]`.
    /// Only QPLEX reads `values` and `actions`.
    pub fn forward_joint(
        &self,
        chosen: &Tensor,
        values: &Tensor,
        actions: &Tensor,
        states: &Tensor,
    ) -> Tensor {
        match self {
            Self::Qplex(m) => m.forward(chosen, values, actions, states),
            _ => self.forward(chosen, states),
        }
    }
}

/// Weighted QMIX's central mixer (the reference's `QMixerCentralFF`): a feed-forward network
/// of the state and the agents' utilities, with no sign constraint, so Q-hat* can represent
/// joint values that no monotonic mixing can.
#[derive(Debug)]
pub struct CentralMixer {
    net: nn::Sequential,
    v: nn::Sequential,
    n_agents: i64,
    state_dim: i64,
}

impl CentralMixer {
    pub fn new(path: nn::Path, n_agents: i64, state_dim: i64, embed: i64) -> Self {
        let lin = |p: nn::Path, i, o| crate::init::linear(p, i, o);
        let net = &path / "net";
        Self {
            net: nn::seq()
                .add(lin(&net / "0", state_dim + n_agents, embed))
                .add_fn(|x| x.relu())
                .add(lin(&net / "2", embed, embed))
                .add_fn(|x| x.relu())
                .add(lin(&net / "4", embed, embed))
                .add_fn(|x| x.relu())
                .add(lin(&net / "6", embed, 1)),
            // V(s) in place of the last layer's bias, as in the reference.
            v: nn::seq()
                .add(lin(&path / "v" / "0", state_dim, embed))
                .add_fn(|x| x.relu())
                .add(lin(&path / "v" / "2", embed, 1)),
            n_agents,
            state_dim,
        }
    }

    /// `qs` `[B, T, N]`, `states` `[B, T, S]` -> `[B, T]`.
    pub fn forward(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        let size = qs.size();
        let (b, t) = (size[0], size[1]);
        let s = states.reshape([-1, self.state_dim]);
        let inputs = Tensor::cat(&[&s, &qs.reshape([-1, self.n_agents])], 1);
        (self.net.forward(&inputs) + self.v.forward(&s)).view([b, t])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn qmix_is_monotonic_in_each_agent_q_and_vdn_sums() {
        tch::manual_seed(1);
        let vs = nn::VarStore::new(Device::Cpu);
        let m = QmixMixer::new(vs.root() / "mixer", 3, 5, 8, 16);
        let states = Tensor::randn([4, 2, 5], (Kind::Float, Device::Cpu));
        let qs = Tensor::randn([4, 2, 3], (Kind::Float, Device::Cpu));
        let base = m.forward(&qs, &states);
        assert_eq!(base.size(), vec![4, 2]);
        for agent in 0..3 {
            let bumped = qs.copy();
            let _ = bumped.narrow(2, agent, 1).g_add_scalar_(0.5);
            let up = m.forward(&bumped, &states);
            let min_gain = (up - &base).min().double_value(&[]);
            assert!(min_gain >= 0.0, "Q_tot fell when agent {agent}'s Q rose");
        }
        let vdn = Mixer::Vdn.forward(&qs, &states);
        let want = qs.sum_dim_intlist(-1, false, Kind::Float);
        assert!((vdn - want).abs().max().double_value(&[]) < 1e-6);
    }

    #[test]
    fn the_central_mixer_is_not_monotonic_and_keeps_batch_shape() {
        let vs = nn::VarStore::new(Device::Cpu);
        let (m, states, qs) = crate::seeding::with_torch_seed(2, || {
            (
                CentralMixer::new(vs.root() / "central_mixer", 3, 5, 16),
                Tensor::randn([4, 2, 5], (Kind::Float, Device::Cpu)),
                Tensor::randn([4, 2, 3], (Kind::Float, Device::Cpu)),
            )
        });
        let base = m.forward(&qs, &states);
        assert_eq!(base.size(), vec![4, 2]);
        // Some agent's rise lowers Q-hat* somewhere: no monotonicity constraint.
        let fell = (0..3).any(|agent| {
            let bumped = qs.copy();
            let _ = bumped.narrow(2, agent, 1).g_add_scalar_(0.5);
            (m.forward(&bumped, &states) - &base)
                .min()
                .double_value(&[])
                < 0.0
        });
        assert!(
            fell,
            "the central mixer behaved monotonically on random inputs"
        );
        // Rows are independent: the first row alone gives the same values.
        let one = m.forward(&qs.narrow(0, 0, 1), &states.narrow(0, 0, 1));
        assert!((one - base.narrow(0, 0, 1)).abs().max().double_value(&[]) < 1e-6);
    }
}

//! Mixers turn per-agent chosen-action Qs into Q_tot: QMIX (monotonic, state-conditioned
//! hypernetworks) and VDN (a sum).

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use crate::config::AlgorithmKind;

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
}

impl Mixer {
    pub fn new(
        kind: AlgorithmKind,
        path: nn::Path,
        n_agents: i64,
        state_dim: i64,
        embed: i64,
        hyper_embed: i64,
    ) -> Self {
        match kind {
            AlgorithmKind::Qmix => Self::Qmix(QmixMixer::new(
                path,
                n_agents,
                state_dim,
                embed,
                hyper_embed,
            )),
            AlgorithmKind::Vdn => Self::Vdn,
        }
    }

    /// Q_tot `[B, T]` from chosen-action Qs `[B, T, N]` and states `[B, T, S]`.
    pub fn forward(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        match self {
            Self::Qmix(m) => m.forward(qs, states),
            Self::Vdn => qs.sum_dim_intlist(-1, false, qs.kind()),
        }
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
        let m = Mixer::new(AlgorithmKind::Qmix, vs.root() / "mixer", 3, 5, 8, 16);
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
}

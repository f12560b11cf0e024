//! Glue between IIE and this crate's QMIX pieces: the mixer as a [`JointQ`] and the acting
//! policy as a [`WarmStartPolicy`] (GRU warmed over the imagined prefix).

use iie_framework::iie::WarmStartPolicy;
use tch::Tensor;

use crate::iie::influence::JointQ;
use crate::mixer::Mixer;
use crate::policy::QPolicy;

impl JointQ for Mixer {
    fn mix(&self, agent_qs: &Tensor, states: &Tensor) -> Tensor {
        self.forward(agent_qs, states)
    }
}

impl WarmStartPolicy for QPolicy {
    fn warm_step(&mut self, obs: &[f32], _avail: &[bool], actions: &[usize]) {
        let actions: Vec<u32> = actions.iter().map(|&a| a as u32).collect();
        self.warm(obs, &actions);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::AlgorithmKind;
    use crate::iie::influence::influence;
    use tch::{nn, Device, Kind};

    fn inputs() -> (Tensor, Tensor, Tensor, Tensor) {
        tch::manual_seed(7);
        let opts = (Kind::Float, Device::Cpu);
        let (b, t, n, a, s) = (2, 3, 3, 4, 5);
        let q = Tensor::randn([b, t, n, a], opts);
        let actions = Tensor::randint(a, [b, t, n], (Kind::Int64, Device::Cpu));
        let avail = Tensor::ones([b, t, n, a], opts);
        let states = Tensor::randn([b, t, s], opts);
        (q, actions, avail, states)
    }

    #[test]
    fn vdn_influence_is_the_best_agents_advantage_over_its_mean() {
        let (q, actions, avail, states) = inputs();
        let got = influence(&Mixer::Vdn, &q, &actions, &avail, &states);
        let chosen = q.gather(3, &actions.unsqueeze(-1), false).squeeze_dim(-1);
        let want = (chosen - q.mean_dim(-1, false, Kind::Float)).amax(-1, false);
        let diff = f64::try_from((got - want).abs().max()).unwrap();
        assert!(diff < 1e-5, "{diff}");
    }

    #[test]
    fn qmix_influence_in_one_batch_equals_per_step_calls() {
        let (q, actions, avail, states) = inputs();
        let vs = nn::VarStore::new(Device::Cpu);
        let mixer = Mixer::new(AlgorithmKind::Qmix, vs.root() / "mixer", 3, 5, 8, 16);
        let fast = influence(&mixer, &q, &actions, &avail, &states);
        assert_eq!(fast.size(), vec![2, 3]);
        for b in 0..2 {
            for t in 0..3 {
                let one = |x: &Tensor| x.narrow(0, b, 1).narrow(1, t, 1);
                let slow = influence(
                    &mixer,
                    &one(&q),
                    &one(&actions),
                    &one(&avail),
                    &one(&states),
                );
                let d = f64::try_from((fast.get(b).get(t) - slow.view([-1]).get(0)).abs()).unwrap();
                assert!(d < 1e-5, "({b}, {t}): {d}");
            }
        }
    }
}

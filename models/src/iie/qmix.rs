//! Glue between IIE and this crate's value-based pieces: the mixer (QMIX, VDN, weighted QMIX's,
//! QPLEX's) as a [`JointQ`] and the acting policy as a [`WarmStartPolicy`] (GRU warmed over
//! the imagined prefix).

use iie_framework::iie::WarmStartPolicy;
use tch::Tensor;

use crate::iie::influence::JointQ;
use crate::mixer::Mixer;
use crate::policy::QPolicy;

/// QMIX, VDN and weighted QMIX (its monotonic QMIX mixer, not the central Q-hat*) mix the
/// chosen Qs alone; QPLEX mixes each counterfactual joint action with its one-hot and the
/// agents' values (see `crate::iie::influence`).
impl JointQ for Mixer {
    fn mix(&self, agent_qs: &Tensor, states: &Tensor) -> Tensor {
        self.forward(agent_qs, states)
    }

    fn needs_joint_action(&self) -> bool {
        Mixer::needs_joint_action(self)
    }

    fn mix_joint(
        &self,
        agent_qs: &Tensor,
        values: &Tensor,
        actions: &Tensor,
        states: &Tensor,
    ) -> Tensor {
        self.forward_joint(agent_qs, values, actions, states)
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
        let mixer = Mixer::Qmix(crate::mixer::QmixMixer::new(
            vs.root() / "mixer",
            3,
            5,
            8,
            16,
        ));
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

    #[test]
    fn qplex_influence_mixes_each_counterfactual_joint_action_with_its_own_lambda() {
        let (q, actions, avail, states) = inputs();
        // Agent 1's action 3 is unavailable everywhere: out of V_i and of the baseline.
        let avail = avail.index_fill(3, &Tensor::from_slice(&[3i64]), 0.0);
        let avail = avail.scatter_value(3, &actions.unsqueeze(-1), 1.0);
        let vs = nn::VarStore::new(Device::Cpu);
        let model = crate::config::ModelConfig {
            hypernet_embed: 8,
            qplex_adv_hypernet_embed: 8,
            ..Default::default()
        };
        let shape = iie_framework::episode::EpisodeShape {
            n_agents: 3,
            obs_dim: 1,
            state_dim: 5,
            n_actions: 4,
            max_len: 3,
        };
        let mixer = crate::seeding::with_torch_seed(5, || {
            Mixer::new(AlgorithmKind::Qplex, vs.root() / "mixer", &shape, &model)
        });
        let fast = influence(&mixer, &q, &actions, &avail, &states);
        let values = q.masked_fill(&avail.eq(0.0), -1e9).amax(3, false);
        let mut chosen_only_differs = false;
        for b in 0..2 {
            for t in 0..3 {
                let one = |x: &Tensor| x.narrow(0, b, 1).narrow(1, t, 1);
                let (qs, u, s) = (q.get(b).get(t), one(&actions), one(&states));
                let v = one(&values);
                let tot = |u: &Tensor| {
                    let c = qs.gather(1, &u.view([3, 1]), false).view([1, 1, 3]);
                    mixer.forward_joint(&c, &v, u, &s).double_value(&[0, 0])
                };
                let q_tot = tot(&u);
                let mut best = f64::NEG_INFINITY;
                for ag in 0..3 {
                    let (mut sum, mut count) = (0.0, 0.0);
                    for act in 0..4 {
                        if avail.double_value(&[b, t, ag, act]) < 0.5 {
                            continue;
                        }
                        let cf = u.copy();
                        let _ = cf.narrow(2, ag, 1).fill_(act);
                        sum += tot(&cf);
                        count += 1.0;
                    }
                    best = best.max(q_tot - sum / count);
                }
                let got = fast.double_value(&[b, t]);
                assert!((got - best).abs() < 1e-4, "({b}, {t}): {got} vs {best}");
                let chosen_only = influence(&ChosenOnly(&mixer), &one(&q), &u, &one(&avail), &s);
                chosen_only_differs |= (chosen_only.double_value(&[0, 0]) - got).abs() > 1e-3;
            }
        }
        assert!(
            chosen_only_differs,
            "the joint action and values changed nothing"
        );
    }

    /// The same mixer seen through `mix` alone (no joint action): what a JointQ impl that
    /// forgot QPLEX's extra inputs would measure.
    struct ChosenOnly<'a>(&'a Mixer);
    impl JointQ for ChosenOnly<'_> {
        fn mix(&self, agent_qs: &Tensor, states: &Tensor) -> Tensor {
            self.0.forward(agent_qs, states)
        }
    }
}

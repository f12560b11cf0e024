//! Influence through the mixer:
//! `I(s) = max_a [ Q_tot(s, tau, u) - mean_{u' available to a} Q_tot(s, tau, (u', u^-a)) ]`,
//! all counterfactuals (every agent, every action) mixed in one batched call.
//!
//! With QPLEX, Q_tot depends on the joint action beyond the chosen Qs (its lambda weights) and
//! on each agent's value V_i = max over available actions of Q_i: each counterfactual joint
//! action is mixed with its own one-hot and the state's unchanged V_i, so the influence is
//! measured on QPLEX's actual Q_tot(s, (u', u^-a)), not on its chosen-Q part alone.

use tch::{Kind, Tensor};

/// A mixer: chosen-action Qs `[B, T, N]` and states `[B, T, S]` to Q_tot (`[B, T]` or
/// `[B, T, 1]`). Must treat `T` as a plain batch dimension (any length).
pub trait JointQ {
    fn mix(&self, agent_qs: &Tensor, states: &Tensor) -> Tensor;

    /// Whether Q_tot also reads the agents' values and the joint action ([`mix_joint`]'s
    /// extra arguments), so [`influence`] builds them only for such mixers (QPLEX).
    ///
    /// [`mix_joint`]: JointQ::mix_joint
    fn needs_joint_action(&self) -> bool {
        false
    }

    /// Q_tot of the joint actions `actions` (int64 `[B, T, N]`) with their Qs `agent_qs` and
    /// the agents' values `values` (max over available actions), each `[B, T, N]`. By default
    /// [`mix`](JointQ::mix), which needs neither.
    fn mix_joint(
        &self,
        agent_qs: &Tensor,
        values: &Tensor,
        actions: &Tensor,
        states: &Tensor,
    ) -> Tensor {
        let _ = (values, actions);
        self.mix(agent_qs, states)
    }
}

/// Influence per (episode, timestep): `[B, T]`.
///
/// `q_all` `[B, T, N, A]` per-agent Qs of every action, `actions` `[B, T, N]` int64 (taken
/// actions), `avail` `[B, T, N, A]` (1.0 where available), `states` `[B, T, S]`. Agents with a
/// single available action (dead ones) contribute 0. Computed without gradients.
pub fn influence(
    mixer: &dyn JointQ,
    q_all: &Tensor,
    actions: &Tensor,
    avail: &Tensor,
    states: &Tensor,
) -> Tensor {
    tch::no_grad(|| {
        let size = q_all.size();
        let (b, t, n, a) = (size[0], size[1], size[2], size[3]);
        let sd = states.size()[2];
        let chosen = q_all
            .gather(3, &actions.unsqueeze(-1), false)
            .squeeze_dim(-1); // [B, T, N]
                              // counterfactual joint Qs: agent `i` takes action `u`, the others keep theirs
        let base = chosen.view([b, t, 1, 1, n]).expand([b, t, n, a, n], false);
        let eye = Tensor::eye(n, (Kind::Float, q_all.device())).view([1, 1, n, 1, n]);
        let swapped = q_all.unsqueeze(-1); // [B, T, N, A, 1]
        let keep = eye.neg() + 1.0;
        let cf: Tensor = &base * keep + swapped * &eye; // [B, T, N, A, N]
        let cf_states = states
            .view([b, t, 1, 1, sd])
            .expand([b, t, n, a, sd], false)
            .reshape([b, t * n * a, sd]);
        let cf = cf.reshape([b, t * n * a, n]);
        let q_cf = if mixer.needs_joint_action() {
            let (cf_values, cf_actions) = joint_counterfactuals(q_all, actions, avail);
            mixer.mix_joint(&cf, &cf_values, &cf_actions, &cf_states)
        } else {
            mixer.mix(&cf, &cf_states)
        }
        .reshape([b, t, n, a]);
        // Q_tot(u): agent 0 "swapping" to its own action
        let q_tot = q_cf
            .select(2, 0)
            .gather(2, &actions.select(2, 0).unsqueeze(-1), false); // [B, T, 1]
        let avail = avail.to_kind(Kind::Float);
        let baseline = (&q_cf * &avail).sum_dim_intlist(-1, false, Kind::Float)
            / avail.sum_dim_intlist(-1, false, Kind::Float).clamp_min(1.0);
        (q_tot - baseline).amax(-1, false)
    })
}

/// The agents' values and the joint actions of every counterfactual, each `[B, T*N*A, N]`
/// in [`influence`]'s order: slot (i, u) is the taken joint action with agent i's set to u.
fn joint_counterfactuals(q_all: &Tensor, actions: &Tensor, avail: &Tensor) -> (Tensor, Tensor) {
    let size = q_all.size();
    let (b, t, n, a) = (size[0], size[1], size[2], size[3]);
    let values = q_all
        .masked_fill(&avail.eq(0.0), -1e9)
        .amax(3, false)
        .view([b, t, 1, 1, n])
        .expand([b, t, n, a, n], false)
        .reshape([b, t * n * a, n]);
    let dev = q_all.device();
    let eye = Tensor::eye(n, (Kind::Int64, dev)).view([1, 1, n, 1, n]);
    let u = Tensor::arange(a, (Kind::Int64, dev)).view([1, 1, 1, a, 1]);
    let taken = actions.view([b, t, 1, 1, n]);
    let joint: Tensor = taken * (eye.neg() + 1) + u * &eye; // [B, T, N, A, N]
    (values, joint.reshape([b, t * n * a, n]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    /// Q_tot = s * (q1 + 2 q2) + s: monotonic, answer computable by hand.
    struct Weighted;
    impl JointQ for Weighted {
        fn mix(&self, qs: &Tensor, states: &Tensor) -> Tensor {
            let w = Tensor::from_slice(&[1.0f32, 2.0]);
            let s = states.select(-1, 0);
            (qs * w).sum_dim_intlist(-1, false, Kind::Float) * &s + &s
        }
    }

    /// A nonlinear monotonic mixer: Q_tot = elu(sum q * |s|) + max(q).
    struct Nonlinear;
    impl JointQ for Nonlinear {
        fn mix(&self, qs: &Tensor, states: &Tensor) -> Tensor {
            let w = states.narrow(-1, 0, qs.size()[2]).abs();
            ((qs * w).sum_dim_intlist(-1, false, Kind::Float).elu() + qs.amax(-1, false))
                .unsqueeze(-1)
        }
    }

    fn f(v: &[f32], dims: &[i64]) -> Tensor {
        Tensor::from_slice(v).view(dims)
    }

    #[test]
    fn influence_on_a_hand_built_mixer() {
        // one step, 2 agents, 3 actions; state s = 2
        let q = f(
            &[1.0, 4.0, 0.0, /* agent 2 */ 3.0, -1.0, 5.0],
            &[1, 1, 2, 3],
        );
        let actions = Tensor::from_slice(&[1i64, 0]).view([1, 1, 2]);
        // agent 1 may use actions 0, 1; agent 2 all three
        let avail = f(&[1.0, 1.0, 0.0, 1.0, 1.0, 1.0], &[1, 1, 2, 3]);
        let states = f(&[2.0], &[1, 1, 1]);
        let i = influence(&Weighted, &q, &actions, &avail, &states);
        // agent 1: s*1*(q1(u)=4 - mean(1, 4)=2.5) = 3; agent 2: s*2*(3 - mean(3,-1,5)=7/3) = 8/3
        let got = f64::try_from(i.view([-1])).unwrap();
        assert!((got - 3.0).abs() < 1e-5, "{got}");
        // with agent 1 restricted to its taken action, agent 2 decides the maximum
        let avail1 = f(&[0.0, 1.0, 0.0, 1.0, 1.0, 1.0], &[1, 1, 2, 3]);
        let got =
            f64::try_from(influence(&Weighted, &q, &actions, &avail1, &states).view([-1])).unwrap();
        assert!((got - 8.0 / 3.0).abs() < 1e-5, "{got}");
    }

    #[test]
    fn batched_influence_matches_a_brute_force_loop() {
        tch::manual_seed(3);
        let (b, t, n, a, sd) = (2, 4, 3, 5, 4);
        let opts = (Kind::Float, Device::Cpu);
        let q = Tensor::randn([b, t, n, a], opts);
        let actions = Tensor::randint(a, [b, t, n], (Kind::Int64, Device::Cpu));
        let avail = Tensor::rand([b, t, n, a], opts)
            .gt(0.3)
            .to_kind(Kind::Float);
        let avail = avail.scatter_value(3, &actions.unsqueeze(-1), 1.0);
        let states = Tensor::randn([b, t, sd], opts);
        let fast = influence(&Nonlinear, &q, &actions, &avail, &states);
        assert_eq!(fast.size(), vec![b, t]);
        for bi in 0..b {
            for ti in 0..t {
                let s = states.narrow(0, bi, 1).narrow(1, ti, 1);
                let qs = q.get(bi).get(ti);
                let u = actions.get(bi).get(ti);
                let chosen = qs.gather(1, &u.unsqueeze(-1), false).view([1, 1, n]);
                let q_tot = f64::try_from(Nonlinear.mix(&chosen, &s).view([-1])).unwrap();
                let mut best = f64::NEG_INFINITY;
                for ag in 0..n {
                    let (mut sum, mut count) = (0.0, 0.0);
                    for act in 0..a {
                        if f64::try_from(avail.get(bi).get(ti).get(ag).get(act)).unwrap() < 0.5 {
                            continue;
                        }
                        let cf = chosen.copy();
                        let _ = cf
                            .narrow(2, ag, 1)
                            .fill_(f64::try_from(qs.get(ag).get(act)).unwrap());
                        sum += f64::try_from(Nonlinear.mix(&cf, &s).view([-1])).unwrap();
                        count += 1.0;
                    }
                    best = best.max(q_tot - sum / count);
                }
                let got = f64::try_from(fast.get(bi).get(ti)).unwrap();
                assert!((got - best).abs() < 1e-4, "({bi}, {ti}): {got} vs {best}");
            }
        }
    }
}

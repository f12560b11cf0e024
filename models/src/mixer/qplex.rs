//! QPLEX's duplex dueling mixer (Wang et al. 2021, "QPLEX: Duplex Dueling Multi-Agent
//! Q-Learning"), as pymarl2's `DMAQer` with its `DMAQ_SI_Weight` attention.
//!
//! Per agent, from its Q of the joint action's component and its value V_i = max_a Q_i:
//! - the "transformation": Q_i' = w_i(s) Q_i + b_i(s) and V_i' = w_i(s) V_i + b_i(s), with
//!   w_i(s) = |MLP(s)| + 1e-10 > 0 (`weighted_head`; off: Q_i' = Q_i, V_i' = V_i);
//! - the advantage A_i' = Q_i' - V_i' <= 0, detached as in the reference (so the TD error
//!   reaches the agents only through sum Q_i', and lambda learns on the advantages);
//! - lambda_i(s, u) = sum over heads of |key(s)| * sigmoid(agent_i(s)) * sigmoid(action_i(s, u))
//!   > 0, where `u` is the joint action one-hot.
//!
//! Q_tot(s, u) = sum_i Q_i' + sum_i (lambda_i - 1) A_i' (`is_minus_one`; off: lambda_i A_i').
//! Since lambda_i > 0 and A_i' <= 0, Q_tot is largest exactly at the agents' greedy joint
//! action (IGM): there every A_i' is 0 and Q_tot = sum V_i'.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use crate::config::ModelConfig;

/// `heads` MLPs of the same widths on one input, one batched op per layer: the reference's
/// `num_kernel` separate `nn.Sequential`s, without a Python-style loop over heads.
#[derive(Debug)]
pub(crate) struct Heads {
    /// `in -> heads * width_1`; head `h`'s units are rows `h * width_1 ..` of its weight.
    first: nn::Linear,
    /// Later layers: weights `[H, in, out]` and biases `[H, 1, out]`, after a ReLU.
    rest: Vec<(Tensor, Tensor)>,
    heads: i64,
}

impl Heads {
    /// `dims` = `[in, hidden.., out]`; every layer drawn as PyTorch's `nn.Linear` default.
    fn new(path: nn::Path, heads: i64, dims: &[i64]) -> Self {
        let first = crate::init::linear(&path / "0", dims[0], heads * dims[1]);
        let rest = dims
            .windows(2)
            .skip(1)
            .enumerate()
            .map(|(k, io)| {
                let bound = 1.0 / (io[0] as f64).sqrt();
                let init = nn::Init::Uniform {
                    lo: -bound,
                    up: bound,
                };
                let p = &path / format!("{}", k + 1);
                (
                    p.var("weight", &[heads, io[0], io[1]], init),
                    p.var("bias", &[heads, 1, io[1]], init),
                )
            })
            .collect();
        Self { first, rest, heads }
    }

    /// `[R, in]` -> `[H, R, out]`.
    fn forward(&self, x: &Tensor) -> Tensor {
        let r = x.size()[0];
        let mut h = self
            .first
            .forward(x)
            .view([r, self.heads, -1])
            .transpose(0, 1);
        for (w, b) in &self.rest {
            h = h.relu().bmm(w) + b;
        }
        h
    }
}

/// The mixer; see the module docs for the formula.
#[derive(Debug)]
pub struct QplexMixer {
    hyper_w_final: nn::Sequential,
    v: nn::Sequential,
    key: Heads,
    agents: Heads,
    action: Heads,
    n_agents: i64,
    n_actions: i64,
    state_dim: i64,
    weighted_head: bool,
    minus_one: bool,
}

impl QplexMixer {
    pub fn new(
        path: nn::Path,
        n_agents: i64,
        n_actions: i64,
        state_dim: i64,
        model: &ModelConfig,
    ) -> Self {
        let lin = |p: nn::Path, i, o| crate::init::linear(p, i, o);
        let k = model.hypernet_embed;
        let two = |name: &str| {
            nn::seq()
                .add(lin(&path / name / "0", state_dim, k))
                .add_fn(|x| x.relu())
                .add(lin(&path / name / "2", k, n_agents))
        };
        let e = model.qplex_adv_hypernet_embed;
        let hidden = model.qplex_adv_hypernet_layers.max(1) as usize - 1;
        let dims = |i: i64, o: i64| {
            let mut d = vec![i];
            d.extend(std::iter::repeat_n(e, hidden));
            d.push(o);
            d
        };
        let h = model.qplex_num_kernel;
        let si = &path / "si_weight";
        Self {
            hyper_w_final: two("hyper_w_final"),
            v: two("v"),
            key: Heads::new(&si / "key", h, &dims(state_dim, 1)),
            agents: Heads::new(&si / "agents", h, &dims(state_dim, n_agents)),
            action: Heads::new(
                &si / "action",
                h,
                &dims(state_dim + n_agents * n_actions, n_agents),
            ),
            n_agents,
            n_actions,
            state_dim,
            weighted_head: model.qplex_weighted_head,
            minus_one: model.qplex_is_minus_one,
        }
    }

    /// lambda `[R, N]` from states `[R, S]` and joint actions int64 `[R, N]`.
    pub fn lambda(&self, states: &Tensor, actions: &Tensor) -> Tensor {
        let r = states.size()[0];
        let onehot = actions
            .one_hot(self.n_actions)
            .to_kind(states.kind())
            .view([r, self.n_agents * self.n_actions]);
        let key = self.key.forward(states).abs() + 1e-10; // [H, R, 1]
        let agents = self.agents.forward(states).sigmoid(); // [H, R, N]
        let action = self
            .action
            .forward(&Tensor::cat(&[states, &onehot], 1))
            .sigmoid();
        (key * agents * action).sum_dim_intlist(0, false, Kind::Float)
    }

    /// Q_tot `[B, T]` from the joint action's Qs `chosen`, the agents' values `values` (max
    /// over available actions) and the joint action `actions` (int64), each `[B, T, N]`, and
    /// states `[B, T, S]`.
    pub fn forward(
        &self,
        chosen: &Tensor,
        values: &Tensor,
        actions: &Tensor,
        states: &Tensor,
    ) -> Tensor {
        let size = chosen.size();
        let (b, t) = (size[0], size[1]);
        let s = states.reshape([-1, self.state_dim]);
        let mut q = chosen.reshape([-1, self.n_agents]);
        let mut v_i = values.reshape([-1, self.n_agents]);
        if self.weighted_head {
            let w = self.hyper_w_final.forward(&s).abs() + 1e-10;
            let bias = self.v.forward(&s);
            q = &w * q + &bias;
            v_i = w * v_i + bias;
        }
        let adv = (&q - v_i).detach();
        let lambda = self.lambda(&s, &actions.reshape([-1, self.n_agents]));
        let lambda = if self.minus_one { lambda - 1.0 } else { lambda };
        let tot = q.sum_dim_intlist(1, false, Kind::Float)
            + (adv * lambda).sum_dim_intlist(1, false, Kind::Float);
        tot.view([b, t])
    }

    /// Q_tot where every agent's Q is also its value (all advantages 0): sum_i Q_i'. This is
    /// Q_tot at the greedy joint action when `qs` are the agents' max Qs.
    pub fn forward_values(&self, qs: &Tensor, states: &Tensor) -> Tensor {
        let size = qs.size();
        let (b, t) = (size[0], size[1]);
        let s = states.reshape([-1, self.state_dim]);
        let mut q = qs.reshape([-1, self.n_agents]);
        if self.weighted_head {
            q = (self.hyper_w_final.forward(&s).abs() + 1e-10) * q + self.v.forward(&s);
        }
        q.sum_dim_intlist(1, false, Kind::Float).view([b, t])
    }
}

#[cfg(test)]
#[path = "qplex_tests.rs"]
pub(crate) mod tests;

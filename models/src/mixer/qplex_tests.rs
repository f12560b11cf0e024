//! QPLEX mixer tests: Q_tot by hand on set weights, against an independent loop-by-loop
//! evaluation of the formula on random weights, IGM over every joint action, and where the
//! gradient goes.

use std::collections::BTreeMap;

use tch::{nn, Device, Kind, Tensor};

use super::*;
use crate::tensors::to_vec;

/// Every variable of a store by name, as host values.
pub(crate) fn params(vs: &nn::VarStore) -> BTreeMap<String, Vec<f32>> {
    vs.variables()
        .into_iter()
        .map(|(k, v)| (k, to_vec(&v)))
        .collect()
}

/// A mixer's sizes, for [`reference`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sizes {
    pub n: usize,
    pub a: usize,
}

fn dense(p: &BTreeMap<String, Vec<f32>>, name: &str, x: &[f64]) -> Vec<f64> {
    let (w, b) = (&p[&format!("{name}.weight")], &p[&format!("{name}.bias")]);
    (0..b.len())
        .map(|o| {
            let row = &w[o * x.len()..(o + 1) * x.len()];
            f64::from(b[o])
                + row
                    .iter()
                    .zip(x)
                    .map(|(w, x)| f64::from(*w) * x)
                    .sum::<f64>()
        })
        .collect()
}

/// Head `h` of the extractor `name` on `x`, layer by layer (first layer's rows for head `h`
/// are `h * width ..`, later layers `[H, in, out]`).
fn head(
    p: &BTreeMap<String, Vec<f32>>,
    name: &str,
    m: &ModelConfig,
    h: usize,
    x: &[f64],
    out: usize,
) -> Vec<f64> {
    let layers = m.qplex_adv_hypernet_layers as usize;
    let width = if layers == 1 {
        out
    } else {
        m.qplex_adv_hypernet_embed as usize
    };
    let all = dense(p, &format!("{name}.0"), x);
    let mut y = all[h * width..(h + 1) * width].to_vec();
    for l in 1..layers {
        let o = if l + 1 == layers {
            out
        } else {
            m.qplex_adv_hypernet_embed as usize
        };
        let (w, b) = (
            &p[&format!("{name}.{l}.weight")],
            &p[&format!("{name}.{l}.bias")],
        );
        let i = y.len();
        y = (0..o)
            .map(|j| {
                f64::from(b[h * o + j])
                    + (0..i)
                        .map(|k| y[k].max(0.0) * f64::from(w[(h * i + k) * o + j]))
                        .sum::<f64>()
            })
            .collect();
    }
    y
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Q_tot of one slot by the module docs' formula, from the parameters under `prefix`.
pub(crate) fn reference(
    p: &BTreeMap<String, Vec<f32>>,
    prefix: &str,
    m: &ModelConfig,
    z: Sizes,
    chosen: &[f64],
    values: &[f64],
    actions: &[usize],
    state: &[f64],
) -> f64 {
    let mlp2 = |name: &str| {
        let hidden: Vec<f64> = dense(p, &format!("{prefix}.{name}.0"), state)
            .into_iter()
            .map(|v| v.max(0.0))
            .collect();
        dense(p, &format!("{prefix}.{name}.2"), &hidden)
    };
    let (w, b) = if m.qplex_weighted_head {
        let w: Vec<f64> = mlp2("hyper_w_final")
            .iter()
            .map(|v| v.abs() + 1e-10)
            .collect();
        (w, mlp2("v"))
    } else {
        (vec![1.0; z.n], vec![0.0; z.n])
    };
    let mut sa = state.to_vec();
    for &u in actions {
        sa.extend((0..z.a).map(|k| f64::from(u8::from(k == u))));
    }
    let si = format!("{prefix}.si_weight");
    let mut lambda = vec![0.0; z.n];
    for h in 0..m.qplex_num_kernel as usize {
        let key = head(p, &format!("{si}.key"), m, h, state, 1)[0].abs() + 1e-10;
        let agents = head(p, &format!("{si}.agents"), m, h, state, z.n);
        let action = head(p, &format!("{si}.action"), m, h, &sa, z.n);
        for i in 0..z.n {
            lambda[i] += key * sigmoid(agents[i]) * sigmoid(action[i]);
        }
    }
    (0..z.n)
        .map(|i| {
            let q = w[i] * chosen[i] + b[i];
            let adv = q - (w[i] * values[i] + b[i]);
            let l = if m.qplex_is_minus_one {
                lambda[i] - 1.0
            } else {
                lambda[i]
            };
            q + l * adv
        })
        .sum()
}

fn model(layers: i64, heads: i64) -> ModelConfig {
    ModelConfig {
        hypernet_embed: 5,
        qplex_adv_hypernet_layers: layers,
        qplex_adv_hypernet_embed: 6,
        qplex_num_kernel: heads,
        ..ModelConfig::default()
    }
}

fn row(v: &[f32], dims: &[i64]) -> Tensor {
    Tensor::from_slice(v).view(dims)
}

/// 2 agents, 2 actions, 1 state feature, one head of one layer: every weight 0, then biases
/// w = |(-2, 1)|, b = (0.5, -1), key |2|, agent and action logits 0 (sigmoid 1/2), except
/// that agent 0 taking action 1 adds ln 3 to its action logit (sigmoid 3/4).
fn hand_set(weighted_head: bool, minus_one: bool) -> (nn::VarStore, QplexMixer) {
    let vs = nn::VarStore::new(Device::Cpu);
    let m = ModelConfig {
        hypernet_embed: 3,
        qplex_weighted_head: weighted_head,
        qplex_is_minus_one: minus_one,
        ..model(1, 1)
    };
    let mixer = QplexMixer::new(vs.root() / "mixer", 2, 2, 1, &m);
    tch::no_grad(|| {
        for (name, mut t) in vs.variables() {
            let _ = t.zero_();
            let set: &[f32] = match name.as_str() {
                "mixer.hyper_w_final.2.bias" => &[-2.0, 1.0],
                "mixer.v.2.bias" => &[0.5, -1.0],
                "mixer.si_weight.key.0.bias" => &[-2.0],
                _ => continue,
            };
            t.copy_(&Tensor::from_slice(set));
        }
        // The action extractor's input is [s, onehot(u_0), onehot(u_1)]: column 2 is u_0 = 1.
        let w = vs.variables()["mixer.si_weight.action.0.weight"].shallow_clone();
        let _ = w.get(0).get(2).fill_(3f64.ln());
    });
    (vs, mixer)
}

#[test]
fn q_tot_matches_hand_computed_values() {
    let (chosen, values) = (row(&[1.0, 3.0], &[1, 1, 2]), row(&[2.0, 3.0], &[1, 1, 2]));
    let state = row(&[0.3], &[1, 1, 1]);
    let at = |mixer: &QplexMixer, u: [i64; 2]| {
        let u = Tensor::from_slice(&u).view([1, 1, 2]);
        mixer
            .forward(&chosen, &values, &u, &state)
            .double_value(&[0, 0])
    };
    // Q' = (2*1 + 0.5, 1*3 - 1) = (2.5, 2), V' = (4.5, 2), A' = (-2, 0); lambda = 2 * 1/2 * 1/2.
    // sum Q' + sum (lambda - 1) A' = 4.5 + (-0.5)(-2) = 5.5; with u_0 = 1, lambda_0 = 3/4: 5.
    let close = |got: f64, want: f64| assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    let (_vs, m) = hand_set(true, true);
    close(at(&m, [0, 0]), 5.5);
    close(at(&m, [1, 0]), 5.0);
    close(at(&m, [0, 1]), 5.5);
    // Without the minus one: 4.5 + 0.5 * (-2) = 3.5, and 4.5 + 0.75 * (-2) = 3.
    let (_vs, m) = hand_set(true, false);
    close(at(&m, [0, 0]), 3.5);
    close(at(&m, [1, 0]), 3.0);
    // Without the weighted head: Q = (1, 3), A = (-1, 0): 4 + (-0.5)(-1) = 4.5.
    let (_vs, m) = hand_set(false, true);
    close(at(&m, [0, 0]), 4.5);
    close(at(&m, [1, 0]), 4.25);
    // All advantages 0: sum V' = 6.5 (weighted head), whatever the joint action.
    let (_vs, m) = hand_set(true, true);
    close(m.forward_values(&values, &state).double_value(&[0, 0]), 6.5);
}

#[test]
fn q_tot_matches_the_formula_evaluated_loop_by_loop() {
    let z = Sizes { n: 3, a: 4 };
    for (layers, heads, weighted_head, minus_one) in [
        (1, 1, true, true),
        (2, 4, true, true),
        (3, 2, false, true),
        (2, 3, true, false),
    ] {
        let m = ModelConfig {
            qplex_weighted_head: weighted_head,
            qplex_is_minus_one: minus_one,
            ..model(layers, heads)
        };
        let vs = nn::VarStore::new(Device::Cpu);
        let (mixer, q, states, actions) =
            crate::seeding::with_torch_seed(layers * 10 + heads, || {
                let mixer = QplexMixer::new(vs.root() / "mixer", 3, 4, 5, &m);
                let opts = (Kind::Float, Device::Cpu);
                (
                    mixer,
                    Tensor::randn([2, 3, 3, 4], opts),
                    Tensor::randn([2, 3, 5], opts),
                    Tensor::randint(4, [2, 3, 3], (Kind::Int64, Device::Cpu)),
                )
            });
        let chosen = q.gather(3, &actions.unsqueeze(-1), false).squeeze_dim(3);
        let values = q.amax(3, false);
        let got = to_vec(&mixer.forward(&chosen, &values, &actions, &states));
        let p = params(&vs);
        let f = |t: &Tensor| to_vec(t).into_iter().map(f64::from).collect::<Vec<_>>();
        let (c, v, s) = (f(&chosen), f(&values), f(&states));
        let u: Vec<usize> = to_vec(&actions).into_iter().map(|x| x as usize).collect();
        for r in 0..6 {
            let want = reference(
                &p,
                "mixer",
                &m,
                z,
                &c[r * 3..r * 3 + 3],
                &v[r * 3..r * 3 + 3],
                &u[r * 3..r * 3 + 3],
                &s[r * 5..r * 5 + 5],
            );
            let tol = 1e-4 * want.abs().max(1.0);
            assert!(
                (f64::from(got[r]) - want).abs() < tol,
                "{layers} {heads}: {} vs {want}",
                got[r]
            );
        }
    }
}

#[test]
fn the_greedy_joint_action_and_only_it_maximises_q_tot() {
    // IGM: for a fixed state, argmax_u Q_tot(s, u) is the agents' own argmaxes, over all 27
    // joint actions of 3 agents with 3 actions; and lambda really depends on u, so the claim
    // is not carried by an additive mixer.
    let (n, a) = (3i64, 3i64);
    let vs = nn::VarStore::new(Device::Cpu);
    let m = model(2, 4);
    let (mixer, q, state) = crate::seeding::with_torch_seed(4, || {
        let mixer = QplexMixer::new(vs.root() / "mixer", n, a, 5, &m);
        let opts = (Kind::Float, Device::Cpu);
        (
            mixer,
            Tensor::randn([6, n, a], opts),
            Tensor::randn([6, 5], opts),
        )
    });
    let joints: Vec<[i64; 3]> = (0..27).map(|k| [k / 9, (k / 3) % 3, k % 3]).collect();
    let u = Tensor::from_slice(&joints.concat()).view([1, 27, n]);
    let mut lambda_spread = 0.0f64;
    for case in 0..6 {
        let qc = q.get(case); // [N, A]
        let u27 = u.squeeze_dim(0);
        let chosen = qc
            .unsqueeze(0)
            .expand([27, n, a], false)
            .gather(2, &u27.unsqueeze(-1), false);
        let values = qc.amax(1, false).unsqueeze(0).expand([27, n], false);
        let s = state.get(case).view([1, 1, 5]).expand([1, 27, 5], false);
        let tot = to_vec(&mixer.forward(
            &chosen.reshape([1, 27, n]),
            &values.reshape([1, 27, n]),
            &u,
            &s,
        ));
        let best = (0..27).max_by(|&i, &j| tot[i].total_cmp(&tot[j])).unwrap();
        let greedy: Vec<i64> = to_vec(&qc.argmax(1, false))
            .into_iter()
            .map(|x| x as i64)
            .collect();
        assert_eq!(joints[best].to_vec(), greedy, "case {case}: Q_tot {tot:?}");
        for (k, &v) in tot.iter().enumerate() {
            assert!(
                k == best || v < tot[best] - 1e-6,
                "case {case}: joint {k} ties the greedy one"
            );
        }
        let sum_v = mixer.forward_values(
            &values.narrow(0, 0, 1).reshape([1, 1, n]),
            &state.get(case).view([1, 1, 5]),
        );
        assert!((f64::from(tot[best]) - sum_v.double_value(&[0, 0])).abs() < 1e-4);
        let l = to_vec(&mixer.lambda(&s.reshape([27, 5]), &u27));
        let (lo, hi) = l
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        assert!(lo > 0.0, "lambda must be positive: {lo}");
        lambda_spread = lambda_spread.max(f64::from(hi - lo));
    }
    assert!(lambda_spread > 1e-3, "lambda ignores the joint action");
}

#[test]
fn the_td_error_reaches_the_chosen_qs_through_w_only_and_never_the_values() {
    // A' is detached, as in the reference: dQ_tot/dQ_i = w_i = (2, 1), not lambda-scaled.
    let (_vs, m) = hand_set(true, true);
    let chosen = row(&[1.0, 3.0], &[1, 1, 2]).set_requires_grad(true);
    let values = row(&[2.0, 3.0], &[1, 1, 2]).set_requires_grad(true);
    let u = Tensor::from_slice(&[1i64, 0]).view([1, 1, 2]);
    let tot = m.forward(&chosen, &values, &u, &row(&[0.3], &[1, 1, 1]));
    tot.sum(Kind::Float).backward();
    let g = to_vec(&chosen.grad());
    assert!(
        (g[0] - 2.0).abs() < 1e-5 && (g[1] - 1.0).abs() < 1e-5,
        "{g:?}"
    );
    assert!(!values.grad().defined() || to_vec(&values.grad()).iter().all(|&x| x == 0.0));
}

//! Weighted QMIX's unit tests: the weights and losses by hand, the learner's terms against
//! their definition, determinism, checkpoints, and a fixed task both Q_tot and Q-hat* learn.

use std::collections::BTreeMap;

use tch::Device;

use super::*;
use crate::agent::tests::{episode, shape};
use crate::tensors::to_vec;

const WEIGHTED: [AlgorithmKind; 2] = [AlgorithmKind::CwQmix, AlgorithmKind::OwQmix];

fn config(kind: AlgorithmKind) -> LearnerConfig {
    let mut c = LearnerConfig::new(kind);
    c.model.rnn_hidden = 8;
    c.model.mixing_embed = 4;
    c.model.hypernet_embed = 8;
    c.model.central_rnn_hidden = 8;
    c.model.central_mixing_embed = 16;
    c
}

fn learner(kind: AlgorithmKind, seed: u64) -> Learner {
    Learner::new(config(kind), shape(), Device::Cpu, seed).unwrap()
}

fn row(v: &[f32]) -> Tensor {
    Tensor::from_slice(v).view([1, -1])
}

fn batch() -> EpisodeBatch {
    let eps: Vec<_> = (0..3).map(|i| episode(3 + i, i as f32)).collect();
    let refs: Vec<_> = eps.iter().collect();
    EpisodeBatch::from_episodes(&refs)
}

/// The central networks' terms for `batch`, on its live rows (all of them unless the batch is
/// longest first).
fn terms_of(
    l: &Learner,
    batch: &EpisodeBatch,
    inputs: &Tensor,
    states: &Tensor,
    qs: &Tensor,
    actions: &Tensor,
) -> Terms {
    let central = l.central.as_ref().expect("a weighted learner");
    let live = LiveRows::of_batch(batch, Device::Cpu);
    central
        .terms(l, batch, inputs, states, qs, actions, &live)
        .0
}

/// Every variable of a store by name, as host values.
fn values(vs: &nn::VarStore) -> BTreeMap<String, Vec<f32>> {
    vs.variables()
        .into_iter()
        .map(|(k, v)| (k, to_vec(&v)))
        .collect()
}

#[test]
fn weights_and_losses_match_hand_computed_values() {
    // Four transitions; the last is padding (mask 0).
    let q_tot = row(&[1.0, 3.0, 2.5, 0.5]);
    let y = row(&[2.0, 2.0, 2.0, 1.0]);
    let q_star = row(&[1.5, 2.5, 3.0, 0.0]);
    let greedy = row(&[0.0, 0.0, 1.0, 0.0]);
    let mask = row(&[1.0, 1.0, 1.0, 0.0]);
    let count = mask.sum(Kind::Float);
    // OW: Q_tot < y at 0 (1 < 2) and 3 (0.5 < 1).
    let ow = weights(Variant::Optimistically, 0.5, &q_tot, &y, &greedy, &q_star);
    assert_eq!(to_vec(&ow), [1.0, 0.5, 0.5, 1.0]);
    // CW: y > Q-hat*(greedy) at 0 (2 > 1.5) and 3 (1 > 0); the greedy joint action at 2.
    let cw = weights(Variant::Centrally, 0.5, &q_tot, &y, &greedy, &q_star);
    assert_eq!(to_vec(&cw), [1.0, 0.5, 1.0, 1.0]);
    // Ties keep alpha: Q_tot = y is no underestimate, y = Q-hat* no improvement.
    let two = row(&[2.0]);
    for v in [Variant::Optimistically, Variant::Centrally] {
        assert_eq!(
            to_vec(&weights(v, 0.1, &two, &two, &row(&[0.0]), &two)),
            [0.1]
        );
    }
    // Masked TD errors -1, 1, 0.5; Q-hat* [2, 2, 1, 9] has errors 0, 0, -1 (padding dropped).
    let central = row(&[2.0, 2.0, 1.0, 9.0]);
    let close = |t: &Tensor, want: f64| {
        let got = t.double_value(&[]);
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    };
    let (q_ow, c_ow) = losses(&q_tot, &central, &y, &ow, &mask, &count);
    close(&q_ow, (1.0 + 0.5 * 1.0 + 0.5 * 0.25) / 3.0);
    close(&c_ow, 1.0 / 3.0);
    let (q_cw, c_cw) = losses(&q_tot, &central, &y, &cw, &mask, &count);
    close(&q_cw, (1.0 + 0.5 * 1.0 + 1.0 * 0.25) / 3.0);
    close(&c_cw, 1.0 / 3.0);
}

#[test]
fn a_hand_made_batch_gets_the_targets_weights_and_loss_of_the_definition() {
    let (n, a) = (2usize, 3usize);
    for kind in WEIGHTED {
        let mut l = learner(kind, 11);
        let mut e1 = episode(4, 0.0);
        let e2 = episode(2, 1.0);
        // Agent 0's action 1 is never available: the greedy joint action must avoid it.
        for (k, av) in e1.avail.iter_mut().enumerate() {
            *av = f32::from(k % (n * a) != 1);
        }
        // Slot 0's greedy actions do not depend on earlier actions: take them, so CW's
        // "taken = greedy" case occurs.
        let probe = EpisodeBatch::from_episodes(&[&e1]);
        let q0 = to_vec(&l.agent_qs(&probe));
        let greedy0 = |agent: usize| {
            (0..a)
                .filter(|&u| e1.avail[agent * a + u] > 0.0)
                .max_by(|&u, &v| q0[agent * a + u].total_cmp(&q0[agent * a + v]))
                .unwrap()
        };
        e1.actions[0] = greedy0(0) as u32;
        e1.actions[1] = greedy0(1) as u32;
        let batch = EpisodeBatch::from_episodes(&[&e1, &e2]);
        let (b, t) = (2usize, batch.max_t);
        let states = l.batch_states(&batch);
        let inputs = l.policy.agent.batch_inputs(&batch);
        let qs = l.agent_qs(&batch);
        let actions = Tensor::from_slice(&batch.actions).view([b as i64, t as i64, n as i64, 1]);
        let c = l.central.as_ref().unwrap();
        let terms = terms_of(&l, &batch, &inputs, &states, &qs, &actions);

        // Greedy joint actions of the online QMIX agents, among available actions.
        let qv = to_vec(&qs);
        let at = |bi: usize, s: usize, ag: usize| ((bi * t + s) * n + ag) * a;
        let greedy = |bi: usize, s: usize, ag: usize| {
            let k = at(bi, s, ag);
            (0..a)
                .filter(|&u| batch.avail[k + u] > 0.0)
                .max_by(|&u, &v| qv[k + u].total_cmp(&qv[k + v]))
                .unwrap()
        };
        // The target Q-hat* at those actions: target central utilities, target central mixer.
        let tq = to_vec(&c.target_agent.forward_seq(&inputs, true));
        let mut utilities = Vec::new();
        for bi in 0..b {
            for s in 0..t {
                for ag in 0..n {
                    utilities.push(tq[at(bi, s, ag) + greedy(bi, s, ag)]);
                }
            }
        }
        let u = Tensor::from_slice(&utilities).view([b as i64, t as i64, n as i64]);
        let q_star = to_vec(&c.target_mixer.forward(&u, &states));

        let chosen = qs
            .narrow(1, 0, t as i64 - 1)
            .gather(3, &actions.narrow(1, 0, t as i64 - 1), false)
            .squeeze_dim(3);
        let q_tot = to_vec(&l.mix(&chosen, &states.narrow(1, 0, t as i64 - 1)));
        let (y, central) = (to_vec(&terms.y), to_vec(&terms.central_tot));
        let (greedy_taken, q_star_greedy) =
            (to_vec(&terms.greedy_taken), to_vec(&terms.q_star_greedy));
        let alpha = l.config.algorithm.wqmix_alpha;
        let (mut qmix, mut central_sq, mut w_sum, mut count) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for bi in 0..b {
            for s in 0..t - 1 {
                let (k, j) = (bi * t + s, bi * (t - 1) + s);
                if batch.filled[k] == 0.0 {
                    // Padding: masked out of every loss, and the learner skips its rows.
                    continue;
                }
                let want_y = batch.rewards[k]
                    + 0.99f32 * (1.0 - batch.terminated[k]) * q_star[bi * t + s + 1];
                assert!((y[j] - want_y).abs() < 1e-5, "{kind:?} y[{j}]");
                assert!((q_star_greedy[j] - q_star[k]).abs() < 1e-5);
                let all_greedy =
                    (0..n).all(|ag| batch.actions[k * n + ag] as usize == greedy(bi, s, ag));
                assert_eq!(greedy_taken[j], f32::from(all_greedy), "{kind:?} slot {j}");
                let full = match kind {
                    AlgorithmKind::OwQmix => q_tot[j] < y[j],
                    _ => all_greedy || y[j] > q_star[k],
                };
                let w = if full { 1.0 } else { alpha };
                let m = f64::from(batch.filled[k]);
                qmix += w * m * f64::from(q_tot[j] - y[j]).powi(2);
                central_sq += m * f64::from(central[j] - y[j]).powi(2);
                w_sum += w * m;
                count += m;
            }
        }
        assert_eq!(greedy_taken[0], 1.0, "slot 0 took the greedy actions");
        let stats = l.train(&batch).unwrap();
        let ws = l.weighted_stats().expect("weighted stats");
        let near = |got: f64, want: f64| (got - want).abs() < 1e-5 * want.abs().max(1.0);
        assert!(near(ws.qmix_loss, qmix / count), "{kind:?}: {ws:?}");
        assert!(
            near(ws.central_loss, central_sq / count),
            "{kind:?}: {ws:?}"
        );
        assert!(near(ws.weight_mean, w_sum / count), "{kind:?}: {ws:?}");
        assert!(
            near(stats.loss, (qmix + central_sq) / count),
            "{kind:?}: {stats:?}"
        );
    }
}

#[test]
fn an_update_moves_qmix_and_central_networks_and_targets_copy_all_on_schedule() {
    for kind in WEIGHTED {
        let mut l = learner(kind, 3);
        let (before, target_before) = (values(&l.vs), values(&l.target_vs));
        assert_eq!(before, target_before, "targets start as copies");
        l.train(&batch()).unwrap();
        let after = values(&l.vs);
        for prefix in ["agent.", "mixer.", "central_agent.", "central_mixer."] {
            assert!(
                after
                    .iter()
                    .any(|(k, v)| k.starts_with(prefix) && before[k] != *v),
                "{kind:?}: no `{prefix}` parameter moved"
            );
        }
        assert_eq!(values(&l.target_vs), target_before, "targets wait");
        assert!(l.maybe_update_targets(200).unwrap());
        assert_eq!(
            values(&l.target_vs),
            after,
            "{kind:?}: the copy covers Q-hat*"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_updates_and_another_seed_does_not() {
    // libtorch's thread count is process-global and other tests set it to 1: a run that
    // starts on the default and finishes on 1 thread reduces in another order.
    crate::init_torch_threads();
    for kind in WEIGHTED {
        let run = |seed: u64| {
            let mut l = learner(kind, seed);
            let b = batch();
            let stats: Vec<_> = (0..4)
                .map(|_| (l.train(&b).unwrap(), l.weighted_stats()))
                .collect();
            (stats, values(&l.vs))
        };
        let (a, again, other) = (run(5), run(5), run(6));
        assert_eq!(a, again, "{kind:?}: same seed, different run");
        assert_ne!(a.0, other.0, "{kind:?}: the seed changes nothing");
    }
}

#[test]
fn checkpoint_round_trip_restores_central_networks_targets_and_optimizer() {
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    for kind in WEIGHTED {
        let dir = tempfile::tempdir().unwrap();
        let b = batch();
        let mut a = learner(kind, 7);
        a.train(&b).unwrap();
        a.maybe_update_targets(200).unwrap();
        // Online and target differ at the save.
        a.train(&b).unwrap();
        a.save(dir.path()).unwrap();
        // Another seed, so only the load can make its central networks equal a's.
        let mut c = learner(kind, 9);
        c.train(&EpisodeBatch::from_episodes(&[&episode(2, 4.0)]))
            .unwrap();
        c.load(dir.path()).unwrap();
        assert_eq!(values(&a.vs), values(&c.vs));
        assert_eq!(values(&a.target_vs), values(&c.target_vs));
        let (sa, sc) = (a.train(&b).unwrap(), c.train(&b).unwrap());
        assert_eq!(sa, sc, "{kind:?}");
        assert_eq!(a.weighted_stats(), c.weighted_stats());
        assert_eq!(
            values(&a.vs),
            values(&c.vs),
            "{kind:?}: optimizer state differs"
        );
    }
}

#[test]
fn parameter_count_covers_the_central_networks_and_qmix_starts_as_qmix() {
    let all = [
        AlgorithmKind::Qmix,
        AlgorithmKind::Vdn,
        AlgorithmKind::CwQmix,
        AlgorithmKind::OwQmix,
        AlgorithmKind::Qplex,
    ];
    for kind in all {
        let l = learner(kind, 1);
        let numel: i64 = l.vs.variables().values().map(|v| v.numel() as i64).sum();
        assert_eq!(l.config.parameter_count(&l.shape), numel as u64, "{kind:?}");
        assert_eq!(l.weighted_stats(), None);
    }
    // The acting agents and the QMIX mixer start as a QMIX learner's of the same seed.
    let qmix = values(&learner(AlgorithmKind::Qmix, 1).vs);
    for kind in WEIGHTED {
        let w = values(&learner(kind, 1).vs);
        for (name, v) in &qmix {
            assert_eq!(w.get(name), Some(v), "{kind:?}: {name}");
        }
        assert!(w.keys().any(|k| k.starts_with("central_mixer.net.6")));
    }
}

#[test]
fn fused_and_per_step_central_gru_give_the_same_update() {
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    for kind in WEIGHTED {
        let run = |fused: bool| {
            let mut c = config(kind);
            c.model.fused_gru = fused;
            let mut l = Learner::new(c, shape(), Device::Cpu, 2).unwrap();
            let stats = l.train(&batch()).unwrap();
            (stats, l.weighted_stats().unwrap(), values(&l.vs))
        };
        let ((s1, w1, v1), (s2, w2, v2)) = (run(true), run(false));
        assert!((s1.loss - s2.loss).abs() < 1e-5, "{s1:?} vs {s2:?}");
        assert!(
            (s1.grad_norm - s2.grad_norm).abs() < 1e-4,
            "{s1:?} vs {s2:?}"
        );
        assert!((w1.central_loss - w2.central_loss).abs() < 1e-5);
        for (name, a) in &v1 {
            let d = a
                .iter()
                .zip(&v2[name])
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(d < 1e-5, "{kind:?} {name}: the steps differ by {d}");
        }
    }
}

#[test]
fn q_tot_and_q_star_converge_to_the_discounted_return_on_a_fixed_task() {
    // As the QMIX test: 5 steps of reward 1, one available action, so every consistent value
    // at slot t is sum_{k<5-t} gamma^k, for the weighted Q_tot and for Q-hat* alike (with one
    // action CW's weights are all 1; OW's are not). A third of the QMIX test's updates, with
    // targets copied four times as often, to keep the test short.
    for kind in WEIGHTED {
        let mut c = config(kind);
        c.algorithm.target_update_episodes = 50;
        c.model.rnn_hidden = 16;
        c.model.mixing_embed = 8;
        c.model.hypernet_embed = 16;
        c.model.central_rnn_hidden = 16;
        c.model.central_mixing_embed = 32;
        let mut l = Learner::new(c, shape(), Device::Cpu, 3).unwrap();
        let eps: Vec<_> = (0..8)
            .map(|i| {
                let mut e = episode(5, i as f32);
                e.rewards.iter_mut().for_each(|r| *r = 1.0);
                e.actions.iter_mut().for_each(|a| *a = 0);
                e.avail
                    .iter_mut()
                    .enumerate()
                    .for_each(|(k, a)| *a = f32::from(k % 3 == 0));
                e
            })
            .collect();
        let refs: Vec<_> = eps.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        for update in 0..500u64 {
            l.train(&batch).unwrap();
            l.maybe_update_targets(update).unwrap();
        }
        let states = l.batch_states(&batch);
        let inputs = l.policy.agent.batch_inputs(&batch);
        let qs = l.agent_qs(&batch);
        let actions = Tensor::from_slice(&batch.actions).view([8, 6, 2, 1]);
        let chosen = qs
            .narrow(1, 0, 5)
            .gather(3, &actions.narrow(1, 0, 5), false)
            .squeeze_dim(3);
        let q_tot = to_vec(&l.mix(&chosen, &states.narrow(1, 0, 5)));
        let terms = terms_of(&l, &batch, &inputs, &states, &qs, &actions);
        let q_star = to_vec(&terms.central_tot);
        let gamma: f32 = 0.99;
        for (what, q) in [("Q_tot", &q_tot), ("Q-hat*", &q_star)] {
            for slot in 0..5 {
                let want: f32 = (0..5 - slot).map(|k| gamma.powi(k as i32)).sum();
                let got: Vec<f32> = (0..8).map(|e| q[e * 5 + slot]).collect();
                let mean = got.iter().sum::<f32>() / 8.0;
                let worst = got.iter().map(|q| (q - want).abs()).fold(0.0, f32::max);
                assert!(
                    (mean - want).abs() < 0.25 && worst < 0.5,
                    "{kind:?} slot {slot}: {what} {got:?} vs return {want}"
                );
            }
        }
    }
}

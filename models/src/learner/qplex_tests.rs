//! QPLEX learner tests: one update's targets and loss against the formula evaluated by hand
//! (loop by loop, from the online and target parameters), parameter counts, checkpoints, and a
//! fixed task whose Q_tot must reach the discounted return.

use tch::{Device, Tensor};

use iie_framework::episode::EpisodeBatch;

use super::super::Learner;
use crate::agent::tests::{episode, shape};
use crate::config::{AlgorithmKind, LearnerConfig, TargetKind};
use crate::mixer::qplex::tests::{params, reference, Sizes};
use crate::tensors::to_vec;

fn config() -> LearnerConfig {
    let mut c = LearnerConfig::new(AlgorithmKind::Qplex);
    c.model.rnn_hidden = 8;
    c.model.hypernet_embed = 5;
    c.model.qplex_adv_hypernet_embed = 6;
    c.model.qplex_num_kernel = 2;
    c
}

#[test]
fn an_update_has_the_targets_and_loss_of_the_definition() {
    let (n, a) = (2usize, 3usize);
    for targets in [TargetKind::OneStep, TargetKind::TdLambda] {
        let mut c = config();
        c.algorithm.targets = targets;
        let mut l = Learner::new(c, shape(), Device::Cpu, 11).unwrap();
        let mut e1 = episode(4, 0.0);
        // Agent 0's action 1 is never available: V_i and the greedy u' must avoid it.
        for (k, av) in e1.avail.iter_mut().enumerate() {
            *av = f32::from(k % (n * a) != 1);
        }
        e1.actions
            .iter_mut()
            .step_by(n)
            .for_each(|u| *u = 2 * (*u / 2));
        let batch = EpisodeBatch::from_episodes(&[&e1, &episode(2, 1.0)]);
        // One update, then the target agent tilted towards an action the online agent 0 does
        // not pick at slot 0, so double Q's u' (online) and the targets' own greedy actions
        // differ there (a fixed tilt: libtorch's global RNG is shared with parallel tests).
        l.train(&batch).unwrap();
        let q0 = to_vec(&l.agent_qs(&batch));
        let online0 = if q0[0] >= q0[2] { 0 } else { 2 };
        let mut tilt = [0f32; 3];
        tilt[2 - online0] = 10.0;
        tch::no_grad(|| {
            let mut bias = l.target_vs.variables()["agent.fc2.bias"].shallow_clone();
            let _ = bias.g_add_(&Tensor::from_slice(&tilt));
        });
        let (b, t) = (2usize, batch.max_t);
        let qs = to_vec(&l.agent_qs(&batch));
        let tq = to_vec(&l.target_agent_qs(&batch));
        let (online, target) = (params(&l.vs), params(&l.target_vs));
        let m = l.config.model.clone();
        let z = Sizes { n, a };
        let at = |bi: usize, s: usize, ag: usize| ((bi * t + s) * n + ag) * a;
        let avail = |k: usize| batch.avail[k] > 0.0;
        // Per slot: the online greedy actions, then each network's Q_tot.
        let mut target_tot = vec![0f32; b * t];
        let mut online_tot = vec![0f64; b * t];
        let mut double_q_matters = false;
        for bi in 0..b {
            for s in 0..t {
                let best = |q: &[f32], ag: usize| {
                    let k = at(bi, s, ag);
                    (0..a)
                        .filter(|&u| avail(k + u))
                        .max_by(|&u, &v| q[k + u].total_cmp(&q[k + v]))
                        .unwrap()
                };
                let g: Vec<usize> = (0..n).map(|ag| best(&qs, ag)).collect();
                double_q_matters |= (0..n).any(|ag| g[ag] != best(&tq, ag));
                let taken: Vec<usize> = (0..n)
                    .map(|ag| batch.actions[(bi * t + s) * n + ag] as usize)
                    .collect();
                let of = |q: &[f32], u: &[usize]| -> Vec<f64> {
                    (0..n)
                        .map(|ag| f64::from(q[at(bi, s, ag) + u[ag]]))
                        .collect()
                };
                let max_of = |q: &[f32]| -> Vec<f64> {
                    let own: Vec<usize> = (0..n).map(|ag| best(q, ag)).collect();
                    of(q, &own)
                };
                let k = bi * t + s;
                let state: Vec<f64> = batch.state[k * 4..k * 4 + 4]
                    .iter()
                    .map(|&x| f64::from(x))
                    .collect();
                target_tot[k] = reference(
                    &target,
                    "mixer",
                    &m,
                    z,
                    &of(&tq, &g),
                    &max_of(&tq),
                    &g,
                    &state,
                ) as f32;
                online_tot[k] = reference(
                    &online,
                    "mixer",
                    &m,
                    z,
                    &of(&qs, &taken),
                    &max_of(&qs),
                    &taken,
                    &state,
                );
            }
        }
        assert!(
            double_q_matters,
            "online and target agents agree everywhere"
        );
        let y = match targets {
            TargetKind::OneStep => (0..b)
                .flat_map(|bi| {
                    let tt = &target_tot;
                    let batch = &batch;
                    (0..t - 1).map(move |s| {
                        let k = bi * t + s;
                        batch.rewards[k] + 0.99 * (1.0 - batch.terminated[k]) * tt[k + 1]
                    })
                })
                .collect::<Vec<f32>>(),
            TargetKind::TdLambda => crate::targets::td_lambda(
                &batch.rewards,
                &batch.terminated,
                &batch.filled,
                &target_tot,
                b,
                t,
                0.99,
                0.6,
            ),
        };
        let (mut sq, mut ys, mut qsum, mut count) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for bi in 0..b {
            for s in 0..t - 1 {
                let (k, j) = (bi * t + s, bi * (t - 1) + s);
                let mk = f64::from(batch.filled[k]);
                sq += mk * (online_tot[k] - f64::from(y[j])).powi(2);
                ys += mk * f64::from(y[j]);
                qsum += mk * online_tot[k];
                count += mk;
            }
        }
        let stats = l.train(&batch).unwrap();
        let near = |got: f64, want: f64| (got - want).abs() < 1e-4 * want.abs().max(1.0);
        assert!(
            near(stats.loss, 0.5 * sq / count),
            "{targets:?}: {stats:?} vs {}",
            0.5 * sq / count
        );
        assert!(
            near(stats.target_mean, ys / count),
            "{targets:?}: {stats:?}"
        );
        assert!(
            near(stats.q_taken_mean, qsum / count),
            "{targets:?}: {stats:?}"
        );
    }
}

#[test]
fn parameter_count_covers_every_extractor_depth() {
    for layers in 1..=3 {
        let mut c = config();
        c.model.qplex_adv_hypernet_layers = layers;
        let l = Learner::new(c, shape(), Device::Cpu, 1).unwrap();
        let numel: i64 = l.vs.variables().values().map(|v| v.numel() as i64).sum();
        assert_eq!(
            l.config.parameter_count(&l.shape),
            numel as u64,
            "{layers} layers"
        );
    }
}

#[test]
fn checkpoint_round_trip_restores_identical_updates() {
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    let dir = tempfile::tempdir().unwrap();
    let eps: Vec<_> = (0..3).map(|i| episode(4, i as f32)).collect();
    let refs: Vec<_> = eps.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    let mut a = Learner::new(config(), shape(), Device::Cpu, 7).unwrap();
    a.train(&batch).unwrap();
    a.maybe_update_targets(200).unwrap();
    a.train(&batch).unwrap();
    a.save(dir.path()).unwrap();
    let mut b = Learner::new(config(), shape(), Device::Cpu, 9).unwrap();
    b.train(&EpisodeBatch::from_episodes(&[&eps[0]])).unwrap();
    b.load(dir.path()).unwrap();
    assert_eq!(params(&a.vs), params(&b.vs));
    assert_eq!(params(&a.target_vs), params(&b.target_vs));
    assert_eq!(a.train(&batch).unwrap(), b.train(&batch).unwrap());
    assert_eq!(params(&a.vs), params(&b.vs), "optimizer state differs");
}

#[test]
fn q_tot_converges_to_the_discounted_return_on_a_fixed_task() {
    // As the QMIX test: 5 steps of reward 1, one available action, so Q_tot at slot t must
    // reach sum_{k<5-t} gamma^k (here every A_i is 0: this checks QPLEX's V part, targets and
    // bootstrap; the hand-made batch above checks lambda and A_i).
    let mut c = config();
    c.algorithm.target_update_episodes = 50;
    c.model.rnn_hidden = 16;
    c.model.hypernet_embed = 16;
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
    let qs = l.agent_qs(&batch);
    let actions = Tensor::from_slice(&batch.actions).view([8, 6, 2, 1]);
    let unavailable = Tensor::from_slice(&batch.avail).view([8, 6, 2, 3]).eq(0.0);
    let q_tot = to_vec(&Learner::mixed(
        &l.mixer,
        &qs,
        &actions,
        &unavailable,
        &states,
        None,
    ));
    let gamma: f32 = 0.99;
    for slot in 0..5 {
        let want: f32 = (0..5 - slot).map(|k| gamma.powi(k as i32)).sum();
        let got: Vec<f32> = (0..8).map(|e| q_tot[e * 6 + slot]).collect();
        let mean = got.iter().sum::<f32>() / 8.0;
        let worst = got.iter().map(|q| (q - want).abs()).fold(0.0, f32::max);
        assert!(
            (mean - want).abs() < 0.25 && worst < 0.5,
            "slot {slot}: Q_tot {got:?} vs return {want}"
        );
    }
}

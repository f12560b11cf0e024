//! The learner's unit tests (QMIX / VDN; weighted QMIX's are in `weighted_tests.rs`).

use super::*;
use crate::agent::tests::{episode, shape};
use crate::config::{AlgorithmKind, TargetKind, Truncation};
use crate::tensors::to_vec;

fn learner(kind: AlgorithmKind) -> Learner {
    let mut c = LearnerConfig::new(kind);
    c.model.rnn_hidden = 8;
    c.model.mixing_embed = 4;
    c.model.hypernet_embed = 8;
    Learner::new(c, shape(), Device::Cpu, 7).unwrap()
}

/// The learner's TD targets and loss mask for `batch`, as `train` computes them.
fn targets_and_mask(l: &Learner, batch: &EpisodeBatch) -> (Tensor, Tensor) {
    let states = l.batch_states(batch);
    let inputs = l.policy.agent.batch_inputs(batch);
    let qs = l.agent_qs(batch);
    let live = LiveRows::of_batch(batch, Device::Cpu);
    let target_qs = l.target_agent_qs_from(&inputs, &live);
    l.targets(batch, &target_qs, &states, &qs, &live)
}

#[test]
fn padding_does_not_change_the_loss() {
    // The same episode alone, and padded next to a longer one: the padded slots of the
    // short episode must not contribute, so its per-step loss terms are unchanged.
    let l = learner(AlgorithmKind::Qmix);
    let short = episode(2, 0.0);
    let long = episode(5, 1.0);
    let alone = EpisodeBatch::from_episodes(&[&short]);
    // Longest first, as `train` orders a batch, so that the live-rows path runs.
    let padded = EpisodeBatch::from_episodes(&[&long, &short]);
    let terms = |batch: &EpisodeBatch| {
        let (y, mask) = targets_and_mask(&l, batch);
        let row = if batch.batch_size == 1 { 0 } else { 1 };
        to_vec(&(y * mask).get(row))
    };
    let a = terms(&alone);
    let p = terms(&padded);
    assert_eq!(a.len(), 2);
    assert!(p[2..].iter().all(|&v| v == 0.0), "padding leaked: {p:?}");
    for (x, y) in a.iter().zip(&p) {
        assert!((x - y).abs() < 1e-5, "{a:?} vs {p:?}");
    }
}

#[test]
fn live_rows_and_the_per_step_gru_give_the_same_gradients_on_mixed_lengths() {
    // The fused path sorts the batch longest first and computes only the slots episodes have;
    // the per-step (pymarl GRUCell) path computes every padded slot. One update from the same
    // start must agree: the loss and every parameter's gradient.
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    let mut eps: Vec<_> = [2, 5, 1, 4, 5]
        .iter()
        .enumerate()
        .map(|(i, &len)| episode(len, i as f32))
        .collect();
    // Episode 3 is truncated, not terminated, before the longest: TD(lambda) bootstraps it.
    eps[3].terminated.iter_mut().for_each(|t| *t = false);
    let refs: Vec<_> = eps.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    let cases = [
        (AlgorithmKind::Qmix, TargetKind::OneStep),
        (AlgorithmKind::Qmix, TargetKind::TdLambda),
        (AlgorithmKind::Vdn, TargetKind::OneStep),
        (AlgorithmKind::Qplex, TargetKind::TdLambda),
    ];
    for (kind, targets) in cases {
        let run = |fused: bool| {
            let mut c = LearnerConfig::new(kind);
            c.model.rnn_hidden = 8;
            c.model.mixing_embed = 4;
            c.model.hypernet_embed = 8;
            c.model.fused_gru = fused;
            c.algorithm.targets = targets;
            let mut l = Learner::new(c, shape(), Device::Cpu, 7).unwrap();
            let stats = l.train(&batch).unwrap();
            // The gradients themselves: a first adaptive step is nearly their signs alone.
            let grads: Vec<(String, Vec<f32>)> =
                l.vs.variables()
                    .into_iter()
                    .map(|(k, v)| (k, to_vec(&v.grad().view([-1]))))
                    .collect();
            (stats, grads)
        };
        let ((s1, g1), (s2, g2)) = (run(true), run(false));
        assert!(
            (s1.loss - s2.loss).abs() < 1e-5,
            "{kind:?} {targets:?}: {s1:?} vs {s2:?}"
        );
        assert!(
            g1.iter().all(|(_, g)| g.iter().any(|x| x.abs() > 1e-7)),
            "{kind:?}: every parameter has a gradient after the update"
        );
        let g2: std::collections::HashMap<_, _> = g2.into_iter().collect();
        for (name, a) in &g1 {
            let b = &g2[name];
            let scale = b.iter().fold(1e-3f32, |m, x| m.max(x.abs()));
            let d = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(
                d < 1e-4 * scale,
                "{kind:?} {targets:?} {name}: gradients differ by {d} (scale {scale})"
            );
        }
    }
}

#[test]
fn masking_imagined_steps_drops_exactly_them_from_the_loss() {
    let mut l = learner(AlgorithmKind::Qmix);
    let mut e = episode(5, 1.0);
    e.imagined[..2].iter_mut().for_each(|i| *i = true);
    let batch = EpisodeBatch::from_episodes(&[&e]);
    let mask_of = |l: &Learner| {
        let states = l.batch_states(&batch);
        let inputs = l.policy.agent.batch_inputs(&batch);
        let qs = l.agent_qs(&batch);
        let live = LiveRows::of_batch(&batch, Device::Cpu);
        let target_qs = l.target_agent_qs_from(&inputs, &live);
        to_vec(&l.targets(&batch, &target_qs, &states, &qs, &live).1)
    };
    assert_eq!(mask_of(&l), vec![1.0; 5], "imagined steps train by default");
    l.mask_imagined = true;
    assert_eq!(mask_of(&l), vec![0.0, 0.0, 1.0, 1.0, 1.0]);
}

#[test]
fn training_reduces_loss_on_a_fixed_batch_and_targets_update_on_schedule() {
    let kinds = [
        AlgorithmKind::Qmix,
        AlgorithmKind::Vdn,
        AlgorithmKind::CwQmix,
        AlgorithmKind::OwQmix,
        AlgorithmKind::Qplex,
    ];
    for kind in kinds {
        let mut l = learner(kind);
        let eps: Vec<_> = (0..4).map(|i| episode(3 + i, i as f32)).collect();
        let refs: Vec<_> = eps.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        let first = l.train(&batch).unwrap();
        let mut last = first;
        for _ in 0..60 {
            last = l.train(&batch).unwrap();
        }
        assert!(last.loss < first.loss, "{kind:?}: {first:?} -> {last:?}");
        assert!(first.grad_norm > 0.0);
        assert!(!l.maybe_update_targets(199).unwrap());
        assert!(l.maybe_update_targets(200).unwrap());
        assert!(!l.maybe_update_targets(300).unwrap());
    }
}

#[test]
fn a_non_finite_parameter_stops_training_and_is_named() {
    let mut l = learner(AlgorithmKind::Qmix);
    assert_eq!(l.first_non_finite_parameter(), None);
    let batch = EpisodeBatch::from_episodes(&[&episode(4, 1.0)]);
    l.train(&batch).unwrap();
    let (name, t) =
        l.vs.variables()
            .into_iter()
            .find(|(k, _)| k.contains("mixer"))
            .unwrap();
    tch::no_grad(|| {
        let _ = t.get(0).fill_(f64::NAN);
    });
    let err = l.train(&batch).unwrap_err().to_string();
    assert!(err.contains("update 2"), "{err}");
    assert!(err.contains("not finite"), "{err}");
    // A NaN weight poisons the loss first, before any step is taken.
    assert!(err.contains("TD loss") || err.contains(&name), "{err}");
    assert_eq!(l.counters.updates, 1, "the failed update is not counted");
}

#[test]
fn a_huge_learning_rate_is_caught_at_the_first_non_finite_value() {
    let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
    c.model.rnn_hidden = 8;
    c.model.mixing_embed = 4;
    c.model.hypernet_embed = 8;
    c.algorithm.lr = 1e30;
    let mut l = Learner::new(c, shape(), Device::Cpu, 7).unwrap();
    let batch = EpisodeBatch::from_episodes(&[&episode(4, 1.0), &episode(3, 2.0)]);
    let failed = (0..50).map(|_| l.train(&batch)).find_map(|r| r.err());
    let err = failed
        .expect("lr = 1e30 must blow up within 50 updates")
        .to_string();
    assert!(err.contains("not finite"), "{err}");
}

#[test]
fn sizes_that_cannot_fit_in_memory_are_refused_before_allocating() {
    let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
    c.model.rnn_hidden = crate::config::MAX_WIDTH;
    c.model.hypernet_embed = crate::config::MAX_WIDTH;
    c.model.mixing_embed = crate::config::MAX_WIDTH;
    let err = Learner::new(c, shape(), Device::Cpu, 7)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("model.rnn_hidden") && err.contains("GiB"),
        "{err}"
    );
    // Weighted QMIX's central networks count, and the message names their sizes.
    let mut c = LearnerConfig::new(AlgorithmKind::CwQmix);
    c.model.central_rnn_hidden = crate::config::MAX_WIDTH;
    c.model.central_mixing_embed = crate::config::MAX_WIDTH;
    let err = Learner::new(c, shape(), Device::Cpu, 7)
        .unwrap_err()
        .to_string();
    assert!(err.contains("model.central_mixing_embed 65536"), "{err}");
}

#[test]
fn checkpoint_round_trip_restores_identical_updates() {
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    let dir = std::env::temp_dir().join(format!("iie-models-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let eps: Vec<_> = (0..3).map(|i| episode(4, i as f32)).collect();
    let refs: Vec<_> = eps.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    let mut a = learner(AlgorithmKind::Qmix);
    a.train(&batch).unwrap();
    a.save(&dir).unwrap();
    let mut b = learner(AlgorithmKind::Qmix);
    // Move b away from a first so the load must do the work.
    b.train(&EpisodeBatch::from_episodes(&[&eps[0]])).unwrap();
    b.load(&dir).unwrap();
    let (sa, sb) = (a.train(&batch).unwrap(), b.train(&batch).unwrap());
    assert_eq!(sa, sb);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn q_tot_converges_to_the_discounted_return_on_a_fixed_task() {
    // Every episode: 5 steps, reward 1 each, terminated at the end, one available action.
    // The only consistent Q_tot at slot t is sum_{k<5-t} gamma^k; an overestimating learner
    // (wrong bootstrap, masking, or optimizer) drifts above it.
    let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
    c.model.rnn_hidden = 16;
    c.model.mixing_embed = 8;
    c.model.hypernet_embed = 16;
    let mut l = Learner::new(c, shape(), Device::Cpu, 3).unwrap();
    let eps: Vec<_> = (0..8)
        .map(|i| {
            let mut e = episode(5, i as f32);
            e.rewards.iter_mut().for_each(|r| *r = 1.0);
            e.actions.iter_mut().for_each(|a| *a = 0);
            // Only action 0 exists, so no untried action can be bootstrapped from.
            e.avail
                .iter_mut()
                .enumerate()
                .for_each(|(k, a)| *a = f32::from(k % 3 == 0));
            e
        })
        .collect();
    let refs: Vec<_> = eps.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    for update in 0..1500u64 {
        l.train(&batch).unwrap();
        l.maybe_update_targets(update).unwrap();
    }
    let states = l.batch_states(&batch);
    let qs = l.agent_qs(&batch);
    let actions = Tensor::from_slice(&batch.actions).view([8, 6, 2, 1]);
    let chosen = qs.gather(3, &actions, false).squeeze_dim(3);
    let q_tot = to_vec(&l.mix(&chosen, &states));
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

#[test]
fn truncation_terminal_zeroes_only_a_truncated_episodes_last_bootstrap() {
    // A truncated episode (nothing terminated) and a terminated one: with `terminal`, the
    // truncated one's last target is its reward alone; everything else is unchanged.
    let mut cut = episode(3, 0.5);
    cut.terminated.iter_mut().for_each(|t| *t = false);
    let ended = episode(4, 1.0);
    let batch = EpisodeBatch::from_episodes(&[&ended, &cut]);
    let targets = |truncation: Truncation| {
        let mut c = LearnerConfig::new(AlgorithmKind::Qmix);
        c.model.rnn_hidden = 8;
        c.model.mixing_embed = 4;
        c.model.hypernet_embed = 8;
        c.algorithm.truncation = truncation;
        let l = Learner::new(c, shape(), Device::Cpu, 7).unwrap();
        to_vec(&targets_and_mask(&l, &batch).0)
    };
    let (boot, term) = (
        targets(Truncation::Bootstrap),
        targets(Truncation::Terminal),
    );
    let t = batch.max_t - 1; // targets per row
    let last = t + cut.len() - 1; // row 1's last transition
    assert_eq!(
        term[last],
        cut.rewards[cut.len() - 1],
        "no bootstrap at the limit"
    );
    assert!(
        (boot[last] - term[last]).abs() > 1e-6,
        "bootstrap adds gamma * Q'"
    );
    for k in (0..2 * t).filter(|&k| k != last) {
        assert_eq!(boot[k], term[k], "slot {k} changed");
    }
}

use iie_framework::iie::{Imagine, InitializeSource};
use iie_framework::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::iie::imagination::tests::{env, model, segments, small};
use crate::iie::imaginer::{Imaginer, TrainSchedule};
use crate::iie::prompt_generator::PromptGenerator;

fn values(model: &ImaginationModel) -> Vec<f32> {
    let mut vars: Vec<(String, Tensor)> = model.var_store().variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars.iter()
        .flat_map(|(_, t)| crate::tensors::to_vec(t))
        .collect()
}

fn job(segs: &[Segment], seed: u64) -> TrainJob {
    TrainJob {
        segments: segs.to_vec(),
        held_out: 2,
        epochs: 2,
        batch_size: 3,
        seed,
    }
}

#[test]
fn buckets_group_segments_of_similar_length() {
    let (_, _, segs) = segments(6, 2);
    let buckets = length_buckets(&segs, 4);
    assert_eq!(buckets.iter().map(Vec::len).sum::<usize>(), segs.len());
    assert!(buckets[..buckets.len() - 1].iter().all(|b| b.len() == 4));
    let lens: Vec<Vec<usize>> = buckets
        .iter()
        .map(|b| b.iter().map(|&i| segs[i].episode.len()).collect())
        .collect();
    for pair in lens.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        assert!(
            a.iter().max() <= b.iter().min(),
            "sorted by length: {lens:?}"
        );
    }
}

/// The hand-over protocol: a job's weights reach the rollout copy only at the next
/// submission, and a background trainer gives bit-identical weights and reports to an inline
/// one.
#[test]
fn background_and_inline_training_hand_over_the_same_weights_at_the_same_points() {
    tch::set_num_threads(1);
    let (shape, space, segs) = segments(8, 3);
    let base = model(shape, space, small());
    let initial = values(&base);
    let mut runs = Vec::new();
    for background in [false, true] {
        let mut rollout = base.twin().unwrap();
        let mut trainer = GptTrainer::new(base.twin().unwrap(), background).unwrap();
        let mut seen = Vec::new();
        for round in 0..3 {
            let handed = trainer
                .submit(job(&segs[round..round + 5], round as u64))
                .unwrap();
            assert_eq!(handed.is_some(), round > 0);
            if let Some(staged) = handed {
                apply_weights(&mut rollout, &staged.weights).unwrap();
                seen.push(staged.report);
            }
            if round == 0 {
                assert_eq!(
                    values(&rollout),
                    initial,
                    "no weights before the next submit"
                );
            }
            let mut snapshot = values(&rollout);
            snapshot.truncate(64);
            runs.push((background, round, snapshot));
        }
        assert!(trainer.pending());
        let tmp = tempfile::tempdir().unwrap();
        let awaiting = trainer.save(tmp.path(), "m").unwrap();
        assert!(
            awaiting.is_some(),
            "the third job's report waits for its hand-over"
        );
        let reports = seen;
        assert_eq!(reports.len(), 2);
        // 5 segments in batches of 3: 2 steps an epoch, 2 epochs; 2 held out
        assert_eq!((reports[0].steps, reports[0].segment_passes), (4, 10));
        assert!(reports[0].held_out.is_some());
        runs.push((background, 99, values(&rollout)));
    }
    let (inline, threaded): (Vec<_>, Vec<_>) = runs.into_iter().partition(|r| !r.0);
    for (a, b) in inline.iter().zip(&threaded) {
        assert_eq!(a.1, b.1);
        assert_eq!(
            a.2, b.2,
            "round {}: background training changed the weights",
            a.1
        );
    }
    assert_ne!(
        inline.last().unwrap().2,
        initial,
        "training moved the weights"
    );
}

#[test]
fn a_saved_trainer_resumes_with_its_hand_over_still_pending() {
    tch::set_num_threads(1);
    let (shape, space, segs) = segments(6, 4);
    let base = model(shape, space, small());
    let tmp = tempfile::tempdir().unwrap();
    let mut a = GptTrainer::new(base.twin().unwrap(), true).unwrap();
    a.submit(job(&segs[..4], 1)).unwrap();
    let report = a.save(tmp.path(), "m").unwrap();
    // continue the original and a restored copy with the same next job
    let mut b = GptTrainer::new(base.twin().unwrap(), false).unwrap();
    b.load(tmp.path(), "m", report).unwrap();
    assert!(b.pending());
    let next = job(&segs[2..6], 2);
    let (ha, hb) = (
        a.submit(next.clone()).unwrap().unwrap(),
        b.submit(next).unwrap().unwrap(),
    );
    assert_eq!(ha.report, hb.report);
    let (mut ma, mut mb) = (base.twin().unwrap(), base.twin().unwrap());
    apply_weights(&mut ma, &ha.weights).unwrap();
    apply_weights(&mut mb, &hb.weights).unwrap();
    assert_eq!(values(&ma), values(&mb));
    let (ha, hb) = (
        a.submit(job(&segs[..3], 3)).unwrap().unwrap(),
        b.submit(job(&segs[..3], 3)).unwrap().unwrap(),
    );
    assert_eq!(ha.report, hb.report, "the optimizer state came back too");
}

#[test]
fn restore_starts_from_the_retrieved_real_segment_and_skips_the_gpt() {
    tch::set_num_threads(1);
    let (shape, space, segs) = segments(8, 6);
    let generator =
        PromptGenerator::new(shape.state_dim, space, Default::default(), tch::Device::Cpu).unwrap();
    let mut im = Imaginer::new(generator, model(shape, space, small()), 64, false).unwrap();
    im.source = InitializeSource::Restore;
    let schedule = TrainSchedule {
        epochs: 1,
        replay_segments: 2,
        batch_size: 4,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (loss, handed) = im.train_after_episode(&segs, &schedule, &mut rng).unwrap();
    assert!(loss.is_finite() && handed.is_none() && !im.trainer.pending());
    let mut e = env();
    e.reset(3).unwrap();
    for _ in 0..10 {
        let prefix = im
            .imagine(e.state(), e.obs(), e.avail_actions(), &mut rng)
            .unwrap();
        assert!(
            segs.iter().any(|s| s.episode == prefix),
            "the prefix is a stored real segment"
        );
    }
    let st = im.take_stats();
    assert_eq!((st.prompts, st.retrievals), (10, 10));
}

#[test]
fn a_non_finite_imagination_loss_stops_training_instead_of_spreading() {
    tch::set_num_threads(1);
    let (shape, space, mut segs) = segments(4, 8);
    // A NaN reward (what a broken env would feed the store) makes the reward loss NaN.
    segs[0].episode.rewards[0] = f32::NAN;
    let generator =
        PromptGenerator::new(shape.state_dim, space, Default::default(), tch::Device::Cpu).unwrap();
    let mut im = Imaginer::new(generator, model(shape, space, small()), 64, false).unwrap();
    let schedule = TrainSchedule {
        epochs: 1,
        replay_segments: 0,
        batch_size: 64,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // The job runs when submitted; its report is checked when it is handed over.
    let first = im.train_after_episode(&segs, &schedule, &mut rng);
    let second = first.and_then(|_| im.train_after_episode(&segs[1..], &schedule, &mut rng));
    let err = second
        .expect_err("a NaN loss must stop training")
        .to_string();
    assert!(
        err.contains("imagination model's loss") && err.contains("not finite"),
        "{err}"
    );
}

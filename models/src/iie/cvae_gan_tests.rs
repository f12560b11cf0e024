use super::*;
use crate::iie::state_generator::toy::{assert_in_bounds, bounds, prompt, segments, S0, SPACE};
use crate::iie::state_generator::StateGenerator;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn gan(seed: i64) -> CvaeGan {
    crate::seeding::with_torch_seed(seed, || {
        CvaeGan::new(
            2,
            SPACE,
            bounds(),
            CvaeGanConfig::default(),
            PromptGeneratorConfig::default(),
            Device::Cpu,
        )
    })
    .expect("cvae-gan")
}

fn train(g: &mut CvaeGan, steps: usize, rng: &mut ChaCha8Rng) -> (CvaeGanLosses, CvaeGanLosses) {
    let segs = segments();
    let refs: Vec<&Segment> = segs.iter().collect();
    let first = g.step(&refs, rng);
    let mut last = first;
    for _ in 0..steps {
        last = g.step(&refs, rng);
    }
    (first, last)
}

fn mean_first_feature(g: &CvaeGan, r: usize, rng: &mut ChaCha8Rng) -> f32 {
    let n = 64;
    (0..n)
        .map(|_| g.propose(&S0, &prompt(r), rng)[0])
        .sum::<f32>()
        / n as f32
}

#[test]
fn proposals_have_the_state_shape_and_stay_in_the_layout_bounds() {
    let g = gan(0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for r in [0, 5, 20] {
        assert_in_bounds(&g.propose(&S0, &prompt(r), &mut rng));
    }
}

#[test]
fn training_lowers_the_losses_and_the_prompt_steers_the_proposed_state() {
    let mut g = gan(0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (first, last) = train(&mut g, 300, &mut rng);
    assert!(
        last.reconstruction < first.reconstruction * 0.3,
        "reconstruction {} -> {}",
        first.reconstruction,
        last.reconstruction
    );
    assert!(
        last.classifier < first.classifier,
        "classifier {} -> {}",
        first.classifier,
        last.classifier
    );
    for v in [last.kl, last.discriminator, last.feature_matching] {
        assert!(v.is_finite());
    }
    // The condition carries the return level: R = 5 segments end at feature 0 = 0.9, R = 0
    // at 0.1, so proposals for the two prompts must come apart in that direction.
    let high = mean_first_feature(&g, 5, &mut rng);
    let low = mean_first_feature(&g, 0, &mut rng);
    assert!(high > low + 0.3, "R = 5 -> {high}, R = 0 -> {low}");
}

#[test]
fn a_seed_gives_the_same_training_and_proposals_and_a_checkpoint_restores_them() {
    // libtorch's thread count is process-global and other tests set it to 1: a run that
    // starts on the default and finishes on 1 thread reduces in another order.
    crate::init_torch_threads();
    // The two runs start from the same weights copied through a checkpoint, not rebuilt from
    // the seed: other tests in this binary draw from libtorch's global generator without the
    // seeding lock (`randn`, `manual_seed`) and can land inside a locked build; a rebuilt
    // classifier once came out different that way in CI (2026-12-23).
    let init = tempfile::tempdir().expect("tempdir");
    gan(7).save(init.path(), "init").expect("save");
    let run = || {
        let mut g = gan(123);
        g.load(init.path(), "init").expect("load");
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (_, last) = train(&mut g, 20, &mut rng);
        let s = g.propose(&S0, &prompt(5), &mut rng);
        (g, last, s, rng)
    };
    let (g, losses, proposal, _) = run();
    let (_, losses2, proposal2, _) = run();
    assert_eq!(losses, losses2);
    assert_eq!(proposal, proposal2);

    let dir = tempfile::tempdir().expect("tempdir");
    g.save(dir.path(), "cvae").expect("save");
    let mut restored = gan(123);
    restored.load(dir.path(), "cvae").expect("load");
    let mut a = ChaCha8Rng::seed_from_u64(4);
    let mut b = ChaCha8Rng::seed_from_u64(4);
    assert_eq!(
        g.propose(&S0, &prompt(0), &mut a),
        restored.propose(&S0, &prompt(0), &mut b)
    );
}

#[test]
fn bad_bounds_and_settings_are_refused_with_the_field() {
    let make = |bounds, config| {
        CvaeGan::new(
            2,
            SPACE,
            bounds,
            config,
            PromptGeneratorConfig::default(),
            Device::Cpu,
        )
    };
    let e = make((vec![0.0], vec![1.0]), CvaeGanConfig::default()).unwrap_err();
    assert!(e.contains("bounds"), "{e}");
    let e = make(
        (vec![0.0, f32::NEG_INFINITY], vec![1.0, 1.0]),
        CvaeGanConfig::default(),
    )
    .unwrap_err();
    assert!(e.contains("feature 1"), "{e}");
    let config = CvaeGanConfig {
        discriminator_hidden: vec![],
        ..CvaeGanConfig::default()
    };
    let e = make(bounds(), config).unwrap_err();
    assert!(e.contains("iie.cvae_gan.discriminator_hidden"), "{e}");
}

use super::*;
use crate::iie::state_generator::toy::{assert_in_bounds, bounds, prompt, segments, S0, SPACE};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Small enough for a unit test; the shape of the default.
fn small(guidance_scale: f64) -> CgDiffusionConfig {
    CgDiffusionConfig {
        steps: 20,
        hidden: vec![64, 64],
        lr: 2e-3,
        guidance_scale,
        ..CgDiffusionConfig::default()
    }
}

fn model(seed: i64, config: CgDiffusionConfig) -> CgDiffusion {
    crate::seeding::with_torch_seed(seed, || {
        CgDiffusion::new(
            2,
            SPACE,
            bounds(),
            config,
            PromptGeneratorConfig::default(),
            Device::Cpu,
        )
    })
    .expect("cg-diffusion")
}

fn train(m: &mut CgDiffusion, steps: usize, rng: &mut ChaCha8Rng) -> ((f64, f64), (f64, f64)) {
    let segs = segments();
    let refs: Vec<&Segment> = segs.iter().collect();
    let first = m.step(&refs, rng);
    let mut sums = (0.0, 0.0);
    let tail = 50.min(steps);
    for k in 0..steps {
        let l = m.step(&refs, rng);
        if k >= steps - tail {
            sums = (sums.0 + l.0, sums.1 + l.1);
        }
    }
    (first, (sums.0 / tail as f64, sums.1 / tail as f64))
}

fn mean_first_feature(m: &CgDiffusion, r: usize, rng: &mut ChaCha8Rng) -> f32 {
    let n = 48;
    (0..n)
        .map(|_| m.propose(&S0, &prompt(r), rng)[0])
        .sum::<f32>()
        / n as f32
}

#[test]
fn the_cosine_schedule_decays_from_one_towards_zero() {
    let (betas, cum) = cosine_schedule(100);
    assert_eq!((betas.len(), cum.len()), (100, 100));
    assert!(cum[0] > 0.99 && cum[0] < 1.0, "{}", cum[0]);
    assert!(cum.windows(2).all(|w| w[1] < w[0]), "strictly decreasing");
    assert!(cum[99] < 1e-3, "{}", cum[99]);
    assert!(betas.iter().all(|b| (0.0..=0.999).contains(b)));
}

#[test]
fn proposals_have_the_state_shape_and_stay_in_the_layout_bounds() {
    let m = model(0, small(1.0));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for r in [0, 5] {
        assert_in_bounds(&m.propose(&S0, &prompt(r), &mut rng));
    }
}

#[test]
fn training_lowers_the_losses_and_guidance_steers_towards_the_prompt() {
    let mut m = model(0, small(4.0));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (first, last) = train(&mut m, 400, &mut rng);
    assert!(last.0 < first.0 * 0.7, "denoiser {} -> {}", first.0, last.0);
    assert!(last.1 < first.1, "classifier {} -> {}", first.1, last.1);
    let high = mean_first_feature(&m, 5, &mut rng);
    let low = mean_first_feature(&m, 0, &mut rng);
    assert!(high > low + 0.3, "R = 5 -> {high}, R = 0 -> {low}");
    // The same model unguided cannot tell the prompts apart: the steering is the guidance's.
    m.config.guidance_scale = 0.0;
    let (high, low) = (
        mean_first_feature(&m, 5, &mut rng),
        mean_first_feature(&m, 0, &mut rng),
    );
    assert!(
        (high - low).abs() < 0.2,
        "unguided: R = 5 -> {high}, R = 0 -> {low}"
    );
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
    model(7, small(1.0))
        .save(init.path(), "init")
        .expect("save");
    let run = || {
        let mut m = model(123, small(1.0));
        m.load(init.path(), "init").expect("load");
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (_, last) = train(&mut m, 10, &mut rng);
        let s = m.propose(&S0, &prompt(5), &mut rng);
        (m, last, s)
    };
    let (m, losses, proposal) = run();
    let (_, losses2, proposal2) = run();
    assert_eq!(losses, losses2);
    assert_eq!(proposal, proposal2);

    let dir = tempfile::tempdir().expect("tempdir");
    m.save(dir.path(), "diffusion").expect("save");
    let mut restored = model(123, small(1.0));
    restored.load(dir.path(), "diffusion").expect("load");
    let mut a = ChaCha8Rng::seed_from_u64(4);
    let mut b = ChaCha8Rng::seed_from_u64(4);
    assert_eq!(
        m.propose(&S0, &prompt(0), &mut a),
        restored.propose(&S0, &prompt(0), &mut b)
    );
}

#[test]
fn bad_settings_are_refused_with_the_field() {
    for (config, field) in [
        (
            CgDiffusionConfig {
                steps: 0,
                ..CgDiffusionConfig::default()
            },
            "iie.cg_diffusion.steps",
        ),
        (
            CgDiffusionConfig {
                time_embed: 7,
                ..CgDiffusionConfig::default()
            },
            "iie.cg_diffusion.time_embed",
        ),
        (
            CgDiffusionConfig {
                guidance_scale: f64::NAN,
                ..CgDiffusionConfig::default()
            },
            "iie.cg_diffusion.guidance_scale",
        ),
    ] {
        let e = CgDiffusion::new(
            2,
            SPACE,
            bounds(),
            config,
            PromptGeneratorConfig::default(),
            Device::Cpu,
        )
        .unwrap_err();
        assert!(e.contains(field), "{e}");
    }
}

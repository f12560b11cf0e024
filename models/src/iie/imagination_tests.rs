use iie_framework::episode::{EpisodeBatch, EpisodeShape};
use iie_framework::iie::{
    build_segments, IieExplorer, InfluenceScale, InitializeConfig, Prompt, SegmentConfig,
};
use iie_framework::prelude::*;
use iie_framework::reference::{PredatorPrey, PredatorPreyConfig, N_ACTIONS};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::iie::config::{ActionChoice, PromptGeneratorConfig};
use crate::iie::imaginer::Imaginer;
use crate::iie::prompt_generator::PromptGenerator;
use crate::iie::rollout::{RolloutEngine, RolloutStart};

pub(crate) fn small() -> ImaginationConfig {
    ImaginationConfig {
        layers: 2,
        heads: 4,
        embed: 32,
        dropout: 0.0,
        lr: 1e-3,
        ..Default::default()
    }
}

pub(crate) fn env() -> PredatorPrey {
    PredatorPrey::new(PredatorPreyConfig {
        episode_limit: 12,
        ..Default::default()
    })
    .unwrap()
}

/// Random-policy segments from the reference env, influence = timestep (so later states win).
pub(crate) fn segments(count: usize, seed: u64) -> (EpisodeShape, PromptSpace, Vec<Segment>) {
    let mut e = env();
    let shape = EpisodeShape::of(e.spec());
    let space = PromptSpace::of(e.spec());
    let mut policy = RandomPolicy::new(N_ACTIONS, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut scale = InfluenceScale::default();
    scale.observe(&[12.0]);
    for k in 0..count {
        let ep = rollout(&mut e, &mut policy, seed * 1000 + k as u64, true).unwrap();
        let infl: Vec<f32> = (0..ep.len()).map(|t| t as f32).collect();
        out.extend(build_segments(
            &[&ep],
            &[&infl],
            &scale,
            &space,
            &SegmentConfig { k: 2, lambda: 0.5 },
            &mut rng,
        ));
    }
    (shape, space, out)
}

pub(crate) fn model(
    shape: EpisodeShape,
    space: PromptSpace,
    config: ImaginationConfig,
) -> ImaginationModel {
    ImaginationModel::new(
        shape,
        space,
        PromptAblation::default(),
        config,
        tch::Device::Cpu,
    )
    .unwrap()
}

#[test]
fn config_rejects_heads_that_do_not_divide_embed() {
    let bad = ImaginationConfig {
        heads: 5,
        ..Default::default()
    };
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("divisible"));
    let paper = ImaginationConfig::default();
    assert_eq!((paper.layers, paper.heads, paper.embed), (6, 8, 64));
    assert_eq!(
        (
            paper.lr,
            paper.beta1,
            paper.beta2,
            paper.weight_decay,
            paper.grad_clip
        ),
        (6e-4, 0.9, 0.95, 0.1, 1.0)
    );
}

#[test]
fn training_reduces_every_loss_term() {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let (shape, space, segs) = segments(8, 1);
    let refs: Vec<&Segment> = segs.iter().collect();
    let mut m = model(shape, space, small());
    let before = m.evaluate(&refs);
    assert!(before.total.is_finite());
    for _ in 0..60 {
        m.train_step(&refs);
    }
    let after = m.evaluate(&refs);
    assert!(after.total < 0.6 * before.total, "{before:?} -> {after:?}");
    assert!(
        after.state < before.state && after.action < before.action,
        "{before:?} -> {after:?}"
    );
    assert!(
        after.obs < before.obs && after.avail < before.avail,
        "{before:?} -> {after:?}"
    );
}

#[test]
fn rollout_decrements_t_by_one_and_r_by_predicted_reward() {
    tch::manual_seed(1);
    let (shape, space, segs) = segments(2, 2);
    let m = model(shape, space, small());
    let mut e = env();
    e.reset(5).unwrap();
    let prompt = Prompt {
        timestep_to_go: 6,
        return_to_go: 15,
        influence: 8,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for demo in [None, Some(&segs[0])] {
        let r = m.imagine(
            e.state(),
            e.obs(),
            e.avail_actions(),
            &prompt,
            demo,
            &mut rng,
        );
        let ep = &r.episode;
        assert_eq!(ep.len(), 6);
        assert!(ep.imagined.iter().all(|&i| i));
        assert_eq!(ep.state_at(0), e.state());
        assert_eq!(r.prompts.len(), 6);
        for t in 0..6 {
            let f = r.prompts[t];
            assert!(
                (f[0] - (6 - t) as f32 / 12.0).abs() < 1e-6,
                "T at {t}: {f:?}"
            );
            assert!((f[2] - 0.8).abs() < 1e-6, "I stays constant");
            if t + 1 < 6 {
                let drop = space.to_level_units(ep.rewards[t]) / 20.0;
                assert!(
                    (r.prompts[t + 1][1] - (f[1] - drop)).abs() < 1e-4,
                    "R at {t}"
                );
            }
            // every imagined action is available in the recorded mask
            for (a, &u) in ep.actions_at(t).iter().enumerate() {
                let w = shape.n_agents * shape.n_actions;
                assert_eq!(ep.avail[t * w + a * shape.n_actions + u as usize], 1.0);
            }
        }
        assert!((r.prompts[0][1] - 0.75).abs() < 1e-6);
    }
    // a prompt beyond the episode limit is cut so reset_to can continue (limit 12 -> 11 steps)
    let long = Prompt {
        timestep_to_go: 40,
        ..prompt
    };
    let greedy = model(
        shape,
        space,
        ImaginationConfig {
            action_choice: ActionChoice::Greedy,
            ..small()
        },
    );
    let r = greedy.imagine(e.state(), e.obs(), e.avail_actions(), &long, None, &mut rng);
    assert_eq!(r.episode.len(), 11);
}

#[test]
fn prompt_generator_learns_its_targets_and_the_tilt_prefers_high_values() {
    let (_, space, mut segs) = segments(4, 3);
    for s in segs.iter_mut() {
        s.prompt = Prompt {
            timestep_to_go: 3,
            return_to_go: 2,
            influence: 1,
        };
    }
    let refs: Vec<&Segment> = segs.iter().collect();
    let state_dim = segs[0].episode.shape.state_dim;
    // Built under the seeding lock: a bare seed here was once overtaken by another test's
    // draw, and the init it got trained the logits past what kappa = 10 tilts.
    let mut g = crate::seeding::with_torch_seed(2, || {
        PromptGenerator::new(
            state_dim,
            space,
            PromptGeneratorConfig {
                kappa: 0.0,
                ..Default::default()
            },
            tch::Device::Cpu,
        )
    })
    .unwrap();
    let first = g.train_step(&refs);
    let mut last = first;
    for _ in 0..300 {
        last = g.train_step(&refs);
    }
    assert!(last < 0.1 * first, "{first} -> {last}");
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let s0 = segs[0].episode.state_at(0).to_vec();
    let p = g.sample(&s0, &mut rng);
    assert_eq!(
        p,
        Prompt {
            timestep_to_go: 3,
            return_to_go: 2,
            influence: 1
        }
    );
    // kappa = 10 adds up to +10 to log-probs: high influence levels now compete
    g.config.kappa = 10.0;
    let tilted: Vec<Prompt> = (0..200).map(|_| g.sample(&s0, &mut rng)).collect();
    let mean_i = tilted.iter().map(|p| p.influence as f64).sum::<f64>() / 200.0;
    assert!(mean_i > 1.5, "{mean_i}");
}

#[test]
fn explorer_with_the_imaginer_resets_the_reference_env_and_stitches() {
    tch::set_num_threads(1);
    tch::manual_seed(4);
    let (shape, space, segs) = segments(16, 5);
    let generator =
        PromptGenerator::new(shape.state_dim, space, Default::default(), tch::Device::Cpu).unwrap();
    let mut imaginer = Imaginer::new(generator, model(shape, space, small()), 64, false).unwrap();
    let schedule = crate::iie::TrainSchedule {
        epochs: 5,
        replay_segments: 8,
        batch_size: 8,
    };
    let mut pick = ChaCha8Rng::seed_from_u64(8);
    let mut handed = None;
    for round in 0..30 {
        let new = &segs[(round % 4) * 4..(round % 4) * 4 + 4];
        let (prompt_loss, report) = imaginer
            .train_after_episode(new, &schedule, &mut pick)
            .unwrap();
        assert!(prompt_loss > 0.0 && prompt_loss.is_finite());
        assert_eq!(
            report.is_some(),
            round > 0,
            "round {round} hands over its predecessor"
        );
        handed = report.or(handed);
    }
    let r = handed.unwrap();
    // 4 new + 8 stored segments in batches of 8: 2 steps an epoch
    assert_eq!((r.steps, r.segment_passes), (10, 60));
    let held = r.held_out.unwrap();
    assert!(held.action > 0.0 && held.action.is_finite() && r.loss_sums.total.is_finite());
    let mut e = env();
    let mut policy = RandomPolicy::new(N_ACTIONS, 9);
    // untrained imagination is far from the grid; accept any projection, count fallbacks
    let mut explorer = IieExplorer::new(InitializeConfig {
        max_projection_rms: f32::MAX,
        ..InitializeConfig::default()
    });
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut stitched = Vec::new();
    for seed in 0..12 {
        let out = explorer
            .run_episode(
                &mut e,
                &mut policy,
                Some(&mut imaginer),
                seed,
                true,
                &mut rng,
            )
            .unwrap();
        if out.from_imagination {
            stitched.push(out.episode);
        }
    }
    let d = explorer.diagnostics;
    assert_eq!(d.imagination_requested, 12);
    assert_eq!(d.started_from_imagination + d.fallbacks(), 12, "{d:?}");
    assert!(
        d.started_from_imagination > 0,
        "reset_to was never reached: {d:?}"
    );
    let refs: Vec<&Episode> = stitched.iter().collect();
    let batch = EpisodeBatch::from_episodes(&refs);
    assert!(batch.imagined.iter().any(|&v| v > 0.5));
    assert!(stitched
        .iter()
        .all(|s| s.real_steps() <= 12 && s.imagined[0]));
}

#[test]
fn imagined_prefixes_stay_within_the_timestep_cap_and_the_stored_reward_range() {
    use iie_framework::iie::Imagine;
    tch::set_num_threads(1);
    tch::manual_seed(6);
    let (shape, space, segs) = segments(16, 7);
    let generator =
        PromptGenerator::new(shape.state_dim, space, Default::default(), tch::Device::Cpu).unwrap();
    let mut imaginer = Imaginer::new(generator, model(shape, space, small()), 64, false).unwrap();
    imaginer.ingest(&segs);
    imaginer.cap_to_longest = true;
    let longest = imaginer.store.longest_timestep().unwrap();
    let (lo, hi) = imaginer.store.reward_range().unwrap();
    assert!(
        longest > 3,
        "the fixture has segments longer than the cap ({longest})"
    );
    // Untrained, the generator is near uniform and the tilt would draw T near E_max.
    assert_eq!(imaginer.timestep_high(), longest);
    imaginer.timestep_cap = 3;
    assert_eq!(imaginer.timestep_high(), 3);
    let mut e = env();
    e.reset(0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut lens = Vec::new();
    for _ in 0..20 {
        let prefix = imaginer
            .imagine(e.state(), e.obs(), e.avail_actions(), &mut rng)
            .unwrap();
        lens.push(prefix.len());
        assert!(
            prefix
                .rewards
                .iter()
                .all(|&r| r >= lo - 1e-5 && r <= hi + 1e-5),
            "imagined rewards {:?} outside the stored range [{lo}, {hi}]",
            prefix.rewards
        );
    }
    assert!(lens.iter().all(|&l| l <= 3), "prefix lengths {lens:?}");
    assert!(
        lens.contains(&3),
        "the tilt still reaches the cap: {lens:?}"
    );
}

fn start<'a>(
    e: &'a PredatorPrey,
    prompt: &'a Prompt,
    demo: Option<&'a Segment>,
) -> RolloutStart<'a> {
    RolloutStart {
        s0: e.state(),
        obs0: e.obs(),
        avail0: e.avail_actions(),
        prompt,
        demo,
        reward_range: None,
    }
}

fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol, "{what}[{i}]: {x} vs {y}");
    }
}

/// A briefly trained model (so logits, rewards and states are not all near zero).
fn trained(config: ImaginationConfig) -> (ImaginationModel, Vec<Segment>, PromptSpace) {
    let (shape, space, segs) = segments(6, 11);
    let refs: Vec<&Segment> = segs.iter().collect();
    let mut m = model(shape, space, config);
    for _ in 0..10 {
        m.train_step(&refs);
    }
    (m, segs, space)
}

#[test]
fn host_engine_gives_the_libtorch_rollout() {
    use crate::iie::gpt::KvCache;
    use crate::iie::host_rollout::HostSteps;
    tch::set_num_threads(1);
    tch::manual_seed(7);
    for config in [
        small(),
        ImaginationConfig {
            dropout: 0.0,
            ..Default::default()
        },
    ] {
        let (m, segs, _) = trained(config);
        // the host engine really runs (no silent fallback to libtorch)
        assert!(HostSteps::new(&m, &KvCache::default()).is_some());
        let mut e = env();
        e.reset(3).unwrap();
        let prompt = Prompt {
            timestep_to_go: 9,
            return_to_go: 12,
            influence: 6,
        };
        for (demo, range) in [(None, None), (Some(&segs[1]), Some((0.0, 0.5)))] {
            let s = RolloutStart {
                reward_range: range,
                ..start(&e, &prompt, demo)
            };
            let host = m.imagine_using(RolloutEngine::Host, s, &mut ChaCha8Rng::seed_from_u64(5));
            let reference = m.imagine_using(
                RolloutEngine::Libtorch,
                s,
                &mut ChaCha8Rng::seed_from_u64(5),
            );
            let (h, r) = (&host.episode, &reference.episode);
            assert_eq!(h.len(), 9);
            // same sampled actions and masks (the same rng draws in the same order)
            assert_eq!(h.actions, r.actions);
            assert_eq!(h.avail, r.avail);
            assert_close(&h.rewards, &r.rewards, 1e-4, "rewards");
            assert_close(&h.state, &r.state, 1e-4, "states");
            assert_close(&h.obs, &r.obs, 1e-4, "obs");
            let flat = |p: &[[f32; 3]]| p.iter().flatten().copied().collect::<Vec<f32>>();
            assert_close(
                &flat(&host.prompts),
                &flat(&reference.prompts),
                1e-5,
                "prompts",
            );
            // imagine() takes the host path
            let default = m.imagine_within(
                s.s0,
                s.obs0,
                s.avail0,
                &prompt,
                demo,
                range,
                &mut ChaCha8Rng::seed_from_u64(5),
            );
            assert_eq!(default, host);
        }
    }
}

/// Every step of a host rollout, re-read by the uncached whole-sequence forward over
/// [demonstration, imagined steps]: the greedy actions, rewards and next states it produced
/// are what the full pass predicts at each position.
#[test]
fn host_rollout_matches_the_uncached_full_sequence_forward() {
    tch::set_num_threads(1);
    tch::manual_seed(8);
    let (m, segs, space) = trained(ImaginationConfig {
        action_choice: ActionChoice::Greedy,
        ..small()
    });
    let shape = m.shape;
    let (n, na) = (shape.n_agents as i64, shape.n_actions);
    let mut e = env();
    e.reset(4).unwrap();
    let prompt = Prompt {
        timestep_to_go: 8,
        return_to_go: 10,
        influence: 7,
    };
    let demo = &segs[2];
    let r = m.imagine_using(
        RolloutEngine::Host,
        start(&e, &prompt, Some(demo)),
        &mut ChaCha8Rng::seed_from_u64(1),
    );
    let ep = &r.episode;
    let imagined = Segment {
        episode: ep.clone(),
        prompt,
        end_influence: 0.0,
    };
    let k = m.tokens_per_step();
    let (head, tail) = tch::no_grad(|| {
        let d = m.segment_tokens(demo).unwrap();
        let x = m.segment_tokens(&imagined).unwrap();
        let h = m.gpt().forward(&Tensor::cat(&[&d, &x], 1), false);
        (d.size()[1], h)
    });
    assert_eq!(tail.size()[1], head + k * ep.len() as i64);
    let row = |i: i64, f: &dyn Fn(&Tensor) -> Tensor| {
        Vec::<f32>::try_from(&tch::no_grad(|| f(&tail.select(1, i))).reshape([-1])).unwrap()
    };
    for t in 0..ep.len() {
        let base = head + k * t as i64;
        for a in 0..n {
            // the output at P_t (a = 0) or u^a predicts u^{a+1}
            let logits = row(base + n + 1 + a, &|h| m.action_logits(h));
            let w = shape.n_agents * na;
            let mask = &ep.avail[t * w + a as usize * na..t * w + (a as usize + 1) * na];
            let best = (0..na)
                .filter(|&u| mask[u] > 0.5)
                .max_by(|&x, &y| logits[x].total_cmp(&logits[y]))
                .unwrap();
            assert_eq!(
                ep.actions_at(t)[a as usize] as usize,
                best,
                "step {t} agent {a}"
            );
        }
        let reward = row(base + 2 * n + 1, &|h| m.reward_of(h))[0];
        assert!(
            (space.to_level_units(ep.rewards[t]) - reward).abs() < 1e-4,
            "reward at {t}"
        );
        let next = row(base + 2 * n + 2, &|h| m.next_state_of(h));
        assert_close(ep.state_at(t + 1), &next, 1e-4, &format!("state {}", t + 1));
        let (obs, _) = tch::no_grad(|| m.observe(&Tensor::from_slice(&next).view([1, -1])));
        let obs = Vec::<f32>::try_from(&obs.reshape([-1])).unwrap();
        assert_close(ep.obs_at(t + 1), &obs, 1e-4, &format!("obs {}", t + 1));
    }
}

//! Dynamics, rewards, communication, scripted prey, the encoder and configs.

// Test helpers unwrap like the tests themselves do.
#![allow(clippy::unwrap_used)]

use iie_framework::prelude::*;
use iie_particles::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn spread(n: usize) -> ParticlesConfig {
    ParticlesConfig {
        n_agents: n,
        ..ParticlesConfig::scenario(Scenario::Spread)
    }
}

/// A spread state: agents at `pos` at rest, landmarks at `landmarks`.
fn place(env: &mut Particles, pos: &[[f32; 2]], vel: &[[f32; 2]], landmarks: &[[f32; 2]]) {
    let mut values = Vec::new();
    for (p, v) in pos.iter().zip(vel) {
        values.extend([p[0], p[1], v[0], v[1]]);
    }
    for l in landmarks {
        values.extend(l);
    }
    env.reset_to(&ResetTarget {
        timestep: 0,
        values,
    })
    .unwrap();
}

#[test]
fn free_motion_is_mpe_explicit_euler_with_damping() {
    let mut env = Particles::new(spread(2)).unwrap();
    place(
        &mut env,
        &[[-0.5, 0.0], [0.5, 0.0]],
        &[[0.0; 2]; 2],
        &[[0.0, 0.9], [0.0, -0.9]],
    );
    // MPE: p += v dt; v = 0.75 v + 5 u dt. Agent 0 pushes -x, agent 1 pushes +y.
    let (mut p, mut v) = ([[-0.5f64, 0.0], [0.5, 0.0]], [[0.0f64; 2]; 2]);
    let u = [[-5.0, 0.0], [0.0, 5.0]];
    for _ in 0..8 {
        env.step(&[1, 4]).unwrap();
        for i in 0..2 {
            for k in 0..2 {
                p[i][k] += v[i][k] * 0.1;
                v[i][k] = 0.75 * v[i][k] + u[i][k] * 0.1;
            }
        }
        for i in 0..2 {
            for k in 0..2 {
                let (gp, gv) = (env.world().pos[i][k] as f64, env.world().vel[i][k] as f64);
                assert!(
                    (gp - p[i][k]).abs() < 1e-5,
                    "pos {i}.{k}: {gp} vs {}",
                    p[i][k]
                );
                assert!(
                    (gv - v[i][k]).abs() < 1e-5,
                    "vel {i}.{k}: {gv} vs {}",
                    v[i][k]
                );
            }
        }
    }
}

#[test]
fn rapier_integrator_leads_mpe_by_one_velocity_step() {
    let mut env = Particles::new(ParticlesConfig {
        integrator: Integrator::Rapier,
        ..spread(1)
    })
    .unwrap();
    place(&mut env, &[[0.0, 0.0]], &[[0.0; 2]], &[[0.0, 0.9]]);
    // Same velocity recursion as MPE. Rapier integrates the force over its 4 substeps, so
    // positions gain (n + 1) / 2n = 5/8 of the step's velocity change (force / 0.75) early.
    let (mut x, mut v) = (0.0f64, 0.0f64);
    for _ in 0..6 {
        env.step(&[2]).unwrap();
        x += v * 0.1 + 0.625 * (5.0 / 0.75) * 0.01;
        v = 0.75 * v + 0.5;
        let w = env.world();
        assert!(
            (w.vel[0][0] as f64 - v).abs() < 1e-5,
            "{} vs {v}",
            w.vel[0][0]
        );
        assert!(
            (w.pos[0][0] as f64 - x).abs() < 1e-5,
            "{} vs {x}",
            w.pos[0][0]
        );
    }
}

#[test]
fn damping_alone_keeps_three_quarters_of_the_velocity() {
    let mut env = Particles::new(spread(1)).unwrap();
    place(&mut env, &[[0.0, 0.0]], &[[1.0, -0.5]], &[[0.5, 0.5]]);
    env.step(&[0]).unwrap();
    let v = env.world().vel[0];
    assert!(
        (v[0] - 0.75).abs() < 1e-6 && (v[1] + 0.375).abs() < 1e-6,
        "{v:?}"
    );
}

#[test]
fn walls_hold_agents_inside_the_arena() {
    let mut env = Particles::new(ParticlesConfig {
        episode_limit: 60,
        ..spread(1)
    })
    .unwrap();
    place(&mut env, &[[1.0, 0.0]], &[[0.0; 2]], &[[0.0, 0.0]]);
    for _ in 0..40 {
        env.step(&[2]).unwrap();
    }
    let x = env.world().pos[0][0];
    assert!(
        x < 1.5 - 0.15 + 0.01 && x > 1.2,
        "agent at {x}, wall at 1.5, radius 0.15"
    );
}

#[test]
fn colliding_agents_are_pushed_apart_and_penalised() {
    let mut env = Particles::new(spread(2)).unwrap();
    place(
        &mut env,
        &[[-0.4, 0.0], [0.4, 0.0]],
        &[[0.0; 2]; 2],
        &[[0.0, 1.0], [0.0, -1.0]],
    );
    let mut collisions = 0.0;
    for _ in 0..12 {
        let r = env.step(&[2, 1]).unwrap();
        collisions += r.metrics.get("collisions").unwrap();
        let w = env.world();
        let d = (w.pos[0][0] - w.pos[1][0]).hypot(w.pos[0][1] - w.pos[1][1]);
        assert!(
            d > 0.3 - 0.05,
            "discs of radius 0.15 overlap by {}",
            0.3 - d
        );
    }
    assert!(
        collisions >= 5.0,
        "pushing into each other for 12 steps: {collisions}"
    );
}

#[test]
fn spread_reward_is_the_mpe_mix_summed_over_agents() {
    let mut env = Particles::new(spread(2)).unwrap();
    // agents on the landmarks, far apart: only the distance term, which is zero
    place(
        &mut env,
        &[[-0.8, 0.0], [0.8, 0.0]],
        &[[0.0; 2]; 2],
        &[[-0.8, 0.0], [0.8, 0.0]],
    );
    let r = env.step(&[0, 0]).unwrap();
    assert!(r.reward.abs() < 1e-6, "{}", r.reward);
    // both agents on one landmark, touching: global = -dist to the other landmark
    place(
        &mut env,
        &[[-0.15, 0.0], [0.15, 0.0]],
        &[[0.0; 2]; 2],
        &[[0.0, 0.0], [0.0, 1.0]],
    );
    let r = env.step(&[0, 0]).unwrap();
    let w = env.world();
    let global: f32 = -(w.pos[0][0].hypot(w.pos[0][1] - 1.0))
        .min(w.pos[1][0].hypot(w.pos[1][1] - 1.0))
        - (w.pos[0][0].hypot(w.pos[0][1])).min(w.pos[1][0].hypot(w.pos[1][1]));
    let expected = 2.0 * (0.5 * global - 0.5);
    assert!(
        (r.reward - expected).abs() < 1e-4,
        "{} vs {expected}",
        r.reward
    );
}

#[test]
fn reference_symbols_reach_the_other_agent_and_goals_are_observed() {
    let mut env = Particles::new(ParticlesConfig::scenario(Scenario::Reference)).unwrap();
    env.reset(3).unwrap();
    let d = env.spec().obs_dim;
    assert_eq!((d, env.spec().n_actions), (21, 50));
    // agent 0 says symbol 7 while moving +x (action 7 * 5 + 2)
    env.step(&[7 * 5 + 2, 0]).unwrap();
    let o1 = env.agent_obs(1);
    assert_eq!(&o1[11..21], &[0., 0., 0., 0., 0., 0., 0., 1., 0., 0.]);
    // agent 1's action 0 is "no-op, symbol 0": every reference agent always says something
    assert_eq!(
        &env.agent_obs(0)[11..21],
        &[1., 0., 0., 0., 0., 0., 0., 0., 0., 0.]
    );
    let goal = env.world().goals[0];
    assert_eq!(env.agent_obs(0)[8 + goal], 1.0);
    assert!(
        env.world().vel[0][0] > 0.0,
        "the movement part moved agent 0"
    );
}

#[test]
fn speaker_only_speaks_and_listener_only_moves() {
    let mut env = Particles::new(ParticlesConfig::scenario(Scenario::SpeakerListener)).unwrap();
    env.reset(0).unwrap();
    assert_eq!(env.agent_avail(0), &[true, true, true, false, false]);
    assert!(env.agent_avail(1).iter().all(|&a| a));
    assert!(env.step(&[3, 0]).is_err(), "the speaker has only 3 symbols");
    env.step(&[2, 1]).unwrap();
    assert_eq!(&env.agent_obs(1)[8..11], &[0.0, 0.0, 1.0]);
    let goal = env.world().goals[0];
    assert_eq!(env.agent_obs(0)[goal], 1.0);
    assert!(env.world().vel[0][0] < 0.0, "listener moved -x");
}

#[test]
fn prey_flee_and_captures_pay_ten_per_touch() {
    let config = ParticlesConfig {
        n_agents: 1,
        n_obstacles: 0,
        ..ParticlesConfig::scenario(Scenario::PredatorPrey)
    };
    let mut env = Particles::new(config).unwrap();
    // predator at the origin, prey just right of it: touching now, fleeing +x
    let values = vec![0.0, 0.0, 0.0, 0.0, 0.126, 0.0, 0.0, 0.0];
    env.reset_to(&ResetTarget {
        timestep: 0,
        values,
    })
    .unwrap();
    let r = env.step(&[0]).unwrap();
    assert_eq!(r.reward, 10.0, "touching after the step");
    assert!(env.world().vel[1][0] > 0.0, "prey accelerates away (+x)");
    for _ in 0..5 {
        env.step(&[0]).unwrap();
    }
    let r = env.step(&[0]).unwrap();
    assert_eq!(r.reward, 0.0, "the prey got away from a resting predator");
}

#[test]
fn decode_clamps_to_the_arena_and_caps_speed_and_rejects_nan() {
    let env = Particles::new(spread(1)).unwrap();
    let enc = env.encoder();
    let d = enc.decode(&[9.0, -9.0, 3.0, 4.0, 0.2, -0.2]).unwrap();
    let v = &d.target.values;
    assert_eq!(&v[..2], &[1.5, -1.5]);
    assert!(
        ((v[2] * v[2] + v[3] * v[3]).sqrt() - 2.0).abs() < 1e-5,
        "{v:?}"
    );
    assert!(d.report.clamped >= 4);
    assert!(matches!(
        enc.decode(&[0.0, f32::NAN, 0.0, 0.0, 0.0, 0.0]),
        Err(DecodeError::NotANumber { index: 1, .. })
    ));
}

#[test]
fn reset_to_is_exact_through_crowded_contacts() {
    // eight agents in a small arena: contacts and wall hits most steps
    let config = ParticlesConfig {
        arena: 1.0,
        episode_limit: 50,
        ..spread(8)
    };
    let mut a = Particles::new(config.clone()).unwrap();
    let mut b = Particles::new(config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut random = |env: &Particles| -> Vec<usize> {
        (0..8)
            .map(|i| sample_available(env.agent_avail(i), &mut rng))
            .collect()
    };
    let mut contact_steps = 0.0;
    for seed in 0..4 {
        for t0 in [3, 10, 17, 24, 31] {
            a.reset(seed).unwrap();
            for _ in 0..t0 {
                a.step(&random(&a)).unwrap();
            }
            let mut target = a.encoder().decode(a.state()).unwrap().target;
            target.timestep = a.timestep();
            b.reset(seed + 100).unwrap();
            b.reset_to(&target).unwrap();
            assert_eq!(a.state(), b.state());
            for t in t0..50 {
                let actions = random(&a);
                let ra = a.step(&actions).unwrap();
                let rb = b.step(&actions).unwrap();
                contact_steps += ra.metrics.get("collisions").unwrap().min(1.0);
                assert_eq!(a.state(), b.state(), "seed {seed}, from {t0}, step {t}");
                assert_eq!(a.obs(), b.obs());
                assert_eq!(ra.reward, rb.reward);
            }
        }
    }
    assert!(
        contact_steps > 100.0,
        "the test needs contacts: {contact_steps}"
    );
}

#[test]
fn configs_round_trip_through_toml_and_reject_unknown_fields() {
    let text = r#"
        kind = "particles"
        scenario = "predator_prey"
        n_agents = 4
        n_prey = 2
        episode_limit = 30
        integrator = "rapier"
    "#;
    let config: Box<dyn EnvConfig> = toml::from_str(text).unwrap();
    let env = config.build(0).unwrap();
    assert_eq!(env.spec().n_agents, 4);
    assert_eq!(env.spec().episode_limit, 30);
    assert_eq!(env.spec().name, "particles/predator_prey_4v2");
    let err = toml::from_str::<Box<dyn EnvConfig>>("kind = \"particles\"\nn_agent = 3\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("n_agent"), "{err}");
    let err = Particles::new(ParticlesConfig {
        n_agents: 3,
        ..ParticlesConfig::scenario(Scenario::Reference)
    })
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("`n_agents`") && err.contains("exactly 2"),
        "{err}"
    );
}

#[test]
fn benchmark_rows_name_every_case() {
    let rows = iie_particles::bench::bench_rows(true).unwrap();
    let cases: Vec<&str> = rows.iter().map(|r| r.case.as_str()).collect();
    assert!(cases.contains(&"spread_n3") && cases.contains(&"predator_prey_3v1"));
    assert!(rows.iter().all(|r| r.bench == "particles" && r.value > 0.0));
    let share = |case: &str| {
        rows.iter()
            .find(|r| r.case == case && r.metric == "rapier_step_share")
            .map(|r| r.value)
    };
    assert_eq!(share("spread_n3_persistent"), Some(1.0));
    assert!(share("spread_n3").is_some_and(|s| s < 1.0));
}

#[test]
fn clamped_garbage_states_step_to_finite_states() {
    // every disc decoded onto the same arena corner (and onto obstacles): coincident centres
    for scenario in [
        Scenario::Spread,
        Scenario::PredatorPrey,
        Scenario::Reference,
    ] {
        let mut env = Particles::new(ParticlesConfig::scenario(scenario)).unwrap();
        env.reset(0).unwrap();
        let n = env.spec().state_dim;
        for fill in [1e30f32, -1e30, 0.0] {
            let decoded = env.encoder().decode(&vec![fill; n]).unwrap();
            env.reset_to(&decoded.target).unwrap();
            let actions = vec![0; env.spec().n_agents];
            for _ in 0..10 {
                env.step(&actions).unwrap();
                assert!(
                    env.state().iter().chain(env.obs()).all(|v| v.is_finite()),
                    "{scenario:?} from {fill}: {:?}",
                    env.state()
                );
            }
            let (low, high) = env.spec().state_layout.bounds();
            assert!(env
                .state()
                .iter()
                .zip(low.iter().zip(&high))
                .all(|(v, (l, h))| v >= l && v <= h));
        }
    }
}

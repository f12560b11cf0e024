//! Exact reset: snapshots continue bit for bit, decode projects imagined states onto valid
//! ones (types from the state on procedural maps), rewards stay within the documented bound.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use iie_combat::{CombatConfig, CombatEnv};
use iie_framework::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn env(map: &str) -> CombatEnv {
    CombatConfig::new(map).build_env().unwrap()
}

fn random_steps(env: &mut CombatEnv, rng: &mut ChaCha8Rng, n: usize) -> bool {
    let mut actions = vec![0; env.spec().n_agents];
    for _ in 0..n {
        for (a, slot) in actions.iter_mut().enumerate() {
            *slot = sample_available(env.agent_avail(a), rng);
        }
        if env.step(&actions).unwrap().done() {
            return true;
        }
    }
    false
}

#[test]
fn snapshots_continue_exactly_on_every_mechanic() {
    for map in [
        "3m",
        "MMM",
        "2s3z",
        "bane_vs_bane",
        "corridor",
        "2c_vs_64zg",
        "zerg_5v5",
        "protoss_10v11",
    ] {
        for seed in 0..3 {
            let (mut a, mut b) = (env(map), env(map));
            a.reset(seed).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            if random_steps(&mut a, &mut rng, 6) {
                continue;
            }
            b.reset(seed + 100).unwrap();
            b.reset_to(&a.snapshot()).unwrap();
            assert_eq!(a.state(), b.state(), "{map}");
            assert_eq!(a.obs(), b.obs(), "{map}");
            let mut actions = vec![0; a.spec().n_agents];
            for step in 0..a.spec().episode_limit {
                for (i, slot) in actions.iter_mut().enumerate() {
                    *slot = sample_available(a.agent_avail(i), &mut rng);
                }
                let (ra, rb) = (a.step(&actions).unwrap(), b.step(&actions).unwrap());
                assert_eq!(a.state(), b.state(), "{map} seed {seed} step {step}");
                assert_eq!(ra, rb, "{map} seed {seed} step {step}");
                if ra.done() {
                    break;
                }
            }
        }
    }
}

#[test]
fn decode_fixes_types_dead_units_and_terrain() {
    // Fixed map: the type comes from the map, whatever the state says.
    let mut e = env("MMM");
    e.reset(0).unwrap();
    let layout = e.spec().state_layout.clone();
    let enc = e.encoder();
    let mut s = e.state().to_vec();
    let ty = layout.group("ally[0].type").unwrap().range();
    s[ty.clone()].copy_from_slice(&[0.0, 0.0, 1.0]); // ally 0 is the medivac, not a marine
    let d = enc.decode(&s).unwrap();
    assert_eq!(&d.target.values[ty.clone()], &e.state()[ty]);
    assert!(d.report.snapped >= 2);
    // A dead unit's other features are zeroed.
    let mut s = e.state().to_vec();
    let hp = layout.group("enemy[3].health").unwrap().start;
    s[hp] = 0.0;
    let d = enc.decode(&s).unwrap();
    assert!(d.target.values[hp..hp + 6].iter().all(|&v| v == 0.0));
    assert!(d.report.distance > 0.0);
    // NaN is an error naming the feature; infinities clamp.
    let mut s = e.state().to_vec();
    s[hp] = f32::NAN;
    let err = enc.decode(&s).unwrap_err().to_string();
    assert!(err.contains("enemy[3].health"), "{err}");
    s[hp] = f32::INFINITY;
    let d = enc.decode(&s).unwrap();
    assert_eq!(d.target.values[hp], 1.0);
    assert_eq!(d.report.infinite, 1);

    // Terrain: a zealot placed inside a blocked cell of the corridor is moved out of it.
    let mut c = env("corridor");
    c.reset(0).unwrap();
    let mut s = c.state().to_vec();
    let x = c.spec().state_layout.group("ally[0].x").unwrap().start;
    s[x] = -0.45; // x = 1.6
    s[x + 1] = 0.45; // y = 30.4: top-left corner, blocked
    let d = c.encoder().decode(&s).unwrap();
    c.reset_to(&d.target).unwrap();
    let u = c.world().units[0];
    let t = &c.world().terrain;
    assert!(t.walkable(u.stats(), u.x, u.y), "({}, {})", u.x, u.y);
    assert!((c.state()[x] - d.target.values[x]).abs() < 1e-5);
}

#[test]
fn procedural_types_come_from_the_state() {
    let mut e = env("terran_5v5");
    e.reset(3).unwrap();
    let layout = e.spec().state_layout.clone();
    let mut s = e.state().to_vec();
    // Make ally 2 a medivac (types: marine, marauder, medivac) and enemy 4 a marauder.
    let a2 = layout.group("ally[2].type").unwrap().range();
    s[a2.clone()].copy_from_slice(&[0.1, 0.2, 0.9]);
    let e4 = layout.group("enemy[4].type").unwrap().range();
    s[e4.clone()].copy_from_slice(&[0.0, 0.7, 0.3]);
    let hp = layout.group("enemy[4].health").unwrap().start;
    s[hp] = 0.5;
    let d = e.encoder().decode(&s).unwrap();
    e.reset_to(&d.target).unwrap();
    use iie_combat::units::UnitKind;
    assert_eq!(e.world().units[2].kind, UnitKind::Medivac);
    let enemy = e.world().units[5 + 4];
    assert_eq!(enemy.kind, UnitKind::Marauder);
    assert!((enemy.hp - 62.5).abs() < 1e-3);
    assert_eq!(&e.state()[a2], &[0.0, 0.0, 1.0]);
}

#[test]
fn same_seed_same_battle_and_returns_are_bounded() {
    for map in ["3m", "MMM2", "so_many_baneling", "protoss_5v5"] {
        let mut returns = Vec::new();
        for _ in 0..2 {
            let mut e = env(map);
            let mut p = RandomPolicy::new(e.spec().n_actions, 9);
            let ep = rollout(&mut e, &mut p, 42, true).unwrap();
            returns.push(ep.episode_return());
        }
        assert_eq!(returns[0], returns[1], "{map}");
        assert!((0.0..=20.0).contains(&returns[0]), "{map}: {}", returns[0]);
    }
}

#[test]
fn winning_a_whole_battle_returns_twenty() {
    // Every enemy but one dead and the last one at 5% hp (2.25) right beside three marines.
    let mut e = env("3m");
    e.reset(0).unwrap();
    let layout = e.spec().state_layout.clone();
    let mut s = e.state().to_vec();
    for k in 1..3 {
        s[layout.group(&format!("enemy[{k}].health")).unwrap().start] = 0.0;
    }
    let g = layout.group("enemy[0].health").unwrap().start;
    s[g] = 0.05;
    s[g + 1] = layout_x(&e, 0); // next to ally 0
    s[g + 2] = layout_y(&e, 0);
    let mut target = e.encoder().decode(&s).unwrap().target;
    target.timestep = 10;
    e.reset_to(&target).unwrap();
    let attack = 6;
    let r = e.step(&[attack, attack, attack]).unwrap();
    assert!(r.terminated && r.won, "{r:?}");
    // The episode so far counts as having dealt the damage already: kill + win remain.
    let max = 3.0 * 45.0 + 30.0 + 200.0;
    let expected = (2.25 + 10.0 + 200.0) / max * 20.0;
    assert!(
        (r.reward - expected).abs() < 1e-4,
        "{} vs {expected}",
        r.reward
    );
    assert_eq!(r.metrics.get("dead_enemies"), Some(3.0));
}

fn layout_x(e: &CombatEnv, ally: usize) -> f32 {
    e.state()[e
        .spec()
        .state_layout
        .group(&format!("ally[{ally}].x"))
        .unwrap()
        .start]
        + 0.02
}

fn layout_y(e: &CombatEnv, ally: usize) -> f32 {
    e.state()[e
        .spec()
        .state_layout
        .group(&format!("ally[{ally}].y"))
        .unwrap()
        .start]
}

#[test]
fn decode_kills_units_below_one_hp_and_keeps_the_rest() {
    let mut e = env("3m");
    e.reset(0).unwrap();
    let layout = e.spec().state_layout.clone();
    let (h0, h1) = (
        layout.group("enemy[0].health").unwrap().start,
        layout.group("ally[1].health").unwrap().start,
    );
    let mut s = e.state().to_vec();
    s[h0] = 0.02; // 0.9 hp: dead
    s[h1] = 0.03; // 1.35 hp: alive
    let d = e.encoder().decode(&s).unwrap();
    assert!(d.target.values[h0..h0 + 3].iter().all(|&v| v == 0.0));
    assert!((d.target.values[h1] - 0.03).abs() < 1e-6);
    e.reset_to(&d.target).unwrap();
    assert!(!e.world().units[3].alive);
    assert!(e.world().units[1].alive);
    // Decoding twice moves nothing, even for a survivor raised to exactly 1 hp.
    s[h1] = 0.9995 / 45.0;
    let once = e.encoder().decode(&s).unwrap().target;
    assert!((once.values[h1] * 45.0 - 1.0).abs() < 1e-5);
    let again = e.encoder().decode(&once.values).unwrap().target;
    assert_eq!(once.values, again.values);
}

#[test]
fn a_snapshot_keeps_a_unit_below_one_hp_alive() {
    let mut e = env("MMM");
    e.reset(1).unwrap();
    let mut snap = e.snapshot();
    let state_dim = e.spec().state_dim;
    let hp = e.spec().state_layout.group("ally[5].health").unwrap().start;
    snap.values[hp] = 0.5 / 45.0;
    snap.values[state_dim + 5 * iie_combat::encoder::HIDDEN_PER_UNIT + 2] = 0.5;
    e.reset_to(&snap).unwrap();
    let u = e.world().units[5];
    assert!(u.alive && u.hp == 0.5, "{u:?}");
}

/// Enemy cooldowns are not in the state: reset_to draws them within each weapon's cycle from
/// the env's reset seed, the same for the same seed and state, different for another seed.
#[test]
fn reset_to_draws_enemy_cooldowns_from_the_seed() {
    let cooldowns = |seed: u64| {
        let mut e = env("8m");
        e.reset(seed).unwrap();
        let target = e.encoder().decode(e.state()).unwrap().target;
        e.reset_to(&target).unwrap();
        let first: Vec<f32> = e.world().units[8..].iter().map(|u| u.cooldown).collect();
        e.reset_to(&target).unwrap();
        let second: Vec<f32> = e.world().units[8..].iter().map(|u| u.cooldown).collect();
        assert_eq!(first, second, "seed {seed}: reset_to is deterministic");
        first
    };
    let a = cooldowns(4);
    let full = iie_combat::units::UnitKind::Marine.stats().cooldown;
    assert!(a.iter().all(|&c| (0.0..full).contains(&c)), "{a:?}");
    let distinct = a.iter().filter(|&&c| c != a[0]).count();
    assert!(distinct > 0 && a.iter().any(|&c| c > 0.0), "{a:?}");
    assert_ne!(a, cooldowns(5));
}

/// The state does not hold the time since a unit was last hit; full shields imply it (they only
/// regrow after the shield delay), so a restored full-shield zealot regenerates at once as in
/// the unbroken battle, while one with dented shields waits the delay.
#[test]
fn reset_to_starts_the_shield_clock_where_the_state_implies() {
    let mut e = env("2s3z");
    e.reset(0).unwrap();
    let layout = e.spec().state_layout.clone();
    let shield = |unit: &str| layout.group(&format!("{unit}.shield")).unwrap().start;
    let mut s = e.state().to_vec();
    s[shield("ally[2]")] = 0.5;
    s[shield("enemy[2]")] = 0.25;
    let target = e.encoder().decode(&s).unwrap().target;
    e.reset_to(&target).unwrap();
    let delay = iie_combat::sim::SHIELD_DELAY;
    let units = &e.world().units;
    let clocks: Vec<f32> = units.iter().map(|u| u.since_damage).collect();
    assert_eq!(clocks[2], 0.0, "dented shields: {clocks:?}");
    assert_eq!(clocks[5 + 2], 0.0, "dented shields: {clocks:?}");
    for i in [0, 1, 3, 4, 5, 6, 8, 9] {
        assert_eq!(clocks[i], delay, "unit {i} at full shields: {clocks:?}");
    }
    // One step later the full-shield units are still full and the dented one has not regrown.
    let before = units[2].shield;
    e.step(&vec![1; e.spec().n_agents]).unwrap();
    assert_eq!(e.world().units[2].shield, before);
}

#[test]
fn state_timestep_counts_the_episode_and_reset_to_starts_where_the_state_says() {
    let config = |on: bool| CombatConfig {
        state_timestep: on,
        ..CombatConfig::new("3m")
    };
    let plain = config(false).build_env().unwrap();
    let mut e = config(true).build_env().unwrap();
    let (dim, limit) = (e.spec().state_dim, e.spec().episode_limit);
    assert_eq!(dim, plain.spec().state_dim + 1);
    assert_eq!(
        e.spec().state_layout.groups().last().unwrap().name,
        "timestep"
    );
    e.reset(3).unwrap();
    assert_eq!(e.state()[dim - 1], 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    assert!(
        !random_steps(&mut e, &mut rng, 6),
        "3m lasts more than 6 random steps"
    );
    assert_eq!(e.state()[dim - 1], 6.0 / limit as f32);
    // Everything but the timestep is the plain env's state.
    let mut p = config(false).build_env().unwrap();
    p.reset(3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    random_steps(&mut p, &mut rng, 6);
    assert_eq!(&e.state()[..dim - 1], p.state());
    // Decode reads the timestep off the state, snapped to a step below the limit.
    let mut state = e.state().to_vec();
    state[dim - 1] = 0.5 + 0.2 / limit as f32;
    let decoded = e.encoder().decode(&state).unwrap();
    assert_eq!(decoded.target.timestep, limit / 2);
    e.reset_to(&decoded.target).unwrap();
    assert_eq!(e.timestep(), limit / 2);
    assert_eq!(
        e.state(),
        &decoded.target.values[..],
        "reset_to lands on the decoded state"
    );
    state[dim - 1] = 7.0;
    let decoded = e.encoder().decode(&state).unwrap();
    assert_eq!(
        decoded.target.timestep,
        limit - 1,
        "clamped below the limit"
    );
}

#[test]
fn obs_timestep_ends_every_observation_with_the_episodes_clock_dead_agents_included() {
    let config = |on: bool| CombatConfig {
        obs_timestep: on,
        ..CombatConfig::new("3m")
    };
    let mut p = config(false).build_env().unwrap();
    let mut e = config(true).build_env().unwrap();
    let (n, dim, limit) = (e.spec().n_agents, e.spec().obs_dim, e.spec().episode_limit);
    assert_eq!(dim, p.spec().obs_dim + 1);
    assert_eq!(
        e.spec().state_dim,
        p.spec().state_dim,
        "the state is unchanged"
    );
    e.reset(3).unwrap();
    p.reset(3).unwrap();
    let (mut re, mut rp) = (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
    for t in 1..=6 {
        random_steps(&mut e, &mut re, 1);
        random_steps(&mut p, &mut rp, 1);
        for i in 0..n {
            let o = &e.obs()[i * dim..(i + 1) * dim];
            assert_eq!(o[dim - 1], t as f32 / limit as f32, "agent {i} at step {t}");
            assert_eq!(&o[..dim - 1], &p.obs()[i * (dim - 1)..(i + 1) * (dim - 1)]);
        }
    }
    // A dead agent sees zeros but for the clock, as in SMAC: kill ally 0 in a state that
    // carries its timestep, and reset to it.
    let mut both = CombatConfig {
        state_timestep: true,
        ..config(true)
    }
    .build_env()
    .unwrap();
    both.reset(3).unwrap();
    random_steps(&mut both, &mut ChaCha8Rng::seed_from_u64(1), 6);
    let mut state = both.state().to_vec();
    state[0] = 0.0; // ally[0].health
    let decoded = both.encoder().decode(&state).unwrap();
    both.reset_to(&decoded.target).unwrap();
    assert_eq!(both.timestep(), 6);
    let o = &both.obs()[..dim];
    assert!(o[..dim - 1].iter().all(|&x| x == 0.0), "{o:?}");
    assert_eq!(o[dim - 1], 6.0 / limit as f32);
}

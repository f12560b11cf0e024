//! Plays a spread episode from a given state under given actions and prints every step as JSON;
//! `parity/mpe2_parity.py` feeds it and compares with MPE2.
//!
//! stdin: `{"n": 3, "integrator": "mpe", "arena": 50.0, "pos": [[x, y], ...],
//! "landmarks": [[x, y], ...], "actions": [[a0, a1, a2], ...]}` (velocities start at zero).
//! stdout: one line per step, `{"pos": [...], "vel": [...], "reward": r, "obs": [...]}`, the
//! initial state first.

use std::io::Read;

use anyhow::Context;
use iie_framework::prelude::*;
use iie_particles::prelude::*;
use serde::Deserialize;

#[derive(Deserialize)]
struct Input {
    n: usize,
    integrator: Integrator,
    arena: f32,
    pos: Vec<[f32; 2]>,
    landmarks: Vec<[f32; 2]>,
    actions: Vec<Vec<usize>>,
}

fn main() -> anyhow::Result<()> {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text)?;
    let input: Input = serde_json::from_str(&text).context("parsing the trajectory request")?;
    let config = ParticlesConfig {
        n_agents: input.n,
        integrator: input.integrator,
        arena: input.arena,
        episode_limit: input.actions.len() + 1,
        team_reward: TeamReward::Sum,
        ..ParticlesConfig::scenario(Scenario::Spread)
    };
    let mut env = Particles::new(config)?;
    let mut values = Vec::new();
    for p in &input.pos {
        values.extend([p[0], p[1], 0.0, 0.0]);
    }
    for l in &input.landmarks {
        values.extend(l);
    }
    env.reset_to(&ResetTarget {
        timestep: 0,
        values,
    })?;
    let line = |env: &Particles, reward: f32| {
        let w = env.world();
        serde_json::json!({"pos": w.pos, "vel": w.vel, "reward": reward, "obs": env.obs()})
    };
    println!("{}", line(&env, 0.0));
    for a in &input.actions {
        let r = env.step(a)?;
        println!("{}", line(&env, r.reward));
    }
    Ok(())
}

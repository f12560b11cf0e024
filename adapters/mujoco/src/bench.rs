//! `iie bench mujoco`: env steps per second (random legal actions, each step = `frame_skip`
//! physics steps) and `reset_to` calls per second, per built-in scene.

use std::time::Instant;

use iie_framework::bench::BenchRow;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::reset_support::ResetSupport;
use iie_framework::runner::sample_available;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::MujocoConfig;
use crate::error::MujocoError;
use crate::scene::BUILTIN_SCENES;

pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, MujocoError> {
    let steps = if quick { 2_000 } else { 50_000 };
    let mut rows = Vec::new();
    for (name, _, _) in BUILTIN_SCENES {
        let mut env = MujocoConfig::new(*name).make()?;
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut actions = Vec::with_capacity(env.spec().n_agents);
        let mut seed = 0;
        env.reset(seed)?;
        let start = Instant::now();
        for _ in 0..steps {
            actions.clear();
            actions.extend(
                (0..env.spec().n_agents).map(|a| sample_available(env.agent_avail(a), &mut rng)),
            );
            if env.step(&actions)?.done() {
                seed += 1;
                env.reset(seed)?;
            }
        }
        let secs = start.elapsed().as_secs_f64();
        rows.push(BenchRow::new(
            "mujoco",
            *name,
            "steps_per_s",
            steps as f64 / secs,
            "steps/s",
        ));
        let target = env
            .encoder()
            .decode(env.state())
            .map_err(iie_framework::Error::from)?
            .target;
        let resets = steps / 4;
        let start = Instant::now();
        for _ in 0..resets {
            env.reset_to(&target)?;
        }
        let secs = start.elapsed().as_secs_f64();
        rows.push(BenchRow::new(
            "mujoco",
            *name,
            "reset_to_per_s",
            resets as f64 / secs,
            "resets/s",
        ));
    }
    Ok(rows)
}

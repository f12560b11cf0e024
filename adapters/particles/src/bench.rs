//! `iie bench particles`: env steps per second under uniformly random legal actions, one
//! thread, episode resets included. Cases: scenario and N, plus the persistent-world mode.

use std::time::Instant;

use iie_framework::bench::{batched_rows as batched_rows_of, BenchRow};
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::runner::sample_available;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::{ParticlesConfig, Scenario};
use crate::env::Particles;
use crate::error::ParticlesError;
use crate::physics::PhysicsMode;

/// The benchmark's cases: (case name, config).
pub fn cases() -> Vec<(String, ParticlesConfig)> {
    let spread = |n: usize, physics: PhysicsMode| ParticlesConfig {
        n_agents: n,
        physics,
        ..ParticlesConfig::scenario(Scenario::Spread)
    };
    vec![
        ("spread_n3".into(), spread(3, PhysicsMode::Rebuild)),
        ("spread_n8".into(), spread(8, PhysicsMode::Rebuild)),
        (
            "spread_n3_persistent".into(),
            spread(3, PhysicsMode::Persistent),
        ),
        (
            "spread_n8_persistent".into(),
            spread(8, PhysicsMode::Persistent),
        ),
        (
            "reference".into(),
            ParticlesConfig::scenario(Scenario::Reference),
        ),
        (
            "speaker_listener".into(),
            ParticlesConfig::scenario(Scenario::SpeakerListener),
        ),
        (
            "predator_prey_3v1".into(),
            ParticlesConfig::scenario(Scenario::PredatorPrey),
        ),
    ]
}

/// Steps per second of one config over `steps` steps, and the share of steps rapier solved.
pub fn steps_per_second(
    config: &ParticlesConfig,
    steps: usize,
) -> Result<(f64, f64), ParticlesError> {
    let mut env = Particles::new(config.clone())?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let n = env.spec().n_agents;
    // Actions are drawn before timing so the number measures the env alone.
    let actions: Vec<usize> = (0..steps * n)
        .map(|i| sample_available(env.agent_avail(i % n), &mut rng))
        .collect();
    let mut seed = 0;
    env.reset(seed)?;
    let start = Instant::now();
    for chunk in actions.chunks_exact(n) {
        if env.step(chunk)?.done() {
            seed += 1;
            env.reset(seed)?;
        }
    }
    let secs = start.elapsed().as_secs_f64().max(1e-9);
    let stats = env.physics_stats();
    let share = stats.rapier_steps as f64 / (stats.rapier_steps + stats.free_steps).max(1) as f64;
    Ok((steps as f64 / secs, share))
}

/// Envs per call of the batched rows (as `python/bench.py`'s `VecEnv` cases).
pub const BATCH: usize = 256;

/// `batched_n256_t{1,2}` rows for spread n=3: [`BATCH`] worlds stepped per call on one and
/// on two threads, as `iie_envs.VecEnv` steps them (see `iie_framework::bench::batched_rows`).
fn batched_rows(quick: bool) -> Result<Vec<BenchRow>, ParticlesError> {
    let rounds = if quick { 80 } else { 800 };
    let (case, config) = cases().swap_remove(0);
    let envs = || (0..BATCH).map(|_| Particles::new(config.clone())).collect();
    batched_rows_of("particles", &case, envs, rounds)
}

/// Per case a `steps_per_s` row and a `rapier_step_share` row (the share of steps in which a
/// contact was possible, so rapier solved them), then spread n=3's batched rows; `quick` runs
/// a tenth of the steps.
pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, ParticlesError> {
    let mut rows = single_rows(quick)?;
    rows.extend(batched_rows(quick)?);
    Ok(rows)
}

fn single_rows(quick: bool) -> Result<Vec<BenchRow>, ParticlesError> {
    let steps = if quick { 20_000 } else { 200_000 };
    let mut rows = Vec::new();
    for (case, config) in cases() {
        let (value, share) = steps_per_second(&config, steps)?;
        rows.push(BenchRow::new(
            "particles",
            case.clone(),
            "steps_per_s",
            value,
            "steps/s",
        ));
        rows.push(BenchRow::new(
            "particles",
            case,
            "rapier_step_share",
            share,
            "fraction",
        ));
    }
    Ok(rows)
}

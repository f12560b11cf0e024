//! Env steps per second with random legal actions on one thread (`iie bench combat`).

use std::time::Instant;

use iie_framework::bench::BenchRow;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::runner::sample_available;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::CombatConfig;
use crate::error::CombatError;

/// The maps the benchmark table covers.
pub const BENCH_MAPS: [&str; 6] = ["3m", "8m", "2s3z", "MMM2", "27m_vs_30m", "corridor"];

/// Steps per second of one map: random legal actions, resetting whenever an episode ends.
pub fn steps_per_second(map: &str, steps: usize) -> Result<f64, CombatError> {
    let mut env = CombatConfig::new(map).build_env()?;
    let n = env.spec().n_agents;
    let n_actions = env.spec().n_actions;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut actions = vec![0usize; n];
    let mut seed = 0;
    env.reset(seed)?;
    let start = Instant::now();
    for _ in 0..steps {
        let avail = env.avail_actions();
        for (a, slot) in actions.iter_mut().enumerate() {
            *slot = sample_available(&avail[a * n_actions..(a + 1) * n_actions], &mut rng);
        }
        if env.step(&actions)?.done() {
            seed += 1;
            env.reset(seed)?;
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// One row per map in [`BENCH_MAPS`], the best of three runs (the least disturbed by other
/// processes); `quick` runs a tenth as many steps.
pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, CombatError> {
    BENCH_MAPS
        .iter()
        .map(|map| {
            let steps = if quick { 2_000 } else { 20_000 };
            // Warm caches (and the terrain's navigation grid) before timing.
            steps_per_second(map, steps / 10)?;
            let mut value: f64 = 0.0;
            for _ in 0..3 {
                value = value.max(steps_per_second(map, steps)?);
            }
            Ok(BenchRow::new(
                "combat",
                *map,
                "steps_per_s",
                value,
                "steps/s",
            ))
        })
        .collect()
}

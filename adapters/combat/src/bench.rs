//! Env steps per second with random legal actions on one thread, and 3m batched on one and
//! two threads (`iie bench combat`).

use std::time::Instant;

use iie_framework::bench::{batched_rows as batched_rows_of, BenchRow};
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

/// Envs per call of the batched rows (as `python/bench.py`'s `VecEnv` cases).
pub const BATCH: usize = 256;

/// `batched_n256_t{1,2}` rows for 3m: [`BATCH`] envs stepped per call on one and on two
/// threads, as `iie_envs.VecEnv` steps them (see `iie_framework::bench::batched_rows`).
fn batched_rows(quick: bool) -> Result<Vec<BenchRow>, CombatError> {
    let rounds = if quick { 40 } else { 400 };
    let envs = || {
        (0..BATCH)
            .map(|_| CombatConfig::new("3m").build_env())
            .collect()
    };
    batched_rows_of("combat", "3m", envs, rounds)
}

/// One row per map in [`BENCH_MAPS`], the best of three runs (the least disturbed by other
/// processes), then 3m's batched rows; `quick` runs a tenth as many steps.
pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, CombatError> {
    let mut rows = single_rows(quick)?;
    rows.extend(batched_rows(quick)?);
    Ok(rows)
}

fn single_rows(quick: bool) -> Result<Vec<BenchRow>, CombatError> {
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

/// FNV-1a over 32-bit words.
fn mix(h: &mut u64, word: u32) {
    for b in word.to_le_bytes() {
        *h ^= u64::from(b);
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

/// A fingerprint of `steps` random-play steps on `map` (rewards, outcomes, obs, state,
/// masks; resetting with the next seed whenever an episode ends) and the episodes finished:
/// behaviour kept bit for bit keeps it (`examples/trajectory_hash.rs`, `tests/trajectories.rs`).
pub fn trajectory_hash(map: &str, steps: usize) -> Result<(u64, u64), CombatError> {
    let mut env = CombatConfig::new(map).build_env()?;
    let n = env.spec().n_agents;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut actions = vec![0usize; n];
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut seed = 0;
    env.reset(seed)?;
    for _ in 0..steps {
        for (a, slot) in actions.iter_mut().enumerate() {
            *slot = sample_available(env.agent_avail(a), &mut rng);
        }
        let r = env.step(&actions)?;
        mix(&mut h, r.reward.to_bits());
        mix(&mut h, u32::from(r.terminated) | u32::from(r.won) << 1);
        for v in env.obs().iter().chain(env.state()) {
            mix(&mut h, v.to_bits());
        }
        for &m in env.avail_actions() {
            mix(&mut h, u32::from(m));
        }
        if r.done() {
            seed += 1;
            env.reset(seed)?;
        }
    }
    Ok((h, seed))
}

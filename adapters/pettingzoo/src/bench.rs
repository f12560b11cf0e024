//! `iie bench pettingzoo`: what the bridge costs per step over the same env stepped in a plain
//! Python loop (inside the same worker, so the interpreter and env are identical).

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use iie_framework::bench::BenchRow;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::runner::sample_available;

use crate::config::PettingZooConfig;
use crate::env::PettingZooEnv;
use crate::error::PettingZooError;

const BENCH: &str = "pettingzoo";

/// Rows for simple_spread (N = 3): bridge and plain-loop steps/s, and `overhead_us`, the
/// bridge's per-step time minus the plain loop's (target: at most 50 us).
pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, PettingZooError> {
    let config = PettingZooConfig::new("mpe2.simple_spread_v3").kwarg("N", 3);
    let case = "simple_spread_v3/N3";
    let steps: u32 = if quick { 1_000 } else { 10_000 };
    let mut env = PettingZooEnv::new(&config)?;
    // Warm both paths (imports, numpy caches) before timing.
    bridge_loop(&mut env, 100)?;
    env.plain_python_loop(100, 1)?;
    // Interleave the two measurements so machine load hits both alike; keep each one's best.
    let rounds = if quick { 2 } else { 5 };
    let (mut bridge, mut plain) = (f64::INFINITY, f64::INFINITY);
    for round in 0..rounds {
        let per_round = steps / rounds;
        bridge = bridge.min(bridge_loop(&mut env, per_round)? / f64::from(per_round));
        let p = env.plain_python_loop(per_round, round.into())?;
        plain = plain.min(p.seconds / p.steps as f64);
    }
    Ok(vec![
        BenchRow::new(BENCH, case, "bridge_steps_per_s", 1.0 / bridge, "steps/s"),
        BenchRow::new(
            BENCH,
            case,
            "plain_python_steps_per_s",
            1.0 / plain,
            "steps/s",
        ),
        BenchRow::new(BENCH, case, "bridge_us_per_step", bridge * 1e6, "us"),
        BenchRow::new(BENCH, case, "overhead_us", (bridge - plain) * 1e6, "us"),
    ])
}

/// Seconds for `steps` random legal steps through the bridge, resetting at episode ends.
fn bridge_loop(env: &mut PettingZooEnv, steps: u32) -> Result<f64, PettingZooError> {
    let to_pz = |e: iie_framework::Error| match e {
        iie_framework::Error::Adapter { source, .. } => {
            match source.downcast::<PettingZooError>() {
                Ok(pz) => *pz,
                Err(other) => PettingZooError::Protocol {
                    op: "bench",
                    reason: other.to_string(),
                },
            }
        }
        other => PettingZooError::Protocol {
            op: "bench",
            reason: other.to_string(),
        },
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = env.spec().n_agents;
    let mut actions = vec![0; n];
    let mut episode = 0;
    env.reset(episode).map_err(to_pz)?;
    let start = Instant::now();
    for _ in 0..steps {
        for (a, slot) in actions.iter_mut().enumerate() {
            *slot = sample_available(env.agent_avail(a), &mut rng);
        }
        if env.step(&actions).map_err(to_pz)?.done() {
            episode += 1;
            env.reset(episode).map_err(to_pz)?;
        }
    }
    Ok(start.elapsed().as_secs_f64())
}

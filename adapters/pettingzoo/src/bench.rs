//! `iie bench pettingzoo`: what the bridge costs per step over the same env stepped in a plain
//! Python loop (inside the same worker, so the interpreter and env are identical).
//!
//! `overhead_us` is wall time, the figure users feel. On a busy machine it is dominated by
//! waiting for a CPU at each of the two process hand-offs per step, so `overhead_cpu_us` also
//! counts CPU time only (this thread plus the worker, minus the plain loop's worker CPU).

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rustix::time::{clock_gettime, ClockId};

use iie_framework::bench::BenchRow;
use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::runner::sample_available;

use crate::config::PettingZooConfig;
use crate::env::PettingZooEnv;
use crate::error::PettingZooError;

const BENCH: &str = "pettingzoo";

/// Per-step seconds of one measured stretch.
#[derive(Debug, Clone, Copy)]
struct Sample {
    wall: f64,
    cpu: f64,
}

impl Sample {
    const WORST: Sample = Sample {
        wall: f64::INFINITY,
        cpu: f64::INFINITY,
    };

    fn best(self, other: Sample) -> Sample {
        Sample {
            wall: self.wall.min(other.wall),
            cpu: self.cpu.min(other.cpu),
        }
    }
}

/// Rows for simple_spread (N = 3), with each request's hand-offs on one CPU (the default,
/// `colocate = true`; case `simple_spread_v3/N3`) and left to the scheduler
/// (`colocate = false`; case `simple_spread_v3/N3/not_colocated`): bridge and plain-loop
/// steps/s, `overhead_us` (bridge per-step wall time minus the plain loop's; target at most
/// 50 us), `overhead_cpu_us`, and the bare pipe round trip.
pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, PettingZooError> {
    let colocated = PettingZooConfig::new("mpe2.simple_spread_v3").kwarg("N", 3);
    let scheduled = PettingZooConfig {
        colocate: false,
        ..colocated.clone()
    };
    let mut rows = case_rows(&colocated, "simple_spread_v3/N3", quick)?;
    rows.extend(case_rows(
        &scheduled,
        "simple_spread_v3/N3/not_colocated",
        quick,
    )?);
    Ok(rows)
}

fn case_rows(
    config: &PettingZooConfig,
    case: &str,
    quick: bool,
) -> Result<Vec<BenchRow>, PettingZooError> {
    // Many short interleaved rounds, keeping each path's fastest: on a shared machine the
    // minimum is the figure least disturbed by other processes.
    let (rounds, per_round): (u32, u32) = if quick { (10, 100) } else { (40, 250) };
    let mut env = PettingZooEnv::new(config)?;
    // Warm both paths (imports, numpy caches) before timing.
    bridge_loop(&mut env, 100)?;
    env.plain_python_loop(100, 1)?;
    let (mut bridge, mut plain, mut ping) = (Sample::WORST, Sample::WORST, Sample::WORST);
    let steps = f64::from(per_round);
    for round in 0..rounds {
        bridge = bridge.best(bridge_loop(&mut env, per_round)?);
        let p = env.plain_python_loop(per_round, round.into())?;
        plain = plain.best(Sample {
            wall: p.seconds / p.steps as f64,
            cpu: p.cpu_seconds / p.steps as f64,
        });
        let start = Instant::now();
        for _ in 0..per_round {
            env.ping()?;
        }
        ping = ping.best(Sample {
            wall: start.elapsed().as_secs_f64() / steps,
            cpu: f64::INFINITY,
        });
    }
    Ok(vec![
        BenchRow::new(
            BENCH,
            case,
            "bridge_steps_per_s",
            1.0 / bridge.wall,
            "steps/s",
        ),
        BenchRow::new(
            BENCH,
            case,
            "plain_python_steps_per_s",
            1.0 / plain.wall,
            "steps/s",
        ),
        BenchRow::new(
            BENCH,
            case,
            "overhead_us",
            (bridge.wall - plain.wall) * 1e6,
            "us",
        ),
        BenchRow::new(
            BENCH,
            case,
            "overhead_cpu_us",
            (bridge.cpu - plain.cpu) * 1e6,
            "us",
        ),
        // the pipe round trip alone (no env work): the floor under overhead_us
        BenchRow::new(BENCH, case, "round_trip_us", ping.wall * 1e6, "us"),
    ])
}

fn thread_cpu_seconds() -> f64 {
    let t = clock_gettime(ClockId::ThreadCPUTime);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// Per-step wall and CPU (this thread + the worker) time of `steps` random legal steps through
/// the bridge, resetting at episode ends.
fn bridge_loop(env: &mut PettingZooEnv, steps: u32) -> Result<Sample, PettingZooError> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = env.spec().n_agents;
    let mut actions = vec![0; n];
    let mut episode = 0;
    env.reset(episode).map_err(into_pz)?;
    let worker_cpu = env.worker_cpu_seconds()?;
    let own_cpu = thread_cpu_seconds();
    let start = Instant::now();
    for _ in 0..steps {
        for (a, slot) in actions.iter_mut().enumerate() {
            *slot = sample_available(env.agent_avail(a), &mut rng);
        }
        if env.step(&actions).map_err(into_pz)?.done() {
            episode += 1;
            env.reset(episode).map_err(into_pz)?;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let own_cpu = thread_cpu_seconds() - own_cpu;
    let worker_cpu = env.worker_cpu_seconds()? - worker_cpu;
    Ok(Sample {
        wall: wall / f64::from(steps),
        cpu: (own_cpu + worker_cpu) / f64::from(steps),
    })
}

/// The bench only meets the adapter's own errors; anything else is reported as a protocol
/// surprise rather than lost.
fn into_pz(e: iie_framework::Error) -> PettingZooError {
    match e {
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
    }
}

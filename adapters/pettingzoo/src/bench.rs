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
/// The spin case's budget: longer than a simple_spread step (~0.4 ms here), so neither side
/// sleeps between requests.
const SPIN_US: u32 = 2000;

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
/// `colocate = true`; case `simple_spread_v3/N3`), left to the scheduler (`colocate = false`;
/// case `simple_spread_v3/N3/not_colocated`), and with both sides polling on CPUs of their own
/// (`colocate = false`, `spin_us = SPIN_US`; case `simple_spread_v3/N3/spin`, skipped where this
/// process has one CPU): bridge and plain-loop
/// steps/s, `overhead_us` (bridge per-step wall time minus the plain loop's; target at most
/// 50 us), `overhead_cpu_us`, and the bare pipe round trip.
pub fn bench_rows(quick: bool) -> Result<Vec<BenchRow>, PettingZooError> {
    let colocated = PettingZooConfig::new("mpe2.simple_spread_v3").kwarg("N", 3);
    let scheduled = PettingZooConfig {
        colocate: false,
        ..colocated.clone()
    };
    let spinning = PettingZooConfig {
        spin_us: SPIN_US,
        ..scheduled.clone()
    };
    let mut rows = case_rows(&colocated, "simple_spread_v3/N3", quick)?;
    rows.extend(case_rows(
        &scheduled,
        "simple_spread_v3/N3/not_colocated",
        quick,
    )?);
    match crate::colocate::usable_cpus() {
        Some(0..=1) => eprintln!("pettingzoo bench: the spin case needs two CPUs; skipped"),
        _ => rows.extend(case_rows(&spinning, "simple_spread_v3/N3/spin", quick)?),
    }
    Ok(rows)
}

/// The `q`-quantile (0..=1) of `values` by linear interpolation; NaN when empty.
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

fn case_rows(
    config: &PettingZooConfig,
    case: &str,
    quick: bool,
) -> Result<Vec<BenchRow>, PettingZooError> {
    // Why paired rounds (issue 22): the overhead used to be the fastest bridge round minus the
    // fastest plain round, two minima taken at different moments; on a quiet machine three runs
    // gave 93.5, -159.5 and 77.0 us. Each round now times the bridge and the plain loop back to
    // back, the overhead is the median of the per-round differences, and its quartiles say how
    // far to trust it.
    let (rounds, per_round): (u32, u32) = if quick { (15, 100) } else { (60, 250) };
    let mut env = PettingZooEnv::new(config)?;
    // Warm both paths (imports, numpy caches) before timing.
    bridge_loop(&mut env, 100)?;
    env.plain_python_loop(100, 1)?;
    let (mut bridge, mut plain, mut ping) = (Sample::WORST, Sample::WORST, Sample::WORST);
    let (mut wall_diffs, mut cpu_diffs) = (Vec::new(), Vec::new());
    let steps = f64::from(per_round);
    for round in 0..rounds {
        // Alternate which path goes first, so a slow start of a round falls on both alike.
        let (b, p) = if round % 2 == 0 {
            let b = bridge_loop(&mut env, per_round)?;
            (b, env.plain_python_loop(per_round, round.into())?)
        } else {
            let p = env.plain_python_loop(per_round, round.into())?;
            (bridge_loop(&mut env, per_round)?, p)
        };
        let p = Sample {
            wall: p.seconds / p.steps as f64,
            cpu: p.cpu_seconds / p.steps as f64,
        };
        wall_diffs.push((b.wall - p.wall) * 1e6);
        cpu_diffs.push((b.cpu - p.cpu) * 1e6);
        bridge = bridge.best(b);
        plain = plain.best(p);
        let start = Instant::now();
        for _ in 0..per_round {
            env.ping()?;
        }
        ping = ping.best(Sample {
            wall: start.elapsed().as_secs_f64() / steps,
            cpu: f64::INFINITY,
        });
    }
    let row =
        |metric: &str, value: f64, unit: &str| BenchRow::new(BENCH, case, metric, value, unit);
    Ok(vec![
        row("bridge_steps_per_s", 1.0 / bridge.wall, "steps/s"),
        row("plain_python_steps_per_s", 1.0 / plain.wall, "steps/s"),
        // median of paired per-round differences, with its quartiles
        row("overhead_us", quantile(&wall_diffs, 0.5), "us"),
        row("overhead_p25_us", quantile(&wall_diffs, 0.25), "us"),
        row("overhead_p75_us", quantile(&wall_diffs, 0.75), "us"),
        row("overhead_cpu_us", quantile(&cpu_diffs, 0.5), "us"),
        // the pipe round trip alone (no env work): the floor under overhead_us
        row("round_trip_us", ping.wall * 1e6, "us"),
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

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantiles_interpolate_and_skip_non_finite_values() {
        let v = [4.0, 1.0, f64::NAN, 3.0, 2.0];
        assert_eq!(quantile(&v, 0.5), 2.5);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert_eq!(quantile(&v, 0.25), 1.75);
        assert!(quantile(&[], 0.5).is_nan());
    }
}

//! `iie bench qmix`: update time for batch 32 on SMAC 3m and 8m shapes (fused whole-sequence GRU
//! and pymarl's per-step formulation), per-step action-selection latency, and the update time
//! of CW- and OW-QMIX (fused; they act as QMIX does). `iie bench qplex`: QPLEX's update and act
//! times on the same batches, next to QMIX's update measured in the same call.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Device;

use iie_framework::bench::BenchRow;
use iie_framework::episode::{Episode, EpisodeBatch, EpisodeShape};
use iie_framework::runner::Policy;

use crate::config::{AlgorithmKind, LearnerConfig};
use crate::error::Result;
use crate::learner::Learner;

/// SMAC's sizes: (map, agents, obs_dim, state_dim, actions, episode_limit).
pub const CASES: [(&str, usize, usize, usize, usize, usize); 2] =
    [("3m", 3, 30, 48, 9, 60), ("8m", 8, 80, 168, 14, 120)];

fn shape_of(case: (&str, usize, usize, usize, usize, usize)) -> EpisodeShape {
    let (_, n_agents, obs_dim, state_dim, n_actions, limit) = case;
    EpisodeShape {
        n_agents,
        obs_dim,
        state_dim,
        n_actions,
        max_len: limit + 1,
    }
}

/// A full-length episode of random data (the slowest case for an update).
fn random_episode(shape: EpisodeShape, rng: &mut ChaCha8Rng) -> Episode {
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random::<f32>()).collect() };
    let avail = vec![true; shape.n_agents * shape.n_actions];
    let mut e = Episode::new(
        shape,
        &v(shape.n_agents * shape.obs_dim),
        &v(shape.state_dim),
        &avail,
    );
    let mut rng2 = ChaCha8Rng::seed_from_u64(e.obs.len() as u64);
    for t in 0..shape.max_len - 1 {
        let acts: Vec<usize> = (0..shape.n_agents)
            .map(|_| rng2.random_range(0..shape.n_actions))
            .collect();
        let obs = (0..shape.n_agents * shape.obs_dim)
            .map(|_| rng2.random::<f32>())
            .collect::<Vec<_>>();
        let state = (0..shape.state_dim)
            .map(|_| rng2.random::<f32>())
            .collect::<Vec<_>>();
        e.push(
            &acts,
            rng2.random(),
            t + 2 == shape.max_len,
            false,
            &obs,
            &state,
            &avail,
        );
    }
    e
}

/// The benchmark's batch for `map` (`3m` or `8m`): 32 full-length random episodes.
pub fn case_episodes(map: &str) -> Option<(EpisodeShape, Vec<Episode>)> {
    let case = CASES.into_iter().find(|c| c.0 == map)?;
    let shape = shape_of(case);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    Some((
        shape,
        (0..32).map(|_| random_episode(shape, &mut rng)).collect(),
    ))
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    xs[xs.len() / 2]
}

/// This thread's CPU time in seconds, where the OS reports it (Linux schedstat). On a loaded
/// machine wall-clock mostly measures the wait for a core; libtorch on one thread runs inline
/// on the caller, so this thread's CPU time is the work itself.
pub fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Times `iters` updates after two warm-ups: median wall milliseconds and, where available,
/// mean CPU milliseconds.
fn time_updates(
    learner: &mut Learner,
    batch: &EpisodeBatch,
    iters: usize,
) -> Result<(f64, Option<f64>)> {
    for _ in 0..2 {
        learner.train(batch)?;
    }
    let mut ms = Vec::with_capacity(iters);
    let cpu_start = thread_cpu_s();
    for _ in 0..iters {
        let start = Instant::now();
        learner.train(batch)?;
        ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let cpu = cpu_start
        .zip(thread_cpu_s())
        .map(|(a, b)| (b - a) * 1e3 / iters as f64);
    Ok((median(ms), cpu))
}

/// The rows; `quick` uses fewer repetitions.
pub fn qmix_rows(quick: bool, device: Device) -> Result<Vec<BenchRow>> {
    crate::init_torch_threads();
    let iters = if quick { 3 } else { 15 };
    let mut rows = Vec::new();
    for case in CASES {
        let (shape, episodes) = case_episodes(case.0).expect("CASES names its own maps");
        let refs: Vec<&Episode> = episodes.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        for fused in [true, false] {
            let mut config = LearnerConfig::new(AlgorithmKind::Qmix);
            config.model.fused_gru = fused;
            let mut learner = Learner::new(config, shape, device, 0)?;
            let (ms, cpu_ms) = time_updates(&mut learner, &batch, iters)?;
            let suffix = if fused { "" } else { "_per_step_gru" };
            rows.push(BenchRow::new(
                "qmix",
                case.0,
                &format!("update_ms{suffix}"),
                ms,
                "ms",
            ));
            if let Some(cpu) = cpu_ms {
                rows.push(BenchRow::new(
                    "qmix",
                    case.0,
                    &format!("update_cpu_ms{suffix}"),
                    cpu,
                    "ms",
                ));
            }
            if fused {
                let (us, cpu_us) = act_us(&mut learner, &episodes[0], quick);
                rows.push(BenchRow::new("qmix", case.0, "act_us", us, "us"));
                if let Some(cpu) = cpu_us {
                    rows.push(BenchRow::new("qmix", case.0, "act_cpu_us", cpu, "us"));
                }
            }
        }
        for (kind, name) in [
            (AlgorithmKind::CwQmix, "cw_qmix"),
            (AlgorithmKind::OwQmix, "ow_qmix"),
        ] {
            let mut learner = Learner::new(LearnerConfig::new(kind), shape, device, 0)?;
            let (ms, cpu_ms) = time_updates(&mut learner, &batch, iters)?;
            rows.push(BenchRow::new(name, case.0, "update_ms", ms, "ms"));
            if let Some(cpu) = cpu_ms {
                rows.push(BenchRow::new(name, case.0, "update_cpu_ms", cpu, "ms"));
            }
        }
        // PPO: one update (5 epochs) on a rollout of 8 episodes, the recipes' parallel_envs;
        // acting samples from the softmax, so its act_us includes the draw.
        let rollout = EpisodeBatch::from_episodes(&refs[..refs.len().min(8)]);
        for (kind, name) in [
            (AlgorithmKind::Mappo, "mappo"),
            (AlgorithmKind::Ippo, "ippo"),
        ] {
            let mut learner = Learner::new(LearnerConfig::new(kind), shape, device, 0)?;
            let (ms, cpu_ms) = time_updates(&mut learner, &rollout, iters)?;
            rows.push(BenchRow::new(
                name,
                case.0,
                "update_ms_8_episodes",
                ms,
                "ms",
            ));
            if let Some(cpu) = cpu_ms {
                rows.push(BenchRow::new(
                    name,
                    case.0,
                    "update_cpu_ms_8_episodes",
                    cpu,
                    "ms",
                ));
            }
            if kind == AlgorithmKind::Mappo {
                act_rows(&mut rows, &mut learner, name, case.0, &episodes[0], quick);
            }
        }
    }
    Ok(rows)
}

/// `iie bench qplex`: QPLEX (the recipe defaults, pymarl2's qplex.yaml mixer) on the 3m and
/// 8m batches: update time (fused GRU) and per-step act time, plus QMIX's update time measured
/// alongside, so the ratio holds on a loaded machine. QPLEX acts with the same RNN agents as
/// QMIX (the mixer only trains), so its act rows are a check, not a difference.
pub fn qplex_rows(quick: bool, device: Device) -> Result<Vec<BenchRow>> {
    crate::init_torch_threads();
    let iters = if quick { 3 } else { 15 };
    let mut rows = Vec::new();
    for case in CASES {
        let (shape, episodes) = case_episodes(case.0).expect("CASES names its own maps");
        let refs: Vec<&Episode> = episodes.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        for (kind, name) in [
            (AlgorithmKind::Qplex, "qplex"),
            (AlgorithmKind::Qmix, "qmix"),
        ] {
            let mut learner = Learner::new(LearnerConfig::new(kind), shape, device, 0)?;
            let (ms, cpu_ms) = time_updates(&mut learner, &batch, iters)?;
            rows.push(BenchRow::new(name, case.0, "update_ms", ms, "ms"));
            if let Some(cpu) = cpu_ms {
                rows.push(BenchRow::new(name, case.0, "update_cpu_ms", cpu, "ms"));
            }
            if kind == AlgorithmKind::Qplex {
                act_rows(&mut rows, &mut learner, name, case.0, &episodes[0], quick);
            }
        }
    }
    Ok(rows)
}

/// The `act_us` row (and `act_cpu_us` where CPU time is measurable) of `learner`.
fn act_rows(
    rows: &mut Vec<BenchRow>,
    learner: &mut Learner,
    name: &str,
    case: &str,
    episode: &Episode,
    quick: bool,
) {
    let (us, cpu_us) = act_us(learner, episode, quick);
    rows.push(BenchRow::new(name, case, "act_us", us, "us"));
    if let Some(cpu) = cpu_us {
        rows.push(BenchRow::new(name, case, "act_cpu_us", cpu, "us"));
    }
}

/// Median wall microseconds per `act` call (all agents of one step), greedy and exploring
/// mixed, and the mean CPU microseconds where available.
fn act_us(learner: &mut Learner, episode: &Episode, quick: bool) -> (f64, Option<f64>) {
    let shape = episode.shape;
    let avail = vec![true; shape.n_agents * shape.n_actions];
    let mut actions = vec![0usize; shape.n_agents];
    let policy = &mut learner.policy;
    let rounds = if quick { 2 } else { 10 };
    let mut per_round = Vec::with_capacity(rounds);
    let mut cpu_start = None;
    for round in 0..=rounds {
        if round == 1 {
            cpu_start = thread_cpu_s();
        }
        policy.begin_episode(shape.n_agents);
        let start = Instant::now();
        for t in 0..episode.len() {
            policy.act(episode.obs_at(t), &avail, t % 2 == 0, &mut actions);
        }
        if round > 0 {
            per_round.push(start.elapsed().as_secs_f64() * 1e6 / episode.len() as f64);
        }
    }
    let steps = (rounds * episode.len()) as f64;
    let cpu = cpu_start
        .zip(thread_cpu_s())
        .map(|(a, b)| (b - a) * 1e6 / steps);
    (median(per_round), cpu)
}

//! `iie bench qmix`: update time for batch 32 on SMAC 3m and 8m shapes (fused whole-sequence GRU
//! and pymarl's per-step formulation), its matmul FLOP count and achieved GFLOP/s, and
//! per-step action-selection latency. `iie bench <algorithm>` (vdn, cw_qmix, ow_qmix, qplex,
//! mappo, ippo): that learner's update and act times on the same batches, next to QMIX's
//! update measured in the same call.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Device;

use iie_framework::bench::BenchRow;
use iie_framework::episode::{Episode, EpisodeBatch, EpisodeShape};
use iie_framework::runner::Policy;

use crate::config::{AlgorithmKind, LearnerConfig, ModelConfig};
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

/// An episode of `len` transitions of random data (full length: the slowest case for an
/// update).
fn random_episode(shape: EpisodeShape, len: usize, rng: &mut ChaCha8Rng) -> Episode {
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random::<f32>()).collect() };
    let avail = vec![true; shape.n_agents * shape.n_actions];
    let mut e = Episode::new(
        shape,
        &v(shape.n_agents * shape.obs_dim),
        &v(shape.state_dim),
        &avail,
    );
    let mut rng2 = ChaCha8Rng::seed_from_u64(e.obs.len() as u64);
    for t in 0..len {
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
            t + 1 == len,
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
        (0..32)
            .map(|_| random_episode(shape, shape.max_len - 1, &mut rng))
            .collect(),
    ))
}

/// Transitions of the 32 episodes of the mixed-lengths batch of a map with episode limit
/// `limit`: spread evenly from 8 to `limit` (3m: mean 34 of 60; dense 3m's replay averages
/// ~17). pymarl pads such a batch to its longest episode and computes every slot, so its
/// update costs what the full-length batch costs; ours computes the slots episodes have.
pub fn mixed_lengths(limit: usize) -> Vec<usize> {
    (0..32).map(|i| 8 + i * (limit - 8) / 31).collect()
}

/// The mixed-lengths batch for `map`: [`mixed_lengths`], random data, shortest first (the
/// order a replay sample has none of; the learner sorts).
pub fn case_episodes_mixed(map: &str) -> Option<(EpisodeShape, Vec<Episode>)> {
    let case = CASES.into_iter().find(|c| c.0 == map)?;
    let shape = shape_of(case);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    Some((
        shape,
        mixed_lengths(case.5)
            .into_iter()
            .map(|len| random_episode(shape, len, &mut rng))
            .collect(),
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

/// Matmul FLOPs of one QMIX update on `batch` episodes of `shape` (2·m·k·n per product): the
/// online agent network over every step and the mixer over every transition, forward and
/// backward (counted as twice the forward), plus the target agent and mixer forward. The
/// elementwise work (GRU gates, ReLU/ELU, the TD error) is left out: it is what the measured
/// time adds on top of the matmuls, so `update_gflop_per_s` says how close an update runs to
/// the core's matmul rate.
pub fn qmix_update_flops(shape: EpisodeShape, model: &ModelConfig, batch: usize) -> f64 {
    let (n, obs, s, a) = (
        shape.n_agents as f64,
        shape.obs_dim as f64,
        shape.state_dim as f64,
        shape.n_actions as f64,
    );
    let (h, e, he) = (
        model.rnn_hidden as f64,
        model.mixing_embed as f64,
        model.hypernet_embed as f64,
    );
    let steps = shape.max_len as f64;
    let agent_rows = batch as f64 * steps * n;
    let d_in = obs + a + n;
    // fc1, the GRU's input and hidden projections (3 gates each), fc2.
    let agent = 2.0 * agent_rows * (d_in * h + 2.0 * h * 3.0 * h + h * a);
    let mixer_rows = batch as f64 * (steps - 1.0);
    // hyper_w1 (2 layers), hyper_w_final (2 layers), hyper_b1, V (2 layers), then mixing the
    // agents' Qs with w1 and the hidden layer with w_final.
    let mixer =
        2.0 * mixer_rows * (s * he + he * e * n + s * he + he * e + s * e + s * e + e + n * e + e);
    let forward = agent + mixer;
    3.0 * forward + forward
}

/// The model's update rows on `batch` (`update_ms`, `update_cpu_ms`).
fn update_rows(
    rows: &mut Vec<BenchRow>,
    learner: &mut Learner,
    batch: &EpisodeBatch,
    name: &str,
    case: &str,
    metric: &str,
    iters: usize,
) -> Result<f64> {
    let (ms, cpu_ms) = time_updates(learner, batch, iters)?;
    rows.push(BenchRow::new(name, case, metric, ms, "ms"));
    if let Some(cpu) = cpu_ms {
        let cpu_metric = metric.replacen("update_", "update_cpu_", 1);
        rows.push(BenchRow::new(name, case, &cpu_metric, cpu, "ms"));
    }
    Ok(ms)
}

/// `iie bench qmix`: QMIX's update (fused GRU and pymarl's per-step GRUCell), its matmul FLOP
/// count and achieved rate, and the act time.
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
            let flops = qmix_update_flops(shape, &config.model, refs.len());
            let mut learner = Learner::new(config, shape, device, 0)?;
            let suffix = if fused { "" } else { "_per_step_gru" };
            let metric = format!("update_ms{suffix}");
            let ms = update_rows(
                &mut rows,
                &mut learner,
                &batch,
                "qmix",
                case.0,
                &metric,
                iters,
            )?;
            if fused {
                rows.push(BenchRow::new(
                    "qmix",
                    case.0,
                    "update_gflop",
                    flops * 1e-9,
                    "GFLOP",
                ));
                rows.push(BenchRow::new(
                    "qmix",
                    case.0,
                    "update_gflop_per_s",
                    flops * 1e-9 / (ms * 1e-3),
                    "GFLOP/s",
                ));
                let (_, mixed) = case_episodes_mixed(case.0).expect("CASES names its own maps");
                let mixed: Vec<&Episode> = mixed.iter().collect();
                update_rows(
                    &mut rows,
                    &mut learner,
                    &EpisodeBatch::from_episodes(&mixed),
                    "qmix",
                    case.0,
                    "update_ms_mixed_lengths",
                    iters,
                )?;
                act_rows(&mut rows, &mut learner, "qmix", case.0, &episodes[0], quick);
                // The same update on two libtorch threads (both cores of the build machine):
                // what a 2-thread update would buy over the one-thread default.
                tch::set_num_threads(2);
                let timed = time_updates(&mut learner, &batch, iters);
                crate::init_torch_threads();
                rows.push(BenchRow::new(
                    "qmix",
                    case.0,
                    "update_ms_2_threads",
                    timed?.0,
                    "ms",
                ));
            }
        }
    }
    Ok(rows)
}

/// `iie bench <algorithm>` for every algorithm but QMIX: its update and act time on the 3m and
/// 8m batches, with QMIX's update measured in the same call, so the ratio holds on a loaded
/// machine. PPO (MAPPO / IPPO) updates once (its epochs) on a rollout of 8 episodes, the
/// recipes' `parallel_envs`, and its act time includes the draw from the softmax. The
/// value-based learners act with QMIX's RNN agents (the mixer only trains), so their act rows
/// are a check, not a difference.
pub fn algorithm_rows(kind: AlgorithmKind, quick: bool, device: Device) -> Result<Vec<BenchRow>> {
    crate::init_torch_threads();
    let iters = if quick { 3 } else { 15 };
    let name = kind.name();
    let mut rows = Vec::new();
    for case in CASES {
        let (shape, episodes) = case_episodes(case.0).expect("CASES names its own maps");
        let refs: Vec<&Episode> = episodes.iter().collect();
        let batch = EpisodeBatch::from_episodes(&refs);
        let mut learner = Learner::new(LearnerConfig::new(kind), shape, device, 0)?;
        if kind.is_on_policy() {
            let rollout = EpisodeBatch::from_episodes(&refs[..refs.len().min(8)]);
            let metric = "update_ms_8_episodes";
            update_rows(
                &mut rows,
                &mut learner,
                &rollout,
                name,
                case.0,
                metric,
                iters,
            )?;
        } else {
            update_rows(
                &mut rows,
                &mut learner,
                &batch,
                name,
                case.0,
                "update_ms",
                iters,
            )?;
        }
        act_rows(&mut rows, &mut learner, name, case.0, &episodes[0], quick);
        if kind != AlgorithmKind::Qmix {
            let mut qmix = Learner::new(LearnerConfig::new(AlgorithmKind::Qmix), shape, device, 0)?;
            update_rows(
                &mut rows,
                &mut qmix,
                &batch,
                "qmix",
                case.0,
                "update_ms",
                iters,
            )?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qmix_flops_count_every_matmul_by_hand() {
        // 1 episode of 2 steps (1 transition), 2 agents, obs 3, state 4, 2 actions; hidden 5,
        // mixing embed 6, hypernet embed 7.
        let shape = EpisodeShape {
            n_agents: 2,
            obs_dim: 3,
            state_dim: 4,
            n_actions: 2,
            max_len: 2,
        };
        let model = ModelConfig {
            rnn_hidden: 5,
            mixing_embed: 6,
            hypernet_embed: 7,
            ..ModelConfig::default()
        };
        // Agent rows 1*2*2 = 4, input 3+2+2 = 7: fc1 7*5, GRU 2 * 5*15, fc2 5*2 -> 195 MACs.
        let agent = 2.0 * 4.0 * 195.0;
        // Mixer rows 1: w1 4*7 + 7*12, w_final 4*7 + 7*6, b1 4*6, V 4*6 + 6, mix 2*6 + 6 -> 254.
        let mixer = 2.0 * 254.0;
        let expected = 4.0 * (agent + mixer);
        assert_eq!(qmix_update_flops(shape, &model, 1), expected);
        // Linear in the batch.
        assert_eq!(qmix_update_flops(shape, &model, 3), 3.0 * expected);
    }
}

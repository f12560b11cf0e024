//! Benchmark rows shared by every `iie bench <what>`: printed as a table, or as one JSON object
//! per line with `--json`.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::ResettableMultiAgentEnv;
use crate::error::{Error, Result};
use crate::lane_pool::LanePool;
use crate::runner::sample_available;

/// `{"bench": "combat", "case": "3m", "metric": "steps_per_s", "value": 212000.0, "unit": "steps/s"}`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRow {
    pub bench: String,
    pub case: String,
    pub metric: String,
    pub value: f64,
    pub unit: String,
}

impl BenchRow {
    pub fn new(bench: &str, case: impl Into<String>, metric: &str, value: f64, unit: &str) -> Self {
        Self {
            bench: bench.into(),
            case: case.into(),
            metric: metric.into(),
            value,
            unit: unit.into(),
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// One env of [`batched_steps_per_s`] with its own action RNG and seed schedule.
struct BenchLane<E> {
    env: E,
    rng: ChaCha8Rng,
    actions: Vec<usize>,
    seed: u64,
    error: Option<Error>,
}

/// Env steps per second of `envs` stepped together on `pool` for `rounds` calls: each env
/// draws random available actions from its own RNG (inside the timed per-lane work, as
/// `VecEnv.sample_actions` + `step` does) and resets with its next seed when an episode ends.
/// Env `i` starts from seed `i * 1_000_000`, so the lanes play different episodes. Returns
/// the rate and the episodes finished (the same for any thread count: lanes are independent).
pub fn batched_steps_per_s<E: ResettableMultiAgentEnv + Send>(
    envs: Vec<E>,
    pool: &LanePool,
    rounds: usize,
) -> Result<(f64, u64)> {
    let mut lanes = Vec::with_capacity(envs.len());
    for (i, mut env) in envs.into_iter().enumerate() {
        let seed = i as u64 * 1_000_000;
        env.reset(seed)?;
        let n = env.spec().n_agents;
        lanes.push(BenchLane {
            env,
            rng: ChaCha8Rng::seed_from_u64(seed),
            actions: vec![0; n],
            seed,
            error: None,
        });
    }
    let step = |lane: &mut BenchLane<E>| {
        for (a, slot) in lane.actions.iter_mut().enumerate() {
            *slot = sample_available(lane.env.agent_avail(a), &mut lane.rng);
        }
        let done = match lane.env.step(&lane.actions) {
            Ok(r) => r.done(),
            Err(e) => {
                lane.error.get_or_insert(e);
                return;
            }
        };
        if done {
            lane.seed += 1;
            if let Err(e) = lane.env.reset(lane.seed) {
                lane.error.get_or_insert(e);
            }
        }
    };
    let start = Instant::now();
    for _ in 0..rounds {
        pool.for_each(&mut lanes, step);
        if let Some(e) = lanes.iter_mut().find_map(|l| l.error.take()) {
            return Err(e);
        }
    }
    let secs = start.elapsed().as_secs_f64().max(1e-9);
    let episodes = lanes.iter().map(|l| l.seed % 1_000_000).sum();
    Ok(((rounds * lanes.len()) as f64 / secs, episodes))
}

/// `batched_n{N}_t1_steps_per_s` and `..._t2_...` rows of `bench` / `case`: the envs of
/// `make_envs` stepped with [`batched_steps_per_s`] on one and on two threads, the best of
/// three runs each, interleaved so both thread counts see the same machine.
pub fn batched_rows<E, Err>(
    bench: &str,
    case: &str,
    make_envs: impl Fn() -> std::result::Result<Vec<E>, Err>,
    rounds: usize,
) -> std::result::Result<Vec<BenchRow>, Err>
where
    E: ResettableMultiAgentEnv + Send,
    Err: From<Error>,
{
    let pools = [LanePool::new(1)?, LanePool::new(2)?];
    let (mut best, mut n) = ([0.0f64; 2], 0);
    for _ in 0..3 {
        for (pool, best) in pools.iter().zip(&mut best) {
            let envs = make_envs()?;
            n = envs.len();
            *best = best.max(batched_steps_per_s(envs, pool, rounds)?.0);
        }
    }
    Ok(pools
        .iter()
        .zip(best)
        .map(|(pool, value)| {
            let metric = format!("batched_n{n}_t{}_steps_per_s", pool.threads());
            BenchRow::new(bench, case, &metric, value, "steps/s")
        })
        .collect())
}

/// A fixed-width table of rows.
pub fn table(rows: &[BenchRow]) -> String {
    let w = |f: fn(&BenchRow) -> &str, title: &str| {
        rows.iter()
            .map(|r| f(r).len())
            .chain([title.len()])
            .max()
            .unwrap_or(0)
    };
    let (wb, wc, wm) = (
        w(|r| &r.bench, "bench"),
        w(|r| &r.case, "case"),
        w(|r| &r.metric, "metric"),
    );
    let mut out = format!(
        "{:<wb$}  {:<wc$}  {:<wm$}  {:>14}  unit\n",
        "bench", "case", "metric", "value"
    );
    for r in rows {
        out.push_str(&format!(
            "{:<wb$}  {:<wc$}  {:<wm$}  {:>14.2}  {}\n",
            r.bench, r.case, r.metric, r.value, r.unit
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_lanes_play_the_same_episodes_on_any_thread_count() {
        use crate::reference::{PredatorPrey, PredatorPreyConfig};
        let envs = || -> Vec<PredatorPrey> {
            (0..20)
                .map(|_| PredatorPrey::new(PredatorPreyConfig::default()).expect("an env"))
                .collect()
        };
        let mut episodes = Vec::new();
        for threads in [1, 2, 3] {
            let pool = LanePool::new(threads).expect("a pool");
            let (rate, done) = batched_steps_per_s(envs(), &pool, 200).expect("steps");
            assert!(rate.is_finite() && rate > 0.0, "{threads} threads: {rate}");
            episodes.push(done);
        }
        assert!(episodes[0] > 0, "200 steps of 20 envs end some episodes");
        assert_eq!(episodes, vec![episodes[0]; 3]);
    }

    #[test]
    fn json_row_has_the_documented_keys_and_table_aligns() {
        let row = BenchRow::new("combat", "3m", "steps_per_s", 1234.5, "steps/s");
        assert_eq!(
            row.to_json(),
            r#"{"bench":"combat","case":"3m","metric":"steps_per_s","value":1234.5,"unit":"steps/s"}"#
        );
        let t = table(&[
            row.clone(),
            BenchRow::new("combat", "27m_vs_30m", "steps_per_s", 9.0, "steps/s"),
        ]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[1].find("steps_per_s"),
            lines[2].find("steps_per_s"),
            "columns align:\n{t}"
        );
        assert!(lines[2].contains("27m_vs_30m") && lines[1].contains("1234.50"));
    }
}

//! `iie bench iie` rows: one imagination-model training step and one imagination rollout at
//! the paper's sizes, on synthetic segments shaped like a combat map (defaults: 3m-like).

use std::time::Instant;

use iie_framework::bench::BenchRow;
use iie_framework::episode::{Episode, EpisodeShape};
use iie_framework::iie::{Prompt, PromptAblation, PromptSpace, Segment};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::iie::config::ImaginationConfig;
use crate::iie::imagination::ImaginationModel;

/// Sizes of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IieBenchCase {
    pub name: &'static str,
    pub shape: EpisodeShape,
    /// Segment length (transitions) of every training segment and of the rollout.
    pub steps: usize,
    pub batch: usize,
    pub repeats: usize,
    pub config: ImaginationConfig,
}

impl IieBenchCase {
    /// 3 agents, 30-dim observations, 48-dim state, 9 actions, E_max 60 (the paper's 3m).
    pub fn three_m() -> Self {
        Self {
            name: "3m-like",
            shape: EpisodeShape {
                n_agents: 3,
                obs_dim: 30,
                state_dim: 48,
                n_actions: 9,
                max_len: 61,
            },
            steps: 59,
            batch: 16,
            repeats: 3,
            config: ImaginationConfig::default(),
        }
    }
}

fn synthetic_segment(shape: EpisodeShape, steps: usize, rng: &mut ChaCha8Rng) -> Segment {
    let mut v = |n: usize| (0..n).map(|_| rng.random::<f32>()).collect::<Vec<f32>>();
    let avail = vec![true; shape.n_agents * shape.n_actions];
    let mut e = Episode::new(
        shape,
        &v(shape.n_agents * shape.obs_dim),
        &v(shape.state_dim),
        &avail,
    );
    for _ in 0..steps {
        let obs = v(shape.n_agents * shape.obs_dim);
        let state = v(shape.state_dim);
        let actions: Vec<usize> = (0..shape.n_agents)
            .map(|a| (a * 7 + steps) % shape.n_actions)
            .collect();
        e.push(&actions, 0.0, false, false, &obs, &state, &avail);
    }
    Segment {
        episode: e,
        prompt: Prompt {
            timestep_to_go: steps,
            return_to_go: 10,
            influence: 8,
        },
        end_influence: 1.0,
    }
}

/// Median wall-clock of a training step and of a rollout (with a prepended demonstration of
/// half the length). Call `tch::set_num_threads(1)` first for the documented numbers.
pub fn bench_iie(case: IieBenchCase) -> Vec<BenchRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let space = PromptSpace {
        max_timestep: case.shape.max_len - 1,
        return_low: 0.0,
        return_high: 20.0,
    };
    let segs: Vec<Segment> = (0..case.batch)
        .map(|_| synthetic_segment(case.shape, case.steps, &mut rng))
        .collect();
    let refs: Vec<&Segment> = segs.iter().collect();
    let Ok(mut model) = ImaginationModel::new(
        case.shape,
        space,
        PromptAblation::default(),
        case.config,
        tch::Device::Cpu,
    ) else {
        return Vec::new();
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    model.train_step(&refs); // warm-up
    let train: Vec<f64> = (0..case.repeats)
        .map(|_| {
            let t = Instant::now();
            model.train_step(&refs);
            t.elapsed().as_secs_f64()
        })
        .collect();
    let demo = synthetic_segment(case.shape, case.steps / 2, &mut rng);
    let s = &segs[0].episode;
    let avail = vec![true; case.shape.n_agents * case.shape.n_actions];
    let prompt = segs[0].prompt;
    let rollout: Vec<f64> = (0..case.repeats)
        .map(|_| {
            let t = Instant::now();
            let r = model.imagine(
                s.state_at(0),
                s.obs_at(0),
                &avail,
                &prompt,
                Some(&demo),
                &mut rng,
            );
            debug_assert_eq!(r.episode.len(), case.steps);
            t.elapsed().as_secs_f64()
        })
        .collect();
    let tokens = (2 * case.shape.n_agents + 3) * case.steps;
    vec![
        BenchRow::new(
            "iie",
            format!("{} B={} tokens={tokens}", case.name, case.batch),
            "gpt_train_step",
            median(train) * 1e3,
            "ms",
        ),
        BenchRow::new(
            "iie",
            format!("{} T={} demo={}", case.name, case.steps, case.steps / 2),
            "imagination_rollout",
            median(rollout) * 1e3,
            "ms",
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Prints the rows: `cargo test --release -p iie-models --lib print_iie_bench -- --ignored
    /// --nocapture`. Ignored by default because it takes seconds, not because it may fail.
    #[test]
    #[ignore]
    fn print_iie_bench() {
        tch::set_num_threads(1);
        let mut case = IieBenchCase::three_m();
        let var = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
        if let Some(b) = var("IIE_BENCH_BATCH") {
            case.batch = b as usize;
        }
        if let Some(d) = var("IIE_BENCH_DROPOUT") {
            case.config.dropout = d;
        }
        let rows = bench_iie(case);
        assert_eq!(rows.len(), 2);
        assert!(rows.iter().all(|r| r.value.is_finite() && r.value > 0.0));
        print!("{}", iie_framework::bench::table(&rows));
    }
}

//! `iie bench train`: a complete QMIX training (episodes, updates, test phases, checkpoints) as
//! a user runs it, timed end to end. Rows: env steps per wall-second on dense 3m and 8m; without
//! `--quick` also the minutes to the first greedy test phase at >= 95% wins on dense 3m for seeds
//! 0, 1 and 2 (each run to 150k steps; the time is integrated from the logged steps/s up to that
//! phase, so it excludes nothing the run did before it). Each 3m row has a `_pymarl2` twin:
//! pymarl2's tuned QMIX protocol (8 envs in lockstep per update, batch 128, TD(lambda) 0.6,
//! Adam 1e-3, epsilon over 100k), as `recipes/combat_3m_qmix_pymarl2.toml` sets it. The paper
//! protocol's 3m rows also have a `_learner_threads2` twin: the same run bit for bit
//! (`tests/learner_threads.rs`) with `run.learner_threads = 2`, the setting for a run alone on
//! the machine (the target network's forward on the second core).

use std::path::{Path, PathBuf};
use std::time::Instant;

use iie_framework::bench::BenchRow;

use crate::error::{IieError, Result};
use crate::metrics::read_csv;
use crate::recipe::Recipe;
use crate::train::{TrainOptions, Trainer};

/// The paper's QMIX protocol (one env, one update of batch 32 per episode) or pymarl2's.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Protocol {
    Paper,
    Pymarl2,
}

impl Protocol {
    fn suffix(self) -> &'static str {
        match self {
            Self::Paper => "",
            Self::Pymarl2 => "_pymarl2",
        }
    }
}

/// How a case runs: its protocol and `run.learner_threads`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Setup {
    protocol: Protocol,
    learner_threads: usize,
}

impl Setup {
    const PAPER: Self = Self {
        protocol: Protocol::Paper,
        learner_threads: 1,
    };
    const PAPER_TWO_LEARNER_THREADS: Self = Self {
        protocol: Protocol::Paper,
        learner_threads: 2,
    };
    const PYMARL2: Self = Self {
        protocol: Protocol::Pymarl2,
        learner_threads: 1,
    };

    fn suffix(self) -> String {
        let threads = if self.learner_threads == 1 {
            String::new()
        } else {
            format!("_learner_threads{}", self.learner_threads)
        };
        format!("{}{threads}", self.protocol.suffix())
    }
}

fn recipe(
    map: &str,
    setup: Setup,
    seed: u64,
    (t_max, test_interval): (u64, u64),
    runs: &Path,
) -> String {
    let (algorithm, replay, run) = match setup.protocol {
        Protocol::Paper => ("", "", ""),
        Protocol::Pymarl2 => (
            "optimizer = \"adam\"\nlr = 0.001\ntargets = \"td_lambda\"\ntd_lambda = 0.6\n\
             epsilon = { start = 1.0, finish = 0.05, anneal_steps = 100000 }\n",
            "batch_size = 128\n",
            "parallel_envs = 8\n",
        ),
    };
    format!(
        "[env]\nkind = \"combat\"\nmap = \"{map}\"\nreward = \"dense\"\n\n[algorithm]\nkind = \
         \"qmix\"\n{algorithm}\n[replay]\nsave_replay = false\n{replay}\n[run]\nname = \
         \"bench_{map}{}\"\nseed = {seed}\nt_max = {t_max}\ntest_interval = {test_interval}\n\
         test_episodes = 32\ncheckpoint_interval = 0\nruns_dir = {:?}\nlearner_threads = {}\n{run}",
        setup.suffix(),
        runs.display().to_string(),
        setup.learner_threads
    )
}

fn train(text: &str) -> Result<(PathBuf, f64)> {
    let (recipe, resolved) = Recipe::parse("bench train", text, &[])?;
    let started = Instant::now();
    let dir = Trainer::create(recipe, &resolved)?.run(&TrainOptions {
        quiet: true,
        ..Default::default()
    })?;
    Ok((dir, started.elapsed().as_secs_f64()))
}

/// Wall seconds until the first test phase with win rate >= `bar`, from the metrics rows.
fn seconds_to(dir: &Path, bar: f64) -> Result<Option<f64>> {
    let (header, rows) = read_csv(&dir.join("metrics.csv"))?;
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| IieError::Run(format!("{}: no column {name}", dir.display())))
    };
    let (t, win, sps) = (
        col("t_env")?,
        col("test_win_rate")?,
        col("env_steps_per_s")?,
    );
    let mut seconds = 0.0;
    for pair in rows.windows(2) {
        let rate = pair[1][sps];
        if rate.is_finite() && rate > 0.0 {
            seconds += (pair[1][t] - pair[0][t]) / rate;
        }
        if pair[1][win] >= bar {
            return Ok(Some(seconds));
        }
    }
    Ok(None)
}

pub fn rows(quick: bool) -> Result<Vec<BenchRow>> {
    let scratch = std::env::temp_dir().join(format!("iie-bench-train-{}", std::process::id()));
    let out = run_cases(quick, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    out
}

fn run_cases(quick: bool, scratch: &Path) -> Result<Vec<BenchRow>> {
    let mut rows = Vec::new();
    let steps = if quick { 5_000 } else { 30_000 };
    for (map, setup) in [
        ("3m", Setup::PAPER),
        ("3m", Setup::PAPER_TWO_LEARNER_THREADS),
        ("3m", Setup::PYMARL2),
        ("8m", Setup::PAPER),
    ] {
        let (_, secs) = train(&recipe(map, setup, 0, (steps, steps), scratch))?;
        rows.push(BenchRow::new(
            "train",
            format!("{map}{}", setup.suffix()),
            "env_steps_per_s",
            steps as f64 / secs,
            "steps/s",
        ));
    }
    if !quick {
        for setup in [
            Setup::PAPER,
            Setup::PAPER_TWO_LEARNER_THREADS,
            Setup::PYMARL2,
        ] {
            for seed in 0..3 {
                let text = recipe("3m", setup, seed, (150_000, 10_000), scratch);
                let (dir, _) = train(&text)?;
                let minutes = seconds_to(&dir, 0.95)?.map_or(f64::NAN, |s| s / 60.0);
                rows.push(BenchRow::new(
                    "train",
                    format!("3m{}_seed{seed}", setup.suffix()),
                    "minutes_to_95pct",
                    minutes,
                    "min",
                ));
            }
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_protocols_parse_and_pymarl2_sets_its_settings() {
        let runs = Path::new("/tmp/runs");
        let (paper, _) = Recipe::parse(
            "paper",
            &recipe("3m", Setup::PAPER, 1, (100, 50), runs),
            &[],
        )
        .unwrap();
        assert_eq!(paper.run.parallel_envs, 1);
        assert_eq!(paper.replay.batch_size, 32);
        assert_eq!(paper.run.learner_threads, 1);
        let text = recipe("3m", Setup::PYMARL2, 1, (100, 50), runs);
        let (p2, _) = Recipe::parse("pymarl2", &text, &[]).unwrap();
        assert_eq!((p2.run.parallel_envs, p2.replay.batch_size), (8, 128));
        assert_eq!(p2.algorithm.td_lambda, 0.6);
        assert_eq!(p2.run.name, "bench_3m_pymarl2");
        let text = recipe("3m", Setup::PAPER_TWO_LEARNER_THREADS, 1, (100, 50), runs);
        let (two, _) = Recipe::parse("two threads", &text, &[]).unwrap();
        assert_eq!(two.run.learner_threads, 2);
        assert_eq!((two.run.parallel_envs, two.replay.batch_size), (1, 32));
        assert_eq!(two.run.name, "bench_3m_learner_threads2");
    }

    #[test]
    fn time_to_the_bar_integrates_the_logged_rates_up_to_the_first_phase_above_it() {
        let tmp = tempfile::tempdir().unwrap();
        let csv =
            "t_env,test_win_rate,env_steps_per_s\n0,0,\n1000,0.5,100\n2000,0.96,50\n3000,1,10\n";
        std::fs::write(tmp.path().join("metrics.csv"), csv).unwrap();
        // 1000 steps at 100/s, then 1000 at 50/s.
        assert_eq!(seconds_to(tmp.path(), 0.95).unwrap(), Some(30.0));
        assert_eq!(seconds_to(tmp.path(), 1.01).unwrap(), None);
    }
}

//! `iie bench train`: a complete QMIX training (episodes, updates, test phases, checkpoints) as
//! a user runs it, timed end to end. Rows: env steps per wall-second on dense 3m and 8m; without
//! `--quick` also the minutes to the first greedy test phase at >= 95% wins on dense 3m for seeds
//! 0, 1 and 2 (each run to 150k steps; the time is integrated from the logged steps/s up to that
//! phase, so it excludes nothing the run did before it).

use std::path::{Path, PathBuf};
use std::time::Instant;

use iie_framework::bench::BenchRow;

use crate::error::{IieError, Result};
use crate::metrics::read_csv;
use crate::recipe::Recipe;
use crate::train::{TrainOptions, Trainer};

fn recipe(map: &str, seed: u64, t_max: u64, test_interval: u64, runs: &Path) -> String {
    format!(
        "[env]\nkind = \"combat\"\nmap = \"{map}\"\nreward = \"dense\"\n\n[algorithm]\nkind = \
         \"qmix\"\n\n[replay]\nsave_replay = false\n\n[run]\nname = \"bench_{map}\"\nseed = {seed}\n\
         t_max = {t_max}\ntest_interval = {test_interval}\ntest_episodes = 32\n\
         checkpoint_interval = 0\nruns_dir = {:?}\n",
        runs.display().to_string()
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
    for map in ["3m", "8m"] {
        let (_, secs) = train(&recipe(map, 0, steps, steps, scratch))?;
        rows.push(BenchRow::new(
            "train",
            map,
            "env_steps_per_s",
            steps as f64 / secs,
            "steps/s",
        ));
    }
    if !quick {
        for seed in 0..3 {
            let (dir, _) = train(&recipe("3m", seed, 150_000, 10_000, scratch))?;
            let minutes = seconds_to(&dir, 0.95)?.map_or(f64::NAN, |s| s / 60.0);
            rows.push(BenchRow::new(
                "train",
                format!("3m_seed{seed}"),
                "minutes_to_95pct",
                minutes,
                "min",
            ));
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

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

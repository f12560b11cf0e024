//! The `iie` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use iie::commands;
use iie::recipe::Recipe;
use iie::train::{TrainOptions, Trainer};

#[derive(Parser, Debug)]
#[command(
    name = "iie",
    version,
    about = "Imagine, Initialize, and Explore: train and study cooperative MARL agents"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train from a recipe; results go to runs/<name>/<timestamp>/.
    Train {
        recipe: PathBuf,
        /// Override a recipe value, e.g. --set run.t_max=20000 --set env.map=8m
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress output.
        #[arg(long)]
        quiet: bool,
    },
    /// Continue a run from its latest checkpoint.
    Resume {
        run_dir: PathBuf,
        #[arg(long)]
        quiet: bool,
        /// Extend the run's budget to this many env steps (recorded in its recipe.toml).
        #[arg(long)]
        t_max: Option<u64>,
    },
    /// Play greedy episodes with a run's latest checkpoint.
    Eval {
        run_dir: PathBuf,
        #[arg(long, default_value_t = 32)]
        episodes: usize,
        /// Write an HTML replay of the first episode.
        #[arg(long)]
        replay: Option<PathBuf>,
    },
    /// Plot a metric of several runs (runs sharing a parent directory are one series).
    Plot {
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        #[arg(short, long, default_value = "curves.png")]
        out: PathBuf,
        #[arg(long, default_value = "test_win_rate")]
        metric: String,
    },
    /// List env kinds, algorithms and recipes.
    List {
        #[arg(long, default_value = "recipes")]
        recipes: PathBuf,
    },
    /// Validate a recipe without running it.
    Check {
        recipe: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run the adapter conformance suite on a recipe's env.
    Conformance { recipe: PathBuf },
    /// Benchmarks: `qmix` (learner update and action selection), `iie` (imagination model
    /// training and rollouts, 3m-sized), `combat`, `particles`, `pettingzoo`, `mujoco`.
    Bench {
        what: String,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
        /// Fewer repetitions.
        #[arg(long)]
        quick: bool,
    },
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Train { recipe, set, quiet } => {
            let (r, resolved) = Recipe::load(&recipe, &set)?;
            let trainer = Trainer::create(r, &resolved)?;
            eprintln!("run directory: {}", trainer.dir.display());
            let dir = trainer.run(&TrainOptions {
                quiet,
                crash_at: None,
            })?;
            println!("{}", dir.display());
        }
        Command::Resume {
            run_dir,
            quiet,
            t_max,
        } => {
            let trainer = Trainer::resume_with(&run_dir, t_max)
                .with_context(|| format!("resuming {}", run_dir.display()))?;
            for w in &trainer.resume_warnings {
                eprintln!("warning: {w}");
            }
            if trainer.is_finished() {
                eprintln!(
                    "{} finished at t_env {} (run.t_max {}): nothing to do; `iie resume --t-max N` \
                     extends it",
                    run_dir.display(),
                    trainer.state.t_env,
                    trainer.recipe.run.t_max
                );
                println!("{}", run_dir.display());
                return Ok(ExitCode::SUCCESS);
            }
            eprintln!(
                "resuming {} at t_env {}",
                run_dir.display(),
                trainer.state.t_env
            );
            let dir = trainer.run(&TrainOptions {
                quiet,
                crash_at: None,
            })?;
            println!("{}", dir.display());
        }
        Command::Eval {
            run_dir,
            episodes,
            replay,
        } => {
            let r = commands::eval(&run_dir, episodes, replay.as_deref())?;
            println!(
                "{} greedy episodes from {}: return {:.3}, win rate {:.1}%, length {:.1}",
                r.episodes,
                r.checkpoint,
                r.return_mean,
                r.win_rate * 100.0,
                r.ep_length_mean
            );
            if let Some(p) = replay {
                println!("replay: {}", p.display());
            }
        }
        Command::Plot { runs, out, metric } => {
            let series = iie::plot::load_series(&runs, &metric)?;
            iie::plot::draw(&series, &metric, &out)?;
            println!("{}", out.display());
        }
        Command::List { recipes } => print!("{}", commands::list(&recipes)),
        Command::Check { recipe, set } => println!("{}", commands::check(&recipe, &set)?),
        Command::Conformance { recipe } => {
            let (passed, report) = commands::conformance(&recipe)?;
            println!("{report}");
            if !passed {
                return Ok(ExitCode::FAILURE);
            }
        }
        Command::Bench { what, json, quick } => {
            let rows = commands::bench(&what, quick)?;
            if json {
                for r in &rows {
                    println!("{}", r.to_json());
                }
            } else {
                print!("{}", iie_framework::bench::table(&rows));
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", render(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error chain on one line, without repeating a cause whose text an outer message already
/// includes (`IieError::Io` prints its source, which anyhow's `{:#}` would print again).
fn render(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if text.is_empty() || out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    if out.is_empty() {
        out.push_str("unknown error (no message)");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_io_error_is_printed_once() {
        let source = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let e = anyhow::Error::new(iie::IieError::Io {
            path: "runs/x/recipe.toml".into(),
            source,
        })
        .context("resuming runs/x");
        assert_eq!(
            render(&e),
            "resuming runs/x: runs/x/recipe.toml: No such file"
        );
    }
}

//! The `iie` command line as a library: `iie::cli::main()` is the whole `iie` binary, and
//! [`main_with`] is the same for a binary that links its own env kinds (a user's crate gets
//! train / resume / eval / plot / list / check / conformance / bench in one line).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::commands;
use crate::error::IieError;
use crate::recipe::Recipe;
use crate::registry::{self, Adapter};
use crate::train::{TrainOptions, Trainer};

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
    /// Plot a metric of several runs (runs sharing a parent directory, or a sweep entry, are one
    /// series: their mean and its 95% confidence band over seeds).
    Plot {
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        #[arg(short, long, default_value = "curves.png")]
        out: PathBuf,
        #[arg(long, default_value = "test_win_rate")]
        metric: String,
    },
    /// Where each IIE run's returning method starts episodes, read at its latest checkpoint:
    /// writes the returned states, a 2-D t-SNE of them (coloured by method and by the return
    /// explored from there; the paper's Fig. 4h) and a summary table. The runs are unchanged.
    Returned {
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        #[arg(short, long, default_value = "returned")]
        out: PathBuf,
        /// Returned episodes per run.
        #[arg(long, default_value_t = 200)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value_t = 30.0)]
        perplexity: f32,
        #[arg(long, default_value_t = 1000)]
        epochs: usize,
    },
    /// Summarize runs over seeds: final / best / mean-over-the-run test win rate (mean +- 95%
    /// CI), steps to 80% and 95%, wall-clock; writes report.md, report.csv and test_win_rate.png.
    Report {
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(short, long, default_value = "report")]
        out: PathBuf,
    },
    /// Run a sweep file (recipes x seeds x --set grid): here, `--jobs` at a time, resuming
    /// unfinished runs and skipping finished ones; or as a Slurm array job (`--backend slurm`).
    /// `iie sweep status FILE` shows where each entry stands.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Sweep {
        #[command(subcommand)]
        action: Option<SweepAction>,
        #[arg(required = true)]
        file: Option<PathBuf>,
        /// `local` or `slurm`.
        #[arg(long, default_value = "local")]
        backend: String,
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Run only entry N (what each Slurm array task does).
        #[arg(long)]
        task: Option<usize>,
        #[arg(long)]
        partition: Option<String>,
        /// Slurm time limit, e.g. 12:00:00.
        #[arg(long)]
        time: Option<String>,
        #[arg(long, default_value_t = 0)]
        gpus: u32,
        /// Slurm: write the script, do not submit it.
        #[arg(long)]
        dry_run: bool,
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
    /// Benchmarks: `qmix` (learner update, its FLOPs and GFLOP/s, and action selection), `vdn`,
    /// `cw_qmix`, `ow_qmix`, `qplex`, `mappo`, `ippo` (the same for that algorithm, next to
    /// QMIX's update), `algorithms` (all of them), `train` (whole QMIX trainings:
    /// env steps/s on 3m and 8m, minutes to 95% on 3m), `iie` (imagination model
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

#[derive(Subcommand, Debug)]
enum SweepAction {
    /// One line per entry: pending / running / done / failed / interrupted, t_env of t_max,
    /// last test win rate (from the run dirs, and squeue / sacct for a submitted Slurm sweep).
    Status { file: PathBuf },
}

fn run(cli: Cli) -> crate::Result<ExitCode> {
    match cli.command {
        Command::Train { recipe, set, quiet } => {
            let (r, resolved) = Recipe::load(&recipe, &set)?;
            let trainer = Trainer::create(r, &resolved)?;
            eprintln!("run directory: {}", trainer.dir.display());
            let dir = trainer.run(&interruptible(quiet)?)?;
            println!("{}", dir.display());
        }
        Command::Resume {
            run_dir,
            quiet,
            t_max,
        } => {
            let trainer = Trainer::resume_with(&run_dir, t_max)
                .map_err(|e| IieError::Run(format!("resuming {}: {e}", run_dir.display())))?;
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
            let dir = trainer.run(&interruptible(quiet)?)?;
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
            let series = crate::plot::load_series(&runs, &metric)?;
            crate::plot::draw(&series, &metric, &out)?;
            println!("{}", out.display());
        }
        Command::Returned {
            runs,
            out,
            episodes,
            seed,
            perplexity,
            epochs,
        } => {
            let options = crate::returned::ReturnedOptions {
                episodes,
                seed,
                tsne: crate::tsne::TsneSettings {
                    perplexity,
                    epochs,
                    seed,
                    ..Default::default()
                },
                out: out.clone(),
            };
            print!("{}", crate::returned::write(&runs, &options)?);
            println!("written to {}", out.display());
        }
        Command::Report { dirs, out } => {
            print!("{}", crate::report::write(&dirs, &out)?);
            println!("written to {}", out.display());
        }
        Command::Sweep {
            action: Some(SweepAction::Status { file }),
            ..
        } => {
            let sweep = crate::sweep::SweepFile::load(&file)?;
            print!("{}", crate::sweep::status::report(&sweep)?);
        }
        Command::Sweep {
            action: None,
            file,
            backend,
            jobs,
            task,
            partition,
            time,
            gpus,
            dry_run,
        } => {
            let file = file.ok_or_else(|| IieError::Run("iie sweep: give a sweep file".into()))?;
            let sweep = crate::sweep::SweepFile::load(&file)?;
            if let Some(n) = task {
                return sweep_task(&sweep, n);
            }
            let exe = std::env::current_exe()
                .map_err(|e| IieError::Run(format!("cannot find the iie binary: {e}")))?;
            match backend.as_str() {
                "local" => {
                    let failed = crate::sweep::run_local(&sweep, jobs, &exe)?;
                    if failed > 0 {
                        eprintln!("{failed} run(s) failed; run the sweep again to retry them");
                        return Ok(ExitCode::FAILURE);
                    }
                }
                "slurm" => {
                    let script = crate::sweep::slurm_script(
                        &sweep,
                        &file,
                        &exe,
                        partition.as_deref(),
                        time.as_deref(),
                        gpus,
                    );
                    let (path, job) =
                        crate::sweep::slurm::write_and_submit(&sweep, &script, dry_run)?;
                    println!("{}", path.display());
                    if let Some(id) = job {
                        println!(
                            "submitted array job {id}; `iie sweep status {}` shows its entries",
                            file.display()
                        );
                    }
                }
                other => {
                    return Err(IieError::Run(format!(
                        "unknown --backend `{other}`; valid: local, slurm"
                    )))
                }
            }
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

/// The `iie` binary: parses `std::env::args`, runs the command, prints errors on one line.
pub fn main() -> ExitCode {
    main_with(&[])
}

/// [`main`] for a binary that adds env kinds of its own (registered before anything runs).
pub fn main_with(adapters: &[Adapter]) -> ExitCode {
    for a in adapters {
        registry::register(*a);
    }
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e @ IieError::Interrupted { .. }) => {
            eprintln!("{e}");
            ExitCode::from(crate::signals::INTERRUPTED_EXIT)
        }
        Err(e) => {
            eprintln!("error: {}", render(&e));
            ExitCode::FAILURE
        }
    }
}

/// Options for a CLI training: SIGTERM / SIGINT checkpoint and stop it.
fn interruptible(quiet: bool) -> crate::Result<TrainOptions> {
    Ok(TrainOptions {
        quiet,
        crash_at: None,
        stop: Some(crate::signals::install()?),
    })
}

/// One sweep entry in this process (a Slurm task): start, resume or skip it, and record how it
/// ended for `iie sweep status`.
fn sweep_task(sweep: &crate::sweep::SweepFile, n: usize) -> crate::Result<ExitCode> {
    let entries = sweep.entries();
    let entry = entries.get(n).ok_or_else(|| {
        IieError::Run(format!(
            "--task {n}: the sweep has {} entries",
            entries.len()
        ))
    })?;
    let result = run_entry(entry);
    let code = match &result {
        Ok(_) => "0".to_string(),
        Err(IieError::Interrupted { .. }) => crate::signals::INTERRUPTED_EXIT.to_string(),
        Err(_) => "1".to_string(),
    };
    if let Err(e) = crate::sweep::record_exit(entry, &code) {
        eprintln!("warning: {}", render(&e));
    }
    result
}

fn run_entry(entry: &crate::sweep::Entry) -> crate::Result<ExitCode> {
    let options = interruptible(true)?;
    let trainer = match crate::sweep::plan(entry)? {
        crate::sweep::Plan::Finished(dir) => {
            println!("{}: finished before ({})", entry.id, dir.display());
            return Ok(ExitCode::SUCCESS);
        }
        crate::sweep::Plan::Resume(dir) => {
            println!("{}: resuming {}", entry.id, dir.display());
            Trainer::resume(&dir)?
        }
        crate::sweep::Plan::Start => {
            crate::sweep::announce_set_aside(entry)?;
            let (recipe, resolved) = Recipe::load(&entry.recipe, &entry.overrides)?;
            Trainer::create(recipe, &resolved)?
        }
    };
    println!("{}: {}", entry.id, trainer.run(&options)?.display());
    Ok(ExitCode::SUCCESS)
}

/// The error and its sources on one line, without repeating a source whose text an outer
/// message already includes (`IieError::Io` prints its source in its own message).
fn render(e: &dyn std::error::Error) -> String {
    let mut out = String::new();
    let mut next: Option<&dyn std::error::Error> = Some(e);
    while let Some(cause) = next {
        let text = cause.to_string();
        if !text.is_empty() && !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
        next = cause.source();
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
        let e = IieError::Io {
            path: "runs/x/recipe.toml".into(),
            source,
        };
        assert_eq!(render(&e), "runs/x/recipe.toml: No such file");
    }
}

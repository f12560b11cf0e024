//! `iie sweep` through the binary: a local sweep runs every entry, a second run skips finished
//! ones and resumes a crashed one; `--task` runs one entry; the Slurm backend writes its script;
//! `iie sweep status` follows the entries through all of it.

use iie::recipe::Recipe;
use iie::sweep::SweepFile;
use iie::train::{TrainOptions, Trainer};

mod common;

use common::{iie, text};

#[test]
fn a_local_sweep_runs_skips_finished_and_resumes_crashed_entries() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    std::fs::write(
        cwd.join("pp.toml"),
        common::predator_prey_recipe(
            "",
            "t_max = 300\ntest_interval = 150\ntest_episodes = 2\ncheckpoint_interval = 100",
        ),
    )
    .unwrap();
    let write_sweep = |seeds: &str| {
        let s = format!(
            "name = \"t\"\nout = \"out\"\nrecipes = [\"pp.toml\"]\nseeds = {seeds}\n[grid]\n\"algorithm.lr\" = [0.0005]\n"
        );
        std::fs::write(cwd.join("sweep.toml"), s).unwrap();
    };
    write_sweep("[0, 1]");
    let o = iie(&["sweep", "sweep.toml", "--jobs", "2"], cwd);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(text(&o).matches(": done").count(), 2, "{}", text(&o));

    let status = |cwd: &std::path::Path| {
        let o = iie(&["sweep", "status", "sweep.toml"], cwd);
        assert!(o.status.success(), "{}", text(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };

    // Seed 2 crashed before the sweep gets to it: the sweep resumes its run.
    write_sweep("[0, 1, 2]");
    let s = status(cwd);
    assert!(s.contains("1 pending, 2 done"), "{s}");
    assert!(s.contains("t_env 300/300"), "{s}");
    assert!(
        s.lines()
            .any(|l| l.contains("seed2") && l.contains("pending") && l.contains("t_env -/300")),
        "{s}"
    );
    let sweep = SweepFile::load(&cwd.join("sweep.toml")).unwrap();
    let entry = sweep.entries().pop().unwrap();
    let (recipe, resolved) = Recipe::load(&cwd.join("pp.toml"), &entry.overrides).unwrap();
    std::env::set_current_dir(cwd).unwrap();
    let crashed = Trainer::create(recipe, &resolved)
        .unwrap()
        .run(&TrainOptions {
            quiet: true,
            crash_at: Some(150),
            ..Default::default()
        })
        .unwrap();
    let s = status(cwd);
    assert!(s.contains("2 done, 1 interrupted"), "{s}");
    assert!(
        s.lines()
            .any(|l| l.contains("seed2") && l.contains("interrupted") && !l.contains("t_env -/")),
        "{s}"
    );
    let o = iie(&["sweep", "sweep.toml", "--jobs", "2"], cwd);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(status(cwd).contains("3 done"), "{}", status(cwd));
    assert_eq!(out.matches("finished before, skipped").count(), 2, "{out}");
    assert!(out.contains("seed2: resuming"), "{out}");
    let state = iie::checkpoint::read_state(
        &iie::checkpoint::latest(&cwd.join(&crashed))
            .unwrap()
            .unwrap(),
    )
    .unwrap();
    assert!(
        state.t_env >= 300,
        "the crashed run finished: {}",
        state.t_env
    );

    let o = iie(&["sweep", "sweep.toml", "--task", "0"], cwd);
    assert!(
        o.status.success() && text(&o).contains("finished before"),
        "{}",
        text(&o)
    );
    let o = iie(
        &["sweep", "sweep.toml", "--backend", "slurm", "--dry-run"],
        cwd,
    );
    assert!(o.status.success(), "{}", text(&o));
    let script = std::fs::read_to_string(cwd.join("out/sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-2"), "{script}");

    // A results folder in git keeps metrics, not checkpoints (they are ignored): a finished run
    // is still skipped, and one that stopped before its end is set aside and started over.
    let home = |s: u32| cwd.join(format!("out/pp__algorithm.lr=0.0005/seed{s}"));
    let only_run = |s: u32| {
        let runs: Vec<_> = std::fs::read_dir(home(s).join("run")).unwrap().collect();
        assert_eq!(runs.len(), 1, "seed{s}: {runs:?}");
        runs.into_iter().next().unwrap().unwrap().path()
    };
    for s in [0, 1] {
        std::fs::remove_dir_all(only_run(s).join("checkpoints")).unwrap();
    }
    let stopped = only_run(1).join("metrics.csv");
    let metrics = std::fs::read_to_string(&stopped).unwrap();
    let first_row: Vec<&str> = metrics.lines().take(2).collect();
    std::fs::write(&stopped, first_row.join("\n") + "\n").unwrap();
    let o = iie(&["sweep", "sweep.toml", "--jobs", "2"], cwd);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert_eq!(out.matches("finished before, skipped").count(), 2, "{out}");
    assert!(
        out.contains("seed1: a run without a checkpoint set aside"),
        "{out}"
    );
    assert!(out.contains("seed1: started"), "{out}");
    let set_aside: Vec<_> = std::fs::read_dir(home(1).join(iie::sweep::ABANDONED_DIR))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(set_aside.len(), 1, "{set_aside:?}");
    assert_eq!(
        std::fs::read_to_string(set_aside[0].join("metrics.csv")).unwrap(),
        first_row.join("\n") + "\n",
        "the stopped run is kept as it was"
    );
    assert!(
        iie::sweep::finished(&only_run(1)).unwrap(),
        "seed1 ran again to its end"
    );
    assert!(status(cwd).contains("3 done"), "{}", status(cwd));
}

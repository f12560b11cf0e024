//! `iie sweep FILE`: recipes x seeds x `--set` grids, run on this machine with bounded
//! parallelism, or written out as a Slurm array job. Each entry of the sweep owns one directory
//! (`<out>/<entry>/seed<s>/`), so running the sweep again (or a requeued Slurm task) resumes the
//! entry's run from its checkpoint instead of starting over, and skips finished ones.
//!
//! ```toml
//! name = "sparse_3m"
//! out = "sweeps/sparse_3m"
//! recipes = ["recipes/combat_3m_sparse_qmix.toml", "recipes/combat_3m_sparse_iie.toml"]
//! seeds = [0, 1, 2]
//! [grid]                       # optional: every combination is one more entry
//! "algorithm.lr" = [0.0005, 0.001]
//! ```
//!
//! [`slurm`] writes and submits the array job and asks Slurm about it; [`status`] is
//! `iie sweep status`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use serde::Deserialize;

use crate::error::{IieError, Result};

pub mod slurm;
pub mod status;

pub use slurm::slurm_script;

/// The `run.name` every entry trains under, so its runs live at `<out>/<entry>/seed<s>/run/`.
pub const RUN_NAME: &str = "run";

/// Where the last `iie` process that ran an entry left its exit status (`0`, `75`, `signal 9`),
/// for `iie sweep status`: a run dir alone cannot tell "failed" from "stopped".
pub const EXIT_FILE: &str = "last_exit";

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    pub name: String,
    pub out: PathBuf,
    pub recipes: Vec<PathBuf>,
    pub seeds: Vec<u64>,
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
}

/// One run of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// `<recipe stem>[__key=value...]/seed<s>`, unique in the sweep.
    pub id: String,
    pub recipe: PathBuf,
    pub seed: u64,
    /// `key=value` overrides (the grid's, then the seed and where the run goes).
    pub overrides: Vec<String>,
    /// Where the entry's run directory lives (`<out>/<id>`).
    pub home: PathBuf,
}

impl SweepFile {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| IieError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let sweep: Self = toml::from_str(&text)
            .map_err(|e| IieError::Run(format!("{}: {}", path.display(), e.message().trim())))?;
        if sweep.recipes.is_empty() || sweep.seeds.is_empty() {
            return Err(IieError::Run(format!(
                "{}: `recipes` and `seeds` must each list at least one",
                path.display()
            )));
        }
        // Caught here, once, rather than by every entry's `iie train`.
        let moved = sweep.grid.keys().find_map(|k| {
            let to = crate::recipe::layout::moved_to(k)?;
            Some((k, to, k.rsplit('.').next().unwrap_or(k)))
        });
        if let Some((k, to, key)) = moved {
            return Err(IieError::Run(format!(
                "{}: grid key `{k}` moved to [{to}]: write \"{to}.{key}\"",
                path.display()
            )));
        }
        if let Some((k, _)) = sweep.grid.iter().find(|(_, v)| v.is_empty()) {
            return Err(IieError::Run(format!(
                "{}: grid key `{k}` lists no values",
                path.display()
            )));
        }
        Ok(sweep)
    }

    /// Every entry: recipes x grid combinations x seeds, in that order.
    pub fn entries(&self) -> Vec<Entry> {
        let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
        for (key, values) in &self.grid {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((key.clone(), v.to_string()));
                        c
                    })
                })
                .collect();
        }
        let mut out = Vec::new();
        for recipe in &self.recipes {
            let stem = recipe
                .file_stem()
                .map_or("recipe".into(), |s| s.to_string_lossy().into_owned());
            for combo in &combos {
                let tag: String = combo
                    .iter()
                    .map(|(k, v)| format!("__{k}={}", v.trim_matches('"')))
                    .collect();
                for &seed in &self.seeds {
                    let id = format!("{stem}{tag}/seed{seed}").replace([' ', '\\'], "_");
                    let home = self.out.join(&id);
                    let mut overrides: Vec<String> =
                        combo.iter().map(|(k, v)| format!("{k}={v}")).collect();
                    overrides.push(format!("run.seed={seed}"));
                    overrides.push(format!("run.runs_dir={:?}", home.display().to_string()));
                    overrides.push(format!("run.name={RUN_NAME:?}"));
                    out.push(Entry {
                        id,
                        recipe: recipe.clone(),
                        seed,
                        overrides,
                        home,
                    });
                }
            }
        }
        out
    }
}

/// What running an entry does now.
#[derive(Debug, Clone, PartialEq)]
pub enum Plan {
    Start,
    Resume(PathBuf),
    Finished(PathBuf),
}

/// The entry's newest run dir (`<home>/run/<timestamp>/`), with or without a checkpoint.
pub fn run_dir(entry: &Entry) -> Option<PathBuf> {
    newest_run(entry, |_| true)
}

fn newest_run(entry: &Entry, keep: impl Fn(&Path) -> bool) -> Option<PathBuf> {
    let dirs = std::fs::read_dir(entry.home.join(RUN_NAME)).ok()?;
    let mut runs: Vec<PathBuf> = dirs
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && keep(p))
        .collect();
    runs.sort();
    runs.pop()
}

/// The entry, without its seed (`<recipe stem>[__key=value...]`), that trained the run dir
/// `<out>/<entry>/seed<s>/run/<timestamp>/`; `None` for a dir not laid out so. Every entry's
/// `run.name` is [`RUN_NAME`], so only the path tells the recipes of a sweep apart by name.
pub fn entry_of(run_dir: &Path) -> Option<String> {
    // A relative argument (`iie report seed0`) has no parents to read until made absolute.
    let abs = std::fs::canonicalize(run_dir).unwrap_or_else(|_| run_dir.to_path_buf());
    let name_dir = abs.parent()?;
    let seed_dir = name_dir.parent()?;
    let entry = seed_dir.parent()?.file_name()?.to_str()?;
    let seed = seed_dir.file_name()?.to_str()?.strip_prefix("seed")?;
    let is_seed = !seed.is_empty() && seed.bytes().all(|b| b.is_ascii_digit());
    (name_dir.file_name()? == RUN_NAME && is_seed).then(|| entry.to_string())
}

/// Whether the run in `dir` reached its `t_max` and ran its final test there: from its latest
/// checkpoint, or, for a run kept without checkpoints (a results folder in git keeps metrics
/// only: checkpoints are ignored), from the last row of its `metrics.csv`.
pub fn finished(dir: &Path) -> Result<bool> {
    let Ok((recipe, _)) = crate::recipe::Recipe::load(&dir.join("recipe.toml"), &[]) else {
        return Ok(false);
    };
    let t_max = recipe.run.t_max;
    Ok(match crate::checkpoint::latest(dir)? {
        Some(c) => {
            let s = crate::checkpoint::read_state(&c)?;
            s.t_env >= t_max && s.last_test_t == Some(s.t_env)
        }
        None => logged_final_test(dir, t_max),
    })
}

/// Whether the last row of `dir/metrics.csv` is at `t_max` or later and holds a test result.
fn logged_final_test(dir: &Path, t_max: u64) -> bool {
    let Ok((header, rows)) = crate::metrics::read_csv(&dir.join("metrics.csv")) else {
        return false;
    };
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(t), Some(test), Some(last)) = (col("t_env"), col("test_return_mean"), rows.last())
    else {
        return false;
    };
    last.get(t).is_some_and(|&t| t >= t_max as f64) && last.get(test).is_some_and(|v| v.is_finite())
}

/// What to do for `entry`: resume its newest run that has a checkpoint, skip it if that run
/// (or, with no checkpoint anywhere, its newest run) is finished, else start it.
pub fn plan(entry: &Entry) -> Result<Plan> {
    if let Some(dir) = newest_run(entry, |p| p.join("checkpoints/latest").exists()) {
        return Ok(if finished(&dir)? {
            Plan::Finished(dir)
        } else {
            Plan::Resume(dir)
        });
    }
    if let Some(dir) = newest_run(entry, |_| true) {
        if finished(&dir)? {
            return Ok(Plan::Finished(dir));
        }
    }
    Ok(Plan::Start)
}

/// Where [`set_aside_unresumable`] moves runs that cannot be resumed (`<home>/abandoned/`), out
/// of the `seed<s>/run/*` glob that `iie report` and `iie plot` are pointed at.
pub const ABANDONED_DIR: &str = "abandoned";

/// Before [`Plan::Start`]: moves the entry's runs that stopped without a checkpoint (or lost it)
/// to [`ABANDONED_DIR`], so the restarted run is the only one under `run/`. Nothing is deleted.
/// Refuses if a process holds one of them. Returns where each one went.
pub fn set_aside_unresumable(entry: &Entry) -> Result<Vec<PathBuf>> {
    let Ok(dirs) = std::fs::read_dir(entry.home.join(RUN_NAME)) else {
        return Ok(Vec::new());
    };
    let mut moved = Vec::new();
    let mut runs: Vec<PathBuf> = dirs.filter_map(|e| e.ok().map(|e| e.path())).collect();
    runs.sort();
    for dir in runs.into_iter().filter(|p| p.is_dir()) {
        if dir.join("checkpoints/latest").exists() || finished(&dir)? {
            continue;
        }
        let _hold = crate::run_dir::lock(&dir)?;
        let parent = entry.home.join(ABANDONED_DIR);
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| IieError::Io { path, source }
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent))?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut to = parent.join(&name);
        let mut n = 1;
        while to.exists() {
            to = parent.join(format!("{name}-{n}"));
            n += 1;
        }
        std::fs::rename(&dir, &to).map_err(io(&dir))?;
        moved.push(to);
    }
    Ok(moved)
}

/// [`set_aside_unresumable`], saying on stdout where each run went (local and Slurm backends).
pub fn announce_set_aside(entry: &Entry) -> Result<()> {
    for to in set_aside_unresumable(entry)? {
        println!(
            "{}: a run without a checkpoint set aside in {}",
            entry.id,
            to.display()
        );
    }
    Ok(())
}

/// Records how the process that ran `entry` ended (see [`EXIT_FILE`]).
pub fn record_exit(entry: &Entry, status: &str) -> Result<()> {
    let path = entry.home.join(EXIT_FILE);
    std::fs::create_dir_all(&entry.home)
        .and_then(|()| std::fs::write(&path, format!("{status}\n")))
        .map_err(|source| IieError::Io {
            path: path.display().to_string(),
            source,
        })
}

/// [`record_exit`]'s text for a child's exit status.
pub fn exit_text(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => code.to_string(),
        (None, Some(sig)) => format!("signal {sig}"),
        (None, None) => "unknown".into(),
    }
}

/// The `iie` command that carries out `plan` for `entry` (`None`: nothing to do).
pub fn command(exe: &Path, entry: &Entry, plan: &Plan) -> Option<Command> {
    let mut c = Command::new(exe);
    match plan {
        Plan::Finished(_) => return None,
        Plan::Start => {
            c.arg("train").arg(&entry.recipe).arg("--quiet");
            for o in &entry.overrides {
                c.arg("--set").arg(o);
            }
        }
        Plan::Resume(dir) => {
            c.arg("resume").arg(dir).arg("--quiet");
        }
    }
    Some(c)
}

/// Runs every entry on this machine, `jobs` at a time; one line per entry as it ends. Returns
/// how many failed.
pub fn run_local(sweep: &SweepFile, jobs: usize, exe: &Path) -> Result<usize> {
    let entries = sweep.entries();
    let total = entries.len();
    let mut pending = entries.into_iter().enumerate();
    let mut running: Vec<(usize, Entry, Child)> = Vec::new();
    let mut failed = 0;
    loop {
        while running.len() < jobs.max(1) {
            let Some((i, entry)) = pending.next() else {
                break;
            };
            let plan = plan(&entry)?;
            if matches!(plan, Plan::Start) {
                announce_set_aside(&entry)?;
            }
            let Some(mut cmd) = command(exe, &entry, &plan) else {
                println!("[{}/{total}] {}: finished before, skipped", i + 1, entry.id);
                continue;
            };
            std::fs::create_dir_all(&entry.home).map_err(|source| IieError::Io {
                path: entry.home.display().to_string(),
                source,
            })?;
            let log = entry.home.join("sweep.log");
            let file = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
                .map_err(|source| IieError::Io {
                    path: log.display().to_string(),
                    source,
                })?;
            let err = file.try_clone().map_err(|source| IieError::Io {
                path: log.display().to_string(),
                source,
            })?;
            let child = cmd
                .stdout(Stdio::from(file))
                .stderr(Stdio::from(err))
                .spawn()
                .map_err(|e| IieError::Run(format!("starting {}: {e}", exe.display())))?;
            let verb = if matches!(plan, Plan::Resume(_)) {
                "resuming"
            } else {
                "started"
            };
            println!("[{}/{total}] {}: {verb}", i + 1, entry.id);
            running.push((i, entry, child));
        }
        if running.is_empty() {
            return Ok(failed);
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
        let mut still = Vec::new();
        for (i, entry, mut child) in running {
            match child.try_wait() {
                Ok(Some(status)) => {
                    record_exit(&entry, &exit_text(status))?;
                    let ok = status.success();
                    failed += usize::from(!ok);
                    println!(
                        "[{}/{total}] {}: {} (log: {})",
                        i + 1,
                        entry.id,
                        if ok {
                            "done".into()
                        } else {
                            format!("FAILED ({status})")
                        },
                        entry.home.join("sweep.log").display()
                    );
                }
                Ok(None) => still.push((i, entry, child)),
                Err(e) => return Err(IieError::Run(format!("waiting for {}: {e}", entry.id))),
            }
        }
        running = still;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep() -> SweepFile {
        toml::from_str(
            "name = \"s\"\nout = \"out\"\nrecipes = [\"r/a.toml\", \"r/b.toml\"]\nseeds = [0, 1]\n\
             [grid]\n\"algorithm.lr\" = [0.001, 0.002]\n",
        )
        .unwrap()
    }

    #[test]
    fn entries_cross_recipes_grid_and_seeds_with_stable_ids() {
        let e = sweep().entries();
        assert_eq!(e.len(), 8);
        assert_eq!(e[0].id, "a__algorithm.lr=0.001/seed0");
        assert_eq!(e[3].id, "a__algorithm.lr=0.002/seed1");
        assert_eq!(e[4].recipe, PathBuf::from("r/b.toml"));
        assert!(e[0].overrides.contains(&"algorithm.lr=0.001".to_string()));
        assert!(e[0].overrides.contains(&"run.seed=0".to_string()));
        assert_eq!(e[0].home, PathBuf::from("out/a__algorithm.lr=0.001/seed0"));
        let ids: std::collections::BTreeSet<_> = e.iter().map(|x| &x.id).collect();
        assert_eq!(ids.len(), 8);
    }

    #[test]
    fn a_run_dir_names_its_entry_without_the_seed() {
        let e = &sweep().entries()[3];
        let dir = e.home.join(RUN_NAME).join("20261218-120000");
        assert_eq!(entry_of(&dir).as_deref(), Some("a__algorithm.lr=0.002"));
        for other in [
            "runs/3m_qmix/20261218-120000",
            "x/seed1/other/20261218-120000",
            "seed0",
        ] {
            assert_eq!(entry_of(Path::new(other)), None, "{other}");
        }
        assert_eq!(entry_of(Path::new("x/seedling/run/1")), None);
    }

    #[test]
    fn a_grid_key_from_the_old_layout_is_refused_with_its_new_table() {
        let dir = std::env::temp_dir().join(format!("iie-sweep-moved-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.toml");
        std::fs::write(
            &path,
            "name = \"s\"\nout = \"o\"\nrecipes = [\"a.toml\"]\nseeds = [0]\n\
             [grid]\n\"algorithm.batch_size\" = [8]\n",
        )
        .unwrap();
        let e = SweepFile::load(&path).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(
            e.contains("`algorithm.batch_size` moved to [replay]")
                && e.contains("replay.batch_size"),
            "{e}"
        );
    }

    #[test]
    fn without_a_checkpoint_the_metrics_say_whether_a_run_finished() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        std::fs::write(
            dir.join("recipe.toml"),
            "[env]\nkind = \"predator_prey\"\n\n[algorithm]\nkind = \"qmix\"\n\n[run]\nt_max = 1000\n",
        )
        .unwrap();
        let cases = [
            ("500,1.5\n1000,2.0\n", true),
            ("500,1.5\n1004,2.0\n", true),
            ("500,1.5\n1000,\n", false),
            ("500,1.5\n900,2.0\n", false),
            ("", false),
        ];
        for (rows, want) in cases {
            let csv = format!("t_env,test_return_mean\n{rows}");
            std::fs::write(dir.join("metrics.csv"), csv).unwrap();
            assert_eq!(finished(dir).unwrap(), want, "{rows:?}");
        }
        std::fs::remove_file(dir.join("metrics.csv")).unwrap();
        assert!(!finished(dir).unwrap(), "no metrics");
    }
}

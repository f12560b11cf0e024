//! `iie sweep status FILE`: one line per entry (pending / running / done / failed /
//! interrupted, t_env reached of t_max, last greedy test win rate), from the run dirs and, for a
//! submitted Slurm sweep, what `squeue` / `sacct` say about its array job.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::time::SystemTime;

use super::slurm::{self, Task};
use super::{Entry, SweepFile, EXIT_FILE};
use crate::error::Result;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum State {
    Pending,
    Running,
    Done,
    Failed,
    /// Stopped before `t_max` with a checkpoint to resume (a signal, a time limit, a crash).
    Interrupted,
}

impl State {
    pub fn name(self) -> &'static str {
        match self {
            State::Pending => "pending",
            State::Running => "running",
            State::Done => "done",
            State::Failed => "failed",
            State::Interrupted => "interrupted",
        }
    }
}

/// What an entry's directory says.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunInfo {
    /// A run dir exists under `<home>/run/`.
    pub started: bool,
    pub finished: bool,
    /// A process holds the run dir's lock (a training is writing it now).
    pub writing: bool,
    pub t_env: Option<u64>,
    pub t_max: Option<u64>,
    pub test_win: Option<f64>,
    /// The recorded exit status of the last process (see [`EXIT_FILE`]), if no process wrote
    /// the run after it (a later `iie resume` by hand makes it stale).
    pub exit: Option<String>,
    /// The run has a checkpoint to resume from (a results folder in git keeps none).
    pub resumable: bool,
}

fn mtime(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// Reads the entry's run dir. Unreadable or half-written files only leave their fields empty:
/// a status is a look at runs that may be writing them right now.
pub fn run_info(entry: &Entry) -> RunInfo {
    let mut info = RunInfo::default();
    let Some(dir) = super::run_dir(entry) else {
        info.t_max = crate::recipe::Recipe::load(&entry.recipe, &entry.overrides)
            .ok()
            .map(|(r, _)| r.run.t_max);
        info.exit = std::fs::read_to_string(entry.home.join(EXIT_FILE))
            .ok()
            .map(|s| s.trim().to_string());
        return info;
    };
    info.started = true;
    info.finished = super::finished(&dir).unwrap_or(false);
    info.t_max = crate::recipe::Recipe::load(&dir.join("recipe.toml"), &[])
        .ok()
        .map(|(r, _)| r.run.t_max);
    // A shared lock only fails while a trainer holds the exclusive one; it is dropped at once.
    info.writing = std::fs::File::open(dir.join(crate::run_dir::LOCK_FILE))
        .is_ok_and(|f| matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)));
    let checkpoint_t = crate::checkpoint::latest(&dir)
        .ok()
        .flatten()
        .and_then(|c| crate::checkpoint::read_state(&c).ok())
        .map(|s| s.t_env);
    info.resumable = checkpoint_t.is_some();
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap_or_default();
    let col = |name| last_value(&metrics, name);
    info.t_env = checkpoint_t.max(col("t_env").map(|t| t as u64));
    info.test_win = col("test_win_rate");
    let exit_path = entry.home.join(EXIT_FILE);
    let recorded = mtime(&exit_path);
    let newer_writes = [dir.join("metrics.csv"), dir.join("checkpoints/latest")]
        .iter()
        .filter_map(|p| mtime(p))
        .any(|t| recorded.is_some_and(|r| t > r));
    if recorded.is_some() && !newer_writes {
        info.exit = std::fs::read_to_string(&exit_path)
            .ok()
            .map(|s| s.trim().to_string());
    }
    info
}

/// The last finite value of column `name` in a metrics CSV; short lines (the one a training is
/// writing) are skipped.
fn last_value(csv: &str, name: &str) -> Option<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let i = header.iter().position(|h| *h == name)?;
    lines
        .rev()
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|cells| cells.len() == header.len())
        .filter_map(|cells| cells[i].parse::<f64>().ok())
        .find(|v| v.is_finite())
}

/// The entry's state and a note saying why: Slurm's word on its task where there is one, else
/// the run dir's.
pub fn classify(info: &RunInfo, task: Option<&Task>) -> (State, String) {
    if info.finished {
        let note = task.map_or(String::new(), |t| format!("slurm {}", t.state));
        return (State::Done, note);
    }
    if let Some(t) = task {
        let exit = match (t.exit_code, t.signal) {
            (_, Some(s)) => format!(", signal {s}"),
            (Some(c), None) if c != 0 => format!(", exit {c}"),
            _ => String::new(),
        };
        let note = format!("slurm {}{exit}", t.state);
        let state = match t.state.as_str() {
            "PENDING" | "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED" | "RESIZING" => {
                let note = if info.started {
                    format!("{note}; resumes its run")
                } else {
                    note
                };
                return (State::Pending, note);
            }
            "RUNNING" | "COMPLETING" | "CONFIGURING" | "SIGNALING" | "STAGE_OUT" => State::Running,
            // 75: iie checkpointed on SIGTERM; the others stop a resumable run from outside.
            "FAILED" if t.exit_code == Some(crate::signals::INTERRUPTED_EXIT.into()) => {
                State::Interrupted
            }
            "CANCELLED" | "TIMEOUT" | "PREEMPTED" | "DEADLINE" | "SUSPENDED" | "STOPPED"
            | "COMPLETED" => State::Interrupted,
            _ => State::Failed,
        };
        return (state, note);
    }
    if info.writing {
        return (State::Running, String::new());
    }
    match info.exit.as_deref() {
        Some("75") => (
            State::Interrupted,
            "exit 75 (checkpointed on a signal)".into(),
        ),
        Some("0") if info.started => (State::Interrupted, "exited 0 before t_max".into()),
        Some(e) if e.starts_with("signal") => (State::Failed, format!("killed by {e}")),
        Some(e) if e != "0" => (State::Failed, format!("exit {e}")),
        _ if info.started && !info.resumable => (
            State::Interrupted,
            "no checkpoint: the sweep sets it aside and starts over".into(),
        ),
        _ if info.started => (State::Interrupted, "stopped without an exit status".into()),
        _ => (State::Pending, String::new()),
    }
}

/// One line of the table.
fn line(id: &str, width: usize, state: State, info: &RunInfo, note: &str) -> String {
    let num = |v: Option<u64>| v.map_or("-".to_string(), |v| v.to_string());
    let win = info.test_win.map_or("-".to_string(), |w| format!("{w:.2}"));
    let progress = format!("{}/{}", num(info.t_env), num(info.t_max));
    format!(
        "{id:<width$}  {:<11}  t_env {progress:<15}  test win {win:<4}  {note}",
        state.name()
    )
    .trim_end()
    .to_string()
}

/// The status table of `entries`, given what Slurm said (`None`: nothing asked or no answer).
pub fn table(entries: &[Entry], tasks: Option<&BTreeMap<usize, Task>>) -> (String, Vec<State>) {
    let width = entries.iter().map(|e| e.id.len()).max().unwrap_or(0);
    let mut out = String::new();
    let mut states = Vec::new();
    for (i, entry) in entries.iter().enumerate() {
        let info = run_info(entry);
        let (state, note) = classify(&info, tasks.and_then(|t| t.get(&i)));
        let _ = writeln!(out, "{}", line(&entry.id, width, state, &info, &note));
        states.push(state);
    }
    (out, states)
}

/// `iie sweep status`: a header, the table, and the count of each state.
pub fn report(sweep: &SweepFile) -> Result<String> {
    let entries = sweep.entries();
    let job = slurm::job_id(sweep)?;
    let tasks = job.as_deref().and_then(slurm::query);
    let mut out = format!("sweep {}: {} entries", sweep.name, entries.len());
    match (&job, &tasks) {
        (Some(id), Some(_)) => {
            let _ = write!(out, ", Slurm job {id}");
        }
        (Some(id), None) => {
            let _ = write!(
                out,
                ", Slurm job {id} (squeue and sacct did not answer: from the run dirs alone)"
            );
        }
        (None, _) => {}
    }
    out.push('\n');
    let (text, states) = table(&entries, tasks.as_ref());
    out.push_str(&text);
    let mut counts: BTreeMap<State, usize> = BTreeMap::new();
    for s in states {
        *counts.entry(s).or_default() += 1;
    }
    let summary: Vec<String> = counts
        .iter()
        .map(|(s, n)| format!("{n} {}", s.name()))
        .collect();
    let _ = writeln!(out, "{}", summary.join(", "));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(state: &str, exit_code: Option<i32>, signal: Option<i32>) -> Task {
        Task {
            state: state.into(),
            exit_code,
            signal,
        }
    }

    fn started() -> RunInfo {
        RunInfo {
            started: true,
            t_env: Some(200),
            t_max: Some(1000),
            ..Default::default()
        }
    }

    #[test]
    fn slurm_states_map_to_entry_states() {
        let s = started();
        let cases = [
            (task("PENDING", None, None), State::Pending),
            (task("REQUEUED", None, None), State::Pending),
            (task("RUNNING", None, None), State::Running),
            (task("COMPLETING", None, None), State::Running),
            (task("FAILED", Some(75), None), State::Interrupted),
            (task("FAILED", Some(1), None), State::Failed),
            (task("CANCELLED", None, Some(15)), State::Interrupted),
            (task("TIMEOUT", None, None), State::Interrupted),
            (task("PREEMPTED", None, None), State::Interrupted),
            (task("OUT_OF_MEMORY", None, Some(125)), State::Failed),
            (task("NODE_FAIL", None, None), State::Failed),
        ];
        for (t, want) in cases {
            assert_eq!(classify(&s, Some(&t)).0, want, "{t:?}");
        }
        let (_, note) = classify(&s, Some(&task("PENDING", None, None)));
        assert!(note.contains("resumes its run"), "{note}");
        let (_, note) = classify(&s, Some(&task("FAILED", Some(1), None)));
        assert_eq!(note, "slurm FAILED, exit 1");
        // A finished run is done whatever the (possibly stale) task says.
        let done = RunInfo {
            finished: true,
            ..started()
        };
        assert_eq!(
            classify(&done, Some(&task("CANCELLED", None, None))).0,
            State::Done
        );
    }

    #[test]
    fn without_slurm_the_run_dir_and_exit_record_decide() {
        let none = RunInfo::default();
        assert_eq!(classify(&none, None).0, State::Pending);
        let writing = RunInfo {
            writing: true,
            ..started()
        };
        assert_eq!(classify(&writing, None).0, State::Running);
        let exit = |e: &str| RunInfo {
            exit: Some(e.into()),
            ..started()
        };
        assert_eq!(classify(&exit("75"), None).0, State::Interrupted);
        assert_eq!(classify(&exit("1"), None).0, State::Failed);
        assert_eq!(
            classify(&exit("signal 9"), None),
            (State::Failed, "killed by signal 9".into())
        );
        assert_eq!(
            classify(&started(), None),
            (
                State::Interrupted,
                "no checkpoint: the sweep sets it aside and starts over".into()
            )
        );
        let resumable = RunInfo {
            resumable: true,
            ..started()
        };
        assert_eq!(
            classify(&resumable, None),
            (State::Interrupted, "stopped without an exit status".into())
        );
        // A task that failed before making its run dir.
        let early = RunInfo {
            exit: Some("1".into()),
            ..Default::default()
        };
        assert_eq!(classify(&early, None).0, State::Failed);
    }

    fn entry(home: &Path) -> Entry {
        Entry {
            id: "pp/seed0".into(),
            recipe: home.join("missing.toml"),
            seed: 0,
            overrides: Vec::new(),
            home: home.to_path_buf(),
        }
    }

    const RECIPE: &str = "[env]\nkind = \"predator_prey\"\n\n[algorithm]\nkind = \"qmix\"\n\n\
                          [run]\nt_max = 1000\n";

    /// A run dir with a recipe and metrics rows (t_env, test_win_rate), no checkpoint.
    fn run_dir(home: &Path, rows: &[(u64, &str)]) -> std::path::PathBuf {
        let dir = home.join("run/2026-01-01_00-00-00");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("recipe.toml"), RECIPE).unwrap();
        let mut csv = "t_env,episode,test_win_rate\n".to_string();
        for (t, w) in rows {
            csv.push_str(&format!("{t},1,{w}\n"));
        }
        std::fs::write(dir.join("metrics.csv"), csv).unwrap();
        dir
    }

    #[test]
    fn run_dirs_give_progress_last_test_win_and_state() {
        let tmp = tempfile::tempdir().unwrap();
        let e = entry(tmp.path());
        assert_eq!(classify(&run_info(&e), None).0, State::Pending);

        let dir = run_dir(tmp.path(), &[(100, "0.25"), (200, "0.5"), (300, "")]);
        // The line a training is writing right now.
        let metrics = dir.join("metrics.csv");
        let mut csv = std::fs::read_to_string(&metrics).unwrap();
        csv.push_str("40");
        std::fs::write(&metrics, csv).unwrap();
        let info = run_info(&e);
        assert!(info.started && !info.finished && !info.writing);
        assert_eq!(info.t_env, Some(300));
        assert_eq!(info.t_max, Some(1000));
        assert_eq!(info.test_win, Some(0.5), "the last test phase's win rate");
        assert_eq!(classify(&info, None).0, State::Interrupted);

        // A trainer holds the lock: running, until it lets go.
        let lock = crate::run_dir::lock(&dir).unwrap();
        assert!(run_info(&e).writing);
        assert_eq!(classify(&run_info(&e), None).0, State::Running);
        drop(lock);

        super::super::record_exit(&e, "75").unwrap();
        assert_eq!(run_info(&e).exit.as_deref(), Some("75"));
        // Metrics written after the record (a resume by hand) make the record stale.
        std::thread::sleep(std::time::Duration::from_millis(20));
        run_dir(tmp.path(), &[(100, "0.25"), (400, "0.75")]);
        assert_eq!(run_info(&e).exit, None);

        let (text, states) = table(std::slice::from_ref(&e), None);
        assert_eq!(states, [State::Interrupted]);
        assert!(text.contains("t_env 400/1000"), "{text}");
        assert!(text.contains("test win 0.75"), "{text}");
    }
}

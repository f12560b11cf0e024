//! The Slurm backend: the array script, its submission (the job id is kept in
//! `<out>/slurm/job_id` for `iie sweep status`), and what `squeue` / `sacct` say about the tasks.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::SweepFile;
use crate::error::{IieError, Result};

/// A Slurm array script with one task per entry; each task runs its entry through
/// `iie sweep FILE --task N`, which resumes the entry's run when the task is requeued.
pub fn slurm_script(
    sweep: &SweepFile,
    file: &Path,
    exe: &Path,
    partition: Option<&str>,
    time: Option<&str>,
    gpus: u32,
) -> String {
    let n = sweep.entries().len();
    let logs = sweep.out.join("slurm");
    // --open-mode=append: a requeued task keeps the log of its interrupted part.
    let mut s = format!(
        "#!/bin/bash\n#SBATCH --job-name={}\n#SBATCH --array=0-{}\n#SBATCH --output={}/%A_%a.out\n\
         #SBATCH --error={}/%A_%a.err\n#SBATCH --open-mode=append\n#SBATCH --requeue\n\
         # SIGTERM two minutes before the limit: iie checkpoints and exits 75. B: because iie is\n\
         # the batch shell itself (exec, no srun step), which a plain --signal does not reach.\n\
         #SBATCH --signal=B:TERM@120\n#SBATCH --cpus-per-task=2\n",
        sweep.name,
        n.saturating_sub(1),
        logs.display(),
        logs.display()
    );
    if let Some(p) = partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = time {
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    if gpus > 0 {
        s.push_str(&format!("#SBATCH --gpus={gpus}\n"));
    }
    s.push_str(&format!(
        "set -euo pipefail\nexec {} sweep {} --task \"$SLURM_ARRAY_TASK_ID\"\n",
        exe.display(),
        file.display()
    ));
    s
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> IieError + '_ {
    move |source| IieError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Where the id of the sweep's latest submitted array job is kept.
pub fn job_id_file(sweep: &SweepFile) -> PathBuf {
    sweep.out.join("slurm").join("job_id")
}

/// The sweep's latest submitted job id, if it was submitted.
pub fn job_id(sweep: &SweepFile) -> Result<Option<String>> {
    let path = job_id_file(sweep);
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(text.trim().to_string()).filter(|t| !t.is_empty())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(IieError::Io {
            path: path.display().to_string(),
            source,
        }),
    }
}

/// Writes `<out>/sweep.sbatch`; unless `dry_run`, submits it and records the job id. Returns
/// the script's path and the job id.
pub fn write_and_submit(
    sweep: &SweepFile,
    script: &str,
    dry_run: bool,
) -> Result<(PathBuf, Option<String>)> {
    let path = sweep.out.join("sweep.sbatch");
    let logs = sweep.out.join("slurm");
    std::fs::create_dir_all(&logs)
        .and_then(|()| std::fs::write(&path, script))
        .map_err(io(&path))?;
    if dry_run {
        return Ok((path, None));
    }
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(&path)
        .output()
        .map_err(|e| {
            IieError::Run(format!(
                "sbatch: {e} (is Slurm installed? --dry-run only writes the script)"
            ))
        })?;
    if !out.status.success() {
        return Err(IieError::Run(format!(
            "sbatch {}: {}: {}",
            path.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    // `--parsable` prints `<id>` or `<id>;<cluster>`.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let id = stdout
        .trim()
        .split(';')
        .next()
        .filter(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
        .ok_or_else(|| IieError::Run(format!("sbatch printed no job id: `{}`", stdout.trim())))?
        .to_string();
    let id_path = job_id_file(sweep);
    std::fs::write(&id_path, format!("{id}\n")).map_err(io(&id_path))?;
    Ok((path, Some(id)))
}

/// What Slurm says about one array task.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// `RUNNING`, `PENDING`, `FAILED`, `CANCELLED`, ... (sacct's `CANCELLED by 0` is `CANCELLED`).
    pub state: String,
    /// The exit code, when the task ended by exiting.
    pub exit_code: Option<i32>,
    /// The signal, when it was killed by one.
    pub signal: Option<i32>,
}

/// The array indices a task id stands for: `123_4` is 4; `123_[0-2,5%2]` (a pending range) is
/// 0, 1, 2 and 5; a non-array id is none.
fn indices(job_id: &str) -> Vec<usize> {
    let Some((_, tail)) = job_id.split_once('_') else {
        return Vec::new();
    };
    let tail = tail.trim_start_matches('[');
    let tail = tail.split(['%', ']']).next().unwrap_or_default();
    let mut out = Vec::new();
    for part in tail.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) {
                    out.extend(a..=b);
                }
            }
            None => out.extend(part.parse::<usize>().ok()),
        }
    }
    out
}

/// `squeue -h -r -t all -j ID -O JobArrayID:|,State:|,exit_code:|`: one `id|STATE|status|`
/// line per task, `status` being the raw wait status (exit code times 256, or the signal).
pub fn parse_squeue(text: &str) -> BTreeMap<usize, Task> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let mut fields = line.split('|').map(str::trim);
        let (Some(id), Some(state)) = (fields.next(), fields.next()) else {
            continue;
        };
        if state.is_empty() {
            continue;
        }
        let raw = fields.next().and_then(|s| s.parse::<i32>().ok());
        let ended = !matches!(state, "RUNNING" | "PENDING" | "COMPLETING" | "CONFIGURING");
        let task = Task {
            state: state.to_string(),
            exit_code: raw.filter(|r| ended && r & 0x7f == 0).map(|r| r >> 8),
            signal: raw.filter(|r| ended && r & 0x7f != 0).map(|r| r & 0x7f),
        };
        for i in indices(id) {
            out.insert(i, task.clone());
        }
    }
    out
}

/// `sacct -n -P -X -j ID -o JobID,State,ExitCode`: `id|STATE[ by uid]|code:signal` lines; a
/// later line for a task (a requeued one) replaces an earlier one.
pub fn parse_sacct(text: &str) -> BTreeMap<usize, Task> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let fields: Vec<&str> = line.split('|').map(str::trim).collect();
        let [id, state, exit, ..] = fields[..] else {
            continue;
        };
        let state = state.split_whitespace().next().unwrap_or_default();
        if state.is_empty() {
            continue;
        }
        let (code, signal) = exit.split_once(':').unwrap_or((exit, "0"));
        let signal = signal.parse::<i32>().ok().filter(|&s| s != 0);
        let task = Task {
            state: state.to_string(),
            exit_code: code.parse().ok().filter(|_| signal.is_none()),
            signal,
        };
        for i in indices(id) {
            out.insert(i, task.clone());
        }
    }
    out
}

/// The tasks of job `id` as Slurm knows them: `sacct` (history, where accounting is on), then
/// `squeue` (the controller's memory, newer) over it. Either command failing only loses what it
/// would have said; `None` when neither answered.
pub fn query(id: &str) -> Option<BTreeMap<usize, Task>> {
    let run = |cmd: &str, args: &[&str]| {
        Command::new(cmd)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
    };
    let sacct = run(
        "sacct",
        &["-n", "-P", "-X", "-j", id, "-o", "JobID,State,ExitCode"],
    );
    let squeue = run(
        "squeue",
        &[
            "-h",
            "-r",
            "-t",
            "all",
            "-j",
            id,
            "-O",
            "JobArrayID:|,State:|,exit_code:|",
        ],
    );
    if sacct.is_none() && squeue.is_none() {
        return None;
    }
    let mut tasks = sacct.as_deref().map(parse_sacct).unwrap_or_default();
    tasks.extend(squeue.as_deref().map(parse_squeue).unwrap_or_default());
    Some(tasks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slurm_script_is_an_array_with_requeue_and_a_term_signal() {
        let sweep: SweepFile = toml::from_str(
            "name = \"s\"\nout = \"out\"\nrecipes = [\"r/a.toml\", \"r/b.toml\"]\nseeds = [0, 1]\n\
             [grid]\n\"algorithm.lr\" = [0.001, 0.002]\n",
        )
        .unwrap();
        let s = slurm_script(
            &sweep,
            Path::new("s.toml"),
            Path::new("/bin/iie"),
            Some("gpu"),
            Some("1:00:00"),
            1,
        );
        for line in [
            "#SBATCH --array=0-7",
            "#SBATCH --requeue",
            "#SBATCH --open-mode=append",
            "#SBATCH --signal=B:TERM@120",
            "#SBATCH --partition=gpu",
            "#SBATCH --time=1:00:00",
            "#SBATCH --gpus=1",
            "exec /bin/iie sweep s.toml --task \"$SLURM_ARRAY_TASK_ID\"",
        ] {
            assert!(s.contains(line), "{line} missing:\n{s}");
        }
        let s = slurm_script(&sweep, Path::new("s"), Path::new("iie"), None, None, 0);
        assert!(!s.contains("--gpus") && !s.contains("--partition") && !s.contains("--time"));
    }

    #[test]
    fn squeue_lines_give_each_task_its_state_and_exit() {
        // What Slurm 22.05 prints: a running, a failed (exit 75 = 19200), a killed (signal 9)
        // and a pending range; junk lines are ignored.
        let t = parse_squeue(
            "7_0|RUNNING|0|\n7_1|FAILED|19200|\n7_2|CANCELLED|9|\n7_[3-4,6%2]|PENDING|0|\n\n|\n",
        );
        assert_eq!(t.keys().copied().collect::<Vec<_>>(), [0, 1, 2, 3, 4, 6]);
        assert_eq!(t[&0].state, "RUNNING");
        assert_eq!((t[&0].exit_code, t[&0].signal), (None, None));
        assert_eq!((t[&1].exit_code, t[&1].signal), (Some(75), None));
        assert_eq!((t[&2].exit_code, t[&2].signal), (None, Some(9)));
        assert_eq!(t[&6].state, "PENDING");
    }

    #[test]
    fn sacct_lines_keep_the_latest_record_of_a_requeued_task() {
        let t = parse_sacct(
            "9_0|COMPLETED|0:0\n9_1|FAILED|75:0\n9_1|RUNNING|0:0\n9_2|CANCELLED by 0|0:15\n\
             9_3|OUT_OF_MEMORY|0:125\n9_[4-5]|PENDING|0:0\nnot a line\n",
        );
        assert_eq!(t[&0].state, "COMPLETED");
        assert_eq!(t[&0].exit_code, Some(0));
        assert_eq!(t[&1].state, "RUNNING");
        assert_eq!(t[&2].state, "CANCELLED");
        assert_eq!((t[&2].exit_code, t[&2].signal), (None, Some(15)));
        assert_eq!(t[&3].signal, Some(125));
        assert!(t.contains_key(&5) && !t.contains_key(&6));
    }

    #[test]
    fn a_recorded_job_id_is_read_back_and_a_missing_one_is_none() {
        let tmp = tempfile::tempdir().unwrap();
        let sweep: SweepFile = toml::from_str(&format!(
            "name = \"s\"\nout = {:?}\nrecipes = [\"a.toml\"]\nseeds = [0]\n",
            tmp.path().display().to_string()
        ))
        .unwrap();
        assert_eq!(job_id(&sweep).unwrap(), None);
        std::fs::create_dir_all(tmp.path().join("slurm")).unwrap();
        std::fs::write(job_id_file(&sweep), "42\n").unwrap();
        assert_eq!(job_id(&sweep).unwrap().as_deref(), Some("42"));
    }
}

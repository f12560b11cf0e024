//! Run directories: created atomically under `runs_dir`, named safely, and held by one writer.
//!
//! Why (issue 21): `iie resume` on a run that was still training, or two `iie train` with the
//! same `run.name` in the same second, both exited 0 and interleaved the metrics rows and
//! checkpoints of different runs (`exists()` then `create_dir_all` is a race). A run dir is now
//! made with `create_dir` (which fails if another process made it first, so the next suffix is
//! tried) and an exclusive `flock` on `<run>/.lock` is held for as long as a trainer lives.
//!
//! Why the grace period: a `flock` belongs to the open file, and a child spawned by any thread
//! of the process holds a copy of every open file from fork until its `exec` closes it. So a
//! trainer's lock can outlive the trainer by that window; CI once caught a run reopened
//! read-only right after training, while a test beside it spawned `iie`, and refused as
//! "being written". A refused lock is retried for [`HANDOVER_GRACE`] before it is reported.

use std::fs::{File, TryLockError};
use std::path::{Component, Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{IieError, Result};

/// The lock file inside every run directory.
pub const LOCK_FILE: &str = ".lock";

/// A hold on a run directory, released when dropped (or when the process dies).
#[derive(Debug)]
pub struct RunLock {
    _file: Option<File>,
}

/// Takes the exclusive lock on `dir`, or says who holds it.
pub fn lock(dir: &Path) -> Result<RunLock> {
    let path = dir.join(LOCK_FILE);
    let file = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|source| IieError::Io {
            path: path.display().to_string(),
            source,
        })?;
    match retry_within_grace(|| file.try_lock()) {
        Ok(()) => Ok(RunLock { _file: Some(file) }),
        Err(TryLockError::WouldBlock) => Err(IieError::Run(format!(
            "{}: another iie process holds this run (train or resume writing it, or returned \
             reading it); wait for it to finish or stop it first",
            dir.display()
        ))),
        Err(TryLockError::Error(source)) => Err(IieError::Io {
            path: path.display().to_string(),
            source,
        }),
    }
}

/// A shared hold for a reader (`iie returned`), refused while a trainer holds the run. It
/// opens the lock file read-only and never creates it: a run copied without its `.lock` has no
/// trainer to wait for, and a run the reader may not write can still be read.
pub fn lock_shared(dir: &Path) -> Result<RunLock> {
    let path = dir.join(LOCK_FILE);
    let file = match File::open(&path) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(RunLock { _file: None }),
        Err(source) => {
            return Err(IieError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    };
    match retry_within_grace(|| file.try_lock_shared()) {
        Ok(()) => Ok(RunLock { _file: Some(file) }),
        Err(TryLockError::WouldBlock) => Err(IieError::Run(format!(
            "{}: an iie process (train or resume) is writing this run; read it when that \
             finishes",
            dir.display()
        ))),
        Err(TryLockError::Error(source)) => Err(IieError::Io {
            path: path.display().to_string(),
            source,
        }),
    }
}

/// How long a refused lock is retried: far longer than a fork-to-exec window under load, short
/// enough that a second process on a run being trained hears so at once.
pub const HANDOVER_GRACE: Duration = Duration::from_millis(1500);

/// `try` until it stops reporting `WouldBlock` or [`HANDOVER_GRACE`] has passed.
fn retry_within_grace(
    mut attempt: impl FnMut() -> std::result::Result<(), TryLockError>,
) -> std::result::Result<(), TryLockError> {
    let deadline = Instant::now() + HANDOVER_GRACE;
    loop {
        match attempt() {
            Err(TryLockError::WouldBlock) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(10));
            }
            other => return other,
        }
    }
}

/// `run.name` must stay one plain directory name under `runs_dir`.
pub fn check_name(name: &str) -> std::result::Result<(), String> {
    let mut parts = Path::new(name).components();
    let plain = matches!(
        (parts.next(), parts.next()),
        (Some(Component::Normal(_)), None)
    );
    if !plain || name.contains(['/', '\\']) {
        return Err(format!(
            "`{name}` must be one plain directory name (no `/`, `\\`, `..` or absolute path): \
             runs are written to <run.runs_dir>/<run.name>/<timestamp>/"
        ));
    }
    Ok(())
}

/// `parent/<stamp>[-n]`, created by this call and by no other process.
pub fn create_unique(parent: &Path, stamp: &str) -> Result<PathBuf> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| IieError::Io { path, source }
    };
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    for n in 0..1000 {
        let name = if n == 0 {
            stamp.to_string()
        } else {
            format!("{stamp}-{n}")
        };
        let dir = parent.join(name);
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io(&dir)(e)),
        }
    }
    Err(IieError::Run(format!(
        "{}: 1000 runs already started this second",
        parent.display()
    )))
}

/// `YYYYmmdd-HHMMSS` in UTC.
pub fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil-from-days (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_run_is_refused_until_the_first_is_dropped() {
        let tmp = tempfile::tempdir().unwrap();
        let first = lock(tmp.path()).unwrap();
        let err = lock(tmp.path()).unwrap_err().to_string();
        assert!(err.contains("another iie process"), "{err}");
        drop(first);
        assert!(lock(tmp.path()).is_ok());
    }

    #[test]
    fn a_lock_kept_alive_by_a_child_holding_a_copy_of_the_file_is_waited_for() {
        let tmp = tempfile::tempdir().unwrap();
        let trainer = lock(tmp.path()).unwrap();
        // The child's stdin is the lock file, as a spawned child's inherited copy is between
        // fork and exec; the lock lives until the child exits.
        let copy = trainer._file.as_ref().unwrap().try_clone().unwrap();
        let mut child = std::process::Command::new("sleep")
            .arg("0.3")
            .stdin(copy)
            .spawn()
            .unwrap();
        drop(trainer);
        let started = Instant::now();
        lock_shared(tmp.path()).expect("the reader waits out the child's copy of the lock");
        let waited = started.elapsed();
        assert!(
            waited > Duration::from_millis(100),
            "{waited:?}: no copy held the lock"
        );
        assert!(waited < HANDOVER_GRACE, "{waited:?}");
        assert!(child.wait().unwrap().success());
    }

    #[test]
    fn runs_started_in_the_same_second_get_distinct_directories() {
        let tmp = tempfile::tempdir().unwrap();
        let parent = tmp.path().join("name");
        let dirs: Vec<PathBuf> = (0..3)
            .map(|_| create_unique(&parent, "20261218-120000").unwrap())
            .collect();
        assert_eq!(dirs[0], parent.join("20261218-120000"));
        assert_eq!(dirs[1], parent.join("20261218-120000-1"));
        assert_eq!(dirs[2], parent.join("20261218-120000-2"));
    }

    #[test]
    fn names_that_leave_runs_dir_are_refused() {
        for bad in ["../../x", "/tmp/x", "a/b", "..", ".", "", "a\\b"] {
            assert!(check_name(bad).is_err(), "{bad:?} accepted");
        }
        for good in ["run", "3m_sparse_iie", "with.dots", "x-1"] {
            assert!(check_name(good).is_ok(), "{good:?} refused");
        }
    }
}

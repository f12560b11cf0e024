//! One metrics row per test phase, written three ways: `metrics.csv`, `metrics.jsonl` and
//! TensorBoard scalars under `tb/`.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::error::{IieError, Result};
use crate::tfevents::EventWriter;

/// The columns every run has, first (NaN where nothing was measured). The episode source's
/// (IIE's `iie_*`) and the env's columns follow them: see [`MetricsLog::open`].
pub const COLUMNS: [&str; 17] = [
    "t_env",
    "episode",
    "return_mean",
    "win_rate",
    "ep_length_mean",
    "epsilon",
    "loss",
    "grad_norm",
    "td_error_abs",
    "q_taken_mean",
    "target_mean",
    "test_return_mean",
    "test_win_rate",
    "test_ep_length_mean",
    "updates",
    "env_steps_per_s",
    "updates_per_s",
];

/// Columns that depend on wall time, not on the run's seed.
pub const TIMING_COLUMNS: [&str; 2] = ["env_steps_per_s", "updates_per_s"];

pub type Row = [f64; COLUMNS.len()];

pub fn column(name: &str) -> Option<usize> {
    COLUMNS.iter().position(|c| *c == name)
}

/// The columns an env adds after [`COLUMNS`]: the episode mean of each declared metric, for
/// training and for test episodes.
pub fn env_columns(metric_names: &[&str]) -> Vec<String> {
    let train = metric_names.iter().map(|n| format!("env_{n}"));
    let test = metric_names.iter().map(|n| format!("test_env_{n}"));
    train.chain(test).collect()
}

#[derive(Debug)]
pub struct MetricsLog {
    dir: PathBuf,
    csv: File,
    jsonl: File,
    tb: EventWriter,
    /// The columns after [`COLUMNS`] this run writes.
    extra: Vec<String>,
    /// The files' header; for a run resumed from files written with other columns, each
    /// of its columns' index in `COLUMNS ++ extra` (None: not written any more, left empty).
    header: Vec<String>,
    layout: Vec<Option<usize>>,
    pub rows: u64,
    /// What [`commit`](Self::commit) still has to do to the files.
    pending: Option<Pending>,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    resumed_at: Option<u64>,
    /// The csv starts over with this run's header.
    fresh: bool,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> IieError + '_ {
    move |source| IieError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl MetricsLog {
    /// Opens the run's logs, keeping only the first `keep_rows` rows already there (rows
    /// written after the checkpoint a resume starts from are dropped). `resumed_at`: the
    /// checkpoint's step, after which TensorBoard is told to drop what earlier files logged.
    /// `extra`: the episode source's then the env's columns ([`env_columns`]), written after
    /// [`COLUMNS`]. A resumed run whose file has another header keeps that header (values
    /// are matched by column name), so one file never mixes two layouts.
    pub fn open(
        dir: &Path,
        keep_rows: u64,
        resumed_at: Option<u64>,
        extra: &[String],
    ) -> Result<Self> {
        let mut log = Self::open_deferred(dir, keep_rows, resumed_at, extra)?;
        log.commit()?;
        Ok(log)
    }

    /// [`open`](Self::open), but nothing already written changes until [`commit`](Self::commit)
    /// (or the first [`write`](Self::write)): a resume opens its logs first and drops the rows
    /// after its checkpoint only once the checkpoint has been restored, so a refused resume
    /// loses no row.
    pub fn open_deferred(
        dir: &Path,
        keep_rows: u64,
        resumed_at: Option<u64>,
        extra: &[String],
    ) -> Result<Self> {
        let csv_path = dir.join("metrics.csv");
        let jsonl_path = dir.join("metrics.jsonl");
        let open = |p: &Path| {
            OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
                .map_err(io(p))
        };
        let csv = open(&csv_path)?;
        let names: Vec<String> = COLUMNS
            .iter()
            .map(|c| c.to_string())
            .chain(extra.iter().cloned())
            .collect();
        // A fresh file, or a resumed run's deleted one, gets this run's header at commit (a
        // file without its header cannot be plotted).
        let fresh = keep_rows == 0 || csv.metadata().map_err(io(&csv_path))?.len() == 0;
        let header = if fresh {
            names.clone()
        } else {
            first_line(&csv_path)?
                .split(',')
                .map(str::to_string)
                .collect()
        };
        let layout = header
            .iter()
            .map(|h| names.iter().position(|n| n == h))
            .collect();
        let jsonl = open(&jsonl_path)?;
        let tb_dir = dir.join("tb");
        std::fs::create_dir_all(&tb_dir).map_err(io(&tb_dir))?;
        let tb = EventWriter::create(&tb_dir).map_err(io(&tb_dir))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            csv,
            jsonl,
            tb,
            extra: extra.to_vec(),
            header,
            layout,
            rows: keep_rows,
            pending: Some(Pending { resumed_at, fresh }),
        })
    }

    /// Drops the rows after `keep_rows`, writes the header of a fresh file and TensorBoard's
    /// purge marker; a no-op once done.
    pub fn commit(&mut self) -> Result<()> {
        let Some(Pending { resumed_at, fresh }) = self.pending.take() else {
            return Ok(());
        };
        let csv_path = self.dir.join("metrics.csv");
        let jsonl_path = self.dir.join("metrics.jsonl");
        if fresh {
            self.csv.set_len(0).map_err(io(&csv_path))?;
            writeln!(self.csv, "{}", self.header.join(",")).map_err(io(&csv_path))?;
        } else {
            truncate_lines(&csv_path, self.rows + 1)?;
        }
        truncate_lines(&jsonl_path, self.rows)?;
        if let Some(step) = resumed_at {
            // Rows at the checkpoint's own step were kept, so the purge starts one step later.
            let tb_dir = self.dir.join("tb");
            self.tb
                .session_start(step as i64 + 1)
                .map_err(io(&tb_dir))?;
        }
        Ok(())
    }

    /// One row: the fixed columns, then `extra` in [`open`](Self::open)'s order (missing ones
    /// are NaN, so a row without env metrics is still complete), in the file's layout.
    pub fn write(&mut self, row: &Row, extra: &[f64]) -> Result<()> {
        self.commit()?;
        let all: Vec<f64> = row
            .iter()
            .copied()
            .chain((0..self.extra.len()).map(|i| extra.get(i).copied().unwrap_or(f64::NAN)))
            .collect();
        let names: Vec<&str> = self.header.iter().map(String::as_str).collect();
        let values: Vec<f64> = self
            .layout
            .iter()
            .map(|i| i.map_or(f64::NAN, |i| all[i]))
            .collect();
        let cell = |v: f64| {
            if v.is_finite() {
                format!("{v}")
            } else {
                String::new()
            }
        };
        let line: Vec<String> = values.iter().map(|&v| cell(v)).collect();
        let csv_path = self.dir.join("metrics.csv");
        // One write per line, so a reader never sees half a row but at the very end.
        let text = format!("{}\n", line.join(","));
        self.csv.write_all(text.as_bytes()).map_err(io(&csv_path))?;
        let obj: serde_json::Map<String, serde_json::Value> = names
            .iter()
            .zip(&values)
            .map(|(k, &v)| {
                let val = serde_json::Number::from_f64(v)
                    .map_or(serde_json::Value::Null, serde_json::Value::Number);
                (k.to_string(), val)
            })
            .collect();
        let jsonl_path = self.dir.join("metrics.jsonl");
        let text = format!("{}\n", serde_json::Value::Object(obj));
        self.jsonl
            .write_all(text.as_bytes())
            .map_err(io(&jsonl_path))?;
        let scalars: Vec<(&str, f32)> = names
            .iter()
            .zip(&values)
            .skip(1)
            .filter(|(_, v)| v.is_finite())
            .map(|(k, &v)| (*k, v as f32))
            .collect();
        self.tb
            .scalars(row[0] as i64, &scalars)
            .map_err(io(&self.dir.join("tb")))?;
        self.rows += 1;
        Ok(())
    }
}

fn first_line(path: &Path) -> Result<String> {
    let file = File::open(path).map_err(io(path))?;
    let mut line = String::new();
    BufReader::new(file)
        .read_line(&mut line)
        .map_err(io(path))?;
    Ok(line.trim_end().to_string())
}

fn truncate_lines(path: &Path, keep: u64) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let file = File::open(path).map_err(io(path))?;
    let mut bytes = 0u64;
    for (i, line) in BufReader::new(file).split(b'\n').enumerate() {
        if i as u64 >= keep {
            break;
        }
        bytes += line.map_err(io(path))?.len() as u64 + 1;
    }
    OpenOptions::new()
        .write(true)
        .open(path)
        .and_then(|f| f.set_len(bytes))
        .map_err(io(path))
}

/// Reads a run's `metrics.csv` as (header, rows); empty cells are NaN.
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| IieError::Run(format!("{}: empty metrics file", path.display())))?
        .split(',')
        .map(str::to_string)
        .collect();
    // A last line without its newline is one a live run is still writing: not a row yet.
    let complete = if text.ends_with('\n') {
        usize::MAX
    } else {
        text.lines().count().saturating_sub(2)
    };
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate().take(complete) {
        let cells = l.split(',').count();
        if cells != header.len() {
            return Err(IieError::Run(format!(
                "{}:{}: {cells} cells, but the header has {} columns",
                path.display(),
                i + 2,
                header.len()
            )));
        }
        let row: std::result::Result<Vec<f64>, _> = l
            .split(',')
            .map(|c| {
                if c.is_empty() {
                    Ok(f64::NAN)
                } else {
                    c.parse::<f64>()
                }
            })
            .collect();
        rows.push(row.map_err(|e| IieError::Run(format!("{}:{}: {e}", path.display(), i + 2)))?);
    }
    Ok((header, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_reopen_truncates() {
        let dir = tempfile::tempdir().unwrap();
        let mut row = [f64::NAN; COLUMNS.len()];
        {
            let mut log = MetricsLog::open(dir.path(), 0, None, &[]).unwrap();
            for t in 0..3 {
                row[0] = t as f64 * 100.0;
                row[2] = 1.5;
                log.write(&row, &[]).unwrap();
            }
        }
        let log = MetricsLog::open(dir.path(), 2, Some(100), &[]).unwrap();
        assert_eq!(log.rows, 2);
        let (header, rows) = read_csv(&dir.path().join("metrics.csv")).unwrap();
        assert_eq!(header.len(), COLUMNS.len());
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1][0], 100.0);
        assert!(rows[1][3].is_nan());
        let jsonl = std::fs::read_to_string(dir.path().join("metrics.jsonl")).unwrap();
        assert_eq!(jsonl.lines().count(), 2);
        assert!(jsonl.contains("\"return_mean\":1.5"));
    }

    #[test]
    fn a_deferred_open_changes_nothing_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        {
            let mut log = MetricsLog::open(dir.path(), 0, None, &[]).unwrap();
            for t in 0..3 {
                log.write(&[t as f64; COLUMNS.len()], &[]).unwrap();
            }
        }
        let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
        let (csv, jsonl) = (read("metrics.csv"), read("metrics.jsonl"));
        let mut log = MetricsLog::open_deferred(dir.path(), 1, Some(0), &[]).unwrap();
        assert_eq!((read("metrics.csv"), read("metrics.jsonl")), (csv, jsonl));
        log.commit().unwrap();
        assert_eq!(
            read_csv(&dir.path().join("metrics.csv")).unwrap().1.len(),
            1
        );
        // A fresh run's deferred log gets its header at commit.
        let fresh = tempfile::tempdir().unwrap();
        let mut log = MetricsLog::open_deferred(fresh.path(), 0, None, &[]).unwrap();
        assert_eq!(
            std::fs::read(fresh.path().join("metrics.csv")).unwrap(),
            b""
        );
        log.commit().unwrap();
        assert_eq!(
            read_csv(&fresh.path().join("metrics.csv")).unwrap().0.len(),
            COLUMNS.len()
        );
    }

    #[test]
    fn a_row_being_written_is_skipped_and_a_short_row_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        std::fs::write(&path, "t_env,loss\n100,0.5\n200,0.").unwrap();
        let (_, rows) = read_csv(&path).unwrap();
        assert_eq!(rows, vec![vec![100.0, 0.5]]);
        std::fs::write(&path, "t_env,loss\n100,0.5\n200\n300,0.1\n").unwrap();
        let err = read_csv(&path).unwrap_err().to_string();
        assert!(
            err.contains("metrics.csv:3") && err.contains("1 cells"),
            "{err}"
        );
    }

    #[test]
    fn a_deleted_metrics_file_comes_back_with_its_header() {
        let dir = tempfile::tempdir().unwrap();
        drop(MetricsLog::open(dir.path(), 0, None, &[]).unwrap());
        std::fs::remove_file(dir.path().join("metrics.csv")).unwrap();
        let mut log = MetricsLog::open(dir.path(), 3, Some(300), &[]).unwrap();
        log.write(&[1.0; COLUMNS.len()], &[]).unwrap();
        let (header, rows) = read_csv(&dir.path().join("metrics.csv")).unwrap();
        assert_eq!(header[0], COLUMNS[0]);
        assert_eq!(rows.len(), 1);
    }

    #[test]
    fn env_columns_follow_the_fixed_ones_and_an_old_file_keeps_its_layout() {
        let dir = tempfile::tempdir().unwrap();
        let extra = env_columns(&["goal_dist"]);
        assert_eq!(extra, ["env_goal_dist", "test_env_goal_dist"]);
        let row = [f64::NAN; COLUMNS.len()];
        {
            let mut log = MetricsLog::open(dir.path(), 0, None, &extra).unwrap();
            log.write(&row, &[0.25, 0.5]).unwrap();
            log.write(&row, &[]).unwrap();
        }
        let (header, rows) = read_csv(&dir.path().join("metrics.csv")).unwrap();
        assert_eq!(header.len(), COLUMNS.len() + 2);
        assert_eq!(header[COLUMNS.len()], "env_goal_dist");
        assert_eq!(rows[0][COLUMNS.len() + 1], 0.5);
        assert!(
            rows[1][COLUMNS.len()].is_nan(),
            "a row without env metrics is NaN there"
        );
        let jsonl = std::fs::read_to_string(dir.path().join("metrics.jsonl")).unwrap();
        assert!(jsonl.contains("\"test_env_goal_dist\":0.5"), "{jsonl}");

        // A file written with other columns keeps its header; values go by name.
        let old = tempfile::tempdir().unwrap();
        let was = ["iie_gone".to_string(), "test_env_goal_dist".to_string()];
        drop(MetricsLog::open(old.path(), 0, None, &was).unwrap());
        let mut log = MetricsLog::open(old.path(), 1, Some(0), &extra).unwrap();
        log.write(&row, &[0.25, 0.5]).unwrap();
        let (header, rows) = read_csv(&old.path().join("metrics.csv")).unwrap();
        assert_eq!(header[COLUMNS.len()..], was);
        assert_eq!(rows[0].len(), COLUMNS.len() + 2);
        assert!(
            rows[0][COLUMNS.len()].is_nan(),
            "a column no longer written"
        );
        assert_eq!(rows[0][COLUMNS.len() + 1], 0.5, "matched by name");
    }
}

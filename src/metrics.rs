//! One metrics row per test phase, written three ways: `metrics.csv`, `metrics.jsonl` and
//! TensorBoard scalars under `tb/`.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::error::{IieError, Result};
use crate::tfevents::EventWriter;

/// Column order of the CSV; every row has every column (NaN where nothing was measured).
/// The `iie_*` columns are NaN for runs without an `[iie]` table.
pub const COLUMNS: [&str; 52] = concat(QMIX_COLUMNS, crate::iie_train::IIE_COLUMNS);

/// The learner's columns; IIE runs fill [`crate::iie_train::IIE_COLUMNS`] after them.
const QMIX_COLUMNS: [&str; 17] = [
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

const fn concat<const A: usize, const B: usize, const C: usize>(
    a: [&'static str; A],
    b: [&'static str; B],
) -> [&'static str; C] {
    assert!(A + B == C, "column counts must add up");
    let mut out = [""; C];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    let mut j = 0;
    while j < B {
        out[A + j] = b[j];
        j += 1;
    }
    out
}

/// Columns that depend on wall time, not on the run's seed.
pub const TIMING_COLUMNS: [&str; 2] = ["env_steps_per_s", "updates_per_s"];

pub type Row = [f64; COLUMNS.len()];

pub fn column(name: &str) -> Option<usize> {
    COLUMNS.iter().position(|c| *c == name)
}

#[derive(Debug)]
pub struct MetricsLog {
    dir: PathBuf,
    csv: File,
    jsonl: File,
    tb: EventWriter,
    pub rows: u64,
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
    pub fn open(dir: &Path, keep_rows: u64, resumed_at: Option<u64>) -> Result<Self> {
        let csv_path = dir.join("metrics.csv");
        let jsonl_path = dir.join("metrics.jsonl");
        truncate_lines(&csv_path, keep_rows + 1)?;
        truncate_lines(&jsonl_path, keep_rows)?;
        let open = |p: &Path| {
            OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
                .map_err(io(p))
        };
        let mut csv = open(&csv_path)?;
        if keep_rows == 0 {
            csv.set_len(0).map_err(io(&csv_path))?;
        }
        // Also when a resumed run's metrics.csv was deleted: a file without its header
        // cannot be plotted.
        if csv.metadata().map_err(io(&csv_path))?.len() == 0 {
            writeln!(csv, "{}", COLUMNS.join(",")).map_err(io(&csv_path))?;
        }
        let jsonl = open(&jsonl_path)?;
        let tb_dir = dir.join("tb");
        std::fs::create_dir_all(&tb_dir).map_err(io(&tb_dir))?;
        let mut tb = EventWriter::create(&tb_dir).map_err(io(&tb_dir))?;
        if let Some(step) = resumed_at {
            // Rows at the checkpoint's own step were kept, so the purge starts one step later.
            tb.session_start(step as i64 + 1).map_err(io(&tb_dir))?;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            csv,
            jsonl,
            tb,
            rows: keep_rows,
        })
    }

    pub fn write(&mut self, row: &Row) -> Result<()> {
        let cell = |v: f64| {
            if v.is_finite() {
                format!("{v}")
            } else {
                String::new()
            }
        };
        let line: Vec<String> = row.iter().map(|&v| cell(v)).collect();
        let csv_path = self.dir.join("metrics.csv");
        writeln!(self.csv, "{}", line.join(",")).map_err(io(&csv_path))?;
        let obj: serde_json::Map<String, serde_json::Value> = COLUMNS
            .iter()
            .zip(row)
            .map(|(k, &v)| {
                let val = serde_json::Number::from_f64(v)
                    .map_or(serde_json::Value::Null, serde_json::Value::Number);
                (k.to_string(), val)
            })
            .collect();
        let jsonl_path = self.dir.join("metrics.jsonl");
        writeln!(self.jsonl, "{}", serde_json::Value::Object(obj)).map_err(io(&jsonl_path))?;
        let scalars: Vec<(&str, f32)> = COLUMNS
            .iter()
            .zip(row)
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
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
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
            let mut log = MetricsLog::open(dir.path(), 0, None).unwrap();
            for t in 0..3 {
                row[0] = t as f64 * 100.0;
                row[2] = 1.5;
                log.write(&row).unwrap();
            }
        }
        let log = MetricsLog::open(dir.path(), 2, Some(100)).unwrap();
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
    fn a_deleted_metrics_file_comes_back_with_its_header() {
        let dir = tempfile::tempdir().unwrap();
        drop(MetricsLog::open(dir.path(), 0, None).unwrap());
        std::fs::remove_file(dir.path().join("metrics.csv")).unwrap();
        let mut log = MetricsLog::open(dir.path(), 3, Some(300)).unwrap();
        log.write(&[1.0; COLUMNS.len()]).unwrap();
        let (header, rows) = read_csv(&dir.path().join("metrics.csv")).unwrap();
        assert_eq!(header[0], COLUMNS[0]);
        assert_eq!(rows.len(), 1);
    }
}

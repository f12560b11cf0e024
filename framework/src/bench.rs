//! Benchmark rows shared by every `iie bench <what>`: printed as a table, or as one JSON object
//! per line with `--json`.

use serde::{Deserialize, Serialize};

/// `{"bench": "combat", "case": "3m", "metric": "steps_per_s", "value": 212000.0, "unit": "steps/s"}`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRow {
    pub bench: String,
    pub case: String,
    pub metric: String,
    pub value: f64,
    pub unit: String,
}

impl BenchRow {
    pub fn new(bench: &str, case: impl Into<String>, metric: &str, value: f64, unit: &str) -> Self {
        Self {
            bench: bench.into(),
            case: case.into(),
            metric: metric.into(),
            value,
            unit: unit.into(),
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// A fixed-width table of rows.
pub fn table(rows: &[BenchRow]) -> String {
    let w = |f: fn(&BenchRow) -> &str, title: &str| {
        rows.iter()
            .map(|r| f(r).len())
            .chain([title.len()])
            .max()
            .unwrap_or(0)
    };
    let (wb, wc, wm) = (
        w(|r| &r.bench, "bench"),
        w(|r| &r.case, "case"),
        w(|r| &r.metric, "metric"),
    );
    let mut out = format!(
        "{:<wb$}  {:<wc$}  {:<wm$}  {:>14}  unit\n",
        "bench", "case", "metric", "value"
    );
    for r in rows {
        out.push_str(&format!(
            "{:<wb$}  {:<wc$}  {:<wm$}  {:>14.2}  {}\n",
            r.bench, r.case, r.metric, r.value, r.unit
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_row_has_the_documented_keys_and_table_aligns() {
        let row = BenchRow::new("combat", "3m", "steps_per_s", 1234.5, "steps/s");
        assert_eq!(
            row.to_json(),
            r#"{"bench":"combat","case":"3m","metric":"steps_per_s","value":1234.5,"unit":"steps/s"}"#
        );
        let t = table(&[
            row.clone(),
            BenchRow::new("combat", "27m_vs_30m", "steps_per_s", 9.0, "steps/s"),
        ]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[1].find("steps_per_s"),
            lines[2].find("steps_per_s"),
            "columns align:\n{t}"
        );
        assert!(lines[2].contains("27m_vs_30m") && lines[1].contains("1234.50"));
    }
}

//! `iie plot`: learning curves of one metric from several runs; runs that share a parent
//! directory (the recipe name, one run per seed; for a sweep, the entry) form one series drawn
//! as the mean over seeds with its 95% confidence band (Student's t, [`crate::stats`]), as the
//! paper's figures are; a series of one run is its curve alone.
//! Text uses a TTF font found at run time (`IIE_FONT`, or DejaVu/Liberation); without one the
//! plot is drawn unlabelled rather than failing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::error::{IieError, Result};
use crate::metrics::read_csv;
use crate::stats::mean_ci95;

/// One series: a label and, per run, its (t_env, value) points.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub runs: Vec<Vec<(f64, f64)>>,
}

/// A series at one step of the common grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub t: f64,
    /// Runs that reach `t` (all of them, on a grid that ends where the shortest run does).
    pub n: usize,
    pub mean: f64,
    /// Half-width of the 95% confidence interval of the mean (0 for one run).
    pub ci95: f64,
    /// The runs' extent, which scales the y-axis: a band over 2 seeds (t = 12.7) would
    /// otherwise squash every curve.
    pub min: f64,
    pub max: f64,
}

impl Point {
    pub fn lo(&self) -> f64 {
        self.mean - self.ci95
    }
    pub fn hi(&self) -> f64 {
        self.mean + self.ci95
    }
}

/// Mean and 95% CI across runs on a common grid of `points` steps (up to the shortest run's
/// end, so every step averages every run).
pub fn summarize(runs: &[Vec<(f64, f64)>], points: usize) -> Vec<Point> {
    let end = runs
        .iter()
        .filter_map(|r| r.last().map(|p| p.0))
        .fold(f64::INFINITY, f64::min);
    if runs.is_empty() || !end.is_finite() || points < 2 {
        return Vec::new();
    }
    (0..points)
        .map(|i| {
            let t = end * i as f64 / (points - 1) as f64;
            let ys: Vec<f64> = runs.iter().filter_map(|r| interp(r, t)).collect();
            let (mean, ci95) = mean_ci95(&ys);
            Point {
                t,
                n: ys.len(),
                mean,
                ci95,
                min: ys.iter().copied().fold(f64::INFINITY, f64::min),
                max: ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            }
        })
        .collect()
}

/// The legend entry: the band is named with the number of seeds it is over.
pub fn legend_label(series: &Series) -> String {
    match series.runs.len() {
        1 => format!("{} (1 run)", series.label),
        n => format!("{}: mean ± 95% CI ({n} seeds)", series.label),
    }
}

fn interp(run: &[(f64, f64)], t: f64) -> Option<f64> {
    let first = run.first()?;
    if t <= first.0 {
        return Some(first.1);
    }
    run.windows(2)
        .find(|w| w[0].0 <= t && t <= w[1].0)
        .map(|w| {
            let span = w[1].0 - w[0].0;
            if span <= 0.0 {
                w[1].1
            } else {
                w[0].1 + (w[1].1 - w[0].1) * (t - w[0].0) / span
            }
        })
}

/// Run directories (holding `metrics.csv`) at or one level below each of `dirs`, in order.
pub fn run_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut all = Vec::new();
    for d in dirs {
        let runs: Vec<PathBuf> = if d.join("metrics.csv").exists() {
            vec![d.clone()]
        } else {
            let mut subs: Vec<PathBuf> = std::fs::read_dir(d)
                .map_err(|source| IieError::Io {
                    path: d.display().to_string(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("metrics.csv").exists())
                .collect();
            subs.sort();
            subs
        };
        if runs.is_empty() {
            return Err(IieError::Run(format!(
                "{}: no metrics.csv here or one level down",
                d.display()
            )));
        }
        all.extend(runs);
    }
    Ok(all)
}

/// The series a run belongs to: its sweep entry, else its parent directory's name (the recipe
/// name, one run per seed below it).
pub fn run_label(run: &Path) -> String {
    // Every sweep run sits in a dir named `run`; its entry names the recipe instead.
    crate::sweep::entry_of(run).unwrap_or_else(|| {
        run.parent().and_then(Path::file_name).map_or_else(
            || run.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    })
}

/// Finds run directories ([`run_dirs`]) and groups them by [`run_label`].
pub fn load_series(dirs: &[PathBuf], metric: &str) -> Result<Vec<Series>> {
    let mut groups: BTreeMap<String, Vec<Vec<(f64, f64)>>> = BTreeMap::new();
    for run in run_dirs(dirs)? {
        let (header, rows) = read_csv(&run.join("metrics.csv"))?;
        let col = header.iter().position(|h| h == metric).ok_or_else(|| {
            IieError::Run(format!(
                "{}: no column `{metric}` (have: {})",
                run.display(),
                header.join(", ")
            ))
        })?;
        let points = rows
            .iter()
            .filter(|r| r[col].is_finite())
            .map(|r| (r[0], r[col]))
            .collect();
        groups.entry(run_label(&run)).or_default().push(points);
    }
    Ok(groups
        .into_iter()
        .map(|(label, runs)| Series { label, runs })
        .collect())
}

/// Registers a system font for labels; `false`: none found (plots are drawn without text).
pub(crate) fn register_font() -> bool {
    let candidates = std::env::var("IIE_FONT")
        .into_iter()
        .map(PathBuf::from)
        .chain(
            [
                "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
                "/usr/share/fonts/TTF/DejaVuSans.ttf",
            ]
            .map(PathBuf::from),
        );
    for path in candidates {
        if let Ok(bytes) = std::fs::read(&path) {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
    }
    false
}

/// matplotlib's tab10: a returning-methods figure has seven groups, and six colours repeated.
pub(crate) const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Draws `series` into `out` (`.png`, or `.svg` for a vector file).
pub fn draw(series: &[Series], metric: &str, out: &Path) -> Result<()> {
    let err = |e: String| IieError::Run(format!("{}: {e}", out.display()));
    let text = register_font();
    let summaries: Vec<_> = series.iter().map(|s| summarize(&s.runs, 100)).collect();
    let x_max = summaries.iter().flatten().map(|p| p.t).fold(1.0, f64::max);
    let (y_lo, y_hi) = summaries
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.min), hi.max(p.max))
        });
    let (y_lo, y_hi) = if y_lo.is_finite() && y_hi > y_lo {
        (y_lo, y_hi)
    } else {
        (0.0, 1.0)
    };
    let pad = (y_hi - y_lo) * 0.05;
    let is_svg = out.extension().is_some_and(|e| e == "svg");
    macro_rules! render {
        ($backend:expr) => {{
            let root = $backend.into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
            let mut builder = ChartBuilder::on(&root);
            builder.margin(20);
            if text {
                builder
                    .caption(metric, ("sans-serif", 24))
                    .x_label_area_size(40)
                    .y_label_area_size(60);
            }
            let mut chart = builder
                .build_cartesian_2d(0.0..x_max, (y_lo - pad)..(y_hi + pad))
                .map_err(|e| err(e.to_string()))?;
            let mut mesh = chart.configure_mesh();
            if text {
                mesh.x_desc("t_env").y_desc(metric);
            } else {
                mesh.disable_x_mesh()
                    .disable_y_mesh()
                    .x_labels(0)
                    .y_labels(0);
            }
            mesh.draw().map_err(|e| err(e.to_string()))?;
            // The band is cut to the axes (which span the runs) rather than widening them.
            let clip = |y: f64| y.clamp(y_lo - pad, y_hi + pad);
            for (i, (s, sum)) in series.iter().zip(&summaries).enumerate() {
                let color = COLORS[i % COLORS.len()];
                if s.runs.len() > 1 {
                    let mut band: Vec<(f64, f64)> =
                        sum.iter().map(|p| (p.t, clip(p.hi()))).collect();
                    band.extend(sum.iter().rev().map(|p| (p.t, clip(p.lo()))));
                    chart
                        .draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))
                        .map_err(|e| err(e.to_string()))?;
                }
                let line = chart
                    .draw_series(LineSeries::new(
                        sum.iter().map(|p| (p.t, p.mean)),
                        color.stroke_width(2),
                    ))
                    .map_err(|e| err(e.to_string()))?;
                if text {
                    let label = legend_label(s);
                    line.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                }
            }
            if text && !series.is_empty() {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::LowerRight)
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
            root.present().map_err(|e| err(e.to_string()))?;
        }};
    }
    if is_svg {
        render!(SVGBackend::new(out, (900, 560)));
    } else {
        render!(BitMapBackend::new(out, (900, 560)));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_interpolates_and_spans_runs() {
        let runs = vec![
            vec![(0.0, 0.0), (10.0, 1.0)],
            vec![(0.0, 0.0), (5.0, 0.0), (20.0, 0.0)],
        ];
        let s = summarize(&runs, 3);
        assert_eq!(s.len(), 3);
        assert_eq!(
            (s[1].t, s[1].mean, s[1].min, s[1].max),
            (5.0, 0.25, 0.0, 0.5)
        );
        assert_eq!(
            (s[2].t, s[2].mean, s[2].min, s[2].max),
            (10.0, 0.5, 0.0, 1.0)
        );
        assert!(s.iter().all(|p| p.n == 2));
    }

    #[test]
    fn three_seeds_give_the_mean_and_students_t_band_at_every_step() {
        // Three seeds of one recipe, as `iie train` leaves them: runs/<name>/<timestamp>/.
        let tmp = tempfile::tempdir().unwrap();
        let seeds = [[0.0, 0.2, 0.5], [0.0, 0.4, 0.6], [0.0, 0.9, 1.0]];
        for (i, wins) in seeds.iter().enumerate() {
            let dir = tmp
                .path()
                .join("3m_qmix")
                .join(format!("2026121{i}-120000"));
            std::fs::create_dir_all(&dir).unwrap();
            let mut csv = String::from("t_env,test_win_rate\n");
            for (k, w) in wins.iter().enumerate() {
                csv.push_str(&format!("{},{w}\n", k * 1000));
            }
            std::fs::write(dir.join("metrics.csv"), csv).unwrap();
        }
        let series = load_series(&[tmp.path().join("3m_qmix")], "test_win_rate").unwrap();
        assert_eq!(series.len(), 1);
        assert_eq!(legend_label(&series[0]), "3m_qmix: mean ± 95% CI (3 seeds)");
        let band = summarize(&series[0].runs, 3);
        // By hand: step 1000 is [0.2, 0.4, 0.9], mean 0.5, sd sqrt(0.13); step 2000 is
        // [0.5, 0.6, 1.0], mean 0.7, sd sqrt(0.07); half-width 4.303 * sd / sqrt(3).
        let by_hand = [
            (0.0, 0.0, 0.0),
            (1000.0, 0.5, 0.895_741),
            (2000.0, 0.7, 0.657_294),
        ];
        for (p, (t, mean, ci)) in band.iter().zip(by_hand) {
            assert_eq!((p.t, p.n), (t, 3));
            assert!((p.mean - mean).abs() < 1e-9, "{p:?}");
            assert!((p.ci95 - ci).abs() < 1e-6, "{p:?}");
            // The same from the formula, column by column.
            let ys: Vec<f64> = seeds.iter().map(|s| s[(t / 1000.0) as usize]).collect();
            let sd = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
            let half = 4.303 * sd / 3f64.sqrt();
            assert!((p.lo() - (mean - half)).abs() < 1e-9 && (p.hi() - (mean + half)).abs() < 1e-9);
        }
    }

    #[test]
    fn one_run_is_a_curve_without_a_band() {
        let one = Series {
            label: "pp_iie".into(),
            runs: vec![vec![(0.0, 0.1), (10.0, 0.3)]],
        };
        assert_eq!(legend_label(&one), "pp_iie (1 run)");
        let s = summarize(&one.runs, 2);
        assert!(s
            .iter()
            .all(|p| p.ci95 == 0.0 && p.lo() == p.mean && p.n == 1));
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("one.svg");
        draw(&[one], "test_win_rate", &out).unwrap();
        assert!(out.is_file());
    }

    #[test]
    fn sweep_runs_are_grouped_by_entry_not_by_their_shared_run_dir_name() {
        let tmp = tempfile::tempdir().unwrap();
        let mut dirs = Vec::new();
        for stem in ["a", "b"] {
            for seed in 0..2 {
                let dir = tmp
                    .path()
                    .join(format!("{stem}/seed{seed}/run/20261218-120000"));
                std::fs::create_dir_all(&dir).unwrap();
                std::fs::write(dir.join("metrics.csv"), "t_env,test_win_rate\n0,0\n10,1\n")
                    .unwrap();
                dirs.push(dir);
            }
        }
        let series = load_series(&dirs, "test_win_rate").unwrap();
        let labels: Vec<(&str, usize)> = series
            .iter()
            .map(|s| (s.label.as_str(), s.runs.len()))
            .collect();
        assert_eq!(labels, [("a", 2), ("b", 2)]);
    }
}

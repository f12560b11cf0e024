//! `iie returned`: the states each run's returning method starts episodes at, and a 2-D t-SNE
//! of them (issue 16; the paper's Fig. 4h embeds the returned trajectories after pretraining).
//!
//! Every method here returns to one state (imagination and BC after an imagined prefix, restore
//! after a stored real one, CVAE-GAN and CG-diffusion with no path, GC-policy at a walk's end),
//! so the state is what is embedded: all methods' states in one t-SNE, coloured by method and
//! by the return the exploring policy then got from there. Each run is read at its latest
//! checkpoint and left unchanged.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::error::{IieError, Result};
use crate::plot::{register_font, run_dirs, run_label, COLORS};
use crate::train::{ReturnedSample, Trainer};
use crate::tsne::{embed, TsneSettings};

/// What `iie returned` plays and how it embeds.
#[derive(Debug, Clone)]
pub struct ReturnedOptions {
    /// Returned episodes per run.
    pub episodes: usize,
    /// Picks the episodes (the same for every run) and the t-SNE start.
    pub seed: u64,
    pub tsne: TsneSettings,
    pub out: PathBuf,
}

/// One run's returned episodes.
#[derive(Debug)]
struct RunSample {
    run: PathBuf,
    label: String,
    sample: ReturnedSample,
}

impl RunSample {
    /// `run,label,method`: how every CSV row of this run begins.
    fn row_prefix(&self) -> String {
        format!(
            "{},{},{}",
            csv_field(&self.run.display().to_string()),
            csv_field(&self.label),
            self.sample.method
        )
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> IieError + '_ {
    move |source| IieError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// What `write` produces, removed first so a failed call leaves no mismatched older ones.
const OUTPUTS: [&str; 5] = [
    "returned_states.csv",
    "tsne.csv",
    "tsne_by_method.png",
    "tsne_by_return.png",
    "summary.md",
];

/// Plays, embeds and writes the five output files into `options.out`; returns the summary.
/// Shortfalls (a run that returned fewer than `episodes` in `4 x episodes` tries) and
/// checkpoints skipped as damaged are reported on stderr.
pub fn write(dirs: &[PathBuf], options: &ReturnedOptions) -> Result<String> {
    if options.episodes == 0 {
        return Err(IieError::Run(
            "--episodes must be at least 1 (returned episodes per run)".into(),
        ));
    }
    let runs = run_dirs(dirs)?;
    if runs.is_empty() {
        return Err(IieError::Run("no run directories given".into()));
    }
    // Refuse settings the embedding would refuse before any episode is played.
    crate::tsne::check(&options.tsne, runs.len().saturating_mul(options.episodes))?;
    let out = &options.out;
    std::fs::create_dir_all(out).map_err(io(out))?;
    for name in OUTPUTS {
        let path = out.join(name);
        if path.exists() {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    let mut samples = Vec::new();
    for (i, run) in runs.into_iter().enumerate() {
        let scratch = out.join(format!(".scratch-{i}"));
        let played = Trainer::open_read_only(&run, &scratch).and_then(|mut t| {
            for w in &t.resume_warnings {
                eprintln!("warning: {}: {w}", run.display());
            }
            t.play_returned(options.episodes, options.seed)
        });
        // The scratch logs are never wanted, whether or not the run could be read.
        let _ = std::fs::remove_dir_all(&scratch);
        let sample = played.map_err(|e| IieError::Run(format!("{}: {e}", run.display())))?;
        let tries =
            sample.episodes.len() + sample.fallbacks.values().map(|f| f.count).sum::<usize>();
        if sample.episodes.is_empty() {
            return Err(IieError::Run(format!(
                "{}: `{}` fell back to s0 in all {tries} tries ({}); e.g. read a checkpoint \
                 after pretraining",
                run.display(),
                sample.method,
                reasons(&sample.fallbacks, true)
            )));
        }
        if sample.episodes.len() < options.episodes {
            eprintln!(
                "warning: {}: only {} of {} episodes returned in {tries} tries ({})",
                run.display(),
                sample.episodes.len(),
                options.episodes,
                reasons(&sample.fallbacks, true)
            );
        }
        samples.push(RunSample {
            label: run_label(&run),
            run,
            sample,
        });
    }
    let dim = samples[0].sample.episodes[0].state().len();
    if let Some(other) = samples
        .iter()
        .find(|s| s.sample.episodes[0].state().len() != dim)
    {
        return Err(IieError::Run(format!(
            "{} has states of {} features and {} of {dim}: embed runs of one env together",
            other.run.display(),
            other.sample.episodes[0].state().len(),
            samples[0].run.display()
        )));
    }
    let save = |name: &str, text: &str| {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(io(&path))
    };
    let mut states = String::from("run,label,method,t_env,start,explored_return");
    for k in 0..dim {
        let _ = write!(states, ",state_{k}");
    }
    states.push('\n');
    for s in &samples {
        for e in &s.sample.episodes {
            let _ = write!(
                states,
                "{},{},{},{}",
                s.row_prefix(),
                s.sample.t_env,
                e.start,
                e.explored_return()
            );
            for v in e.state() {
                let _ = write!(states, ",{v}");
            }
            states.push('\n');
        }
    }
    // Written before the embedding, which may refuse too few points: the episodes stay.
    save("returned_states.csv", &states)?;

    let points: Vec<Vec<f32>> = samples
        .iter()
        .flat_map(|s| s.sample.episodes.iter().map(|e| e.state().to_vec()))
        .collect();
    let xy = embed(&points, &options.tsne)?;
    let mut tsne = String::from("run,label,method,explored_return,x,y\n");
    let mut dots = Vec::with_capacity(xy.len());
    let episodes = samples
        .iter()
        .flat_map(|s| s.sample.episodes.iter().map(move |e| (s, e)));
    for ((s, e), p) in episodes.zip(&xy) {
        let ret = e.explored_return();
        let _ = writeln!(tsne, "{},{ret},{},{}", s.row_prefix(), p[0], p[1]);
        dots.push(Dot {
            xy: *p,
            method: s.sample.method,
            ret,
        });
    }
    save("tsne.csv", &tsne)?;
    scatter(&dots, Colour::Method, &out.join("tsne_by_method.png"))?;
    scatter(&dots, Colour::Return, &out.join("tsne_by_return.png"))?;
    let summary = summary(&samples, options);
    save("summary.md", &summary)?;
    Ok(summary)
}

fn summary(samples: &[RunSample], o: &ReturnedOptions) -> String {
    let mut s = format!(
        "# Returned states\n\n{} episodes per run (seed {}); t-SNE of the standardized states: \
         perplexity {}, {} epochs, theta {}. Distinct: how many different states the returned \
         episodes started at (equal points stack in the pictures).\n\n| run | label | method | \
         t_env | returned | distinct | fell back | mean start step | mean explored return |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        o.episodes, o.seed, o.tsne.perplexity, o.tsne.epochs, o.tsne.theta
    );
    for r in samples {
        let e = &r.sample.episodes;
        let n = e.len().max(1) as f64;
        let start = e.iter().map(|e| e.start as f64).sum::<f64>() / n;
        let ret = e.iter().map(|e| e.explored_return()).sum::<f64>() / n;
        let distinct: std::collections::BTreeSet<Vec<u32>> = e
            .iter()
            .map(|e| e.state().iter().map(|v| v.to_bits()).collect())
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {start:.1} | {ret:.3} |",
            r.run.display(),
            r.label,
            r.sample.method,
            r.sample.t_env,
            e.len(),
            distinct.len(),
            reasons(&r.sample.fallbacks, false)
        );
    }
    s
}

/// `35 decode_failed, 1 terminal` (or `0`); `detail`: each kind's first particulars too.
fn reasons(
    fallbacks: &std::collections::BTreeMap<&'static str, crate::train::FallbackCount>,
    detail: bool,
) -> String {
    if fallbacks.is_empty() {
        return "0".into();
    }
    let parts: Vec<String> = fallbacks
        .iter()
        .map(|(kind, f)| match detail {
            true => format!("{} {kind}, first: {}", f.count, f.first),
            false => format!("{} {kind}", f.count),
        })
        .collect();
    parts.join("; ")
}

/// A CSV field, quoted when it holds a comma, quote or line break (RFC 4180).
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// One embedded state.
#[derive(Debug, Clone, Copy)]
struct Dot {
    xy: [f32; 2],
    method: &'static str,
    ret: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Colour {
    Method,
    Return,
}

/// Viridis at `t` in 0..=1 (five stops, linearly blended).
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let x = t.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn scatter(dots: &[Dot], colour: Colour, out: &Path) -> Result<()> {
    let err = |e: String| IieError::Run(format!("{}: {e}", out.display()));
    let text = register_font();
    let range = |k: usize| {
        let (lo, hi) = dots
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), d| {
                (l.min(d.xy[k]), h.max(d.xy[k]))
            });
        let pad = ((hi - lo) * 0.05).max(1e-3);
        f64::from(lo - pad)..f64::from(hi + pad)
    };
    let mut methods: Vec<&str> = dots.iter().map(|d| d.method).collect();
    methods.sort_unstable();
    methods.dedup();
    let (r_lo, r_hi) = dots
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), d| {
            (l.min(d.ret), h.max(d.ret))
        });
    // By return: viridis over the explored returns' range (by method: a colour per method).
    let shade = |d: &Dot| {
        if r_hi > r_lo {
            viridis((d.ret - r_lo) / (r_hi - r_lo))
        } else {
            viridis(0.5)
        }
    };
    let root = BitMapBackend::new(out, (800, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if text {
        let caption = match colour {
            Colour::Method => "t-SNE of returned states, by method".to_string(),
            Colour::Return => {
                format!("t-SNE of returned states, by explored return ({r_lo:.2} to {r_hi:.2})")
            }
        };
        builder.caption(caption, ("sans-serif", 20));
    }
    let mut chart = builder
        .build_cartesian_2d(range(0), range(1))
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .x_labels(0)
        .y_labels(0)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    if colour == Colour::Method {
        for (i, &m) in methods.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            let drawn = chart
                .draw_series(
                    dots.iter()
                        .filter(|d| d.method == m)
                        .map(|d| Circle::new(pos(d), 3, c.mix(0.7).filled())),
                )
                .map_err(|e| err(e.to_string()))?;
            if text {
                drawn
                    .label(m)
                    .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
    } else {
        chart
            .draw_series(
                dots.iter()
                    .map(|d| Circle::new(pos(d), 3, shade(d).mix(0.8).filled())),
            )
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

fn pos(d: &Dot) -> (f64, f64) {
    (f64::from(d.xy[0]), f64::from(d.xy[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_with_commas_or_quotes_are_quoted() {
        assert_eq!(csv_field("runs/a"), "runs/a");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
    }

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(2.0), viridis(1.0));
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
    }
}

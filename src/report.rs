//! `iie report DIR...`: every run under the given directories, grouped by recipe (the resolved
//! recipe without `run.seed`, `run.name` and `run.runs_dir`; named after the sweep entry or the
//! `run.name`, without the seed), summarized over seeds as the paper reports curves: final and
//! best greedy test win rate as mean +- 95% confidence interval (Student's t over seeds,
//! [`crate::stats`]), the mean test win rate over the whole run (the area under the curve,
//! which tells a faster learner from a slower one when both end near 100%), env steps to the
//! first test phase at >= 80% and at >= 95%, and wall-clock. Written as
//! Markdown and CSV, with one test-win-rate plot of all groups (mean and 95% band).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{IieError, Result};
use crate::metrics::read_csv;
use crate::plot::{draw, Series};
use crate::stats::mean_ci95;

/// Keys that differ between the seeds of one experiment, or (`learner_threads`) change how a
/// run is computed but not its numbers.
const PER_RUN_KEYS: [&str; 4] = ["seed", "name", "runs_dir", "learner_threads"];

/// One run's numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub dir: PathBuf,
    pub seed: u64,
    pub t_env: f64,
    pub final_win: f64,
    pub best_win: f64,
    /// The mean over every test phase: the area under the curve per env step when test phases
    /// are evenly spaced.
    pub mean_win: f64,
    /// Env steps at the first test phase with win rate >= 0.8.
    pub first_80: Option<f64>,
    /// Env steps at the first test phase with win rate >= 0.95.
    pub first_95: Option<f64>,
    /// Training wall-clock, from the logged steps per second of each interval.
    pub wall_s: f64,
    pub curve: Vec<(f64, f64)>,
}

/// Runs that share a recipe up to the seed.
#[derive(Debug, Clone)]
pub struct Group {
    pub label: String,
    pub runs: Vec<RunSummary>,
}

/// Every directory at or below `root` that holds a run (`metrics.csv` and `recipe.toml`).
fn find_runs(root: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if root.join("metrics.csv").is_file() && root.join("recipe.toml").is_file() {
        out.push(root.to_path_buf());
        return Ok(());
    }
    let entries = std::fs::read_dir(root).map_err(|source| IieError::Io {
        path: root.display().to_string(),
        source,
    })?;
    let mut subs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_dir()
                && p.file_name()
                    .is_some_and(|n| n != "checkpoints" && n != "tb")
        })
        .collect();
    subs.sort();
    for s in subs {
        find_runs(&s, out)?;
    }
    Ok(())
}

/// The recipe without its per-run keys, and the run's name and seed.
fn recipe_key(dir: &Path) -> Result<(String, String, u64)> {
    let path = dir.join("recipe.toml");
    let text = std::fs::read_to_string(&path).map_err(|source| IieError::Io {
        path: path.display().to_string(),
        source,
    })?;
    // A key added by a newer build appears in later runs' recipe.toml at its default: compared
    // as this build resolves them, runs of one recipe stay one group across that change.
    let text = crate::recipe::Recipe::load(&path, &[]).map_or(text, |(_, resolved)| resolved);
    let mut table: toml::Table = toml::from_str(&text)
        .map_err(|e| IieError::Run(format!("{}: {}", path.display(), e.message())))?;
    let run = table.get_mut("run").and_then(toml::Value::as_table_mut);
    let (mut name, mut seed) = ("run".to_string(), 0);
    if let Some(run) = run {
        name = run
            .get("name")
            .and_then(|v| v.as_str())
            .unwrap_or("run")
            .to_string();
        seed = run
            .get("seed")
            .and_then(toml::Value::as_integer)
            .unwrap_or(0)
            .max(0) as u64;
        for k in PER_RUN_KEYS {
            run.remove(k);
        }
    }
    Ok((toml::to_string(&table).unwrap_or_default(), name, seed))
}

/// A group's name: the sweep entry a run dir belongs to (the recipe's file stem and grid
/// values; every sweep run is named `run`), else `run.name` less a trailing seed tag
/// (`3m_qmix_seed2` -> `3m_qmix`), as runs named per seed are still one recipe.
fn group_name(dir: &Path, run_name: &str) -> String {
    if let Some(entry) = crate::sweep::entry_of(dir) {
        return entry;
    }
    let digits = run_name.trim_end_matches(|c: char| c.is_ascii_digit());
    match digits.strip_suffix("seed") {
        Some(base) if digits.len() < run_name.len() && base.len() > 1 => base
            .strip_suffix(['_', '-', '.'])
            .unwrap_or(run_name)
            .to_string(),
        _ => run_name.to_string(),
    }
}

fn summarize_run(dir: &Path, seed: u64) -> Result<RunSummary> {
    let (header, rows) = read_csv(&dir.join("metrics.csv"))?;
    let col = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            IieError::Run(format!(
                "{}: no column `{name}`",
                dir.join("metrics.csv").display()
            ))
        })
    };
    let (t, win, sps) = (
        col("t_env")?,
        col("test_win_rate")?,
        col("env_steps_per_s")?,
    );
    let curve: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r[win].is_finite())
        .map(|r| (r[t], r[win]))
        .collect();
    let mut wall_s = 0.0;
    for pair in rows.windows(2) {
        let (steps, rate) = (pair[1][t] - pair[0][t], pair[1][sps]);
        if steps > 0.0 && rate.is_finite() && rate > 0.0 {
            wall_s += steps / rate;
        }
    }
    Ok(RunSummary {
        dir: dir.to_path_buf(),
        seed,
        t_env: rows.last().map_or(0.0, |r| r[t]),
        final_win: curve.last().map_or(f64::NAN, |p| p.1),
        best_win: curve.iter().map(|p| p.1).fold(f64::NAN, f64::max),
        mean_win: if curve.is_empty() {
            f64::NAN
        } else {
            curve.iter().map(|p| p.1).sum::<f64>() / curve.len() as f64
        },
        first_80: curve.iter().find(|p| p.1 >= 0.8).map(|p| p.0),
        first_95: curve.iter().find(|p| p.1 >= 0.95).map(|p| p.0),
        wall_s,
        curve,
    })
}

/// Finds and groups the runs under `dirs`.
pub fn collect(dirs: &[PathBuf]) -> Result<Vec<Group>> {
    let mut found = Vec::new();
    for d in dirs {
        find_runs(d, &mut found)?;
    }
    if found.is_empty() {
        return Err(IieError::Run(format!(
            "no runs (directories with metrics.csv and recipe.toml) under {}",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let mut groups: BTreeMap<String, (String, Vec<RunSummary>)> = BTreeMap::new();
    for dir in found {
        let (key, name, seed) = recipe_key(&dir)?;
        let run = summarize_run(&dir, seed)?;
        groups
            .entry(key)
            .or_insert_with(|| (group_name(&dir, &name), Vec::new()))
            .1
            .push(run);
    }
    // Two recipes with one name get the name and a number, so labels stay unique.
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out: Vec<Group> = groups
        .into_values()
        .map(|(name, mut runs)| {
            runs.sort_by_key(|r| r.seed);
            let n = seen.entry(name.clone()).or_insert(0);
            *n += 1;
            let label = if *n == 1 {
                name
            } else {
                format!("{name} ({n})")
            };
            Group { label, runs }
        })
        .collect();
    out.sort_by(|a, b| a.label.cmp(&b.label));
    Ok(out)
}

fn pct((mean, ci): (f64, f64)) -> String {
    if mean.is_finite() {
        format!("{:.1} +- {:.1}", 100.0 * mean, 100.0 * ci)
    } else {
        "-".into()
    }
}

/// The Markdown table.
pub fn markdown(groups: &[Group]) -> String {
    let mut s = String::from(
        "| runs | seeds | env steps | final test win % (mean +- 95% CI) | best test win % | \
         mean over the run % | first >= 80% (per seed) | first >= 95% (per seed) | \
         wall-clock (mean) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let firsts = |g: &Group, at: fn(&RunSummary) -> Option<f64>| {
        g.runs
            .iter()
            .map(|r| at(r).map_or("never".into(), |t| format!("{:.0}k", t / 1000.0)))
            .collect::<Vec<String>>()
            .join(" / ")
    };
    for g in groups {
        let finals: Vec<f64> = g.runs.iter().map(|r| r.final_win).collect();
        let bests: Vec<f64> = g.runs.iter().map(|r| r.best_win).collect();
        let means: Vec<f64> = g.runs.iter().map(|r| r.mean_win).collect();
        let seeds: Vec<String> = g.runs.iter().map(|r| r.seed.to_string()).collect();
        let steps = g.runs.iter().map(|r| r.t_env).fold(f64::NAN, f64::min);
        let wall = g.runs.iter().map(|r| r.wall_s).sum::<f64>() / g.runs.len().max(1) as f64;
        let _ = writeln!(
            s,
            "| {} | {} | {:.0}k | {} | {} | {} | {} | {} | {:.1} min |",
            g.label,
            seeds.join(" "),
            steps / 1000.0,
            pct(mean_ci95(&finals)),
            pct(mean_ci95(&bests)),
            pct(mean_ci95(&means)),
            firsts(g, |r| r.first_80),
            firsts(g, |r| r.first_95),
            wall / 60.0
        );
    }
    s
}

/// One line per run.
pub fn csv(groups: &[Group]) -> String {
    let mut s = String::from(
        "group,seed,dir,t_env,final_test_win_rate,best_test_win_rate,mean_test_win_rate,\
         first_80,first_95,wall_s\n",
    );
    for g in groups {
        for r in &g.runs {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{:.1}",
                g.label,
                r.seed,
                r.dir.display(),
                r.t_env,
                r.final_win,
                r.best_win,
                r.mean_win,
                r.first_80.map_or(String::new(), |t| t.to_string()),
                r.first_95.map_or(String::new(), |t| t.to_string()),
                r.wall_s
            );
        }
    }
    s
}

/// Writes `report.md`, `report.csv` and `test_win_rate.png` into `out`; returns the table.
pub fn write(dirs: &[PathBuf], out: &Path) -> Result<String> {
    let groups = collect(dirs)?;
    std::fs::create_dir_all(out).map_err(|source| IieError::Io {
        path: out.display().to_string(),
        source,
    })?;
    let table = markdown(&groups);
    for (name, text) in [("report.md", table.clone()), ("report.csv", csv(&groups))] {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|source| IieError::Io {
            path: path.display().to_string(),
            source,
        })?;
    }
    let series: Vec<Series> = groups
        .iter()
        .map(|g| Series {
            label: g.label.clone(),
            runs: g.runs.iter().map(|r| r.curve.clone()).collect(),
        })
        .collect();
    draw(&series, "test_win_rate", &out.join("test_win_rate.png"))?;
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_run(dir: &Path, recipe: &str, wins: &[f64]) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join("recipe.toml"), recipe).unwrap();
        let mut csv = String::from("t_env,test_win_rate,env_steps_per_s\n");
        for (i, w) in wins.iter().enumerate() {
            csv.push_str(&format!("{},{w},100\n", i * 1000));
        }
        std::fs::write(dir.join("metrics.csv"), csv).unwrap();
    }

    fn fake_run(root: &Path, name: &str, seed: u64, lr: f64, wins: &[f64]) {
        let recipe = format!(
            "[algorithm]\nkind = \"qmix\"\nlr = {lr}\n\n[run]\nname = \"{name}\"\nseed = {seed}\nruns_dir = \"x{seed}\"\n"
        );
        write_run(&root.join(name).join(format!("s{seed}")), &recipe, wins);
    }

    #[test]
    fn runs_group_by_recipe_up_to_the_seed() {
        let tmp = tempfile::tempdir().unwrap();
        fake_run(tmp.path(), "a", 0, 0.1, &[0.0, 0.5, 0.9]);
        fake_run(tmp.path(), "a", 1, 0.1, &[0.0, 0.2, 0.7]);
        fake_run(tmp.path(), "a", 2, 0.2, &[0.0, 1.0, 1.0]);
        let groups = collect(&[tmp.path().to_path_buf()]).unwrap();
        assert_eq!(groups.len(), 2, "a different lr is another experiment");
        assert_eq!(groups[0].label, "a");
        assert_eq!(groups[0].runs.len(), 2);
        assert_eq!(groups[1].label, "a (2)");
        let r = &groups[0].runs[0];
        assert_eq!(
            (r.final_win, r.best_win, r.first_80, r.first_95),
            (0.9, 0.9, Some(2000.0), None)
        );
        assert!((r.mean_win - 1.4 / 3.0).abs() < 1e-12, "{}", r.mean_win);
        assert_eq!(groups[0].runs[1].first_80, None);
        assert_eq!(groups[1].runs[0].first_95, Some(1000.0));
        assert!((r.wall_s - 20.0).abs() < 1e-9, "2000 steps at 100/s");
        let table = markdown(&groups);
        assert!(
            table.contains("| a | 0 1 | 2k | 80.0 +- 127.1 |"),
            "{table}"
        );
        assert!(table.contains("| 2k / never | never / never |"), "{table}");
        // The mean over each run: (0 + 0.5 + 0.9) / 3 and (0 + 0.2 + 0.7) / 3.
        assert!(table.contains("| 38.3 +- "), "{table}");
        let csv = csv(&groups);
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .ends_with(",0.9,0.9,0.4666666666666666,2000,,20.0"),
            "{csv}"
        );
    }

    #[test]
    fn a_sweep_of_two_recipes_reports_one_row_per_recipe_named_after_it() {
        // What `iie sweep` writes: <out>/<entry>/seed<s>/run/<timestamp>/, run.name = "run".
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("sweeps/s");
        for (stem, lr) in [
            ("combat_3m_sparse_qmix", 0.1),
            ("combat_3m_sparse_iie", 0.2),
        ] {
            for seed in 0..3u64 {
                let home = out.join(stem).join(format!("seed{seed}"));
                let recipe = format!(
                    "[algorithm]\nkind = \"qmix\"\nlr = {lr}\n\n[run]\nname = \"run\"\n\
                     seed = {seed}\nruns_dir = {:?}\n",
                    home.display().to_string()
                );
                let dir = home.join("run").join("20261218-120000");
                write_run(&dir, &recipe, &[0.0, 0.1 * seed as f64]);
            }
        }
        let groups = collect(&[out]).unwrap();
        let labels: Vec<&str> = groups.iter().map(|g| g.label.as_str()).collect();
        assert_eq!(labels, ["combat_3m_sparse_iie", "combat_3m_sparse_qmix"]);
        assert!(groups.iter().all(|g| g.runs.len() == 3));
        let table = markdown(&groups);
        assert!(
            table.contains("| combat_3m_sparse_qmix | 0 1 2 |"),
            "{table}"
        );
        assert!(!table.contains("\n| run |"), "{table}");
    }

    #[test]
    fn a_seed_tag_at_the_end_of_a_run_name_is_not_part_of_the_group() {
        let dir = Path::new("runs/x/20261218-120000");
        for (name, label) in [
            ("3m_qmix_seed2", "3m_qmix"),
            ("3m-qmix-seed10", "3m-qmix"),
            ("3m_qmix", "3m_qmix"),
            ("myseed2", "myseed2"),
            ("_seed2", "_seed2"),
            ("seed2", "seed2"),
            ("3m_seed", "3m_seed"),
        ] {
            assert_eq!(group_name(dir, name), label, "{name}");
        }
    }

    #[test]
    fn a_key_a_newer_build_added_at_its_default_does_not_split_a_group() {
        let tmp = tempfile::tempdir().unwrap();
        let recipe = |seed: u64, extra: &str| {
            format!(
                "[env]\nkind = \"predator_prey\"\n\n[algorithm]\nkind = \"qmix\"\n\n\
                 [run]\nname = \"pp\"\nseed = {seed}\nt_max = 2000\n{extra}"
            )
        };
        write_run(&tmp.path().join("pp/s0"), &recipe(0, ""), &[0.0, 0.5]);
        write_run(
            &tmp.path().join("pp/s1"),
            &recipe(1, "torch_threads = 1\n"),
            &[0.0, 0.25],
        );
        write_run(
            &tmp.path().join("pp/s2"),
            &recipe(2, "torch_threads = 2\n"),
            &[0.0, 1.0],
        );
        let groups = collect(&[tmp.path().to_path_buf()]).unwrap();
        let sizes: Vec<usize> = groups.iter().map(|g| g.runs.len()).collect();
        assert_eq!(
            sizes,
            [2, 1],
            "the default joins the old runs; another value does not"
        );
    }
}

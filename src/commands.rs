//! What the CLI subcommands do, as library functions (the binary only parses arguments).

use std::path::Path;

use iie_framework::bench::BenchRow;
use iie_framework::conformance::{self, Options};
use iie_framework::episode::EpisodeShape;
use iie_framework::replay_html::html_player;
use iie_framework::runner::{check_views, Policy};
use iie_models::config::AlgorithmKind;
use iie_models::learner::Learner;

use crate::checkpoint;
use crate::error::{IieError, Result};
use crate::recipe::Recipe;
use crate::train::{mix_seed, Trainer};

/// Result of `iie eval`.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    pub episodes: usize,
    pub return_mean: f64,
    pub win_rate: f64,
    pub ep_length_mean: f64,
    pub checkpoint: String,
}

/// Greedy episodes with the latest checkpoint of `run_dir`; optionally writes an HTML replay of
/// the first episode.
pub fn eval(run_dir: &Path, episodes: usize, replay: Option<&Path>) -> Result<EvalReport> {
    iie_models::init_torch_threads();
    let (recipe, _) = Recipe::load(&run_dir.join("recipe.toml"), &[])?;
    let ckpt = checkpoint::latest(run_dir)?
        .ok_or_else(|| IieError::Run(format!("{}: no checkpoint yet", run_dir.display())))?;
    let seed = recipe.run.seed;
    let mut env = recipe.env.build(mix_seed(seed, 0xE7A1))?;
    let shape = EpisodeShape::of(env.spec());
    let mut learner = Learner::new(
        recipe.learner_config(),
        shape,
        recipe.run.device.to_tch()?,
        seed,
    )?;
    learner.load(&ckpt)?;
    if let Some(name) = learner.first_non_finite_parameter() {
        return Err(IieError::Run(format!(
            "{}: parameter `{name}` is not finite; evaluate an earlier checkpoint",
            ckpt.display()
        )));
    }
    let (mut ret, mut wins, mut len) = (0.0, 0.0, 0.0);
    let mut actions = vec![0usize; shape.n_agents];
    for i in 0..episodes {
        let want_frames = i == 0 && replay.is_some();
        env.reset(mix_seed(seed ^ 0xE7A1, i as u64))?;
        // The checks training makes each step, so a bad env value is an error naming the
        // step, not a NaN mean.
        check_views(env.as_ref(), &shape, 0, 0.0)?;
        learner.policy.begin_episode(shape.n_agents);
        let mut frames = Vec::new();
        let mut captions = Vec::new();
        let mut total = 0.0;
        let mut steps: u32 = 0;
        loop {
            if want_frames {
                frames.push(env.render_svg().ok_or_else(|| {
                    IieError::Run(format!(
                        "{} cannot render, so --replay is unavailable",
                        env.spec().name
                    ))
                })?);
                captions.push(format!("return {total:.2}"));
            }
            learner
                .policy
                .act(env.obs(), env.avail_actions(), false, &mut actions);
            let r = env.step(&actions)?;
            steps += 1;
            check_views(env.as_ref(), &shape, steps as usize, r.reward)?;
            total += f64::from(r.reward);
            if r.done() {
                wins += f64::from(u8::from(r.won));
                if want_frames {
                    frames.push(env.render_svg().unwrap_or_default());
                    captions.push(format!(
                        "return {total:.2}, {}",
                        if r.won { "won" } else { "lost" }
                    ));
                }
                break;
            }
        }
        ret += total;
        len += f64::from(steps);
        if let (true, Some(out)) = (want_frames, replay) {
            let page = html_player(
                &format!("{} — {}", env.spec().name, run_dir.display()),
                &frames,
                &captions,
            );
            std::fs::write(out, page).map_err(|source| IieError::Io {
                path: out.display().to_string(),
                source,
            })?;
        }
    }
    let n = episodes.max(1) as f64;
    Ok(EvalReport {
        episodes,
        return_mean: ret / n,
        win_rate: wins / n,
        ep_length_mean: len / n,
        checkpoint: ckpt.display().to_string(),
    })
}

/// `iie list`: env kinds, algorithms, and the recipes found under `recipes_dir`.
pub fn list(recipes_dir: &Path) -> String {
    let mut out = String::from("env kinds (an [env] table that builds, after kind = ...):\n");
    for a in crate::registry::adapters() {
        let example = a.example.replace('\n', "; ");
        out.push_str(&format!(
            "  {:<14} {}\n  {:<14}   {example}\n",
            a.kind, a.about, ""
        ));
    }
    out.push_str(&format!("algorithms:  {}\n", AlgorithmKind::ALL.join(", ")));
    #[cfg(feature = "combat")]
    out.push_str(&format!(
        "combat maps: {}\n",
        iie_combat::map_names().join(", ")
    ));
    let mut recipes: Vec<String> = std::fs::read_dir(recipes_dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .map(|p| p.display().to_string())
                .collect()
        })
        .unwrap_or_default();
    recipes.sort();
    out.push_str(&format!("recipes ({}):\n", recipes_dir.display()));
    for r in recipes {
        out.push_str(&format!("  {r}\n"));
    }
    out
}

/// `iie check`: parses the recipe and builds its env; a one-line summary.
pub fn check(path: &Path, overrides: &[String]) -> Result<String> {
    let (recipe, _) = Recipe::load(path, overrides)?;
    let mut env = recipe.env.build(recipe.run.seed)?;
    let s = env.spec().clone();
    s.validate()
        .map_err(|e| IieError::Run(format!("{}: env spec: {e}", path.display())))?;
    recipe.run.device.to_tch()?;
    preflight(&recipe).map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
    iie_models::learner::check_fits(&recipe.learner_config(), &EpisodeShape::of(&s))
        .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
    if recipe.iie.is_some() {
        if let Some(why) = iie_models::iie::unsupported_reason(env.as_mut()) {
            return Err(IieError::Run(format!("{}: [iie]: {why}", path.display())));
        }
    }
    Ok(format!(
        "{}: ok — env {} ({} agents, obs {}, state {}, {} actions, limit {}), {:?}{}, t_max {}, seed {}",
        path.display(),
        s.name,
        s.n_agents,
        s.obs_dim,
        s.state_dim,
        s.n_actions,
        s.episode_limit,
        recipe.algorithm.kind,
        if recipe.iie.is_some() { " + IIE" } else { "" },
        recipe.run.t_max,
        recipe.run.seed
    ))
}

/// The fast conformance checks on a recipe's env (see [`conformance::preflight`]): a broken
/// env is refused with the check's fix-it message before anything trains on it.
pub fn preflight(recipe: &Recipe) -> Result<()> {
    let seed = recipe.run.seed;
    let factory = || recipe.env.build(seed);
    conformance::preflight(&factory, recipe.iie.is_some()).map_err(|failure| {
        IieError::Run(format!(
            "the env fails a fast conformance check, so nothing trains on it: {failure} \
             (`iie conformance <recipe>` runs every check)"
        ))
    })
}

/// `iie conformance`: the adapter conformance report for a recipe's env.
pub fn conformance(path: &Path) -> Result<(bool, String)> {
    let (recipe, _) = Recipe::load(path, &[])?;
    let config = recipe.env;
    let seed = recipe.run.seed;
    let factory = move || config.build(seed);
    let report = conformance::run_all(&factory, &Options::default());
    Ok((report.passed(), report.to_string()))
}

/// `iie bench <what>`.
pub fn bench(what: &str, quick: bool) -> Result<Vec<BenchRow>> {
    let not_built = |feature: &str| {
        IieError::Run(format!(
            "bench {what}: this binary was built without the `{feature}` feature; \
             rebuild with `cargo build --release --features {feature}` (or `--features full`)"
        ))
    };
    match what {
        #[cfg(feature = "bench")]
        "qmix" => Ok(iie_models::bench::qmix_rows(quick, tch::Device::Cpu)?),
        #[cfg(feature = "bench")]
        "algorithms" => {
            let mut rows = iie_models::bench::qmix_rows(quick, tch::Device::Cpu)?;
            for name in &AlgorithmKind::ALL[1..] {
                let kind = AlgorithmKind::from_name(name).ok_or_else(|| {
                    IieError::Run(format!("bench: `{name}` is listed but not parsed"))
                })?;
                rows.extend(iie_models::bench::algorithm_rows(
                    kind,
                    quick,
                    tch::Device::Cpu,
                )?);
            }
            Ok(rows)
        }
        #[cfg(all(feature = "bench", feature = "combat"))]
        "train" => crate::bench_train::rows(quick),
        #[cfg(not(all(feature = "bench", feature = "combat")))]
        "train" => Err(not_built(if cfg!(feature = "bench") {
            "combat"
        } else {
            "bench"
        })),
        #[cfg(feature = "bench")]
        "iie" => {
            let mut case = iie_models::iie::bench::IieBenchCase::three_m();
            if quick {
                case.repeats = 1;
            }
            let mut rows = iie_models::iie::bench::bench_iie(case);
            rows.extend(iie_models::iie::bench::bench_state_generators(case));
            rows.extend(iie_models::iie::bench::bench_gc_policy(case));
            Ok(rows)
        }
        #[cfg(not(feature = "bench"))]
        "qmix" | "iie" | "algorithms" => Err(not_built("bench")),
        other => {
            if let Some(kind) = AlgorithmKind::from_name(other) {
                #[cfg(feature = "bench")]
                return Ok(iie_models::bench::algorithm_rows(
                    kind,
                    quick,
                    tch::Device::Cpu,
                )?);
                #[cfg(not(feature = "bench"))]
                {
                    let _ = kind;
                    return Err(not_built("bench"));
                }
            }
            if let Some(feature) = crate::registry::missing_feature(other) {
                return Err(not_built(feature));
            }
            if !cfg!(feature = "bench") && crate::registry::find(other).is_some() {
                return Err(not_built("bench"));
            }
            let benches: Vec<&str> = crate::registry::adapters()
                .iter()
                .filter(|a| a.bench.is_some())
                .map(|a| a.kind)
                .collect();
            match crate::registry::find(other).and_then(|a| a.bench) {
                Some(run) => run(quick).map_err(|e| IieError::Run(format!("bench {other}: {e}"))),
                None => Err(IieError::Run(format!(
                    "unknown bench `{other}`; valid: {}, algorithms, train, iie, {}",
                    AlgorithmKind::ALL.join(", "),
                    benches.join(", ")
                ))),
            }
        }
    }
}

/// A short training run's trainer, for callers that want to drive it themselves.
pub fn trainer(path: &Path, overrides: &[String]) -> Result<Trainer> {
    let (recipe, resolved) = Recipe::load(path, overrides)?;
    Trainer::create(recipe, &resolved)
}

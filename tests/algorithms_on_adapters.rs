//! Every algorithm trains on every built-in adapter (issue 17: "works with every adapter"): a
//! short run per pair, from a recipe, through action selection, the replay or rollout, at least
//! two updates and a greedy test, with finite losses in the logged rows. The learners' maths
//! is tested elsewhere (hand-computed losses, resume equivalence, learning on the reference
//! env); this checks the seams: each adapter's obs, state, masks and rewards reach each learner.

use std::path::Path;

use iie::recipe::Recipe;
use iie::train::Trainer;
use iie_models::config::AlgorithmKind;

mod common;
use common::quiet;

/// `[algorithm]`, `[replay]` and `[run]` for `kind`, sized for a few seconds of debug build.
fn recipe(env: &str, kind: &str) -> String {
    let ppo = matches!(kind, "mappo" | "ippo");
    let (algorithm, replay, parallel) = if ppo {
        (
            format!("kind = \"{kind}\"\n[algorithm.ppo]\nepochs = 2\n"),
            String::new(),
            2,
        )
    } else {
        (
            format!(
                "kind = \"{kind}\"\nepsilon = {{ start = 1.0, finish = 0.05, anneal_steps = 200 }}\n"
            ),
            "[replay]\nbatch_size = 2\nbuffer_size = 20\n".to_owned(),
            1,
        )
    };
    format!(
        "[env]\n{env}\n\n[algorithm]\n{algorithm}\n{replay}\n[run]\nname = \"{kind}\"\nseed = 1\n\
         t_max = 240\ntest_interval = 120\ntest_episodes = 1\ncheckpoint_interval = 100000\n\
         parallel_envs = {parallel}\n"
    )
}

/// Trains every algorithm on the env table `env`; checks each run's logged rows.
fn every_algorithm_trains_on(env: &str) {
    let tmp = tempfile::tempdir().expect("tempdir");
    for kind in AlgorithmKind::ALL {
        let runs = tmp.path().join(kind);
        let set = [format!("run.runs_dir={:?}", runs.display().to_string())];
        let text = recipe(env, kind);
        let (recipe, resolved) = Recipe::parse("adapter.toml", &text, &set)
            .unwrap_or_else(|e| panic!("{kind} on `{env}`: recipe: {e}\n{text}"));
        let dir = Trainer::create(recipe, &resolved)
            .unwrap_or_else(|e| panic!("{kind} on `{env}`: trainer: {e:#}"))
            .run(&quiet(None))
            .unwrap_or_else(|e| panic!("{kind} on `{env}`: run: {e:#}"));
        check_rows(&dir, kind, env);
    }
}

/// The rows as written: every non-empty cell a finite number, the last row past `t_max` with
/// updates, a greedy test and a loss.
fn check_rows(dir: &Path, kind: &str, env: &str) {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).expect("metrics.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let rows: Vec<Vec<Option<f64>>> = lines
        .map(|l| {
            l.split(',')
                .zip(&header)
                .map(|(cell, h)| {
                    (!cell.is_empty()).then(|| {
                        let v: f64 = cell
                            .parse()
                            .unwrap_or_else(|_| panic!("{kind} on `{env}`: {h} = {cell:?}"));
                        assert!(v.is_finite(), "{kind} on `{env}`: {h} = {v}");
                        v
                    })
                })
                .collect()
        })
        .collect();
    let last = rows.last().expect("logged rows");
    let value = |name: &str| -> f64 {
        let i = header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("{kind} on `{env}`: no `{name}` column in {header:?}"));
        last[i].unwrap_or_else(|| panic!("{kind} on `{env}`: `{name}` empty in the last row"))
    };
    let (t, updates) = (value("t_env"), value("updates"));
    assert!(t >= 240.0, "{kind} on `{env}`: stopped at t_env {t}");
    assert!(updates >= 2.0, "{kind} on `{env}`: {updates} updates");
    value("test_return_mean");
    value(if matches!(kind, "mappo" | "ippo") {
        "ppo_value_loss"
    } else {
        "loss"
    });
}

#[test]
fn every_algorithm_trains_on_combat() {
    every_algorithm_trains_on("kind = \"combat\"\nmap = \"3m\"");
}

#[test]
fn every_algorithm_trains_on_particles() {
    every_algorithm_trains_on("kind = \"particles\"\nscenario = \"spread\"\nn_agents = 3");
}

#[test]
fn every_algorithm_trains_on_mujoco() {
    every_algorithm_trains_on("kind = \"mujoco\"\nscene = \"box_push\"");
}

#[test]
fn every_algorithm_trains_on_pettingzoo() {
    every_algorithm_trains_on(
        "kind = \"pettingzoo\"\nenv = \"mpe2.simple_spread_v3\"\nkwargs = { N = 3 }",
    );
}

#[test]
fn every_algorithm_trains_on_the_reference_env() {
    every_algorithm_trains_on(
        "kind = \"predator_prey\"\ngrid = 5\npredators = 3\nprey = 1\nepisode_limit = 25",
    );
}

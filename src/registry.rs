//! The adapter registry: every env kind a binary offers, with a one-line description, a
//! minimal `[env]` table and its benchmark. It drives `iie list`, `iie bench <kind>` and the
//! "valid env kinds" of recipe errors; typetag still does the parsing.
//!
//! Why explicit (issue 18): the kinds used to be read off typetag's error message for an
//! impossible kind, which breaks when the message changes and cannot carry anything but names.
//! Built-in adapters are listed here; a crate with its own env calls [`register`] (or passes
//! its adapters to [`crate::cli::main_with`]) before anything reads the registry.

use std::sync::{Mutex, PoisonError};

use iie_framework::bench::BenchRow;

/// A benchmark: `quick` for fewer repetitions; the error says what failed.
pub type BenchFn = fn(bool) -> Result<Vec<BenchRow>, String>;

/// One env kind.
#[derive(Debug, Clone, Copy)]
pub struct Adapter {
    /// The `[env] kind` (the config's `#[typetag::serde(name = ...)]`).
    pub kind: &'static str,
    /// One line for `iie list`.
    pub about: &'static str,
    /// A minimal `[env]` table body that builds (without the `kind` line).
    pub example: &'static str,
    pub bench: Option<BenchFn>,
}

/// An adapter of this repository, with the facade feature that links it (`None`: always).
#[derive(Debug, Clone, Copy)]
struct Builtin {
    adapter: Adapter,
    feature: Option<&'static str>,
    linked: bool,
}

/// Benchmarks need both the adapter and the `bench` feature; `None` otherwise.
macro_rules! bench_of {
    ($feature:literal, $path:path) => {{
        #[cfg(all(feature = "bench", feature = $feature))]
        let run: Option<BenchFn> = Some(|quick| $path(quick).map_err(|e| e.to_string()));
        #[cfg(not(all(feature = "bench", feature = $feature)))]
        let run: Option<BenchFn> = None;
        run
    }};
}

/// Every adapter in this repository, linked or not (in `iie list` order).
fn repository_adapters() -> [Builtin; 5] {
    [
        Builtin {
            adapter: Adapter {
                kind: "predator_prey",
                about: "the framework's reference grid world (exact reset_to)",
                example: "grid = 5\npredators = 3\nprey = 1",
                bench: None,
            },
            feature: None,
            linked: true,
        },
        Builtin {
            adapter: Adapter {
                kind: "combat",
                about:
                    "SMAC-like combat simulator: every SMAC / SMACv2 map, dense or sparse reward",
                example: "map = \"3m\"\nreward = \"dense\"",
                bench: bench_of!("combat", iie_combat::bench::bench_rows),
            },
            feature: Some("combat"),
            linked: cfg!(feature = "combat"),
        },
        Builtin {
            adapter: Adapter {
                kind: "particles",
                about: "rapier2d particle world (MPE-style spread, with physics)",
                example: "scenario = \"spread\"\nn_agents = 3",
                bench: bench_of!("particles", iie_particles::bench::bench_rows),
            },
            feature: Some("particles"),
            linked: cfg!(feature = "particles"),
        },
        Builtin {
            adapter: Adapter {
                kind: "mujoco",
                about: "MuJoCo multi-agent scenes (box push)",
                example: "scene = \"box_push\"",
                bench: bench_of!("mujoco", iie_mujoco::bench::bench_rows),
            },
            feature: Some("mujoco"),
            linked: cfg!(feature = "mujoco"),
        },
        Builtin {
            adapter: Adapter {
                kind: "pettingzoo",
                about: "any PettingZoo parallel env, through a Python subprocess",
                example: "env = \"mpe2.simple_spread_v3\"\nkwargs = { N = 3 }",
                bench: bench_of!("pettingzoo", iie_pettingzoo::bench::bench_rows),
            },
            feature: Some("pettingzoo"),
            linked: cfg!(feature = "pettingzoo"),
        },
    ]
}

/// The adapters of this repository that this binary links (its cargo features).
pub fn builtin() -> Vec<Adapter> {
    repository_adapters()
        .into_iter()
        .filter(|b| b.linked)
        .map(|b| b.adapter)
        .collect()
}

/// For a kind of this repository that this build left out: the cargo feature that links it.
pub fn missing_feature(kind: &str) -> Option<&'static str> {
    repository_adapters()
        .into_iter()
        .find(|b| !b.linked && b.adapter.kind == kind)
        .and_then(|b| b.feature)
}

static REGISTERED: Mutex<Vec<Adapter>> = Mutex::new(Vec::new());

/// Adds an adapter from outside this crate; registering a kind again replaces it.
pub fn register(adapter: Adapter) {
    let mut list = REGISTERED.lock().unwrap_or_else(PoisonError::into_inner);
    list.retain(|a| a.kind != adapter.kind);
    list.push(adapter);
}

/// Built-in adapters, then registered ones (a registered kind shadows a built-in one).
pub fn adapters() -> Vec<Adapter> {
    crate::link_adapters();
    let registered = REGISTERED
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .clone();
    let mut all: Vec<Adapter> = builtin()
        .into_iter()
        .filter(|b| registered.iter().all(|r| r.kind != b.kind))
        .collect();
    all.extend(registered);
    all
}

/// The registered kinds, in [`adapters`] order.
pub fn kinds() -> Vec<&'static str> {
    adapters().iter().map(|a| a.kind).collect()
}

pub fn find(kind: &str) -> Option<Adapter> {
    adapters().into_iter().find(|a| a.kind == kind)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recipe::Recipe;

    /// What typetag knows, read off its error text: in a test only, to keep the list honest.
    fn typetag_kinds() -> Vec<String> {
        crate::link_adapters();
        let probe =
            toml::from_str::<Box<dyn iie_framework::config::EnvConfig>>("kind = \"__probe__\"");
        let msg = probe
            .err()
            .map(|e| e.message().to_string())
            .unwrap_or_default();
        msg.split('`')
            .skip(1)
            .step_by(2)
            .skip(1)
            .map(str::to_string)
            .collect()
    }

    #[test]
    fn every_linked_kind_is_registered_and_every_example_parses() {
        let mut registered: Vec<String> = builtin().iter().map(|a| a.kind.to_string()).collect();
        let mut linked = typetag_kinds();
        registered.sort();
        linked.sort();
        assert_eq!(registered, linked);
        for a in builtin() {
            let text = format!(
                "[env]\nkind = \"{}\"\n{}\n[algorithm]\nkind = \"qmix\"\n",
                a.kind, a.example
            );
            Recipe::parse("example.toml", &text, &[])
                .unwrap_or_else(|e| panic!("{}: example does not parse: {e}", a.kind));
        }
    }

    #[test]
    fn iie_list_shows_every_kind_with_its_example() {
        let text = crate::commands::list(std::path::Path::new("recipes"));
        for a in builtin() {
            assert!(text.contains(a.kind) && text.contains(a.about), "{text}");
        }
        assert!(text.contains("map = \"3m\"; reward = \"dense\""), "{text}");
    }

    #[test]
    fn benches_come_from_the_registry() {
        let err = crate::commands::bench("predator_prey", true)
            .unwrap_err()
            .to_string();
        let expected = if cfg!(feature = "full") {
            "valid: qmix, vdn, cw_qmix, ow_qmix, qplex, mappo, ippo, algorithms, train, iie, \
             combat, particles, mujoco, pettingzoo"
        } else {
            "valid: qmix, vdn, cw_qmix, ow_qmix, qplex, mappo, ippo, algorithms, train, iie, \
             combat, particles"
        };
        assert!(err.contains(expected), "{err}");
    }

    #[test]
    fn a_registered_adapter_is_listed_after_the_builtins_and_replaces_its_kind() {
        let mine = Adapter {
            kind: "my_env_for_the_registry_test",
            about: "test",
            example: "",
            bench: None,
        };
        register(mine);
        register(Adapter {
            about: "again",
            ..mine
        });
        let all = adapters();
        let builtin = builtin();
        let first: Vec<&str> = all[..builtin.len()].iter().map(|a| a.kind).collect();
        assert_eq!(first, builtin.iter().map(|a| a.kind).collect::<Vec<_>>());
        let found: Vec<_> = all.iter().filter(|a| a.kind == mine.kind).collect();
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].about, "again");
    }
}

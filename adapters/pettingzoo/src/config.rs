//! `[env] kind = "pettingzoo"`: which env to build, and where Python and the worker live.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::PettingZooError;

/// ```toml
/// [env]
/// kind = "pettingzoo"
/// env = "mpe2.simple_spread_v3"       # module, or "module:constructor" (default parallel_env)
/// kwargs = { N = 3, max_cycles = 25 } # keyword arguments for the constructor
/// # python = ".venv/bin/python"       # default: IIE_PYTHON, else the nearest .venv/bin/python
/// # timeout_s = 30.0                  # per request, including the first import
/// # colocate = true                   # run each step's hand-offs on one CPU
/// # spin_us = 0                       # > 0 (with colocate = false): poll, don't sleep
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PettingZooConfig {
    /// Python module holding the env constructor, optionally `module:callable`.
    pub env: String,
    /// Keyword arguments for the constructor (a TOML table becomes a Python dict).
    #[serde(default)]
    pub kwargs: serde_json::Map<String, serde_json::Value>,
    /// Python interpreter; relative paths are taken from the working directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub python: Option<PathBuf>,
    /// Seconds the worker may take to answer any one request.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Run each request with the worker and the waiting thread on one CPU, the one the
    /// thread is on: the two never compute at once, and a wake-up on another CPU costs tens
    /// of microseconds per hand-off on virtual machines (`iie bench pettingzoo` measures
    /// both ways). The worker is pinned and follows the thread; the thread is held only while
    /// it waits.
    #[serde(default = "default_colocate")]
    pub colocate: bool,
    /// Microseconds each side polls for the other's frame before it sleeps in the kernel
    /// (0, the default: sleep at once). With a CPU to spare for each side this removes the
    /// wake-ups from a step (`iie bench pettingzoo`, case `spin`) at the price of one busy
    /// CPU while the worker steps; it needs `colocate = false` and two CPUs (refused where the
    /// process has one), since two processes polling on one CPU would take turns stalling each
    /// other. With several envs in parallel, each polling pair wants two CPUs of its own.
    #[serde(default)]
    pub spin_us: u32,
    /// Episode length, for envs without `max_cycles`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode_limit: Option<usize>,
    /// Return bounds for return-to-go prompts; default: the hook's, else ±episode_limit·agents.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub return_bounds: Option<(f32, f32)>,
    /// Extra directories put first on the worker's `sys.path` (for your own env modules).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sys_path: Vec<PathBuf>,
    /// The worker script; default: IIE_PETTINGZOO_WORKER, else the one shipped with the crate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worker: Option<PathBuf>,
}

fn default_timeout() -> f64 {
    30.0
}

fn default_colocate() -> bool {
    true
}

impl PettingZooConfig {
    /// A config for `env` with default everything else.
    pub fn new(env: impl Into<String>) -> Self {
        Self {
            env: env.into(),
            kwargs: serde_json::Map::new(),
            python: None,
            timeout_s: default_timeout(),
            colocate: default_colocate(),
            spin_us: 0,
            episode_limit: None,
            return_bounds: None,
            sys_path: Vec::new(),
            worker: None,
        }
    }

    /// Builder: sets one constructor keyword argument.
    pub fn kwarg(mut self, key: &str, value: impl Into<serde_json::Value>) -> Self {
        self.kwargs.insert(key.into(), value.into());
        self
    }

    pub fn validate(&self) -> Result<(), PettingZooError> {
        let bad = |field, reason: String| Err(PettingZooError::Config { field, reason });
        let (module, ctor) = self
            .env
            .split_once(':')
            .unwrap_or((&self.env, "parallel_env"));
        let ident = |s: &str| {
            !s.is_empty()
                && s.split('.').all(|part| {
                    part.chars()
                        .next()
                        .is_some_and(|c| c.is_alphabetic() || c == '_')
                        && part.chars().all(|c| c.is_alphanumeric() || c == '_')
                })
        };
        if !ident(module) || !ident(ctor) || ctor.contains('.') {
            return bad(
                "env",
                format!(
                    "`{}` is not a Python module path like `mpe2.simple_spread_v3` (optionally `module:constructor`)",
                    self.env
                ),
            );
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= MAX_TIMEOUT_S)
        {
            return bad(
                "timeout_s",
                format!(
                    "{} must be a positive number of seconds, at most {MAX_TIMEOUT_S} (a day)",
                    self.timeout_s
                ),
            );
        }
        if self.spin_us > MAX_SPIN_US {
            return bad(
                "spin_us",
                format!("{} must be at most {MAX_SPIN_US} (a second)", self.spin_us),
            );
        }
        if self.spin_us > 0 && self.colocate {
            return bad(
                "spin_us",
                format!(
                    "{} needs `colocate = false`: on one CPU each side's polling would stall the other",
                    self.spin_us
                ),
            );
        }
        if self.episode_limit == Some(0) {
            return bad("episode_limit", "must be positive".into());
        }
        if let Some((lo, hi)) = self.return_bounds {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return bad(
                    "return_bounds",
                    format!("[{lo}, {hi}] must be finite with low < high"),
                );
            }
        }
        Ok(())
    }

    /// The interpreter to run: `python`, else `IIE_PYTHON`, else the nearest `.venv/bin/python`
    /// above the working directory, else the workspace's.
    pub fn resolve_python(&self) -> Result<PathBuf, PettingZooError> {
        if let Some(p) = &self.python {
            return existing("python", p);
        }
        if let Some(p) = std::env::var_os("IIE_PYTHON") {
            return existing("python", Path::new(&p));
        }
        let mut tried = Vec::new();
        let cwd = std::env::current_dir().ok();
        let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for start in cwd
            .iter()
            .map(PathBuf::as_path)
            .chain([workspace.as_path()])
        {
            for dir in start.ancestors() {
                let candidate = dir.join(".venv/bin/python");
                if candidate.exists() {
                    return Ok(candidate);
                }
                tried.push(candidate.display().to_string());
            }
        }
        Err(PettingZooError::Config {
            field: "python",
            reason: format!(
                "no Python found (tried IIE_PYTHON and {}); run ./scripts/setup.sh or set `python`",
                tried.join(", ")
            ),
        })
    }

    /// The worker script: `worker`, else `IIE_PETTINGZOO_WORKER`, else the crate's own.
    pub fn resolve_worker(&self) -> Result<PathBuf, PettingZooError> {
        if let Some(p) = &self.worker {
            return existing("worker", p);
        }
        if let Some(p) = std::env::var_os("IIE_PETTINGZOO_WORKER") {
            return existing("worker", Path::new(&p));
        }
        existing(
            "worker",
            Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/python/iie_worker.py")),
        )
        .map_err(|_| PettingZooError::Config {
            field: "worker",
            reason: format!(
                "the shipped worker {}/python/iie_worker.py is missing; set `worker` or IIE_PETTINGZOO_WORKER",
                env!("CARGO_MANIFEST_DIR")
            ),
        })
    }

    /// `sys_path` made absolute against the working directory.
    pub fn resolve_sys_path(&self) -> Vec<String> {
        let cwd = std::env::current_dir().unwrap_or_default();
        self.sys_path
            .iter()
            .map(|p| cwd.join(p).display().to_string())
            .collect()
    }
}

fn existing(field: &'static str, p: &Path) -> Result<PathBuf, PettingZooError> {
    if p.exists() {
        Ok(p.to_path_buf())
    } else {
        Err(PettingZooError::Config {
            field,
            reason: format!("{} does not exist", p.display()),
        })
    }
}

/// The longest wait for one worker reply (a day): far past any env step, and small enough for
/// `Instant + timeout` never to overflow.
const MAX_TIMEOUT_S: f64 = 86_400.0;
const MAX_SPIN_US: u32 = 1_000_000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_tables_become_kwargs_and_unknown_keys_are_rejected() {
        let c: PettingZooConfig =
            toml::from_str("env = \"mpe2.simple_spread_v3\"\nkwargs = { N = 4, local_ratio = 0.25 }\ntimeout_s = 5")
                .unwrap();
        assert_eq!(c.kwargs["N"], serde_json::json!(4));
        assert_eq!(c.kwargs["local_ratio"], serde_json::json!(0.25));
        assert_eq!(c.timeout_s, 5.0);
        let err = toml::from_str::<PettingZooConfig>("env = \"x\"\nkwarg = {}").unwrap_err();
        assert!(err.to_string().contains("unknown field `kwarg`"), "{err}");
    }

    #[test]
    fn bad_values_name_the_field() {
        let check = |c: PettingZooConfig, field: &str| {
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(&format!("`{field}`")), "{err}");
        };
        check(PettingZooConfig::new("os; rm -rf /"), "env");
        check(PettingZooConfig::new("mpe2.x:a.b"), "env");
        check(
            PettingZooConfig {
                timeout_s: 0.0,
                ..PettingZooConfig::new("m")
            },
            "timeout_s",
        );
        check(
            PettingZooConfig {
                timeout_s: 1e19,
                ..PettingZooConfig::new("m")
            },
            "timeout_s",
        );
        check(
            PettingZooConfig {
                spin_us: 100,
                ..PettingZooConfig::new("m")
            },
            "spin_us",
        );
        check(
            PettingZooConfig {
                spin_us: 2_000_000,
                colocate: false,
                ..PettingZooConfig::new("m")
            },
            "spin_us",
        );
        assert!(PettingZooConfig {
            spin_us: 2000,
            colocate: false,
            ..PettingZooConfig::new("m")
        }
        .validate()
        .is_ok());
        check(
            PettingZooConfig {
                episode_limit: Some(0),
                ..PettingZooConfig::new("m")
            },
            "episode_limit",
        );
        let missing = PettingZooConfig {
            python: Some("/nonexistent/python".into()),
            ..PettingZooConfig::new("m")
        };
        let err = missing.resolve_python().unwrap_err().to_string();
        assert!(
            err.contains("`python`") && err.contains("/nonexistent/python"),
            "{err}"
        );
        assert!(PettingZooConfig::new("mpe2.simple_spread_v3:parallel_env")
            .validate()
            .is_ok());
    }
}

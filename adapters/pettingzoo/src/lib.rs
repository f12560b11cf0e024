//! `iie-pettingzoo`: any PettingZoo parallel env as a [`ResettableMultiAgentEnv`], driven
//! through a Python worker subprocess over a length-prefixed binary protocol on stdin/stdout.
//!
//! - Spaces: Discrete actions; Box, Discrete (one-hot) or Dict{observation, action_mask}
//!   observations. Agents are ordered as `possible_agents`; agents that leave are padded (zero
//!   observation, only the no-op 0 available) and get no action sent.
//! - `reset_to`: through a worker-side hook. MPE2 scenarios with a verified state setter
//!   (positions, velocities, communication, goals) support it; on other envs
//!   [`reset_support`](iie_framework::env::ResettableMultiAgentEnv::reset_support) is `None`.
//! - Faults (the worker exits, crashes, hangs, writes garbage, or raises) are typed
//!   [`PettingZooError`]s; the child is killed and reaped, and the Python traceback forwarded.
//!
//! [`ResettableMultiAgentEnv`]: iie_framework::env::ResettableMultiAgentEnv

#[cfg(feature = "bench")]
pub mod bench;
mod colocate;
pub mod config;
pub mod env;
pub mod error;
mod kind;
pub mod protocol;
mod worker;

#[cfg(feature = "bench")]
pub use bench::bench_rows;
pub use config::PettingZooConfig;
pub use env::{ApiTestReport, ApiTestRun, PettingZooEnv, PlainLoop};
pub use error::PettingZooError;

pub mod prelude {
    #[cfg(feature = "bench")]
    pub use crate::bench::bench_rows;
    pub use crate::config::PettingZooConfig;
    pub use crate::env::{ApiTestReport, PettingZooEnv, PlainLoop};
    pub use crate::error::PettingZooError;
}

//! MAPPO and IPPO (Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative
//! Multi-Agent Games"; facts and numbers from marlbenchmark/on-policy's `r_mappo`).
//!
//! The actor is the shared [`RnnAgent`](crate::agent::RnnAgent) (the same inputs as QMIX's
//! agents: observation, last action, agent id), its outputs read as logits; it acts by
//! sampling from the softmax over available actions ([`sample`]) and is tested greedily. The
//! critic ([`critic`]) is recurrent too: on the global state (MAPPO) or the agent's own
//! observation (IPPO). On-policy: each round's `run.parallel_envs` whole episodes (played in
//! lockstep) are one rollout; the learner takes `epochs` passes of `mini_batches` over it and
//! the rollout is discarded. Recurrent training runs the GRUs over whole episodes from a zero
//! state, exactly as acting did, so no hidden states are stored and none go stale: the
//! reference's 10-step chunks (`data_chunk_length`) exist for its 400-step rollouts that cut
//! across episodes; ours never do.

pub mod config;
pub mod critic;
pub mod gae;
pub mod learner;
pub mod loss;
pub mod sample;
pub mod value_norm;

pub use config::{PpoSettings, ValueLoss};

/// The PPO diagnostics each row adds for `mappo` / `ippo` (means over the logging interval's
/// updates).
pub const PPO_COLUMNS: [&str; 5] = [
    "ppo_policy_loss",
    "ppo_value_loss",
    "ppo_entropy",
    "ppo_approx_kl",
    "ppo_clip_fraction",
];
pub use learner::{Ppo, PpoStats};
pub use value_norm::ValueNorm;

#[cfg(test)]
mod tests;

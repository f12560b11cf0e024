//! Refusing network and batch sizes that cannot fit in memory, before libtorch aborts on them.

use iie_framework::episode::EpisodeShape;

use crate::config::LearnerConfig;
use crate::error::{ModelError, Result};

/// Refuses sizes whose networks and batches would not fit in this machine's memory, before
/// libtorch tries (and aborts on) the allocation.
pub fn check_fits(config: &LearnerConfig, shape: &EpisodeShape) -> Result<()> {
    let need = config.memory_estimate(shape);
    let have = machine_memory().unwrap_or(u64::MAX);
    if need > have {
        let m = &config.model;
        let central = match config.algorithm.kind {
            k if k.is_weighted() => format!(
                ", model.central_rnn_hidden {}, model.central_mixing_embed {}",
                m.central_rnn_hidden, m.central_mixing_embed
            ),
            crate::config::AlgorithmKind::Qplex => format!(
                ", model.qplex_num_kernel {}, model.qplex_adv_hypernet_embed {}",
                m.qplex_num_kernel, m.qplex_adv_hypernet_embed
            ),
            _ => String::new(),
        };
        return Err(ModelError::Config {
            field: "model.rnn_hidden".into(),
            reason: format!(
                "model.rnn_hidden {}, model.mixing_embed {}, model.hypernet_embed {}{central} \
                 and replay.batch_size {} need about {:.1} GiB for this env, more than this \
                 machine's {:.1} GiB",
                m.rnn_hidden,
                m.mixing_embed,
                m.hypernet_embed,
                config.batch_size,
                need as f64 / GIB,
                have as f64 / GIB
            ),
        });
    }
    Ok(())
}

const GIB: f64 = (1u64 << 30) as f64;

/// Physical memory in bytes (Linux `/proc/meminfo`); `None` where unknown.
fn machine_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

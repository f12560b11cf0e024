//! SIGTERM / SIGINT for training: the first one asks the run to checkpoint and stop at the end
//! of the current episode (what Slurm sends before preemption or the time limit; pair it with
//! `#SBATCH --signal=B:TERM@120`); a second one exits at once, as an impatient Ctrl-C expects.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use signal_hook::consts::{SIGINT, SIGTERM};

use crate::error::{IieError, Result};

/// The exit code of a run stopped by a signal after its checkpoint (EX_TEMPFAIL: "try again",
/// i.e. `iie resume`).
pub const INTERRUPTED_EXIT: u8 = 75;

/// Installs the handlers; the flag rises on the first signal.
pub fn install() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [SIGTERM, SIGINT] {
        // Order matters: the conditional shutdown sees the flag before this signal sets it.
        signal_hook::flag::register_conditional_shutdown(signal, 130, Arc::clone(&flag))
            .and_then(|_| signal_hook::flag::register(signal, Arc::clone(&flag)))
            .map_err(|e| IieError::Run(format!("cannot install the signal handlers: {e}")))?;
    }
    Ok(flag)
}

//! libtorch's weight-init RNG is process-global: two networks built at once on two threads
//! (parallel tests, or a user's own threads) would interleave draws and break determinism.

use std::sync::Mutex;

static TORCH_RNG: Mutex<()> = Mutex::new(());

/// Seeds libtorch's global RNG and runs `build` while no other thread can draw from it.
pub fn with_torch_seed<T>(seed: i64, build: impl FnOnce() -> T) -> T {
    let _guard = TORCH_RNG
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    tch::manual_seed(seed);
    build()
}

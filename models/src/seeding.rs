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

/// A 64-bit mix (splitmix64's finalizer) so per-episode and per-part seeds are spread out.
pub fn mix_seed(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

//! The `iie` command line; everything is in [`iie::cli`].

/// Why: rapier allocates and frees its contact pairs, islands and solver buffers on each
/// step in which discs may touch, and the particle adapter rebuilds the world for those steps
/// to keep `reset_to` exact. With glibc's allocator, `iie bench particles` spent ~15% of its
/// time in malloc and free, and its two-thread batched rows waited on the allocator's lock
/// (`perf`: `__lll_lock_wait_private`). mimalloc has thread-local heaps. See
/// `results/env_bench_2026-12-24.md` for the measured effect.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    iie::cli::main()
}

//! A step allocates nothing: a counting allocator watches 2,000 random steps per map.

#![allow(unsafe_code)] // a counting GlobalAlloc needs `unsafe impl`; it only forwards to System
#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use iie_combat::CombatConfig;
use iie_framework::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only this test's thread is watched: the harness allocates on its own threads.
    static WATCHED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steps_do_not_allocate() {
    for map in [
        "3m",
        "MMM2",
        "corridor",
        "2c_vs_64zg",
        "bane_vs_bane",
        "zerg_10v11",
    ] {
        let mut env = CombatConfig::new(map).build_env().unwrap();
        let n = env.spec().n_agents;
        let mut actions = vec![0usize; n];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        env.reset(0).unwrap();
        let mut counted = 0;
        let mut seed = 0;
        for _ in 0..2_000 {
            for (a, slot) in actions.iter_mut().enumerate() {
                *slot = sample_available(env.agent_avail(a), &mut rng);
            }
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            WATCHED.with(|w| w.set(true));
            let result = env.step(&actions);
            WATCHED.with(|w| w.set(false));
            let done = result.unwrap().done();
            counted += ALLOCATIONS.load(Ordering::Relaxed) - before;
            if done {
                seed += 1;
                env.reset(seed).unwrap();
            }
        }
        assert_eq!(counted, 0, "{map}: {counted} allocations in 2,000 steps");
    }
}

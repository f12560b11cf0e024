//! Per-lane work (stepping N envs, writing their rows) on the calling thread and a few helpers:
//! what `iie_envs.VecEnv` steps its envs with, and what `iie bench combat` / `particles` time
//! as `batched_*` rows.
//!
//! Why not `par_iter` inside `ThreadPool::install`: there the caller sleeps while the pool
//! works, so every call pays a wake-up of the pool and then one of the caller. Here the caller
//! works too, claiming chunks of lanes with the helpers (each thread its own region first, see
//! [`LanePool::for_each`]), so a helper that wakes late (or is descheduled on a busy machine)
//! only leaves more chunks to the others.
//! Each lane is touched by exactly one thread per call and carries its own RNG, so results do
//! not depend on the thread count or on which thread ran a lane.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};

use crate::error::{Error, Result};

/// Lanes per claim: a few tens of microseconds of env stepping, so claiming is noise, and
/// small enough that the threads finish together.
pub const CLAIM: usize = 8;

/// The calling thread plus `threads - 1` helpers.
#[derive(Debug)]
pub struct LanePool {
    helpers: Option<rayon::ThreadPool>,
    threads: usize,
}

impl LanePool {
    /// `threads` in all, the caller included; 0 means one per core.
    pub fn new(threads: usize) -> Result<Self> {
        let threads = match threads {
            0 => std::thread::available_parallelism().map_or(1, usize::from),
            n => n,
        };
        let helpers = match threads - 1 {
            0 => None,
            n => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .thread_name(|i| format!("iie-lane-{i}"))
                    .build()
                    .map_err(|source| Error::Threads { helpers: n, source })?,
            ),
        };
        Ok(Self { helpers, threads })
    }

    /// Threads that run lanes, the caller included.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Runs `f` once on every item, each item on one thread; returns when all are done. A
    /// panic in `f` reaches the caller.
    ///
    /// Each thread owns a contiguous region of the items and claims its chunks first, then
    /// helps the others. Why: with one shared counter the chunks went to whichever thread
    /// claimed first, so every call moved most lanes' env state to the other core's cache.
    /// Measured on 3m (256 lanes, 2 threads, `iie bench combat`): 1.55x one thread with the
    /// shared counter, 1.9x with home regions, 2.0x for two processes of one thread each.
    pub fn for_each<T: Send>(&self, items: &mut [T], f: impl Fn(&mut T) + Sync + Send) {
        let Some(pool) = self.helpers.as_ref().filter(|_| items.len() > CLAIM) else {
            items.iter_mut().for_each(f);
            return;
        };
        let chunks: Vec<Mutex<&mut [T]>> = items.chunks_mut(CLAIM).map(Mutex::new).collect();
        let regions = home_regions(chunks.len(), self.threads);
        let cursors: Vec<Cursor> = regions
            .iter()
            .map(|r| Cursor(AtomicUsize::new(r.start)))
            .collect();
        let work = |home: usize| {
            for r in (0..regions.len()).map(|k| (home + k) % regions.len()) {
                loop {
                    let i = cursors[r].0.fetch_add(1, Ordering::Relaxed);
                    if i >= regions[r].end {
                        break;
                    }
                    // Each chunk is claimed once, so the lock is never contended; after a
                    // panic elsewhere the scope re-raises it, whatever the poison flag says.
                    let mut guard = chunks[i].lock().unwrap_or_else(PoisonError::into_inner);
                    guard.iter_mut().for_each(&f);
                }
            }
        };
        pool.in_place_scope(|scope| {
            for _ in 0..pool.current_num_threads() {
                // A helper's index is stable, so it comes back to the same region each call.
                scope.spawn(|_| work(rayon::current_thread_index().map_or(1, |i| i + 1)));
            }
            work(0);
        });
    }
}

/// A claim counter on its own cache line, so the threads' counters do not share one.
#[repr(align(128))]
struct Cursor(AtomicUsize);

/// `chunks` split into `threads` contiguous regions of near-equal size, the caller's first.
fn home_regions(chunks: usize, threads: usize) -> Vec<std::ops::Range<usize>> {
    (0..threads)
        .map(|t| t * chunks / threads..(t + 1) * chunks / threads)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_runs_once_whatever_the_thread_count() {
        for threads in [1, 2, 3] {
            let pool = LanePool::new(threads).expect("a pool");
            assert_eq!(pool.threads(), threads);
            for n in [0, 1, CLAIM, CLAIM + 1, 100] {
                let mut items: Vec<(usize, u32)> = (0..n).map(|i| (i, 0)).collect();
                pool.for_each(&mut items, |(i, hits)| {
                    *hits += 1;
                    *i *= 3;
                });
                assert!(
                    items.iter().all(|&(_, h)| h == 1),
                    "{threads} threads, {n} items"
                );
                let expect: Vec<usize> = (0..n).map(|i| i * 3).collect();
                let got: Vec<usize> = items.iter().map(|&(i, _)| i).collect();
                assert_eq!(got, expect);
            }
        }
    }

    #[test]
    fn home_regions_cover_every_chunk_once() {
        for (chunks, threads) in [(32, 2), (33, 2), (5, 3), (1, 2), (0, 4)] {
            let regions = home_regions(chunks, threads);
            assert_eq!(regions.len(), threads);
            let flat: Vec<usize> = regions.into_iter().flatten().collect();
            assert_eq!(
                flat,
                (0..chunks).collect::<Vec<_>>(),
                "{chunks} chunks, {threads}"
            );
        }
    }

    #[test]
    fn zero_threads_means_one_per_core_and_a_panic_reaches_the_caller() {
        let pool = LanePool::new(0).expect("a pool");
        assert!(pool.threads() >= 1);
        let two = LanePool::new(2).expect("a pool");
        let mut items = vec![0u32; 64];
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            two.for_each(&mut items, |x| {
                if *x == 0 {
                    panic!("lane failed");
                }
            })
        }));
        assert!(caught.is_err());
        // The pool still works after a panic.
        two.for_each(&mut items, |x| *x += 1);
        assert!(items.iter().all(|&x| x >= 1));
    }
}

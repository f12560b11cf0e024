//! Keeping the worker and the thread waiting on it on one CPU for each request.
//!
//! Why: a step hands control to the worker and back, and the two never compute at once, so
//! one CPU serves both. Left to itself the scheduler wakes each side on the other, idle CPU,
//! and on virtual machines a cross-CPU wake-up costs tens of microseconds per hand-off
//! (`iie bench pettingzoo`: ~130 us of bridge overhead per step unpinned on an idle 2-vCPU
//! VM, ~25 us co-located). Pinning both for good would stack parallel trainings on the CPUs
//! they started on, so only the worker is pinned, to whichever CPU the caller is on now, and
//! the caller is held there just while it waits.

use rustix::process::Pid;
use rustix::thread::{sched_getaffinity, sched_getcpu, sched_setaffinity, CpuSet};

#[derive(Debug)]
pub(crate) struct Colocation {
    worker: Pid,
    /// The caller's own affinity, restored after each request.
    caller_mask: CpuSet,
    /// Where the worker is pinned now.
    worker_cpu: Option<usize>,
}

impl Colocation {
    /// `None` where the kernel does not let us read or set affinities (then requests simply
    /// run unpinned).
    pub fn new(worker_pid: u32) -> Option<Self> {
        let worker = Pid::from_raw(i32::try_from(worker_pid).ok()?)?;
        let caller_mask = sched_getaffinity(None).ok()?;
        let mut this = Self {
            worker,
            caller_mask,
            worker_cpu: None,
        };
        this.pin_worker(sched_getcpu()).then_some(this)
    }

    pub fn worker_cpu(&self) -> Option<usize> {
        self.worker_cpu
    }

    fn pin_worker(&mut self, cpu: usize) -> bool {
        let ok = sched_setaffinity(Some(self.worker), &only(cpu)).is_ok();
        self.worker_cpu = ok.then_some(cpu);
        ok
    }

    /// Before a request: the worker follows the caller to its current CPU (a syscall only when
    /// the caller moved), and the caller stays there until [`Self::release`].
    pub fn hold(&mut self) {
        let cpu = sched_getcpu();
        if self.worker_cpu == Some(cpu) || self.pin_worker(cpu) {
            let _ = sched_setaffinity(None, &only(cpu));
        }
    }

    /// After a request: the caller may run anywhere it could before.
    pub fn release(&self) {
        let _ = sched_setaffinity(None, &self.caller_mask);
    }
}

/// How many CPUs this thread may run on; `None` where the kernel does not say.
pub(crate) fn usable_cpus() -> Option<usize> {
    sched_getaffinity(None).ok().map(|set| set.count() as usize)
}

fn only(cpu: usize) -> CpuSet {
    let mut set = CpuSet::new();
    set.set(cpu);
    set
}

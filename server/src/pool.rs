//! The persistent worker pools that step a large batch's sessions on all cores.
//!
//! One pool per scheduling class ([`crate::sched`]): a batch taken from the heavy queue
//! runs on the heavy pool, whose threads are `SCHED_IDLE` (and in the heavy workers'
//! idle cgroup, where one is set: a pool is started by the first thread that needs it and
//! its threads inherit that thread's cgroup); a batch of the request path runs on the
//! light pool, whose threads ask for the short slice. Each pool is started once, when a
//! batch first needs it, and lives as long as the server's [`crate::Sessions`]: no thread
//! is started or joined per batch or per slice (before, every slice of 64 ops started
//! and joined its own threads).
//!
//! The pools are rayon's: work stealing over the slice's ops keeps both cores busy
//! however unequal the ops are (a reset costs as much as some sixty steps; a cut costs
//! three times a step in free space), and the results come back in the ops' order.

use excavator_protocol::BatchResult;
use rayon::prelude::*;
use std::sync::OnceLock;

/// A pool of `n` threads of one class.
pub(crate) struct BatchPool(rayon::ThreadPool);

impl BatchPool {
    /// Runs `run` on each of `work`'s items on the pool's threads (the calling thread
    /// waits); the results in `work`'s order.
    pub(crate) fn run<W: Sync>(
        &self,
        work: &[W],
        run: &(impl Fn(&W) -> BatchResult + Sync),
    ) -> Vec<BatchResult> {
        self.0.install(|| work.par_iter().map(run).collect())
    }
}

/// The two pools, each started when a batch first needs it.
#[derive(Default)]
pub(crate) struct Pools {
    light: OnceLock<Option<BatchPool>>,
    heavy: OnceLock<Option<BatchPool>>,
}

impl Pools {
    /// The pool of the calling thread's class ([`crate::sched::is_heavy`]), started on
    /// first use; `None` on a single core (or where no thread can be started), where a
    /// batch runs on the calling thread.
    pub(crate) fn for_this_thread(&self) -> Option<&BatchPool> {
        let heavy = crate::sched::is_heavy();
        let cell = if heavy { &self.heavy } else { &self.light };
        cell.get_or_init(|| start(heavy)).as_ref()
    }
}

/// A pool of as many threads as there are cores, of the heavy class or the light one.
fn start(heavy: bool) -> Option<BatchPool> {
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    if n < 2 {
        return None;
    }
    let class = if heavy { "heavy" } else { "light" };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(move |i| format!("excavator-{class}-lane-{i}"))
        .start_handler(move |_| {
            if heavy {
                crate::sched::heavy_worker();
            } else {
                crate::sched::latency_thread();
            }
        })
        .build();
    match pool {
        Ok(p) => Some(BatchPool(p)),
        Err(e) => {
            tracing::warn!(error = %e, class, "no batch pool: large batches run on one core");
            None
        }
    }
}

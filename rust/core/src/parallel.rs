//! The process's compute threads: one rayon pool owned by this process, for the few core
//! computations large enough to spread over cores (long polylines in
//! [`crate::gli::gli_polylines`]) and for the model crate's backends
//! (`topoformer_model::backend::on_compute_thread`), so that a process never runs two pools
//! that contend for the same cores.
//!
//! Why not rayon's global pool: a process forked after that pool started (a Python
//! `multiprocessing` worker under the default `fork` start method, after its parent called
//! `topoformer.gli` on long polylines) inherits a pool whose threads did not survive the
//! fork, and every job handed to it would wait for ever. The pool here is rebuilt in a
//! process whose id differs from the one that built it.

use std::sync::atomic::{AtomicPtr, AtomicU32, Ordering};

use rayon::prelude::*;

/// `f(0), f(1), …, f(n − 1)` in index order, computed on several threads when there are.
///
/// Which thread computes which index never changes the result vector (each `f(k)` is
/// computed once and stored at `k`), so callers that reduce it in index order get the same
/// value whatever the number of threads. Called from a rayon worker (inside a pool's
/// `install`, e.g. the model's), the work stays on that pool instead of waking a second
/// one: nested calls share the cores rather than oversubscribe them. When no thread can be
/// started, everything runs on the calling thread.
pub(crate) fn map_indexed<T, F>(n: usize, f: F) -> Vec<T>
where
    T: Send,
    F: Fn(usize) -> T + Sync + Send,
{
    let work = || (0..n).into_par_iter().map(&f).collect::<Vec<T>>();
    if rayon::current_thread_index().is_some() {
        return work();
    }
    match process_pool() {
        Some(pool) => pool.install(work),
        None => (0..n).map(&f).collect(),
    }
}

/// The compute pool of this process, started at its first use (threads as rayon's default:
/// `RAYON_NUM_THREADS`, else one per core); `None` when its threads cannot be started.
/// Lock-free: a fork while another thread held a lock would leave the child waiting on it.
pub fn process_pool() -> Option<&'static rayon::ThreadPool> {
    static OWNER: AtomicU32 = AtomicU32::new(0);
    static POOL: AtomicPtr<rayon::ThreadPool> = AtomicPtr::new(std::ptr::null_mut());
    let pid = std::process::id();
    // OWNER before POOL: having seen this process's id (stored after its pool), the load
    // below sees that pool or a later one of this process, never one inherited from the
    // parent of a fork.
    if OWNER.load(Ordering::Acquire) == pid {
        let pool = POOL.load(Ordering::Acquire);
        if !pool.is_null() {
            // SAFETY: a pool stored in POOL is leaked (never freed), so it lives for ever.
            return Some(unsafe { &*pool });
        }
    }
    let built = rayon::ThreadPoolBuilder::new()
        .thread_name(|k| format!("topoformer-compute-{k}"))
        .build()
        .ok()?;
    let leaked: &'static rayon::ThreadPool = Box::leak(Box::new(built));
    // Two threads of one process starting it at once each build one; the later store wins
    // and the other pool's threads sleep, which costs memory only. POOL is stored before
    // OWNER, so a thread that sees this process's id also sees a pool built in it.
    POOL.store(leaked as *const _ as *mut _, Ordering::Release);
    OWNER.store(pid, Ordering::Release);
    Some(leaked)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_are_in_index_order_on_any_pool() {
        let expected: Vec<usize> = (0..1000).map(|k| k * k).collect();
        assert_eq!(map_indexed(1000, |k| k * k), expected);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            // Inside another pool: runs there (the nested path).
            let got = pool.install(|| map_indexed(1000, |k| k * k));
            assert_eq!(got, expected, "{threads} threads");
        }
        assert!(map_indexed(0, |k| k).is_empty());
    }
}

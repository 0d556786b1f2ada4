//! The threads of a map's parallel work: the caller and `threads − 1` helpers of the
//! map's own (at most one thread per core).
//!
//! Not rayon's global pool: it has a thread per core besides the caller, so on a
//! 2-core controller a call on two threads (the caller and one pool thread) had a
//! third, idle pool thread spinning beside them. Measured with `cutmap-bench` on this
//! project's 2-core VM: map + classify on two threads 1.25–1.28× one thread through the
//! global pool, 1.57–1.64× with a pool of one helper made per call, more with it kept.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

/// How long the caller spins for the helpers after its own part, before it sleeps.
const JOIN_SPIN: std::time::Duration = std::time::Duration::from_micros(200);

/// The caller plus helper threads, made on first use and kept (a clone of a map shares
/// them).
#[derive(Clone, Debug, Default)]
pub(crate) struct Team {
    pool: Option<Arc<rayon::ThreadPool>>,
    /// The helper count last asked for (made or not: a failed build is not retried
    /// for the same count).
    helpers: usize,
}

impl Team {
    /// Workers for `threads` threads, at most one per core: that many − 1 helpers are
    /// made (or remade) if needed. If the system gives no threads, the caller works
    /// alone (1).
    pub(crate) fn workers(&mut self, threads: usize) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let helpers = threads.clamp(1, cores) - 1;
        if helpers == 0 {
            return 1;
        }
        if helpers != self.helpers {
            self.helpers = helpers;
            self.pool = rayon::ThreadPoolBuilder::new()
                .num_threads(helpers)
                .thread_name(|n| format!("cutmap-map-{n}"))
                .build()
                .ok()
                .map(Arc::new);
        }
        self.pool
            .as_ref()
            .map_or(1, |p| p.current_num_threads() + 1)
    }

    /// Runs `f(w)` for every worker `w` in `0..n` (`n` from [`Team::workers`]): `w = 0`
    /// on the caller, which starts at once, the others on the helpers as they wake.
    /// Returns the results in worker order.
    pub(crate) fn run<R: Send>(&self, n: usize, f: impl Fn(usize) -> R + Sync) -> Vec<R> {
        let Some(pool) = self.pool.as_ref().filter(|_| n > 1) else {
            return (0..n.max(1)).map(&f).collect();
        };
        let out: Mutex<Vec<Option<R>>> = Mutex::new((0..n).map(|_| None).collect());
        let done = AtomicUsize::new(0);
        let first = pool.in_place_scope(|s| {
            for w in 1..n {
                let (f, out, done) = (&f, &out, &done);
                s.spawn(move |_| {
                    let r = f(w);
                    out.lock().unwrap_or_else(PoisonError::into_inner)[w] = Some(r);
                    done.fetch_add(1, Ordering::Release);
                });
            }
            let r = f(0);
            // The helpers finish within microseconds of the caller: spin for them
            // rather than sleep in the scope's wait, which the helper's end then has to
            // wake (10–90 µs on the project's VM).
            let t = std::time::Instant::now();
            while done.load(Ordering::Acquire) < n - 1 && t.elapsed() < JOIN_SPIN {
                std::hint::spin_loop();
            }
            r
        });
        let mut out = out.into_inner().unwrap_or_else(PoisonError::into_inner);
        out[0] = Some(first);
        out.into_iter().flatten().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_every_worker_once_in_order() {
        let mut team = Team::default();
        assert_eq!(team.workers(1), 1);
        assert_eq!(team.run(1, |w| w * 10), vec![0]);
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let n = team.workers(3);
        assert_eq!(n, 3.min(cores));
        let calls = AtomicUsize::new(0);
        let out = team.run(3, |w| {
            calls.fetch_add(1, Ordering::Relaxed);
            w * 10
        });
        assert_eq!(out, vec![0, 10, 20]);
        assert_eq!(calls.load(Ordering::Relaxed), 3);
        // More workers than threads: the helpers take the rest in turn.
        assert_eq!(team.run(5, |w| w), vec![0, 1, 2, 3, 4]);
        // Another count: the pool is remade (if the machine has the cores).
        assert_eq!(team.workers(2), 2.min(cores));
        assert_eq!(team.run(2, |w| w + 1), vec![1, 2]);
        assert_eq!(team.workers(1), 1);
    }
}

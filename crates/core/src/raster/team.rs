//! The threads of a map's parallel work: the caller and `threads − 1` helpers of the
//! map's own.
//!
//! Not rayon's global pool: it has a thread per core besides the caller, so on a
//! 2-core controller a call on two threads (the caller and one pool thread) had a
//! third, idle pool thread spinning beside them. Measured with `cutmap-bench` on this
//! project's 2-core VM: map + classify on two threads 1.25–1.28× one thread through the
//! global pool, 1.57–1.64× with a pool of one helper made per call, more with it kept.

use std::sync::{Arc, Mutex, PoisonError};

/// The caller plus `helpers` threads, made on first use and kept.
#[derive(Clone, Debug, Default)]
pub(crate) struct Team {
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl Team {
    /// Workers for `threads` threads: `threads − 1` helpers are made (or remade) if
    /// needed. If the system gives no threads, the caller works alone (1).
    pub(crate) fn workers(&mut self, threads: usize) -> usize {
        let helpers = threads.max(1) - 1;
        if helpers == 0 {
            return 1;
        }
        if self.pool.as_ref().map(|p| p.current_num_threads()) != Some(helpers) {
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
        let first = pool.in_place_scope(|s| {
            for w in 1..n {
                let (f, out) = (&f, &out);
                s.spawn(move |_| {
                    let r = f(w);
                    out.lock().unwrap_or_else(PoisonError::into_inner)[w] = Some(r);
                });
            }
            f(0)
        });
        let mut out = out.into_inner().unwrap_or_else(PoisonError::into_inner);
        out[0] = Some(first);
        out.into_iter().flatten().collect()
    }
}

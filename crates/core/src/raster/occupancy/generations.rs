//! Which chunks changed, and when: a generation per chunk, raised by every call that can
//! change a chunk's scores or points, so that a reader keeping figures per chunk (the
//! map's class counts, `engine::counts`) recomputes only the chunks that changed since.
//!
//! The calls that change one cell or a scan's located points raise just the chunks they
//! touch; the whole-file batch paths (`add_points`, `add_points_par`, `commit_staged`)
//! raise every chunk — correct, and they are not what the live loop runs.

/// A generation per chunk; 0 is "never changed" (a fresh layer: every chunk empty).
#[derive(Clone, Debug, Default)]
pub(super) struct Generations {
    clock: u64,
    of: Vec<u64>,
}

impl Generations {
    /// `chunks` chunks, none changed.
    pub(super) fn new(chunks: usize) -> Generations {
        Generations {
            clock: 0,
            of: vec![0; chunks],
        }
    }

    /// The generation of a call about to change chunks (one per call).
    #[inline]
    pub(super) fn next(&mut self) -> u64 {
        self.clock += 1;
        self.clock
    }

    /// Chunk `ci` changed in generation `g` (out of range: no chunk, nothing to say).
    #[inline(always)]
    pub(super) fn touch(&mut self, ci: usize, g: u64) {
        if let Some(x) = self.of.get_mut(ci) {
            *x = g;
        }
    }

    /// Chunks `lo..hi` changed now.
    pub(super) fn touch_range(&mut self, lo: usize, hi: usize) {
        let g = self.next();
        let hi = hi.min(self.of.len());
        for x in &mut self.of[lo.min(hi)..hi] {
            *x = g;
        }
    }

    /// Every chunk changed now.
    pub(super) fn touch_all(&mut self) {
        self.touch_range(0, self.of.len());
    }

    /// The generation of chunk `ci`'s last change (0: never; out of range: 0).
    pub(super) fn of(&self, ci: usize) -> u64 {
        self.of.get(ci).copied().unwrap_or(0)
    }
}

//! The map's class counts, kept per chunk of the occupancy layer so that a map of any
//! length costs per scan what the scan changed: a chunk is counted again only when its
//! generation (`raster::occupancy`'s `chunk_generation`, raised by every change of its
//! scores or points), the face's place within it, or the counting rule has changed.
//! (The live loop counts the whole map after every scan: 10 ms over a 125 m tunnel at
//! 5 cm when every chunk is counted, the bench's `class_counts_ms`.)

use std::sync::{Mutex, PoisonError};

use crate::classes::{ClassCounts, ClassRule};

/// What a chunk's counts depend on besides its cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct CountKey {
    /// The chunk's generation.
    pub generation: u64,
    /// The face limit clamped to the chunk's slices (every limit at or before the chunk's
    /// first slice counts it as beyond the face, every one at or after its end as before).
    pub face: u32,
    /// The score a cell needs to count.
    pub min_score: u8,
    /// The class rule.
    pub rule: ClassRule,
}

/// Counts per chunk, with what they were counted under.
#[derive(Debug, Default)]
pub(super) struct CountCache(Mutex<Vec<Option<(CountKey, ClassCounts)>>>);

impl Clone for CountCache {
    fn clone(&self) -> Self {
        CountCache(Mutex::new(self.lock().clone()))
    }
}

impl CountCache {
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Option<(CountKey, ClassCounts)>>> {
        // A panic while counting leaves entries that are whole or absent: usable.
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The sum over `chunks` chunks, chunk `ci` taken from the cache when its key is
    /// `key(ci)`, else counted by `count(ci)` and kept.
    pub(super) fn total(
        &self,
        chunks: usize,
        key: impl Fn(usize) -> CountKey,
        count: impl Fn(usize) -> ClassCounts,
    ) -> ClassCounts {
        let mut cache = self.lock();
        cache.resize(chunks, None);
        let mut total = ClassCounts::default();
        for (ci, entry) in cache.iter_mut().enumerate() {
            let k = key(ci);
            let c = match entry {
                Some((old, c)) if *old == k => *c,
                _ => {
                    let c = count(ci);
                    *entry = Some((k, c));
                    c
                }
            };
            total.under += c.under;
            total.over += c.over;
            total.within += c.within;
            total.not_excavated += c.not_excavated;
        }
        total
    }
}

//! Mapping on several threads: each thread owns a stretch of chunks.

use super::chunk::bump;
use super::chunk::Chunk;
use super::kernel::{apply_codes, codes_of, map_batches, Geo, BATCH, NO_CELL};
use super::{HitCounts, Occupancy, RangeLimits, ToStation, Xyz};

impl Occupancy {
    /// [`Occupancy::add_points`] on `threads` threads (at most one per core): the
    /// caller and helper threads the layer keeps, without a lock per hit.
    ///
    /// Every thread owns one stretch of consecutive chunks and applies the hits in
    /// them; the stretches are cut where a sample of the points' cells (a few points of
    /// every run of 8,192) splits the hits evenly. The points are cut in runs, and
    /// every run goes to the thread that owns most of its sampled cells: on a file of
    /// scans along the roadway a thread's runs then fall almost all in its own chunks
    /// (1.5 % elsewhere on the shared 1 M-point file, against half when chunks were
    /// dealt out in turn). A thread maps its runs in order, then takes runs from the
    /// back of the longest list left. Hits in another thread's chunks go to that
    /// thread's inbox in bundles, which it empties between runs and at the end; a
    /// bundle handed over after its owner has finished the caller applies.
    ///
    /// Same scores and counts as one thread: saturating sums do not depend on the
    /// order.
    pub fn add_points_par<P: Xyz>(
        &mut self,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
        threads: usize,
    ) -> HitCounts {
        let workers = match threads > 1 && pts.len() >= PAR_MIN_POINTS {
            true => self.team.workers(threads),
            false => 1,
        };
        if workers <= 1 {
            return self.add_points(station, range, pts);
        }
        self.map_owned(station, range, pts, workers)
    }

    /// The work of [`Occupancy::add_points_par`] on `workers` (≥ 2) workers; the team
    /// runs those beyond its threads in turn.
    pub(super) fn map_owned<P: Xyz>(
        &mut self,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
        workers: usize,
    ) -> HitCounts {
        let team = self.team.clone();
        self.begin_bulk();
        self.gens.touch_all();
        use std::sync::atomic::{AtomicUsize, Ordering};
        use std::sync::{Mutex, PoisonError};
        let (g, zones) = (self.geo, &self.zones);
        let positions = g.positions;
        let plan = OwnerPlan::sample(
            &g,
            zones,
            station,
            range.as_ref(),
            pts,
            workers,
            self.chunks.len(),
        );
        // Owner w's chunks: first[w]..first[w + 1].
        let first = &plan.first;
        let mut sets: Vec<Mutex<&mut [Chunk]>> = Vec::with_capacity(workers);
        let mut rest: &mut [Chunk] = &mut self.chunks;
        for w in 0..workers {
            let (own, more) = std::mem::take(&mut rest).split_at_mut(first[w + 1] - first[w]);
            sets.push(Mutex::new(own));
            rest = more;
        }
        // Per chunk: its place among its owner's « 32 | the owner.
        let route: Vec<u64> = (0..workers)
            .flat_map(|w| (0..(first[w + 1] - first[w]) as u64).map(move |p| p << 32 | w as u64))
            .collect();
        // Codes for an owner's chunks from the other workers (chunk field: the place).
        // Bundles of them, handed over whole (no copy).
        let inboxes: Vec<Mutex<Vec<Vec<u64>>>> =
            (0..workers).map(|_| Mutex::new(Vec::new())).collect();
        // Per worker: its runs, and the next and end of those not taken yet.
        let queues = Mutex::new(
            plan.runs
                .into_iter()
                .map(|r| {
                    let n = r.len();
                    (r, 0, n)
                })
                .collect::<Vec<_>>(),
        );
        let next_run = |w: usize| {
            let mut q = lock(&queues);
            if let Some(own) = q.get_mut(w).filter(|r| r.1 < r.2) {
                own.1 += 1;
                return Some(own.0[own.1 - 1]);
            }
            let other = q.iter_mut().max_by_key(|r| r.2 - r.1)?;
            (other.1 < other.2).then(|| {
                other.2 -= 1;
                other.0[other.2]
            })
        };
        /// A lock, poisoned or not (a panicking worker leaves whole scores behind).
        fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
            m.lock().unwrap_or_else(PoisonError::into_inner)
        }
        // Workers that have handed over their last codes.
        let flushed = AtomicUsize::new(0);
        let work = |w: usize| {
            let mut k = HitCounts::default();
            let mut set = lock(&sets[w]);
            let mut outboxes: Vec<Vec<u64>> = (0..workers).map(|_| Vec::new()).collect();
            let mut mail: Vec<Vec<u64>> = Vec::new();
            // Emptied bundles, to fill again.
            let mut spare: Vec<Vec<u64>> = Vec::new();
            let hand_over = |o: usize, out: &mut Vec<u64>, spare: &mut Vec<Vec<u64>>| {
                if out.len() >= PAR_BUNDLE {
                    let fresh = spare.pop().unwrap_or_default();
                    lock(&inboxes[o]).push(std::mem::replace(out, fresh));
                }
            };
            let mut mine = [0u64; BATCH + 8];
            let mut theirs = [0u64; BATCH + 8];
            let (two, split) = (workers == 2, first[1] as u64);
            let wide = Avx512::new();
            while let Some(r) = next_run(w) {
                let run = &pts[r * PAR_RUN..((r + 1) * PAR_RUN).min(pts.len())];
                let mut new = 0;
                map_batches(
                    &g,
                    zones,
                    station,
                    range.as_ref(),
                    run,
                    &mut k,
                    |codes, _, _| {
                        if two {
                            // Two owners: split branch-free (vector compress with
                            // AVX-512), then hits of one owner in one pass.
                            let (nm, nt) =
                                split_two(codes, split, w == 1, wide, &mut mine, &mut theirs);
                            new += apply_codes(&mut set, &mine[..nm], positions);
                            let o = 1 - w;
                            outboxes[o].extend_from_slice(&theirs[..nt]);
                            hand_over(o, &mut outboxes[o], &mut spare);
                            return;
                        }
                        // By runs of one chunk (a dozen codes on the shared file): one
                        // route lookup per run, not per code.
                        let (mut n, m) = (0, codes.len());
                        while n < m {
                            let ci = codes[n] >> 32;
                            let start = n;
                            n += 1;
                            while n < m && codes[n] >> 32 == ci {
                                n += 1;
                            }
                            let Some(&r) = route.get(ci as usize) else {
                                continue; // NO_CELL
                            };
                            let (owner, place) = (r as u32 as usize, r >> 32);
                            let same = codes[start..n]
                                .iter()
                                .map(|c| place << 32 | (c & 0xffff_ffff));
                            if owner == w {
                                if let Some(ch) = set.get_mut(place as usize) {
                                    for c in same {
                                        let b = ch.block_mut_or_new(
                                            ((c >> 6) & 0x3ff_ffff) as u32,
                                            positions,
                                        );
                                        new += bump(b, (c & 63) as u32) as u64;
                                    }
                                }
                            } else if let Some(out) = outboxes.get_mut(owner) {
                                out.extend(same);
                                hand_over(owner, out, &mut spare);
                            }
                        }
                    },
                );
                k.new_cells += new;
                // The other workers' codes for this one's chunks, between runs.
                std::mem::swap(&mut *lock(&inboxes[w]), &mut mail);
                for mut bundle in mail.drain(..) {
                    k.new_cells += apply_codes(&mut set, &bundle, positions);
                    bundle.clear();
                    spare.push(bundle);
                }
            }
            for (o, out) in outboxes.iter_mut().enumerate() {
                if !out.is_empty() {
                    lock(&inboxes[o]).push(std::mem::take(out));
                }
            }
            flushed.fetch_add(1, Ordering::Release);
            // The others' last bundles: the runs are shared out to the end, so the
            // others finish within about a run of this one. Waiting for them a little
            // beats leaving them to the caller after the join; a helper that has not
            // started yet is not waited for.
            let waited = std::time::Instant::now();
            loop {
                let all = flushed.load(Ordering::Acquire) == workers;
                std::mem::swap(&mut *lock(&inboxes[w]), &mut mail);
                for bundle in mail.drain(..) {
                    k.new_cells += apply_codes(&mut set, &bundle, positions);
                }
                if all || waited.elapsed() > PAR_DRAIN_WAIT {
                    break;
                }
                std::hint::spin_loop();
            }
            k
        };
        let mut counts = HitCounts::default();
        for k in team.run(workers, work) {
            counts.add(&k);
        }
        // Codes handed over after their owner had finished.
        for (set, inbox) in sets.iter().zip(&inboxes) {
            let mut set = lock(set);
            for bundle in lock(inbox).iter() {
                counts.new_cells += apply_codes(&mut set, bundle, positions);
            }
        }
        counts.in_raster = counts.per_zone.iter().sum();
        self.end_bulk(counts.new_cells, 0);
        counts
    }
}

/// Fewer points than this map on one thread. Measured with `cutmap-bench` on this
/// project's 2-core VM (`--profile-map`, single scans from `gen_tunnel.py`, medians of
/// 9): on two threads a 100 k-point scan runs at 1.56–1.64× one thread, a 260 k-point
/// scan at 1.7–1.8×. Scan by scan on the shared file (45 k points a call, 0.26 ms)
/// two threads ran at 0.9–1.2×: the helper wakes 10–50 µs into the call, and the
/// stretches a scan's hits are split into move with the scanner, so the blocks change
/// cores' caches.
pub const PAR_MIN_POINTS: usize = 100_000;

/// Which thread of [`Occupancy::add_points_par`] owns which chunks, and maps which
/// runs of points.
pub(super) struct OwnerPlan {
    /// Owner w's chunks are `first[w]..first[w + 1]` (`workers + 1` entries).
    pub(super) first: Vec<usize>,
    /// Per owner, the runs of [`PAR_RUN`] points most of whose sampled cells it owns,
    /// in order.
    pub(super) runs: Vec<Vec<usize>>,
}

impl OwnerPlan {
    /// The plan from [`PAR_SAMPLE`] points spread over every run (0.2 % of the
    /// points).
    pub(super) fn sample<P: Xyz>(
        g: &Geo,
        zones: &[u8],
        station: &impl ToStation,
        range: Option<&RangeLimits>,
        pts: &[P],
        workers: usize,
        chunks: usize,
    ) -> OwnerPlan {
        let runs = pts.len().div_ceil(PAR_RUN);
        // Sampled chunk of every run (or none), run after run.
        let mut sampled = vec![u32::MAX; runs * PAR_SAMPLE];
        let mut hist = vec![0u32; chunks];
        let mut codes = [NO_CELL; BATCH];
        let mut table = [0u32; BATCH];
        let mut st = [[0f64; BATCH]; 3];
        let mut batch = [[0f64; 3]; PAR_SAMPLE];
        for (r, out) in sampled.chunks_mut(PAR_SAMPLE).enumerate() {
            let run = &pts[r * PAR_RUN..((r + 1) * PAR_RUN).min(pts.len())];
            let step = (run.len() / PAR_SAMPLE).max(1);
            let n = run.len().min(PAR_SAMPLE);
            for (q, b) in batch.iter_mut().enumerate().take(n) {
                // A point at a scrambled place in each step: a fixed stride could keep
                // to one column of a lidar's rings (512, 1024, 2048 points a ring).
                let jitter = (q * 7919 + r * 104_729) % step;
                *b = run[q * step + jitter].xyz();
            }
            codes_of(
                g,
                zones,
                station,
                range,
                &batch[..n],
                &mut codes,
                &mut table,
                &mut st,
            );
            for (o, &c) in out.iter_mut().zip(&codes[..n]) {
                if let Some(h) = hist.get_mut((c >> 32) as usize) {
                    *h += 1;
                    *o = (c >> 32) as u32;
                }
            }
        }
        // Stretches of even sampled hits.
        let total: u64 = hist.iter().map(|&h| h as u64).sum();
        let mut first = vec![0; workers + 1];
        let (mut cum, mut w) = (0u64, 1);
        for (ci, &h) in hist.iter().enumerate() {
            let after = cum + h as u64;
            // Owner w starts before chunk ci or after it, whichever leaves the shares
            // before it nearer w / workers of the hits (in units of 1 / workers).
            while w < workers && total > 0 && after * workers as u64 >= total * w as u64 {
                let target = total * w as u64;
                let short = target.saturating_sub(cum * workers as u64);
                let over = after * workers as u64 - target;
                first[w] = if over < short { ci + 1 } else { ci };
                w += 1;
            }
            cum = after;
        }
        // No sample in the raster: even stretches.
        for (v, f) in first.iter_mut().enumerate().skip(w) {
            *f = if total == 0 {
                chunks * v / workers
            } else {
                chunks
            };
        }
        first[workers] = chunks;
        let owner_of = |ci: u32| first.partition_point(|&f| f <= ci as usize) - 1;
        let mut per_owner = vec![Vec::new(); workers];
        let mut votes = vec![0u32; workers];
        for (r, s) in sampled.chunks(PAR_SAMPLE).enumerate() {
            votes.fill(0);
            for &ci in s.iter().filter(|&&c| c != u32::MAX) {
                votes[owner_of(ci)] += 1;
            }
            // (A run with no point in the raster: dealt out in turn.)
            let best = match votes.iter().all(|&v| v == 0) {
                true => r % workers,
                false => (0..workers)
                    .max_by_key(|&o| (votes[o], std::cmp::Reverse(o)))
                    .unwrap_or(0),
            };
            per_owner[best].push(r);
        }
        OwnerPlan {
            first,
            runs: per_owner,
        }
    }
}

/// Points sampled per run of [`PAR_RUN`] to plan [`Occupancy::add_points_par`], spread
/// over the run. Each is a cache miss when the points are not in the cache: 64 took
/// 0.1 ms of a 3.3 ms call on the shared 1 M-point file in the bench, 16 take 0.03.
pub(super) const PAR_SAMPLE: usize = 16;

/// How long a worker of [`Occupancy::add_points_par`] that has run out of points waits
/// for the others' last codes for its chunks.
pub(super) const PAR_DRAIN_WAIT: std::time::Duration = std::time::Duration::from_micros(100);

/// Splits a batch's cell codes between two owners, the second owning the chunks from
/// `split` on: the codes of the owner `second` says go to `mine`, the other's to
/// `theirs`, both in owner form (place « 32 | block position « 6 | cell); points in
/// no cell go nowhere. Returns how many went to each.
#[inline]
/// With `wide` (the level is AVX-512, found once per call) eight codes at a time.
pub(super) fn split_two(
    codes: &[u64],
    split: u64,
    second: bool,
    wide: Option<Avx512>,
    mine: &mut [u64; BATCH + 8],
    theirs: &mut [u64; BATCH + 8],
) -> (usize, usize) {
    debug_assert!(codes.len() <= BATCH);
    #[cfg(target_arch = "x86_64")]
    if wide.is_some() && codes.len() <= BATCH {
        // SAFETY: an `Avx512` says the CPU has AVX-512 F, and at most BATCH codes come in.
        return unsafe { split_two_avx512(codes, split, second, mine, theirs) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = wide;
    split_two_scalar(codes, split, second, mine, theirs)
}

/// Proof that the mapping loops run at AVX-512, so the CPU has it: made only by
/// [`Avx512::new`].
#[derive(Clone, Copy, Debug)]
pub(super) struct Avx512(());

impl Avx512 {
    /// Some if [`crate::raster::Isa::current`] is AVX-512 (it never exceeds what the CPU has).
    pub(super) fn new() -> Option<Avx512> {
        (crate::raster::Isa::current() == crate::raster::Isa::Avx512).then_some(Avx512(()))
    }
}

/// [`split_two`] a code at a time, without branches (at most [`BATCH`] codes).
#[inline]
pub(super) fn split_two_scalar(
    codes: &[u64],
    split: u64,
    second: bool,
    mine: &mut [u64; BATCH + 8],
    theirs: &mut [u64; BATCH + 8],
) -> (usize, usize) {
    debug_assert!(codes.len() <= BATCH);
    let (mut nm, mut nt) = (0, 0);
    for &c in codes.iter().take(BATCH) {
        let ci = c >> 32;
        let hi = ci >= split;
        let v = c - ((hi as u64 * split) << 32);
        let valid = c != NO_CELL;
        let m = hi == second;
        mine[nm] = v;
        nm += (valid & m) as usize;
        theirs[nt] = v;
        nt += (valid & !m) as usize;
    }
    (nm, nt)
}

/// [`split_two`] eight codes at a time: compares and a compress per owner. Written
/// with intrinsics because compilers do not vectorise a compaction.
///
/// # Safety
///
/// The CPU must have AVX-512 F, and `codes` must hold at most [`BATCH`] codes: the
/// stores of eight lanes rely on it to stay inside `mine` and `theirs`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn split_two_avx512(
    codes: &[u64],
    split: u64,
    second: bool,
    mine: &mut [u64; BATCH + 8],
    theirs: &mut [u64; BATCH + 8],
) -> (usize, usize) {
    use std::arch::x86_64::*;
    let (mut nm, mut nt) = (0usize, 0usize);
    let none = _mm512_set1_epi64(NO_CELL as i64);
    let split_hi = _mm512_set1_epi64((split << 32) as i64);
    let mut q = 0;
    while q < codes.len() {
        let n = (codes.len() - q).min(8);
        let lanes: __mmask8 = ((1u16 << n) - 1) as u8;
        // SAFETY: lanes past the slice's end are masked off (not read).
        let c = unsafe { _mm512_maskz_loadu_epi64(lanes, codes.as_ptr().add(q) as *const i64) };
        let valid = _mm512_mask_cmpneq_epu64_mask(lanes, c, none);
        let hi = _mm512_cmpge_epu64_mask(c, split_hi);
        let v = _mm512_mask_sub_epi64(c, hi, c, split_hi);
        let m = valid & if second { hi } else { !hi };
        let t = valid & !m;
        // SAFETY: nm, nt ≤ q ≤ BATCH − 8 here (at most BATCH codes, the caller's
        // contract), so a store of 8 lanes ends by BATCH, inside BATCH + 8.
        unsafe {
            _mm512_storeu_epi64(
                mine.as_mut_ptr().add(nm) as *mut i64,
                _mm512_maskz_compress_epi64(m, v),
            );
            _mm512_storeu_epi64(
                theirs.as_mut_ptr().add(nt) as *mut i64,
                _mm512_maskz_compress_epi64(t, v),
            );
        }
        nm += m.count_ones() as usize;
        nt += t.count_ones() as usize;
        q += 8;
    }
    (nm, nt)
}

/// Points a thread takes at a time in [`Occupancy::add_points_par`].
pub(super) const PAR_RUN: usize = 8192;

/// Codes a worker of [`Occupancy::add_points_par`] gathers for another owner before it
/// hands them over (one lock per bundle).
pub(super) const PAR_BUNDLE: usize = 4096;

//! The occupancy layer: which cells of the raster hold rock, in half a byte per cell.
//!
//! Every cell keeps a 4-bit hysteresis score: +[`OCC_HIT`] per point that falls in it (up
//! to [`OCC_SCORE_MAX`]), −[`OCC_MISS`] per ray of a later scan that passed through it; a
//! cell is occupied while its score is above 0. Scores live in blocks of 16 × 2 × 2 cells (16 slices along the chainage,
//! 2 × 2 across and up; 32 bytes), because a roadway's surface runs along the chainage and
//! crosses few cells of a section: thin blocks across the surface waste the least (on the
//! shared 1 M-point tunnel file at 5 cm, 14.6 occupied cells per block of 64 against 9.4
//! for 4 × 4 × 4 cubes, i.e. 2.2 instead of 3.4 bytes of scores per occupied cell).
//!
//! One *chunk* per block length of chainage owns its blocks and a 16-bit index over the
//! section's 2 × 2 block positions, made when the chunk is first touched. Chunks are
//! independent: threads map into chunks they own ([`Occupancy::add_points_par`]) and
//! clear disjoint chunks. (A kilometre at 5 cm is 24 MB, so nothing is frozen or
//! spilled; a chunk far behind the machine could be, whole.)
//!
//! The per-point arithmetic runs on batches of 64 points, lane by lane, at the CPU's
//! vector level ([`super::Isa`]).
//!
//! Written by hand rather than taken from a voxel crate: no crate keys its voxels by the
//! roadway's own (chainage, section) raster, and a general hashed or tree map is what the
//! benchmark's baseline and peers (Bonxai, OctoMap) already are.

use std::collections::HashMap;

use super::team::Team;
use super::{RangeImage, RasterGrid};

/// Highest score a cell can hold (4 bits).
pub const OCC_SCORE_MAX: u8 = 15;
/// Score a point adds to its cell.
pub const OCC_HIT: u8 = 2;
/// Score a ray that passed through a cell takes off it. Half a hit, as OctoMap's
/// default log-odds (+0.85 hit, −0.4 miss): a cell one point put there needs two rays
/// through it before it is free, so one stray ray never flips it.
pub const OCC_MISS: u8 = 1;
/// Slices per chunk, and the block length along the chainage.
pub const OCC_CHUNK_SLICES: u32 = 16;
/// A block's score bytes: 64 cells of 4 bits.
type Block = [u8; 32];
/// Index value of a block found in the chunk's overflow table (chunks of more than
/// 65,534 blocks: only sections of millions of cells get there).
const OVERFLOW: u16 = u16::MAX;

/// The blocks of one chunk of [`OCC_CHUNK_SLICES`] slices.
#[derive(Clone, Debug, Default)]
struct Chunk {
    /// Per 2 × 2 block position of the section: 0 none, n block n − 1, or [`OVERFLOW`].
    /// Empty until the chunk is first touched.
    index: Vec<u16>,
    blocks: Vec<Block>,
    overflow: HashMap<u32, u32, foldhash::fast::FixedState>,
}

impl Chunk {
    #[inline]
    fn block(&self, pos: u32) -> Option<&Block> {
        match *self.index.get(pos as usize)? {
            0 => None,
            OVERFLOW => self.blocks.get(*self.overflow.get(&pos)? as usize),
            e => self.blocks.get(e as usize - 1),
        }
    }

    #[inline(always)]
    fn block_mut_or_new(&mut self, pos: u32, positions: u32) -> &mut Block {
        let e = self.index.get(pos as usize).copied().unwrap_or(0);
        if e != 0 && e != OVERFLOW && (e as usize) <= self.blocks.len() {
            return &mut self.blocks[e as usize - 1];
        }
        self.block_slow(pos, positions)
    }

    /// A block not in the index yet, in the overflow table, or a first touch of the chunk.
    #[cold]
    #[inline(never)]
    fn block_slow(&mut self, pos: u32, positions: u32) -> &mut Block {
        let id = self.block_slow_id(pos, positions);
        &mut self.blocks[id]
    }

    #[cold]
    #[inline(never)]
    fn block_slow_id(&mut self, pos: u32, positions: u32) -> usize {
        if self.index.is_empty() {
            self.index = vec![0; positions as usize];
        }
        let id = match self.index.get(pos as usize).copied().unwrap_or(0) {
            OVERFLOW if self.overflow.contains_key(&pos) => {
                self.overflow.get(&pos).map_or(0, |v| *v as usize)
            }
            // (An OVERFLOW entry without its table entry cannot happen; should it, the
            // position gets a block of its own rather than another's.)
            _ if self
                .index
                .get(pos as usize)
                .is_some_and(|e| *e != 0 && *e != OVERFLOW) =>
            {
                self.index[pos as usize] as usize - 1
            }
            _ => {
                let id = self.blocks.len();
                if id == self.blocks.capacity() {
                    // Grow by an eighth, not double: the pool is most of the memory
                    // (and `shrink` gives back the spare after a scan). At least 128
                    // blocks (4 kB): a chunk holds some 250 on the shared file at 5 cm,
                    // and growing a new chunk 16 blocks at a time copied it 14 times
                    // (measured: 5 % of map + classify on one thread, 10 % on two).
                    self.blocks.reserve_exact((id / 8).max(128));
                }
                self.blocks.push([0; 32]);
                if let Some(e) = self.index.get_mut(pos as usize) {
                    if id < OVERFLOW as usize - 1 {
                        *e = id as u16 + 1;
                    } else {
                        *e = OVERFLOW;
                        self.overflow.insert(pos, id as u32);
                    }
                }
                id
            }
        };
        id
    }

    /// The id of the block at `pos`, if there is one.
    #[inline]
    fn block_id(&self, pos: u32) -> Option<usize> {
        match *self.index.get(pos as usize)? {
            0 => None,
            OVERFLOW => self.overflow.get(&pos).map(|v| *v as usize),
            e => Some(e as usize - 1),
        }
    }

    #[inline]
    fn block_mut(&mut self, pos: u32) -> Option<&mut Block> {
        let id = match *self.index.get(pos as usize)? {
            0 => return None,
            OVERFLOW => *self.overflow.get(&pos)? as usize,
            e => e as usize - 1,
        };
        self.blocks.get_mut(id)
    }

    fn bytes(&self) -> u64 {
        (self.index.capacity() * 2
            + self.blocks.capacity() * 32
            + self.overflow.capacity() * 16
            + std::mem::size_of::<Chunk>()) as u64
    }

    /// Calls `f(position, block id)` for every block.
    fn for_blocks(&self, mut f: impl FnMut(u32, usize)) {
        for (pos, &e) in self.index.iter().enumerate() {
            match e {
                0 => {}
                OVERFLOW => {
                    if let Some(id) = self.overflow.get(&(pos as u32)) {
                        f(pos as u32, *id as usize)
                    }
                }
                e => f(pos as u32, e as usize - 1),
            }
        }
    }
}

/// Cell `c` (0..64) of a block: the slice within the chunk, then across, then up.
#[inline]
fn cell_in_block(li: u32, j: u32, k: u32) -> u32 {
    (li << 2) | ((j & 1) << 1) | (k & 1)
}

#[inline]
fn get_score(b: &Block, c: u32) -> u8 {
    (b[(c >> 1) as usize] >> ((c & 1) * 4)) & 0xf
}

/// Adds one to a score (saturating); true if the cell was free.
#[inline]
fn bump(b: &mut Block, c: u32) -> bool {
    let byte = &mut b[(c >> 1) as usize];
    let sh = (c & 1) * 4;
    let v = (*byte >> sh) & 0xf;
    // The new score is not below the old: adding the difference cannot carry out of
    // the nibble.
    let n = (v + OCC_HIT).min(OCC_SCORE_MAX);
    *byte = byte.wrapping_add((n - v) << sh);
    v == 0
}

/// Takes [`OCC_MISS`] off a score; true if that freed the cell.
#[inline]
fn drop_one(b: &mut Block, c: u32) -> bool {
    drop_by(b, c, OCC_MISS)
}

/// Takes `by` off a score; true if that freed the cell.
#[inline]
fn drop_by(b: &mut Block, c: u32, by: u8) -> bool {
    let byte = &mut b[(c >> 1) as usize];
    let sh = (c & 1) * 4;
    let v = (*byte >> sh) & 0xf;
    let n = v.saturating_sub(by);
    *byte = (*byte & !(0xf << sh)) | (n << sh);
    v > 0 && n == 0
}

/// The raster's geometry as the hot loops need it.
#[derive(Clone, Copy, Debug)]
struct Geo {
    inv: [f64; 3],
    j0: f64,
    k0: f64,
    nj: f64,
    nk: f64,
    slices: f64,

    nbk: u32,
    positions: u32,
}

/// What mapping a batch of points did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct HitCounts {
    /// Points that landed in a cell of the raster.
    pub in_raster: u64,
    /// Points outside the raster (or not finite).
    pub outside_raster: u64,
    /// Points beyond the range limits from the scanner.
    pub out_of_range: u64,
    /// Points per zone of their cell's centre (SPEC §4), in [`super::Zone`] order:
    /// drivable, error inside, error outside, undrivable.
    pub per_zone: [u64; 4],
    /// Cells that were free and are occupied now.
    pub new_cells: u64,
}

impl HitCounts {
    fn add(&mut self, o: &HitCounts) {
        self.in_raster += o.in_raster;
        self.outside_raster += o.outside_raster;
        self.out_of_range += o.out_of_range;
        for z in 0..4 {
            self.per_zone[z] += o.per_zone[z];
        }
        self.new_cells += o.new_cells;
    }
}

/// Range limits around a scanner, m (squared distances are compared).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeLimits {
    /// Scanner position in the points' frame.
    pub origin: [f64; 3],
    /// Returns nearer than this are dropped, m.
    pub min_m: f64,
    /// Returns farther than this are dropped, m.
    pub max_m: f64,
}

/// A point's coordinates as f64 (the map reads f32 files and f64 clouds alike).
pub trait Xyz: Sync {
    /// x, y, z in the points' frame, m.
    fn xyz(&self) -> [f64; 3];
}
impl Xyz for [f64; 3] {
    #[inline]
    fn xyz(&self) -> [f64; 3] {
        *self
    }
}
impl Xyz for [f32; 3] {
    #[inline]
    fn xyz(&self) -> [f64; 3] {
        [self[0] as f64, self[1] as f64, self[2] as f64]
    }
}

/// How the points of a call reach the raster's section coordinates (chainage, y, z),
/// m. Any `Fn([f64; 3]) -> [f64; 3]` is one; a rigid map carries a batch lane by lane,
/// which the compiler vectorises.
pub trait ToStation: Sync {
    /// (chainage, y, z) of a point of the input frame, m.
    fn to_station(&self, p: [f64; 3]) -> [f64; 3];

    /// The same for a batch in place: x, y, z in, chainage, y, z out (equal lengths).
    /// Lanes whose `live` is false are not mapped (may be left as they are): their
    /// points are out of range or past the batch's end. A curve's projection costs a
    /// Newton solve a point, worse on NaN, so the closure form skips them.
    #[inline(always)]
    fn to_stations(&self, x: &mut [f64], y: &mut [f64], z: &mut [f64], live: &[bool]) {
        for (((x, y), z), _) in x
            .iter_mut()
            .zip(y.iter_mut())
            .zip(z.iter_mut())
            .zip(live)
            .filter(|(_, l)| **l)
        {
            [*x, *y, *z] = self.to_station([*x, *y, *z]);
        }
    }
}

impl<F: Fn([f64; 3]) -> [f64; 3] + Sync> ToStation for F {
    #[inline(always)]
    fn to_station(&self, p: [f64; 3]) -> [f64; 3] {
        self(p)
    }
}

impl ToStation for crate::detect::Affine {
    #[inline(always)]
    fn to_station(&self, p: [f64; 3]) -> [f64; 3] {
        self.apply(p)
    }

    /// Every lane, live or not: without branches the batch vectorises.
    #[inline(always)]
    fn to_stations(&self, x: &mut [f64], y: &mut [f64], z: &mut [f64], _live: &[bool]) {
        // A copy in registers: the compiler cannot tell that the lanes' stores leave
        // `self` alone.
        let a = *self;
        for ((x, y), z) in x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut()) {
            [*x, *y, *z] = a.apply([*x, *y, *z]);
        }
    }
}

/// The occupancy scores of a [`RasterGrid`].
#[derive(Clone, Debug)]
pub struct Occupancy {
    geo: Geo,
    j0: i32,
    k0: i32,
    nj: u32,
    nk: u32,
    slices: u32,
    zones: Vec<u8>,
    chunks: Vec<Chunk>,
    /// Cells with a score above 0, while `counted`.
    occupied: u64,
    /// False while a bulk update runs, and after one that panicked (a station closure,
    /// or a thread): `occupied` is then counted again from the blocks.
    counted: bool,
    /// A scan's cell codes between [`Occupancy::stage_points`] and
    /// [`Occupancy::commit_staged`].
    staged: Vec<u64>,
    /// Per chunk, per block: the cells of the staged points (empty: none), which
    /// clearing leaves alone; and the chunks marked.
    marks: Vec<Vec<u64>>,
    marked: Vec<u32>,
    /// The threads of the parallel paths.
    team: Team,
}

impl Occupancy {
    /// An empty layer over `grid`.
    pub fn new(grid: &RasterGrid) -> Occupancy {
        let (j0, nj) = grid.j_range();
        let (k0, nk) = grid.k_range();
        let cell = grid.cell();
        let (nbj, nbk) = (nj.div_ceil(2), nk.div_ceil(2));
        // The cell code keeps 26 bits of block position and 32 of chunk: the grid's
        // limits (2²⁴ cells a section, u32 slices) keep them inside.
        debug_assert!((nbj as u64) * (nbk as u64) < 1 << 26);
        let slices = grid.slices();
        Occupancy {
            geo: Geo {
                inv: [1.0 / cell.along, 1.0 / cell.across, 1.0 / cell.up],
                j0: j0 as f64,
                k0: k0 as f64,
                nj: nj as f64,
                nk: nk as f64,
                slices: slices as f64,

                nbk,
                positions: nbj * nbk,
            },
            j0,
            k0,
            nj,
            nk,
            slices,
            zones: (0..nj * nk)
                .map(|t| grid.section_cell_at(t).zone as u8)
                .collect(),
            chunks: vec![Chunk::default(); slices.div_ceil(OCC_CHUNK_SLICES) as usize],
            occupied: 0,
            counted: true,
            staged: Vec::new(),
            marks: vec![Vec::new(); slices.div_ceil(OCC_CHUNK_SLICES) as usize],
            marked: Vec::new(),
            team: Team::default(),
        }
    }

    /// The workers for `threads` threads and the team that runs them (for the live
    /// map's range images).
    pub(crate) fn team(&mut self, threads: usize) -> (usize, Team) {
        let n = self.team.workers(threads);
        (n, self.team.clone())
    }

    /// Number of chunks along the chainage.
    pub fn chunks(&self) -> usize {
        self.chunks.len()
    }

    #[inline]
    fn locate(&self, i: u32, j: u32, k: u32) -> Option<(usize, u32, u32)> {
        (i < self.slices && j < self.nj && k < self.nk).then(|| {
            (
                (i / OCC_CHUNK_SLICES) as usize,
                (j >> 1) * self.geo.nbk + (k >> 1),
                cell_in_block(i % OCC_CHUNK_SLICES, j, k),
            )
        })
    }

    /// One point in cell (i, j − j0, k − k0). Returns true if the cell was free.
    pub fn hit(&mut self, i: u32, j: u32, k: u32) -> bool {
        self.settle();
        let Some((ci, pos, c)) = self.locate(i, j, k) else {
            return false;
        };
        let positions = self.geo.positions;
        let ch = &mut self.chunks[ci];
        let new = bump(ch.block_mut_or_new(pos, positions), c);
        self.occupied += new as u64;
        new
    }

    /// One scan saw through cell (i, j − j0, k − k0). Returns true if that freed it.
    pub fn miss(&mut self, i: u32, j: u32, k: u32) -> bool {
        self.settle();
        let Some((ci, pos, c)) = self.locate(i, j, k) else {
            return false;
        };
        let ch = &mut self.chunks[ci];
        let freed = ch.block_mut(pos).is_some_and(|b| drop_one(b, c));
        self.occupied -= freed as u64;
        freed
    }

    /// The score of cell (i, j − j0, k − k0); 0 is free.
    pub fn score(&self, i: u32, j: u32, k: u32) -> u8 {
        self.locate(i, j, k)
            .and_then(|(ci, pos, c)| self.chunks[ci].block(pos).map(|b| get_score(b, c)))
            .unwrap_or(0)
    }

    /// Cells with a score above 0.
    pub fn occupied_cells(&self) -> u64 {
        if self.counted {
            self.occupied
        } else {
            self.recount()
        }
    }

    /// The occupied cells, counted from the blocks.
    fn recount(&self) -> u64 {
        let nonzero = |b: &Block| {
            b.iter()
                .map(|&v| (v & 0x0f != 0) as u64 + (v & 0xf0 != 0) as u64)
                .sum::<u64>()
        };
        self.chunks
            .iter()
            .flat_map(|c| c.blocks.iter())
            .map(nonzero)
            .sum()
    }

    /// Counts the occupied cells again if a bulk update did not finish; then starts
    /// one (call [`Occupancy::end_bulk`] when it has).
    fn begin_bulk(&mut self) {
        self.settle();
        self.counted = false;
    }

    fn end_bulk(&mut self, new: u64, freed: u64) {
        self.occupied = self.occupied + new - freed;
        self.counted = true;
    }

    fn settle(&mut self) {
        if !self.counted {
            self.occupied = self.recount();
            self.counted = true;
        }
    }

    /// Bytes held: blocks, chunk indexes and chunk headers (the zone table is the
    /// grid's and counted there).
    pub fn bytes(&self) -> u64 {
        self.chunks.iter().map(Chunk::bytes).sum::<u64>() + self.zones.capacity() as u64
    }

    /// Gives back the spare capacity of the block pools (after a scan: the next
    /// growth of a pool copies it, a few kB).
    pub fn shrink(&mut self) {
        for c in &mut self.chunks {
            if c.blocks.capacity() > c.blocks.len() {
                c.blocks.shrink_to_fit();
            }
        }
    }

    /// Calls `f(i, j − j0, k − k0, score)` for every occupied cell of slices
    /// `[from, to)`, chunk by chunk (not in key order).
    pub fn for_each_occupied(&self, from: u32, to: u32, mut f: impl FnMut(u32, u32, u32, u8)) {
        let to = to.min(self.slices);
        if from >= to {
            return;
        }
        for ci in from / OCC_CHUNK_SLICES..to.div_ceil(OCC_CHUNK_SLICES) {
            let ch = &self.chunks[ci as usize];
            let i0 = ci * OCC_CHUNK_SLICES;
            ch.for_blocks(|pos, id| {
                let (jb, kb) = (pos / self.geo.nbk, pos % self.geo.nbk);
                for_nonzero(&ch.blocks[id], |c, s| {
                    let (i, j, k) = (i0 + (c >> 2), jb * 2 + ((c >> 1) & 1), kb * 2 + (c & 1));
                    if i >= from && i < to && j < self.nj && k < self.nk {
                        f(i, j, k, s);
                    }
                });
            });
        }
    }

    /// The cell's (i, j, k) in raster indices from table-relative ones.
    pub fn key(&self, i: u32, j: u32, k: u32) -> super::CellKey {
        super::CellKey {
            i: i as i32,
            j: j as i32 + self.j0,
            k: k as i32 + self.k0,
        }
    }

    /// Maps points: `station` carries a point of the input frame to (chainage, y, z);
    /// `range` drops returns outside the limits. Zone of every point, hit of every cell.
    pub fn add_points<P: Xyz>(
        &mut self,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
    ) -> HitCounts {
        self.begin_bulk();
        let mut counts = HitCounts::default();
        let (g, zones) = (self.geo, &self.zones);
        let chunks = &mut self.chunks;
        let mut new = 0;
        map_batches(
            &g,
            zones,
            station,
            range.as_ref(),
            pts,
            &mut counts,
            |codes, _| {
                new += apply_codes(chunks, codes, g.positions);
            },
        );
        counts.new_cells = new;
        counts.in_raster = counts.per_zone.iter().sum();
        self.end_bulk(counts.new_cells, 0);
        counts
    }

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
    fn map_owned<P: Xyz>(
        &mut self,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
        workers: usize,
    ) -> HitCounts {
        let team = self.team.clone();
        self.begin_bulk();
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
                    |codes, _| {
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

    /// The (slice, section-table index) of every point of `pts` whose cell lies in
    /// `zone`, the points mapped as [`Occupancy::add_points`] maps them; no score
    /// changes. (The live map finds the working face by the drivable cells a scan
    /// hits: this is that pass, vectorised like the mapping.)
    pub fn cells_in_zone<P: Xyz>(
        &self,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
        zone: super::Zone,
        out: &mut Vec<(u32, u32)>,
    ) {
        let (g, zones) = (self.geo, &self.zones);
        let mut counts = HitCounts::default();
        map_batches(
            &g,
            zones,
            station,
            range.as_ref(),
            pts,
            &mut counts,
            |codes, table| {
                for (&code, &t) in codes.iter().zip(table) {
                    if code != NO_CELL && zones.get(t as usize) == Some(&(zone as u8)) {
                        let i = (code >> 32) as u32 * OCC_CHUNK_SLICES + ((code >> 2) & 15) as u32;
                        out.push((i, t));
                    }
                }
            },
        );
    }

    /// Maps a scan's points as [`Occupancy::add_points`] does, but holds their hits
    /// back: [`Occupancy::clear`] then leaves the cells they fall in alone (a cell the
    /// scan hits is not seen through by it, as in the detector), and
    /// [`Occupancy::commit_staged`] applies them. Returns the counts but `new_cells`.
    pub fn stage_points<P: Xyz>(
        &mut self,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
    ) -> HitCounts {
        self.unmark();
        let (g, zones) = (self.geo, &self.zones);
        let mut counts = HitCounts::default();
        let staged = &mut self.staged;
        staged.clear();
        map_batches(
            &g,
            zones,
            station,
            range.as_ref(),
            pts,
            &mut counts,
            |codes, _| {
                staged.extend(codes.iter().filter(|&&c| c != NO_CELL));
            },
        );
        counts.in_raster = counts.per_zone.iter().sum();
        for &code in staged.iter() {
            let ci = (code >> 32) as usize;
            let (Some(ch), Some(m)) = (self.chunks.get(ci), self.marks.get_mut(ci)) else {
                continue;
            };
            // Only cells already occupied can be cleared: blocks that exist.
            let Some(id) = ch.block_id(((code >> 6) & 0x3ff_ffff) as u32) else {
                continue;
            };
            if m.is_empty() {
                m.resize(ch.blocks.len(), 0);
                self.marked.push(ci as u32);
            }
            if let Some(w) = m.get_mut(id) {
                *w |= 1 << (code & 63);
            }
        }
        counts
    }

    /// Applies the hits of [`Occupancy::stage_points`]; returns the cells that were free.
    pub fn commit_staged(&mut self) -> u64 {
        self.begin_bulk();
        let positions = self.geo.positions;
        let staged = std::mem::take(&mut self.staged);
        let new = staged
            .chunks(BATCH)
            .map(|b| apply_codes(&mut self.chunks, b, positions))
            .sum();
        self.staged = staged;
        self.staged.clear();
        self.unmark();
        self.end_bulk(new, 0);
        new
    }

    fn unmark(&mut self) {
        for &ci in &self.marked {
            if let Some(m) = self.marks.get_mut(ci as usize) {
                m.clear();
            }
        }
        self.marked.clear();
    }

    /// Free-space clearing of one scan (run it before the scan's own hits; cells of
    /// [`Occupancy::stage_points`] are left alone): every occupied cell within the
    /// image's reach that the scan saw through ([`RangeImage::rays_through`]: kept rays
    /// cross the cell and end beyond it by more than `noise_m`, none ends in it) loses
    /// [`OCC_MISS`] per ray, at most [`OCC_SCORE_MAX`] a scan. The cell is tested as balls
    /// around its centre, which suit a curve's wedges as well as a straight's boxes.
    /// `place` carries a (chainage, y, z) to the scan's frame, where the image's `origin`
    /// is; `reach_m` bounds the chainage searched either side of `origin_chainage`.
    /// Returns the cells freed.
    #[allow(clippy::too_many_arguments)]
    pub fn clear(
        &mut self,
        grid: &RasterGrid,
        image: &RangeImage,
        origin: [f64; 3],
        origin_chainage: f64,
        reach_m: f64,
        noise_m: f64,
        place: &(impl Fn([f64; 3]) -> [f64; 3] + Sync),
        threads: usize,
    ) -> u64 {
        let cell = grid.cell();
        // A grid other than this layer's, or a noise margin that is not a distance,
        // would clear the wrong cells: clear none.
        let (j0, nj) = grid.j_range();
        let (k0, nk) = grid.k_range();
        if (j0, nj, k0, nk, grid.slices()) != (self.j0, self.nj, self.k0, self.nk, self.slices)
            || 1.0 / cell.along != self.geo.inv[0]
            || !(noise_m >= 0.0 && noise_m.is_finite())
        {
            return 0;
        }
        let (lo, hi) = self.chunk_span(origin_chainage, reach_m, cell.along);
        if lo >= hi {
            return 0;
        }
        let ctx = ClearCtx {
            cell: [cell.along, cell.across, cell.up],
            j0: self.j0,
            k0: self.k0,
            nj: self.nj,
            nk: self.nk,
            nbk: self.geo.nbk,
            half_min: cell.half_min(),
            half_diag: cell.half_diagonal(),
            block_spread: 0.5 * (cell.across * cell.across + cell.up * cell.up).sqrt(),
            noise_m,
            reach2: image.max_range_m().powi(2),
            origin,
        };
        let workers = match threads > 1 && hi - lo >= 2 {
            true => self.team.workers(threads),
            false => 1,
        };
        let team = self.team.clone();
        self.begin_bulk();
        let marks = &self.marks;
        let chunks = &mut self.chunks[lo as usize..hi as usize];
        let freed = if workers <= 1 {
            chunks
                .iter_mut()
                .enumerate()
                .map(|(n, ch)| {
                    let ci = lo + n as u32;
                    super::isa::run(
                        #[inline(always)]
                        || clear_chunk(ch, ci, mark_of(marks, ci), &ctx, image, place),
                    )
                })
                .sum()
        } else {
            use std::sync::atomic::{AtomicUsize, Ordering};
            use std::sync::{Mutex, PoisonError};
            // Small pieces that the workers take as they free up: the work per chunk is
            // far from even (cells near the scanner test many bins).
            const PIECE: usize = 2;
            let pieces: Vec<Mutex<&mut [Chunk]>> =
                chunks.chunks_mut(PIECE).map(Mutex::new).collect();
            let next = AtomicUsize::new(0);
            team.run(workers, |_| {
                let mut freed = 0;
                loop {
                    let p = next.fetch_add(1, Ordering::Relaxed);
                    let Some(piece) = pieces.get(p) else {
                        break;
                    };
                    let mut part = piece.lock().unwrap_or_else(PoisonError::into_inner);
                    for (n, ch) in part.iter_mut().enumerate() {
                        let ci = lo + (p * PIECE + n) as u32;
                        freed += super::isa::run(
                            #[inline(always)]
                            || clear_chunk(ch, ci, mark_of(marks, ci), &ctx, image, place),
                        );
                    }
                }
                freed
            })
            .into_iter()
            .sum()
        };
        self.end_bulk(0, freed);
        freed
    }

    fn chunk_span(&self, s: f64, reach: f64, e1: f64) -> (u32, u32) {
        let len = OCC_CHUNK_SLICES as f64 * e1;
        let n = self.chunks.len() as f64;
        let lo = ((s - reach) / len).floor().clamp(0.0, n);
        let hi = ((s + reach) / len).ceil().clamp(0.0, n);
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            return (0, 0);
        }
        (lo as u32, hi as u32)
    }
}

/// Calls `f(c, score)` for every nonzero score of a block.
#[inline]
fn for_nonzero(b: &Block, mut f: impl FnMut(u32, u8)) {
    for w in 0..4 {
        let mut word = u64::from_le_bytes([
            b[w * 8],
            b[w * 8 + 1],
            b[w * 8 + 2],
            b[w * 8 + 3],
            b[w * 8 + 4],
            b[w * 8 + 5],
            b[w * 8 + 6],
            b[w * 8 + 7],
        ]);
        while word != 0 {
            let nib = word.trailing_zeros() / 4;
            f(w as u32 * 16 + nib, ((word >> (nib * 4)) & 0xf) as u8);
            word &= !(0xf << (nib * 4));
        }
    }
}

struct ClearCtx {
    cell: [f64; 3],
    j0: i32,
    k0: i32,
    nj: u32,
    nk: u32,
    nbk: u32,
    half_min: f64,
    half_diag: f64,
    /// How far a cell centre of a block lies from the block's axis, m.
    block_spread: f64,
    noise_m: f64,
    reach2: f64,
    origin: [f64; 3],
}

/// The staged cells of chunk `ci` (see [`Occupancy::stage_points`]).
fn mark_of(marks: &[Vec<u64>], ci: u32) -> &[u64] {
    marks.get(ci as usize).map_or(&[], |m| m.as_slice())
}

#[inline(always)]
fn clear_chunk(
    ch: &mut Chunk,
    ci: u32,
    hit: &[u64],
    x: &ClearCtx,
    image: &RangeImage,
    place: &impl Fn([f64; 3]) -> [f64; 3],
) -> u64 {
    if ch.blocks.is_empty() {
        return 0;
    }
    let i0 = ci * OCC_CHUNK_SLICES;
    let mut freed = 0u64;
    let Chunk {
        index,
        blocks,
        overflow,
    } = ch;
    let mut visit = |pos: u32, id: usize| {
        let (jb, kb) = (pos / x.nbk, pos % x.nbk);
        let Some(block) = blocks.get_mut(id) else {
            return;
        };
        // The segment through the block's cell centres: its ends a, b and middle m.
        let (yc, zc) = (
            ((jb * 2) as f64 + x.j0 as f64 + 1.0) * x.cell[1],
            ((kb * 2) as f64 + x.k0 as f64 + 1.0) * x.cell[2],
        );
        let rel = |li: f64| {
            let p = place([(i0 as f64 + li + 0.5) * x.cell[0], yc, zc]);
            [p[0] - x.origin[0], p[1] - x.origin[1], p[2] - x.origin[2]]
        };
        let last = OCC_CHUNK_SLICES as f64 - 1.0;
        let m = rel(0.5 * last);
        // Out of the image's reach, all at once.
        let half_len = 0.5 * OCC_CHUNK_SLICES as f64 * x.cell[0] + x.cell[1] + x.cell[2];
        let r = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() - half_len;
        if r > 0.0 && r * r > x.reach2 {
            return;
        }
        // Far from the scanner most blocks have no ray near any of their cells (the
        // rays lie farther apart than a cell there): one test of the segment settles all
        // of them. On a curve the cells bow off the chord a–b by its sagitta (about m's
        // offset from the chord's middle).
        let (a, b) = (rel(0.0), rel(last));
        let sag = ((m[0] - 0.5 * (a[0] + b[0])).powi(2)
            + (m[1] - 0.5 * (a[1] + b[1])).powi(2)
            + (m[2] - 0.5 * (a[2] + b[2])).powi(2))
        .sqrt();
        // Which of the block's slices a kept ray comes near (the cells of the others
        // cannot be seen through or blocked).
        let slices = image.points_near_rays(
            a,
            b,
            x.half_diag + x.block_spread + 1.5 * sag,
            OCC_CHUNK_SLICES,
        );
        if slices == 0 {
            return;
        }
        // Per cell of the block, the score to take off.
        let mut gone = [0u8; 64];
        let mut any = false;
        let staged = hit.get(id).copied().unwrap_or(0);
        for_nonzero(block, |c, _| {
            let (i, j, k) = (i0 + (c >> 2), jb * 2 + ((c >> 1) & 1), kb * 2 + (c & 1));
            if j >= x.nj || k >= x.nk || slices & (1 << (c >> 2)) == 0 || staged & (1 << c) != 0 {
                return;
            }
            let p = place([
                (i as f64 + 0.5) * x.cell[0],
                (j as f64 + x.j0 as f64 + 0.5) * x.cell[1],
                (k as f64 + x.k0 as f64 + 0.5) * x.cell[2],
            ]);
            let v = [p[0] - x.origin[0], p[1] - x.origin[1], p[2] - x.origin[2]];
            let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            if r2 > x.reach2 {
                return;
            }
            let rays = image.rays_through(v, x.half_min, x.half_diag, x.noise_m);
            if rays > 0 {
                gone[c as usize] = (rays.min(OCC_SCORE_MAX as u32) as u8).saturating_mul(OCC_MISS);
                any = true;
            }
        });
        if any {
            for (c, &by) in gone.iter().enumerate() {
                if by > 0 && drop_by(block, c as u32, by) {
                    freed += 1;
                }
            }
        }
    };
    for (pos, &e) in index.iter().enumerate() {
        match e {
            0 => {}
            OVERFLOW => {
                if let Some(id) = overflow.get(&(pos as u32)) {
                    visit(pos as u32, *id as usize)
                }
            }
            e => visit(pos as u32, e as usize - 1),
        }
    }
    freed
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
struct OwnerPlan {
    /// Owner w's chunks are `first[w]..first[w + 1]` (`workers + 1` entries).
    first: Vec<usize>,
    /// Per owner, the runs of [`PAR_RUN`] points most of whose sampled cells it owns,
    /// in order.
    runs: Vec<Vec<usize>>,
}

impl OwnerPlan {
    /// The plan from [`PAR_SAMPLE`] points spread over every run (0.2 % of the
    /// points).
    fn sample<P: Xyz>(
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
const PAR_SAMPLE: usize = 16;

/// How long a worker of [`Occupancy::add_points_par`] that has run out of points waits
/// for the others' last codes for its chunks.
const PAR_DRAIN_WAIT: std::time::Duration = std::time::Duration::from_micros(100);

/// Splits a batch's cell codes between two owners, the second owning the chunks from
/// `split` on: the codes of the owner `second` says go to `mine`, the other's to
/// `theirs`, both in owner form (place « 32 | block position « 6 | cell); points in
/// no cell go nowhere. Returns how many went to each.
#[inline]
/// With `wide` (the level is AVX-512, found once per call) eight codes at a time.
fn split_two(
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
struct Avx512(());

impl Avx512 {
    /// Some if [`super::Isa::current`] is AVX-512 (it never exceeds what the CPU has).
    fn new() -> Option<Avx512> {
        (super::Isa::current() == super::Isa::Avx512).then_some(Avx512(()))
    }
}

/// [`split_two`] a code at a time, without branches (at most [`BATCH`] codes).
#[inline]
fn split_two_scalar(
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
unsafe fn split_two_avx512(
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
const PAR_RUN: usize = 8192;

/// Codes a worker of [`Occupancy::add_points_par`] gathers for another owner before it
/// hands them over (one lock per bundle).
const PAR_BUNDLE: usize = 4096;

/// Points per batch of [`apply_codes`].
const BATCH: usize = 64;

/// Applies the hits of `codes` whose chunk lies in `chunks`; returns the cells that
/// were free.
#[inline]
fn apply_codes(chunks: &mut [Chunk], codes: &[u64], positions: u32) -> u64 {
    let mut new_cells = 0;
    for &code in codes {
        if let Some(ch) = chunks.get_mut((code >> 32) as usize) {
            let b = ch.block_mut_or_new(((code >> 6) & 0x3ff_ffff) as u32, positions);
            new_cells += bump(b, (code & 63) as u32) as u64;
        }
    }
    new_cells
}

/// Cell code of a point outside the raster or beyond the range limits: its chunk
/// (`u32::MAX`) is no chunk, so [`apply_codes`] skips it. No real code is all ones:
/// block positions are below 2²⁶ (checked in [`Occupancy::new`]).
const NO_CELL: u64 = u64::MAX;

/// What [`codes_of`] counted in a batch.
#[derive(Clone, Copy, Debug, Default)]
struct BatchCounts {
    /// Points per zone, 16 bits a zone (a batch is at most [`BATCH`] points).
    zones: u64,
    out_of_range: u64,
    outside: u64,
}

impl BatchCounts {
    #[inline]
    fn into(self, counts: &mut HitCounts) {
        for (z, n) in counts.per_zone.iter_mut().enumerate() {
            *n += (self.zones >> (16 * z)) & 0xffff;
        }
        counts.out_of_range += self.out_of_range;
        counts.outside_raster += self.outside;
    }
}

/// 2⁵²: an integral f64 in [0, 2⁵²) plus this has the integer in its low mantissa bits.
/// This is how [`codes_of`] turns its cell indices into integers lane by lane: x86-64-v2
/// has no vector conversion of f64 to unsigned integers, and Rust's saturating `as`
/// casts keep the loop scalar.
pub(super) const MAGIC: f64 = 4_503_599_627_370_496.0;

/// The low 32 bits of `v`, an integral f64 in [0, 2³²); garbage otherwise (callers mask).
#[inline(always)]
pub(super) fn low_u32(v: f64) -> u64 {
    (v + MAGIC).to_bits() & 0xffff_ffff
}

/// The per-point arithmetic of up to [`BATCH`] points: frame, range, cell, zone.
/// `codes[n]` gets the cell code of point n (chunk « 32 | block position « 6 | cell),
/// or [`NO_CELL`].
///
/// In passes over the batch's lanes: the points loaded, the range limits, the frame
/// ([`ToStation::to_stations`]), then the cell of every lane in plain f64 arithmetic
/// without branches, which the compiler vectorises, then the zone table and counts.
/// The cell is the detector's to the bit: ⌊y / e⌋ − j0 (not ⌊y / e − j0⌋, which can
/// round up onto the next integer); all the index arithmetic is on integral f64 below
/// 2³² (a grid has at most 2²⁴ cells a section and fewer than 2³⁰ slices), so exact.
/// NaN fails every test. Runs at the CPU's vector level ([`super::Isa`]).
#[inline]
fn codes_of<P: Xyz>(
    g: &Geo,
    zones: &[u8],
    station: &impl ToStation,
    range: Option<&RangeLimits>,
    pts: &[P],
    codes: &mut [u64; BATCH],
    table: &mut [u32; BATCH],
) -> BatchCounts {
    super::isa::run(
        #[inline(always)]
        || codes_lanes(g, zones, station, range, pts, codes, table),
    )
}

/// `pts` in batches of [`BATCH`]: each batch's cell codes and section-table indices
/// ([`codes_of`]) go to `f`, its counts into `counts` (all but `new_cells` and
/// `in_raster`).
#[inline(always)]
fn map_batches<P: Xyz>(
    g: &Geo,
    zones: &[u8],
    station: &impl ToStation,
    range: Option<&RangeLimits>,
    pts: &[P],
    counts: &mut HitCounts,
    mut f: impl FnMut(&[u64], &[u32]),
) {
    let mut codes = [NO_CELL; BATCH];
    let mut table = [0u32; BATCH];
    for batch in pts.chunks(BATCH) {
        codes_of(g, zones, station, range, batch, &mut codes, &mut table).into(counts);
        f(&codes[..batch.len()], &table[..batch.len()]);
    }
}

/// [`codes_of`] for the level of vector instructions it is compiled in.
#[inline(always)]
fn codes_lanes<P: Xyz>(
    g: &Geo,
    zones: &[u8],
    station: &impl ToStation,
    range: Option<&RangeLimits>,
    pts: &[P],
    codes: &mut [u64; BATCH],
    table: &mut [u32; BATCH],
) -> BatchCounts {
    let mut c = BatchCounts::default();
    let n = pts.len().min(BATCH);
    // Lanes past the batch's points stay NaN: no cell.
    let mut st = [[f64::NAN; BATCH]; 3];
    for (q, p) in pts.iter().enumerate().take(BATCH) {
        [st[0][q], st[1][q], st[2][q]] = p.xyz();
    }
    let mut in_range = [true; BATCH];
    if let Some(r) = range {
        let (o, min2, max2) = (r.origin, r.min_m * r.min_m, r.max_m * r.max_m);
        for (q, ok) in in_range.iter_mut().enumerate() {
            let v = [st[0][q] - o[0], st[1][q] - o[1], st[2][q] - o[2]];
            let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            *ok = (r2 >= min2) & (r2 <= max2);
        }
        c.out_of_range = in_range[..n].iter().filter(|ok| !**ok).count() as u64;
    }
    let mut live = [false; BATCH];
    for (l, ok) in live.iter_mut().zip(&in_range).take(n) {
        *l = *ok;
    }
    let [xs, ys, zs] = &mut st;
    station.to_stations(xs, ys, zs, &live);
    let chunk_slices = OCC_CHUNK_SLICES as f64;
    let nbk = g.nbk as f64;
    for q in 0..BATCH {
        let fi = (st[0][q] * g.inv[0]).floor();
        let fj = (st[1][q] * g.inv[1]).floor() - g.j0;
        let fk = (st[2][q] * g.inv[2]).floor() - g.k0;
        let ok = in_range[q]
            & (fi >= 0.0)
            & (fi < g.slices)
            & (fj >= 0.0)
            & (fj < g.nj)
            & (fk >= 0.0)
            & (fk < g.nk);
        let chunk = (fi * (1.0 / chunk_slices)).floor();
        let (jb, kb) = ((fj * 0.5).floor(), (fk * 0.5).floor());
        // Block position « 6 | slice in chunk « 2 | j odd « 1 | k odd (cell_in_block).
        let low = (jb * nbk + kb) * 64.0
            + (fi - chunk * chunk_slices) * 4.0
            + (fj - jb * 2.0) * 2.0
            + (fk - kb * 2.0);
        let keep = (ok as u64).wrapping_neg();
        codes[q] = ((low_u32(chunk) << 32) | low_u32(low)) | !keep;
        table[q] = (low_u32(fj * g.nk + fk) & keep) as u32;
    }
    for q in 0..n {
        let ok = codes[q] != NO_CELL;
        let zone = zones.get(table[q] as usize).copied().unwrap_or(0) & 3;
        c.zones += (ok as u64) << (16 * zone as u64);
        c.outside += (in_range[q] & !ok) as u64;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{Alignment, Design, Section, Shape, Tolerance};
    use crate::raster::CellSize;

    fn grid() -> RasterGrid {
        let d = Design::new(
            Alignment::straight(20.0).unwrap(),
            Section::new(
                "s",
                Shape::Rectangle {
                    width: 4.0,
                    height: 3.0,
                },
            )
            .unwrap(),
            Tolerance::default(),
        )
        .unwrap();
        RasterGrid::new(&d, CellSize::cube(0.1).unwrap(), 0.5).unwrap()
    }

    #[test]
    fn scores_saturate_and_clear() {
        let g = grid();
        let mut o = Occupancy::new(&g);
        assert!(o.hit(17, 3, 5));
        assert_eq!(o.score(17, 3, 5), OCC_HIT);
        for _ in 0..40 {
            o.hit(17, 3, 5);
        }
        assert_eq!(o.score(17, 3, 5), OCC_SCORE_MAX);
        assert_eq!(o.score(17, 3, 4), 0, "its neighbour in the same byte");
        assert_eq!(o.occupied_cells(), 1);
        for _ in 0..(OCC_SCORE_MAX / OCC_MISS - 1) {
            assert!(!o.miss(17, 3, 5));
        }
        assert!(o.miss(17, 3, 5));
        assert_eq!(o.occupied_cells(), 0);
        assert!(!o.miss(17, 3, 5), "a free cell stays free");
        assert!(!o.hit(10_000, 0, 0), "outside the raster");
    }

    /// `n` points over the grid's roadway (chainage from `s0` to `s1` as t runs over
    /// the points when `sorted`, else at random), some outside it, some NaN.
    fn points(
        g: &RasterGrid,
        n: usize,
        seed: u64,
        s0: f64,
        s1: f64,
        sorted: bool,
    ) -> Vec<[f64; 3]> {
        let mut x = seed;
        let mut u = move || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let (j0, nj) = g.j_range();
        let (k0, nk) = g.k_range();
        let (e2, e3) = (g.cell().across, g.cell().up);
        (0..n)
            .map(|t| {
                let f = if sorted { t as f64 / n as f64 } else { u() };
                let s = s0 + (s1 - s0) * f;
                let y = (j0 as f64 - 1.0 + (nj as f64 + 2.0) * u()) * e2;
                let z = (k0 as f64 - 1.0 + (nk as f64 + 2.0) * u()) * e3;
                if t % 991 == 0 {
                    [f64::NAN, y, z]
                } else {
                    [s, y, z]
                }
            })
            .collect()
    }

    fn scores(o: &Occupancy, g: &RasterGrid) -> Vec<(u32, u32, u32, u8)> {
        let mut v = Vec::new();
        o.for_each_occupied(0, g.slices(), |i, j, k, sc| v.push((i, j, k, sc)));
        v
    }

    #[test]
    fn owned_mapping_on_any_number_of_workers_equals_one_thread() {
        // More workers than this machine may have cores: the team runs the rest in
        // turn, which also takes the path where a worker finds no run left. (The
        // caller's share of codes handed over late is reached only as the timing
        // falls: a review's stress run under load saw 3–29 k such codes a call, all
        // applied right.)
        let g = grid();
        let id = |p: [f64; 3]| p;
        let len = g.slices() as f64 * g.cell().along;
        let cases = [
            (
                "along the roadway",
                points(&g, 60_000, 1, -0.3, len + 0.3, true),
            ),
            (
                "back along it",
                points(&g, 60_000, 2, len + 0.3, -0.3, true),
            ),
            ("at random", points(&g, 60_000, 3, -0.3, len + 0.3, false)),
            ("in one chunk", points(&g, 30_000, 4, 2.0, 2.5, false)),
            (
                "outside",
                points(&g, 20_000, 5, len + 5.0, len + 9.0, false),
            ),
        ];
        let range = Some(RangeLimits {
            origin: [10.0, 0.0, 1.5],
            min_m: 0.3,
            max_m: 8.0,
        });
        for (what, pts) in &cases {
            for workers in [2, 3, 4] {
                for r in [None, range] {
                    let mut one = Occupancy::new(&g);
                    let mut par = Occupancy::new(&g);
                    par.team.workers(workers);
                    // Twice: the second pass hits blocks that exist.
                    for pass in 0..2 {
                        let a = one.add_points(&id, r, pts);
                        let b = par.map_owned(&id, r, pts, workers);
                        assert_eq!(b, a, "{what}, {workers} workers, pass {pass}");
                        assert_eq!(scores(&par, &g), scores(&one, &g), "{what}, {workers}");
                        assert_eq!(par.occupied_cells(), one.occupied_cells());
                        assert_eq!(par.recount(), one.occupied_cells());
                    }
                }
            }
        }
    }

    #[test]
    fn the_owner_plan_splits_the_sampled_hits_evenly() {
        let g = grid();
        let o = Occupancy::new(&g);
        let id = |p: [f64; 3]| p;
        let len = g.slices() as f64 * g.cell().along;
        let chunks = o.chunks();
        // Points along the roadway, in order: the first half of the runs owns (and
        // falls in) the first half of the chunks.
        let pts = points(&g, PAR_RUN * 16, 7, 0.0, len, true);
        for workers in [2, 3, 5] {
            let plan = OwnerPlan::sample(&o.geo, &o.zones, &id, None, &pts, workers, chunks);
            assert_eq!(plan.first.len(), workers + 1);
            assert_eq!((plan.first[0], plan.first[workers]), (0, chunks));
            assert!(
                plan.first.windows(2).all(|f| f[0] <= f[1]),
                "{:?}",
                plan.first
            );
            let mut runs: Vec<usize> = plan.runs.concat();
            runs.sort_unstable();
            assert_eq!(runs, (0..16).collect::<Vec<_>>(), "every run once");
            for (w, own) in plan.runs.iter().enumerate() {
                // Even shares of the sampled hits: 16 runs in about equal lists.
                let even = 16 / workers;
                assert!(own.len().abs_diff(even) <= 2, "{workers}: {:?}", plan.runs);
                // A run's points fall where its owner's chunks are.
                for &r in own {
                    let s = len * (r as f64 + 0.5) / 16.0;
                    let ci = (s / g.cell().along) as usize / OCC_CHUNK_SLICES as usize;
                    assert!(
                        (plan.first[w].saturating_sub(1)..=plan.first[w + 1]).contains(&ci),
                        "{workers}: run {r} at chunk {ci}, owner {w} has {:?}",
                        plan.first
                    );
                }
            }
        }
        // 40 % of the hits in chunk 0, 60 % in chunk 1: the cut between them leaves the
        // shares nearest half each (not all on the first owner).
        let e = OCC_CHUNK_SLICES as f64 * g.cell().along;
        let mut two = points(&g, PAR_RUN * 4, 9, 0.1 * e, 0.9 * e, false);
        two.extend(points(&g, PAR_RUN * 6, 10, 1.1 * e, 1.9 * e, false));
        let plan = OwnerPlan::sample(&o.geo, &o.zones, &id, None, &two, 2, chunks);
        assert_eq!(plan.first, vec![0, 1, chunks]);
        assert_eq!(plan.runs, vec![vec![0, 1, 2, 3], vec![4, 5, 6, 7, 8, 9]]);
        // No point in the raster: even stretches, runs dealt out in turn.
        let out = points(&g, PAR_RUN * 4, 8, len + 5.0, len + 9.0, false);
        let plan = OwnerPlan::sample(&o.geo, &o.zones, &id, None, &out, 2, chunks);
        assert_eq!(plan.first, vec![0, chunks / 2, chunks]);
        assert_eq!(plan.runs, vec![vec![0, 2], vec![1, 3]]);
    }

    #[test]
    fn splitting_codes_between_two_owners_keeps_every_code_once() {
        // Codes of both owners, a few in no cell, at every batch length.
        let mut x = 99u64;
        let codes: Vec<u64> = (0..BATCH)
            .map(|q| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                match q % 7 {
                    3 => NO_CELL,
                    _ => ((x >> 40) % 20) << 32 | (x & 0x3fff_ffff),
                }
            })
            .collect();
        for n in 0..=BATCH {
            for split in [0, 1, 9, 20, 21] {
                for second in [false, true] {
                    let want = |mine: bool| -> Vec<u64> {
                        codes[..n]
                            .iter()
                            .filter(|&&c| c != NO_CELL && ((c >> 32 >= split) == second) == mine)
                            .map(|&c| {
                                if c >> 32 >= split {
                                    c - (split << 32)
                                } else {
                                    c
                                }
                            })
                            .collect()
                    };
                    // The scalar form, and the one of this CPU's level.
                    for wide in [None, Avx512::new()] {
                        let (mut m, mut t) = ([0; BATCH + 8], [0; BATCH + 8]);
                        let (nm, nt) = match wide {
                            None => split_two_scalar(&codes[..n], split, second, &mut m, &mut t),
                            w => split_two(&codes[..n], split, second, w, &mut m, &mut t),
                        };
                        assert_eq!(m[..nm].to_vec(), want(true), "{n} {split} {second}");
                        assert_eq!(t[..nt].to_vec(), want(false), "{n} {split} {second}");
                    }
                }
            }
        }
    }
}

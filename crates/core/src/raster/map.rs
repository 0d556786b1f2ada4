//! The occupancy of the raster: hit statistics per cell, stored by chainage chunks.
//!
//! Where the machine is working, cells live in dense blocks of 4 × 4 × 4 cells (12 bytes
//! each), found through a flat index over the raster's blocks — no hashing on the hot
//! path, and only blocks the scans reach exist (a roadway surface touches a few percent
//! of them). A chunk of [`CHUNK_SLICES`] slices that the machine has passed is frozen by
//! [`RasterMap::freeze_before`]: 4 bytes per occupied cell (table index, hits, the point
//! rule's verdict, mean δ to 1 cm), its blocks returned to the pool — this is what keeps
//! a kilometre of roadway at 5 cm within a few tens of megabytes. A frozen chunk touched
//! again is thawed.
//!
//! Free-space clearing works on hysteresis: every point adds 1 to its cell's score (up
//! to [`SCORE_MAX`]), every ray seen passing through the cell takes one off; at 0 the
//! cell is free again and its statistics are dropped. A counted cell has at least
//! `min_hits` (default 2) points, so one stray ray never flips it; a cell the machine
//! saw solidly (score 8) needs eight rays through it.

use super::{CellKey, CellStats, RasterGrid};

/// Slices per chunk (the unit of freezing); a multiple of the block edge.
pub const CHUNK_SLICES: u32 = 32;
/// Highest occupancy score.
pub const SCORE_MAX: u8 = 8;
/// Rays of one scan that must pass through a cell before it loses score (1: every ray
/// counts; the score's depth is the hysteresis).
pub const MIN_MISS_RAYS: u32 = 1;

/// Block edge, cells.
const B: u32 = 4;
const BLOCK_CELLS: usize = (B * B * B) as usize;

const LISTED: u8 = 1;
const EXCAVATED: u8 = 2;
/// The upper six bits of `flags` hold the number (mod 64) of the last scan that hit it.
const SCAN_SHIFT: u8 = 2;

/// One dense cell, 12 bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
struct DenseCell {
    hits: u16,
    score: u8,
    flags: u8,
    dmin_mm: i16,
    dmax_mm: i16,
    dsum: f32,
}

type Block = [DenseCell; BLOCK_CELLS];

#[derive(Clone, Debug, Default)]
struct FrozenChunk {
    /// Start of each slice's run in `cells`; `CHUNK_SLICES + 1` entries.
    offsets: Vec<u32>,
    /// `t:16 | hits:5 | excavated:1 | over:1 | under:1 | mean δ in cm, i8`.
    cells: Vec<u32>,
}

/// Memory held by a map, bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct MapMemory {
    /// Dense blocks and the block index.
    pub active_bytes: u64,
    /// Frozen chunks.
    pub frozen_bytes: u64,
    /// Occupied cells in dense blocks.
    pub active_cells: u64,
    /// Occupied cells in frozen chunks.
    pub frozen_cells: u64,
}

/// The occupancy of a [`RasterGrid`].
#[derive(Clone, Debug)]
pub struct RasterMap {
    nj: u32,
    nk: u32,
    slices: u32,
    /// Blocks per axis: along, across, up.
    nb: [u32; 3],
    /// Block slot + 1 for each block position, 0 for none.
    index: Vec<u32>,
    blocks: Vec<Option<Box<Block>>>,
    free: Vec<u32>,
    frozen: Vec<Option<FrozenChunk>>,
    scan: u8,
}

#[inline]
fn to_mm(d: f32) -> i16 {
    // Round half away from zero by hand: `round` is a libm call on baseline x86-64.
    let x = (d * 1000.0).clamp(-32767.0, 32767.0);
    (x + if x >= 0.0 { 0.5 } else { -0.5 }) as i16
}

impl RasterMap {
    /// An empty map over `grid`.
    pub fn new(grid: &RasterGrid) -> RasterMap {
        let (_, nj) = grid.j_range();
        let (_, nk) = grid.k_range();
        let slices = grid.slices();
        let nb = [slices.div_ceil(B), nj.div_ceil(B), nk.div_ceil(B)];
        RasterMap {
            nj,
            nk,
            slices,
            nb,
            index: vec![0; (nb[0] as usize) * (nb[1] as usize) * (nb[2] as usize)],
            blocks: Vec::new(),
            free: Vec::new(),
            frozen: vec![None; slices.div_ceil(CHUNK_SLICES) as usize],
            scan: 0,
        }
    }

    /// Starts a new scan (for the per-scan hit marks of clearing).
    pub fn begin_scan(&mut self) {
        self.scan = (self.scan + 1) & 0x3f;
    }

    #[inline]
    fn split(&self, i: u32, t: u32) -> (usize, usize) {
        let (j, k) = (t / self.nk, t % self.nk);
        let b = ((i / B) * self.nb[1] + j / B) * self.nb[2] + k / B;
        let c = ((i % B) * B + j % B) * B + k % B;
        (b as usize, c as usize)
    }

    fn new_block(&mut self) -> u32 {
        let b = Some(Box::new([DenseCell::default(); BLOCK_CELLS]));
        match self.free.pop() {
            Some(s) => {
                self.blocks[s as usize] = b;
                s
            }
            None => {
                self.blocks.push(b);
                (self.blocks.len() - 1) as u32
            }
        }
    }

    #[inline]
    fn block_mut(&mut self, slot: u32) -> &mut Block {
        // Index entries only ever point at live blocks.
        self.blocks[(slot - 1) as usize]
            .get_or_insert_with(|| Box::new([DenseCell::default(); BLOCK_CELLS]))
    }

    #[inline]
    fn block(&self, slot: u32) -> Option<&Block> {
        self.blocks[(slot - 1) as usize].as_deref()
    }

    /// Records one point of deviation `delta` (m) in slice `i`, table cell `t`.
    #[inline]
    pub fn add(&mut self, grid: &RasterGrid, i: u32, t: u32, delta: f32, excavated: bool) {
        let (j, k) = grid.jk_of(t);
        self.add_jk(grid, i, j, k, delta, excavated)
    }

    /// [`RasterMap::add`] with the table cell given as (j − j0, k − k0): the hot loop
    /// has them already and saves two divisions.
    #[inline]
    pub fn add_jk(
        &mut self,
        grid: &RasterGrid,
        i: u32,
        j: u32,
        k: u32,
        delta: f32,
        excavated: bool,
    ) {
        let b = (((i / B) * self.nb[1] + j / B) * self.nb[2] + k / B) as usize;
        let c = (((i % B) * B + j % B) * B + k % B) as usize;
        let mut slot = self.index[b];
        if slot == 0 {
            self.thaw_chunk(grid, i / CHUNK_SLICES);
            slot = self.index[b];
            if slot == 0 {
                slot = self.new_block() + 1;
                self.index[b] = slot;
            }
        }
        let scan = self.scan;
        let cell = &mut self.block_mut(slot)[c];
        let mm = to_mm(delta);
        if cell.hits == 0 {
            *cell = DenseCell {
                hits: 0,
                score: 0,
                flags: LISTED,
                dmin_mm: mm,
                dmax_mm: mm,
                dsum: 0.0,
            };
        }
        cell.hits = cell.hits.saturating_add(1);
        cell.score = (cell.score + 1).min(SCORE_MAX);
        cell.flags = (cell.flags & (LISTED | EXCAVATED))
            | if excavated { EXCAVATED } else { 0 }
            | (scan << SCAN_SHIFT);
        cell.dmin_mm = cell.dmin_mm.min(mm);
        cell.dmax_mm = cell.dmax_mm.max(mm);
        cell.dsum += delta;
    }

    /// Puts back a cell's statistics as saved (map snapshots): replaces what the cell
    /// held, with the score of its hits.
    pub fn insert_stats(&mut self, grid: &RasterGrid, i: u32, t: u32, stats: &CellStats) {
        if i >= self.slices || t >= self.nj * self.nk || stats.hits == 0 {
            return;
        }
        let (b, c) = self.split(i, t);
        if self.index[b] == 0 {
            self.thaw_chunk(grid, i / CHUNK_SLICES);
            if self.index[b] == 0 {
                let slot = self.new_block() + 1;
                self.index[b] = slot;
            }
        }
        let slot = self.index[b];
        self.block_mut(slot)[c] = DenseCell {
            hits: stats.hits.min(u16::MAX as u32) as u16,
            score: (stats.hits.min(SCORE_MAX as u32)) as u8,
            flags: LISTED
                | if stats.excavated_hits > 0 {
                    EXCAVATED
                } else {
                    0
                },
            dmin_mm: to_mm(stats.delta_min),
            dmax_mm: to_mm(stats.delta_max),
            dsum: stats.delta_sum,
        };
    }

    /// The free-space clearing score of cell (i, t) if it is occupied and dense (`None`
    /// for a free or frozen cell; a frozen cell thaws with the score of its hits). For map
    /// snapshots, with [`RasterMap::set_score`].
    pub fn score(&self, i: u32, t: u32) -> Option<u8> {
        if i >= self.slices || t >= self.nj * self.nk {
            return None;
        }
        let (b, c) = self.split(i, t);
        let slot = self.index[b];
        if slot == 0 {
            return None;
        }
        let cell = &self.block(slot)?[c];
        (cell.hits > 0).then_some(cell.score)
    }

    /// Sets the clearing score (clamped to 1…[`SCORE_MAX`]) of an occupied dense cell
    /// (i, t), as saved in a map snapshot. Returns false (and changes nothing) if the cell
    /// is not occupied and dense.
    pub fn set_score(&mut self, i: u32, t: u32, score: u8) -> bool {
        if i >= self.slices || t >= self.nj * self.nk {
            return false;
        }
        let (b, c) = self.split(i, t);
        let slot = self.index[b];
        if slot == 0 || self.block(slot).is_none_or(|bl| bl[c].hits == 0) {
            return false;
        }
        self.block_mut(slot)[c].score = score.clamp(1, SCORE_MAX);
        true
    }

    /// The highest clearing score ([`SCORE_MAX`]).
    pub fn score_max() -> u8 {
        SCORE_MAX
    }

    /// A scan saw `rays` rays pass through cell (i, t). Returns true if that cleared it.
    /// Cells hit by the current scan are left alone.
    pub fn miss(&mut self, i: u32, t: u32, rays: u32) -> bool {
        if rays < MIN_MISS_RAYS || i >= self.slices {
            return false;
        }
        let (b, c) = self.split(i, t);
        let slot = self.index[b];
        if slot == 0 {
            return false;
        }
        let scan = self.scan;
        let cell = &mut self.block_mut(slot)[c];
        if cell.hits == 0 || cell.flags >> SCAN_SHIFT == scan {
            return false;
        }
        cell.score = cell.score.saturating_sub(rays.min(255) as u8);
        if cell.score == 0 {
            *cell = DenseCell::default();
            return true;
        }
        false
    }

    /// The statistics of cell (i, t), if it is occupied.
    pub fn get(&self, grid: &RasterGrid, i: u32, t: u32) -> Option<CellStats> {
        if i >= self.slices {
            return None;
        }
        let (b, c) = self.split(i, t);
        let slot = self.index[b];
        if let Some(block) = (slot != 0).then(|| self.block(slot)).flatten() {
            let cell = &block[c];
            return (cell.hits > 0).then(|| dense_stats(cell));
        }
        let f = self.frozen.get((i / CHUNK_SLICES) as usize)?.as_ref()?;
        let s = (i % CHUNK_SLICES) as usize;
        f.cells[f.offsets[s] as usize..f.offsets[s + 1] as usize]
            .iter()
            .find(|c| *c & 0xffff == t)
            .map(|c| frozen_stats(*c, grid.section_cell_at(t)))
    }

    /// Calls `f(i, t, cell)` for every occupied dense cell in slices `[from, to)`.
    fn for_dense(&self, from: u32, to: u32, mut f: impl FnMut(u32, u32, &DenseCell)) {
        let to = to.min(self.slices);
        for bi in from / B..to.div_ceil(B) {
            for bj in 0..self.nb[1] {
                for bk in 0..self.nb[2] {
                    let slot = self.index[((bi * self.nb[1] + bj) * self.nb[2] + bk) as usize];
                    if slot == 0 {
                        continue;
                    }
                    let Some(block) = self.block(slot) else {
                        continue;
                    };
                    for (c, cell) in block.iter().enumerate() {
                        if cell.hits == 0 {
                            continue;
                        }
                        let c = c as u32;
                        let (i, j, k) =
                            (bi * B + c / (B * B), bj * B + (c / B) % B, bk * B + c % B);
                        if i >= from && i < to && j < self.nj && k < self.nk {
                            f(i, j * self.nk + k, cell);
                        }
                    }
                }
            }
        }
    }

    /// Every occupied cell with its statistics, in (slice, table index) order.
    pub fn occupied(&self, grid: &RasterGrid) -> Vec<(u32, u32, CellStats)> {
        self.occupied_between(grid, 0, self.slices)
    }

    /// Every occupied cell in slices `[from, to)`, in (slice, table index) order.
    pub fn occupied_between(
        &self,
        grid: &RasterGrid,
        from: u32,
        to: u32,
    ) -> Vec<(u32, u32, CellStats)> {
        let to = to.min(self.slices);
        let mut out = Vec::new();
        if from >= to {
            return out;
        }
        self.for_dense(from, to, |i, t, c| out.push((i, t, dense_stats(c))));
        for ci in from / CHUNK_SLICES..to.div_ceil(CHUNK_SLICES) {
            let Some(Some(f)) = self.frozen.get(ci as usize) else {
                continue;
            };
            let base = ci * CHUNK_SLICES;
            for s in 0..CHUNK_SLICES {
                let i = base + s;
                if i < from || i >= to {
                    continue;
                }
                for c in
                    &f.cells[f.offsets[s as usize] as usize..f.offsets[s as usize + 1] as usize]
                {
                    let t = c & 0xffff;
                    out.push((i, t, frozen_stats(*c, grid.section_cell_at(t))));
                }
            }
        }
        out.sort_unstable_by_key(|(i, t, _)| ((*i as u64) << 32) | *t as u64);
        out
    }

    /// Occupied cells of dense blocks within slices `[from, to)`, as (slice, t).
    pub fn active_cells_between(&self, from: u32, to: u32) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        self.for_dense(from, to, |i, t, _| out.push((i, t)));
        out
    }

    /// Compacts every chunk that lies wholly before slice `i` (the machine has passed
    /// it) into frozen form and returns its blocks to the pool. Sections too large to
    /// address in 16 bits stay dense.
    pub fn freeze_before(&mut self, grid: &RasterGrid, i: u32) {
        if self.nj * self.nk > 1 << 16 {
            return;
        }
        let last = (i / CHUNK_SLICES).min(self.frozen.len() as u32);
        for ci in 0..last {
            let (from, to) = (ci * CHUNK_SLICES, (ci + 1) * CHUNK_SLICES);
            let mut cells = Vec::new();
            self.for_dense(from, to, |i, t, c| cells.push((i, t, *c)));
            if cells.is_empty() {
                continue;
            }
            cells.sort_unstable_by_key(|(i, t, _)| ((*i as u64) << 32) | *t as u64);
            if self.frozen[ci as usize]
                .as_ref()
                .is_some_and(|f| !f.cells.is_empty())
            {
                // Cells of this chunk froze before and some were thawed since (rare: a
                // machine that reversed): put them all back dense, then freeze the whole.
                self.thaw_chunk(grid, ci);
                cells.clear();
                self.for_dense(from, to, |i, t, c| cells.push((i, t, *c)));
                cells.sort_unstable_by_key(|(i, t, _)| ((*i as u64) << 32) | *t as u64);
            }
            let mut f = self.frozen[ci as usize].take().unwrap_or_default();
            f.cells.clear();
            f.offsets.clear();
            let mut k = 0;
            for s in from..to {
                f.offsets.push(f.cells.len() as u32);
                while k < cells.len() && cells[k].0 == s {
                    let (_, t, c) = cells[k];
                    f.cells.push(pack_frozen(t, &c, grid));
                    k += 1;
                }
            }
            f.offsets.push(f.cells.len() as u32);
            self.frozen[ci as usize] = Some(f);
            // Return the chunk's blocks.
            for bi in from / B..to.div_ceil(B).min(self.nb[0]) {
                for bj in 0..self.nb[1] {
                    for bk in 0..self.nb[2] {
                        let at = ((bi * self.nb[1] + bj) * self.nb[2] + bk) as usize;
                        if self.index[at] != 0 {
                            let slot = self.index[at] - 1;
                            self.blocks[slot as usize] = None;
                            self.free.push(slot);
                            self.index[at] = 0;
                        }
                    }
                }
            }
        }
    }

    fn thaw_chunk(&mut self, grid: &RasterGrid, ci: u32) {
        let Some(Some(f)) = self.frozen.get_mut(ci as usize).map(Option::take) else {
            return;
        };
        let base = ci * CHUNK_SLICES;
        for s in 0..CHUNK_SLICES {
            for &c in &f.cells[f.offsets[s as usize] as usize..f.offsets[s as usize + 1] as usize] {
                let t = c & 0xffff;
                let st = frozen_stats(c, grid.section_cell_at(t));
                let (b, cc) = self.split(base + s, t);
                if self.index[b] == 0 {
                    let slot = self.new_block() + 1;
                    self.index[b] = slot;
                }
                let slot = self.index[b];
                self.block_mut(slot)[cc] = DenseCell {
                    hits: st.hits as u16,
                    score: (st.hits as u8).min(SCORE_MAX),
                    flags: LISTED | if st.excavated_hits > 0 { EXCAVATED } else { 0 },
                    dmin_mm: to_mm(st.delta_min),
                    dmax_mm: to_mm(st.delta_max),
                    dsum: st.delta_sum,
                };
            }
        }
    }

    /// Memory held, by kind.
    pub fn memory(&self) -> MapMemory {
        let mut m = MapMemory {
            active_bytes: (self.index.capacity() * 4
                + self.blocks.capacity() * 8
                + self.blocks.iter().flatten().count() * std::mem::size_of::<Block>()
                + self.free.capacity() * 4) as u64,
            ..MapMemory::default()
        };
        self.for_dense(0, self.slices, |_, _, _| m.active_cells += 1);
        for f in self.frozen.iter().flatten() {
            m.frozen_bytes += ((f.cells.capacity() + f.offsets.capacity()) * 4) as u64;
            m.frozen_cells += f.cells.len() as u64;
        }
        m.frozen_bytes +=
            (self.frozen.capacity() * std::mem::size_of::<Option<FrozenChunk>>()) as u64;
        m
    }

    /// Bytes held by the dense blocks alone (without the block index).
    pub fn block_bytes(&self) -> u64 {
        (self.blocks.iter().flatten().count() * std::mem::size_of::<Block>()) as u64
    }

    /// True if nothing was ever added (cheap; cleared cells still count as added).
    pub fn is_empty_fast(&self) -> bool {
        self.blocks.is_empty() && self.frozen.iter().all(Option::is_none)
    }

    /// True if any block of slice `i`'s block row exists or its chunk is frozen: the map
    /// has seen the roadway there.
    pub fn slice_observed(&self, i: u32) -> bool {
        if i >= self.slices {
            return false;
        }
        if matches!(self.frozen.get((i / CHUNK_SLICES) as usize), Some(Some(_))) {
            return true;
        }
        let bi = i / B;
        let row = (bi * self.nb[1] * self.nb[2]) as usize;
        self.index[row..row + (self.nb[1] * self.nb[2]) as usize]
            .iter()
            .any(|s| *s != 0)
    }

    /// Number of occupied cells.
    pub fn len(&self) -> usize {
        let m = self.memory();
        (m.active_cells + m.frozen_cells) as usize
    }

    /// True if no cell is occupied.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Slices per chunk ([`CHUNK_SLICES`]).
    pub fn chunk_slices() -> u32 {
        CHUNK_SLICES
    }

    /// The cell key of (slice, t).
    pub fn key(grid: &RasterGrid, i: u32, t: u32) -> CellKey {
        grid.unpack(((i as u64) << 32) | t as u64)
    }
}

fn pack_frozen(t: u32, c: &DenseCell, grid: &RasterGrid) -> u32 {
    let sc = grid.section_cell_at(t);
    let st = dense_stats(c);
    let over = st.delta_max > sc.band_over_m;
    let under = st.delta_min < -sc.band_under_m;
    let mean_cm = (st.delta_mean() * 100.0).round().clamp(-127.0, 127.0) as i8;
    t | (c.hits.min(31) as u32) << 16
        | ((c.flags & EXCAVATED != 0) as u32) << 21
        | (over as u32) << 22
        | (under as u32) << 23
        | (mean_cm as u8 as u32) << 24
}

fn dense_stats(c: &DenseCell) -> CellStats {
    CellStats {
        hits: c.hits as u32,
        excavated_hits: (c.flags & EXCAVATED != 0) as u32,
        delta_min: c.dmin_mm as f32 / 1000.0,
        delta_max: c.dmax_mm as f32 / 1000.0,
        delta_sum: c.dsum,
    }
}

fn frozen_stats(c: u32, sc: &super::SectionCell) -> CellStats {
    let hits = (c >> 16) & 31;
    let mean = ((c >> 24) as u8 as i8) as f32 / 100.0;
    let over = c & (1 << 22) != 0;
    let under = c & (1 << 23) != 0;
    // Keep the point rule's verdict: extremes just past the band when it fired, else
    // the mean (clamped inside the band).
    let delta_max = if over {
        mean.max(sc.band_over_m + 0.001)
    } else {
        mean.min(sc.band_over_m)
    };
    let delta_min = if under {
        mean.min(-sc.band_under_m - 0.001)
    } else {
        mean.max(-sc.band_under_m)
    };
    CellStats {
        hits,
        excavated_hits: (c >> 21) & 1,
        delta_min,
        delta_max,
        delta_sum: mean * hits as f32,
    }
}

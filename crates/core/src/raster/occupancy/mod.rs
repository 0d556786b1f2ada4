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

use super::team::Team;
use super::RasterGrid;

mod chunk;
mod clear;
mod generations;
mod kernel;
mod located;
#[allow(unsafe_code)] // the AVX-512 compress of `split_two_avx512`
mod parallel;
#[cfg(test)]
mod tests;

use chunk::{bump, cell_in_block, drop_one, get_score, Block, Chunk};
pub(super) use kernel::low_u32;
use kernel::{apply_codes, map_batches, Geo, SectionBands, BATCH, NO_CELL};
pub use kernel::{HitCounts, RangeLimits, ToStation, Xyz};
pub use located::Located;
pub use parallel::PAR_MIN_POINTS;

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
    /// What locating a point needs of its section cell, by table index.
    bands: SectionBands,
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
    /// Per chunk, when it last changed.
    gens: generations::Generations,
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
            bands: SectionBands::of(grid),
            chunks: vec![Chunk::default(); slices.div_ceil(OCC_CHUNK_SLICES) as usize],
            occupied: 0,
            counted: true,
            staged: Vec::new(),
            marks: vec![Vec::new(); slices.div_ceil(OCC_CHUNK_SLICES) as usize],
            marked: Vec::new(),
            team: Team::default(),
            gens: generations::Generations::new(slices.div_ceil(OCC_CHUNK_SLICES) as usize),
        }
    }

    /// When chunk `ci` last changed: a number that every call changing its scores or
    /// points raises (0: never changed). Equal numbers, equal contents.
    pub fn chunk_generation(&self, ci: usize) -> u64 {
        self.gens.of(ci)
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
    fn locate_cell(&self, i: u32, j: u32, k: u32) -> Option<(usize, u32, u32)> {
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
        let Some((ci, pos, c)) = self.locate_cell(i, j, k) else {
            return false;
        };
        let positions = self.geo.positions;
        let g = self.gens.next();
        self.gens.touch(ci, g);
        let ch = &mut self.chunks[ci];
        let new = bump(ch.block_mut_or_new(pos, positions), c);
        self.occupied += new as u64;
        new
    }

    /// One scan saw through cell (i, j − j0, k − k0). Returns true if that freed it.
    pub fn miss(&mut self, i: u32, j: u32, k: u32) -> bool {
        self.settle();
        let Some((ci, pos, c)) = self.locate_cell(i, j, k) else {
            return false;
        };
        let g = self.gens.next();
        self.gens.touch(ci, g);
        let ch = &mut self.chunks[ci];
        let freed = ch.block_mut(pos).is_some_and(|b| drop_one(b, c));
        self.occupied -= freed as u64;
        freed
    }

    /// The score of cell (i, j − j0, k − k0); 0 is free.
    pub fn score(&self, i: u32, j: u32, k: u32) -> u8 {
        self.locate_cell(i, j, k)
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
        self.chunks.iter().map(Chunk::bytes).sum::<u64>()
            + self.zones.capacity() as u64
            + self.bands.bytes() as u64
    }

    /// Gives back the spare capacity of the block pools (after a scan: the next
    /// growth of a pool copies it, a few kB).
    pub fn shrink(&mut self) {
        for c in &mut self.chunks {
            if c.blocks.capacity() > c.blocks.len() {
                c.blocks.shrink_to_fit();
            }
            if c.stats.capacity() > c.stats.len() {
                c.stats.shrink_to_fit();
            }
        }
    }

    /// Calls `f(i, j − j0, k − k0, score)` for every occupied cell of slices
    /// `[from, to)`, chunk by chunk (not in key order).
    pub fn for_each_occupied(&self, from: u32, to: u32, mut f: impl FnMut(u32, u32, u32, u8)) {
        self.for_each_cell(from, to, |i, j, k, score, _| f(i, j, k, score));
    }

    /// The cell's (i, j, k) in raster indices from table-relative ones.
    pub fn key(&self, i: u32, j: u32, k: u32) -> crate::raster::CellKey {
        crate::raster::CellKey {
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
        self.gens.touch_all();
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
            #[inline(always)]
            |codes, _, _| {
                new += apply_codes(chunks, codes, g.positions);
            },
        );
        counts.new_cells = new;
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
        zone: crate::raster::Zone,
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
            |codes, table, _| {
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
            |codes, _, _| {
                staged.extend(codes.iter().filter(|&&c| c != NO_CELL));
            },
        );
        counts.in_raster = counts.per_zone.iter().sum();
        let staged = std::mem::take(&mut self.staged);
        self.mark_codes(staged.iter().copied());
        self.staged = staged;
        counts
    }

    /// Applies the hits of [`Occupancy::stage_points`]; returns the cells that were free.
    pub fn commit_staged(&mut self) -> u64 {
        self.begin_bulk();
        self.gens.touch_all();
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
}

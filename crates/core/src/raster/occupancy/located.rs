//! Mapping a scan in two steps, as the map engine does: *locate* its points (cell code,
//! section-table entry and the point's [`PointMark`]) while the scan is read, then —
//! once the scan checks have accepted it and clearing has run — *commit* them: every
//! point adds [`super::OCC_HIT`] to its cell's score and its mark to the cell's
//! [`CellPoints`].

use super::kernel::{map_batches, BATCH, NO_CELL};
use super::{HitCounts, Occupancy, RangeLimits, ToStation, Xyz, OCC_CHUNK_SLICES};
use crate::raster::{CellPoints, PointMark, RasterGrid};

/// A point of a scan located in the raster.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Located {
    /// Chunk « 32 | block position « 6 | cell in block.
    code: u64,
    /// Section-table index of the cell (see [`RasterGrid::table_index`]).
    t: u32,
    /// What the point adds to its cell.
    mark: PointMark,
}

impl Located {
    /// The cell's slice along the chainage.
    #[inline]
    pub fn slice(&self) -> u32 {
        (self.code >> 32) as u32 * OCC_CHUNK_SLICES + ((self.code >> 2) & 15) as u32
    }
    /// The cell's section-table index.
    #[inline]
    pub fn table(&self) -> u32 {
        self.t
    }
    /// Adds the point to its cell in `ch` (its own chunk): the score's hit and the
    /// mark; true if the cell was free.
    #[inline]
    fn apply(&self, ch: &mut super::chunk::Chunk, positions: u32) -> bool {
        let c = (self.code & 63) as usize;
        let (block, stats) = ch.cells_mut_or_new(((self.code >> 6) & 0x3ff_ffff) as u32, positions);
        stats[c] = stats[c].with_point(self.mark);
        super::chunk::bump(block, c as u32)
    }

    /// The point's deviation δ from the outline, m (to the sums' unit).
    #[inline]
    pub fn delta_m(&self, grid: &RasterGrid) -> f64 {
        let centre = grid.section_cell_at(self.t).delta;
        CellPoints::default()
            .with_point(self.mark)
            .mean_delta_m(centre)
    }
}

impl Occupancy {
    /// Locates `pts` (`station` carries a point of the input frame to (chainage, y, z);
    /// `range` drops returns outside the limits): appends every point that lands in the
    /// raster to `out`, with its δ from the grid's field; no score changes. Counts the
    /// points within `near_band_m` of the outline (|δ| ≤ it) on the way, for the scan
    /// checks. `grid` must be the layer's own.
    pub fn locate<P: Xyz>(
        &self,
        grid: &RasterGrid,
        station: &impl ToStation,
        range: Option<RangeLimits>,
        pts: &[P],
        near_band_m: f32,
        out: &mut Vec<Located>,
    ) -> HitCounts {
        let (g, zones) = (self.geo, &self.zones);
        let (field, bands) = (grid.field(), &self.bands);
        let mut counts = HitCounts::default();
        let mut near = 0u64;
        out.reserve(pts.len());
        map_batches(
            &g,
            zones,
            station,
            range.as_ref(),
            pts,
            &mut counts,
            #[inline(always)]
            |codes, table, st| {
                // Lane by lane first (compiled at the vector level with the codes, see
                // `map_batches`): δ, then the mark against the cell's band; the lanes
                // that found no cell are computed and dropped.
                let mut deltas = [0f32; BATCH];
                field.sample_lanes(&st[1], &st[2], &mut deltas);
                let mut marks = [PointMark::default(); BATCH];
                bands.marks(table, &deltas, &mut marks);
                near += codes
                    .iter()
                    .zip(&deltas)
                    .map(|(&c, d)| ((c != NO_CELL) & (d.abs() <= near_band_m)) as u64)
                    .sum::<u64>();
                out.extend(
                    codes
                        .iter()
                        .zip(table)
                        .zip(marks)
                        .filter(|((c, _), _)| **c != NO_CELL)
                        .map(|((&code, &t), mark)| Located { code, t, mark }),
                );
            },
        );
        counts.in_raster = counts.per_zone.iter().sum();
        counts.near_outline = near;
        counts
    }

    /// Raises the generation of the chunks `located` falls in (see `generations.rs`).
    fn touch_located(&mut self, located: &[Located]) {
        let g = self.gens.next();
        for l in located {
            self.gens.touch((l.code >> 32) as usize, g);
        }
    }

    /// Marks the cells of `located` that are occupied now, so that [`Occupancy::clear`]
    /// leaves them alone (a cell a scan hits is not seen through by it); replaces any
    /// earlier marks.
    pub fn stage(&mut self, located: &[Located]) {
        self.unmark();
        self.stage_more(located);
    }

    /// [`Occupancy::stage`] without dropping the marks before (a scan committed piece by
    /// piece marks each piece after committing it).
    pub fn stage_more(&mut self, located: &[Located]) {
        self.mark_codes(located.iter().map(|l| l.code));
    }

    /// Marks the cells of `codes` that are occupied now (only those can be cleared:
    /// blocks that exist), for [`Occupancy::clear`] to leave alone.
    pub(super) fn mark_codes(&mut self, codes: impl Iterator<Item = u64>) {
        for code in codes {
            let ci = (code >> 32) as usize;
            let (Some(ch), Some(m)) = (self.chunks.get(ci), self.marks.get_mut(ci)) else {
                continue;
            };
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
    }

    /// Applies `located`: scores and points, in their order. Leaves the marks of
    /// [`Occupancy::stage`] as they are (a scan committed piece by piece keeps the
    /// marks of its earlier pieces until its clearing has run). Returns the cells that
    /// were free.
    pub fn commit(&mut self, located: &[Located]) -> u64 {
        self.begin_bulk();
        self.touch_located(located);
        let positions = self.geo.positions;
        let mut new = 0u64;
        for l in located {
            if let Some(ch) = self.chunks.get_mut((l.code >> 32) as usize) {
                new += l.apply(ch, positions) as u64;
            }
        }
        self.end_bulk(new, 0);
        new
    }

    /// [`Occupancy::commit`] on up to `threads` threads: chunk n belongs to worker
    /// n mod workers (a scan's hits spread over neighbouring chunks, so the shares come
    /// out even), and every worker applies the points of its own chunks in their order —
    /// the same scores and points words as on one thread, to the bit. Below
    /// [`super::PAR_MIN_POINTS`] points one thread does it.
    pub fn commit_par(&mut self, located: &[Located], threads: usize) -> u64 {
        let workers = match threads > 1 && located.len() >= super::PAR_MIN_POINTS {
            true => self.team.workers(threads),
            false => 1,
        };
        if workers <= 1 {
            return self.commit(located);
        }
        self.begin_bulk();
        self.touch_located(located);
        let team = self.team.clone();
        let positions = self.geo.positions;
        let mut sets: Vec<Vec<&mut super::chunk::Chunk>> =
            (0..workers).map(|_| Vec::new()).collect();
        for (ci, ch) in self.chunks.iter_mut().enumerate() {
            sets[ci % workers].push(ch);
        }
        let sets: Vec<std::sync::Mutex<Vec<&mut super::chunk::Chunk>>> =
            sets.into_iter().map(std::sync::Mutex::new).collect();
        let news = team.run(workers, |w| {
            // Each worker locks its own set once: never contended.
            let mut set = sets[w]
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let mut new = 0u64;
            for l in located {
                let ci = (l.code >> 32) as usize;
                if ci % workers != w {
                    continue;
                }
                if let Some(ch) = set.get_mut(ci / workers) {
                    new += l.apply(ch, positions) as u64;
                }
            }
            new
        });
        drop(sets);
        let new = news.iter().sum();
        self.end_bulk(new, 0);
        new
    }

    /// Drops the marks of [`Occupancy::stage`].
    pub fn unstage(&mut self) {
        self.unmark();
    }

    /// Calls `f(i, j − j0, k − k0, score, points)` for every occupied cell of slices
    /// `[from, to)`, chunk by chunk (not in key order).
    pub fn for_each_cell(
        &self,
        from: u32,
        to: u32,
        mut f: impl FnMut(u32, u32, u32, u8, CellPoints),
    ) {
        let to = to.min(self.slices);
        if from >= to {
            return;
        }
        for ci in from / OCC_CHUNK_SLICES..to.div_ceil(OCC_CHUNK_SLICES) {
            let ch = &self.chunks[ci as usize];
            let i0 = ci * OCC_CHUNK_SLICES;
            ch.for_blocks(|pos, id| {
                let (jb, kb) = (pos / self.geo.nbk, pos % self.geo.nbk);
                let stats = &ch.stats[id];
                super::chunk::for_nonzero(&ch.blocks[id], |c, s| {
                    let (i, j, k) = (i0 + (c >> 2), jb * 2 + ((c >> 1) & 1), kb * 2 + (c & 1));
                    if i >= from && i < to && j < self.nj && k < self.nk {
                        f(i, j, k, s, stats[c as usize]);
                    }
                });
            });
        }
    }

    /// The score and points of cell (i, j − j0, k − k0).
    pub fn cell(&self, i: u32, j: u32, k: u32) -> (u8, CellPoints) {
        let Some((ci, pos, c)) = self.locate_cell(i, j, k) else {
            return (0, CellPoints::default());
        };
        let ch = &self.chunks[ci];
        match ch.block_id(pos) {
            Some(id) => (
                super::chunk::get_score(&ch.blocks[id], c),
                ch.stats[id][c as usize],
            ),
            None => (0, CellPoints::default()),
        }
    }

    /// Puts back a cell as a map snapshot saved it: score (1…[`super::OCC_SCORE_MAX`])
    /// and points. False (and nothing changed) outside the raster or for score 0.
    pub fn restore(&mut self, i: u32, j: u32, k: u32, score: u8, points: CellPoints) -> bool {
        let Some((ci, pos, c)) = self.locate_cell(i, j, k) else {
            return false;
        };
        if score == 0 || score > super::OCC_SCORE_MAX {
            return false;
        }
        self.settle();
        let g = self.gens.next();
        self.gens.touch(ci, g);
        let positions = self.geo.positions;
        let (block, stats) = self.chunks[ci].cells_mut_or_new(pos, positions);
        let was = super::chunk::get_score(block, c);
        super::chunk::set_score(block, c, score);
        stats[c as usize] = points;
        self.occupied += (was == 0) as u64;
        true
    }
}

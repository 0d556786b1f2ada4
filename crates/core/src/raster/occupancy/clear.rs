//! Free-space clearing of the occupancy layer: the cells a scan saw through lose score.

use super::chunk::{drop_by, for_nonzero, Chunk, OVERFLOW};
use super::{Occupancy, OCC_CHUNK_SLICES, OCC_MISS, OCC_SCORE_MAX};
use crate::raster::{CellPoints, RangeImage, RasterGrid, ThroughBound, ThroughRays};

impl Occupancy {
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
        self.gens.touch_range(lo as usize, hi as usize);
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
                    crate::raster::isa::run(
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
                        freed += crate::raster::isa::run(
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

    pub(super) fn chunk_span(&self, s: f64, reach: f64, e1: f64) -> (u32, u32) {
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

pub(super) struct ClearCtx {
    pub(super) cell: [f64; 3],
    pub(super) j0: i32,
    pub(super) k0: i32,
    pub(super) nj: u32,
    pub(super) nk: u32,
    pub(super) nbk: u32,
    pub(super) half_min: f64,
    pub(super) half_diag: f64,
    /// How far a cell centre of a block lies from the block's axis, m.
    pub(super) block_spread: f64,
    pub(super) noise_m: f64,
    pub(super) reach2: f64,
    pub(super) origin: [f64; 3],
}

/// The staged cells of chunk `ci` (see [`Occupancy::stage_points`]).
pub(super) fn mark_of(marks: &[Vec<u64>], ci: u32) -> &[u64] {
    marks.get(ci as usize).map_or(&[], |m| m.as_slice())
}

#[inline(always)]
pub(super) fn clear_chunk(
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
        stats,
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
        let r_mid = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
        let r = r_mid - half_len;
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
        // cannot be seen through or blocked), and of those which a kept ray may pass
        // through: most cells near rays are on the surface, where the rays end.
        let near_r = x.half_diag + x.block_spread + 1.5 * sag;
        let through = ThroughBound::for_cells(
            x.half_min,
            x.half_diag,
            x.noise_m,
            x.block_spread + 1.5 * sag,
            r_mid + half_len,
        );
        let mut listed = ThroughRays::default();
        let slices =
            image.points_seen_through(a, b, near_r, &through, &mut listed, OCC_CHUNK_SLICES);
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
            // No listed ray through the cell: the test would find none either.
            if !listed.may_pass(c >> 2, v, x.half_min, x.half_diag, x.noise_m) {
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
                    // The cell's points leave with it.
                    if let Some(cell) = stats.get_mut(id).and_then(|s| s.get_mut(c)) {
                        *cell = CellPoints::default();
                    }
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

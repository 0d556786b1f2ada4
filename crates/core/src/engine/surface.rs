//! The as-built surface of every unrolled column (chainage slice × outline-length bin).
//!
//! The estimator (docs/surface.md): the counted cells of a column (score ≥ the counted
//! score, behind the face) are grouped by the δ of their centres — cells whose centres
//! lie within 1.5 cell edges of each other belong to one surface — and the group holding
//! the most points is the surface (a cable or a stray blob in front of the wall holds
//! fewer). Occupied cells just beside the group that did not reach the counted score are
//! taken in too: they hold the tails of the surface's noise, and leaving them out would
//! bias the surface the way the innermost cell's mean did. The surface's δ is the mean
//! of all the points of those cells, so noise averages out instead of being halved.

use crate::raster::UNIT_M;

/// One column of the unrolled map, with the as-built surface there.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Column {
    /// Slice index along the chainage.
    pub i: i32,
    /// Outline length bin.
    pub u_bin: u32,
    /// Deviation of the as-built surface (mean δ of its points), m.
    pub delta: f64,
    /// Points the surface's mean is taken over.
    pub points: u32,
    /// Tolerance band below, m.
    pub band_under_m: f64,
    /// Tolerance band above, m.
    pub band_over_m: f64,
    /// Surface area the column stands for, m².
    pub area_m2: f64,
}

/// The column (slice `i`, outline bin `u`) of `map` with the as-built surface at
/// deviation `delta` (m) over `points` points: its tolerance bands and its area.
pub(super) fn column_at(
    map: &super::RoadwayMap,
    i: u32,
    u: u32,
    delta: f64,
    points: u32,
) -> Column {
    let s = (i as f64 + 0.5) * map.grid.cell().along;
    let kappa = map.design.alignment.curvature_at(s);
    let band = bands(map, u);
    make(map, (i, u), (delta, points), band, kappa)
}

/// The columns of a run of slices from `first` given as whole millimetres, `u_bins` a
/// slice ([`UNSEEN_MM`]: none), appended to `out` — [`column_at`] of each, with the bands
/// looked up once per bin and the curvature once per slice (a 1 km map is 6 M columns).
pub(super) fn columns_of_mm(
    map: &super::RoadwayMap,
    first: u32,
    mm: &[i16],
    out: &mut Vec<Column>,
) {
    let nu = map.grid.u_bins() as usize;
    let along = map.grid.cell().along;
    let band: Vec<(f64, f64)> = (0..nu as u32).map(|u| bands(map, u)).collect();
    for (k, row) in mm.chunks(nu).enumerate() {
        let i = first + k as u32;
        let kappa = map.design.alignment.curvature_at((i as f64 + 0.5) * along);
        for (u, &v) in row.iter().enumerate() {
            if v != UNSEEN_MM {
                out.push(make(
                    map,
                    (i, u as u32),
                    (f64::from(v) * 1e-3, 0),
                    band[u],
                    kappa,
                ));
            }
        }
    }
}

/// The tolerance bands (under, over) of outline bin `u`.
fn bands(map: &super::RoadwayMap, u: u32) -> (f64, f64) {
    let g = &map.grid;
    g.column_cells(u)
        .first()
        .map(|&t| g.section_cell_at(t))
        .map_or((0.0, 0.0), |s| {
            (s.band_under_m as f64, s.band_over_m as f64)
        })
}

fn make(
    map: &super::RoadwayMap,
    (i, u): (u32, u32),
    (delta, points): (f64, u32),
    (band_under_m, band_over_m): (f64, f64),
    kappa: f64,
) -> Column {
    let stretch = 1.0 - kappa * map.foot.get(u as usize).map_or(0.0, |f| f[0]);
    Column {
        i: i as i32,
        u_bin: u,
        delta,
        points,
        band_under_m,
        band_over_m,
        area_m2: map.grid.u_bin_m() * map.grid.cell().along * stretch,
    }
}

/// A column's δ in whole millimetres where it is sent as a number (the page's map, the
/// published surface): [`UNSEEN_MM`] marks a column no scan has seen.
pub const UNSEEN_MM: i16 = i16::MIN;

/// δ (m) as whole millimetres, within ±32.767 m; `None` for a δ that is not finite.
pub fn delta_mm(delta_m: f64) -> Option<i16> {
    delta_m
        .is_finite()
        .then(|| (delta_m * 1000.0).round().clamp(-32767.0, 32767.0) as i16)
}

/// One occupied cell as the surface estimator sees it.
#[derive(Clone, Copy)]
struct Entry {
    /// (slice, rank of the table cell): in the order (slice, bin, δ of the centre).
    key: u64,
    column: u64,
    delta_c: f32,
    counted: bool,
    points: u32,
    sum: i64,
}

/// The columns of slices `[from, to)` of `map` that hold a counted, excavated cell,
/// sorted by (slice, bin).
pub(super) fn columns(map: &super::RoadwayMap, from: u32, to: u32) -> Vec<Column> {
    let (grid, occ) = (&map.grid, &map.occ);
    let (min_score, face_limit) = (map.config.min_score(), map.face_limit());
    let nk = grid.k_range().1;
    let mut cells = Vec::new();
    occ.for_each_cell(from, to, |i, j, k, score, pts| {
        if i >= face_limit {
            return;
        }
        cells.push(entry(grid, i, j * nk + k, score >= min_score, pts));
    });
    // One integer key: (slice, bin, δ of the centre, index) — the order the surface is
    // found in (cells of equal δ are summed alike in any order).
    cells.sort_unstable_by_key(|e| e.key);
    let cell = grid.cell();
    let gap = 1.5 * cell.across.max(cell.up) as f32;
    let mut out = Vec::new();
    let mut at = 0;
    while at < cells.len() {
        let col = cells[at].column;
        let end = at + cells[at..].partition_point(|e| e.column == col);
        if let Some(c) = surface(&cells[at..end], gap) {
            let (i, u) = ((col >> 32) as u32, (col & 0xffff_ffff) as u32);
            out.push(column_at(map, i, u, c.0, c.1));
        }
        at = end;
    }
    out
}

/// The as-built δ of single columns of a map, looked up cell by cell (the scan checks
/// ask for a sample of columns), with one buffer for all of them.
#[derive(Default)]
pub(super) struct SurfaceProbe {
    cells: Vec<Entry>,
}

impl SurfaceProbe {
    /// The as-built δ of column (slice `i`, outline bin `u`) of `map`, if it has one.
    pub fn at(&mut self, map: &super::RoadwayMap, i: u32, u: u32) -> Option<f64> {
        if i >= map.face_limit() {
            return None;
        }
        let (grid, occ) = (&map.grid, &map.occ);
        let min_score = map.config.min_score();
        // In order of δ already: no sort (ties are summed alike in any order).
        self.cells.clear();
        self.cells
            .extend(grid.column_cells_by_delta(u).iter().filter_map(|&t| {
                let (j, k) = grid.jk_of(t);
                let (score, pts) = occ.cell(i, j, k);
                (score > 0).then(|| entry(grid, i, t, score >= min_score, pts))
            }));
        let cell = grid.cell();
        surface(&self.cells, 1.5 * cell.across.max(cell.up) as f32).map(|s| s.0)
    }
}

fn entry(
    grid: &crate::raster::RasterGrid,
    i: u32,
    t: u32,
    counted: bool,
    pts: crate::raster::CellPoints,
) -> Entry {
    let sc = grid.section_cell_at(t);
    Entry {
        key: ((i as u64) << 32) | grid.rank_of(t) as u64,
        column: ((i as u64) << 32) | sc.u_bin as u64,
        delta_c: sc.delta,
        counted,
        points: pts.points(),
        sum: pts.points() as i64 * (sc.delta as f64 / UNIT_M).round() as i64
            + pts.offset_sum() as i64,
    }
}

/// The surface of one column's cells (sorted by centre δ): its δ and points.
fn surface(cells: &[Entry], gap: f32) -> Option<(f64, u32)> {
    // Groups of counted cells whose centres follow each other within `gap`.
    let mut best: Option<(usize, usize, u32)> = None;
    let mut start: Option<usize> = None;
    let mut last = 0usize;
    let mut pts = 0u32;
    let close = |best: &mut Option<(usize, usize, u32)>, s: usize, e: usize, n: u32| {
        // Most points; between equals the innermost (first) group.
        if best.is_none_or(|b| n > b.2) {
            *best = Some((s, e, n));
        }
    };
    for (n, c) in cells.iter().enumerate().filter(|(_, c)| c.counted) {
        match start {
            Some(_) if c.delta_c - cells[last].delta_c <= gap => pts += c.points,
            Some(s) => {
                close(&mut best, s, last, pts);
                start = Some(n);
                pts = c.points;
            }
            None => {
                start = Some(n);
                pts = c.points;
            }
        }
        last = n;
    }
    if let Some(s) = start {
        close(&mut best, s, last, pts);
    }
    let (s, e, _) = best?;
    let group = &cells[s..=e];
    let (gn, gsum) = group
        .iter()
        .filter(|c| c.counted)
        .fold((0u64, 0i64), |(n, m), c| (n + c.points as u64, m + c.sum));
    let (lo, hi) = (cells[s].delta_c - gap, cells[e].delta_c + gap);
    let (mut n, mut sum) = (gn, gsum);
    if gn > 0 {
        let mean = gsum as f64 / gn as f64;
        // The uncounted cells just beside the group whose points lie within half a cell
        // edge (at least 2.5 cm) of its mean: the tails of the surface's noise (a stray
        // return in front lies farther off).
        let reach = (gap as f64 / 3.0).max(0.025) / UNIT_M;
        for c in cells.iter().filter(|c| !c.counted && c.points > 0) {
            if c.delta_c >= lo
                && c.delta_c <= hi
                && (c.sum as f64 / c.points as f64 - mean).abs() <= reach
            {
                n += c.points as u64;
                sum += c.sum;
            }
        }
    }
    if n == 0 {
        // Counted cells restored without points: their centres.
        let m = group.iter().map(|c| c.delta_c as f64).sum::<f64>() / group.len() as f64;
        return Some((m, 0));
    }
    Some((
        sum as f64 * UNIT_M / n as f64,
        n.min(u32::MAX as u64) as u32,
    ))
}

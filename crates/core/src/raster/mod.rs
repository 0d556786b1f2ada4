//! The raster map of the designed roadway space (SPEC §4).
//!
//! The space along the alignment is cut into cells of edge (e1 along the chainage, e2
//! across, e3 up) in the curvilinear section coordinates (s, y, z): cell `(i, j, k)` holds
//! `s ∈ [i·e1, (i+1)·e1)`, `y ∈ [j·e2, (j+1)·e2)`, `z ∈ [k·e3, (k+1)·e3)`. On a straight
//! these are boxes of the roadway frame; on a curve they are thin wedges. The section is
//! the same at every chainage, so the zone of every cell is fixed before any scan by one
//! table over (j, k): [`RasterGrid`]. Occupancy — a 4-bit hysteresis score and the
//! points ([`CellPoints`]) of every cell — lives in the chunked [`Occupancy`] layer; the
//! per-point deviation comes from a fine [`DeltaField`] of the section.

use crate::design::{Band, Design, Station, Surface};
use crate::error::{within, CoreError, Result};

mod cell_points;
mod clearing;
mod face;
mod field;
#[allow(unsafe_code)] // target-feature functions: see the module doc
mod isa;
mod occupancy;
mod team;

pub use cell_points::{CellPoints, PointMark, UNIT_M};
pub use clearing::{RangeImage, ThroughBound, ThroughRays};
pub use face::{find_face, FaceHits, FACE_WINDOW_M};
pub use field::DeltaField;
pub use isa::Isa;
pub use occupancy::{
    HitCounts, Located, Occupancy, RangeLimits, ToStation, Xyz, OCC_CHUNK_SLICES, OCC_HIT,
    OCC_MISS, OCC_SCORE_MAX, PAR_MIN_POINTS,
};

/// Cell edges, metres. Read back (a report's `cell_size_m`) through [`CellSize::new`]'s
/// checks.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "CellEdges")]
pub struct CellSize {
    /// e1: along the chainage, m.
    pub along: f64,
    /// e2: across (section y), m.
    pub across: f64,
    /// e3: up (section z), m.
    pub up: f64,
}

/// A [`CellSize`] as written, before its checks.
#[derive(serde::Deserialize)]
struct CellEdges {
    along: f64,
    across: f64,
    up: f64,
}

impl TryFrom<CellEdges> for CellSize {
    type Error = crate::error::CoreError;
    fn try_from(e: CellEdges) -> Result<CellSize> {
        CellSize::new(e.along, e.across, e.up)
    }
}

impl CellSize {
    /// Cells of edge `e` in all three directions (the paper uses 0.10 m).
    pub fn cube(e: f64) -> Result<CellSize> {
        CellSize::new(e, e, e)
    }
    /// Cells of edges (e1, e2, e3), each between 5 mm and 2 m.
    pub fn new(along: f64, across: f64, up: f64) -> Result<CellSize> {
        within("raster.cell_m[0] (along)", along, 0.005, 2.0, "m")?;
        within("raster.cell_m[1] (across)", across, 0.005, 2.0, "m")?;
        within("raster.cell_m[2] (up)", up, 0.005, 2.0, "m")?;
        Ok(CellSize { along, across, up })
    }
    /// Volume of one cell on a straight, m³.
    pub fn volume(&self) -> f64 {
        self.along * self.across * self.up
    }
    /// Radius of the ball inside the cell (half its smallest edge), m.
    pub fn half_min(&self) -> f64 {
        0.5 * self.along.min(self.across).min(self.up)
    }
    /// Radius of the ball around the cell (half its diagonal), m.
    pub fn half_diagonal(&self) -> f64 {
        0.5 * (self.along * self.along + self.across * self.across + self.up * self.up).sqrt()
    }
}

/// The four functional zones of SPEC §4, judged at a cell's centre.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Zone {
    /// δ < −t_neg: an occupied cell here is residual rock (under-excavation).
    Drivable,
    /// −t_neg ≤ δ < 0: within tolerance.
    ErrorInside,
    /// 0 ≤ δ ≤ t_pos: within tolerance.
    ErrorOutside,
    /// δ > t_pos: an occupied cell here is rock cut beyond the limit (over-excavation).
    Undrivable,
}

impl Zone {
    /// The zone of a deviation `delta` (m) under a tolerance band.
    pub fn of(delta: f64, band: Band) -> Zone {
        if delta < -band.under_m {
            Zone::Drivable
        } else if delta < 0.0 {
            Zone::ErrorInside
        } else if delta <= band.over_m {
            Zone::ErrorOutside
        } else {
            Zone::Undrivable
        }
    }
}

/// A cell's integer address.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub struct CellKey {
    /// Index along the chainage (0 at the opening point).
    pub i: i32,
    /// Index across (0 covers y ∈ [0, e2)).
    pub j: i32,
    /// Index up (0 covers z ∈ [0, e3)).
    pub k: i32,
}

/// What the design says about one (j, k) column of the section table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionCell {
    /// δ of the cell centre, m.
    pub delta: f32,
    /// Zone of the cell centre.
    pub zone: Zone,
    /// Surface (floor, wall, roof) at the centre's foot on the outline.
    pub surface: Surface,
    /// Tolerance band at the foot.
    pub band_over_m: f32,
    /// Tolerance band at the foot.
    pub band_under_m: f32,
    /// Index of the unrolled column (outline length bin) of the foot.
    pub u_bin: u32,
}

/// The design raster: cell size, extent, and the zone table, all fixed before any scan.
#[derive(Clone, Debug)]
pub struct RasterGrid {
    cell: CellSize,
    slices: u32,
    j0: i32,
    k0: i32,
    nj: u32,
    nk: u32,
    table: Vec<SectionCell>,
    u_bins: u32,
    u_bin_m: f64,
    margin_m: f64,
    field: DeltaField,
    /// The table cells of each unrolled column (by outline bin).
    column_cells: Vec<Vec<u32>>,
    /// The same, each column sorted by the δ of its cells' centres (ties by index).
    column_by_delta: Vec<Vec<u32>>,
    /// Each table cell's place in the order (outline bin, δ of the centre, index): a
    /// sort key of one integer for a slice's cells.
    rank: Vec<u32>,
    /// (j − j0, k − k0) of each table cell: a lookup beats two integer divisions on
    /// the hot path.
    jk: Vec<[u16; 2]>,
}

/// Largest section table accepted (cells per section).
const MAX_SECTION_CELLS: u64 = 1 << 24;

impl RasterGrid {
    /// Builds the grid over the design length, and across the outline's bounding box plus
    /// `margin_m` on every side (points farther out are "outside the raster").
    pub fn new(design: &Design, cell: CellSize, margin_m: f64) -> Result<RasterGrid> {
        within("raster.margin_m", margin_m, 0.0, 20.0, "m")?;
        let outline = design.section.outline();
        let b = outline.bbox();
        let j0 = ((b[0] - margin_m) / cell.across).floor() as i32;
        let j1 = ((b[2] + margin_m) / cell.across).ceil() as i32;
        let k0 = ((b[1] - margin_m) / cell.up).floor() as i32;
        let k1 = ((b[3] + margin_m) / cell.up).ceil() as i32;
        let (nj, nk) = ((j1 - j0) as u32, (k1 - k0) as u32);
        if nj as u64 * nk as u64 > MAX_SECTION_CELLS {
            return Err(CoreError::RasterTooLarge {
                field: "raster.cell_m".into(),
                cells: nj as u64 * nk as u64,
                limit: MAX_SECTION_CELLS,
            });
        }
        let slices_f = (design.alignment.length() / cell.along).ceil();
        if slices_f > i32::MAX as f64 / 2.0 {
            return Err(CoreError::InvalidValue {
                field: "raster.cell_m[0] (along)".into(),
                value: cell.along,
                expected: "too small for the design length".into(),
            });
        }
        // The map's block index has an entry per 4 × 4 × 4 cells of the whole raster.
        let blocks = (slices_f / 4.0).ceil() * (nj as f64 / 4.0).ceil() * (nk as f64 / 4.0).ceil();
        if blocks > (1u64 << 28) as f64 {
            return Err(CoreError::RasterTooLarge {
                field: "raster.cell_m".into(),
                cells: (blocks * 64.0) as u64,
                limit: 1 << 34,
            });
        }
        let u_bins = (outline.length() / cell.across.min(cell.up))
            .ceil()
            .max(1.0) as u32;
        let u_bin_m = outline.length() / u_bins as f64;
        let mut table = Vec::with_capacity((nj * nk) as usize);
        for j in 0..nj as i32 {
            for k in 0..nk as i32 {
                let y = (j + j0) as f64 * cell.across + cell.across / 2.0;
                let z = (k + k0) as f64 * cell.up + cell.up / 2.0;
                let dev = outline.deviation([y, z]);
                let surface = dev.surface();
                let band = design.tolerance.band(surface);
                table.push(SectionCell {
                    delta: dev.delta as f32,
                    zone: Zone::of(dev.delta, band),
                    surface,
                    band_over_m: band.over_m as f32,
                    band_under_m: band.under_m as f32,
                    u_bin: ((dev.u / u_bin_m) as u32).min(u_bins - 1),
                });
            }
        }
        let field = DeltaField::new(
            outline,
            [j0 as f64 * cell.across, k0 as f64 * cell.up],
            [j1 as f64 * cell.across, k1 as f64 * cell.up],
            cell.across.min(cell.up) / 4.0,
        );
        let mut column_cells = vec![Vec::new(); u_bins as usize];
        for (t, c) in table.iter().enumerate() {
            column_cells[c.u_bin as usize].push(t as u32);
        }
        let column_by_delta = column_cells
            .iter()
            .map(|c| {
                let mut c = c.clone();
                c.sort_by(|&a, &b| {
                    table[a as usize]
                        .delta
                        .total_cmp(&table[b as usize].delta)
                        .then(a.cmp(&b))
                });
                c
            })
            .collect::<Vec<_>>();
        let mut rank = vec![0u32; table.len()];
        for (r, &t) in column_by_delta.iter().flatten().enumerate() {
            rank[t as usize] = r as u32;
        }
        let jk = (0..nj * nk)
            .map(|t| {
                [
                    (t / nk).min(u16::MAX as u32) as u16,
                    (t % nk).min(u16::MAX as u32) as u16,
                ]
            })
            .collect();
        Ok(RasterGrid {
            jk,
            column_cells,
            column_by_delta,
            rank,
            field,
            cell,
            slices: slices_f as u32,
            j0,
            k0,
            nj,
            nk,
            table,
            u_bins,
            u_bin_m,
            margin_m,
        })
    }

    /// Cell edges.
    pub fn cell(&self) -> CellSize {
        self.cell
    }
    /// Number of slices along the chainage.
    pub fn slices(&self) -> u32 {
        self.slices
    }
    /// Cells per section (size of the zone table).
    pub fn cells_per_section(&self) -> usize {
        self.table.len()
    }
    /// Number of unrolled columns around the outline.
    pub fn u_bins(&self) -> u32 {
        self.u_bins
    }
    /// Outline length per unrolled column, m.
    pub fn u_bin_m(&self) -> f64 {
        self.u_bin_m
    }
    /// Margin beyond the outline's bounding box, m.
    pub fn margin_m(&self) -> f64 {
        self.margin_m
    }
    /// Index range of j (across) as `(first, count)`.
    pub fn j_range(&self) -> (i32, u32) {
        (self.j0, self.nj)
    }
    /// Index range of k (up) as `(first, count)`.
    pub fn k_range(&self) -> (i32, u32) {
        (self.k0, self.nk)
    }

    /// The cell holding a station, or `None` outside the raster.
    #[inline]
    pub fn key_of(&self, st: &Station) -> Option<CellKey> {
        // Times the reciprocal, as every hot loop does, so that all agree to the bit.
        let fi = (st.chainage * (1.0 / self.cell.along)).floor();
        let fj = (st.y * (1.0 / self.cell.across)).floor();
        let fk = (st.z * (1.0 / self.cell.up)).floor();
        if !(fi >= 0.0 && fi < self.slices as f64) {
            return None;
        }
        let (j, k) = (fj as i64 - self.j0 as i64, fk as i64 - self.k0 as i64);
        if j < 0 || k < 0 || j >= self.nj as i64 || k >= self.nk as i64 {
            return None;
        }
        Some(CellKey {
            i: fi as i32,
            j: j as i32 + self.j0,
            k: k as i32 + self.k0,
        })
    }

    /// Packs a key into one integer (slice in the high half, table index in the low).
    #[inline]
    pub fn pack(&self, key: CellKey) -> u64 {
        ((key.i as u64) << 32) | self.table_index(key.j, key.k) as u64
    }
    /// Unpacks [`RasterGrid::pack`].
    #[inline]
    pub fn unpack(&self, packed: u64) -> CellKey {
        let t = (packed & 0xffff_ffff) as u32;
        CellKey {
            i: (packed >> 32) as i32,
            j: (t / self.nk) as i32 + self.j0,
            k: (t % self.nk) as i32 + self.k0,
        }
    }
    /// Index of a (j, k) column in the section table.
    #[inline]
    pub fn table_index(&self, j: i32, k: i32) -> u32 {
        (j - self.j0) as u32 * self.nk + (k - self.k0) as u32
    }

    /// What the design says about the cell's (j, k) column.
    #[inline]
    pub fn section_cell(&self, key: CellKey) -> &SectionCell {
        &self.table[self.table_index(key.j, key.k) as usize]
    }

    /// What the design says about table cell `t` (see [`RasterGrid::table_index`]).
    #[inline]
    pub fn section_cell_at(&self, t: u32) -> &SectionCell {
        &self.table[t as usize]
    }

    /// (j − j0, k − k0) of table cell `t`.
    #[inline]
    pub fn jk_of(&self, t: u32) -> (u32, u32) {
        match self.jk.get(t as usize) {
            Some(v) if self.nj <= u16::MAX as u32 && self.nk <= u16::MAX as u32 => {
                (v[0] as u32, v[1] as u32)
            }
            _ => (t / self.nk, t % self.nk),
        }
    }

    /// The table cells whose foot falls in unrolled column `u_bin`.
    pub fn column_cells(&self, u_bin: u32) -> &[u32] {
        self.column_cells
            .get(u_bin as usize)
            .map_or(&[], |v| v.as_slice())
    }

    /// [`RasterGrid::column_cells`] sorted by the δ of their centres.
    pub fn column_cells_by_delta(&self, u_bin: u32) -> &[u32] {
        self.column_by_delta
            .get(u_bin as usize)
            .map_or(&[], |v| v.as_slice())
    }

    /// Table cell `t`'s place in the order (outline bin, δ of its centre, index).
    #[inline]
    pub fn rank_of(&self, t: u32) -> u32 {
        self.rank.get(t as usize).copied().unwrap_or(u32::MAX)
    }

    /// The fine deviation field used for per-point δ.
    pub fn field(&self) -> &DeltaField {
        &self.field
    }

    /// The station of a cell's centre.
    pub fn centre(&self, key: CellKey) -> Station {
        Station {
            chainage: (key.i as f64 + 0.5) * self.cell.along,
            y: (key.j as f64 + 0.5) * self.cell.across,
            z: (key.k as f64 + 0.5) * self.cell.up,
        }
    }

    /// All (j, k) table cells of a zone, for coverage tests.
    pub fn count_zone(&self, zone: Zone) -> usize {
        self.table.iter().filter(|c| c.zone == zone).count()
    }
}

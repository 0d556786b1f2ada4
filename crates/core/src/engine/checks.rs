//! The scan checks: reasons not to let a scan change the map (a pose jump, a partial
//! scan, dust in front of the scanner, a scan of another roadway), judged on the whole
//! scan before it is merged.

use std::collections::HashMap;

use crate::error::{within, Result};
use crate::raster::{Located, RasterGrid};

/// A reason not to trust a scan.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "fault", rename_all = "snake_case")]
pub enum ScanFault {
    /// The scan does not agree with the map where both saw the roadway: the pose the
    /// scan came with is wrong (a jump of the positioning system).
    PoseJump {
        /// Median difference between this scan's surface and the map's, over the
        /// unrolled columns both saw, m.
        median_residual_m: f64,
        /// The limit, m.
        limit_m: f64,
    },
    /// Far fewer returns than the scans before: the sensor dropped out over part of
    /// the sweep.
    PartialScan {
        /// Returns in this scan.
        points: u64,
        /// Median returns of the accepted scans before it (the last 128).
        expected: u64,
    },
    /// Many returns right in front of the scanner: dust or spray.
    Dust {
        /// Fraction of returns nearer than `range_m`.
        near_fraction: f64,
        /// The range counted as near, m.
        range_m: f64,
    },
    /// Most returns lie far from the design outline: a scan of another roadway, or in
    /// the wrong frame.
    WrongRoadway {
        /// Fraction of returns within the design band.
        near_design_fraction: f64,
        /// The limit.
        expected_at_least: f64,
    },
    /// Most returns fall outside the raster: a scan in another frame than the one it
    /// was given in, or of another place. (A warning for survey files, which are not
    /// judged.)
    OutsideRaster {
        /// Fraction of the finite returns outside the raster.
        outside_fraction: f64,
    },
}

/// Limits of the scan checks ([`ScanFault`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FaultLimits {
    /// Keep faulty scans out of the map (default true).
    pub reject: bool,
    /// Distance from the outline counted as "on the design", m.
    pub design_band_m: f64,
    /// Fewest returns on the design for a scan of this roadway (fraction).
    pub min_design_fraction: f64,
    /// Fewest returns relative to the median of the last 128 accepted scans.
    pub min_points_ratio: f64,
    /// Range counted as "right in front of the scanner", m.
    pub dust_range_m: f64,
    /// Most returns allowed that near (fraction).
    pub max_dust_fraction: f64,
    /// Fewest unrolled columns seen by both the scan and the map for the pose check to
    /// judge.
    pub min_overlap_cells: u64,
    /// Largest median surface difference between a scan and the map, m.
    pub max_pose_residual_m: f64,
}

impl Default for FaultLimits {
    fn default() -> Self {
        FaultLimits {
            reject: true,
            design_band_m: 0.5,
            min_design_fraction: 0.3,
            min_points_ratio: 0.6,
            dust_range_m: 1.0,
            max_dust_fraction: 0.02,
            min_overlap_cells: 100,
            max_pose_residual_m: 0.05,
        }
    }
}

impl FaultLimits {
    /// Checks every limit; errors name the field of the design file's `[faults]`.
    pub fn validate(&self) -> Result<()> {
        within("faults.design_band_m", self.design_band_m, 0.0, 100.0, "m")?;
        within(
            "faults.min_design_fraction",
            self.min_design_fraction,
            0.0,
            1.0,
            "(fraction)",
        )?;
        within(
            "faults.min_points_ratio",
            self.min_points_ratio,
            0.0,
            1.0,
            "(fraction)",
        )?;
        within("faults.dust_range_m", self.dust_range_m, 0.0, 100.0, "m")?;
        within(
            "faults.max_dust_fraction",
            self.max_dust_fraction,
            0.0,
            1.0,
            "(fraction)",
        )?;
        within(
            "faults.min_overlap_cells",
            self.min_overlap_cells as f64,
            0.0,
            1.0e9,
            "columns",
        )?;
        within(
            "faults.max_pose_residual_m",
            self.max_pose_residual_m,
            0.0,
            100.0,
            "m",
        )?;
        Ok(())
    }
}

/// What a scan brought, for its checks.
pub(super) struct ScanEvidence<'a> {
    pub points: u64,
    /// The scan's located points (a judged scan's: all of them).
    pub located: &'a [Located],
    /// Points in the raster, and of those within the design band of the outline.
    pub in_raster: u64,
    pub near_outline: u64,
    pub outside_raster: u64,
    /// Returns within the dust range.
    pub near: u64,
}

/// Share of the returns outside the raster above which a scan is said to lie there.
const OUTSIDE_WARN: f64 = 0.5;

/// The faults of a machine's scan but its placement ([`placement`]). `prior_points`
/// are the point counts of the last accepted scans before it; `map_surface(i, u)` is the
/// map's as-built δ in column (slice i, outline bin u), if it has one.
pub(super) fn assess(
    lim: &FaultLimits,
    grid: &RasterGrid,
    ev: &ScanEvidence,
    prior_points: &[u64],
    mut map_surface: impl FnMut(u32, u32) -> Option<f64>,
) -> Vec<ScanFault> {
    let mut faults = Vec::new();
    // Partial scan: far fewer returns than the accepted scans before it.
    if !prior_points.is_empty() {
        let mut prior = prior_points.to_vec();
        prior.sort_unstable();
        let median = prior[prior.len() / 2];
        if (ev.points as f64) < lim.min_points_ratio * median as f64 {
            faults.push(ScanFault::PartialScan {
                points: ev.points,
                expected: median,
            });
        }
    }
    // Dust: many returns right in front of the scanner.
    if ev.points > 0 {
        let f = ev.near as f64 / ev.points as f64;
        if f > lim.max_dust_fraction {
            faults.push(ScanFault::Dust {
                near_fraction: f,
                range_m: lim.dust_range_m,
            });
        }
    }
    // Pose jump: where the map has seen the surface before, this scan's surface must
    // lie where the map's does (per unrolled column, the median difference of δ).
    let band = lim.design_band_m;
    let cols = ColumnSums::of(grid, ev.located, band);
    // A sample is enough to judge a pose, and keeps the check cheap: the median of
    // some thousand columns moves by less than a millimetre from one sample to the
    // next, and each sampled column is a few dozen look-ups in the map.
    let stride = (cols.len() / POSE_SAMPLE).max(1);
    let mut diffs: Vec<f64> = cols
        .means()
        .step_by(stride)
        .filter_map(|((i, u), mean)| Some((mean - map_surface(i, u)?).abs()))
        .collect();
    // The overlap in columns, not in samples (each sampled column stands for `stride`),
    // and enough samples for a median.
    if (diffs.len() * stride) as u64 >= lim.min_overlap_cells.max(1)
        && diffs.len() as u64 >= lim.min_overlap_cells.clamp(1, POSE_MIN_SAMPLES)
    {
        diffs.sort_by(f64::total_cmp);
        let median = diffs[diffs.len() / 2];
        if median > lim.max_pose_residual_m {
            faults.push(ScanFault::PoseJump {
                median_residual_m: median,
                limit_m: lim.max_pose_residual_m,
            });
        }
    }
    faults
}

/// Per unrolled column (slice, outline bin) of a scan, the sum and count of the δ of
/// its located points within `band` of the outline: in a dense table over the scan's
/// slices (a scan spans some hundreds of slices; a hash map per point cost more than
/// the rest of the checks), a hash map if that table would be large.
enum ColumnSums {
    Dense {
        first: u32,
        u_bins: u32,
        sums: Vec<(f64, u32)>,
    },
    Sparse(Vec<((u32, u32), (f64, u32))>),
}

/// About how many of a scan's columns the pose-jump check compares with the map.
const POSE_SAMPLE: usize = 1024;

/// Fewest sampled columns the pose-jump check takes a median of (fewer if
/// `min_overlap_cells` asks for fewer columns).
const POSE_MIN_SAMPLES: u64 = 32;

/// How many of the last accepted scans the partial-scan check takes its median of.
pub(super) const PRIOR_SCANS: usize = 128;

/// Most entries of a dense [`ColumnSums`] (16 bytes each).
const DENSE_COLUMNS: u64 = 1 << 22;

impl ColumnSums {
    fn of(grid: &RasterGrid, located: &[Located], band: f64) -> ColumnSums {
        let (lo, hi) = located
            .iter()
            .map(|l| l.slice())
            .fold((u32::MAX, 0), |(a, b), i| (a.min(i), b.max(i)));
        let u_bins = grid.u_bins();
        let near = located.iter().filter_map(|l| {
            let d = l.delta_m(grid);
            (d.abs() <= band).then(|| (l.slice(), grid.section_cell_at(l.table()).u_bin, d))
        });
        if lo <= hi && (hi - lo + 1) as u64 * u_bins as u64 <= DENSE_COLUMNS {
            let mut sums = vec![(0.0, 0u32); ((hi - lo + 1) * u_bins) as usize];
            for (i, u, d) in near {
                if let Some(e) = sums.get_mut(((i - lo) * u_bins + u) as usize) {
                    e.0 += d;
                    e.1 += 1;
                }
            }
            return ColumnSums::Dense {
                first: lo,
                u_bins,
                sums,
            };
        }
        let mut cols: HashMap<(u32, u32), (f64, u32), foldhash::fast::FixedState> =
            HashMap::default();
        for (i, u, d) in near {
            let e = cols.entry((i, u)).or_insert((0.0, 0));
            e.0 += d;
            e.1 += 1;
        }
        let mut v: Vec<_> = cols.into_iter().collect();
        v.sort_unstable_by_key(|e| e.0);
        ColumnSums::Sparse(v)
    }

    /// Columns with at least two points.
    fn len(&self) -> usize {
        match self {
            ColumnSums::Dense { sums, .. } => sums.iter().filter(|e| e.1 >= 2).count(),
            ColumnSums::Sparse(v) => v.iter().filter(|e| e.1 .1 >= 2).count(),
        }
    }

    /// ((slice, bin), mean δ) of the columns with at least two points, in (slice, bin)
    /// order.
    fn means(&self) -> Box<dyn Iterator<Item = ((u32, u32), f64)> + '_> {
        match self {
            ColumnSums::Dense {
                first,
                u_bins,
                sums,
            } => Box::new(
                sums.iter()
                    .enumerate()
                    .filter(|(_, e)| e.1 >= 2)
                    .map(move |(n, e)| {
                        let n = n as u32;
                        ((first + n / u_bins, n % u_bins), e.0 / e.1 as f64)
                    }),
            ),
            ColumnSums::Sparse(v) => Box::new(
                v.iter()
                    .filter(|e| e.1 .1 >= 2)
                    .map(|&(k, (sum, n))| (k, sum / n as f64)),
            ),
        }
    }
}

/// Whether a scan lies on this design at all: most returns far from the outline, or
/// outside the raster. For a machine's scan these are faults; for a survey file (no
/// scanner position) they are warnings.
pub(super) fn placement(lim: &FaultLimits, ev: &ScanEvidence) -> Vec<ScanFault> {
    let mut out = Vec::new();
    let considered = ev.in_raster + ev.outside_raster;
    if considered == 0 {
        return out;
    }
    let fraction = ev.near_outline as f64 / considered as f64;
    if fraction < lim.min_design_fraction {
        out.push(ScanFault::WrongRoadway {
            near_design_fraction: fraction,
            expected_at_least: lim.min_design_fraction,
        });
    }
    let outside = ev.outside_raster as f64 / considered as f64;
    if outside > OUTSIDE_WARN {
        out.push(ScanFault::OutsideRaster {
            outside_fraction: outside,
        });
    }
    out
}

//! Detection (SPEC §4, Steps 3–5): map scans into the raster, filter what is not rock,
//! classify every occupied cell, and measure the result the way tunnel surveyors read it.
//!
//! Per point: frame chain → station → cell → δ → hit statistics. Per cell, two rules:
//! the paper's *centre rule* (the zone of the cell centre) and the *point rule* (the
//! extreme δ of the cell's own points against the band); the report counts where they
//! disagree, and [`DetectConfig::rule`] picks the one that decides.

use std::collections::HashMap;

use crate::design::{Design, Station};
use crate::error::{within, Result};
use crate::frames::{Body, Cloud, Lidar, Point, Roadway, Transform};
use crate::raster::{CellKey, CellSize, CellStats, RangeImage, RasterGrid, RasterMap, Zone};

/// An axis-aligned box of the machine body frame whose points are the machine itself.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BodyBox {
    /// What part of the machine it covers.
    pub name: String,
    /// Minimum corner in the body frame, m.
    pub min: [f64; 3],
    /// Maximum corner in the body frame, m.
    pub max: [f64; 3],
}

impl BodyBox {
    /// Checks every box of a mask: finite corners, max ≥ min, within 1 km.
    pub fn validate_all(mask: &[BodyBox]) -> Result<()> {
        for (i, b) in mask.iter().enumerate() {
            for a in 0..3 {
                within(
                    &format!("body_mask[{i}].min_m[{a}]"),
                    b.min[a],
                    -1.0e3,
                    1.0e3,
                    "m",
                )?;
                let f = format!("body_mask[{i}].max_m[{a}]");
                within(&f, b.max[a], b.min[a], 1.0e3, "m (>= min_m)")?;
            }
        }
        Ok(())
    }

    /// True if the body-frame point lies in the box.
    #[inline]
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// Where the working face is: cells at or beyond it are "not yet excavated".
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceRule {
    /// No face in the scans (the whole design length is excavated).
    None,
    /// The face chainage is known, m.
    Given(f64),
    /// Find each scan's face: the first chainage where that scan's points cover
    /// [`DetectConfig::face_coverage`] of the drivable area within 0.5 m.
    Auto,
}

/// Which rule decides a cell's class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassRule {
    /// The paper's rule: the zone of the cell centre.
    Centre,
    /// The cell's own points: under if any point lies deeper than −t_neg, over if any
    /// lies beyond +t_pos.
    Points,
}

/// Detection settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DetectConfig {
    /// A cell counts as occupied only with at least this many points. Default 2: a lone
    /// return (dust, a spark, a mixed pixel at an edge) does not make rock, while every
    /// surface cell of a scan at the paper's density gets several (46,104 points on
    /// 7,040 cells at 10 cm: 6.5 on average).
    pub min_hits: u32,
    /// Where the working face is.
    pub face: FaceRule,
    /// Cells within this distance before the face belong to the face (a cut face is
    /// not flat), m.
    pub face_setback_m: f64,
    /// Fraction of the drivable area a scan must cover within 0.5 m of chainage for
    /// [`FaceRule::Auto`] to call it the face.
    pub face_coverage: f64,
    /// Length of each reported section window, m.
    pub section_step_m: f64,
    /// The rule that decides a cell's class.
    pub rule: ClassRule,
    /// Raster margin beyond the outline's bounding box, m.
    pub margin_m: f64,
    /// Lidar returns nearer than this are dropped, m.
    pub min_range_m: f64,
    /// Lidar returns farther than this are dropped, m.
    pub max_range_m: f64,
    /// The machine's own body, in the body frame.
    pub body_mask: Vec<BodyBox>,
    /// Free-space clearing: a scan whose scanner position is known empties the cells it
    /// sees through (with hysteresis, see `raster::RasterMap::miss`).
    pub clearing: bool,
    /// Bin size of the range image used for clearing, degrees.
    pub clear_bin_deg: f64,
    /// Range noise allowed for before a ray counts as having passed a cell, m.
    pub clear_noise_m: f64,
    /// Chainage chunks this far behind the scanner are frozen into compact form, m.
    pub freeze_behind_m: f64,
    /// Scan checks (pose jump, partial scan, dust, wrong roadway).
    pub faults: FaultLimits,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            min_hits: 2,
            face: FaceRule::Auto,
            face_setback_m: 0.2,
            face_coverage: 0.5,
            section_step_m: 1.0,
            rule: ClassRule::Points,
            margin_m: 1.0,
            min_range_m: 0.3,
            max_range_m: 80.0,
            body_mask: Vec::new(),
            clearing: true,
            clear_bin_deg: 0.25,
            clear_noise_m: 0.01,
            // Frozen cells keep hits up to 31, mean δ to 1 cm (±1.27 m) and only the point
            // rule's verdict: exact reports by default; long runs opt in.
            freeze_behind_m: 1.0e6,
            faults: FaultLimits::default(),
        }
    }
}

impl DetectConfig {
    /// Checks every setting; errors name the setting.
    pub fn validate(&self) -> Result<()> {
        within(
            "detect.min_hits",
            self.min_hits as f64,
            1.0,
            1.0e6,
            "points",
        )?;
        if let FaceRule::Given(s) = self.face {
            within("detect.face_chainage_m", s, -1.0e5, 1.0e5, "m")?;
        }
        within("detect.face_setback_m", self.face_setback_m, 0.0, 10.0, "m")?;
        within(
            "detect.face_coverage",
            self.face_coverage,
            0.01,
            1.0,
            "(fraction)",
        )?;
        within(
            "detect.section_step_m",
            self.section_step_m,
            0.01,
            1.0e4,
            "m",
        )?;
        within("detect.min_range_m", self.min_range_m, 0.0, 1.0e4, "m")?;
        within(
            "detect.max_range_m",
            self.max_range_m,
            self.min_range_m,
            1.0e5,
            "m",
        )?;
        within(
            "detect.clear_bin_deg",
            self.clear_bin_deg,
            CLEAR_BIN_DEG.0,
            CLEAR_BIN_DEG.1,
            "degrees",
        )?;
        within("detect.clear_noise_m", self.clear_noise_m, 0.0, 1.0, "m")?;
        BodyBox::validate_all(&self.body_mask)
    }
}

/// The range image's bin size a config may ask for, degrees (what
/// [`RangeImage::new`] can honour: 1 mrad to 0.2 rad).
pub const CLEAR_BIN_DEG: (f64, f64) = (0.06, 11.0);

/// A cell's class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CellClass {
    /// Within the tolerance band.
    Within = 0,
    /// Residual rock inside the design beyond −t_neg.
    Under = 1,
    /// Rock cut beyond the design beyond +t_pos.
    Over = 2,
    /// At or beyond the working face: not yet excavated, never under-excavation.
    NotExcavated = 3,
}

/// Points removed by each filter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FilterCounts {
    /// NaN or infinite coordinates.
    pub non_finite: u64,
    /// Nearer than the minimum or farther than the maximum range.
    pub out_of_range: u64,
    /// Inside a box of the machine's body mask.
    pub body_mask: u64,
    /// Outside the raster: before the opening point, beyond the design end, or farther
    /// from the outline than the raster margin.
    pub outside_raster: u64,
    /// In cells with fewer than `min_hits` points (isolated returns).
    pub isolated: u64,
}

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
        /// Median returns of the accepted scans before it.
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
    /// Fewest returns relative to the median of earlier scans.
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

/// What one scan contributed.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScanSummary {
    /// Scan number, from 0.
    pub index: usize,
    /// Points in the scan.
    pub points: u64,
    /// Points that landed in the raster.
    pub points_in_raster: u64,
    /// The face chainage used for this scan, m (`None`: no face).
    pub face_chainage_m: Option<f64>,
    /// Cells this scan saw through and emptied (free-space clearing).
    pub cleared_cells: u64,
    /// Whether the scan changed the map (a faulty scan is kept out of it).
    pub merged: bool,
    /// What is wrong with the scan, if anything.
    pub faults: Vec<ScanFault>,
    /// Points removed by the filters, by filter (isolated returns are counted in the
    /// report, once all scans are in).
    pub removed: FilterCounts,
}

/// One occupied, counted cell with its class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassifiedCell {
    /// Its address.
    pub key: CellKey,
    /// Its centre as a station.
    pub centre: Station,
    /// Its centre in the roadway frame.
    pub centre_roadway: Point<Roadway>,
    /// What it saw.
    pub stats: CellStats,
    /// Zone of its centre (fixed by the design).
    pub zone: Zone,
    /// Its class under the configured rule.
    pub class: CellClass,
    /// Its class under the other rule.
    pub other_rule_class: CellClass,
}

/// Cell counts per class.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ClassCounts {
    /// Under-excavated cells.
    pub under: u64,
    /// Over-excavated cells.
    pub over: u64,
    /// Cells within tolerance.
    pub within: u64,
    /// Cells at or beyond the working face.
    pub not_excavated: u64,
}

impl ClassCounts {
    fn add(&mut self, c: CellClass) {
        match c {
            CellClass::Under => self.under += 1,
            CellClass::Over => self.over += 1,
            CellClass::Within => self.within += 1,
            CellClass::NotExcavated => self.not_excavated += 1,
        }
    }
}

/// Volumes between the as-built surface and the design outline.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Volumes {
    /// Rock left inside the design outline, m³.
    pub under: f64,
    /// Rock removed beyond the design outline, m³.
    pub over: f64,
    /// Of `under`, the part deeper than the under-excavation band, m³.
    pub under_beyond_tolerance: f64,
    /// Of `over`, the part beyond the over-excavation band, m³.
    pub over_beyond_tolerance: f64,
    /// `under` per metre of evaluated roadway, m³/m.
    pub under_per_m: f64,
    /// `over` per metre of evaluated roadway, m³/m.
    pub over_per_m: f64,
}

/// A place with its deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Extreme {
    /// Deviation magnitude, m (≥ 0).
    pub deviation_m: f64,
    /// Chainage of the cell centre, m.
    pub chainage_m: f64,
    /// Section y of the cell centre, m.
    pub y_m: f64,
    /// Section z of the cell centre, m.
    pub z_m: f64,
}

/// The quantities of one section window `[from, to)`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SectionReport {
    /// Window start chainage, m.
    pub chainage_from_m: f64,
    /// Window end chainage, m.
    pub chainage_to_m: f64,
    /// Design area of the cross-section, m².
    pub design_area_m2: f64,
    /// As-built area (design − under + over), m², averaged over the window's slices.
    pub as_built_area_m2: f64,
    /// Under-excavated area (inside the outline), m².
    pub under_area_m2: f64,
    /// Over-excavated area (beyond the outline), m².
    pub over_area_m2: f64,
    /// (as-built − design) / design, %.
    pub deviation_percent: f64,
    /// Largest over-excavation and where.
    pub max_over: Extreme,
    /// Deepest under-excavation and where.
    pub max_under: Extreme,
    /// Cells within tolerance.
    pub cells_within: u64,
    /// Cells out of tolerance (under + over).
    pub cells_out_of_tolerance: u64,
    /// Under-excavated cells.
    pub cells_under: u64,
    /// Over-excavated cells.
    pub cells_over: u64,
    /// Fraction of the outline surface observed in the window.
    pub coverage: f64,
}

/// The detection report; the schema of `report.json` (documented in `docs/report.md`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Report {
    /// Points read from all scans.
    pub points_in: u64,
    /// Points that passed every filter and landed in counted cells.
    pub points_mapped: u64,
    /// Points removed, by filter.
    pub removed: FilterCounts,
    /// Counted occupied cells (all classes).
    pub occupied_cells: u64,
    /// 1 − occupied cells / points mapped.
    pub data_reduction: f64,
    /// Cell edges, m.
    pub cell_size_m: CellSize,
    /// The class rule that decided.
    pub rule: ClassRule,
    /// Cells per class under that rule.
    pub cells: ClassCounts,
    /// Cells per class under the other rule.
    pub cells_other_rule: ClassCounts,
    /// Cells whose centre-rule and point-rule classes differ.
    pub rule_disagreements: u64,
    /// Volumes.
    pub volume_m3: Volumes,
    /// Length of roadway with observations behind the face, m.
    pub evaluated_length_m: f64,
    /// The face chainage of the last scan, m.
    pub face_chainage_m: Option<f64>,
    /// Per-scan summaries.
    pub scans: Vec<ScanSummary>,
    /// Section windows.
    pub sections: Vec<SectionReport>,
}

/// One column of the unrolled map: slice × outline-length bin, with the as-built surface
/// there (its innermost occupied cell).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Column {
    /// Slice index along the chainage.
    pub i: i32,
    /// Outline length bin.
    pub u_bin: u32,
    /// Deviation of the as-built surface (mean δ of the innermost cell), m.
    pub delta: f64,
    /// Tolerance band below, m.
    pub band_under_m: f64,
    /// Tolerance band above, m.
    pub band_over_m: f64,
    /// Surface area the column stands for, m².
    pub area_m2: f64,
}

/// Builds the raster map scan by scan and classifies it: the object a long-running
/// service keeps per heading.
#[derive(Clone, Debug)]
pub struct Detector {
    design: Design,
    grid: RasterGrid,
    map: RasterMap,
    config: DetectConfig,
    scans: Vec<ScanSummary>,
}

/// Window over which a face must cover the drivable area, m.
const FACE_WINDOW_M: f64 = 0.5;

impl Detector {
    /// A detector with an empty map over the design's raster.
    pub fn new(design: &Design, cell: CellSize, config: DetectConfig) -> Result<Detector> {
        config.validate()?;
        let grid = RasterGrid::new(design, cell, config.margin_m)?;
        Ok(Detector {
            design: design.clone(),
            map: RasterMap::new(&grid),
            grid,
            config,
            scans: Vec::new(),
        })
    }

    /// Rebuilds a detector from saved parts (map snapshots): the design, cell size and
    /// settings it was made with, its occupied cells as `(slice, table index, stats)`
    /// and its scan summaries.
    pub fn from_parts(
        design: &Design,
        cell: CellSize,
        config: DetectConfig,
        cells: &[(u32, u32, CellStats)],
        scans: Vec<ScanSummary>,
    ) -> Result<Detector> {
        let mut det = Detector::new(design, cell, config)?;
        for (i, t, s) in cells {
            det.map.insert_stats(&det.grid, *i, *t, s);
        }
        det.scans = scans;
        Ok(det)
    }

    /// The design.
    pub fn design(&self) -> &Design {
        &self.design
    }
    /// The raster grid.
    pub fn grid(&self) -> &RasterGrid {
        &self.grid
    }
    /// The occupancy map.
    pub fn map(&self) -> &RasterMap {
        &self.map
    }
    /// Every occupied cell as `(slice, table index, stats)`, in that order (for
    /// snapshots; see [`Detector::from_parts`]).
    pub fn occupied_raw(&self) -> Vec<(u32, u32, CellStats)> {
        self.map.occupied(&self.grid)
    }

    /// Mutable access to the occupancy map (free-space clearing, tests).
    pub fn map_mut(&mut self) -> &mut RasterMap {
        &mut self.map
    }
    /// The settings.
    pub fn config(&self) -> &DetectConfig {
        &self.config
    }
    /// Summaries of the scans added so far.
    pub fn scans(&self) -> &[ScanSummary] {
        &self.scans
    }

    /// Adds a scan in the lidar frame, taken with the lidar mounted by `mount` (R1, T1)
    /// and the machine at `pose` (R2, T2) in the roadway.
    pub fn add_lidar_scan(
        &mut self,
        cloud: &Cloud<Lidar>,
        mount: &Transform<Lidar, Body>,
        pose: &Transform<Body, Roadway>,
    ) -> ScanSummary {
        let mut scan = self.begin_lidar_scan(mount, pose);
        self.add_points(&mut scan, cloud);
        self.finish_scan(scan)
    }

    /// Adds a scan already in the roadway frame. With the scanner's position `origin`
    /// the range limits and free-space clearing apply; the body mask needs a pose and
    /// does not.
    pub fn add_roadway_scan(
        &mut self,
        cloud: &Cloud<Roadway>,
        origin: Option<Point<Roadway>>,
    ) -> ScanSummary {
        let mut scan = self.begin_roadway_scan(origin);
        self.add_points(&mut scan, cloud);
        self.finish_scan(scan)
    }

    /// Maps raw points through `chain` into the raster: the hot loop. Kept a free
    /// function over plain arrays so the map can be borrowed mutably beside it.
    #[allow(clippy::too_many_arguments)]
    fn map_points(
        grid: &RasterGrid,
        design: &Design,
        config: &DetectConfig,
        pts: &[[f64; 3]],
        chain: &Chain,
        removed: &mut FilterCounts,
        near: &mut u64,
        mut image: Option<&mut RangeImage>,
        mut emit: impl FnMut(u32, u32, u32, f32),
    ) -> u64 {
        let dust2 = config.faults.dust_range_m.powi(2);
        let fast = straight_station(design).map(|s| s.after(&chain.to_roadway));
        let cell = grid.cell();
        let (inv1, inv2, inv3) = (1.0 / cell.along, 1.0 / cell.across, 1.0 / cell.up);
        let (j0, nj) = grid.j_range();
        let (k0, nk) = grid.k_range();
        let slices = grid.slices() as f64;
        let field = grid.field();
        let (rmin2, rmax2) = (config.min_range_m.powi(2), config.max_range_m.powi(2));
        let mask = &config.body_mask;
        let mut in_raster = 0u64;
        for p in pts {
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                removed.non_finite += 1;
                continue;
            }
            let mut r2 = f64::INFINITY;
            if let Some(o) = chain.origin {
                let v = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
                r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                if r2 < rmin2 || r2 > rmax2 {
                    removed.out_of_range += 1;
                    continue;
                }
                if let Some(img) = image.as_deref_mut() {
                    img.add(v);
                }
            }
            if let Some(b) = &chain.to_body {
                let q = b.apply(*p);
                if mask.iter().any(|bx| bx.contains(q)) {
                    removed.body_mask += 1;
                    continue;
                }
            }
            *near += (r2 < dust2) as u64;
            let [s, y, z] = match &fast {
                Some(f) => f.apply(*p),
                None => {
                    let st = design
                        .alignment
                        .locate(Point::from_array(chain.to_roadway.apply(*p)));
                    [st.chainage, st.y, st.z]
                }
            };
            let fi = (s * inv1).floor();
            let fj = (y * inv2).floor() - j0 as f64;
            let fk = (z * inv3).floor() - k0 as f64;
            if !(fi >= 0.0
                && fi < slices
                && fj >= 0.0
                && fj < nj as f64
                && fk >= 0.0
                && fk < nk as f64)
            {
                removed.outside_raster += 1;
                continue;
            }
            emit(fi as u32, fj as u32, fk as u32, field.sample(y, z));
            in_raster += 1;
        }
        in_raster
    }

    /// Starts a lidar-frame scan to be read in pieces ([`Detector::add_points`], then
    /// [`Detector::finish_scan`]); the same as [`Detector::add_lidar_scan`] in one go.
    pub fn begin_lidar_scan(
        &self,
        mount: &Transform<Lidar, Body>,
        pose: &Transform<Body, Roadway>,
    ) -> PendingScan<Lidar> {
        let chain = Chain {
            to_body: (!self.config.body_mask.is_empty()).then(|| Affine::of(mount)),
            to_roadway: Affine::of(&mount.then(pose)),
            origin: Some([0.0; 3]),
        };
        PendingScan {
            inner: self.begin(chain),
            frame: std::marker::PhantomData,
        }
    }

    /// Starts a roadway-frame scan to be read in pieces; see [`Detector::add_roadway_scan`].
    pub fn begin_roadway_scan(&self, origin: Option<Point<Roadway>>) -> PendingScan<Roadway> {
        let chain = Chain {
            to_body: None,
            to_roadway: Affine::identity(),
            // A scanner position that is not a number can limit nothing.
            origin: origin
                .map(|o| o.to_array())
                .filter(|o| o.iter().all(|v| v.is_finite())),
        };
        PendingScan {
            inner: self.begin(chain),
            frame: std::marker::PhantomData,
        }
    }

    /// Adds a piece of a scan. With the scan checks off and no automatic face, points go
    /// straight into the map (memory bounded by the piece); otherwise they wait, 12
    /// bytes each, until [`Detector::finish_scan`] has judged the whole scan.
    pub fn add_points<F: crate::frames::Frame>(
        &mut self,
        scan: &mut PendingScan<F>,
        cloud: &Cloud<F>,
    ) {
        self.add_to(&mut scan.inner, cloud.as_slice());
    }

    /// Judges and merges a scan read in pieces.
    pub fn finish_scan<F: crate::frames::Frame>(&mut self, scan: PendingScan<F>) -> ScanSummary {
        self.finish(scan.inner)
    }

    fn begin(&self, chain: Chain) -> Pending {
        let clearing = self.config.clearing && chain.origin.is_some();
        let direct = !self.config.faults.reject && !matches!(self.config.face, FaceRule::Auto);
        Pending {
            chain,
            buf: Vec::new(),
            removed: FilterCounts::default(),
            near: 0,
            image: clearing.then(|| RangeImage::new(self.config.clear_bin_deg)),
            points: 0,
            in_raster: 0,
            direct,
            started: false,
        }
    }

    fn add_to(&mut self, p: &mut Pending, pts: &[[f64; 3]]) {
        if !p.started {
            self.map.begin_scan();
            p.started = true;
        }
        let (grid, design, config) = (&self.grid, &self.design, &self.config);
        let nk = grid.k_range().1;
        p.points += pts.len() as u64;
        if p.direct {
            let lim = self.face_limit(match config.face {
                FaceRule::Given(s) => Some(s),
                _ => None,
            });
            let map = &mut self.map;
            p.in_raster += Self::map_points(
                grid,
                design,
                config,
                pts,
                &p.chain,
                &mut p.removed,
                &mut p.near,
                p.image.as_mut(),
                |i, j, k, d| map.add_jk(grid, i, j, k, d, i < lim),
            );
        } else {
            let buf = &mut p.buf;
            buf.reserve(pts.len());
            p.in_raster += Self::map_points(
                grid,
                design,
                config,
                pts,
                &p.chain,
                &mut p.removed,
                &mut p.near,
                p.image.as_mut(),
                |i, j, k, d| buf.push((i, j * nk + k, d)),
            );
        }
    }

    fn face_limit(&self, face: Option<f64>) -> u32 {
        let e1 = self.grid.cell().along;
        face.map_or(u32::MAX, |f| {
            let l = ((f - self.config.face_setback_m) / e1 - 0.5).ceil();
            l.clamp(0.0, u32::MAX as f64) as u32
        })
    }

    fn finish(&mut self, p: Pending) -> ScanSummary {
        if !p.started {
            self.map.begin_scan();
        }
        let Pending {
            chain,
            buf,
            removed,
            near,
            image,
            points,
            in_raster,
            direct,
            ..
        } = p;
        let chain = &chain;
        let e1 = self.grid.cell().along;
        // The checks judge a machine's scan (its scanner position known); a survey file
        // registered in the roadway or mine frame is taken as it is.
        let faults = if direct || chain.origin.is_none() {
            Vec::new()
        } else {
            self.assess(points, &buf, &removed, near)
        };
        let face = match self.config.face {
            FaceRule::None => None,
            FaceRule::Given(s) => Some(s),
            FaceRule::Auto => find_face(&self.grid, self.config.face_coverage, &buf),
        };
        let mut cleared = 0;
        if faults.is_empty() || !self.config.faults.reject {
            let lim = self.face_limit(face);
            // Merge block row by block row (a counting sort on the slice's block row):
            // each row's blocks then stay in cache while its points land.
            let lo = buf.iter().map(|b| b.0).min().unwrap_or(0) / 4;
            let hi = buf.iter().map(|b| b.0).max().unwrap_or(0) / 4;
            let mut counts = vec![0u32; (hi - lo + 2) as usize];
            for b in &buf {
                counts[(b.0 / 4 - lo + 1) as usize] += 1;
            }
            for r in 1..counts.len() {
                counts[r] += counts[r - 1];
            }
            let mut order = vec![0u32; buf.len()];
            for (n, b) in buf.iter().enumerate() {
                let r = (b.0 / 4 - lo) as usize;
                order[counts[r] as usize] = n as u32;
                counts[r] += 1;
            }
            for &n in &order {
                let (i, t, d) = buf[n as usize];
                self.map.add(&self.grid, i, t, d, i < lim);
            }
            if let (Some(img), Some(o)) = (&image, chain.origin) {
                cleared = self.clear(chain, o, img);
            }
            if let Some(o) = chain.origin {
                let s_o = self
                    .design
                    .alignment
                    .locate(Point::from_array(chain.to_roadway.apply(o)))
                    .chainage;
                let behind = ((s_o - self.config.freeze_behind_m) / e1).floor();
                if behind > 0.0 {
                    self.map.freeze_before(&self.grid, behind as u32);
                }
            }
        }
        let summary = ScanSummary {
            index: self.scans.len(),
            points,
            points_in_raster: in_raster,
            face_chainage_m: face,
            cleared_cells: cleared,
            merged: faults.is_empty() || !self.config.faults.reject,
            faults,
            removed,
        };
        self.scans.push(summary.clone());
        summary
    }

    /// Checks a scan before it may change the map: the faults of issue 8 that would
    /// otherwise put a wrong picture of the roadway in front of the cutting head.
    fn assess(
        &self,
        points: u64,
        buf: &[(u32, u32, f32)],
        removed: &FilterCounts,
        near: u64,
    ) -> Vec<ScanFault> {
        let lim = &self.config.faults;
        let mut faults = Vec::new();
        let in_raster = buf.len() as u64;
        let considered = in_raster + removed.outside_raster;
        // Wrong roadway: most returns far from this design's outline.
        if considered > 0 {
            let near_design = buf
                .iter()
                .filter(|b| b.2.abs() <= lim.design_band_m as f32)
                .count() as f64;
            let fraction = near_design / considered as f64;
            if fraction < lim.min_design_fraction {
                faults.push(ScanFault::WrongRoadway {
                    near_design_fraction: fraction,
                    expected_at_least: lim.min_design_fraction,
                });
            }
        }
        // Partial scan: far fewer returns than the accepted scans before it.
        let mut prior: Vec<u64> = self
            .scans
            .iter()
            .filter(|s| s.faults.is_empty())
            .map(|s| s.points)
            .collect();
        if !prior.is_empty() {
            prior.sort_unstable();
            let median = prior[prior.len() / 2];
            if (points as f64) < lim.min_points_ratio * median as f64 {
                faults.push(ScanFault::PartialScan {
                    points,
                    expected: median,
                });
            }
        }
        // Dust: many returns right in front of the scanner.
        if points > 0 {
            let f = near as f64 / points as f64;
            if f > lim.max_dust_fraction {
                faults.push(ScanFault::Dust {
                    near_fraction: f,
                    range_m: lim.dust_range_m,
                });
            }
        }
        // Pose jump: where the map has seen the surface before, this scan's surface must
        // lie where the map's does (per unrolled column, the median difference of δ).
        if !self.map.is_empty_fast() {
            let mut cols: HashMap<(u32, u32), (f64, u32), foldhash::fast::FixedState> =
                HashMap::default();
            for &(i, t, d) in buf {
                if d.abs() <= lim.design_band_m as f32 {
                    let e = cols
                        .entry((i, self.grid.section_cell_at(t).u_bin))
                        .or_insert((0.0, 0));
                    e.0 += d as f64;
                    e.1 += 1;
                }
            }
            let mut keys: Vec<(u32, u32)> = cols
                .iter()
                .filter(|(_, v)| v.1 >= 2)
                .map(|(k, _)| *k)
                .collect();
            keys.sort_unstable();
            // A sample is enough to judge a pose, and keeps the check cheap.
            let stride = (keys.len() / 4096).max(1);
            let mut diffs = Vec::new();
            for &(i, u) in keys.iter().step_by(stride) {
                // The map's surface in this column: its innermost counted, excavated cell.
                let prior = self
                    .grid
                    .column_cells(u)
                    .iter()
                    .filter_map(|&t| self.map.get(&self.grid, i, t))
                    .filter(|st| st.hits >= self.config.min_hits && st.excavated_hits > 0)
                    .map(|st| st.delta_mean() as f64)
                    .fold(f64::INFINITY, f64::min);
                if prior.is_finite() {
                    let (sum, n) = cols[&(i, u)];
                    diffs.push((sum / n as f64 - prior).abs());
                }
            }
            if diffs.len() as u64 >= lim.min_overlap_cells {
                diffs.sort_by(f64::total_cmp);
                let median = diffs[diffs.len() / 2];
                if median > lim.max_pose_residual_m {
                    faults.push(ScanFault::PoseJump {
                        median_residual_m: median,
                        limit_m: lim.max_pose_residual_m,
                    });
                }
            }
        }
        faults
    }

    /// Free-space clearing of one scan: every occupied cell near the scanner that the
    /// scan saw through loses score. Returns the cells emptied.
    fn clear(&mut self, chain: &Chain, origin: [f64; 3], img: &RangeImage) -> u64 {
        let cell = self.grid.cell();
        let (half_min, half_diag) = (cell.half_min(), cell.half_diagonal());
        let reach = img.max_range_m().min(self.config.max_range_m);
        let o_road = Point::<Roadway>::from_array(chain.to_roadway.apply(origin));
        let o_st = self.design.alignment.locate(o_road);
        if !(o_st.chainage.is_finite() && o_st.y.is_finite() && o_st.z.is_finite()) {
            return 0;
        }
        // On a curve a cell within reach can lie farther along the chainage than the
        // reach: give it the section's half-size on top.
        let along = reach + self.design.section.outline().half_diagonal();
        let from = ((o_st.chainage - along) / cell.along).floor().max(0.0) as u32;
        let to = (((o_st.chainage + along) / cell.along).ceil().max(0.0) as u32).saturating_add(1);
        let back = chain.to_roadway.inverse();
        let mut cleared = 0;
        for (i, t) in self.map.active_cells_between(from, to) {
            let key = RasterMap::key(&self.grid, i, t);
            let c_in = back.apply(
                self.design
                    .alignment
                    .place(self.grid.centre(key))
                    .to_array(),
            );
            let v = [
                c_in[0] - origin[0],
                c_in[1] - origin[1],
                c_in[2] - origin[2],
            ];
            let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            if r2 > reach * reach || r2 < self.config.min_range_m.powi(2) {
                continue;
            }
            // The kept nearest return of each bin the cell can reach, tested against
            // the cell itself (the live map's test, `RangeImage::rays_through`).
            let rays = img.rays_through(v, half_min, half_diag, self.config.clear_noise_m);
            if rays > 0 && self.map.miss(i, t, rays) {
                cleared += 1;
            }
        }
        cleared
    }

    fn class_of(&self, key: CellKey, stats: &CellStats) -> (CellClass, CellClass, Zone) {
        let sc = self.grid.section_cell(key);
        if stats.excavated_hits == 0 {
            return (CellClass::NotExcavated, CellClass::NotExcavated, sc.zone);
        }
        let centre = match sc.zone {
            Zone::Drivable => CellClass::Under,
            Zone::Undrivable => CellClass::Over,
            _ => CellClass::Within,
        };
        let points = if stats.delta_max > sc.band_over_m {
            CellClass::Over
        } else if stats.delta_min < -sc.band_under_m {
            CellClass::Under
        } else {
            CellClass::Within
        };
        match self.config.rule {
            ClassRule::Centre => (centre, points, sc.zone),
            ClassRule::Points => (points, centre, sc.zone),
        }
    }

    /// Every counted cell (≥ `min_hits`) with its class, in cell-key order.
    pub fn classified_cells(&self) -> Vec<ClassifiedCell> {
        self.map
            .occupied(&self.grid)
            .into_iter()
            .filter(|(_, _, s)| s.hits >= self.config.min_hits)
            .map(|(i, t, stats)| {
                let key = RasterMap::key(&self.grid, i, t);
                let (class, other_rule_class, zone) = self.class_of(key, &stats);
                let centre = self.grid.centre(key);
                ClassifiedCell {
                    key,
                    centre,
                    centre_roadway: self.design.alignment.place(centre),
                    stats,
                    zone,
                    class,
                    other_rule_class,
                }
            })
            .collect()
    }

    /// The unrolled map: for each observed (slice, outline bin), the as-built surface's
    /// deviation (its innermost counted, excavated cell), sorted by (slice, bin).
    pub fn columns(&self) -> Vec<Column> {
        self.columns_between(0, self.grid.slices())
    }

    /// [`Detector::columns`] of slices `[from, to)` only.
    pub fn columns_between(&self, from: u32, to: u32) -> Vec<Column> {
        let mut best: HashMap<(i32, u32), (f32, CellKey), foldhash::fast::FixedState> =
            HashMap::default();
        for (i, t, stats) in self.map.occupied_between(&self.grid, from, to) {
            if stats.hits < self.config.min_hits || stats.excavated_hits == 0 {
                continue;
            }
            let key = RasterMap::key(&self.grid, i, t);
            let sc = self.grid.section_cell(key);
            let d = stats.delta_mean();
            let e = best.entry((key.i, sc.u_bin)).or_insert((d, key));
            if d < e.0 {
                *e = (d, key);
            }
        }
        let cell = self.grid.cell();
        let mut cols: Vec<Column> = best
            .into_iter()
            .map(|((i, u_bin), (d, key))| {
                let sc = self.grid.section_cell(key);
                let centre = self.grid.centre(key);
                let stretch = 1.0 - self.design.alignment.curvature_at(centre.chainage) * centre.y;
                Column {
                    i,
                    u_bin,
                    delta: d as f64,
                    band_under_m: sc.band_under_m as f64,
                    band_over_m: sc.band_over_m as f64,
                    area_m2: self.grid.u_bin_m() * cell.along * stretch,
                }
            })
            .collect();
        cols.sort_unstable_by_key(|c| (c.i, c.u_bin));
        cols
    }

    /// The working face the map stands for: the last face found by a merged scan (a
    /// rejected scan's face is not trusted), m.
    pub fn face_chainage_m(&self) -> Option<f64> {
        self.scans
            .iter()
            .rev()
            .filter(|s| s.merged)
            .find_map(|s| s.face_chainage_m)
    }

    /// Classifies the map and measures it.
    pub fn report(&self) -> Report {
        let cells = self.classified_cells();
        let mut removed = FilterCounts::default();
        for s in &self.scans {
            removed.non_finite += s.removed.non_finite;
            removed.out_of_range += s.removed.out_of_range;
            removed.body_mask += s.removed.body_mask;
            removed.outside_raster += s.removed.outside_raster;
        }
        let in_raster: u64 = self
            .scans
            .iter()
            .filter(|s| s.merged)
            .map(|s| s.points_in_raster)
            .sum();
        let counted: u64 = cells.iter().map(|c| c.stats.hits as u64).sum();
        // Points of merged scans that landed in the raster but in no counted cell. (Cells
        // emptied by clearing count here too: their points are no longer in the map.)
        removed.isolated = in_raster.saturating_sub(counted);
        let mut counts = ClassCounts::default();
        let mut other = ClassCounts::default();
        let mut disagree = 0;
        for c in &cells {
            counts.add(c.class);
            other.add(c.other_rule_class);
            disagree += (c.class != c.other_rule_class) as u64;
        }
        let columns = self.columns();
        let mut vol = Volumes::default();
        for c in &columns {
            vol.under += (-c.delta).max(0.0) * c.area_m2;
            vol.over += c.delta.max(0.0) * c.area_m2;
            vol.under_beyond_tolerance += (-c.delta - c.band_under_m).max(0.0) * c.area_m2;
            vol.over_beyond_tolerance += (c.delta - c.band_over_m).max(0.0) * c.area_m2;
        }
        let mut observed: Vec<i32> = columns.iter().map(|c| c.i).collect();
        observed.dedup();
        let evaluated = observed.len() as f64 * self.grid.cell().along;
        if evaluated > 0.0 {
            vol.under_per_m = vol.under / evaluated;
            vol.over_per_m = vol.over / evaluated;
        }
        let occupied = cells.len() as u64;
        Report {
            points_in: self.scans.iter().map(|s| s.points).sum(),
            points_mapped: counted,
            removed,
            occupied_cells: occupied,
            data_reduction: if counted > 0 {
                1.0 - occupied as f64 / counted as f64
            } else {
                0.0
            },
            cell_size_m: self.grid.cell(),
            rule: self.config.rule,
            cells: counts,
            cells_other_rule: other,
            rule_disagreements: disagree,
            volume_m3: vol,
            evaluated_length_m: evaluated,
            face_chainage_m: self.face_chainage_m(),
            scans: self.scans.clone(),
            sections: self.sections(&cells, &columns),
        }
    }

    fn sections(&self, cells: &[ClassifiedCell], columns: &[Column]) -> Vec<SectionReport> {
        let step = self.config.section_step_m;
        let e1 = self.grid.cell().along;
        let design_area = self.design.section.outline().area();
        let window = |s: f64| (s / step).floor() as i64;
        let mut out: std::collections::BTreeMap<i64, (SectionReport, Vec<i32>)> =
            std::collections::BTreeMap::new();
        let new_row = |w: i64| SectionReport {
            chainage_from_m: w as f64 * step,
            chainage_to_m: (w + 1) as f64 * step,
            design_area_m2: design_area,
            ..Default::default()
        };
        for c in columns {
            let s = (c.i as f64 + 0.5) * e1;
            let w = window(s);
            let (row, slices) = out.entry(w).or_insert_with(|| (new_row(w), Vec::new()));
            let du = c.area_m2 / e1;
            row.under_area_m2 += (-c.delta).max(0.0) * du;
            row.over_area_m2 += c.delta.max(0.0) * du;
            row.coverage += 1.0;
            if slices.last() != Some(&c.i) {
                slices.push(c.i);
            }
        }
        for c in cells {
            if c.class == CellClass::NotExcavated {
                continue;
            }
            let w = window(c.centre.chainage);
            let (row, _) = out.entry(w).or_insert_with(|| (new_row(w), Vec::new()));
            match c.class {
                CellClass::Under => row.cells_under += 1,
                CellClass::Over => row.cells_over += 1,
                _ => row.cells_within += 1,
            }
            let over = c.stats.delta_max as f64;
            if over > row.max_over.deviation_m {
                row.max_over = extreme(over, c.centre);
            }
            let under = -(c.stats.delta_min as f64);
            if under > row.max_under.deviation_m {
                row.max_under = extreme(under, c.centre);
            }
        }
        let u_bins = self.grid.u_bins() as f64;
        out.into_values()
            .map(|(mut row, slices)| {
                let n = slices.len().max(1) as f64;
                row.under_area_m2 /= n;
                row.over_area_m2 /= n;
                row.as_built_area_m2 = row.design_area_m2 - row.under_area_m2 + row.over_area_m2;
                row.deviation_percent =
                    100.0 * (row.as_built_area_m2 - row.design_area_m2) / row.design_area_m2;
                let slices_in_window = (step / e1).round().max(1.0);
                row.coverage /= u_bins * slices_in_window;
                row.coverage = row.coverage.min(1.0);
                row.cells_out_of_tolerance = row.cells_under + row.cells_over;
                row
            })
            .collect()
    }
}

/// A scan being read in pieces, in frame `F` ([`Detector::begin_lidar_scan`],
/// [`Detector::begin_roadway_scan`]).
#[derive(Debug)]
pub struct PendingScan<F: crate::frames::Frame> {
    inner: Pending,
    frame: std::marker::PhantomData<F>,
}

#[derive(Debug)]
struct Pending {
    chain: Chain,
    buf: Vec<(u32, u32, f32)>,
    removed: FilterCounts,
    near: u64,
    image: Option<RangeImage>,
    points: u64,
    in_raster: u64,
    /// Points went straight into the map (no checks, no automatic face).
    direct: bool,
    started: bool,
}

/// A rigid map of plain arrays, for the hot loop.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Affine {
    m: [[f64; 3]; 3],
    t: [f64; 3],
}

impl Affine {
    pub(crate) fn identity() -> Affine {
        Affine {
            m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            t: [0.0; 3],
        }
    }
    pub(crate) fn of<A: crate::frames::Frame, B: crate::frames::Frame>(
        tr: &Transform<A, B>,
    ) -> Affine {
        let r = tr.rotation();
        Affine {
            m: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            t: tr.translation(),
        }
    }
    #[inline]
    pub(crate) fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [
            m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + self.t[0],
            m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + self.t[1],
            m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + self.t[2],
        ]
    }
    /// `self ∘ first`: apply `first`, then `self`.
    pub(crate) fn after(&self, first: &Affine) -> Affine {
        let mut m = [[0.0; 3]; 3];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.m[r][k] * first.m[k][c]).sum();
            }
        }
        Affine {
            m,
            t: self.apply(first.t),
        }
    }
    /// The inverse of a rigid map.
    pub(crate) fn inverse(&self) -> Affine {
        let mut m = [[0.0; 3]; 3];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = self.m[c][r];
            }
        }
        let t = [
            -(m[0][0] * self.t[0] + m[0][1] * self.t[1] + m[0][2] * self.t[2]),
            -(m[1][0] * self.t[0] + m[1][1] * self.t[1] + m[1][2] * self.t[2]),
            -(m[2][0] * self.t[0] + m[2][1] * self.t[1] + m[2][2] * self.t[2]),
        ];
        Affine { m, t }
    }
}

/// How a scan's points reach the roadway: input → body (for the mask), input →
/// roadway, and the scanner's position in the input frame (range limits, clearing).
#[derive(Clone, Copy, Debug)]
struct Chain {
    to_body: Option<Affine>,
    to_roadway: Affine,
    origin: Option<[f64; 3]>,
}

/// On a design of one straight element, roadway → (chainage, y, z) is one rigid map;
/// the hot loop folds it into the scan's transform instead of projecting per point.
pub(crate) fn straight_station(design: &Design) -> Option<Affine> {
    let specs = design.alignment.specs();
    if specs.len() != 1 || specs[0].radius_m.is_some() {
        return None;
    }
    let (c, x, y, z) = design.alignment.frame_at(0.0);
    let m = [x, y, z];
    let t = [
        -(x[0] * c[0] + x[1] * c[1] + x[2] * c[2]),
        -(y[0] * c[0] + y[1] * c[1] + y[2] * c[2]),
        -(z[0] * c[0] + z[1] * c[1] + z[2] * c[2]),
    ];
    Some(Affine { m, t })
}

/// The first chainage where a scan's points cover `face_coverage` of the drivable area
/// of the section within [`FACE_WINDOW_M`].
pub(crate) fn find_face(
    grid: &RasterGrid,
    coverage: f64,
    located: &[(u32, u32, f32)],
) -> Option<f64> {
    let drivable = grid.count_zone(Zone::Drivable);
    if drivable == 0 {
        return None;
    }
    let words = grid.cells_per_section().div_ceil(64);
    let mut slices: HashMap<u32, Vec<u64>, foldhash::fast::FixedState> = HashMap::default();
    for &(i, t, _) in located {
        if grid.section_cell_at(t).zone != Zone::Drivable {
            continue;
        }
        let bits = slices.entry(i).or_insert_with(|| vec![0; words]);
        bits[t as usize / 64] |= 1 << (t % 64);
    }
    let mut order: Vec<u32> = slices.keys().copied().collect();
    order.sort_unstable();
    let w = (FACE_WINDOW_M / grid.cell().along).ceil().max(1.0) as u32;
    let mut union = vec![0u64; words];
    for &i in &order {
        union.iter_mut().for_each(|u| *u = 0);
        for s in i..i + w {
            if let Some(b) = slices.get(&s) {
                union.iter_mut().zip(b).for_each(|(u, b)| *u |= b);
            }
        }
        let covered: u32 = union.iter().map(|u| u.count_ones()).sum();
        if covered as f64 >= coverage * drivable as f64 {
            return Some(i as f64 * grid.cell().along);
        }
    }
    None
}

fn extreme(dev: f64, st: Station) -> Extreme {
    Extreme {
        deviation_m: dev,
        chainage_m: st.chainage,
        y_m: st.y,
        z_m: st.z,
    }
}

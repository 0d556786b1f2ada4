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
use crate::raster::{CellKey, CellSize, CellStats, RasterGrid, RasterMap, Zone};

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
        for (i, b) in self.body_mask.iter().enumerate() {
            for a in 0..3 {
                let f = format!("body_mask[{i}].max_m[{a}]");
                within(&f, b.max[a], b.min[a], 1.0e3, "m (>= min_m)")?;
            }
        }
        Ok(())
    }
}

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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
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

/// What one scan contributed.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScanSummary {
    /// Scan number, from 0.
    pub index: usize,
    /// Points in the scan.
    pub points: u64,
    /// Points that landed in the raster.
    pub points_in_raster: u64,
    /// The face chainage used for this scan, m (`None`: no face).
    pub face_chainage_m: Option<f64>,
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
            grid,
            map: RasterMap::new(),
            config,
            scans: Vec::new(),
        })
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
        let mut removed = FilterCounts::default();
        let (rmin, rmax) = (self.config.min_range_m, self.config.max_range_m);
        let mut body = Vec::with_capacity(cloud.len());
        for p in cloud.as_slice() {
            if !p.iter().all(|c| c.is_finite()) {
                removed.non_finite += 1;
                continue;
            }
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if r < rmin || r > rmax {
                removed.out_of_range += 1;
                continue;
            }
            body.push(*p);
        }
        let body = mount.apply_cloud(&Cloud::<Lidar>::assume_frame(body));
        let mask = &self.config.body_mask;
        let kept: Vec<[f64; 3]> = body
            .as_slice()
            .iter()
            .filter(|p| {
                let masked = mask.iter().any(|b| b.contains(**p));
                removed.body_mask += masked as u64;
                !masked
            })
            .copied()
            .collect();
        let roadway = pose.apply_cloud(&Cloud::<Body>::assume_frame(kept));
        self.insert(cloud.len() as u64, roadway.as_slice(), removed)
    }

    /// Adds a scan already in the roadway frame. With the scanner's position `origin`
    /// the range limits apply; the body mask needs a pose and does not.
    pub fn add_roadway_scan(
        &mut self,
        cloud: &Cloud<Roadway>,
        origin: Option<Point<Roadway>>,
    ) -> ScanSummary {
        let mut removed = FilterCounts::default();
        let (rmin, rmax) = (self.config.min_range_m, self.config.max_range_m);
        let kept: Vec<[f64; 3]> = cloud
            .as_slice()
            .iter()
            .filter(|p| {
                if !p.iter().all(|c| c.is_finite()) {
                    removed.non_finite += 1;
                    return false;
                }
                if let Some(o) = origin {
                    let r = Point::<Roadway>::from_array(**p).distance(&o);
                    if r < rmin || r > rmax {
                        removed.out_of_range += 1;
                        return false;
                    }
                }
                true
            })
            .copied()
            .collect();
        self.insert(cloud.len() as u64, &kept, removed)
    }

    fn insert(
        &mut self,
        points: u64,
        roadway: &[[f64; 3]],
        mut removed: FilterCounts,
    ) -> ScanSummary {
        let outline = self.design.section.outline();
        let mut located: Vec<(u64, f32, f64)> = Vec::with_capacity(roadway.len());
        for p in roadway {
            let st = self.design.alignment.locate(Point::from_array(*p));
            match self.grid.key_of(&st) {
                Some(key) => {
                    let delta = outline.deviation([st.y, st.z]).delta as f32;
                    located.push((self.grid.pack(key), delta, st.chainage));
                }
                None => removed.outside_raster += 1,
            }
        }
        let face = match self.config.face {
            FaceRule::None => None,
            FaceRule::Given(s) => Some(s),
            FaceRule::Auto => self.find_face(&located),
        };
        let limit = face.map_or(f64::INFINITY, |f| f - self.config.face_setback_m);
        let e1 = self.grid.cell().along;
        for &(packed, delta, _) in &located {
            let key = self.grid.unpack(packed);
            // Judge the face by the cell, not the point, so a cell is all one or the other.
            let excavated = (key.i as f64 + 0.5) * e1 < limit;
            self.map.insert(packed, delta, excavated);
        }
        let summary = ScanSummary {
            index: self.scans.len(),
            points,
            points_in_raster: located.len() as u64,
            face_chainage_m: face,
            removed,
        };
        self.scans.push(summary.clone());
        summary
    }

    /// The first chainage where this scan's points cover `face_coverage` of the
    /// drivable area of the section within [`FACE_WINDOW_M`].
    fn find_face(&self, located: &[(u64, f32, f64)]) -> Option<f64> {
        let drivable = self.grid.count_zone(Zone::Drivable);
        if drivable == 0 {
            return None;
        }
        let words = self.grid.cells_per_section().div_ceil(64);
        let mut slices: HashMap<i32, Vec<u64>, foldhash::fast::FixedState> = HashMap::default();
        for &(packed, _, _) in located {
            let key = self.grid.unpack(packed);
            if self.grid.section_cell(key).zone != Zone::Drivable {
                continue;
            }
            let t = (packed & 0xffff_ffff) as usize;
            let bits = slices.entry(key.i).or_insert_with(|| vec![0; words]);
            bits[t / 64] |= 1 << (t % 64);
        }
        let mut order: Vec<i32> = slices.keys().copied().collect();
        order.sort_unstable();
        let w = (FACE_WINDOW_M / self.grid.cell().along).ceil().max(1.0) as i32;
        let mut union = vec![0u64; words];
        for &i in &order {
            union.iter_mut().for_each(|u| *u = 0);
            for s in i..i + w {
                if let Some(b) = slices.get(&s) {
                    union.iter_mut().zip(b).for_each(|(u, b)| *u |= b);
                }
            }
            let covered: u32 = union.iter().map(|u| u.count_ones()).sum();
            if covered as f64 >= self.config.face_coverage * drivable as f64 {
                return Some(i as f64 * self.grid.cell().along);
            }
        }
        None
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
            .sorted_cells()
            .into_iter()
            .filter(|(_, s)| s.hits >= self.config.min_hits)
            .map(|(packed, stats)| {
                let key = self.grid.unpack(packed);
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
        let mut best: HashMap<(i32, u32), (f32, CellKey), foldhash::fast::FixedState> =
            HashMap::default();
        for (packed, stats) in self.map.sorted_cells() {
            if stats.hits < self.config.min_hits || stats.excavated_hits == 0 {
                continue;
            }
            let key = self.grid.unpack(packed);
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
        let in_raster: u64 = self.scans.iter().map(|s| s.points_in_raster).sum();
        let counted: u64 = cells.iter().map(|c| c.stats.hits as u64).sum();
        removed.isolated = in_raster - counted;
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
            face_chainage_m: self.scans.last().and_then(|s| s.face_chainage_m),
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

fn extreme(dev: f64, st: Station) -> Extreme {
    Extreme {
        deviation_m: dev,
        chainage_m: st.chainage,
        y_m: st.y,
        z_m: st.z,
    }
}

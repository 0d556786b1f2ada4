//! What a map says, measured the way tunnel surveyors read it: cells per class, volumes
//! between the as-built surface and the design, and section windows. The schema of
//! `report.json` (docs/report.md).
//!
//! Noise is averaged before anything is clipped: under- and over-excavation against
//! the design line are taken from each window's mean surface per outline bin (a 1 m
//! window at 5 cm holds twenty columns), so the noise of a clean wall adds no area;
//! the parts beyond the tolerance band, which noise does not reach, are taken column by
//! column so that a defect's edges stay sharp. Only observed columns count: every
//! figure comes with the observed share of the outline, and a section below the design
//! file's `min_coverage` gives no as-built area.

use std::collections::BTreeMap;

use crate::classes::{CellClass, ClassCounts, ClassRule, ClassifiedCell};
use crate::raster::CellSize;

use super::checks::ScanFault;
use super::surface::Column;

/// Points removed by each filter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FilterCounts {
    /// NaN or infinite coordinates.
    pub non_finite: u64,
    /// Nearer than the minimum or farther than the maximum range.
    pub out_of_range: u64,
    /// Inside a box of the machine's body mask.
    pub body_mask: u64,
    /// Outside the boxes, but the ray from the scanner crosses one: the body's shadow,
    /// where mixed returns off its edges hang (`crate::filter::BodyMask`). Absent in maps
    /// saved before it was counted: 0.
    #[serde(default)]
    pub body_shadow: u64,
    /// Outside the raster: before the opening point, beyond the design end, or farther
    /// from the outline than the raster margin.
    pub outside_raster: u64,
    /// In cells that are not counted (fewer than `min_hits` points, or emptied by
    /// clearing).
    pub isolated: u64,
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
    /// What is wrong with the scan, if anything (a machine's scan with faults is kept
    /// out of the map).
    pub faults: Vec<ScanFault>,
    /// What looks wrong but did not keep the scan out (survey files are not judged).
    #[serde(default)]
    pub warnings: Vec<ScanFault>,
    /// Points removed by the filters, by filter (isolated returns are counted in the
    /// report, once all scans are in).
    pub removed: FilterCounts,
}

/// Volumes between the as-built surface and the design outline, over the observed
/// columns.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Observed share of the outline surface over the evaluated length.
    pub observed_share: f64,
}

/// A place with its deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Extreme {
    /// Deviation magnitude, m (≥ 0).
    pub deviation_m: f64,
    /// Chainage of the column, m.
    pub chainage_m: f64,
    /// Section y of the column's foot on the outline, m.
    pub y_m: f64,
    /// Section z of the column's foot on the outline, m.
    pub z_m: f64,
}

/// The quantities of one section window `[from, to)`, over its observed columns.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SectionReport {
    /// Window start chainage, m.
    pub chainage_from_m: f64,
    /// Window end chainage, m.
    pub chainage_to_m: f64,
    /// Design area of the cross-section, m².
    pub design_area_m2: f64,
    /// As-built area (design − under + over), m²; `None` below the design's
    /// `min_coverage` (the unseen part is not taken as on-design).
    pub as_built_area_m2: Option<f64>,
    /// Under-excavated area of the observed outline, m².
    pub under_area_m2: f64,
    /// Over-excavated area of the observed outline, m².
    pub over_area_m2: f64,
    /// (as-built − design) / design, % (`None` with the as-built area).
    pub deviation_percent: Option<f64>,
    /// Largest over-excavation of the surface and where.
    pub max_over: Extreme,
    /// Deepest under-excavation of the surface and where.
    pub max_under: Extreme,
    /// Cells within tolerance.
    pub cells_within: u64,
    /// Cells out of tolerance (under + over).
    pub cells_out_of_tolerance: u64,
    /// Under-excavated cells.
    pub cells_under: u64,
    /// Over-excavated cells.
    pub cells_over: u64,
    /// Observed share of the window's outline surface (columns with a surface).
    pub coverage: f64,
    /// The coverage is below the design's `min_coverage`.
    pub low_coverage: bool,
    /// The alignment file's station at `chainage_from_m`, in the file's unit (LandXML,
    /// through its station equations); absent when the design has no stationing of its
    /// own (then the station is the chainage).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station_from: Option<f64>,
    /// The file's station at `chainage_to_m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station_to: Option<f64>,
}

/// The report; the schema of `report.json` (documented in `docs/report.md`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Report {
    /// Points read from all scans.
    pub points_in: u64,
    /// Points counted in counted cells.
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
    /// The face chainage of the last merged scan, m.
    pub face_chainage_m: Option<f64>,
    /// Per-scan summaries.
    pub scans: Vec<ScanSummary>,
    /// Section windows.
    pub sections: Vec<SectionReport>,
    /// Metres per unit of the sections' `station_from`/`station_to` (1 for metres, 0.3048
    /// for feet, 1200/3937 for US survey feet); absent with them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station_unit_m: Option<f64>,
}

/// What the report is made of.
pub(super) struct Parts<'a> {
    pub cell: CellSize,
    pub u_bins: u32,
    pub u_bin_m: f64,
    pub design_area_m2: f64,
    /// Section (y, z) of each bin's foot on the outline.
    pub foot: &'a [[f64; 2]],
    pub rule: ClassRule,
    pub section_step_m: f64,
    pub min_coverage: f64,
    pub cells: &'a [ClassifiedCell],
    pub columns: &'a [Column],
    pub scans: &'a [ScanSummary],
    pub face_chainage_m: Option<f64>,
}

/// Outline bins on either side of a bin whose columns join its window mean before it is
/// clipped: with a window of twenty 5 cm slices, five bins hold some 100 columns, which
/// takes the noise of a clean wall (2 cm) down to about 1 mm before the clip.
const SMOOTH_BINS: usize = 2;

/// A window's sums for one outline bin.
#[derive(Clone, Copy, Default)]
struct BinSums {
    delta: f64,
    area: f64,
    columns: u32,
    points: u64,
}

pub(super) fn build(p: &Parts) -> Report {
    let mut removed = FilterCounts::default();
    for s in p.scans {
        removed.non_finite += s.removed.non_finite;
        removed.out_of_range += s.removed.out_of_range;
        removed.body_mask += s.removed.body_mask;
        removed.body_shadow += s.removed.body_shadow;
        removed.outside_raster += s.removed.outside_raster;
    }
    let in_raster: u64 = p
        .scans
        .iter()
        .filter(|s| s.merged)
        .map(|s| s.points_in_raster)
        .sum();
    let counted: u64 = p.cells.iter().map(|c| c.points as u64).sum();
    removed.isolated = in_raster.saturating_sub(counted);
    let mut counts = ClassCounts::default();
    let mut other = ClassCounts::default();
    let mut disagree = 0;
    for c in p.cells {
        counts.add(c.class);
        other.add(c.other_rule_class);
        disagree += (c.class != c.other_rule_class) as u64;
    }
    let e1 = p.cell.along;
    let step = p.section_step_m;
    let window = |i: i32| (((i as f64 + 0.5) * e1) / step).floor() as i64;
    // Per window: per bin sums, observed slices, extremes.
    struct Win {
        bins: Vec<BinSums>,
        slices: Vec<i32>,
        columns: u64,
        row: SectionReport,
    }
    let mut wins: BTreeMap<i64, Win> = BTreeMap::new();
    let mut vol = Volumes::default();
    let new_win = |w: i64| Win {
        bins: vec![BinSums::default(); p.u_bins as usize],
        slices: Vec::new(),
        columns: 0,
        row: SectionReport {
            chainage_from_m: w as f64 * step,
            chainage_to_m: (w + 1) as f64 * step,
            design_area_m2: p.design_area_m2,
            ..Default::default()
        },
    };
    let extreme = |dev: f64, c: &Column, foot: &[[f64; 2]]| {
        let f = foot.get(c.u_bin as usize).copied().unwrap_or([0.0; 2]);
        Extreme {
            deviation_m: dev,
            chainage_m: (c.i as f64 + 0.5) * e1,
            y_m: f[0],
            z_m: f[1],
        }
    };
    for c in p.columns {
        let w = window(c.i);
        let win = wins.entry(w).or_insert_with(|| new_win(w));
        if let Some(b) = win.bins.get_mut(c.u_bin as usize) {
            b.delta += c.delta;
            b.area += c.area_m2;
            b.columns += 1;
            b.points += c.points as u64;
        }
        if win.slices.last() != Some(&c.i) {
            win.slices.push(c.i);
        }
        win.columns += 1;
        vol.under_beyond_tolerance += (-c.delta - c.band_under_m).max(0.0) * c.area_m2;
        vol.over_beyond_tolerance += (c.delta - c.band_over_m).max(0.0) * c.area_m2;
        if c.delta > win.row.max_over.deviation_m {
            win.row.max_over = extreme(c.delta, c, p.foot);
        }
        if -c.delta > win.row.max_under.deviation_m {
            win.row.max_under = extreme(-c.delta, c, p.foot);
        }
    }
    for c in p.cells {
        if c.class == CellClass::NotExcavated {
            continue;
        }
        let w = (c.centre.chainage / step).floor() as i64;
        let row = &mut wins.entry(w).or_insert_with(|| new_win(w)).row;
        match c.class {
            CellClass::Under => row.cells_under += 1,
            CellClass::Over => row.cells_over += 1,
            _ => row.cells_within += 1,
        }
    }
    let slices_in_window = (step / e1).round().max(1.0);
    let mut observed_slices = 0usize;
    let mut sections = Vec::with_capacity(wins.len());
    for (_, mut win) in wins {
        let row = &mut win.row;
        let nb = win.bins.len();
        for (u, b) in win.bins.iter().enumerate().filter(|(_, b)| b.columns > 0) {
            // The window's mean surface over this bin and its neighbours along the
            // outline (the outline is closed), each bin's mean weighted by the points it
            // stands on, then clipped: a bin whose cells hardly reach the outline (a
            // curve's bins get uneven shares of cells) cannot carry a stray's column.
            let (mut sum, mut weight) = (0.0, 0.0);
            for k in 0..=2 * SMOOTH_BINS {
                let n = &win.bins[(u + nb + k - SMOOTH_BINS) % nb];
                if n.columns > 0 {
                    let w = n.points.max(1) as f64;
                    sum += w * n.delta / n.columns as f64;
                    weight += w;
                }
            }
            let mean = sum / weight;
            vol.under += (-mean).max(0.0) * b.area;
            vol.over += mean.max(0.0) * b.area;
            row.under_area_m2 += (-mean).max(0.0) * p.u_bin_m;
            row.over_area_m2 += mean.max(0.0) * p.u_bin_m;
        }
        observed_slices += win.slices.len();
        row.coverage = (win.columns as f64 / (p.u_bins as f64 * slices_in_window)).min(1.0);
        row.low_coverage = row.coverage < p.min_coverage;
        if !row.low_coverage && row.design_area_m2 > 0.0 {
            let a = row.design_area_m2 - row.under_area_m2 + row.over_area_m2;
            row.as_built_area_m2 = Some(a);
            row.deviation_percent = Some(100.0 * (a - row.design_area_m2) / row.design_area_m2);
        }
        row.cells_out_of_tolerance = row.cells_under + row.cells_over;
        sections.push(win.row);
    }
    let evaluated = observed_slices as f64 * e1;
    if evaluated > 0.0 {
        vol.under_per_m = vol.under / evaluated;
        vol.over_per_m = vol.over / evaluated;
        vol.observed_share =
            (p.columns.len() as f64 / (observed_slices as f64 * p.u_bins as f64)).min(1.0);
    }
    let occupied = p.cells.len() as u64;
    Report {
        points_in: p.scans.iter().map(|s| s.points).sum(),
        points_mapped: counted,
        removed,
        occupied_cells: occupied,
        data_reduction: if counted > 0 {
            1.0 - occupied as f64 / counted as f64
        } else {
            0.0
        },
        cell_size_m: p.cell,
        rule: p.rule,
        cells: counts,
        cells_other_rule: other,
        rule_disagreements: disagree,
        volume_m3: vol,
        evaluated_length_m: evaluated,
        face_chainage_m: p.face_chainage_m,
        scans: p.scans.to_vec(),
        sections,
        station_unit_m: None,
    }
}

/// Gives `r`'s sections the alignment's own stations, if it has a stationing (a LandXML
/// file's, through its station equations); the chainage stays the 3D length.
pub(super) fn add_stations(r: &mut Report, alignment: &crate::design::Alignment) {
    let Some(st) = alignment.stationing() else {
        return;
    };
    let unit = st.unit_m.unwrap_or(1.0);
    r.station_unit_m = Some(unit);
    for s in &mut r.sections {
        s.station_from = Some(alignment.file_station(s.chainage_from_m) / unit);
        s.station_to = Some(alignment.file_station(s.chainage_to_m) / unit);
    }
}

//! The schema of the demo's `summary.json` (docs/report.md): every group of figures names
//! its basis — the paper's (one raw scan), the superposed, filtered map's, the plan's
//! (measured frame) and the twin's truth.

use serde::Serialize;

use cutmap_core::classes::ClassCounts;
use cutmap_core::engine::Report;
use cutmap_sim::closed_loop::Round;
use cutmap_sim::truth::Truth;

use crate::paper_basis::{PaperScan, RasterSpec};

/// The paper's figures (SPEC §6).
pub const PAPER_POINTS_PER_SCAN: u64 = 46_104;
/// The paper's occupied 10 cm cells of one scan.
pub const PAPER_CELLS_10CM: u64 = 7_040;
/// The paper's data reduction, 1 − 7,040 / 46,104.
pub const PAPER_REDUCTION: f64 = 0.847;

/// Basis of the superposed map's figures.
pub const SUPERPOSED_BASIS: &str = "all scans superposed in one global map, each with its \
     measured pose; body mask, range limits, free-space clearing and the face applied; a \
     cell counts with min_hits = 2 points; data_reduction = 1 - occupied / points_mapped \
     (points in counted cells)";

/// Basis of the plan's figures.
pub const COMPENSATION_BASIS: &str = "the plans of the compensation rounds, in the measured \
     frame: min_clearance_m is the planned ball's clearance to outline + t_pos, not the result \
     (see truth); times from the cylinder speeds";

/// One scan of the run.
#[derive(Serialize)]
pub struct ScanRow {
    /// Scan number, from 0.
    pub index: usize,
    /// Chainage of the stop, m.
    pub chainage_m: f64,
    /// Points of the scan.
    pub points: u64,
    /// Time the scan took, s (`null`: the scanner's time is not modelled).
    pub scan_time_s: Option<f64>,
}

/// The occupied cells of one superposed map.
#[derive(Serialize)]
pub struct CellsRow {
    /// Cell edge, m.
    pub cell_m: f64,
    /// Occupied (counted) cells.
    pub occupied: u64,
    /// Points in counted cells.
    pub points_mapped: u64,
    /// 1 − occupied / points_mapped.
    pub data_reduction: f64,
    /// Cells per class.
    pub cells: ClassCounts,
}

impl CellsRow {
    /// The row of a map's report.
    pub fn of(r: &Report) -> CellsRow {
        CellsRow {
            cell_m: r.cell_size_m.along,
            occupied: r.occupied_cells,
            points_mapped: r.points_mapped,
            data_reduction: r.data_reduction,
            cells: r.cells,
        }
    }
}

/// The map's classes and volumes at one stage.
#[derive(Serialize)]
pub struct Stage {
    /// Cells per class.
    pub cells: ClassCounts,
    /// Under-excavated volume, m³.
    pub volume_m3_under: f64,
    /// Over-excavated volume, m³.
    pub volume_m3_over: f64,
}

impl Stage {
    /// The stage of a map's report.
    pub fn of(r: &Report) -> Stage {
        Stage {
            cells: r.cells,
            volume_m3_under: r.volume_m3.under,
            volume_m3_over: r.volume_m3.over,
        }
    }
}

/// The paper's figures on the paper's basis.
#[derive(Serialize)]
pub struct PaperBasis {
    /// What was counted, how.
    pub basis: &'static str,
    /// The raster the cells are of (for an independent count).
    pub raster: Option<RasterSpec>,
    /// The first scan's points as counted (roadway frame), in the output folder.
    pub scan_file: String,
    /// Every scan.
    pub scans: Vec<PaperScan>,
}

/// The superposed, filtered map.
#[derive(Serialize)]
pub struct Superposed {
    /// What was counted, how.
    pub basis: &'static str,
    /// Points of all scans.
    pub points_total: u64,
    /// The 10 cm map.
    pub cells_10cm: CellsRow,
    /// The 5 cm map.
    pub cells_5cm: CellsRow,
    /// The 10 cm map before compensation.
    pub before: Stage,
    /// The 10 cm map after compensation.
    pub after: Stage,
}

/// The compensation rounds.
#[derive(Serialize)]
pub struct Compensation {
    /// What the figures are.
    pub basis: &'static str,
    /// Commands cut.
    pub commands: usize,
    /// Commands the safety check refused (reported, not cut).
    pub commands_refused: usize,
    /// Every round.
    pub rounds: Vec<Round>,
    /// Time of all rounds' plans (tramming, moves, cutting), s.
    pub cutting_time_s: f64,
    /// Time of all rounds' re-scans, s (`null` if not modelled).
    pub rescan_time_s: Option<f64>,
    /// Time of the loop: plans and re-scans, s.
    pub loop_time_s: f64,
    /// Smallest planned clearance to outline + t_pos, m.
    pub min_clearance_m: f64,
}

/// `summary.json`.
#[derive(Serialize)]
pub struct Summary {
    /// The run's scans.
    pub scans: Vec<ScanRow>,
    /// The paper's own figures.
    pub paper: serde_json::Value,
    /// The paper's figures on the paper's basis.
    pub paper_basis: PaperBasis,
    /// The superposed, filtered map.
    pub superposed: Superposed,
    /// The compensation rounds.
    pub compensation: Compensation,
    /// The twin's true surface.
    pub truth: Truth,
}

/// The paper's figures as `summary.json` gives them.
pub fn paper() -> serde_json::Value {
    serde_json::json!({
        "basis": "the paper (SPEC §6): one scan, every point, sm = 1, 10 cm cells",
        "points_per_scan": PAPER_POINTS_PER_SCAN,
        "cells_10cm": PAPER_CELLS_10CM,
        "data_reduction": PAPER_REDUCTION,
    })
}

/// Prints the scans on the paper's basis beside the paper's figures.
pub fn print_paper_basis(scans: &[ScanRow], rows: &[PaperScan]) {
    outln!("paper basis: one scan, every raw point, one point occupies a cell (sm = 1), 10 cm");
    outln!(
        "{:<32}{:>10}{:>10}{:>10}",
        "",
        "points",
        "cells",
        "reduction"
    );
    for (s, r) in scans.iter().zip(rows) {
        let took = s
            .scan_time_s
            .map_or(String::new(), |t| format!("   scan took {t:.0} s"));
        outln!(
            "{:<32}{:>10}{:>10}{:>9.1}%{took}",
            format!("scan {} (at {:.1} m)", s.index + 1, s.chainage_m),
            r.points,
            r.cells_10cm,
            100.0 * r.data_reduction
        );
        if r.points_outside_raster > 0 {
            outln!(
                "{:<32}{} points outside the raster",
                "",
                r.points_outside_raster
            );
        }
    }
    outln!(
        "{:<32}{:>10}{:>10}{:>9.1}%",
        "paper (one scan)",
        PAPER_POINTS_PER_SCAN,
        PAPER_CELLS_10CM,
        100.0 * PAPER_REDUCTION
    );
    outln!();
}

/// Prints the superposed, filtered maps with their basis.
pub fn print_superposed(points_total: u64, r10: &Report, r5: &Report) {
    outln!(
        "superposed map: {points_total} points of all scans, body mask, range limits, clearing, \
         face, min_hits = 2"
    );
    for r in [r10, r5] {
        let cm = (r.cell_size_m.along * 100.0).round();
        outln!(
            "{:<32}{:>10}{:>10}{:>9.1}%   under {}, over {}, within {}, face {}",
            format!("superposed ({cm} cm)"),
            r.points_mapped,
            r.occupied_cells,
            100.0 * r.data_reduction,
            r.cells.under,
            r.cells.over,
            r.cells.within,
            r.cells.not_excavated
        );
    }
    outln!(
        "removed by filters (10 cm): body {}, body's shadow {}, range {}, outside raster {}, isolated {}",
        r10.removed.body_mask,
        r10.removed.body_shadow,
        r10.removed.out_of_range,
        r10.removed.outside_raster,
        r10.removed.isolated
    );
}

/// Prints the compensation rounds, station by station.
pub fn print_rounds(rounds: &[Round]) {
    let opt = |t: Option<f64>| t.map_or("—".to_string(), |t| format!("{t:.1} s"));
    for r in rounds {
        outln!(
            "round {}: {} station{}, {} commands cut ({} refused by the re-check, {} unreachable), \
             {:.0} s (tram {:.1} s, retract {:.1} s); re-scans {} cleared {} cells; \
             under-excavated cells {} → {}",
            r.round,
            r.stations.len(),
            if r.stations.len() == 1 { "" } else { "s" },
            r.commands,
            r.refused,
            r.unreachable,
            r.time_s,
            r.tram_time_s,
            r.retract_time_s,
            opt(r.scan_time_s),
            r.cleared_cells,
            r.under_before,
            r.under_after
        );
        if let Some(t) = r.leave_time_s {
            outln!("  boom to its travel state before the first tram: {t:.1} s");
        }
        for why in &r.leave_refused {
            outln!("    refused: {why}");
        }
        for s in &r.stations {
            outln!(
                "  station at {:.2} m ({:+.2} m left): {} targets, {} commands (retract {}), \
                 tram {}, first move {}, retract {}, {:.0} s",
                s.chainage_m,
                s.left_m,
                s.targets,
                s.commands,
                s.retract_commands,
                opt(s.tram_time_s),
                opt(s.start_move_time_s),
                opt(s.retract_time_s),
                s.time_s
            );
            for why in &s.refused {
                outln!("    refused: {why}");
            }
        }
        outln!("  {}", r.station_summary);
    }
}

/// Prints the twin's truth.
pub fn print_truth(t: &Truth) {
    outln!("truth (the twin's true surface, not a map):");
    outln!(
        "  under-excavated (inside outline − t_neg): {:.3} m² before, {:.3} m² after (floor {:.3} → {:.3} m²)",
        t.under_area_m2_before,
        t.under_area_m2_after,
        t.floor_under_area_m2_before,
        t.floor_under_area_m2_after
    );
    outln!(
        "  over-excavated (beyond outline + t_pos):  {:.3} m² before, {:.3} m² after ({} → {} 10 cm patches)",
        t.over_area_m2_before, t.over_area_m2_after, t.over_cells_10cm_before, t.over_cells_10cm_after
    );
    outln!(
        "  deepest cut beyond the outline {:.3} m, beyond outline + t_pos {:.3} m ({} nodes cut)",
        t.max_cut_beyond_outline_m,
        t.max_cut_beyond_tolerance_m,
        t.nodes_cut
    );
}

//! What a message says: a scan's summary, the sections it changed, a plan and its release,
//! the as-built surface of slices that changed.
//! The field names and units are the ones `state.json` and the report use (docs/live.md,
//! docs/report-schema.md); a section is the report's own `SectionReport`, so what the office
//! stores is, field by field, what the machine reported.
//!
//! A reader ignores fields it does not know: a field added within version 1 (optional, so
//! an older machine's messages still read) does not stop an older office.

use serde::{Deserialize, Serialize};

use cutmap_core::classes::ClassCounts;
use cutmap_core::engine::{SectionReport, Volumes};

use crate::surface::SurfaceRows;

/// The message's content; its `kind` is the last part of the key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "body", rename_all = "snake_case")]
pub enum Body {
    /// One scan handled (mapped, rejected by the scan checks, or refused before them).
    Scan(ScanSummary),
    /// The section results of the window the scan re-reported.
    Sections(SectionsUpdate),
    /// A plan made, or a change of its release.
    Plan(PlanEvent),
    /// The as-built surface of a run of slices that changed.
    Surface(SurfaceRows),
}

impl Body {
    /// The key's last part.
    pub fn kind(&self) -> &'static str {
        match self {
            Body::Scan(_) => "scan",
            Body::Sections(_) => "sections",
            Body::Plan(_) => "plan",
            Body::Surface(_) => "surface",
        }
    }
}

/// One scan handled.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScanSummary {
    /// Its number among the map's scans (mapped or rejected), from 1; none when refused.
    pub map_scan: Option<u64>,
    /// The scan's header stamp, ns.
    pub stamp_ns: i64,
    /// `mapped`, `rejected` or `refused`.
    pub outcome: String,
    /// Why, for a rejected or refused scan (the faults).
    pub reasons: Vec<String>,
    /// Points decoded (finite).
    pub points: u64,
    /// Points that landed in the raster.
    pub points_in_raster: u64,
    /// Body origin in the roadway frame (m) and the machine file's angles (degrees).
    pub pose: Option<[f64; 6]>,
    /// The machine's chainage, m.
    pub chainage_m: Option<f64>,
    /// The map's working face, m.
    pub face_chainage_m: Option<f64>,
    /// Received → state written, ms.
    pub latency_ms: f64,
    /// Mapped again from the machine's recording at start (crash recovery).
    pub recovered: bool,
}

/// The window around the machine, re-reported after a scan the engine saw.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SectionsUpdate {
    /// The scan (`map_scan`) after which this is the window's state.
    pub map_scan: u64,
    /// Chainage range, m.
    pub from_m: f64,
    /// Chainage range, m.
    pub to_m: f64,
    /// Cells per class in the window.
    pub cells: ClassCounts,
    /// Volumes over the window's observed columns.
    pub volume_m3: Volumes,
    /// The window's sections, in chainage order (the report's `sections`).
    pub sections: Vec<SectionReport>,
    /// Where each section lies in the mine: its floor centreline from `chainage_from_m` to
    /// `chainage_to_m` as mine-frame points `[x, y, z]` (m, to the mm), one line per
    /// section in the order of `sections`, to a chord error of 1 mm (a straight section is
    /// its two ends). Empty when the design does not place the roadway in the mine (no
    /// `[placement]`, no LandXML alignment). Added within version 1: an older machine
    /// sends none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub centrelines_mine: Vec<Vec<[f64; 3]>>,
}

/// Mine-frame coordinates a message may state, m (any mine grid, national ones
/// included: written in full, they read back the same from either store).
pub const MAX_COORD_M: f64 = 1.0e9;

/// A coordinate a message may state (finite, within ±[`MAX_COORD_M`]).
pub(crate) fn in_the_mine(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_COORD_M
}

/// Most points of one section's centreline (a 100 m section on the tightest curve needs
/// some 1,000).
pub const MAX_CENTRELINE_POINTS: usize = 10_001;

impl SectionsUpdate {
    /// Checks that the centrelines, where there are any, are one per section, each of two
    /// to [`MAX_CENTRELINE_POINTS`] points within ±[`MAX_COORD_M`].
    pub fn check_centrelines(&self) -> Result<(), String> {
        if self.centrelines_mine.is_empty() {
            return Ok(());
        }
        if self.centrelines_mine.len() != self.sections.len() {
            return Err(format!(
                "centrelines_mine: {} lines for {} sections: expected one per section",
                self.centrelines_mine.len(),
                self.sections.len()
            ));
        }
        for (i, line) in self.centrelines_mine.iter().enumerate() {
            if line.len() < 2 || line.len() > MAX_CENTRELINE_POINTS {
                return Err(format!(
                    "centrelines_mine[{i}]: {} points: expected 2 to {MAX_CENTRELINE_POINTS}",
                    line.len()
                ));
            }
            if let Some(p) = line.iter().find(|p| p.iter().any(|v| !in_the_mine(*v))) {
                return Err(format!(
                    "centrelines_mine[{i}]: point {p:?}: expected coordinates within ±{MAX_COORD_M:e} m"
                ));
            }
        }
        Ok(())
    }
}

/// A plan, as made or as its release changed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanEvent {
    /// The plan's id (never reused on the machine's state folder).
    pub plan_id: u64,
    /// The last scan whose inputs were this plan's.
    pub current_at_scan: u64,
    /// `planned`, `approved`, `sent`, `done`, `withdrawn` or `refused`.
    pub phase: String,
    /// Who approved or withdrew it and why, when.
    pub phase_note: Option<String>,
    /// Why there is no plan.
    pub refused: Option<String>,
    /// Regions planned.
    pub regions: usize,
    /// Targets that cannot be cut from this pose.
    pub unreachable: usize,
    /// Time to run, s.
    pub total_time_s: f64,
    /// Smallest clearance of the independent safety re-check, m.
    pub min_clearance_m: Option<f64>,
    /// Setpoints the controller acknowledged so far.
    pub acknowledged: usize,
    /// Setpoints in the plan.
    pub commands: usize,
    /// Every setpoint, in order — in the `approved` event only (the record of what was
    /// released to the controller); empty in the others.
    pub setpoints: Vec<PlanSetpoint>,
}

/// One setpoint of a plan.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanSetpoint {
    /// Position in the plan, from 0.
    pub index: usize,
    /// Station, from 0.
    pub station: usize,
    /// The station's chainage, m.
    pub station_chainage_m: f64,
    /// The station's offset from the centre line, m (left +).
    pub station_left_m: f64,
    /// `cut`, `retreat` or `retract`.
    pub kind: String,
    /// θ1, slewing, degrees.
    pub theta1_deg: f64,
    /// θ2, lifting, degrees.
    pub theta2_deg: f64,
    /// d, telescopic extension, m.
    pub d_m: f64,
    /// The four cylinder strokes: slewing left, slewing right, lifting, telescopic, m.
    pub strokes_m: [f64; 4],
    /// Arrival time from the plan's start, s.
    pub time_s: f64,
    /// Target chainage, m.
    pub target_chainage_m: f64,
    /// Target section y (left +), m.
    pub target_y_m: f64,
    /// Target section z, m.
    pub target_z_m: f64,
}

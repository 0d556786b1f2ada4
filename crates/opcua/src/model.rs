//! The information model: every node the controller sees, its name, type and meaning
//! (docs/opcua.md is this table in prose; a test keeps the two the same).
//!
//! One object `Cutmap` under the server's `Objects` folder, in the namespace
//! [`NAMESPACE`], with a folder per concern. Node ids are strings, `Cutmap.<Folder>.<Name>`,
//! so a PLC can address them without browsing. Units are in the names (`_m`, `_deg`,
//! `_m2`, `_m3`, `_ms`): a PLC programmer reads the unit where the value is.

/// The namespace URI of cutmap's nodes.
pub const NAMESPACE: &str = "urn:cutmap:live";
/// The object everything is under (in `Objects`).
pub const ROOT: &str = "Cutmap";

/// A variable's data type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    /// Double (64-bit float).
    Double,
    /// UInt32.
    UInt32,
    /// UInt64.
    UInt64,
    /// Int64.
    Int64,
    /// Boolean.
    Boolean,
    /// String.
    String,
}

/// One variable of the model.
#[derive(Clone, Copy, Debug)]
pub struct Var {
    /// Folder under `Cutmap`.
    pub folder: &'static str,
    /// Browse name.
    pub name: &'static str,
    /// Data type.
    pub ty: Ty,
    /// A one-dimensional array of `ty`.
    pub array: bool,
    /// Written by the controller (operators only); all others are read-only outputs.
    pub input: bool,
    /// What it is.
    pub doc: &'static str,
}

impl Var {
    /// Its node id's string: `Cutmap.<folder>.<name>`.
    pub fn id(&self) -> String {
        format!("{ROOT}.{}.{}", self.folder, self.name)
    }
}

const fn v(folder: &'static str, name: &'static str, ty: Ty, doc: &'static str) -> Var {
    Var {
        folder,
        name,
        ty,
        array: false,
        input: false,
        doc,
    }
}
const fn a(folder: &'static str, name: &'static str, ty: Ty, doc: &'static str) -> Var {
    Var {
        folder,
        name,
        ty,
        array: true,
        input: false,
        doc,
    }
}
const fn input(
    folder: &'static str,
    name: &'static str,
    ty: Ty,
    array: bool,
    doc: &'static str,
) -> Var {
    Var {
        folder,
        name,
        ty,
        array,
        input: true,
        doc,
    }
}

use Ty::{Boolean, Double, UInt32, UInt64};

/// Every variable, in the order docs/opcua.md lists them.
pub const VARIABLES: &[Var] = &[
    // What the PLC writes.
    input("Controller", "Strokes_m", Double, true,
        "the four cylinder displacement sensors, m, as [slew_left, slew_right, lift, telescopic] (each relative to its length at θ = 0, as the machine file's stroke limits); written as one array"),
    input("Controller", "Pose", Double, true,
        "the machine's pose, if the PLC has one: [x, y, z] m in the roadway frame and the machine file's three navigation angles, degrees; stamped with the write's source timestamp (the lidar's clock; the server's time if none). It becomes a PoseStamped on the configured pose topic, recorded and matched to scans like a driver's"),
    input("Controller", "Heartbeat", UInt32, false,
        "a counter the PLC changes at least every heartbeat period; a value that stops changing for longer than the timeout withdraws a released plan and raises Faults.HeartbeatLost"),
    // What cutmap makes of the strokes.
    v("Boom", "Valid", Boolean, "the last strokes written were accepted (false after a refused write: the values below are then the last good ones)"),
    v("Boom", "Theta1_deg", Double, "slewing angle θ1 from the slewing strokes, degrees (left +)"),
    v("Boom", "Theta2_deg", Double, "lifting angle θ2 from the lift stroke, degrees (up +)"),
    v("Boom", "Extension_m", Double, "telescopic extension d, m"),
    a("Boom", "HeadPosition_m", Double, "cutting-head ball centre in the machine body frame [x forward, y left, z up], m"),
    v("Boom", "StrokesAgeMs", Double, "time since the strokes were written, ms, when the state was last published"),
    // The last scan and the region around the machine.
    v("Detection", "Scan", UInt64, "the last scan the engine saw (its number in the map)"),
    v("Detection", "ScanMapped", Boolean, "the last scan was mapped (false: the scan checks kept it out)"),
    v("Detection", "ScanReasons", Ty::String, "why the last scan was kept out or refused, empty if mapped"),
    v("Detection", "LatencyMs", Double, "the last scan's latency: received → state written, ms"),
    v("Detection", "FaceChainage_m", Double, "the working face's chainage, m (NaN: not seen yet)"),
    v("Detection", "WindowFrom_m", Double, "the window around the machine: first chainage, m"),
    v("Detection", "WindowTo_m", Double, "the window around the machine: last chainage, m"),
    v("Detection", "UnderCells", UInt64, "under-excavated cells in the window"),
    v("Detection", "OverCells", UInt64, "over-excavated cells in the window"),
    v("Detection", "WithinCells", UInt64, "cells within tolerance in the window"),
    v("Detection", "UnderVolume_m3", Double, "rock left inside the design outline in the window, m³"),
    v("Detection", "OverVolume_m3", Double, "rock cut beyond the design outline in the window, m³"),
    a("Sections", "From_m", Double, "each section window's first chainage, m"),
    a("Sections", "To_m", Double, "each section window's last chainage, m"),
    a("Sections", "UnderArea_m2", Double, "each section's under-excavated area, m²"),
    a("Sections", "OverArea_m2", Double, "each section's over-excavated area, m²"),
    a("Sections", "MaxUnder_m", Double, "each section's deepest under-excavation, m"),
    a("Sections", "MaxOver_m", Double, "each section's largest over-excavation, m"),
    a("Sections", "Coverage", Double, "each section's observed share of its outline (0–1)"),
    // The newest plan, whatever its phase.
    v("Plan", "PlanId", UInt64, "the newest plan's id (0: none yet)"),
    v("Plan", "Phase", Ty::String, "planned, approved, sent, done, withdrawn or refused (empty: none)"),
    v("Plan", "Note", Ty::String, "who approved or withdrew it and why; why it was refused"),
    v("Plan", "Setpoints", UInt32, "setpoints in the plan"),
    v("Plan", "Acknowledged", UInt32, "setpoints the controller acknowledged so far"),
    v("Plan", "TotalTime_s", Double, "time to run the plan, s"),
    // Only a released (approved or sent) plan's setpoints; empty otherwise.
    v("Released", "PlanId", UInt64, "the released plan's id; 0 when no plan is released (then every array here is empty)"),
    a("Released", "Theta1_deg", Double, "θ1 of each setpoint, degrees"),
    a("Released", "Theta2_deg", Double, "θ2 of each setpoint, degrees"),
    a("Released", "Extension_m", Double, "d of each setpoint, m"),
    a("Released", "SlewLeft_m", Double, "left slewing cylinder stroke of each setpoint, m"),
    a("Released", "SlewRight_m", Double, "right slewing cylinder stroke of each setpoint, m"),
    a("Released", "Lift_m", Double, "lift cylinder stroke of each setpoint, m"),
    a("Released", "Telescopic_m", Double, "telescopic cylinder stroke of each setpoint, m"),
    a("Released", "Cut", Boolean, "true: a cutting setpoint; false: a retreat"),
    a("Released", "Time_s", Double, "each setpoint's arrival time from the plan's start, s"),
    a("Released", "Station", UInt32, "each setpoint's station, from 0 (a plan over several stations: tram between them)"),
    a("Released", "StationChainage_m", Double, "where the body origin must stand for each setpoint: chainage, m"),
    a("Released", "StationLeft_m", Double, "… and lateral offset from the centre line, m (left +); AcknowledgeSetpoint refuses a setpoint unless the last scan put the machine within 0.25 m of both"),
    // Where the machine stands against the design alignment.
    v("Guidance", "Chainage_m", Double, "the machine's chainage, m"),
    v("Guidance", "LateralOffset_m", Double, "the body's offset from the alignment, m (left +)"),
    v("Guidance", "Height_m", Double, "the body origin's height above the design grade, m"),
    v("Guidance", "HeadingError_deg", Double, "body heading − alignment azimuth, degrees (left +)"),
    v("Guidance", "PitchError_deg", Double, "body pitch − design gradient, degrees (up +)"),
    v("Guidance", "Roll_deg", Double, "body roll, degrees"),
    v("Guidance", "ToFace_m", Double, "distance to the working face, m (NaN: face not seen)"),
    v("Guidance", "Correction", Ty::String, "the correction to make, in words"),
    // What went wrong.
    v("Faults", "HeartbeatLost", Boolean, "the controller's heartbeat is missing or stopped: nothing is released"),
    v("Faults", "Message", Ty::String, "the active fault, in words (empty: none)"),
    v("Faults", "LastRefusal", Ty::String, "the last write or call cutmap refused, and why"),
    v("Faults", "Refusals", UInt64, "writes and calls refused since start"),
];

/// A method of `Cutmap`: name, input arguments (name, type), what it does.
pub struct Method {
    /// Browse name (node id `Cutmap.<name>`).
    pub name: &'static str,
    /// Input arguments.
    pub inputs: &'static [(&'static str, Ty)],
    /// What it does.
    pub doc: &'static str,
}

/// Every method; each returns one String (what was done) or a Bad status (why not, also
/// in `Faults.LastRefusal`). Operators only.
pub const METHODS: &[Method] = &[
    Method {
        name: "RequestPlan",
        inputs: &[],
        doc: "make a new plan now from the current map and the boom's strokes (withdraws the current one)",
    },
    Method {
        name: "ApprovePlan",
        inputs: &[("PlanId", UInt64)],
        doc: "release the newest plan, by its id, to the controller",
    },
    Method {
        name: "AcknowledgeSetpoint",
        inputs: &[("PlanId", UInt64), ("Index", UInt32)],
        doc: "the controller takes setpoint Index (in order, from 0) of the released plan; refused unless the plan is still released",
    },
    Method {
        name: "Abort",
        inputs: &[],
        doc: "withdraw the current plan",
    },
];

/// The variable named `folder.name`, if the model has it.
pub fn find(folder: &str, name: &str) -> Option<&'static Var> {
    VARIABLES
        .iter()
        .find(|v| v.folder == folder && v.name == name)
}

/// The folders, in order of first appearance.
pub fn folders() -> Vec<&'static str> {
    let mut f: Vec<&'static str> = Vec::new();
    for v in VARIABLES {
        if !f.contains(&v.folder) {
            f.push(v.folder);
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn docs_list_every_node_with_its_type() {
        let doc = include_str!("../../../docs/opcua.md");
        for v in VARIABLES {
            let ty = format!("{:?}{}", v.ty, if v.array { "[]" } else { "" });
            let row = format!("| `{}.{}` | {ty} |", v.folder, v.name);
            assert!(doc.contains(&row), "docs/opcua.md lacks the row {row}");
        }
        for m in METHODS {
            assert!(
                doc.contains(&format!("`{}(", m.name)),
                "docs/opcua.md lacks {}",
                m.name
            );
        }
    }

    #[test]
    fn names_are_unique() {
        let mut ids: Vec<String> = VARIABLES.iter().map(Var::id).collect();
        ids.sort();
        let n = ids.len();
        ids.dedup();
        assert_eq!(ids.len(), n);
    }
}

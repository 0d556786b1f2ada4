//! The live process's latest state (`<state>/state.json`, rewritten after every scan) and
//! its events (`<state>/events.jsonl`, a line per scan). Everything that shows the live
//! state — `cutmap live --status`, the operator's page, the controller interface — reads
//! these, never a second computation.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use cutmap_core::classes::ClassCounts;
use cutmap_core::engine::{ScanFault, SectionReport, Volumes};
use cutmap_core::kinematics::CylinderStrokes;
use cutmap_core::plan::CommandKind;
use cutmap_io::ros2::LogPosition;

/// The state file's name in `--state DIR`.
pub const STATE_FILE: &str = "state.json";
/// The event log's name.
pub const EVENTS_FILE: &str = "events.jsonl";
/// The version of `state.json`'s and `events.jsonl`'s layout (docs/live.md).
pub const STATE_FORMAT: u32 = 5;

/// What happened to one scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// In the map.
    Mapped,
    /// Given to the engine, whose scan checks kept it out of the map.
    Rejected,
    /// Not given to the engine: undecodable, no pose, a clock that jumped.
    Refused,
}

/// One scan's event: a line of `events.jsonl`, and the state's `last_scan`.
#[derive(Clone, Debug, Serialize)]
pub struct ScanEvent {
    /// Scans handled by this process so far, from 1.
    pub seq: u64,
    /// For a scan the engine saw (mapped or rejected): its number among the map's scans,
    /// from 1, counting the snapshot's (so it does not restart with the process). A scan
    /// mapped again by a recovery can get another number than it had in the crashed run
    /// (the recovery also maps the scans that run skipped).
    pub map_scan: Option<u64>,
    /// Where the scan is in the recording.
    pub log: LogPosition,
    /// The scan's header stamp, ns.
    pub stamp_ns: i64,
    /// What happened.
    pub outcome: Outcome,
    /// Why, for a rejected or refused scan.
    pub reasons: Vec<String>,
    /// Points decoded (finite).
    pub points: u64,
    /// Points that landed in the raster.
    pub points_in_raster: u64,
    /// Distance from the stamp to the pose used, ms.
    pub pose_gap_ms: Option<f64>,
    /// The pose used: body origin in the roadway frame (m) and the machine file's three
    /// angles (degrees), as the map records it.
    pub pose: Option<[f64; 6]>,
    /// The machine's chainage, m.
    pub chainage_m: Option<f64>,
    /// Received → state written, ms (the live loop's latency).
    pub latency_ms: f64,
    /// Of which the map update (engine), ms.
    pub map_ms: f64,
    /// Of which the window report, ms (the plan is made on its own thread: `plans.jsonl`).
    pub report_ms: f64,
    /// Scans replaced in the mailbox before this one was taken (so far).
    pub skipped_so_far: u64,
    /// Whether the scan came from the recording at start (crash recovery).
    pub recovered: bool,
    /// Wall clock when the state was written, s since 1970.
    pub done_unix_s: f64,
}

/// Counters since the process started.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Counters {
    /// PointCloud2 messages received (and recorded).
    pub scans_received: u64,
    /// Pose messages received (and recorded).
    pub poses_received: u64,
    /// Scans in the map.
    pub scans_mapped: u64,
    /// Scans the engine's checks kept out of the map.
    pub scans_rejected: u64,
    /// Scans refused before the engine.
    pub scans_refused: u64,
    /// Scans replaced by a newer one before they could be mapped (back-pressure).
    pub scans_skipped: u64,
    /// Messages refused on arrival (wrong type hash, unknown key, bad pose).
    pub messages_refused: u64,
    /// Scans replayed from the recording at start.
    pub scans_recovered: u64,
}

/// The region around the machine after the last scan.
#[derive(Clone, Debug, Serialize)]
pub struct Window {
    /// Chainage range, m.
    pub from_m: f64,
    /// Chainage range, m.
    pub to_m: f64,
    /// Cells per class.
    pub cells: ClassCounts,
    /// Volumes over the observed columns.
    pub volume_m3: Volumes,
    /// Section windows.
    pub sections: Vec<SectionReport>,
}

/// The re-cut planned from the machine's pose after a scan (on the planning thread:
/// `planner.rs`).
#[derive(Clone, Debug, Serialize)]
pub struct PlanState {
    /// Plan id: the `map_scan` of the scan it was planned after, or the next number after
    /// the last id given on this state folder (`plans.jsonl`) where that is higher — a
    /// recovery maps the scans a run skipped, so the numbers after a snapshot can shift.
    /// Never reused on the folder.
    pub plan_id: u64,
    /// The last scan (`map_scan`) whose plan inputs (under-excavated cells, face, pose)
    /// were this plan's: the plan is current for the map as of that scan.
    pub current_at_scan: u64,
    /// Scan received → plan written, ms.
    pub latency_ms: f64,
    /// Of which making and checking the plan, ms.
    pub plan_ms: f64,
    /// Setpoints.
    pub commands: usize,
    /// Regions.
    pub regions: usize,
    /// Targets that cannot be cut from this pose.
    pub unreachable: usize,
    /// Time to run, s.
    pub total_time_s: f64,
    /// Smallest clearance of the independent re-check, m.
    pub min_clearance_m: Option<f64>,
    /// Why there is no plan (no boom in the machine file, the safety re-check failed…).
    pub refused: Option<String>,
    /// Stations the machine must stand at (with a crawler speed in the machine file), in
    /// tramming order from where it is.
    pub stations: Option<usize>,
    /// The first station's chainage, m.
    pub first_station_chainage_m: Option<f64>,
    /// Where the plan is in its release (`release.rs`): planned, approved, sent, done,
    /// withdrawn or refused.
    pub phase: Phase,
    /// Setpoints the controller acknowledged (took) so far.
    pub acknowledged: usize,
    /// Who approved or withdrew it and why, when.
    pub phase_note: Option<String>,
    /// Every setpoint, in order (over all stations).
    pub setpoints: Vec<Setpoint>,
}

/// A plan's release (`release.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Made and checked; waiting for an operator.
    Planned,
    /// An operator released it to the controller.
    Approved,
    /// The controller took its first setpoint (and is taking the others in order).
    Sent,
    /// The controller took every setpoint.
    Done,
    /// Withdrawn: aborted, or a newer scan changed what it was made of.
    Withdrawn,
    /// There is no plan (see `refused`).
    Refused,
}

impl Phase {
    /// Its name, as `state.json` spells it.
    pub fn word(self) -> &'static str {
        match self {
            Phase::Planned => "planned",
            Phase::Approved => "approved",
            Phase::Sent => "sent",
            Phase::Done => "done",
            Phase::Withdrawn => "withdrawn",
            Phase::Refused => "refused",
        }
    }
}

/// One setpoint of a plan, as the page and the controller show it.
#[derive(Clone, Debug, Serialize)]
pub struct Setpoint {
    /// Position in the plan, from 0 (over all stations).
    pub index: usize,
    /// Station, from 0 (0 for a plan from the machine's pose).
    pub station: usize,
    /// Where the body origin must stand for this setpoint: the station's chainage, m …
    pub station_chainage_m: f64,
    /// … and lateral offset from the centre line, m (left +). For a plan from the
    /// machine's pose, the pose it was planned from.
    pub station_left_m: f64,
    /// Cut or retreat.
    pub kind: CommandKind,
    /// θ1, slewing, degrees.
    pub theta1_deg: f64,
    /// θ2, lifting, degrees.
    pub theta2_deg: f64,
    /// d, telescopic extension, m.
    pub d_m: f64,
    /// The four cylinder strokes, m.
    pub strokes: CylinderStrokes,
    /// Arrival time from the plan's start, s.
    pub time_s: f64,
    /// Target chainage, m.
    pub target_chainage_m: f64,
    /// Target section y (left +), m.
    pub target_y_m: f64,
    /// Target section z (above the floor centreline), m.
    pub target_z_m: f64,
}

impl PlanState {
    /// An empty plan after scan `plan_id` (no command yet), to be filled in.
    pub fn new(plan_id: u64) -> PlanState {
        PlanState {
            plan_id,
            current_at_scan: plan_id,
            latency_ms: 0.0,
            plan_ms: 0.0,
            commands: 0,
            regions: 0,
            unreachable: 0,
            total_time_s: 0.0,
            min_clearance_m: None,
            refused: None,
            stations: None,
            first_station_chainage_m: None,
            phase: Phase::Planned,
            acknowledged: 0,
            phase_note: None,
            setpoints: Vec::new(),
        }
    }

    /// No plan, and why, after scan `plan_id`.
    pub fn refused(plan_id: u64, why: &str) -> PlanState {
        PlanState {
            refused: Some(why.to_string()),
            phase: Phase::Refused,
            ..PlanState::new(plan_id)
        }
    }
}

/// `state.json`.
#[derive(Clone, Debug, Serialize)]
pub struct LiveState {
    /// [`STATE_FORMAT`].
    pub format: u32,
    /// Where scans come from.
    pub source: String,
    /// Process id (another shell's `--status` says whether it still runs).
    pub pid: u32,
    /// Wall clock of this state, s since 1970.
    pub updated_unix_s: f64,
    /// Counters.
    pub counters: Counters,
    /// Scans in the map (all runs: the snapshot's and this one's).
    pub map_scans: usize,
    /// Counted cells per class, whole map.
    pub map_cells: ClassCounts,
    /// The working face, m.
    pub face_chainage_m: Option<f64>,
    /// The last scan.
    pub last_scan: Option<ScanEvent>,
    /// Around the machine.
    pub window: Option<Window>,
    /// The newest plan made.
    pub plan: Option<PlanState>,
    /// A newer plan, after this scan, is being made: `plan` is of an earlier map or pose
    /// until it replaces it.
    pub plan_pending: Option<u64>,
    /// Scans in the last snapshot, and where the recording stood.
    pub snapshot_scans: usize,
    /// The machine against the design alignment at the last scan's pose.
    pub guidance: Option<crate::guidance::Guidance>,
    /// Faults of the last scan the engine saw, as the engine names them.
    pub last_faults: Vec<ScanFault>,
    /// The process's peak resident memory so far, KiB (Linux `VmHWM`; 0 elsewhere).
    pub peak_rss_kib: u64,
    /// Its resident memory now, KiB (`VmRSS`).
    pub rss_kib: u64,
    /// How long the previous state write took to publish to the operator's page and the
    /// OPC UA server, ms (0 with neither): what publishing adds to the worker's turn.
    pub publish_ms: f64,
    /// How long the last scan's messages to the mine (`[publish]`: the outbox append and
    /// the put to Zenoh and MQTT; a plan event too, when one was made) took, ms (0 without
    /// `[publish]`).
    pub outbox_ms: f64,
}

/// (peak, current) resident memory of this process, KiB, from `/proc/self/status`.
pub fn memory_kib() -> (u64, u64) {
    let text = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// Seconds since 1970 now.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Writes `state.json` by rename (a reader never sees half a file). No fsync: the state is
/// rewritten every scan and rebuilt from the snapshot and the recording after a crash.
/// `text` is the state encoded once: the page is sent the same text.
pub fn write_state(dir: &Path, text: &str) -> std::io::Result<()> {
    let tmp = dir.join(".state.json.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, dir.join(STATE_FILE))
}

/// Appends one line to `events.jsonl` (flushed: another shell tails it).
pub fn append_event(f: &mut std::fs::File, e: &ScanEvent) -> std::io::Result<()> {
    let mut line = serde_json::to_vec(e).map_err(std::io::Error::other)?;
    line.push(b'\n');
    f.write_all(&line)
}

/// `cutmap live --status DIR`: the latest state in a few lines, as text to print.
pub fn status_text(dir: &Path) -> anyhow::Result<String> {
    use std::fmt::Write as _;
    let mut s = String::new();
    use anyhow::Context;
    let p = dir.join(STATE_FILE);
    let text = std::fs::read_to_string(&p).with_context(|| {
        format!(
            "{}: no live state (is `cutmap live --state {}` running, or has it run?)",
            p.display(),
            dir.display()
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a live state file", p.display()))?;
    let age = unix_now() - v["updated_unix_s"].as_f64().unwrap_or(0.0);
    let c = &v["counters"];
    writeln!(
        s,
        "source               {}",
        v["source"].as_str().unwrap_or("?")
    )?;
    writeln!(s, "updated              {age:.1} s ago (pid {})", v["pid"])?;
    writeln!(
        s,
        "scans                received {}, mapped {}, rejected {}, refused {}, skipped {}, recovered {}",
        c["scans_received"], c["scans_mapped"], c["scans_rejected"], c["scans_refused"], c["scans_skipped"], c["scans_recovered"]
    )?;
    writeln!(
        s,
        "poses                received {}; messages refused {}",
        c["poses_received"], c["messages_refused"]
    )?;
    let m = &v["map_cells"];
    writeln!(
        s,
        "map                  {} scans; cells under {}, over {}, within {}",
        v["map_scans"], m["under"], m["over"], m["within"]
    )?;
    if let Some(f) = v["face_chainage_m"].as_f64() {
        writeln!(s, "working face         {f:.2} m")?;
    }
    let l = &v["last_scan"];
    if l.is_object() {
        writeln!(
            s,
            "last scan            #{} (map scan {}) {} at chainage {}: {} points, latency {:.1} ms {}",
            l["seq"],
            l["map_scan"].as_u64().map_or("-".into(), |n| n.to_string()),
            l["outcome"].as_str().unwrap_or("?"),
            l["chainage_m"]
                .as_f64()
                .map_or("?".into(), |c| format!("{c:.2} m")),
            l["points"],
            l["latency_ms"].as_f64().unwrap_or(f64::NAN),
            l["reasons"]
                .as_array()
                .map(|r| r
                    .iter()
                    .filter_map(|x| x.as_str())
                    .collect::<Vec<_>>()
                    .join("; "))
                .unwrap_or_default()
        )?;
    }
    let w = &v["window"];
    if w.is_object() {
        writeln!(
            s,
            "around the machine   {:.1}–{:.1} m: under {:.3} m³, over {:.3} m³; cells under {}, over {}",
            w["from_m"].as_f64().unwrap_or(0.0),
            w["to_m"].as_f64().unwrap_or(0.0),
            w["volume_m3"]["under"].as_f64().unwrap_or(0.0),
            w["volume_m3"]["over"].as_f64().unwrap_or(0.0),
            w["cells"]["under"],
            w["cells"]["over"]
        )?;
    }
    let pl = &v["plan"];
    if let Some(n) = v["plan_pending"].as_u64() {
        writeln!(
            s,
            "plan                 the plan after map scan {n} is being made; the one below is older"
        )?;
    }
    if pl.is_object() {
        match pl["refused"].as_str() {
            Some(r) => writeln!(s, "plan                 none: {r}")?,
            None => writeln!(
                s,
                "plan                 #{} (current at map scan {}, {:.0} ms after its scan): {} commands, {} regions, {} unreachable, {:.1} s",
                pl["plan_id"],
                pl["current_at_scan"],
                pl["latency_ms"].as_f64().unwrap_or(f64::NAN),
                pl["commands"],
                pl["regions"],
                pl["unreachable"],
                pl["total_time_s"].as_f64().unwrap_or(0.0)
            )?,
        }
    }
    Ok(s)
}

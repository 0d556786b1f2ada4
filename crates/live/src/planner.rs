//! The re-plan, on its own thread.
//!
//! A scan's classification and window report reach the state within milliseconds of the
//! engine; the re-cut plan (as `cutmap plan --stations auto` from the machine's pose, or
//! from the pose alone without a crawler speed, and the independent safety re-check of
//! every command) takes tens to hundreds of milliseconds. Inline, it set the live loop's
//! latency, and at 10 Hz it made scans wait and be skipped. So the worker hands the plan's
//! inputs — the window's under-excavated cells, the face, the pose — to this thread through
//! a one-slot, newest-wins [`Mailbox`] (a plan of an older window is worth less than one of
//! the newest) and takes the finished plan back at its next turn, woken by `done`. The
//! state names the scan each plan is of (`plan_id`), and every plan made is a line of
//! `plans.jsonl` with its latency.
//!
//! The worker skips a re-plan whose inputs equal the last plan's ([`PlanKey`]): the same
//! under-excavated cells (key, class, points, score, mean δ), the same face, and the same
//! pose — for a stations plan a pose within [`STATION_POSE_M`] and [`STATION_POSE_DEG`],
//! since there the pose only sets the tramming order; every command is planned and checked
//! at its station, not from where the machine stands — unless the boom's state is known
//! (the controller's strokes, to the millimetre, are part of the key): then the plan
//! starts with the boom's move to its travel state where the machine stands, checked at
//! that exact pose from that state, and any other pose or state is another plan. The plan
//! stands, and the state says at which scan its inputs were last seen
//! (`current_at_scan`).

use std::hash::{Hash, Hasher};
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use cutmap_core::classes::{CellClass, ClassifiedCell};
use cutmap_core::design::Design;
use cutmap_core::frames::{Body, Roadway, Transform};
use cutmap_core::plan::{
    check_command_safety_from, check_stations_safety, choose_stations, plan, plan_stations,
    MachineModel, PlanConfig, PlanTargets, SafetyChecks, StationConfig,
};

use crate::mailbox::{Mailbox, Taken};
use crate::state::{unix_now, PlanState, Setpoint};

/// The plan log's name in `--state DIR`: a line per plan made.
pub const PLANS_FILE: &str = "plans.jsonl";

/// A stations plan stands while the machine stays within this distance of the pose it
/// was planned from, m.
pub const STATION_POSE_M: f64 = 0.25;
/// … and within this of each of its angles, degrees.
pub const STATION_POSE_DEG: f64 = 2.0;

/// What a plan is made from, besides the job.
pub struct PlanContext {
    /// The design.
    pub design: Design,
    /// The boom.
    pub model: MachineModel,
    /// Lateral offsets a station may take (the machine file's), m.
    pub lateral_offsets_m: Vec<f64>,
    /// Pose uncertainty, margins, steps.
    pub config: PlanConfig,
    /// `plan.json`.
    pub plan_file: PathBuf,
    /// `plans.jsonl`.
    pub plans_file: PathBuf,
}

impl PlanContext {
    fn stations(&self) -> bool {
        self.model.tram_speed_m_per_s.is_some()
    }
}

/// One plan to make.
pub struct PlanJob {
    /// Its id: the `map_scan` of the scan it is of, or the next number after the last id
    /// given on the state folder if that is higher (never reused).
    pub plan_id: u64,
    /// The `map_scan` of the scan it is of.
    pub scan: u64,
    /// The window's under-excavated cells.
    pub under: Vec<ClassifiedCell>,
    /// The working face, m.
    pub face: Option<f64>,
    /// The machine's pose at the scan.
    pub pose: Transform<Body, Roadway>,
    /// … as recorded: position (m) and the machine file's angles (degrees).
    pub pose_rec: [f64; 6],
    /// When the scan arrived.
    pub received: Instant,
    /// The boom's state as the controller's stroke sensors last read it (fresh), if a
    /// controller writes them: the plan's first move is checked and timed from it.
    pub start: Option<cutmap_core::kinematics::CylinderStrokes>,
}

/// The inputs a plan depends on, to tell when a re-plan would give the same plan.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanKey {
    cells: u64,
    count: usize,
    face: Option<u64>,
    /// Position (m) and the machine file's angles (degrees).
    pose: [f64; 6],
    stations: bool,
    /// The boom's state the plan starts from (strokes to the millimetre), if known.
    boom: Option<[i64; 4]>,
}

impl PlanKey {
    /// The key of `under` (the window's under-excavated cells), `face` and `pose`.
    pub fn new(
        under: &[ClassifiedCell],
        face: Option<f64>,
        pose: [f64; 6],
        stations: bool,
    ) -> Self {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for c in under {
            c.key.hash(&mut h);
            (c.class as u8).hash(&mut h);
            c.points.hash(&mut h);
            c.score.hash(&mut h);
            c.under_point.hash(&mut h);
            c.mean_delta_m.to_bits().hash(&mut h);
        }
        PlanKey {
            cells: h.finish(),
            count: under.len(),
            face: face.map(f64::to_bits),
            pose,
            stations,
            boom: None,
        }
    }

    /// The key with the boom's state the plan starts from (the controller's strokes).
    pub fn with_boom(mut self, strokes: Option<cutmap_core::kinematics::CylinderStrokes>) -> Self {
        let mm = |x: f64| (x * 1000.0).round() as i64;
        self.boom = strokes.map(|s| [s.slew_left, s.slew_right, s.lift, s.telescopic].map(mm));
        self
    }

    /// Whether a plan made for `self` is the plan for `other`.
    pub fn same_plan(&self, other: &PlanKey) -> bool {
        if (self.cells, self.count, self.face, self.stations, self.boom)
            != (
                other.cells,
                other.count,
                other.face,
                other.stations,
                other.boom,
            )
        {
            return false;
        }
        if !self.stations || self.boom.is_some() {
            // From the pose — or a stations plan whose first moves (the boom to its
            // travel state where the machine stands) were checked at this very pose
            // from this boom state: any other pose is another plan.
            return self.pose == other.pose;
        }
        let d = (0..3)
            .map(|i| (self.pose[i] - other.pose[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        d <= STATION_POSE_M
            && (3..6).all(|i| angle_diff_deg(self.pose[i], other.pose[i]) <= STATION_POSE_DEG)
    }
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// The highest `plan_id` in a `plans.jsonl` (0: none, or no file): read from its last
/// 64 KiB, so a long file costs nothing. A line cut short by a crash is passed over.
pub fn last_plan_id(path: &std::path::Path) -> u64 {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return 0;
    };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let from = len.saturating_sub(64 * 1024);
    let mut tail = Vec::new();
    if f.seek(SeekFrom::Start(from)).is_err() || f.read_to_end(&mut tail).is_err() {
        return 0;
    }
    tail.split(|b| *b == b'\n')
        .filter_map(|l| serde_json::from_slice::<serde_json::Value>(l).ok())
        .filter_map(|v| v["plan_id"].as_u64())
        .max()
        .unwrap_or(0)
}

/// One line of `plans.jsonl`.
#[derive(serde::Serialize)]
struct PlanEvent<'a> {
    plan_id: u64,
    state: &'a str,
    commands: usize,
    /// Scan received → plan written, ms.
    latency_ms: f64,
    /// Of which making and checking the plan, ms.
    plan_ms: f64,
    refused: Option<&'a str>,
    done_unix_s: f64,
}

type Notify = Box<dyn Fn() + Send + Sync>;

/// The planning thread and its two slots.
pub struct Planner {
    jobs: Arc<Mailbox<PlanJob>>,
    done: Arc<Mutex<Option<PlanState>>>,
    notify: Arc<OnceLock<Notify>>,
    thread: Option<JoinHandle<()>>,
    stations: bool,
}

impl Planner {
    /// Starts the thread.
    pub fn start(ctx: PlanContext) -> std::io::Result<Planner> {
        let jobs = Arc::new(Mailbox::<PlanJob>::default());
        let done = Arc::new(Mutex::new(None));
        let notify: Arc<OnceLock<Notify>> = Arc::new(OnceLock::new());
        let stations = ctx.stations();
        let (j, d, n) = (jobs.clone(), done.clone(), notify.clone());
        let thread = std::thread::Builder::new()
            .name("cutmap-plan".into())
            .spawn(move || worker(ctx, &j, &d, &n))?;
        Ok(Planner {
            jobs,
            done,
            notify,
            thread: Some(thread),
            stations,
        })
    }

    /// Whether plans are over stations (the pose only orders them).
    pub fn stations(&self) -> bool {
        self.stations
    }

    /// Called after each plan is made (the worker's wake-up). Set once.
    pub fn on_done(&self, f: impl Fn() + Send + Sync + 'static) {
        let _ = self.notify.set(Box::new(f));
    }

    /// Hands over a plan to make; a job still waiting is replaced.
    pub fn submit(&self, job: PlanJob) {
        self.jobs.put(job);
    }

    /// The newest plan made since the last call.
    pub fn take_done(&self) -> Option<PlanState> {
        self.done.lock().unwrap_or_else(|e| e.into_inner()).take()
    }

    /// Makes the waiting plan, if any, stops the thread, and returns the newest plan made.
    pub fn finish(&mut self) -> Option<PlanState> {
        self.jobs.close();
        if let Some(t) = self.thread.take() {
            if t.join().is_err() {
                tracing::error!(target: "cutmap::live", "the planning thread panicked");
            }
        }
        self.take_done()
    }
}

impl Drop for Planner {
    fn drop(&mut self) {
        self.jobs.close();
    }
}

fn worker(
    ctx: PlanContext,
    jobs: &Mailbox<PlanJob>,
    done: &Mutex<Option<PlanState>>,
    notify: &OnceLock<Notify>,
) {
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&ctx.plans_file)
        .map_err(|e| tracing::warn!("cannot open {}: {e}", ctx.plans_file.display()))
        .ok();
    loop {
        let job = match jobs.take(Duration::from_secs(1)) {
            Taken::Item(j) => j,
            Taken::Timeout => continue,
            Taken::Closed => return,
        };
        let t0 = Instant::now();
        // A panic in the planner must not stop the map: the plan is refused instead.
        let planned = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| make(&ctx, &job)))
            .unwrap_or_else(|_| {
                Err("the planner panicked (a bug: please report it with the recording)".into())
            });
        // plan.json is always the newest plan's outcome: a refusal replaces the commands
        // of an earlier pose, which must not be left looking current.
        let (mut state, doc) = match planned {
            Ok((p, c)) => {
                let doc = serde_json::json!({
                    "plan_id": job.plan_id, "state": "planned", "pose": job.pose_rec, "plan": p
                });
                let g = crate::guidance::guidance(&ctx.design.alignment, &job.pose, None);
                (
                    p.summary(job.plan_id, &c, [g.chainage_m, g.lateral_offset_m]),
                    doc,
                )
            }
            Err(why) => {
                let doc = serde_json::json!({
                    "plan_id": job.plan_id, "state": "refused", "pose": job.pose_rec, "reason": why
                });
                (PlanState::refused(job.plan_id, &why), doc)
            }
        };
        state.current_at_scan = job.scan;
        if let Err(e) = cutmap_io::report::write_json(&ctx.plan_file, &doc) {
            tracing::warn!("cannot write {}: {e}", ctx.plan_file.display());
        }
        state.plan_ms = t0.elapsed().as_secs_f64() * 1e3;
        state.latency_ms = job.received.elapsed().as_secs_f64() * 1e3;
        if let Some(f) = log.as_mut() {
            let e = PlanEvent {
                plan_id: job.plan_id,
                state: if state.refused.is_some() {
                    "refused"
                } else {
                    "planned"
                },
                commands: state.commands,
                latency_ms: state.latency_ms,
                plan_ms: state.plan_ms,
                refused: state.refused.as_deref(),
                done_unix_s: unix_now(),
            };
            let mut line = serde_json::to_vec(&e).unwrap_or_default();
            line.push(b'\n');
            if let Err(err) = f.write_all(&line) {
                tracing::warn!("cannot append to {}: {err}", ctx.plans_file.display());
            }
        }
        tracing::info!(
            target: "cutmap::live",
            "plan {}: {} commands{} in {:.1} ms, {:.1} ms after its scan arrived",
            job.plan_id,
            state.commands,
            state.refused.as_deref().map_or(String::new(), |r| format!(" (refused: {r})")),
            state.plan_ms,
            state.latency_ms
        );
        *done.lock().unwrap_or_else(|e| e.into_inner()) = Some(state);
        if let Some(f) = notify.get() {
            f();
        }
    }
}

/// The plan of the live loop: from the machine's pose, or (with a crawler speed in the
/// machine file) over the stations that reach every target.
#[derive(serde::Serialize)]
#[serde(rename_all = "snake_case")]
enum LivePlan {
    Here(Box<cutmap_core::plan::Plan>),
    Stations(Box<cutmap_core::plan::StationsPlan>),
}

fn make(ctx: &PlanContext, job: &PlanJob) -> Result<(LivePlan, SafetyChecks), String> {
    let config = PlanConfig {
        start_strokes: job.start,
        ..ctx.config
    };
    let (design, model, config) = (&ctx.design, &ctx.model, &config);
    if ctx.stations() {
        // Where to stand and what to cut, as `plan --stations auto`, from here.
        let targets = PlanTargets::new(design, &job.under, model, job.face, config)
            .map_err(|e| e.to_string())?;
        let st = StationConfig {
            lateral_offsets_m: ctx.lateral_offsets_m.clone(),
            ..StationConfig::default()
        };
        let choice = choose_stations(&targets, &st, Some(&job.pose)).map_err(|e| e.to_string())?;
        let sp = plan_stations(&targets, &choice, Some(&job.pose)).map_err(|e| e.to_string())?;
        let c = check_stations_safety(&sp, design, model, job.face, &config.pose_uncertainty)
            .map_err(|(k, ch, e)| {
                format!(
                    "the independent safety re-check rejected station {k} (chainage {ch:.2} m): {e}"
                )
            })?;
        return Ok((LivePlan::Stations(Box::new(sp)), c));
    }
    let p =
        plan(design, &job.under, model, &job.pose, job.face, config).map_err(|e| e.to_string())?;
    // The re-check starts where the boom is (the plan refused strokes of no state).
    let start = job.start.and_then(|s| model.cylinders.joints(&s).ok());
    let c = check_command_safety_from(
        design,
        model,
        &job.pose,
        start,
        &p.commands,
        job.face,
        &config.pose_uncertainty,
    )
    .map_err(|e| format!("the independent safety re-check rejected the plan: {e}"))?;
    Ok((LivePlan::Here(Box::new(p)), c))
}

impl LivePlan {
    /// `here`: the chainage and lateral offset (m) of the pose a plan from the machine's
    /// pose was made from.
    fn summary(&self, plan_id: u64, c: &SafetyChecks, here: [f64; 2]) -> PlanState {
        let clearance = c.min_clearance_m.is_finite().then_some(c.min_clearance_m);
        let mut s = PlanState::new(plan_id);
        s.min_clearance_m = clearance;
        match self {
            LivePlan::Here(p) => {
                s.setpoints = p.commands.iter().map(|c| setpoint(0, here, c)).collect();
                s.commands = p.commands.len();
                s.regions = p.regions.len();
                s.unreachable = p.unreachable.len();
                s.total_time_s = p.total_time_s;
            }
            LivePlan::Stations(sp) => {
                // The boom's move to its travel state where the machine stands comes
                // first (station 0, as in `plan`'s commands.csv), then each station's.
                let leave = sp.leave.iter().flat_map(|l| {
                    let spot = [l.chainage_m, l.left_m];
                    l.retract.commands.iter().map(move |c| setpoint(0, spot, c))
                });
                s.setpoints = leave
                    .chain(sp.stations.iter().flat_map(|r| {
                        let spot = [r.spot.chainage_m, r.spot.left_m];
                        r.plan
                            .commands
                            .iter()
                            .map(move |c| setpoint(r.station, spot, c))
                    }))
                    .enumerate()
                    .map(|(k, mut x)| {
                        x.index = k;
                        x
                    })
                    .collect();
                s.commands = s.setpoints.len();
                s.regions = sp.stations.iter().map(|r| r.plan.regions.len()).sum();
                s.unreachable = sp.choice.unreached.len();
                s.total_time_s = sp.total_time_s;
                s.stations = Some(sp.stations.len());
                s.first_station_chainage_m = sp.stations.first().map(|r| r.spot.chainage_m);
            }
        }
        s
    }
}

fn setpoint(station: usize, spot: [f64; 2], c: &cutmap_core::plan::Command) -> Setpoint {
    Setpoint {
        index: c.index,
        station,
        station_chainage_m: spot[0],
        station_left_m: spot[1],
        kind: c.kind,
        theta1_deg: c.theta1_deg,
        theta2_deg: c.theta2_deg,
        d_m: c.d_m,
        strokes: c.strokes,
        time_s: c.time_s,
        target_chainage_m: c.target_chainage_m,
        target_y_m: c.target_y_m,
        target_z_m: c.target_z_m,
    }
}

/// Only the under-excavated cells of a window (what a plan reads).
pub fn under_cells(cells: Vec<ClassifiedCell>) -> Vec<ClassifiedCell> {
    cells
        .into_iter()
        .filter(|c| c.class == CellClass::Under)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 17: with the boom's state known and the machine away from the first
    /// station, a stations plan's first setpoints are the boom's move to its travel state
    /// where the machine stands (station 0, its present chainage), the last of them the
    /// travel state; then every station's, indexed in order, each at its station.
    #[test]
    fn a_stations_plan_sends_the_booms_move_to_its_travel_state_first() {
        use cutmap_core::design::{Section, Shape, Tolerance};
        use cutmap_core::engine::{MapConfig, RoadwayMap};
        use cutmap_core::filter::{FaceRule, ScanFilter};
        use cutmap_core::frames::Cloud;
        use cutmap_core::kinematics::JointState;
        use cutmap_core::plan::{station_pose, CommandKind, MachineModel, PlanConfig};
        use cutmap_core::raster::CellSize;
        let design = Design::new(
            cutmap_core::design::Alignment::straight(20.0).unwrap(),
            Section::new(
                "section",
                Shape::Rectangle {
                    width: 4.2,
                    height: 3.2,
                },
            )
            .unwrap(),
            Tolerance::default(),
        )
        .unwrap();
        // The left wall and the floor, rock 0.25 m proud of the wall at 7.0–7.6 m.
        let mut pts = Vec::new();
        for a in 0..500 {
            let x = 2.0 + a as f64 * 0.02;
            for b in 0..155 {
                let z = 0.05 + b as f64 * 0.02;
                let hump = (7.0..7.6).contains(&x) && (1.2..1.8).contains(&z);
                pts.push([x, if hump { 1.85 } else { 2.1 }, z]);
            }
            for b in 0..205 {
                pts.push([x, -2.05 + b as f64 * 0.02, 0.0]);
            }
        }
        let config = MapConfig {
            filter: ScanFilter {
                face: FaceRule::None,
                ..ScanFilter::default()
            },
            ..MapConfig::default()
        };
        let mut map = RoadwayMap::new(&design, CellSize::cube(0.1).unwrap(), config).unwrap();
        map.add_roadway_scan(&Cloud::assume_frame(pts), None);
        let under = under_cells(map.classified_cells());
        assert!(!under.is_empty());
        let model = MachineModel::ebz_class_example();
        let start = JointState::new(0.15, -0.1, 0.2);
        let d = tempfile::tempdir().unwrap();
        let ctx = PlanContext {
            design: design.clone(),
            model,
            lateral_offsets_m: vec![0.0],
            config: PlanConfig::default(),
            plan_file: d.path().join("plan.json"),
            plans_file: d.path().join("plans.jsonl"),
        };
        let job = PlanJob {
            plan_id: 1,
            scan: 1,
            under,
            face: None,
            pose: station_pose(&design, 0.3, 0.0),
            pose_rec: [0.3, 0.0, 0.0, 0.0, 0.0, 0.0],
            received: Instant::now(),
            start: Some(model.cylinders.strokes(&start).unwrap()),
        };
        let (lp, c) = make(&ctx, &job).unwrap();
        let s = lp.summary(1, &c, [0.3, 0.0]);
        let LivePlan::Stations(sp) = &lp else {
            panic!("a machine with a crawler speed plans over stations")
        };
        let leave = sp.leave.as_ref().expect("the boom's state is known");
        let n = leave.retract.commands.len();
        assert!(n > 0);
        assert_eq!(s.commands, s.setpoints.len());
        assert_eq!(s.setpoints.len(), n + sp.commands);
        for x in &s.setpoints[..n] {
            assert_eq!((x.kind, x.station), (CommandKind::Retract, 0));
            assert!((x.station_chainage_m - 0.3).abs() < 1e-9, "{x:?}");
        }
        let last = &s.setpoints[n - 1];
        let travel = leave.retract.commands[n - 1];
        assert_eq!(
            (last.theta1_deg, last.theta2_deg, last.d_m),
            (0.0, 0.0, travel.d_m)
        );
        assert!(travel.d_m > model.limits.d.0);
        let first = &sp.stations[0].spot;
        assert!(
            (first.chainage_m - 0.3).abs() > 0.25,
            "the first station is elsewhere: {first:?}"
        );
        assert!((s.setpoints[n].station_chainage_m - first.chainage_m).abs() < 1e-9);
        for (k, x) in s.setpoints.iter().enumerate() {
            assert_eq!(x.index, k);
        }
    }

    #[test]
    fn the_last_plan_id_is_read_from_the_tail_past_a_line_cut_short() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("plans.jsonl");
        assert_eq!(last_plan_id(&p), 0, "no file");
        let mut text = String::new();
        for id in 1..=5000u64 {
            text.push_str(&format!("{{\"plan_id\":{id},\"state\":\"planned\"}}\n"));
        }
        text.push_str("{\"plan_id\":9999,\"sta");
        std::fs::write(&p, text).unwrap();
        assert_eq!(last_plan_id(&p), 5000);
    }

    fn key(pose: [f64; 6], stations: bool) -> PlanKey {
        PlanKey::new(&[], Some(10.0), pose, stations)
    }

    #[test]
    fn a_stations_plan_stands_within_its_pose_bounds_a_pose_plan_does_not() {
        let p = [1.0, 0.0, 0.0, 0.0, 0.0, 359.5];
        let q = [1.2, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert!(key(p, true).same_plan(&key(q, true)));
        assert!(!key(p, false).same_plan(&key(q, false)));
        assert!(key(p, false).same_plan(&key(p, false)));
        let far = [1.3, 0.0, 0.0, 0.0, 0.0, 359.5];
        assert!(!key(p, true).same_plan(&key(far, true)));
        let turned = [1.0, 0.0, 0.0, 0.0, 0.0, 2.0];
        assert!(!key(p, true).same_plan(&key(turned, true)));
        assert!(!key(p, true).same_plan(&PlanKey::new(&[], Some(10.1), p, true)));
        // With the boom's state known, a stations plan starts with moves checked at the
        // exact pose from that state: another pose, or another state, is another plan.
        let strokes = |lift| cutmap_core::kinematics::CylinderStrokes {
            slew_left: 0.0,
            slew_right: 0.0,
            lift,
            telescopic: 0.1,
        };
        let b = |pose, lift| key(pose, true).with_boom(Some(strokes(lift)));
        assert!(b(p, 0.02).same_plan(&b(p, 0.02)));
        assert!(b(p, 0.02).same_plan(&b(p, 0.0204)), "to the millimetre");
        assert!(!b(p, 0.02).same_plan(&b(p, 0.03)));
        assert!(!b(p, 0.02).same_plan(&b(q, 0.02)));
        assert!(!b(p, 0.02).same_plan(&key(p, true)));
    }
}

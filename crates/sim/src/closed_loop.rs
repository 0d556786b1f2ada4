//! The closed loop of the paper's Figs. 14–15 in the twin: plan the re-cut from the map,
//! cut along the commands with the machine's *true* pose (the plan only knows the
//! measured one), re-scan from the same stations into the same global map — free-space
//! clearing empties the cells whose rock is gone — and repeat until the map shows no
//! under-excavation or no machine position can reach what is left.
//!
//! Every round places the machine as `plan --stations auto` does, with the same code:
//! [`choose_stations`] picks the fewest stations from which every reachable target is
//! reached, from the machine's present position, and [`plan_stations`] plans them in
//! tramming order from the boom's actual state — the boom's move to its travel state
//! before every tram, the tram and every station's first move are checked and timed.
//! The machine trams to each station and stops where its navigation reads the
//! station's pose; its true pose is off by the advance's positioning error (drawn per
//! round and station). At each station every command is re-checked on its own, from the
//! boom's state, for the pose's uncertainty ([`check_command_safety_from`]); a command
//! that fails is reported in its round and not cut, and if the boom does not end in its
//! travel state before a tram the machine stays and the round ends there.

use cutmap_core::classes::CellClass;
use cutmap_core::engine::RoadwayMap;
use cutmap_core::frames::{Body, Point, Roadway, RotationConvention, Transform};
use cutmap_core::kinematics::{forward, JointState};
use cutmap_core::plan::{
    check_command_safety_from, choose_stations, plan_stations, station_pose, Command, MachineModel,
    PlanConfig, PlanTargets, SafetyChecks, SafetyViolation, StationConfig, StationsPlan,
};

use crate::rng::SplitMix64;
use crate::{yaw_pitch_roll, AsBuilt, PoseSample, Result, Scenario, SimError, SimRun};

/// One station of a round.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RoundStation {
    /// Chainage of the body origin, m.
    pub chainage_m: f64,
    /// Lateral offset of the body origin from the centre line, m (positive left).
    pub left_m: f64,
    /// Targets the station choice gave it.
    pub targets: usize,
    /// Commands executed there (cuts, retreats and the retract to the travel state).
    pub commands: usize,
    /// Of which the boom's move to its travel state before the next tram.
    pub retract_commands: usize,
    /// Tramming to it, s (`None`: the machine was there already, or the first round's
    /// first station).
    pub tram_time_s: Option<f64>,
    /// The move from the boom's state on arrival (the travel state after a tram, else
    /// where it stopped) to the first setpoint, s.
    pub start_move_time_s: Option<f64>,
    /// The boom's move to its travel state before the next tram, s (`None`: no tram
    /// follows).
    pub retract_time_s: Option<f64>,
    /// Time of the station's plan (tram to it, first move, moves, dwells, retract), s.
    pub time_s: f64,
    /// Commands the independent re-check refused, with why (reported, not cut).
    pub refused: Vec<String>,
}

/// One round of the loop.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Round {
    /// Round number, from 1.
    pub round: usize,
    /// The stations it cut from, in tramming order.
    pub stations: Vec<RoundStation>,
    /// The station planner's line: how many stations and why.
    pub station_summary: String,
    /// The boom's move to its travel state where the machine stood before the round's
    /// first tram, s (`None`: no tram, or the first round).
    pub leave_time_s: Option<f64>,
    /// Commands of that move executed (they come first among the round's commands).
    pub leave_commands: usize,
    /// Commands of that move the independent re-check refused, with why.
    pub leave_refused: Vec<String>,
    /// Commands executed, over all stations (the leave's too).
    pub commands: usize,
    /// Targets no station reaches, plus targets (passes) a station's plan could not
    /// command.
    pub unreachable: usize,
    /// Time of the round's plan (retracts, trams, first moves, moves, dwells), s.
    pub time_s: f64,
    /// Tramming over the round, s.
    pub tram_time_s: f64,
    /// The boom's moves to its travel state before the trams, s.
    pub retract_time_s: f64,
    /// Time of the round's re-scans (every stop scanned again), s (`None`: the scanner's
    /// time is not modelled). Not part of `time_s`.
    pub scan_time_s: Option<f64>,
    /// Commands the independent re-check refused, over all stations.
    pub refused: usize,
    /// Under-excavated cells before and after the round's re-scan.
    pub under_before: u64,
    /// Under-excavated cells after the round's re-scan.
    pub under_after: u64,
    /// Cells the re-scan emptied by free-space clearing.
    pub cleared_cells: u64,
    /// Smallest clearance of the round's cut commands to outline + t_pos less k·σ of the
    /// pose at the head, m (the plan's, in the measured frame).
    pub min_clearance_m: f64,
}

/// What the loop did.
#[derive(Clone, Debug)]
pub struct LoopResult {
    /// The rounds.
    pub rounds: Vec<Round>,
    /// Every command, in execution order, times running on across rounds.
    pub commands: Vec<Command>,
    /// The last round's station plan (for its unreachable targets and checks).
    pub last_plan: Option<StationsPlan>,
    /// Every tram the machine made, on the commands' clock.
    pub trams: Vec<TramSpan>,
}

/// A tram of the loop: the machine moves between stations and the boom does not cut.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TramSpan {
    /// Round, from 1.
    pub round: usize,
    /// When it leaves, s (the commands' clock).
    pub start_s: f64,
    /// When it arrives, s.
    pub end_s: f64,
    /// The station it trams to, chainage m.
    pub to_chainage_m: f64,
}

/// Runs the commands on the twin: the head ball sweeps every move, interpolated in joint
/// space as the controller drives it, placed with the machine's true pose.
pub fn execute(
    as_built: &mut AsBuilt,
    machine: &MachineModel,
    pose: &PoseSample,
    commands: &[Command],
) -> Result<()> {
    execute_from(as_built, machine, pose, None, commands)
}

/// [`execute`] with the boom starting at `start`: the move from it to the first
/// command sweeps the head too.
pub fn execute_from(
    as_built: &mut AsBuilt,
    machine: &MachineModel,
    pose: &PoseSample,
    start: Option<JointState>,
    commands: &[Command],
) -> Result<()> {
    let g = &machine.geometry;
    let head = |q: &JointState| pose.true_pose.apply(Point::from_array(forward(g, q)));
    let reach = g.a2 + g.a34 + machine.limits.d.1;
    let mut prev: Option<JointState> = start;
    for c in commands {
        let q = JointState::new(c.theta1_rad, c.theta2_rad, c.d_m);
        match prev {
            None => {
                as_built.cut_ball(head(&q), g.head_radius)?;
            }
            Some(p) => {
                let travel = reach * ((q.theta1 - p.theta1).abs() + (q.theta2 - p.theta2).abs())
                    + (q.d - p.d).abs();
                let n = (travel / 0.02).ceil().max(1.0) as usize;
                let mut last = head(&p);
                for k in 1..=n {
                    let t = k as f64 / n as f64;
                    let qi = JointState::new(
                        p.theta1 + t * (q.theta1 - p.theta1),
                        p.theta2 + t * (q.theta2 - p.theta2),
                        p.d + t * (q.d - p.d),
                    );
                    let next = head(&qi);
                    as_built.cut_sweep(last, next, g.head_radius)?;
                    last = next;
                }
            }
        }
        prev = Some(q);
    }
    Ok(())
}

/// The command a violation names.
fn violation_index(v: &SafetyViolation) -> Option<usize> {
    match v {
        SafetyViolation::BeyondOutline { index, .. }
        | SafetyViolation::BoomBeyondOutline { index, .. }
        | SafetyViolation::BeyondFace { index, .. }
        | SafetyViolation::Limits { index, .. }
        | SafetyViolation::Inconsistent { index, .. } => Some(*index),
        _ => None,
    }
}

/// Re-checks `commands`, from the boom at `start`, for the pose's uncertainty and drops every command the check
/// refuses (a failing move drops the command it leads to), until the rest passes:
/// returns the commands to cut, their checks, and why each dropped one was refused.
fn safe_commands(
    scenario: &Scenario,
    machine: &MachineModel,
    pose: &PoseSample,
    config: &PlanConfig,
    start: JointState,
    commands: &[Command],
) -> Result<(Vec<Command>, SafetyChecks, Vec<String>)> {
    let face = Some(scenario.as_built.face_chainage_m);
    let mut keep = commands.to_vec();
    let mut refused = Vec::new();
    loop {
        match check_command_safety_from(
            &scenario.design,
            machine,
            &pose.measured_pose,
            Some(start),
            &keep,
            face,
            &config.pose_uncertainty,
        ) {
            Ok(checks) => return Ok((keep, checks, refused)),
            Err(v) => {
                let at = violation_index(&v).and_then(|i| keep.iter().position(|c| c.index == i));
                let Some(at) = at else {
                    return Err(SimError::Placement {
                        field: "safety".into(),
                        message: v.to_string(),
                    });
                };
                refused.push(v.to_string());
                keep.remove(at);
            }
        }
    }
}

fn under(det: &RoadwayMap) -> u64 {
    det.classified_cells()
        .iter()
        .filter(|c| c.class == CellClass::Under)
        .count() as u64
}

fn placement(field: &str, e: impl std::fmt::Display) -> SimError {
    SimError::Placement {
        field: field.into(),
        message: e.to_string(),
    }
}

/// The joint state of a command.
fn joints(c: &Command) -> JointState {
    JointState::new(c.theta1_rad, c.theta2_rad, c.d_m)
}

fn same(a: &JointState, b: &JointState) -> bool {
    (a.theta1 - b.theta1).abs() + (a.theta2 - b.theta2).abs() + (a.d - b.d).abs() <= 1e-6
}

/// Where the machine stops when it trams to `planned`: its navigation reads the planned
/// pose, and the true pose is off by the advance's positioning error (each of x, y, z a
/// normal error of σ half `pose_noise_m`, clipped at it; yaw, pitch, roll likewise with
/// `pose_noise_deg`), drawn from its own stream for (round, station).
fn arrive(
    scenario: &Scenario,
    planned: Transform<Body, Roadway>,
    chainage_m: f64,
    round: usize,
    station: usize,
) -> PoseSample {
    let a = &scenario.advance;
    let clip = |r: &mut SplitMix64, limit: f64| (0.5 * limit * r.normal()).clamp(-limit, limit);
    let mut r = SplitMix64::stream(a.seed, 0x5452_414d, (round * 1000 + station) as u64);
    let mut xyz = planned.translation();
    for v in &mut xyz {
        *v += clip(&mut r, a.pose_noise_m);
    }
    let mut ypr = yaw_pitch_roll(&planned.rotation());
    for v in &mut ypr {
        *v += clip(&mut r, a.pose_noise_deg.to_radians());
    }
    let (xyz_m, ypr_m) = (planned.translation(), yaw_pitch_roll(&planned.rotation()));
    PoseSample {
        index: station,
        // The reading of an arrival: its own range of serials, apart from the scans'.
        serial: (1 << 40) + (round * 1000 + station) as u64,
        chainage_m,
        true_pose: Transform::assume_pose(RotationConvention::YawPitchRoll, ypr, xyz),
        measured_pose: planned,
        measured_xyz_ypr: (xyz_m, ypr_m.map(f64::to_degrees)),
    }
}

/// Closes the loop on `det`, the global map of `run`'s scans: each round chooses the
/// stations for what the map shows and plans them ([`choose_stations`],
/// [`plan_stations`]: `plan --stations auto`'s code) from where the machine and its boom
/// are, cuts station by station with the true pose what passes the re-check for
/// `config.pose_uncertainty`, and re-scans from `run`'s stations into `det`. The
/// machine comes to its first station with its boom in the travel state.
pub fn close_loop(
    scenario: &Scenario,
    run: &mut SimRun,
    det: &mut RoadwayMap,
    machine: &MachineModel,
    config: &PlanConfig,
    max_rounds: usize,
) -> Result<LoopResult> {
    let face = scenario.as_built.face_chainage_m;
    let design = &scenario.design;
    let mut out = LoopResult {
        rounds: Vec::new(),
        commands: Vec::new(),
        last_plan: None,
        trams: Vec::new(),
    };
    let mut time = 0.0;
    let travel = machine.travel_state(config.joint_margin);
    let mut boom = travel;
    // Where the machine stands (`None`: not yet at a station).
    let mut here: Option<PoseSample> = None;
    for round in 1..=max_rounds {
        let cells = det.classified_cells();
        let under_before = cells.iter().filter(|c| c.class == CellClass::Under).count() as u64;
        if under_before == 0 {
            break;
        }
        let cfg = PlanConfig {
            start: Some(boom),
            start_strokes: None,
            tram_from: None,
            ..*config
        };
        let targets = PlanTargets::new(design, &cells, machine, Some(face), &cfg)
            .map_err(|e| placement("plan", e))?;
        let from = here.as_ref().map(|h| h.measured_pose);
        let choice = choose_stations(&targets, &StationConfig::default(), from.as_ref())
            .map_err(|e| placement("stations", e))?;
        let sp =
            plan_stations(&targets, &choice, from.as_ref()).map_err(|e| placement("plan", e))?;
        if sp.commands == 0 {
            out.last_plan = Some(sp);
            break;
        }
        let mut min_clearance = f64::INFINITY;
        let mut executed = Vec::new();
        let mut stations = Vec::new();
        let mut leave_time_s = None;
        let mut leave_commands = 0;
        let mut leave_refused = Vec::new();
        // The boom to its travel state where the machine stands, before the first tram.
        let mut may_tram = true;
        if let (Some(l), Some(h)) = (&sp.leave, &here) {
            let (cut, checks, refused) =
                safe_commands(scenario, machine, h, config, boom, &l.retract.commands)?;
            execute_from(&mut run.as_built, machine, h, Some(boom), &cut)?;
            if let Some(c) = cut.last() {
                boom = joints(c);
            }
            min_clearance = min_clearance.min(checks.min_clearance_m);
            leave_time_s = Some(l.retract.time_s);
            leave_commands = cut.len();
            may_tram = same(&boom, &travel);
            executed.extend(cut.iter().map(|c| (*c, 0.0)));
            leave_refused = refused;
        }
        for st in &sp.stations {
            if !may_tram {
                break;
            }
            let planned = station_pose(design, st.spot.chainage_m, st.spot.left_m);
            let stays = here.as_ref().is_some_and(|h| {
                let (a, b) = (h.measured_pose.translation(), planned.translation());
                (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt() <= 1e-3
            });
            let at = match (&here, stays) {
                (Some(h), true) => h.clone(),
                _ => arrive(scenario, planned, st.spot.chainage_m, round, st.station),
            };
            let (cut, checks, refused) =
                safe_commands(scenario, machine, &at, config, boom, &st.plan.commands)?;
            execute_from(&mut run.as_built, machine, &at, Some(boom), &cut)?;
            if let Some(c) = cut.last() {
                boom = joints(c);
            }
            min_clearance = min_clearance.min(checks.min_clearance_m);
            let retracts = cut
                .iter()
                .filter(|c| c.kind == cutmap_core::plan::CommandKind::Retract)
                .count();
            stations.push(RoundStation {
                chainage_m: st.spot.chainage_m,
                left_m: st.spot.left_m,
                targets: st.spot.targets.len(),
                commands: cut.len(),
                retract_commands: retracts,
                tram_time_s: st.plan.tram_time_s,
                start_move_time_s: st.plan.start_move_time_s,
                retract_time_s: st.retract_time_s,
                time_s: st.plan.total_time_s,
                refused,
            });
            executed.extend(cut.iter().map(|c| (*c, st.start_s)));
            here = Some(at);
            // The machine trams only with its boom in the travel state.
            may_tram = st.retract_time_s.is_none() || same(&boom, &travel);
        }
        let mut cleared = 0;
        let mut scan_time = Some(0.0);
        // Re-scans: the machine back at each stop's true pose, a fresh reading of its
        // pose and fresh noise (issue 17: the same noise and pose again never fail).
        for stop in 0..run.poses.len() {
            let scan = run.rescan(scenario, stop)?;
            scan_time = scan_time.zip(scan.duration_s).map(|(a, b)| a + b);
            cleared += det
                .add_lidar_scan(&scan.cloud, &scenario.machine.mount, &scan.measured_pose)
                .cleared_cells;
        }
        let unreachable = sp.choice.unreached.len()
            + sp.stations
                .iter()
                .map(|r| r.plan.unreachable.len())
                .sum::<usize>();
        out.rounds.push(Round {
            round,
            station_summary: sp.summary.clone(),
            leave_time_s,
            leave_commands,
            commands: executed.len(),
            unreachable,
            time_s: sp.total_time_s,
            tram_time_s: sp.tram_time_s,
            retract_time_s: sp.retract_time_s,
            scan_time_s: scan_time,
            refused: leave_refused.len() + stations.iter().map(|s| s.refused.len()).sum::<usize>(),
            leave_refused,
            stations,
            under_before,
            under_after: under(det),
            cleared_cells: cleared,
            min_clearance_m: min_clearance,
        });
        for (mut c, offset) in executed {
            c.time_s += time + offset;
            c.index = out.commands.len();
            out.commands.push(c);
        }
        let reached = out.rounds.last().map_or(0, |r| r.stations.len());
        for t in sp.trams.iter().filter(|t| t.to_station < reached) {
            out.trams.push(TramSpan {
                round,
                start_s: time + t.arrive_s - t.time_s,
                end_s: time + t.arrive_s,
                to_chainage_m: sp.stations[t.to_station].spot.chainage_m,
            });
        }
        time += sp.total_time_s;
        out.last_plan = Some(sp);
    }
    Ok(out)
}

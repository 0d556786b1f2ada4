//! The closed loop of the paper's Figs. 14–15 in the twin: plan the re-cut from the map,
//! cut along the commands with the machine's *true* pose (the plan only knows the
//! measured one), re-scan from the same stations into the same global map — free-space
//! clearing empties the cells whose rock is gone — and repeat until the map shows no
//! under-excavation or no machine position can reach what is left.
//!
//! Every round plans from the boom's actual state — where the last round left it, or, if
//! the machine trams from the previous round's station, the boom's travel state (straight
//! ahead, level, telescope in) — so the first move and the tramming are checked and
//! timed; every command is then re-checked on its own for the pose's
//! uncertainty ([`check_command_safety_with`]), and a command that fails is reported
//! in its round and not cut.

use cutmap_core::classes::CellClass;
use cutmap_core::engine::RoadwayMap;
use cutmap_core::frames::Point;
use cutmap_core::kinematics::{forward, JointState};
use cutmap_core::plan::{
    check_command_safety_with, plan, Command, MachineModel, Plan, PlanConfig, SafetyChecks,
    SafetyViolation,
};

use crate::{Advance, AsBuilt, PoseSample, Result, Scenario, SimError, SimRun};

/// One round of the loop.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Round {
    /// Round number, from 1.
    pub round: usize,
    /// Chainage of the machine position the round cut from, m.
    pub machine_chainage_m: f64,
    /// Commands executed.
    pub commands: usize,
    /// Targets out of reach from that position.
    pub unreachable: usize,
    /// Time of the round's plan (tramming, the first move, moves, dwells), s.
    pub time_s: f64,
    /// Tramming from the previous round's station, s (`None`: the machine stayed, or
    /// the first round).
    pub tram_time_s: Option<f64>,
    /// The move from the boom's state at the round's start (the travel state in the
    /// first round and after tramming, else where the last round stopped) to the first
    /// setpoint, s.
    pub start_move_time_s: Option<f64>,
    /// Time of the round's re-scans (every stop scanned again), s (`None`: the scanner's
    /// time is not modelled). Not part of `time_s`.
    pub scan_time_s: Option<f64>,
    /// Commands the independent re-check refused, with why (reported, not cut).
    pub refused: Vec<String>,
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
    /// The last round's plan (for its unreachable targets and checks).
    pub last_plan: Option<Plan>,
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

/// The boom's state for tramming: slewed straight ahead, level, telescope in (inside the
/// joint margins) — the centre position the planner's retreats pass through.
fn travel_state(machine: &MachineModel, config: &PlanConfig) -> JointState {
    let m = &config.joint_margin;
    let (t_lo, t_hi) = machine.limits.theta2;
    JointState::new(
        0.0,
        0.0f64.clamp(t_lo + m.theta2, t_hi - m.theta2),
        machine.limits.d.0 + m.d,
    )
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

/// Re-checks `commands` for the pose's uncertainty and drops every command the check
/// refuses (a failing move drops the command it leads to), until the rest passes:
/// returns the commands to cut, their checks, and why each dropped one was refused.
fn safe_commands(
    scenario: &Scenario,
    machine: &MachineModel,
    pose: &PoseSample,
    config: &PlanConfig,
    commands: &[Command],
) -> Result<(Vec<Command>, SafetyChecks, Vec<String>)> {
    let face = Some(scenario.as_built.face_chainage_m);
    let mut keep = commands.to_vec();
    let mut refused = Vec::new();
    loop {
        match check_command_safety_with(
            &scenario.design,
            machine,
            &pose.measured_pose,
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

/// Closes the loop on `det`, the global map of `run`'s scans: each round plans from the
/// machine position (every 0.5 m between 2 m and 4.5 m short of the face) that reaches
/// most — starting from the boom's state and tramming from the station the last round
/// left them at — re-checks every command for `config.pose_uncertainty`, cuts those
/// that pass with the true pose, and re-scans from `run`'s stations into `det`.
pub fn close_loop(
    scenario: &Scenario,
    run: &mut SimRun,
    det: &mut RoadwayMap,
    machine: &MachineModel,
    config: &PlanConfig,
    max_rounds: usize,
) -> Result<LoopResult> {
    let face = scenario.as_built.face_chainage_m;
    let candidates = Advance {
        start_chainage_m: 2.0,
        step_m: 0.5,
        scans: ((face - 4.5 - 2.0) / 0.5).floor().max(1.0) as usize,
        ..scenario.advance.clone()
    }
    .poses(&scenario.design)?;
    let mut out = LoopResult {
        rounds: Vec::new(),
        commands: Vec::new(),
        last_plan: None,
    };
    let mut time = 0.0;
    // Where the boom and the machine are when a round begins: the machine came to its
    // first station in the travel state.
    let travel = travel_state(machine, config);
    let mut boom: Option<JointState> = Some(travel);
    let mut station: Option<usize> = None;
    for round in 1..=max_rounds {
        let cells = det.classified_cells();
        let under_before = cells.iter().filter(|c| c.class == CellClass::Under).count() as u64;
        if under_before == 0 {
            break;
        }
        // A fresh reading of every candidate's pose each round: the plan's measured pose
        // and the true pose it cuts with differ by a new error every round.
        let candidates: Vec<PoseSample> = candidates
            .iter()
            .map(|p| run.remeasure(&scenario.advance, p))
            .collect();
        let mut best: Option<(usize, Plan)> = None;
        for (k, pose) in candidates.iter().enumerate() {
            // Staying put: the boom starts where it stopped, no tramming. Moving: the
            // boom trams in its travel state and starts from there.
            let moved = station.is_some_and(|s| s != k);
            let cfg = PlanConfig {
                start: if moved { Some(travel) } else { boom },
                tram_from: station
                    .filter(|_| moved)
                    .map(|s| candidates[s].measured_pose),
                ..*config
            };
            let p = plan(
                &scenario.design,
                &cells,
                machine,
                &pose.measured_pose,
                Some(face),
                &cfg,
            )
            .map_err(|e| SimError::Placement {
                field: "plan".into(),
                message: e.to_string(),
            })?;
            if best
                .as_ref()
                .is_none_or(|(_, b)| p.commands.len() > b.commands.len())
            {
                best = Some((k, p));
            }
        }
        let Some((k, p)) = best else { break };
        if p.commands.is_empty() {
            out.last_plan = Some(p);
            break;
        }
        let pose = &candidates[k];
        let (cut, checks, refused) = safe_commands(scenario, machine, pose, config, &p.commands)?;
        let from =
            boom.filter(|_| cut.first().map(|c| c.index) == p.commands.first().map(|c| c.index));
        execute_from(&mut run.as_built, machine, pose, from, &cut)?;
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
        out.rounds.push(Round {
            round,
            machine_chainage_m: pose.chainage_m,
            commands: cut.len(),
            unreachable: p.unreachable.len(),
            time_s: p.total_time_s,
            tram_time_s: p.tram_time_s,
            start_move_time_s: p.start_move_time_s,
            scan_time_s: scan_time,
            refused,
            under_before,
            under_after: under(det),
            cleared_cells: cleared,
            min_clearance_m: checks.min_clearance_m,
        });
        if let Some(c) = cut.last() {
            boom = Some(JointState::new(c.theta1_rad, c.theta2_rad, c.d_m));
        }
        station = Some(k);
        for mut c in cut.iter().cloned() {
            c.time_s += time;
            c.index = out.commands.len();
            out.commands.push(c);
        }
        time += p.total_time_s;
        out.last_plan = Some(p);
    }
    Ok(out)
}

//! Compensation planning (SPEC §5): from under-excavated cells to safe cutting-head and
//! cylinder commands.
//!
//! [`plan`] groups the under-excavated cells into connected regions (26-connectivity on
//! the cell keys), lays a lattice of targets on the design outline over each region (see
//! `targets.rs` for the spacing rule: the union of the balls must cover every cell's
//! footprint down to the depth that clears it), puts the head centre where its ball
//! touches the outline from inside (c = target − r·n), cuts regions deeper than
//! [`PlanConfig::pass_depth_m`] in passes from the inside out, solves the boom's inverse
//! kinematics and cylinder strokes for every setpoint from the machine's pose, orders the
//! setpoints in serpentine sweeps (`path.rs`) and times them with the cylinder speeds.
//!
//! Safety is never optional: every setpoint and every interpolated state of every move
//! between setpoints passes the ball test against the design outline and the working
//! face, the joint limits and the stroke limits, each with a margin (`safety.rs`). A move
//! that fails is replaced by a retreat (telescope in, move, telescope out; or via the
//! boom's centre position); if no retreat is safe the setpoint is dropped and reported.
//! A target the machine cannot reach from its pose is reported in [`Plan::unreachable`]
//! with the joint or cylinder at fault and which way the machine must move — never
//! clamped. [`check_command_safety`] re-checks a command list independently.
//!
//! Where the machine stands need not be given: [`choose_stations`] (`stations.rs`) picks
//! the fewest stations along the roadway from which every reachable target is reached,
//! asking the planner's own per-target check ([`PlanTargets::reach`], `target_set.rs`),
//! and [`plan_stations`] plans each of them in tramming order.
//!
//! ```
//! use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
//! use cutmap_core::engine::{MapConfig, RoadwayMap};
//! use cutmap_core::filter::FaceRule;
//! use cutmap_core::frames::{Body, Cloud, Roadway, RotationConvention, Transform};
//! use cutmap_core::plan::{check_command_safety, plan, MachineModel, PlanConfig};
//! use cutmap_core::raster::CellSize;
//!
//! let design = Design::new(
//!     Alignment::straight(20.0)?,
//!     Section::new("section", Shape::Rectangle { width: 4.0, height: 3.5 })?,
//!     Tolerance::default(),
//! )?;
//! let mut config = MapConfig::default();
//! config.filter.face = FaceRule::None;
//! let mut det = RoadwayMap::new(&design, CellSize::cube(0.1)?, config)?;
//! // A patch of rock 0.25 m proud of the left wall, 6 m ahead of the machine.
//! let mut pts = Vec::new();
//! for i in 0..20 { for k in 0..20 { pts.push([6.0 + 0.01 * i as f64, 1.75, 1.4 + 0.01 * k as f64]); } }
//! det.add_roadway_scan(&Cloud::<Roadway>::assume_frame(pts), None);
//!
//! let machine = MachineModel::ebz_class_example();
//! let pose = Transform::<Body, Roadway>::assume_pose(RotationConvention::YawPitchRoll, [0.0; 3], [0.0; 3]);
//! let p = plan(&design, &det.classified_cells(), &machine, &pose, None, &PlanConfig::default())?;
//! assert!(!p.commands.is_empty() && p.unreachable.is_empty());
//! assert!(p.checks.min_clearance_m >= 0.01);
//! check_command_safety(&design, &machine, &pose, &p.commands, None)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod machine;
mod path;
mod reach;
mod refusal_words;
mod retract;
mod safety;
mod stations;
mod target_set;
mod targets;
mod tram;
mod uncertainty;

pub use machine::MachineModel;
pub use retract::Retract;
pub use safety::{SafetyChecks, SafetyViolation, BOOM_STEP_M};
pub use stations::{
    check_stations_safety, choose_stations, plan_stations, station_pose, Leave, StationChoice,
    StationConfig, StationRun, StationSpot, StationsPlan, TramMove, UnreachedTarget,
};
pub use target_set::{PlanTargets, TargetPoint};
pub use tram::{check_tram_safety, TramLeg};
pub use uncertainty::{PoseUncertainty, UncertaintyReport};

use crate::classes::ClassifiedCell;
use crate::design::{Design, Station};
use crate::frames::{Body, Roadway, Transform};
use crate::kinematics::{CylinderStrokes, JointMargin, JointState, KinematicsError};

use safety::{move_ok, setpoint_ok, BallCheck, Failure, Margins, SafetyModel};

/// Planner settings. Margins shrink what is allowed; none of them can be switched off
/// (a margin of 0 still checks the limit itself).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanConfig {
    /// Clearance the ball must keep from the over-excavation limit (outline + t_pos, and
    /// face + t_pos), m. Default 0.01; must be smaller than the smallest t_pos.
    pub safety_margin_m: f64,
    /// Margin inside every joint range (rad, rad, m). Default 0.5°, 0.5°, 5 mm.
    pub joint_margin: JointMargin,
    /// Margin inside every cylinder's stroke range, m. Default 0.005.
    pub stroke_margin_m: f64,
    /// Largest head travel between two checked states of a move, m. Default 0.02.
    pub interpolation_step_m: f64,
    /// Dwell at every cutting setpoint, s. Default 0.5.
    pub dwell_s: f64,
    /// Thickness of rock one pass cuts, m; a region deeper than this is cut in passes from
    /// the inside out. `None`: half the head ball radius.
    pub pass_depth_m: Option<f64>,
    /// Depth inside the outline down to which the balls' union must be continuous over
    /// every cell's footprint, m (sets the target spacing). `None`: the under band t_neg
    /// less half the cell's section diagonal, at least t_neg / 4 and 5 mm.
    pub cover_depth_m: Option<f64>,
    /// The boom's joint state before the plan starts; if given, the move from it to the
    /// first setpoint is checked and timed too.
    pub start: Option<JointState>,
    /// The boom's state before the plan starts as its four cylinder strokes (what the
    /// machine's stroke sensors read), instead of `start`.
    pub start_strokes: Option<CylinderStrokes>,
    /// How well the machine's pose is known; every check keeps k·σ at the head clear
    /// (see `uncertainty.rs`). Default [`PoseUncertainty::typical`].
    pub pose_uncertainty: PoseUncertainty,
    /// Where the machine trams from to the plan's pose; if given, the tramming time (at
    /// the machine's crawler speed) comes before the first command.
    pub tram_from: Option<Transform<Body, Roadway>>,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            safety_margin_m: 0.01,
            joint_margin: JointMargin {
                theta1: 0.5f64.to_radians(),
                theta2: 0.5f64.to_radians(),
                d: 0.005,
            },
            stroke_margin_m: 0.005,
            interpolation_step_m: 0.02,
            dwell_s: 0.5,
            pass_depth_m: None,
            cover_depth_m: None,
            start: None,
            start_strokes: None,
            pose_uncertainty: PoseUncertainty::typical(),
            tram_from: None,
        }
    }
}

/// What went wrong before planning could start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// A setting is out of range.
    #[error("{field} = {value}: {expected}")]
    InvalidConfig {
        /// The setting, e.g. `plan.safety_margin_m`.
        field: String,
        /// The value found.
        value: f64,
        /// What was expected, with units.
        expected: String,
    },
    /// The machine model is invalid.
    #[error("machine: {source}")]
    InvalidMachine {
        /// Why.
        #[source]
        source: KinematicsError,
    },
    /// The machine pose is not a finite transform.
    #[error("pose: {message}")]
    InvalidPose {
        /// What is wrong.
        message: String,
    },
    /// The cells do not come from one raster.
    #[error("cells: {message}")]
    InvalidCells {
        /// What is wrong.
        message: String,
    },
}

/// What a command is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandKind {
    /// A cutting setpoint at a target.
    Cut,
    /// An intermediate setpoint that keeps a move safe (telescope in, or the boom's centre
    /// position); its target fields name the target it leads to.
    Retreat,
    /// The boom's move to its travel state ([`MachineModel::travel_state`]) before the
    /// machine trams (`retract.rs`): the last retract of a move is the travel state, any
    /// before it keep the move safe (telescope in first, or via the centre); its target
    /// fields name the travel state's head position.
    Retract,
}

/// One setpoint for the cutting actuators (SPEC §5 "Commands").
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Command {
    /// Position in the sequence, from 0.
    pub index: usize,
    /// Time at which the head arrives at this setpoint, s from the start of the plan.
    pub time_s: f64,
    /// Cutting setpoint or retreat.
    pub kind: CommandKind,
    /// Region id (see [`RegionSummary::id`]).
    pub region: usize,
    /// Pass number within the region, 1 = innermost; the last pass touches the outline.
    pub pass: usize,
    /// How far inside the outline the ball's crown stays in this pass, m (0: it touches).
    pub offset_m: f64,
    /// θ1, slewing angle, rad (positive left).
    pub theta1_rad: f64,
    /// θ2, lifting angle, rad (positive up).
    pub theta2_rad: f64,
    /// d, telescopic extension, m.
    pub d_m: f64,
    /// θ1, degrees.
    pub theta1_deg: f64,
    /// θ2, degrees.
    pub theta2_deg: f64,
    /// The four cylinder strokes, m.
    pub strokes: CylinderStrokes,
    /// Head ball centre in the roadway frame, m.
    pub head_roadway: [f64; 3],
    /// Target point on the design outline, roadway frame, m.
    pub target_roadway: [f64; 3],
    /// Target chainage, m.
    pub target_chainage_m: f64,
    /// Target section y (left of the centreline), m.
    pub target_y_m: f64,
    /// Target section z (above the floor centreline), m.
    pub target_z_m: f64,
}

/// One connected region of under-excavated cells.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RegionSummary {
    /// Region id, from 0, in order of the regions' first cells (chainage order).
    pub id: usize,
    /// Number of under-excavated cells.
    pub cells: usize,
    /// Chainage where the region's cells start, m.
    pub chainage_from_m: f64,
    /// Chainage where they end, m.
    pub chainage_to_m: f64,
    /// Deepest rock inside the outline, m.
    pub max_depth_m: f64,
    /// Number of passes (1: one pass touching the outline).
    pub passes: usize,
    /// Number of target points on the outline.
    pub targets: usize,
    /// Targets whose final (touching) pass is commanded.
    pub reachable: usize,
    /// Targets not (fully) commanded; see [`Plan::unreachable`].
    pub unreachable: usize,
}

/// A target (or one pass at it) that is not commanded, and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Unreachable {
    /// Region id.
    pub region: usize,
    /// The pass that failed (1 = innermost).
    pub pass: usize,
    /// Target point on the design outline, roadway frame, m.
    pub target_roadway: [f64; 3],
    /// Target chainage, m.
    pub target_chainage_m: f64,
    /// Target section y, m.
    pub target_y_m: f64,
    /// Target section z, m.
    pub target_z_m: f64,
    /// The head centre that would have been commanded, roadway frame, m.
    pub head_roadway: [f64; 3],
    /// Why: the joint or cylinder out of range and by how much, or the safety test that
    /// fails.
    pub reason: String,
    /// What to do: which way to move the machine, or why moving it does not help.
    pub move_machine: String,
    /// Suggested shift along the roadway, m (positive forward), if one works.
    pub move_forward_m: Option<f64>,
    /// Suggested shift across the roadway, m (positive left), if one is needed.
    pub move_left_m: Option<f64>,
}

/// The compensation plan.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Plan {
    /// What the pose uncertainty did: the allowance at the head, targets cut short of
    /// the outline or not cut, and — when nothing can be cut safely — the uncertainty
    /// that would be needed.
    pub uncertainty: UncertaintyReport,
    /// Tramming time from [`PlanConfig::tram_from`], s (included in every command's
    /// time and in the total).
    pub tram_time_s: Option<f64>,
    /// Time of the move from the boom's starting state to the first command, s, when a
    /// start was given.
    pub start_move_time_s: Option<f64>,
    /// Setpoints in order.
    pub commands: Vec<Command>,
    /// One summary per region.
    pub regions: Vec<RegionSummary>,
    /// Targets not commanded.
    pub unreachable: Vec<Unreachable>,
    /// Time to run all commands, s (moves at cylinder speed plus dwells).
    pub total_time_s: f64,
    /// What the safety checks covered.
    pub checks: SafetyChecks,
    /// Target spacing along the outline used, m.
    pub spacing_m: f64,
    /// Depth the balls' union covers continuously, m.
    pub cover_depth_m: f64,
    /// Rock thickness per pass, m.
    pub pass_depth_m: f64,
}

fn bad(field: &str, value: f64, expected: &str) -> PlanError {
    PlanError::InvalidConfig {
        field: format!("plan.{field}"),
        value,
        expected: expected.to_string(),
    }
}

impl PlanConfig {
    /// Checks every setting against the design's bands and the head radius `r` (m).
    pub fn validate(&self, design: &Design, r: f64) -> Result<(), PlanError> {
        let tol = design.tolerance;
        let t_pos = tol.over_m.min(tol.floor_over_m);
        let m = self.safety_margin_m;
        if !(m.is_finite() && m >= 0.0 && m < t_pos) {
            return Err(bad(
                "safety_margin_m",
                m,
                &format!(
                    "must be >= 0 m and smaller than the smallest over-excavation band ({t_pos} m)"
                ),
            ));
        }
        for (f, v, hi) in [
            ("joint_margin.theta1_rad", self.joint_margin.theta1, 0.2),
            ("joint_margin.theta2_rad", self.joint_margin.theta2, 0.2),
            ("joint_margin.d_m", self.joint_margin.d, 0.2),
            ("stroke_margin_m", self.stroke_margin_m, 0.2),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(bad(f, v, &format!("must be between 0 and {hi}")));
            }
        }
        let s = self.interpolation_step_m;
        if !(s.is_finite() && (0.001..=0.1).contains(&s)) {
            return Err(bad(
                "interpolation_step_m",
                s,
                "must be between 0.001 and 0.1 m",
            ));
        }
        // Between sampled states the head is within half a step of a checked one: the
        // safety margin must cover that half step.
        if s > 2.0 * self.safety_margin_m {
            return Err(bad(
                "interpolation_step_m",
                s,
                &format!(
                    "must be at most twice safety_margin_m ({} m), so no state between samples reaches past the limit",
                    self.safety_margin_m
                ),
            ));
        }
        if !(self.dwell_s.is_finite() && (0.0..=3600.0).contains(&self.dwell_s)) {
            return Err(bad("dwell_s", self.dwell_s, "must be between 0 and 3600 s"));
        }
        if let Some(p) = self.pass_depth_m {
            if !(p.is_finite() && p >= 0.01 && p <= 2.0 * r) {
                return Err(bad(
                    "pass_depth_m",
                    p,
                    &format!(
                        "must be between 0.01 m and the head diameter ({} m)",
                        2.0 * r
                    ),
                ));
            }
        }
        if let Some(c) = self.cover_depth_m {
            if !(c.is_finite() && c >= 0.001 && c < r) {
                return Err(bad(
                    "cover_depth_m",
                    c,
                    &format!("must be between 0.001 m and the head radius ({r} m)"),
                ));
            }
        }
        if let Some(q) = self.start {
            if q.check_finite().is_err() {
                return Err(bad("start", f64::NAN, "joint values must be finite"));
            }
        }
        if self.start.is_some() && self.start_strokes.is_some() {
            return Err(bad(
                "start_strokes",
                f64::NAN,
                "give the starting state as joints (start) or as strokes, not both",
            ));
        }
        self.pose_uncertainty
            .validate()
            .map_err(|(f, v, e)| bad(f, v, e))?;
        Ok(())
    }
}

/// One setpoint before ordering.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Setpoint {
    node: usize,
    pass: usize,
    offset: f64,
    q: JointState,
    strokes: CylinderStrokes,
    ball: BallCheck,
    head: [f64; 3],
}

/// Per-node data kept for commands and reports.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NodeInfo {
    target: [f64; 3],
    station: Station,
    iu: i64,
    is: i64,
}

/// Plans the compensation cutting of the under-excavated cells among `cells` (any class
/// may be passed; only [`crate::classes::CellClass::Under`] is planned) for a machine at `pose` (body →
/// roadway). With `face_chainage_m`, no ball may reach beyond the working face plus the
/// over-excavation band.
///
/// Errors only for invalid inputs; unreachable targets are part of the [`Plan`].
pub fn plan(
    design: &Design,
    cells: &[ClassifiedCell],
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    face_chainage_m: Option<f64>,
    config: &PlanConfig,
) -> Result<Plan, PlanError> {
    let targets = PlanTargets::new(design, cells, machine, face_chainage_m, config)?;
    plan_targets(&targets, pose, None)
}

/// Plans the targets of `targets` for a machine at `pose`: all of them, or with `only`
/// (indexed by target id) those it marks; the others are neither cut nor reported, and a
/// region with none of its targets marked has no summary. The start state and the
/// tramming come from the targets' [`PlanConfig`].
pub fn plan_targets(
    targets: &PlanTargets<'_>,
    pose: &Transform<Body, Roadway>,
    only: Option<&[bool]>,
) -> Result<Plan, PlanError> {
    plan_targets_from(targets, pose, only, targets.start, targets.config.tram_from)
}

/// [`plan_targets`] with the boom's starting state (checked against the hard limits
/// already) and the pose the machine trams from given here instead of by the config.
pub(crate) fn plan_targets_from(
    targets: &PlanTargets<'_>,
    pose: &Transform<Body, Roadway>,
    only: Option<&[bool]>,
    start: Option<JointState>,
    tram_from: Option<Transform<Body, Roadway>>,
) -> Result<Plan, PlanError> {
    let design = targets.design;
    let machine = targets.machine;
    let config = &targets.config;
    let rot = pose.rotation();
    if !(rot.iter().all(|v| v.is_finite()) && pose.translation().iter().all(|v| v.is_finite())) {
        return Err(PlanError::InvalidPose {
            message: "rotation and translation must be finite".into(),
        });
    }
    if let Some(o) = only {
        if o.len() != targets.len() {
            return Err(bad(
                "only",
                o.len() as f64,
                &format!("one flag per target ({})", targets.len()),
            ));
        }
    }
    let tol = design.tolerance;
    let t_neg = tol.under_m.min(tol.floor_under_m);
    let margins = targets.margins;
    let model = &targets.model;
    let tram_time_s = match &tram_from {
        None => None,
        Some(from) => Some(machine.tram_time_s(from, pose).ok_or_else(|| {
            bad(
                "tram_from",
                f64::NAN,
                "the machine has no crawler speed to time the tramming with ([tramming] speed_m_per_s)",
            )
        })?),
    };
    let unc = config.pose_uncertainty;
    let t_pos_min = tol.over_m.min(tol.floor_over_m);
    let tolerable = t_pos_min - config.safety_margin_m + t_neg;

    let mut out = Plan {
        uncertainty: UncertaintyReport {
            pose: unc,
            max_head_m: 0.0,
            tolerable_head_m: tolerable,
            targets_pulled_back: 0,
            targets_too_uncertain: 0,
            nothing_safe: None,
        },
        tram_time_s,
        start_move_time_s: None,
        commands: Vec::new(),
        regions: Vec::new(),
        unreachable: Vec::new(),
        total_time_s: 0.0,
        checks: SafetyChecks::default(),
        spacing_m: targets.spacing_m,
        cover_depth_m: targets.cover_depth_m,
        pass_depth_m: targets.pass_depth_m,
    };

    let mut prev: Option<JointState> = start;
    let mut time = tram_time_s.unwrap_or(0.0);
    // The largest lever arm of a target that was too uncertain, for the advice.
    let mut worst_lever: f64 = 0.0;
    for (rid, region) in targets.regions.iter().enumerate() {
        let rt = &region.targets;
        let passes = region.passes;
        let selected = |ni: usize| only.is_none_or(|o| o[targets.offsets[rid] + ni]);
        let n_selected = (0..rt.nodes.len()).filter(|&ni| selected(ni)).count();
        if n_selected == 0 {
            continue;
        }
        // Each setpoint with its target's data.
        let mut setpoints: Vec<(Setpoint, NodeInfo)> = Vec::new();
        let mut final_ok = vec![false; rt.nodes.len()];
        for ni in (0..rt.nodes.len()).filter(|&ni| selected(ni)) {
            let outcome = targets.node(rid, ni, pose);
            let info = &outcome.info;
            match outcome.result {
                Ok((mine, pulled_back)) => {
                    if pulled_back {
                        out.uncertainty.targets_pulled_back += 1;
                    }
                    setpoints.extend(mine.into_iter().map(|sp| (sp, outcome.info)));
                }
                Err(target_set::Miss::TooUncertain {
                    head,
                    reason,
                    advice,
                    lever_m,
                }) => {
                    out.uncertainty.targets_too_uncertain += 1;
                    worst_lever = worst_lever.max(lever_m);
                    out.unreachable.push(unreachable(
                        rid,
                        passes,
                        info,
                        head,
                        reason,
                        reach::MoveAdvice {
                            text: advice,
                            forward_m: None,
                            left_m: None,
                        },
                    ));
                }
                Err(target_set::Miss::Fails {
                    pass,
                    head,
                    note,
                    why,
                }) => {
                    let reason = note.unwrap_or_else(|| why.describe());
                    let advice = targets.advice(&why, head, pose);
                    out.unreachable
                        .push(unreachable(rid, pass, info, head, reason, advice));
                }
            }
        }

        // Sequence: passes inside-out, each a serpentine.
        for k in 1..=passes {
            let these: Vec<&(Setpoint, NodeInfo)> =
                setpoints.iter().filter(|s| s.0.pass == k).collect();
            let items: Vec<path::Item> = these
                .iter()
                .map(|s| path::Item {
                    iu: s.1.iu,
                    is: s.1.is,
                    q: s.0.q,
                })
                .collect();
            for i in path::order(&items, prev.as_ref(), &machine.cylinders) {
                let (sp, info) = (&these[i].0, &these[i].1);
                let vias = match prev {
                    None => Some(Vec::new()),
                    Some(p) => connect(model, machine, pose, &p, &sp.q, &margins, &mut out.checks),
                };
                let Some(vias) = vias else {
                    let reason = format!(
                        "no safe move from the previous setpoint (direct, telescope-in or via the boom's centre position): {}",
                        match move_ok(model, machine, pose, &prev.unwrap_or(sp.q), &sp.q, &margins, &mut SafetyChecks::default()) {
                            Err((f, e)) => format!("{} at {:.0} % of the direct move", e.describe(), 100.0 * f),
                            Ok(()) => "a retreat point fails".into(),
                        }
                    );
                    out.unreachable.push(unreachable(
                        rid,
                        sp.pass,
                        info,
                        sp.head,
                        reason,
                        reach::MoveAdvice {
                            text: "none: re-plan from another boom position".into(),
                            forward_m: None,
                            left_m: None,
                        },
                    ));
                    continue;
                };
                let first = out.commands.is_empty();
                let t_before = time;
                for (vq, vs, vb) in vias {
                    if let Some(p) = prev {
                        time += machine.cylinders.move_time(&p, &vq);
                    }
                    out.checks.record(&vb, false);
                    out.commands.push(command(
                        out.commands.len(),
                        time,
                        CommandKind::Retreat,
                        rid,
                        sp,
                        info,
                        vq,
                        vs,
                        machine,
                        pose,
                    ));
                    prev = Some(vq);
                }
                if let Some(p) = prev {
                    time += machine.cylinders.move_time(&p, &sp.q);
                }
                if first && start.is_some() {
                    out.start_move_time_s = Some(time - t_before);
                }
                out.uncertainty.max_head_m =
                    out.uncertainty.max_head_m.max(unc.at_head(machine, &sp.q));
                out.checks.record(&sp.ball, false);
                out.commands.push(command(
                    out.commands.len(),
                    time,
                    CommandKind::Cut,
                    rid,
                    sp,
                    info,
                    sp.q,
                    sp.strokes,
                    machine,
                    pose,
                ));
                time += config.dwell_s;
                prev = Some(sp.q);
                if sp.pass == passes {
                    final_ok[sp.node] = true;
                }
            }
        }
        let reachable = final_ok.iter().filter(|&&b| b).count();
        out.regions.push(RegionSummary {
            id: rid,
            cells: rt.cells,
            chainage_from_m: rt.chainage_from,
            chainage_to_m: rt.chainage_to,
            max_depth_m: rt.max_depth,
            passes,
            targets: n_selected,
            reachable,
            unreachable: n_selected - reachable,
        });
    }
    out.total_time_s = time;
    let total_targets: usize = out.regions.iter().map(|r| r.targets).sum();
    let too = out.uncertainty.targets_too_uncertain;
    if out.commands.is_empty() && too > 0 && too == total_targets {
        out.uncertainty.nothing_safe = Some(format!(
            "nothing can be cut safely: k·σ of the pose at the head reaches {:.3} m, more than the {:.3} m a cut can allow (t_pos {t_pos_min:.3} m − margin {:.3} m + t_neg {t_neg:.3} m); {}",
            unc.at_lever(worst_lever),
            tolerable,
            config.safety_margin_m,
            uncertainty_advice(&unc, tolerable, worst_lever)
        ));
    }
    Ok(out)
}

/// The pose uncertainty that would let a head at `lever_m` stay within `allowed_m`.
fn uncertainty_advice(unc: &PoseUncertainty, allowed_m: f64, lever_m: f64) -> String {
    let pos = unc.position_sigma_for(allowed_m, lever_m);
    let ang = unc.angle_sigma_for(allowed_m, lever_m);
    let both = allowed_m / unc.k_sigma / (1.0 + lever_m * lever_m).sqrt();
    let mut s = format!(
        "needs a pose known to k·σ ≤ {allowed_m:.3} m at a {lever_m:.2} m lever arm (now {:.3} m): ",
        unc.at_lever(lever_m)
    );
    match (pos, ang) {
        (Some(p), _) if p < unc.position_sigma_m => {
            s += &format!("position σ ≤ {p:.4} m at the present angle σ");
            if let Some(a) = ang {
                s += &format!(
                    ", or angle σ ≤ {:.4}° at the present position σ",
                    a.to_degrees()
                );
            }
        }
        (_, Some(a)) => s += &format!("angle σ ≤ {:.4}° at the present position σ", a.to_degrees()),
        _ => {
            s += &format!(
                "e.g. position σ ≤ {both:.4} m with angle σ ≤ {:.4}°",
                both.to_degrees()
            )
        }
    }
    s
}

/// The boom's starting state: given as joints, or from the cylinder strokes; checked
/// against the hard joint and stroke limits (the boom is there, so no margins).
fn start_state(
    machine: &MachineModel,
    config: &PlanConfig,
) -> Result<Option<JointState>, PlanError> {
    let q = match (config.start, config.start_strokes) {
        (Some(q), _) => q,
        (None, Some(s)) => machine
            .cylinders
            .joints(&s)
            .map_err(|e| PlanError::InvalidConfig {
                field: "plan.start_strokes".into(),
                value: f64::NAN,
                expected: format!("strokes of a state the boom can be in: {e}"),
            })?,
        (None, None) => return Ok(None),
    };
    machine
        .limits
        .contains(&q, JointMargin::ZERO)
        .and_then(|_| machine.cylinders.strokes(&q).map(|_| ()))
        .map_err(|e| PlanError::InvalidConfig {
            field: "plan.start".into(),
            value: f64::NAN,
            expected: format!("a state within the joint and stroke limits: {e}"),
        })?;
    Ok(Some(q))
}

fn unreachable(
    region: usize,
    pass: usize,
    info: &NodeInfo,
    head: [f64; 3],
    reason: String,
    advice: reach::MoveAdvice,
) -> Unreachable {
    Unreachable {
        region,
        pass,
        target_roadway: info.target,
        target_chainage_m: info.station.chainage,
        target_y_m: info.station.y,
        target_z_m: info.station.z,
        head_roadway: head,
        reason,
        move_machine: advice.text,
        move_forward_m: advice.forward_m,
        move_left_m: advice.left_m,
    }
}

#[allow(clippy::too_many_arguments)]
fn command(
    index: usize,
    time_s: f64,
    kind: CommandKind,
    region: usize,
    sp: &Setpoint,
    info: &NodeInfo,
    q: JointState,
    strokes: CylinderStrokes,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
) -> Command {
    Command {
        index,
        time_s,
        kind,
        region,
        pass: sp.pass,
        offset_m: sp.offset,
        theta1_rad: q.theta1,
        theta2_rad: q.theta2,
        d_m: q.d,
        theta1_deg: q.theta1.to_degrees(),
        theta2_deg: q.theta2.to_degrees(),
        strokes,
        head_roadway: safety::head_roadway(machine, pose, &q),
        target_roadway: info.target,
        target_chainage_m: info.station.chainage,
        target_y_m: info.station.y,
        target_z_m: info.station.z,
    }
}

/// A safe way from `a` to `b`: the intermediate setpoints (joint state, strokes, ball
/// check), empty for a direct move; `None` if neither the direct move nor a retreat is
/// safe. On success the checks of the chosen way are added to `tally`.
#[allow(clippy::type_complexity)]
fn connect(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    a: &JointState,
    b: &JointState,
    m: &Margins,
    tally: &mut SafetyChecks,
) -> Option<Vec<(JointState, CylinderStrokes, BallCheck)>> {
    let d_in = machine.limits.d.0 + m.joints.d;
    let a_in = JointState { d: d_in, ..*a };
    let b_in = JointState { d: d_in, ..*b };
    let (t_lo, t_hi) = machine.limits.theta2;
    let mid = (0.5 * (a.theta2 + b.theta2)).clamp(t_lo + m.joints.theta2, t_hi - m.joints.theta2);
    let centre_mid = JointState::new(0.0, mid, d_in);
    let centre = machine.travel_state(m.joints);
    let candidates: [Vec<JointState>; 4] = [
        vec![],
        vec![a_in, b_in],
        vec![a_in, centre_mid, b_in],
        vec![a_in, centre, b_in],
    ];
    'cand: for cand in candidates {
        let mut vias: Vec<JointState> = Vec::new();
        for v in cand {
            let last = vias.last().copied().unwrap_or(*a);
            if (v.theta1 - last.theta1).abs()
                + (v.theta2 - last.theta2).abs()
                + (v.d - last.d).abs()
                > 1e-12
                && (v.theta1 - b.theta1).abs() + (v.theta2 - b.theta2).abs() + (v.d - b.d).abs()
                    > 1e-12
            {
                vias.push(v);
            }
        }
        let mut local = *tally;
        let mut checked = Vec::with_capacity(vias.len());
        for v in &vias {
            match setpoint_ok(model, machine, pose, v, m) {
                Ok((s, ball)) => checked.push((*v, s, ball)),
                Err(_) => continue 'cand,
            }
        }
        let mut from = *a;
        for to in vias.iter().chain(std::iter::once(b)) {
            if move_ok(model, machine, pose, &from, to, m, &mut local).is_err() {
                continue 'cand;
            }
            from = *to;
        }
        *tally = local;
        return Some(checked);
    }
    None
}

/// The default interpolation step of [`check_command_safety`], m.
pub const CHECK_STEP_M: f64 = 0.005;

/// Re-checks a command list on its own, from the joint values alone: every command's
/// joints within their limits and its strokes within theirs (no margins: the hard
/// limits), its strokes and head position consistent with its joints, its ball within
/// outline + t_pos and face + t_pos less half a check step, and every move between
/// consecutive commands, interpolated linearly in joint space at ≤ [`CHECK_STEP_M`] of
/// head travel, likewise — so no state between two samples reaches past the limit.
pub fn check_command_safety(
    design: &Design,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    commands: &[Command],
    face_chainage_m: Option<f64>,
) -> Result<SafetyChecks, SafetyViolation> {
    check_command_safety_with(
        design,
        machine,
        pose,
        commands,
        face_chainage_m,
        &PoseUncertainty::EXACT,
    )
}

/// [`check_command_safety`] for a pose known only to `uncertainty`: every check keeps
/// k·σ at the head (and along the boom) clear as well, so the commands are safe for any
/// pose within k σ of the measured one (to first order).
pub fn check_command_safety_with(
    design: &Design,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    commands: &[Command],
    face_chainage_m: Option<f64>,
    uncertainty: &PoseUncertainty,
) -> Result<SafetyChecks, SafetyViolation> {
    check_command_safety_from(
        design,
        machine,
        pose,
        None,
        commands,
        face_chainage_m,
        uncertainty,
    )
}

/// [`check_command_safety_with`] with the boom starting at `start`: the move from it to
/// the first command is checked too (a violation on it names the first command, with
/// the fraction of the way).
pub fn check_command_safety_from(
    design: &Design,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    start: Option<JointState>,
    commands: &[Command],
    face_chainage_m: Option<f64>,
    uncertainty: &PoseUncertainty,
) -> Result<SafetyChecks, SafetyViolation> {
    let model = SafetyModel::new(design, machine.head_radius(), face_chainage_m);
    let m = Margins::recheck(*uncertainty);
    let mut tally = SafetyChecks::default();
    let violation = |index: usize, fraction: Option<f64>, head: [f64; 3], f: Failure| match f {
        Failure::Outline(b) => SafetyViolation::BeyondOutline {
            index,
            fraction,
            head_roadway: head,
            chainage_m: b.chainage_m,
            reach_m: b.reach_m,
            allowed_m: b.allowed_m,
        },
        Failure::Boom(b, at) => SafetyViolation::BoomBeyondOutline {
            index,
            fraction,
            from_pivot_m: at,
            chainage_m: b.chainage_m,
            reach_m: b.reach_m,
            allowed_m: b.allowed_m,
        },
        Failure::Face(b) => SafetyViolation::BeyondFace {
            index,
            fraction,
            head_roadway: head,
            reach_chainage_m: b.chainage_m + machine.head_radius(),
            face_chainage_m: model.face().unwrap_or(f64::NAN),
            allowed_m: design.tolerance.over_m,
        },
        Failure::Limits(e) => SafetyViolation::Limits {
            index,
            fraction,
            message: refusal_words::describe_kinematics(&e),
        },
    };
    let mut prev: Option<JointState> = start;
    for c in commands {
        let q = JointState::new(c.theta1_rad, c.theta2_rad, c.d_m);
        let head = safety::head_roadway(machine, pose, &q);
        let (strokes, ball) = setpoint_ok(&model, machine, pose, &q, &m)
            .map_err(|f| violation(c.index, None, head, f))?;
        let inconsistent = |field: &str, message: String| SafetyViolation::Inconsistent {
            index: c.index,
            field: field.to_string(),
            message,
        };
        let dist = (0..3)
            .map(|i| (head[i] - c.head_roadway[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        if dist.is_nan() || dist > 1e-6 {
            return Err(inconsistent(
                "head_roadway",
                format!(
                    "{:?} m, but the joints put the head at {head:?} m ({dist:.3e} m apart)",
                    c.head_roadway
                ),
            ));
        }
        for (name, got, want) in [
            ("strokes.slew_left", c.strokes.slew_left, strokes.slew_left),
            (
                "strokes.slew_right",
                c.strokes.slew_right,
                strokes.slew_right,
            ),
            ("strokes.lift", c.strokes.lift, strokes.lift),
            (
                "strokes.telescopic",
                c.strokes.telescopic,
                strokes.telescopic,
            ),
            ("theta1_deg", c.theta1_deg, c.theta1_rad.to_degrees()),
            ("theta2_deg", c.theta2_deg, c.theta2_rad.to_degrees()),
        ] {
            if (got - want).is_nan() || (got - want).abs() > 1e-6 {
                return Err(inconsistent(
                    name,
                    format!("{got}, but the joints give {want}"),
                ));
            }
        }
        if let Some(p) = prev {
            move_ok(&model, machine, pose, &p, &q, &m, &mut tally).map_err(|(f, e)| {
                let at = safety::lerp(&p, &q, f);
                violation(
                    c.index,
                    Some(f),
                    safety::head_roadway(machine, pose, &at),
                    e,
                )
            })?;
        }
        tally.record(&ball, false);
        prev = Some(q);
    }
    Ok(tally)
}

//! The boom while the machine trams between stations (issue 17).
//!
//! The machine trams with the boom in its travel state ([`MachineModel::travel_state`]:
//! straight ahead, level, telescope in). Where that state clears the roadway at the
//! station it may not on the way: on a curve the head straight ahead swings towards the
//! outer wall, a section narrows, the face comes near. So a tram is checked as a move:
//! the body follows the roadway from where it stands to the station — chainage and
//! lateral offset interpolated, each pose on the alignment's frame as
//! [`super::station_pose`] places a station — sampled finely enough that the head moves
//! at most one step between samples, and every sample passes the full setpoint test (the
//! head ball with the pose uncertainty, the boom arm, the face; the joints do not move),
//! with half the head's step between samples added to the ball's margin. The planner
//! tests with its own margins ([`PlanTargets::tram_ok`]: a tram that fails stops the
//! plan before that station); the independent re-check ([`check_tram_safety`]) with the
//! hard limits at [`super::CHECK_STEP_M`].

use crate::design::Design;
use crate::frames::{Body, Point, Roadway, Transform};
use crate::kinematics::JointState;

use super::machine::MachineModel;
use super::safety::{head_roadway, setpoint_ok, Failure, Margins, SafetyModel};
use super::stations::station_pose;
use super::target_set::PlanTargets;
use super::{PoseUncertainty, SafetyChecks, SafetyViolation, CHECK_STEP_M};

/// The poses of the body from `from` to the station at `to` (chainage, lateral offset;
/// m) along the roadway, with the head (in state `q`) moving at most `step_m` between
/// consecutive ones; each with half the head's step from the one before (m).
fn tram_poses(
    design: &Design,
    machine: &MachineModel,
    q: &JointState,
    from: &Transform<Body, Roadway>,
    to: (f64, f64),
    step_m: f64,
) -> Vec<(Transform<Body, Roadway>, f64)> {
    let here = design
        .alignment
        .locate(Point::<Roadway>::from_array(from.translation()));
    let (s0, l0) = (here.chainage, here.y);
    let length = ((to.0 - s0).powi(2) + (to.1 - l0).powi(2)).sqrt();
    let mut n = ((length / step_m).ceil() as usize).max(1);
    loop {
        let poses: Vec<Transform<Body, Roadway>> = (0..=n)
            .map(|i| {
                if i == 0 {
                    return *from;
                }
                let f = i as f64 / n as f64;
                station_pose(design, s0 + f * (to.0 - s0), l0 + f * (to.1 - l0))
            })
            .collect();
        let heads: Vec<[f64; 3]> = poses.iter().map(|p| head_roadway(machine, p, q)).collect();
        let half: Vec<f64> = (0..heads.len())
            .map(|i| {
                if i == 0 {
                    return 0.0;
                }
                let (a, b) = (heads[i - 1], heads[i]);
                0.5 * ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .collect();
        // The first step may turn the body onto the alignment's frame: finer sampling
        // cannot shrink it, so it is not what decides the refinement.
        let worst = half.iter().skip(2).fold(0.0f64, |m, &h| m.max(h));
        if 2.0 * worst <= step_m || n >= 1 << 20 {
            return poses.into_iter().zip(half).collect();
        }
        n *= 2;
    }
}

/// Tests every pose of the tram with `q` and margins `m`; the chainage of the first
/// sample that fails and why.
fn check_poses(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    poses: &[(Transform<Body, Roadway>, f64)],
    q: &JointState,
    m: &Margins,
    checks: &mut SafetyChecks,
) -> Result<(), (f64, Failure)> {
    for (pose, half_step) in poses {
        let here = Margins {
            ball_m: m.ball_m + half_step,
            ..*m
        };
        match setpoint_ok(model, machine, pose, q, &here) {
            Ok((_, ball)) => checks.record(&ball, true),
            Err(f) => {
                let at = model
                    .design()
                    .alignment
                    .locate(Point::<Roadway>::from_array(pose.translation()))
                    .chainage;
                return Err((at, f));
            }
        }
    }
    Ok(())
}

impl PlanTargets<'_> {
    /// Whether the machine can tram from `from` to the station at `to` (chainage,
    /// lateral offset; m) with the boom in its travel state, by the plan's margins
    /// (module doc); `Err`: where on the way and why not.
    pub fn tram_ok(&self, from: &Transform<Body, Roadway>, to: (f64, f64)) -> Result<(), String> {
        let q = self.travel_state();
        let poses = tram_poses(self.design, self.machine, &q, from, to, self.margins.step_m);
        check_poses(
            &self.model,
            self.machine,
            &poses,
            &q,
            &self.margins,
            &mut SafetyChecks::default(),
        )
        .map_err(|(at, f)| format!("at chainage {at:.2} m of the way {}", f.describe()))
    }
}

/// One tram to re-check with [`check_tram_safety`].
#[derive(Clone, Copy, Debug)]
pub struct TramLeg<'a> {
    /// The body's pose where the tram starts.
    pub from: &'a Transform<Body, Roadway>,
    /// The station trammed to (its number in the plan).
    pub to_station: usize,
    /// The station's chainage, m.
    pub to_chainage_m: f64,
    /// The station's lateral offset, m (positive left).
    pub to_left_m: f64,
    /// The boom's state on the way (its travel state).
    pub boom: JointState,
}

/// Re-checks a tram on its own: the body along the roadway from `leg.from` to its
/// station with the boom held at `leg.boom`, every sample at most [`CHECK_STEP_M`] of
/// head travel apart, by the hard limits (no margins but half a step and k·σ of the
/// pose).
pub fn check_tram_safety(
    design: &Design,
    machine: &MachineModel,
    leg: &TramLeg<'_>,
    face_chainage_m: Option<f64>,
    uncertainty: &PoseUncertainty,
) -> Result<SafetyChecks, SafetyViolation> {
    let model = SafetyModel::new(design, machine.head_radius(), face_chainage_m);
    let m = Margins::recheck(*uncertainty);
    let q = &leg.boom;
    let to = (leg.to_chainage_m, leg.to_left_m);
    let poses = tram_poses(design, machine, q, leg.from, to, CHECK_STEP_M);
    let mut checks = SafetyChecks::default();
    check_poses(&model, machine, &poses, q, &m, &mut checks).map_err(|(at, f)| {
        SafetyViolation::Tram {
            to_station: leg.to_station,
            chainage_m: at,
            message: f.describe(),
        }
    })?;
    Ok(checks)
}

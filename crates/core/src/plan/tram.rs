//! The boom while the machine trams between stations (issue 17).
//!
//! The machine trams with the boom in its travel state ([`MachineModel::travel_state`]:
//! straight ahead, level, telescope in). Where that state clears the roadway at the
//! station it may not on the way: on a curve the head straight ahead swings towards the
//! outer wall, a section narrows, the face comes near. So a tram is checked as a move:
//! the body follows the roadway from where it stands to the station — chainage and
//! lateral offset interpolated, each pose on the alignment's frame as
//! [`super::station_pose`] places a station — sampled every half step of the path, and
//! every sample passes the full setpoint test (the head ball with the pose uncertainty,
//! the boom arm, the face; the joints do not move), with half the larger of the head's
//! chords to the neighbouring samples added to the ball's margin: every point between
//! samples is covered, where the body turns from its actual heading onto the alignment's
//! or pitches at a change of gradient as well (the margin is wider there, never missing). The planner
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

/// Samples a tram takes at most: 2.5 km at the re-check's step. A longer tram (a
/// machine that far from its first station) is refused, not checked in part.
const MAX_SAMPLES: usize = 1_000_000;

/// Why a tram was not passed: where (the body's chainage, m) and what failed, or why it
/// could not be checked at all.
enum TramFault {
    At(f64, Failure),
    Unchecked(String),
}

/// Walks the tram from `from` to the station at `to` (chainage, lateral offset; m) along
/// the roadway, the boom held at `q`: the body's pose every `step_m / 2` of the path
/// (the first the machine's actual pose, the others on the alignment's frame), each
/// tested with margins `m` plus half the larger of the head's two chords to its
/// neighbours — so every point of every chord is covered, a turn onto the alignment's
/// frame or a change of gradient included (they only widen the margin there). Poses are
/// made as the walk goes: nothing is stored.
#[allow(clippy::too_many_arguments)]
fn walk(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    q: &JointState,
    from: &Transform<Body, Roadway>,
    to: (f64, f64),
    step_m: f64,
    m: &Margins,
    checks: &mut SafetyChecks,
) -> Result<(), TramFault> {
    let design = model.design();
    let start = from.translation();
    if !(start.iter().all(|v| v.is_finite()) && to.0.is_finite() && to.1.is_finite()) {
        return Err(TramFault::Unchecked(format!(
            "the tram from {start:?} to chainage {} m, {} m left, is not a place",
            to.0, to.1
        )));
    }
    let here = design.alignment.locate(Point::<Roadway>::from_array(start));
    let (s0, l0) = (here.chainage, here.y);
    let length = ((to.0 - s0).powi(2) + (to.1 - l0).powi(2)).sqrt();
    let n = (length / (0.5 * step_m)).ceil().max(1.0);
    if n > MAX_SAMPLES as f64 {
        return Err(TramFault::Unchecked(format!(
            "the tram is {length:.1} m long, more than is checked ({:.0} m): tram nearer first",
            MAX_SAMPLES as f64 * 0.5 * step_m
        )));
    }
    let n = n as usize;
    let pose_at = |i: usize| {
        if i == 0 {
            return *from;
        }
        let f = i as f64 / n as f64;
        station_pose(design, s0 + f * (to.0 - s0), l0 + f * (to.1 - l0))
    };
    let chord = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mut pose = pose_at(0);
    let mut head = head_roadway(machine, &pose, q);
    let mut back = 0.0f64;
    for i in 0..=n {
        let next = (i < n).then(|| {
            let p = pose_at(i + 1);
            let h = head_roadway(machine, &p, q);
            (p, h)
        });
        let ahead = next.as_ref().map_or(0.0, |(_, h)| chord(head, *h));
        let here = Margins {
            ball_m: m.ball_m + 0.5 * back.max(ahead),
            ..*m
        };
        match setpoint_ok(model, machine, &pose, q, &here) {
            Ok((_, ball)) => checks.record(&ball, true),
            Err(f) => {
                let at = design
                    .alignment
                    .locate(Point::<Roadway>::from_array(pose.translation()))
                    .chainage;
                return Err(TramFault::At(at, f));
            }
        }
        if let Some((p, h)) = next {
            (pose, head, back) = (p, h, ahead);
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
        walk(
            &self.model,
            self.machine,
            &q,
            from,
            to,
            self.margins.step_m,
            &self.margins,
            &mut SafetyChecks::default(),
        )
        .map_err(|f| match f {
            TramFault::At(at, f) => format!("at chainage {at:.2} m of the way {}", f.describe()),
            TramFault::Unchecked(why) => why,
        })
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
    let to = (leg.to_chainage_m, leg.to_left_m);
    let mut checks = SafetyChecks::default();
    walk(
        &model,
        machine,
        &leg.boom,
        leg.from,
        to,
        CHECK_STEP_M,
        &m,
        &mut checks,
    )
    .map_err(|f| {
        let (chainage_m, message) = match f {
            TramFault::At(at, f) => (at, f.describe()),
            TramFault::Unchecked(why) => (f64::NAN, why),
        };
        SafetyViolation::Tram {
            to_station: leg.to_station,
            chainage_m,
            message,
        }
    })?;
    Ok(checks)
}

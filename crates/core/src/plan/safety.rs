//! The safety checks every commanded head position and every move between two
//! setpoints must pass (SPEC §5: "a head centre whose ball would reach past the outline
//! plus t_pos anywhere is an over-cut, and must never be commanded").
//!
//! **Ball test.** For a head centre c (roadway frame) the section at c's own chainage
//! gives the exact signed deviation δ_c of c from the design outline. The signed distance
//! to the outline is 1-Lipschitz and so is the map from a roadway point to its section
//! coordinates (y, z) on straights and level curves (it is the cylindrical projection
//! about the curve's axis), so no point of the ball reaches more than δ_c + r beyond the
//! outline. The test is `δ_c + r ≤ t_pos − margin`, t_pos the over-excavation band of
//! the nearest surface — or, when the floor and the walls have different bands and a
//! surface with the tighter band lies within reach of the ball, that tighter band.
//!
//! **Pose uncertainty.** The plan knows only the measured pose; the head lands up to
//! u(q) = k·σ_head(q) away (`uncertainty.rs`, lever arm |forward(q)|). Every test below
//! is made with its margin grown by u at the state tested: `δ_c + r ≤ t_pos − margin −
//! u(q)`.
//!
//! **Boom test.** The boom arm is a cylinder of radius r_b from the lifting pivot to the
//! head centre. It is sampled every [`BOOM_STEP_M`] from the pivot up to where the head
//! ball contains it (√(r² − r_b²) short of the head centre); each sample is a ball of
//! radius r_b + step/2 (which covers the arm between samples) and passes the ball test
//! with its own lever arm.
//!
//! **Face test.** With a working face at chainage s_f, the ball must not reach past
//! s_f + t_pos (walls-and-roof band): `s_c + r ≤ s_f + t_pos − margin`.
//!
//! **Moves.** Between two setpoints the controller moves all joints at once, linearly in
//! joint space. The head's path length is bounded by `ρ_max·|Δθ1| + L_max·|Δθ2| + |Δd|`
//! (ρ_max = a2 + a34 + d_max, L_max = a34 + d_max), so checking the ball test at
//! `ceil(bound / step)` evenly spaced joint states leaves no gap longer than `step`.
//! Joint and stroke limits are convex (a box in joint space, and every stroke is monotonic
//! in its own joint), so a move between two admissible setpoints stays admissible; the
//! strokes are checked at every interpolated state anyway.

use crate::design::{Design, SectionXy, Surface};
use crate::frames::{Body, Point, Roadway, Transform};
use crate::kinematics::{forward, CylinderStrokes, JointMargin, JointState, KinematicsError};

use super::machine::MachineModel;
use super::uncertainty::PoseUncertainty;

/// Spacing of the samples along the boom arm, m (see the module doc).
pub const BOOM_STEP_M: f64 = 0.1;

/// A command or move that fails the independent safety re-check
/// ([`check_command_safety`](super::check_command_safety)).
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize)]
#[non_exhaustive]
pub enum SafetyViolation {
    /// The ball would reach beyond the outline plus the over-excavation band.
    #[error(
        "command {index}{}: the head ball reaches {reach_m:.4} m beyond the design outline at chainage {chainage_m:.3} m, more than the allowed {allowed_m:.4} m",
        at(.fraction)
    )]
    BeyondOutline {
        /// Index of the command (for a move: the command the move ends at).
        index: usize,
        /// For a move: fraction of the way from the previous command (0–1); `None` at
        /// the setpoint itself.
        fraction: Option<f64>,
        /// Head centre, roadway frame, m.
        head_roadway: [f64; 3],
        /// Chainage of the head centre, m.
        chainage_m: f64,
        /// How far the ball reaches beyond the outline, δ_c + r, m.
        reach_m: f64,
        /// The band t_pos that applies there, m.
        allowed_m: f64,
    },
    /// The boom arm would reach beyond the outline plus the over-excavation band.
    #[error(
        "command {index}{}: the boom arm, {from_pivot_m:.2} m from its pivot, reaches {reach_m:.4} m beyond the design outline at chainage {chainage_m:.3} m, more than the allowed {allowed_m:.4} m",
        at(.fraction)
    )]
    BoomBeyondOutline {
        /// Index of the command (for a move: the command the move ends at).
        index: usize,
        /// For a move: fraction of the way from the previous command.
        fraction: Option<f64>,
        /// Distance along the boom from the lifting pivot of the failing sample, m.
        from_pivot_m: f64,
        /// Chainage of that sample, m.
        chainage_m: f64,
        /// How far the arm's sample ball reaches beyond the outline, m.
        reach_m: f64,
        /// The band t_pos that applies there, m.
        allowed_m: f64,
    },
    /// The ball would reach beyond the working face plus the over-excavation band.
    #[error(
        "command {index}{}: the head ball reaches chainage {reach_chainage_m:.3} m, beyond the working face at {face_chainage_m:.3} m plus {allowed_m:.3} m",
        at(.fraction)
    )]
    BeyondFace {
        /// Index of the command (for a move: the command the move ends at).
        index: usize,
        /// For a move: fraction of the way from the previous command.
        fraction: Option<f64>,
        /// Head centre, roadway frame, m.
        head_roadway: [f64; 3],
        /// Chainage the ball reaches, s_c + r, m.
        reach_chainage_m: f64,
        /// The working face chainage, m.
        face_chainage_m: f64,
        /// The band t_pos allowed beyond the face, m.
        allowed_m: f64,
    },
    /// A joint or cylinder limit is violated.
    #[error("command {index}{}: {message}", at(.fraction))]
    Limits {
        /// Index of the command.
        index: usize,
        /// For a move: fraction of the way from the previous command.
        fraction: Option<f64>,
        /// The kinematics error, in words.
        message: String,
    },
    /// While the machine trams, the boom held in its travel state would reach past the
    /// outline plus the over-excavation band, or the face.
    #[error(
        "the tram to station {to_station}: at chainage {chainage_m:.3} m of the way {message}"
    )]
    Tram {
        /// The station trammed to.
        to_station: usize,
        /// Chainage of the body origin where the sample fails, m.
        chainage_m: f64,
        /// What fails, in words.
        message: String,
    },
    /// The command's fields contradict each other (e.g. `head_roadway` is not where
    /// the joints put the head, or a stroke does not match the joints).
    #[error("command {index}: {field} is inconsistent: {message}")]
    Inconsistent {
        /// Index of the command.
        index: usize,
        /// Field at fault.
        field: String,
        /// What disagrees, with values.
        message: String,
    },
}

fn at(fraction: &Option<f64>) -> String {
    match fraction {
        Some(f) => format!(
            " (move from the previous command, {:.1} % of the way)",
            100.0 * f
        ),
        None => String::new(),
    }
}

/// Counts and the smallest clearance of all the safety checks of a plan.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SafetyChecks {
    /// Setpoints (commands) whose ball, joints and strokes were checked.
    pub setpoints_checked: u64,
    /// Interpolated head positions on moves between setpoints that were checked.
    pub interpolated_checked: u64,
    /// The smallest t_pos − (δ_c + r) over all checks, m (≥ the safety margin for a
    /// plan; `+∞` when nothing was checked, serialised as `null`).
    pub min_clearance_m: f64,
    /// The smallest (s_f + t_pos) − (s_c + r) over all checks, m, when a face was given.
    pub min_face_clearance_m: Option<f64>,
}

impl Default for SafetyChecks {
    fn default() -> Self {
        SafetyChecks {
            setpoints_checked: 0,
            interpolated_checked: 0,
            min_clearance_m: f64::INFINITY,
            min_face_clearance_m: None,
        }
    }
}

impl SafetyChecks {
    /// Adds the counts of `other` and keeps the smaller clearances.
    pub fn merge(&mut self, other: &SafetyChecks) {
        self.setpoints_checked += other.setpoints_checked;
        self.interpolated_checked += other.interpolated_checked;
        self.min_clearance_m = self.min_clearance_m.min(other.min_clearance_m);
        self.min_face_clearance_m = match (self.min_face_clearance_m, other.min_face_clearance_m) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
    }

    pub(crate) fn record(&mut self, b: &BallCheck, interpolated: bool) {
        if interpolated {
            self.interpolated_checked += 1;
        } else {
            self.setpoints_checked += 1;
        }
        self.min_clearance_m = self.min_clearance_m.min(b.clearance_m);
        if let Some(f) = b.face_clearance_m {
            self.min_face_clearance_m = Some(self.min_face_clearance_m.map_or(f, |m| m.min(f)));
        }
    }
}

/// The result of the ball test at one head centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BallCheck {
    /// Chainage of the head centre, m.
    pub chainage_m: f64,
    /// δ_c + r: how far the ball reaches beyond the outline, m.
    pub reach_m: f64,
    /// The band that applies, m.
    pub allowed_m: f64,
    /// allowed − reach, m.
    pub clearance_m: f64,
    /// (face + band) − (s_c + r), m.
    pub face_clearance_m: Option<f64>,
}

/// What failed at one head position.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Failure {
    Outline(BallCheck),
    /// The boom arm: the check at the failing sample and its distance from the pivot, m.
    Boom(BallCheck, f64),
    Face(BallCheck),
    Limits(KinematicsError),
}

impl Failure {
    pub(crate) fn describe(&self) -> String {
        match self {
            Failure::Outline(b) => format!(
                "the head ball would reach {:.3} m beyond the design outline at chainage {:.3} m (allowed {:.3} m minus the safety margin and the pose uncertainty)",
                b.reach_m, b.chainage_m, b.allowed_m
            ),
            Failure::Boom(b, at) => format!(
                "the boom arm, {at:.2} m from its pivot, would reach {:.3} m beyond the design outline at chainage {:.3} m (allowed {:.3} m minus the safety margin and the pose uncertainty)",
                b.reach_m, b.chainage_m, b.allowed_m
            ),
            Failure::Face(b) => format!(
                "the head ball would cut {:.3} m too far beyond the working face",
                -b.face_clearance_m.unwrap_or(0.0)
            ),
            Failure::Limits(e) => super::refusal_words::describe_kinematics(e),
        }
    }
}

/// The geometry the ball test needs, prepared once per plan.
#[derive(Clone, Debug)]
pub(crate) struct SafetyModel<'a> {
    design: &'a Design,
    radius: f64,
    face: Option<f64>,
    face_band: f64,
    /// Outline samples of the surfaces with the tighter over-excavation band (empty when
    /// all bands are equal), and that band.
    tight: Vec<SectionXy>,
    tight_band: f64,
    reach_window: f64,
    /// Whether boom samples may be passed over by the Lipschitz bound (the alignment's
    /// section coordinates are 1-Lipschitz: [`crate::design::Alignment::sections_are_one_lipschitz`]).
    prune: bool,
}

impl<'a> SafetyModel<'a> {
    pub(crate) fn new(design: &'a Design, radius: f64, face: Option<f64>) -> SafetyModel<'a> {
        let tol = design.tolerance;
        let outline = design.section.outline();
        let (mut tight, mut tight_band) = (Vec::new(), tol.over_m.min(tol.floor_over_m));
        if tol.over_m != tol.floor_over_m {
            let floor_tighter = tol.floor_over_m < tol.over_m;
            let n = (outline.length() / 0.01).ceil().max(8.0) as usize;
            for k in 0..n {
                let u = outline.length() * k as f64 / n as f64;
                let is_floor = Surface::from_normal(outline.normal_at(u)) == Surface::Floor;
                if is_floor == floor_tighter {
                    tight.push(outline.point_at(u));
                }
            }
        } else {
            tight_band = tol.over_m;
        }
        SafetyModel {
            design,
            radius,
            face,
            face_band: tol.over_m,
            tight,
            tight_band,
            reach_window: radius + tol.over_m.max(tol.floor_over_m) + 0.02,
            prune: design.alignment.sections_are_one_lipschitz(),
        }
    }

    /// The ball test at head centre `c` (roadway frame, m).
    pub(crate) fn ball(&self, c: [f64; 3]) -> BallCheck {
        self.ball_of(c, self.radius)
    }

    /// The ball test for a ball of `radius` (m) at `c` (roadway frame, m).
    pub(crate) fn ball_of(&self, c: [f64; 3], radius: f64) -> BallCheck {
        let (st, dev) = self.design.deviation(Point::<Roadway>::from_array(c));
        let mut allowed = self.design.tolerance.band(dev.surface()).over_m;
        if allowed > self.tight_band {
            let w2 = self.reach_window * self.reach_window;
            let near = self
                .tight
                .iter()
                .any(|p| (p[0] - st.y).powi(2) + (p[1] - st.z).powi(2) <= w2);
            if near {
                allowed = self.tight_band;
            }
        }
        let reach = dev.delta + radius;
        BallCheck {
            chainage_m: st.chainage,
            reach_m: reach,
            allowed_m: allowed,
            clearance_m: allowed - reach,
            face_clearance_m: self
                .face
                .map(|f| f + self.face_band - (st.chainage + radius)),
        }
    }

    /// Whether a boom sample `dist_m` along the arm from one measured at δ = `delta0_m`
    /// passes the ball test of `radius` with clearance `need_m` without measuring it.
    ///
    /// On an alignment whose section coordinates are 1-Lipschitz (level curves, tangent
    /// joints; otherwise never), δ is 1-Lipschitz along the straight arm, so there
    /// δ ≤ δ₀ + dist, and no band is tighter than `tight_band` (the least of the two):
    /// the clearance is at least `tight_band − (δ₀ + dist + radius)`. Only a sample that
    /// bound clears by a micrometre is passed over, so a sample the measurement would
    /// fail is always measured, and the arm's first failing sample is the same.
    pub(crate) fn boom_sample_passes(
        &self,
        delta0_m: f64,
        dist_m: f64,
        radius: f64,
        need_m: f64,
    ) -> bool {
        self.prune && self.tight_band - (delta0_m + dist_m.abs() + radius) >= need_m + 1e-6
    }

    /// The ball test with a margin: `Err` names what fails.
    pub(crate) fn ball_ok(&self, c: [f64; 3], margin: f64) -> Result<BallCheck, Failure> {
        let b = self.ball(c);
        if b.clearance_m.is_nan() || b.clearance_m < margin {
            return Err(Failure::Outline(b));
        }
        if let Some(f) = b.face_clearance_m {
            if f.is_nan() || f < margin {
                return Err(Failure::Face(b));
            }
        }
        Ok(b)
    }

    /// The working face chainage, m.
    /// The design the model tests against.
    pub(crate) fn design(&self) -> &'a Design {
        self.design
    }

    pub(crate) fn face(&self) -> Option<f64> {
        self.face
    }
}

/// Margins a setpoint or move must keep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Margins {
    pub ball_m: f64,
    pub joints: JointMargin,
    pub stroke_m: f64,
    pub step_m: f64,
    /// Grows the ball margin by k·σ at each state tested.
    pub pose: PoseUncertainty,
}

impl Margins {
    /// The independent re-check's: the hard limits, states sampled at most
    /// [`super::CHECK_STEP_M`] of head travel apart, and — as between two samples the
    /// head is within half a step of one of them — the ball kept half a step clear of
    /// outline + t_pos, plus k·σ of the pose.
    pub(crate) fn recheck(pose: PoseUncertainty) -> Margins {
        Margins {
            ball_m: super::CHECK_STEP_M / 2.0,
            joints: JointMargin::ZERO,
            stroke_m: 0.0,
            step_m: super::CHECK_STEP_M,
            pose,
        }
    }
}

/// Joint limits (with margin) and cylinder strokes (with margin) of `q`.
pub(crate) fn joints_ok(
    machine: &MachineModel,
    q: &JointState,
    m: &Margins,
) -> Result<CylinderStrokes, KinematicsError> {
    machine.limits.contains(q, m.joints)?;
    let s = machine.cylinders.strokes(q)?;
    machine.cylinders.check_strokes(&s, m.stroke_m)?;
    Ok(s)
}

/// The head centre of joint state `q` in the roadway frame, m.
pub(crate) fn head_roadway(
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    q: &JointState,
) -> [f64; 3] {
    pose.apply(Point::<Body>::from_array(forward(&machine.geometry, q)))
        .to_array()
}

/// Full setpoint check: joints, strokes, ball, face.
pub(crate) fn setpoint_ok(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    q: &JointState,
    m: &Margins,
) -> Result<(CylinderStrokes, BallCheck), Failure> {
    let s = joints_ok(machine, q, m).map_err(Failure::Limits)?;
    let b = body_ok(model, machine, pose, q, m)?;
    Ok((s, b))
}

/// The ball test with the pose uncertainty at `q`, then the boom test (module doc).
/// Returns the head ball's check.
pub(crate) fn body_ok(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    q: &JointState,
    m: &Margins,
) -> Result<BallCheck, Failure> {
    body_ok_pruned(model, machine, pose, q, m, true)
}

/// [`body_ok`], measuring every boom sample when `prune` is false (the reference the
/// pruning is tested against: the same result, check for check).
pub(crate) fn body_ok_pruned(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    q: &JointState,
    m: &Margins,
    prune: bool,
) -> Result<BallCheck, Failure> {
    let g = &machine.geometry;
    let c = forward(g, q);
    let head = pose.apply(Point::<Body>::from_array(c)).to_array();
    let b = model.ball_ok(head, m.ball_m + m.pose.at_point(c))?;
    let p0 = g.boom_pivot(q.theta1);
    let axis = [c[0] - p0[0], c[1] - p0[1], c[2] - p0[2]];
    let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let rb = machine.boom_radius_m;
    let inside = (g.head_radius * g.head_radius - rb * rb).max(0.0).sqrt();
    let end = len - inside;
    if end > 0.0 && len > 0.0 {
        let n = (end / BOOM_STEP_M).ceil() as usize;
        let h = end / n as f64;
        let radius = rb + 0.5 * h;
        // The last sample measured: its distance from the pivot and its δ.
        let mut measured: Option<(f64, f64)> = None;
        for i in 0..=n {
            let t = i as f64 * h;
            let f = t / len;
            let p = [
                p0[0] + f * axis[0],
                p0[1] + f * axis[1],
                p0[2] + f * axis[2],
            ];
            let need = m.ball_m + m.pose.at_point(p);
            if prune {
                if let Some((t0, delta0)) = measured {
                    if model.boom_sample_passes(delta0, t - t0, radius, need) {
                        continue;
                    }
                }
            }
            let at = pose.apply(Point::<Body>::from_array(p)).to_array();
            let mut bc = model.ball_of(at, radius);
            // The arm is behind the head: the face test is the head's.
            bc.face_clearance_m = None;
            if bc.clearance_m.is_nan() || bc.clearance_m < need {
                return Err(Failure::Boom(bc, t));
            }
            measured = Some((t, bc.reach_m - radius));
        }
    }
    Ok(b)
}

/// Number of equal joint-space steps that keep every head step ≤ `step_m`.
pub(crate) fn steps(machine: &MachineModel, a: &JointState, b: &JointState, step_m: f64) -> usize {
    let g = &machine.geometry;
    let l_max = g.a34 + machine.limits.d.1.max(a.d).max(b.d);
    let rho_max = g.a2 + l_max;
    let bound = rho_max * (b.theta1 - a.theta1).abs()
        + l_max * (b.theta2 - a.theta2).abs()
        + (b.d - a.d).abs();
    ((bound / step_m).ceil() as usize).max(1)
}

/// Linear joint-space interpolation.
pub(crate) fn lerp(a: &JointState, b: &JointState, f: f64) -> JointState {
    JointState::new(
        a.theta1 + f * (b.theta1 - a.theta1),
        a.theta2 + f * (b.theta2 - a.theta2),
        a.d + f * (b.d - a.d),
    )
}

/// Checks the interpolated states strictly between `a` and `b` (the end points are
/// setpoints, checked on their own). Records every check in `tally` only on success;
/// returns the fraction and failure otherwise.
pub(crate) fn move_ok(
    model: &SafetyModel<'_>,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    a: &JointState,
    b: &JointState,
    m: &Margins,
    tally: &mut SafetyChecks,
) -> Result<(), (f64, Failure)> {
    let n = steps(machine, a, b, m.step_m);
    let mut local = *tally;
    for k in 1..n {
        let f = k as f64 / n as f64;
        let q = lerp(a, b, f);
        let s = machine
            .cylinders
            .strokes(&q)
            .and_then(|s| machine.cylinders.check_strokes(&s, m.stroke_m).map(|_| s));
        if let Err(e) = s {
            return Err((f, Failure::Limits(e)));
        }
        let ball = body_ok(model, machine, pose, &q, m).map_err(|e| (f, e))?;
        local.record(&ball, true);
    }
    *tally = local;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{Alignment, ElementSpec, Section, Shape, Tolerance};
    use crate::frames::RotationConvention;

    /// A small deterministic generator (xorshift64*): the states below are the same
    /// every run, so a failure names a reproducible case.
    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
    }

    /// On one 40 m element of `radius` (`None`: straight), or (radius `Some(0.0)`) a
    /// straight, a 25 m left curve, a 40 m right curve and a straight, tangent.
    fn design(arch: bool, radius: Option<f64>, floor_over: f64) -> Design {
        let shape = if arch {
            Shape::SemicircularArch {
                width: 4.5,
                wall_height: 1.6,
            }
        } else {
            Shape::Rectangle {
                width: 4.2,
                height: 3.4,
            }
        };
        let a = match radius {
            Some(0.0) => alignment(&[
                (8.0, None, 0.0),
                (12.0, Some(25.0), 0.0),
                (12.0, Some(-40.0), 0.0),
                (8.0, None, 0.0),
            ]),
            _ => alignment(&[(40.0, radius, 0.0)]),
        };
        Design::new(
            a,
            Section::new("section", shape).unwrap(),
            Tolerance {
                floor_over_m: floor_over,
                ..Tolerance::default()
            },
        )
        .unwrap()
    }

    fn alignment(specs: &[(f64, Option<f64>, f64)]) -> Alignment {
        let specs: Vec<ElementSpec> = specs
            .iter()
            .map(|&(length_m, radius_m, gradient)| ElementSpec {
                length_m,
                radius_m,
                gradient,
                azimuth: None,
            })
            .collect();
        Alignment::new("alignment", &specs).unwrap()
    }

    /// The bound is used only where δ is 1-Lipschitz: straights of any grade, level
    /// curves, tangent joints — not on a graded curve (its sections twist) nor across a
    /// change of grade (a kink: the nearest joint is taken above a crest).
    #[test]
    fn samples_are_passed_over_only_where_sections_are_one_lipschitz() {
        let cases = [
            (vec![(40.0, None, 0.0)], true),
            (vec![(40.0, None, 0.1)], true),
            (
                vec![
                    (10.0, None, 0.0),
                    (15.0, Some(30.0), 0.0),
                    (10.0, None, 0.0),
                ],
                true,
            ),
            (vec![(40.0, Some(30.0), 0.3)], false),
            (vec![(20.0, None, 0.15), (20.0, None, -0.15)], false),
        ];
        for (specs, prune) in cases {
            let d = Design::new(
                alignment(&specs),
                Section::new(
                    "section",
                    Shape::Rectangle {
                        width: 4.2,
                        height: 3.4,
                    },
                )
                .unwrap(),
                Tolerance::default(),
            )
            .unwrap();
            let model = SafetyModel::new(&d, 0.5, None);
            assert_eq!(
                model.boom_sample_passes(-2.0, 0.1, 0.2, 0.0),
                prune,
                "{specs:?}"
            );
        }
    }

    /// Passing over boom samples the Lipschitz bound clears gives the same answer as
    /// measuring every sample — the same pass, the same first failing sample — over
    /// states that pass, fail at the head and fail along the arm.
    #[test]
    fn pruned_boom_samples_give_the_same_result_as_measuring_every_one() {
        let machine = MachineModel::ebz_class_example();
        let lim = machine.limits;
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let (mut passed, mut head, mut boom) = (0, 0, 0);
        for (arch, radius, floor_over) in [
            (false, None, 0.1),
            (true, None, 0.06),
            (true, Some(30.0), 0.1),
            (false, Some(-40.0), 0.06),
            (true, Some(0.0), 0.06),
        ] {
            let d = design(arch, radius, floor_over);
            let model = SafetyModel::new(&d, machine.head_radius(), Some(12.0));
            // Until the arm has failed often enough on this design (or a cap).
            let boom_before = boom;
            for _ in 0..200_000 {
                if boom - boom_before >= 100 {
                    break;
                }
                let pose = Transform::assume_pose(
                    RotationConvention::YawPitchRoll,
                    [
                        rng.range(-0.6, 0.6),
                        rng.range(-0.1, 0.1),
                        rng.range(-0.1, 0.1),
                    ],
                    [
                        rng.range(2.0, 8.0),
                        rng.range(-1.2, 1.2),
                        rng.range(-0.3, 0.5),
                    ],
                );
                let q = JointState::new(
                    rng.range(lim.theta1.0, lim.theta1.1),
                    rng.range(lim.theta2.0, lim.theta2.1),
                    rng.range(lim.d.0, lim.d.1),
                );
                let m = Margins {
                    ball_m: rng.range(0.0, 0.05),
                    joints: JointMargin::ZERO,
                    stroke_m: 0.0,
                    step_m: 0.02,
                    pose: PoseUncertainty::typical(),
                };
                let pruned = body_ok_pruned(&model, &machine, &pose, &q, &m, true);
                let every = body_ok_pruned(&model, &machine, &pose, &q, &m, false);
                assert_eq!(pruned, every, "pose {pose:?}, joints {q:?}");
                match every {
                    Ok(_) => passed += 1,
                    Err(Failure::Boom(..)) => boom += 1,
                    Err(_) => head += 1,
                }
            }
        }
        assert!(
            passed > 100 && head > 100 && boom >= 400,
            "{passed} passed, {head} failed at the head, {boom} along the arm"
        );
    }

    /// The bound itself against measurement: wherever it passes a sample over, the
    /// sample measured passes too — on straights and curves, floor band tighter or not,
    /// along segments pointing anywhere, up to 3 m long (longer than any arm).
    #[test]
    fn a_sample_the_bound_passes_over_passes_when_measured() {
        let mut rng = Rng(0xD1B5_4A32_D192_ED03);
        let (mut passed_over, mut close) = (0, 0);
        for (arch, radius, floor_over) in [
            (false, None, 0.1),
            (true, None, 0.06),
            (true, Some(30.0), 0.1),
            (false, Some(-25.0), 0.06),
            (false, Some(0.0), 0.1),
        ] {
            let d = design(arch, radius, floor_over);
            let model = SafetyModel::new(&d, 0.5, None);
            for _ in 0..20_000 {
                // Half the segments anywhere, half heading almost straight at the
                // outline (there δ grows at nearly the bound's own rate).
                let dist = rng.range(0.0, 3.0);
                let (p0, p1) = if rng.unit() < 0.5 {
                    let p0 = [
                        rng.range(4.0, 36.0),
                        rng.range(-2.5, 2.5),
                        rng.range(-0.2, 3.6),
                    ];
                    let (a, z) = (rng.range(-3.2, 3.2), rng.range(-1.0, 1.0));
                    let r = (1.0 - z * z).sqrt();
                    let p1 = [
                        p0[0] + dist * r * a.cos(),
                        p0[1] + dist * r * a.sin(),
                        p0[2] + dist * z,
                    ];
                    (p0, p1)
                } else {
                    let o = d.section.outline();
                    let u = rng.range(0.0, o.length());
                    let (f, n) = (o.point_at(u), o.normal_at(u));
                    let (depth, s) = (rng.range(-0.1, 0.5), rng.range(4.0, 36.0));
                    let (jy, jz) = (rng.range(-0.05, 0.05), rng.range(-0.05, 0.05));
                    let at = |back: f64, jitter: f64| {
                        let st = crate::design::Station {
                            chainage: s,
                            y: f[0] - (depth + back) * n[0] + jitter * jy,
                            z: f[1] - (depth + back) * n[1] + jitter * jz,
                        };
                        d.alignment.place(st).to_array()
                    };
                    (at(dist, dist), at(0.0, 0.0))
                };
                let dist = (0..3).map(|k| (p1[k] - p0[k]).powi(2)).sum::<f64>().sqrt();
                let (ball, need) = (rng.range(0.1, 0.3), rng.range(0.0, 0.15));
                let delta0 = model.ball_of(p0, ball).reach_m - ball;
                if model.boom_sample_passes(delta0, dist, ball, need) {
                    passed_over += 1;
                    let c = model.ball_of(p1, ball).clearance_m;
                    assert!(c >= need, "{p0:?} → {p1:?}: clearance {c} < {need}");
                    if c < need + 0.02 {
                        close += 1;
                    }
                }
            }
        }
        assert!(
            passed_over > 5_000 && close > 100,
            "{passed_over} passed over, {close} within 2 cm of failing"
        );
    }
}

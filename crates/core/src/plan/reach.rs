//! Reachability of a head position from the machine's pose, and — when it is out of
//! reach — which way the machine must move.

use crate::design::Design;
use crate::frames::{Body, Point, Roadway, Transform};
use crate::kinematics::{inverse, JointState, KinematicsError};

use super::machine::MachineModel;
use super::safety::{joints_ok, Margins};

/// Joint state for a head centre `head` (roadway frame), with limits and strokes checked.
pub(crate) fn solve(
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    head: [f64; 3],
    m: &Margins,
) -> Result<JointState, KinematicsError> {
    let body = pose.inverse().apply(Point::<Roadway>::from_array(head));
    let q = inverse(&machine.geometry, body.to_array())?;
    joints_ok(machine, &q, m)?;
    Ok(q)
}

/// Where the machine would have to go to reach `head`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MoveAdvice {
    pub text: String,
    pub forward_m: Option<f64>,
    pub left_m: Option<f64>,
}

const STEP_ALONG_M: f64 = 0.05;
const MAX_ALONG_M: f64 = 300.0;
const STEP_ACROSS_M: f64 = 0.05;
const MAX_ACROSS_M: f64 = 1.0;
const MAX_ALONG_WITH_ACROSS_M: f64 = 10.0;

/// The smallest shift of the machine (same heading) along the roadway, or across it and
/// along it, from which `head` is within the joint and stroke limits.
pub(crate) fn advise(
    design: &Design,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    head: [f64; 3],
    m: &Margins,
) -> MoveAdvice {
    let t = pose.translation();
    let st = design.alignment.locate(Point::<Roadway>::from_array(t));
    let (_, along, left, _) = design.alignment.frame_at(st.chainage);
    let rot = pose.rotation();
    let works = |dx: f64, dy: f64| {
        let shifted = Transform::<Body, Roadway>::assume_matrix(
            rot,
            [
                t[0] + dx * along[0] + dy * left[0],
                t[1] + dx * along[1] + dy * left[1],
                t[2] + dx * along[2] + dy * left[2],
            ],
        );
        solve(machine, &shifted, head, m).is_ok()
    };
    let body = pose.inverse().apply(Point::<Roadway>::from_array(head));
    let far = (body.x().abs() + 20.0).min(MAX_ALONG_M);
    let n = (far / STEP_ALONG_M).ceil() as i64;
    for k in 1..=n {
        for sign in [1.0, -1.0] {
            let dx = sign * k as f64 * STEP_ALONG_M;
            if works(dx, 0.0) {
                let text = if dx > 0.0 {
                    format!("move the machine forward at least {dx:.2} m along the roadway")
                } else {
                    format!(
                        "move the machine back at least {:.2} m along the roadway",
                        -dx
                    )
                };
                return MoveAdvice {
                    text,
                    forward_m: Some(dx),
                    left_m: None,
                };
            }
        }
    }
    let ny = (MAX_ACROSS_M / STEP_ACROSS_M).round() as i64;
    let nx = (MAX_ALONG_WITH_ACROSS_M / (2.0 * STEP_ALONG_M)).round() as i64;
    for ky in 1..=ny {
        for sy in [1.0, -1.0] {
            let dy = sy * ky as f64 * STEP_ACROSS_M;
            for kx in 0..=nx {
                for sx in [1.0, -1.0] {
                    let dx = sx * kx as f64 * 2.0 * STEP_ALONG_M;
                    if kx == 0 && sx < 0.0 {
                        continue;
                    }
                    if works(dx, dy) {
                        let side = if dy > 0.0 { "left" } else { "right" };
                        let along = if dx > 0.0 {
                            format!(" and forward {dx:.2} m")
                        } else if dx < 0.0 {
                            format!(" and back {:.2} m", -dx)
                        } else {
                            String::new()
                        };
                        return MoveAdvice {
                            text: format!(
                                "move the machine {side} at least {:.2} m across the roadway{along}",
                                dy.abs()
                            ),
                            forward_m: Some(dx),
                            left_m: Some(dy),
                        };
                    }
                }
            }
        }
    }
    MoveAdvice {
        text: format!(
            "no machine position within {far:.0} m along or {MAX_ACROSS_M:.1} m across the roadway reaches it with this heading: it is beyond the boom's reach (e.g. above its cutting height)"
        ),
        forward_m: None,
        left_m: None,
    }
}

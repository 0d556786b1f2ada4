//! Forward and inverse kinematics of the cutting boom (SPEC §5, paper eq. 6).

use std::f64::consts::{FRAC_PI_2, PI};

use serde::{Deserialize, Serialize};

use crate::error::{
    finite, margin, non_negative, not_positive, ordered, positive, Joint, KinematicsError,
};

/// The cutting boom's fixed dimensions, all in metres, in the machine body frame
/// (X forward, Y left, Z up, origin at the bottom centre of the machine).
///
/// The turntable's slewing axis is vertical through (a0 + a1, 0, ·); the boom
/// pivot sits a2 ahead of that axis at height b123; the head-ball centre sits a34
/// beyond the pivot along the boom when the telescopic part is retracted (d = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoomGeometry {
    /// Forward offset of the turntable's reference from the body origin (m).
    pub a0: f64,
    /// Forward offset of the turntable's slewing axis from that reference (m).
    pub a1: f64,
    /// Horizontal distance from the slewing axis to the boom's lifting pivot (m, >= 0).
    pub a2: f64,
    /// a3 + a4: lifting pivot to head-ball centre at d = 0 (m, > 0).
    pub a34: f64,
    /// b1 + b2 + b3: height of the lifting pivot above the body origin (m, > 0).
    pub b123: f64,
    /// Radius of the cutting head's ball crown (m, > 0).
    pub head_radius: f64,
}

impl BoomGeometry {
    /// Checks every dimension: all finite, a34 > 0, head_radius > 0, a2 >= 0, b123 > 0.
    pub fn validate(&self) -> Result<(), KinematicsError> {
        crate::error::finite_param("a0", self.a0, "m")?;
        crate::error::finite_param("a1", self.a1, "m")?;
        non_negative("a2", self.a2, "m")?;
        positive("a34", self.a34, "m")?;
        positive("b123", self.b123, "m")?;
        positive("head_radius", self.head_radius, "m")?;
        Ok(())
    }

    /// The point where the slewing axis meets the pivot height, (a0 + a1, 0, b123),
    /// in the body frame (m). The inverse kinematics works relative to it.
    pub fn turntable_centre(&self) -> [f64; 3] {
        [self.a0 + self.a1, 0.0, self.b123]
    }

    /// The boom's lifting pivot for a slewing angle `theta1` (rad), body frame (m).
    pub fn boom_pivot(&self, theta1: f64) -> [f64; 3] {
        let (s1, c1) = theta1.sin_cos();
        [self.a0 + self.a1 + c1 * self.a2, s1 * self.a2, self.b123]
    }
}

/// A boom configuration: the three joint values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// θ1, turntable slewing angle (rad, positive to the left, 0 straight ahead).
    pub theta1: f64,
    /// θ2, boom lifting angle (rad, positive up, 0 horizontal).
    pub theta2: f64,
    /// d, telescopic extension (m, 0 retracted).
    pub d: f64,
}

impl JointState {
    /// Creates a joint state from θ1 (rad), θ2 (rad) and d (m).
    pub fn new(theta1: f64, theta2: f64, d: f64) -> Self {
        Self { theta1, theta2, d }
    }

    /// Returns `NonFinite` naming the first non-finite joint value.
    pub fn check_finite(&self) -> Result<(), KinematicsError> {
        finite("joint theta1", self.theta1)?;
        finite("joint theta2", self.theta2)?;
        finite("joint d", self.d)?;
        Ok(())
    }
}

/// Safety margins by which [`JointLimits::contains`] shrinks each joint's range on both sides.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointMargin {
    /// Margin on θ1 (rad, >= 0).
    pub theta1: f64,
    /// Margin on θ2 (rad, >= 0).
    pub theta2: f64,
    /// Margin on d (m, >= 0).
    pub d: f64,
}

impl JointMargin {
    /// No margin: the limits themselves.
    pub const ZERO: JointMargin = JointMargin {
        theta1: 0.0,
        theta2: 0.0,
        d: 0.0,
    };
}

/// The joints' allowed ranges, each `(min, max)` inclusive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// θ1 range (rad).
    pub theta1: (f64, f64),
    /// θ2 range (rad).
    pub theta2: (f64, f64),
    /// d range (m).
    pub d: (f64, f64),
}

impl JointLimits {
    /// Checks the limits against the closed-form kinematics: every range finite and
    /// ordered, θ1 within (−π, π), θ2 within (−π/2, π/2), and a34 + d > 0 over the d range.
    pub fn validate(&self, geom: &BoomGeometry) -> Result<(), KinematicsError> {
        let t1 = ordered("theta1", self.theta1)?;
        let t2 = ordered("theta2", self.theta2)?;
        let d = ordered("d", self.d)?;
        if !(t1.0 > -PI && t1.1 < PI) {
            return Err(KinematicsError::InvalidRange {
                field: "theta1".into(),
                min: t1.0,
                max: t1.1,
                requirement: "must lie within (-π, π) rad".into(),
            });
        }
        if !(t2.0 > -FRAC_PI_2 && t2.1 < FRAC_PI_2) {
            return Err(KinematicsError::InvalidRange {
                field: "theta2".into(),
                min: t2.0,
                max: t2.1,
                requirement: "must lie within (-π/2, π/2) rad".into(),
            });
        }
        if not_positive(geom.a34 + d.0) {
            return Err(KinematicsError::InvalidRange {
                field: "d".into(),
                min: d.0,
                max: d.1,
                requirement: format!("min must be > -a34 = {} m", -geom.a34),
            });
        }
        Ok(())
    }

    /// Checks that `q` lies within the limits shrunk by `margin` on both sides.
    ///
    /// Errors: `NonFinite` for a non-finite joint value, `InvalidValue` for a negative
    /// or non-finite margin, `JointOutOfLimits` naming the first joint that is out
    /// (θ1, then θ2, then d) and by how much.
    pub fn contains(&self, q: &JointState, margin: JointMargin) -> Result<(), KinematicsError> {
        q.check_finite()?;
        check_joint(Joint::Theta1, q.theta1, self.theta1, margin.theta1)?;
        check_joint(Joint::Theta2, q.theta2, self.theta2, margin.theta2)?;
        check_joint(Joint::D, q.d, self.d, margin.d)?;
        Ok(())
    }
}

fn check_joint(
    joint: Joint,
    value: f64,
    (min, max): (f64, f64),
    m: f64,
) -> Result<(), KinematicsError> {
    let field = match joint {
        Joint::Theta1 => "margin.theta1",
        Joint::Theta2 => "margin.theta2",
        Joint::D => "margin.d",
    };
    let m = margin(field, m, joint.unit())?;
    let (lo, hi) = (min + m, max - m);
    let excess = if value < lo {
        lo - value
    } else if value > hi {
        value - hi
    } else if lo <= hi && !lo.is_nan() && !hi.is_nan() {
        return Ok(());
    } else {
        // The margin swallowed the range (or the limits are NaN): nothing is inside.
        (value - lo).abs().min((value - hi).abs())
    };
    Err(KinematicsError::JointOutOfLimits {
        joint,
        value,
        min,
        max,
        margin: m,
        excess,
    })
}

/// Head-ball centre in the body frame (m) for joint state `q` (SPEC §5):
///
/// with L = a34 + d,
/// c_x = a0 + a1 + cos θ1 · (a2 + L cos θ2),
/// c_y = sin θ1 · (a2 + L cos θ2),
/// c_z = b123 + L sin θ2.
///
/// Non-finite inputs give non-finite outputs; nothing panics.
pub fn forward(geom: &BoomGeometry, q: &JointState) -> [f64; 3] {
    let l = geom.a34 + q.d;
    let (s1, c1) = q.theta1.sin_cos();
    let (s2, c2) = q.theta2.sin_cos();
    let reach = geom.a2 + l * c2;
    [
        geom.a0 + geom.a1 + c1 * reach,
        s1 * reach,
        geom.b123 + l * s2,
    ]
}

/// The smallest horizontal reach ρ (m) beyond the boom pivot that [`inverse`]
/// accepts; closer to the slewing axis, θ1 is numerically meaningless.
pub const MIN_REACH: f64 = 1e-9;

/// Closed-form inverse of [`forward`]: the joint state whose head centre is `c`
/// (body frame, m).
///
/// With q = c − (a0 + a1, 0, b123): θ1 = atan2(q_y, q_x), ρ = hypot(q_x, q_y) − a2,
/// θ2 = atan2(q_z, ρ), d = hypot(ρ, q_z) − a34. The solution returned has
/// θ1 ∈ (−π, π] and θ2 ∈ (−π/2, π/2) (the boom points away from the slewing axis).
///
/// Errors: `NonFinite` for a non-finite coordinate; `Unreachable` when ρ ≤ [`MIN_REACH`] (the
/// point is on, or within a2 of, the slewing axis, including the pivot itself),
/// or when the result overflows.
/// Joint limits are not checked here: see [`JointLimits::contains`].
pub fn inverse(geom: &BoomGeometry, c: [f64; 3]) -> Result<JointState, KinematicsError> {
    finite("head centre x", c[0])?;
    finite("head centre y", c[1])?;
    finite("head centre z", c[2])?;
    let qx = c[0] - (geom.a0 + geom.a1);
    let qy = c[1];
    let qz = c[2] - geom.b123;
    let rho = qx.hypot(qy) - geom.a2;
    if rho.is_nan() {
        return Err(KinematicsError::Unreachable {
            point: c,
            reason: "the geometry is not finite",
        });
    }
    if rho <= MIN_REACH {
        return Err(KinematicsError::Unreachable {
            point: c,
            reason: "it is within a2 of the slewing axis (behind or at the boom pivot)",
        });
    }
    let q = JointState {
        theta1: qy.atan2(qx),
        theta2: qz.atan2(rho),
        d: rho.hypot(qz) - geom.a34,
    };
    if q.check_finite().is_err() {
        return Err(KinematicsError::Unreachable {
            point: c,
            reason: "it is out of numeric range",
        });
    }
    Ok(q)
}

/// The cutting head's orientation in the body frame, R = Rz(θ1)·Ry(−θ2).
///
/// Columns are the head's own axes expressed in the body frame: column 0 is the
/// boom axis (pointing from the pivot to the head centre), column 1 is the boom's
/// lateral axis (to the left), column 2 is the boom's "up" normal. This is the
/// paper's matrix [u v w] with the axes renamed to X forward / Y left and with the
/// corrected entry u3 = +sin θ1·sin θ2 (SPEC §5). Orthonormal with det = +1.
pub fn boom_rotation(q: &JointState) -> [[f64; 3]; 3] {
    let (s1, c1) = q.theta1.sin_cos();
    let (s2, c2) = q.theta2.sin_cos();
    [
        [c1 * c2, -s1, -c1 * s2],
        [s1 * c2, c1, -s1 * s2],
        [s2, 0.0, c2],
    ]
}

/// The Jacobian of [`forward`]: `J[i][j] = ∂c_i / ∂q_j` with c = (c_x, c_y, c_z) in
/// metres and q = (θ1 in rad, θ2 in rad, d in m); columns 0–1 are in m/rad, column 2 is
/// dimensionless.
pub fn jacobian(geom: &BoomGeometry, q: &JointState) -> [[f64; 3]; 3] {
    let l = geom.a34 + q.d;
    let (s1, c1) = q.theta1.sin_cos();
    let (s2, c2) = q.theta2.sin_cos();
    let reach = geom.a2 + l * c2;
    [
        [-s1 * reach, -c1 * l * s2, c1 * c2],
        [c1 * reach, -s1 * l * s2, s1 * c2],
        [0.0, l * c2, s2],
    ]
}

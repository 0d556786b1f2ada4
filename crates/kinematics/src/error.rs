//! The crate's error type.

use std::fmt;

use thiserror::Error;

/// One joint of the cutting boom.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Joint {
    /// θ1, the turntable's slewing angle (radians, positive to the left).
    Theta1,
    /// θ2, the boom's lifting angle (radians, positive up).
    Theta2,
    /// d, the telescopic extension (metres).
    D,
}

impl Joint {
    /// The joint's name as used in messages and files: `theta1`, `theta2` or `d`.
    pub fn name(self) -> &'static str {
        match self {
            Joint::Theta1 => "theta1",
            Joint::Theta2 => "theta2",
            Joint::D => "d",
        }
    }

    /// The unit of the joint's value inside the code: `rad` or `m`.
    pub fn unit(self) -> &'static str {
        match self {
            Joint::Theta1 | Joint::Theta2 => "rad",
            Joint::D => "m",
        }
    }
}

impl fmt::Display for Joint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One hydraulic cylinder of the cutting boom.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CylinderId {
    /// A slewing cylinder considered on its own (not as part of a pair).
    Slew,
    /// The left slewing cylinder (its length grows as θ1 grows).
    SlewLeft,
    /// The right slewing cylinder (the left one's mirror image: it sees −θ1).
    SlewRight,
    /// The lifting cylinder (drives θ2).
    Lift,
    /// The telescopic cylinder (its stroke is d).
    Telescopic,
}

impl CylinderId {
    /// A short lowercase name: `slewing`, `left slewing`, `right slewing`, `lifting`, `telescopic`.
    pub fn name(self) -> &'static str {
        match self {
            CylinderId::Slew => "slewing",
            CylinderId::SlewLeft => "left slewing",
            CylinderId::SlewRight => "right slewing",
            CylinderId::Lift => "lifting",
            CylinderId::Telescopic => "telescopic",
        }
    }
}

impl fmt::Display for CylinderId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything that can go wrong in boom kinematics and cylinder computations.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum KinematicsError {
    /// An input value is NaN or infinite.
    #[error("{what} is not finite: {value}")]
    NonFinite {
        /// Which input (e.g. `joint theta1`, `head centre x`).
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A geometry or configuration parameter is invalid.
    #[error("{field} = {value}: {requirement}")]
    InvalidValue {
        /// The parameter's name (a config path such as `boom.head_radius_m` or a field name).
        field: String,
        /// The offending value, in the parameter's own unit.
        value: f64,
        /// What the value must satisfy (e.g. `must be > 0 m`).
        requirement: String,
    },
    /// A `[min, max]` parameter is invalid (unordered, non-finite or out of its domain).
    #[error("{field} = [{min}, {max}]: {requirement}")]
    InvalidRange {
        /// The parameter's name.
        field: String,
        /// The range's lower end, in the parameter's own unit.
        min: f64,
        /// The range's upper end, in the parameter's own unit.
        max: f64,
        /// What the range must satisfy.
        requirement: String,
    },
    /// The closed-form inverse kinematics cannot represent a head-centre position.
    #[error("head centre {point:?} m is unreachable: {reason}")]
    Unreachable {
        /// The requested head centre in the body frame (metres).
        point: [f64; 3],
        /// Why it is unreachable.
        reason: &'static str,
    },
    /// A joint value lies outside its limits (shrunk by the margin).
    #[error(
        "joint {joint} = {value} {unit} is {excess} {unit} outside its limits [{min}, {max}] {unit} (margin {margin} {unit})",
        unit = .joint.unit()
    )]
    JointOutOfLimits {
        /// Which joint.
        joint: Joint,
        /// The joint's value (rad or m).
        value: f64,
        /// The lower limit before the margin is applied (rad or m).
        min: f64,
        /// The upper limit before the margin is applied (rad or m).
        max: f64,
        /// The safety margin the limits were shrunk by on both sides (rad or m).
        margin: f64,
        /// How far beyond the shrunk limit the value is (rad or m, > 0).
        excess: f64,
    },
    /// A cylinder stroke lies outside its limits (shrunk by the margin).
    #[error(
        "{cylinder} cylinder stroke {stroke} m is {excess} m outside its limits [{min}, {max}] m (margin {margin} m)"
    )]
    StrokeOutOfLimits {
        /// Which cylinder.
        cylinder: CylinderId,
        /// The stroke Δl (metres).
        stroke: f64,
        /// The lower stroke limit before the margin is applied (metres).
        min: f64,
        /// The upper stroke limit before the margin is applied (metres).
        max: f64,
        /// The safety margin the limits were shrunk by on both sides (metres).
        margin: f64,
        /// How far beyond the shrunk limit the stroke is (metres, > 0).
        excess: f64,
    },
    /// No hinge angle gives this cylinder length.
    #[error("{cylinder} cylinder stroke {stroke} m is geometrically impossible: {reason}")]
    StrokeUnreachable {
        /// Which cylinder.
        cylinder: CylinderId,
        /// The stroke Δl (metres).
        stroke: f64,
        /// Why no angle gives it.
        reason: &'static str,
    },
    /// A joint angle would take a cylinder's hinge angle out of (0, π), where the
    /// stroke–angle relation stops being one-to-one.
    #[error(
        "{cylinder} cylinder cannot follow {joint} = {angle} rad: the valid range is ({min}, {max}) rad"
    )]
    AngleOutsideCylinderRange {
        /// Which cylinder.
        cylinder: CylinderId,
        /// Which joint drives it.
        joint: Joint,
        /// The requested joint angle (radians).
        angle: f64,
        /// The lower end of the open range of joint angles the cylinder can follow (radians).
        min: f64,
        /// The upper end of the open range of joint angles the cylinder can follow (radians).
        max: f64,
    },
    /// The two slewing cylinders' strokes imply different turntable angles.
    #[error(
        "slewing cylinder strokes disagree: left gives theta1 = {left} rad, right gives {right} rad (tolerance {tolerance} rad)"
    )]
    InconsistentSlewStrokes {
        /// θ1 implied by the left cylinder (radians).
        left: f64,
        /// θ1 implied by the right cylinder (radians).
        right: f64,
        /// The allowed difference (radians).
        tolerance: f64,
    },
    /// A joint limit cannot be reached by its cylinder(s).
    #[error("joint limit {joint} = {value} {unit} cannot be reached by the cylinders: {source}", unit = .joint.unit())]
    JointLimitNotReachable {
        /// Which joint.
        joint: Joint,
        /// The joint limit's value (rad or m).
        value: f64,
        /// Why the cylinders cannot reach it.
        source: Box<KinematicsError>,
    },
}

/// Returns `NonFinite` unless `value` is finite.
pub(crate) fn finite(what: &'static str, value: f64) -> Result<f64, KinematicsError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(KinematicsError::NonFinite { what, value })
    }
}

/// Returns `InvalidValue` unless `value` is finite and > 0.
pub(crate) fn positive(field: &str, value: f64, unit: &str) -> Result<f64, KinematicsError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(KinematicsError::InvalidValue {
            field: field.to_owned(),
            value,
            requirement: format!("must be finite and > 0 {unit}"),
        })
    }
}

/// Returns `InvalidValue` unless `value` is finite and >= 0.
pub(crate) fn non_negative(field: &str, value: f64, unit: &str) -> Result<f64, KinematicsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(KinematicsError::InvalidValue {
            field: field.to_owned(),
            value,
            requirement: format!("must be finite and >= 0 {unit}"),
        })
    }
}

/// Returns `InvalidValue` unless `value` is finite.
pub(crate) fn finite_param(field: &str, value: f64, unit: &str) -> Result<f64, KinematicsError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(KinematicsError::InvalidValue {
            field: field.to_owned(),
            value,
            requirement: format!("must be a finite number of {unit}"),
        })
    }
}

/// Returns `InvalidRange` unless both ends are finite and `min <= max`.
pub(crate) fn ordered(field: &str, (min, max): (f64, f64)) -> Result<(f64, f64), KinematicsError> {
    if !(min.is_finite() && max.is_finite()) {
        Err(KinematicsError::InvalidRange {
            field: field.to_owned(),
            min,
            max,
            requirement: "both ends must be finite".to_owned(),
        })
    } else if min > max {
        Err(KinematicsError::InvalidRange {
            field: field.to_owned(),
            min,
            max,
            requirement: "min must be <= max".to_owned(),
        })
    } else {
        Ok((min, max))
    }
}

/// Checks a safety margin: finite and >= 0.
pub(crate) fn margin(field: &str, value: f64, unit: &str) -> Result<f64, KinematicsError> {
    non_negative(field, value, unit)
}

/// True unless `x > 0` (NaN is not positive).
pub(crate) fn not_positive(x: f64) -> bool {
    x.is_nan() || x <= 0.0
}

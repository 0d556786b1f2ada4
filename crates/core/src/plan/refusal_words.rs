//! A kinematics error in the words an operator reads, for the plan's refusals and the
//! safety checks' findings alike.

use crate::kinematics::{Joint, KinematicsError};

/// A kinematics error in the words an operator reads: which joint or cylinder, by how
/// much, in degrees for angles.
pub(crate) fn describe_kinematics(e: &KinematicsError) -> String {
    match e {
        KinematicsError::JointOutOfLimits {
            joint,
            value,
            min,
            max,
            margin,
            ..
        } => {
            let (name, k, unit) = match joint {
                Joint::Theta1 => ("slewing angle theta1", 180.0 / std::f64::consts::PI, "°"),
                Joint::Theta2 => ("lifting angle theta2", 180.0 / std::f64::consts::PI, "°"),
                Joint::D => ("telescopic extension d", 1.0, " m"),
            };
            format!(
                "out of the {name} range: needs {:.3}{unit}, limits [{:.3}, {:.3}]{unit} with a margin of {:.3}{unit}",
                value * k,
                min * k,
                max * k,
                margin * k
            )
        }
        KinematicsError::StrokeOutOfLimits {
            cylinder,
            stroke,
            min,
            max,
            margin,
            ..
        } => format!(
            "out of the {cylinder} cylinder's stroke: needs {stroke:.4} m, limits [{min:.4}, {max:.4}] m with a margin of {margin:.4} m"
        ),
        KinematicsError::AngleOutsideCylinderRange { cylinder, .. } => {
            format!("out of the {cylinder} cylinder's working range: {e}")
        }
        other => other.to_string(),
    }
}

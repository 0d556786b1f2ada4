//! The simulator's error type.

use cutmap_core::CoreError;

/// What is wrong with a simulation parameter. Every variant names the field at fault in
/// the configuration's own words (e.g. `scanner.alpha_step_deg`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A numeric field is out of its allowed range or not finite.
    #[error("{field} = {value}: {expected}")]
    InvalidValue {
        /// Dotted field name, e.g. `as_built.humps[2].height_m`.
        field: String,
        /// The value found.
        value: f64,
        /// What was expected, with units.
        expected: String,
    },
    /// A stepper angle is not a whole number of the platform's minimum step (0.02°).
    #[error("{field} = {value_deg}°: must be a positive whole multiple of the stepper's minimum step of {min_step_deg}°")]
    NotAStepMultiple {
        /// Field at fault, e.g. `scanner.beta_step_deg`.
        field: String,
        /// The angle found, degrees.
        value_deg: f64,
        /// The minimum step, degrees.
        min_step_deg: f64,
    },
    /// The working face may only move forward (cutting only removes rock).
    #[error("{field} = {requested_m} m: the face is at {current_m} m and cannot move back")]
    FaceBackwards {
        /// Field at fault.
        field: String,
        /// Face chainage now, m.
        current_m: f64,
        /// Face chainage asked for, m.
        requested_m: f64,
    },
    /// The scanner sits inside the machine body or inside rock.
    #[error("{field}: {message}")]
    Placement {
        /// Field at fault, e.g. `machine.mount`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The design could not be built.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// Result with [`SimError`].
pub type Result<T, E = SimError> = std::result::Result<T, E>;

/// Checks `value` is finite and within `[lo, hi]`.
pub(crate) fn within(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(SimError::InvalidValue {
            field: field.to_string(),
            value,
            expected: format!("must be between {lo} and {hi} {unit}"),
        })
    }
}

/// Checks `value` is finite and in `(0, hi]`.
pub(crate) fn positive(field: &str, value: f64, hi: f64, unit: &str) -> Result<f64> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(value)
    } else {
        Err(SimError::InvalidValue {
            field: field.to_string(),
            value,
            expected: format!("must be > 0 and <= {hi} {unit}"),
        })
    }
}

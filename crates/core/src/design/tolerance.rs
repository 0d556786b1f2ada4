//! The allowed cutting error (SPEC §3): how far the cut surface may lie beyond the
//! outline (over-excavation band, `+t_pos`) or inside it (under-excavation band, `−t_neg`),
//! with separate values for the floor.

use super::outline::Surface;
use crate::error::{CoreError, Result};

/// Tolerance bands, metres, all ≥ 0.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Tolerance {
    /// Allowed positive cutting error beyond the outline (walls and roof), m.
    pub over_m: f64,
    /// Allowed negative cutting error inside the outline (walls and roof), m.
    pub under_m: f64,
    /// Allowed positive cutting error beyond the floor, m.
    pub floor_over_m: f64,
    /// Allowed negative cutting error above the floor, m.
    pub floor_under_m: f64,
}

impl Default for Tolerance {
    /// The usual ±10 cm everywhere.
    fn default() -> Self {
        Tolerance {
            over_m: 0.10,
            under_m: 0.10,
            floor_over_m: 0.10,
            floor_under_m: 0.10,
        }
    }
}

/// The two band limits that apply at one place of the outline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// t_pos, m.
    pub over_m: f64,
    /// t_neg, m.
    pub under_m: f64,
}

impl Tolerance {
    /// The band on the given surface.
    pub fn band(&self, surface: Surface) -> Band {
        match surface {
            Surface::Floor => Band {
                over_m: self.floor_over_m,
                under_m: self.floor_under_m,
            },
            _ => Band {
                over_m: self.over_m,
                under_m: self.under_m,
            },
        }
    }

    /// Checks every band is finite, ≥ 0, and smaller than `limit_m` (the section's
    /// inscribed radius: a band as large as the section makes the map meaningless).
    pub fn validate(&self, field: &str, limit_m: f64) -> Result<()> {
        for (name, v) in [
            ("over_m", self.over_m),
            ("under_m", self.under_m),
            ("floor_over_m", self.floor_over_m),
            ("floor_under_m", self.floor_under_m),
        ] {
            if !(v.is_finite() && v >= 0.0 && v < limit_m) {
                return Err(CoreError::InvalidValue {
                    field: format!("{field}.{name}"),
                    value: v,
                    expected: format!(
                        "must be >= 0 m and smaller than the section's inscribed radius ({limit_m:.3} m)"
                    ),
                });
            }
        }
        Ok(())
    }
}

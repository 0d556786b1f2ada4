//! The designed roadway (SPEC §3): alignment, cross-section, tolerances.

mod alignment;
mod outline;
mod section;
mod tolerance;

pub use alignment::{
    fresnel, off_chord, profile_height_at, Alignment, ElementSpec, PlanElement, Pvi, Station,
    StationEquation, Stationing, VerticalCurve, PROFILE_SHORT_M,
};
pub use outline::{Deviation, Outline, Piece, SectionXy, Surface};
pub use section::{place_profile, Section, Shape};
pub use tolerance::{Band, Tolerance};

use crate::error::Result;
use crate::frames::{Point, Roadway};

/// A complete roadway design: where it runs, its cross-section, and the allowed error.
#[derive(Clone, Debug)]
pub struct Design {
    /// The centreline from the opening point.
    pub alignment: Alignment,
    /// The cross-section, constant along the roadway.
    pub section: Section,
    /// The tolerance bands.
    pub tolerance: Tolerance,
}

impl Design {
    /// Builds a design, checking the tolerances against the section's size.
    pub fn new(alignment: Alignment, section: Section, tolerance: Tolerance) -> Result<Design> {
        tolerance.validate("tolerance", inscribed_radius(section.outline()))?;
        Ok(Design {
            alignment,
            section,
            tolerance,
        })
    }

    /// The station of a roadway point and its signed deviation from the design outline.
    pub fn deviation(&self, p: Point<Roadway>) -> (Station, Deviation) {
        let st = self.alignment.locate(p);
        (st, self.section.outline().deviation([st.y, st.z]))
    }
}

/// Largest inscribed radius of an outline (the deepest interior point's |δ|), m, sampled
/// on a 2 cm grid — enough to bound a tolerance.
pub fn inscribed_radius(outline: &Outline) -> f64 {
    let b = outline.bbox();
    let step = ((b[2] - b[0]).max(b[3] - b[1]) / 200.0).max(0.02);
    let mut best: f64 = 0.0;
    let mut y = b[0];
    while y <= b[2] {
        let mut z = b[1];
        while z <= b[3] {
            best = best.max(-outline.deviation([y, z]).delta);
            z += step;
        }
        y += step;
    }
    best
}

//! Shared test helpers.
#![allow(dead_code)]

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_sim::{AsBuilt, AsBuiltSpec};

/// A straight 30 m design with the given section.
pub fn design(shape: Shape) -> Design {
    Design::new(
        Alignment::straight(30.0).unwrap(),
        Section::new("section", shape).unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

/// The paper rig's 4.2 m × 3.2 m rectangle.
pub fn rectangle() -> Design {
    design(Shape::Rectangle {
        width: 4.2,
        height: 3.2,
    })
}

/// A perfect roadway of `design` from 0 to the face at `face` (field to 16 m).
pub fn perfect(design: Design, face: f64) -> AsBuilt {
    AsBuilt::new(design, &AsBuiltSpec::perfect(0.0, face, 16.0)).unwrap()
}

/// Unit vector.
pub fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

//! A section shape as the fit sees it: its kind and its dimensions as one vector, in the
//! order and under the names of the design file's `[section]` keys.

use crate::design::{Section, Shape};

use super::FitError;

/// The standard shapes a fit can size (a custom outline has no dimensions to fit).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// `width_m`, `height_m`.
    Rectangle,
    /// `bottom_width_m`, `top_width_m`, `height_m`.
    Trapezoid,
    /// `width_m`, `wall_height_m`.
    SemicircularArch,
    /// `width_m`, `wall_height_m`, `rise_m`.
    SegmentalArch,
    /// `width_m`, `wall_height_m`, `rise_m`, `shoulder_radius_m`.
    ThreeCentredArch,
    /// `diameter_m`.
    Circle,
}

impl ShapeKind {
    /// The design file's name of the shape.
    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Rectangle => "rectangle",
            ShapeKind::Trapezoid => "trapezoid",
            ShapeKind::SemicircularArch => "semicircular_arch",
            ShapeKind::SegmentalArch => "segmental_arch",
            ShapeKind::ThreeCentredArch => "three_centred_arch",
            ShapeKind::Circle => "circle",
        }
    }

    /// The design file's keys of the dimensions, in vector order.
    pub fn keys(self) -> &'static [&'static str] {
        match self {
            ShapeKind::Rectangle => &["width_m", "height_m"],
            ShapeKind::Trapezoid => &["bottom_width_m", "top_width_m", "height_m"],
            ShapeKind::SemicircularArch => &["width_m", "wall_height_m"],
            ShapeKind::SegmentalArch => &["width_m", "wall_height_m", "rise_m"],
            ShapeKind::ThreeCentredArch => {
                &["width_m", "wall_height_m", "rise_m", "shoulder_radius_m"]
            }
            ShapeKind::Circle => &["diameter_m"],
        }
    }

    /// The shape of these dimensions.
    pub fn shape(self, d: &[f64]) -> Result<Shape, FitError> {
        let n = self.keys().len();
        if d.len() != n {
            return Err(FitError::Shape(format!(
                "{} needs {n} dimensions, got {}",
                self.name(),
                d.len()
            )));
        }
        Ok(match self {
            ShapeKind::Rectangle => Shape::Rectangle {
                width: d[0],
                height: d[1],
            },
            ShapeKind::Trapezoid => Shape::Trapezoid {
                bottom_width: d[0],
                top_width: d[1],
                height: d[2],
            },
            ShapeKind::SemicircularArch => Shape::SemicircularArch {
                width: d[0],
                wall_height: d[1],
            },
            ShapeKind::SegmentalArch => Shape::SegmentalArch {
                width: d[0],
                wall_height: d[1],
                rise: d[2],
            },
            ShapeKind::ThreeCentredArch => Shape::ThreeCentredArch {
                width: d[0],
                wall_height: d[1],
                rise: d[2],
                shoulder_radius: d[3],
            },
            ShapeKind::Circle => Shape::Circle { diameter: d[0] },
        })
    }

    /// The section of these dimensions.
    pub fn section(self, d: &[f64]) -> Result<Section, FitError> {
        Section::new("section", self.shape(d)?).map_err(|e| FitError::Shape(e.to_string()))
    }

    /// First dimensions from a corridor's wall-to-wall width and floor-to-top height.
    pub fn guess(self, width: f64, height: f64) -> Vec<f64> {
        match self {
            ShapeKind::Rectangle => vec![width, height],
            ShapeKind::Trapezoid => vec![width, width, height],
            ShapeKind::SemicircularArch => vec![width, (height - width / 2.0).max(0.2 * height)],
            ShapeKind::SegmentalArch => {
                let rise = (0.25 * width).min(0.4 * height);
                vec![width, height - rise, rise]
            }
            ShapeKind::ThreeCentredArch => {
                // The shoulder arcs' radius must stay below the rise.
                let rise = (0.3 * width).min(0.4 * height);
                vec![width, height - rise, rise, 0.5 * rise]
            }
            ShapeKind::Circle => vec![0.5 * (width + height)],
        }
    }
}

impl std::str::FromStr for ShapeKind {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<ShapeKind, String> {
        for k in [
            ShapeKind::Rectangle,
            ShapeKind::Trapezoid,
            ShapeKind::SemicircularArch,
            ShapeKind::SegmentalArch,
            ShapeKind::ThreeCentredArch,
            ShapeKind::Circle,
        ] {
            if k.name() == s {
                return Ok(k);
            }
        }
        Err(format!(
            "unknown shape {s:?}: expected rectangle, trapezoid, semicircular_arch, segmental_arch, three_centred_arch or circle"
        ))
    }
}

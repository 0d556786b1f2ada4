//! Standard roadway cross-sections (SPEC §3), each built as an [`Outline`] with the floor
//! at z = 0 and the centreline at y = 0.
//!
//! Every outline starts at the floor centre (0, 0) and runs counter-clockwise in (y, z):
//! left half of the floor, left wall, roof, right wall, right half of the floor. So the
//! outline length coordinate `u` is 0 at the floor centre.

use std::f64::consts::{FRAC_PI_2, PI};

use super::outline::{Outline, Piece, SectionXy};
use crate::error::{positive, CoreError, Result};

/// The designed shape of the cross-section, with its dimensions in metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum Shape {
    /// Rectangle: width B, height H.
    Rectangle {
        /// Width B, m.
        width: f64,
        /// Height H, m.
        height: f64,
    },
    /// Symmetric trapezoid: floor width, roof width, height.
    Trapezoid {
        /// Floor width, m.
        bottom_width: f64,
        /// Roof width, m.
        top_width: f64,
        /// Height, m.
        height: f64,
    },
    /// Vertical walls of `wall_height` and a half-circle roof of radius width / 2.
    SemicircularArch {
        /// Width, m.
        width: f64,
        /// Wall height, m.
        wall_height: f64,
    },
    /// Vertical walls and a roof that is one circular arc of the given rise (< width/2).
    SegmentalArch {
        /// Width, m.
        width: f64,
        /// Wall height, m.
        wall_height: f64,
        /// Rise of the arch above the wall tops, m.
        rise: f64,
    },
    /// Vertical walls and a roof of three arcs: two shoulder arcs of `shoulder_radius`
    /// tangent to the walls, and a crown arc tangent to both.
    ThreeCentredArch {
        /// Width, m.
        width: f64,
        /// Wall height, m.
        wall_height: f64,
        /// Rise of the arch above the wall tops, m.
        rise: f64,
        /// Radius of the two shoulder arcs, m.
        shoulder_radius: f64,
    },
    /// A circle of the given diameter whose lowest point is at z = 0.
    Circle {
        /// Diameter, m.
        diameter: f64,
    },
    /// A custom outline (from a file or a vertex list).
    Custom {
        /// Where it came from, for reports.
        source: String,
    },
}

/// A cross-section: its shape and the outline built from it.
#[derive(Clone, Debug)]
pub struct Section {
    shape: Shape,
    outline: Outline,
}

impl Section {
    /// The shape and dimensions.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }
    /// The design outline.
    pub fn outline(&self) -> &Outline {
        &self.outline
    }

    /// Builds a section from its shape. `field` prefixes error field names (e.g.
    /// `section`). Use [`Section::custom`] for custom outlines.
    pub fn new(field: &str, shape: Shape) -> Result<Section> {
        let f = |name: &str| format!("{field}.{name}");
        let pieces = match shape {
            Shape::Rectangle { width, height } => {
                let w = positive(&f("width_m"), width, "m")? / 2.0;
                let h = positive(&f("height_m"), height, "m")?;
                polygon(&[[0.0, 0.0], [w, 0.0], [w, h], [-w, h], [-w, 0.0]])
            }
            Shape::Trapezoid {
                bottom_width,
                top_width,
                height,
            } => {
                let b = positive(&f("bottom_width_m"), bottom_width, "m")? / 2.0;
                let t = positive(&f("top_width_m"), top_width, "m")? / 2.0;
                let h = positive(&f("height_m"), height, "m")?;
                polygon(&[[0.0, 0.0], [b, 0.0], [t, h], [-t, h], [-b, 0.0]])
            }
            Shape::SemicircularArch { width, wall_height } => {
                let w = positive(&f("width_m"), width, "m")? / 2.0;
                let hw = non_negative(&f("wall_height_m"), wall_height)?;
                arched(w, hw, &[arc([0.0, hw], w, 0.0, PI)])
            }
            Shape::SegmentalArch {
                width,
                wall_height,
                rise,
            } => {
                let w = positive(&f("width_m"), width, "m")? / 2.0;
                let hw = non_negative(&f("wall_height_m"), wall_height)?;
                let rise = positive(&f("rise_m"), rise, "m")?;
                if rise >= w {
                    return Err(CoreError::InvalidValue {
                        field: f("rise_m"),
                        value: rise,
                        expected: format!(
                            "must be < width / 2 = {w} m (a rise of width / 2 is a semicircular arch)"
                        ),
                    });
                }
                let r = (w * w + rise * rise) / (2.0 * rise);
                let cz = hw + rise - r;
                let a0 = (hw - cz).atan2(w);
                arched(w, hw, &[arc([0.0, cz], r, a0, PI - 2.0 * a0)])
            }
            Shape::ThreeCentredArch {
                width,
                wall_height,
                rise,
                shoulder_radius,
            } => {
                let w = positive(&f("width_m"), width, "m")? / 2.0;
                let hw = non_negative(&f("wall_height_m"), wall_height)?;
                let rise = positive(&f("rise_m"), rise, "m")?;
                let r = positive(&f("shoulder_radius_m"), shoulder_radius, "m")?;
                if rise >= w {
                    return Err(CoreError::InvalidValue {
                        field: f("rise_m"),
                        value: rise,
                        expected: format!("must be < width / 2 = {w} m"),
                    });
                }
                if r >= rise {
                    return Err(CoreError::InvalidValue {
                        field: f("shoulder_radius_m"),
                        value: r,
                        expected: format!("must be < rise = {rise} m"),
                    });
                }
                // Crown radius from tangency: |c_side − c_crown| = R − r.
                let big = ((w - r).powi(2) + rise * rise - r * r) / (2.0 * (rise - r));
                let cz = hw + rise - big;
                let t = (hw - cz).atan2(w - r);
                arched(
                    w,
                    hw,
                    &[
                        arc([w - r, hw], r, 0.0, t),
                        arc([0.0, cz], big, t, PI - 2.0 * t),
                        arc([-(w - r), hw], r, PI - t, t),
                    ],
                )
            }
            Shape::Circle { diameter } => {
                let r = positive(&f("diameter_m"), diameter, "m")? / 2.0;
                let c = [0.0, r];
                (0..4)
                    .map(|k| arc(c, r, -FRAC_PI_2 + k as f64 * FRAC_PI_2, FRAC_PI_2))
                    .collect()
            }
            Shape::Custom { .. } => {
                return Err(CoreError::InvalidValue {
                    field: f("shape"),
                    value: f64::NAN,
                    expected: "a custom outline is built with Section::custom".into(),
                })
            }
        };
        let outline = Outline::new(field, pieces)?;
        Ok(Section { shape, outline })
    }

    /// A custom section from an outline already placed in the section plane (floor at
    /// z = 0, centreline at y = 0).
    pub fn custom(source: impl Into<String>, outline: Outline) -> Section {
        Section {
            shape: Shape::Custom {
                source: source.into(),
            },
            outline,
        }
    }

    /// Width at its widest, m.
    pub fn width(&self) -> f64 {
        let b = self.outline.bbox();
        b[2] - b[0] - 2e-3
    }
    /// Height at its highest, m.
    pub fn height(&self) -> f64 {
        let b = self.outline.bbox();
        b[3] - b[1] - 2e-3
    }
}

fn non_negative(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(CoreError::InvalidValue {
            field: field.into(),
            value: v,
            expected: "must be a finite number >= 0 m".into(),
        })
    }
}

fn arc(centre: SectionXy, radius: f64, start: f64, sweep: f64) -> Piece {
    Piece::Arc {
        centre,
        radius,
        start,
        sweep,
    }
}

fn polygon(v: &[SectionXy]) -> Vec<Piece> {
    (0..v.len())
        .map(|i| Piece::Line {
            a: v[i],
            b: v[(i + 1) % v.len()],
        })
        .collect()
}

/// Floor, left wall, the roof arcs (which run from (w, hw) to (−w, hw)), right wall, floor.
fn arched(w: f64, hw: f64, roof: &[Piece]) -> Vec<Piece> {
    let mut p = vec![
        Piece::Line {
            a: [0.0, 0.0],
            b: [w, 0.0],
        },
        Piece::Line {
            a: [w, 0.0],
            b: [w, hw],
        },
    ];
    // The roof's own end points are computed with trigonometry; snap the walls to them.
    p.extend_from_slice(roof);
    let last = roof.last().map(|r| r.end()).unwrap_or([-w, hw]);
    p.push(Piece::Line {
        a: last,
        b: [-w, 0.0],
    });
    p.push(Piece::Line {
        a: [-w, 0.0],
        b: [0.0, 0.0],
    });
    if let Some(first) = roof.first() {
        p[1] = Piece::Line {
            a: [w, 0.0],
            b: first.start(),
        };
    }
    p
}

/// Puts digitised profile points into the section frame: sorts them by angle about their
/// centroid (for points digitised column by column, as the Maoliling drawing was), centres
/// them on y = 0 and sets the lowest at z = 0. Returns the points and the shift applied.
pub fn place_profile(points: &[SectionXy], sort_by_angle: bool) -> (Vec<SectionXy>, SectionXy) {
    let mut pts: Vec<SectionXy> = points.to_vec();
    if pts.is_empty() {
        return (pts, [0.0, 0.0]);
    }
    let (mut ymin, mut ymax, mut zmin) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
    for p in &pts {
        ymin = ymin.min(p[0]);
        ymax = ymax.max(p[0]);
        zmin = zmin.min(p[1]);
    }
    let shift = [-(ymin + ymax) / 2.0, -zmin];
    for p in &mut pts {
        p[0] += shift[0];
        p[1] += shift[1];
    }
    if sort_by_angle {
        let n = pts.len() as f64;
        let c = pts
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
        // Start at the floor (angle −90°) and go counter-clockwise.
        let key =
            |p: &SectionXy| ((p[1] - c[1]).atan2(p[0] - c[0]) + FRAC_PI_2).rem_euclid(2.0 * PI);
        pts.sort_by(|a, b| key(a).total_cmp(&key(b)));
    }
    (pts, shift)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn sec(shape: Shape) -> Section {
        Section::new("section", shape).unwrap()
    }

    #[test]
    fn rectangle_by_hand() {
        let s = sec(Shape::Rectangle {
            width: 5.0,
            height: 3.5,
        });
        let o = s.outline();
        assert_relative_eq!(o.area(), 17.5, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([0.0, 1.0]).delta, -1.0, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([2.6, 1.0]).delta, 0.1, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([-2.3, 3.4]).delta, -0.1, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([0.0, 0.0]).u, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn trapezoid_by_hand() {
        let s = sec(Shape::Trapezoid {
            bottom_width: 4.0,
            top_width: 2.0,
            height: 2.0,
        });
        assert_relative_eq!(s.outline().area(), 6.0, epsilon = 1e-12);
        // Left wall from (2,0) to (1,2): normal (2,1)/√5; point (2,1) lies 0.5·(2·2+1−4)/√5 …
        // distance of (2,1) to the line 2y + z = 4 is (4 + 1 − 4)/√5.
        assert_relative_eq!(
            s.outline().deviation([2.0, 1.0]).delta,
            1.0 / 5f64.sqrt(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn semicircular_arch_by_hand() {
        let s = sec(Shape::SemicircularArch {
            width: 5.0,
            wall_height: 3.0,
        });
        let o = s.outline();
        assert_relative_eq!(o.area(), 15.0 + PI * 6.25 / 2.0, epsilon = 1e-9);
        assert_relative_eq!(o.deviation([0.0, 5.6]).delta, 0.1, epsilon = 1e-12);
        let p = [2.0 * 0.6f64.cos(), 3.0 + 2.0 * 0.6f64.sin()];
        assert_relative_eq!(o.deviation(p).delta, -0.5, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([-2.45, 1.0]).delta, -0.05, epsilon = 1e-12);
    }

    #[test]
    fn segmental_arch_by_hand() {
        // Width 4, rise 1: R = (4 + 1) / 2 = 2.5, centre 1.5 below the wall tops.
        let s = sec(Shape::SegmentalArch {
            width: 4.0,
            wall_height: 2.0,
            rise: 1.0,
        });
        let o = s.outline();
        assert_relative_eq!(o.deviation([0.0, 3.2]).delta, 0.2, epsilon = 1e-12);
        let half = (2.0f64 / 2.5).asin();
        let seg = 2.5f64 * 2.5 * (2.0 * half - (2.0 * half).sin()) / 2.0;
        assert_relative_eq!(o.area(), 8.0 + seg, epsilon = 1e-9);
    }

    #[test]
    fn three_centred_arch_is_tangent_and_exact() {
        let s = sec(Shape::ThreeCentredArch {
            width: 5.0,
            wall_height: 2.5,
            rise: 1.6,
            shoulder_radius: 0.9,
        });
        let o = s.outline();
        assert_relative_eq!(o.deviation([0.0, 4.1]).delta, 0.0, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([0.0, 4.3]).delta, 0.2, epsilon = 1e-12);
        // Normals are continuous along the arch (tangent arcs).
        for w in o.pieces().windows(2) {
            let a = w[0].normal_at(w[0].length());
            let b = w[1].normal_at(0.0);
            if let (Piece::Arc { .. }, Piece::Arc { .. }) = (w[0], w[1]) {
                assert_relative_eq!(a[0], b[0], epsilon = 1e-9);
                assert_relative_eq!(a[1], b[1], epsilon = 1e-9);
            }
        }
        // Shoulder: a point 0.3 inside along the shoulder arc's radius at 20°.
        let c = [2.5 - 0.9, 2.5];
        let a = 0.35f64;
        let p = [c[0] + 0.6 * a.cos(), c[1] + 0.6 * a.sin()];
        assert_relative_eq!(o.deviation(p).delta, -0.3, epsilon = 1e-12);
    }

    #[test]
    fn circle_by_hand() {
        let s = sec(Shape::Circle { diameter: 4.0 });
        let o = s.outline();
        assert_relative_eq!(o.area(), 4.0 * PI, epsilon = 1e-9);
        assert_relative_eq!(o.deviation([0.0, 2.0]).delta, -2.0, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([3.0, 2.0]).delta, 1.0, epsilon = 1e-12);
        assert_relative_eq!(o.deviation([0.0, -0.1]).delta, 0.1, epsilon = 1e-12);
    }

    #[test]
    fn bad_dimensions_name_the_field() {
        let e = Section::new(
            "section",
            Shape::Rectangle {
                width: -5.0,
                height: 3.0,
            },
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("section.width_m = -5"), "{e}");
        let e = Section::new(
            "section",
            Shape::SegmentalArch {
                width: 4.0,
                wall_height: 2.0,
                rise: 2.5,
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("rise_m"), "{e}");
    }
}

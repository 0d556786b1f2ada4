//! The designed alignment (SPEC §3): the floor centreline from the opening point, made of
//! straight runs and circular horizontal curves, each with a constant gradient.
//!
//! Chainage `s` is the 3D length along the centreline from the opening point. The section
//! frame at `s` has X along the centreline tangent, Y horizontal to the left, Z = X × Y
//! (up, perpendicular to the floor). A roadway point maps to `(s, y, z)` by projecting it
//! onto the centreline perpendicular to the tangent; the inverse places it back.

mod centreline;
pub use centreline::off_chord;
mod clearance;
mod geometry;
mod profile;
mod spiral;
mod station_index;

use crate::error::{positive, within, CoreError, Result};
use crate::frames::{Point, Roadway};
use geometry::{Horizontal, Piece};
pub use geometry::{PlanElement, StationEquation, Stationing};
pub use profile::{profile_height_at, Pvi, VerticalCurve, PROFILE_SHORT_M};
pub use spiral::fresnel;
use station_index::StationIndex;

/// One element of the alignment as designed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ElementSpec {
    /// Length along the centreline, m.
    pub length_m: f64,
    /// Horizontal curve radius, m; `None` for a straight. Positive turns left.
    pub radius_m: Option<f64>,
    /// Gradient angle, rad, positive rising.
    pub gradient: f64,
    /// Expected azimuth at the start (rad, from the roadway X axis, positive left); if
    /// given it must continue the running tangent.
    pub azimuth: Option<f64>,
}

/// A station: a place given by chainage and position in the section plane there.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Station {
    /// Chainage along the centreline from the opening point, m.
    pub chainage: f64,
    /// Offset to the left of the centreline in the section plane, m.
    pub y: f64,
    /// Height above the floor centreline in the section plane, m.
    pub z: f64,
}

#[derive(Clone, Copy, Debug)]
struct Element {
    s0: f64,
    length: f64,
    /// Signed curvature 1/R (0 for a straight), 1/m.
    kappa: f64,
    grade_sin: f64,
    grade_cos: f64,
    start: [f64; 3],
    azimuth0: f64,
    /// A piece of a geometric alignment (clothoids, vertical curves): then its own
    /// geometry holds and `kappa`, `grade_*`, `start`, `azimuth0` only describe its start.
    piece: Option<Piece>,
}

impl Element {
    /// Local chainage `t` (m from element start) → (centre, tangent, left, up).
    fn frame(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 3], [f64; 3]) {
        if let Some(p) = &self.piece {
            return p.frame(t);
        }
        let h = t * self.grade_cos; // horizontal distance
        let (psi, x, y) = if self.kappa == 0.0 {
            let (s, c) = self.azimuth0.sin_cos();
            (self.azimuth0, self.start[0] + h * c, self.start[1] + h * s)
        } else {
            let r = 1.0 / self.kappa;
            let psi = self.azimuth0 + self.kappa * h;
            let (s0, c0) = self.azimuth0.sin_cos();
            let (s1, c1) = psi.sin_cos();
            (
                psi,
                self.start[0] + r * (s1 - s0),
                self.start[1] - r * (c1 - c0),
            )
        };
        let z = self.start[2] + t * self.grade_sin;
        let (sp, cp) = psi.sin_cos();
        let (sg, cg) = (self.grade_sin, self.grade_cos);
        (
            [x, y, z],
            [cg * cp, cg * sp, sg],
            [-sp, cp, 0.0],
            [-sg * cp, -sg * sp, cg],
        )
    }

    /// Local chainage of the section plane through `p` (may fall outside `[0, length]`).
    fn project(&self, p: [f64; 3]) -> f64 {
        if let Some(piece) = &self.piece {
            return piece.project(p, self.length);
        }
        if self.kappa == 0.0 {
            let (_, t, _, _) = self.frame(0.0);
            return (0..3).map(|i| (p[i] - self.start[i]) * t[i]).sum();
        }
        // Start from the plan angle of p about the curve centre, then Newton on
        // f(t) = (p − c(t))·T(t), f' = −1 + κ·cos²g·y (y: offset at t).
        let r = 1.0 / self.kappa;
        let (s0, c0) = self.azimuth0.sin_cos();
        let centre = [self.start[0] - r * s0, self.start[1] + r * c0];
        let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
        let psi = if r > 0.0 {
            dx.atan2(-dy)
        } else {
            (-dx).atan2(dy)
        };
        let mid = self.azimuth0 + self.kappa * self.length * self.grade_cos / 2.0;
        let dpsi = wrap_pi(psi - mid) + (mid - self.azimuth0);
        let mut t = dpsi / (self.kappa * self.grade_cos);
        for _ in 0..30 {
            let (c, tan, left, _) = self.frame(t);
            let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
            let f: f64 = (0..3).map(|i| d[i] * tan[i]).sum();
            let y: f64 = (0..3).map(|i| d[i] * left[i]).sum();
            let fp = -1.0 + self.kappa * self.grade_cos * self.grade_cos * y;
            if fp.abs() < 1e-12 {
                break;
            }
            let step = f / fp;
            t -= step;
            if step.abs() < 1e-13 * (1.0 + t.abs()) {
                break;
            }
        }
        t
    }

    /// Plan heading change from the start to local chainage `t`, rad.
    fn turn(&self, t: f64) -> f64 {
        match &self.piece {
            Some(p) => p.turn(t),
            None => self.kappa * self.grade_cos * t,
        }
    }
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The designed alignment: elements laid end to end from the opening point (the roadway
/// frame's origin, heading along its X axis), tangent-continuous in plan.
#[derive(Clone, Debug)]
pub struct Alignment {
    elements: Vec<Element>,
    specs: Vec<ElementSpec>,
    length: f64,
    /// Centreline point at each joint: `joints[j]` starts element `j`, the last ends the
    /// alignment (as [`Alignment::frame_at`] gives them).
    joints: Vec<[f64; 3]>,
    index: StationIndex,
    /// The horizontal distance and stationing of a geometric alignment; `None` for one of
    /// TOML elements (chainage is then the station).
    horizontal: Option<Horizontal>,
}

/// Most a curve element may turn, rad: the station search addresses a curve's plan angle
/// within half a turn either side of its middle, so one full turn at most.
const MAX_TURN: f64 = std::f64::consts::TAU;

/// Points farther than this from the opening point (m) are no roadway points: only the
/// end elements are tried for them, so a hostile coordinate cannot make the search visit
/// every element.
const FAR_M: f64 = 1e12;

impl Alignment {
    /// A single straight along the roadway X axis, level.
    pub fn straight(length_m: f64) -> Result<Alignment> {
        Alignment::new(
            "alignment",
            &[ElementSpec {
                length_m,
                radius_m: None,
                gradient: 0.0,
                azimuth: None,
            }],
        )
    }

    /// Lays out the elements. `field` prefixes error field names (e.g. `alignment`).
    pub fn new(field: &str, specs: &[ElementSpec]) -> Result<Alignment> {
        if specs.is_empty() {
            return Err(CoreError::Alignment {
                field: field.into(),
                message: "needs at least one element".into(),
            });
        }
        let mut elements = Vec::with_capacity(specs.len());
        let mut start = [0.0; 3];
        let mut azimuth = 0.0;
        let mut s0 = 0.0;
        for (i, spec) in specs.iter().enumerate() {
            let f = |n: &str| format!("{field}[{i}].{n}");
            let length = positive(&f("length_m"), spec.length_m, "m")?;
            within(&f("length_m"), length, 0.0, 1.0e5, "m")?;
            let gradient = within(&f("gradient_deg"), spec.gradient, -0.61, 0.61, "rad (±35°)")?;
            let kappa = match spec.radius_m {
                None => 0.0,
                Some(r) => {
                    if !(r.is_finite() && r.abs() >= 5.0) {
                        return Err(CoreError::InvalidValue {
                            field: f("radius_m"),
                            value: r,
                            expected: "must be a finite radius of at least 5 m (positive left, negative right)".into(),
                        });
                    }
                    1.0 / r
                }
            };
            if let Some(a) = spec.azimuth {
                if !a.is_finite() || wrap_pi(a - azimuth).abs() > 1e-6 {
                    return Err(CoreError::Alignment {
                        field: f("azimuth_deg"),
                        message: format!(
                            "{:.6}° does not continue the tangent ({:.6}°): join directions with a curve",
                            a.to_degrees(),
                            azimuth.to_degrees()
                        ),
                    });
                }
            }
            let e = Element {
                s0,
                length,
                kappa,
                grade_sin: gradient.sin(),
                grade_cos: gradient.cos(),
                start,
                azimuth0: azimuth,
                piece: None,
            };
            let (end, tan, _, _) = e.frame(length);
            start = end;
            azimuth = tan[1].atan2(tan[0]);
            s0 += length;
            elements.push(e);
        }
        // Checked after every element's own fields, so that a file refused before for a
        // field still gets that message first.
        for (i, e) in elements.iter().enumerate() {
            let turn = (e.kappa * e.grade_cos * e.length).abs();
            if turn > MAX_TURN * (1.0 + 1e-12) {
                return Err(CoreError::Alignment {
                    field: format!("{field}[{i}].length_m"),
                    message: format!(
                        "the curve turns {:.1}° ({} m on a {} m radius): a curve element may turn at most 360°",
                        turn.to_degrees(),
                        e.length,
                        (1.0 / e.kappa).abs()
                    ),
                });
            }
        }
        Ok(Alignment::assemble(elements, specs.to_vec(), None))
    }

    /// The alignment of laid-out elements: joints and the station index.
    fn assemble(
        elements: Vec<Element>,
        specs: Vec<ElementSpec>,
        horizontal: Option<Horizontal>,
    ) -> Alignment {
        let length = elements.last().map_or(0.0, |e| e.s0 + e.length);
        let mut a = Alignment {
            elements,
            specs,
            length,
            joints: Vec::new(),
            index: StationIndex::default(),
            horizontal,
        };
        let mut chainages: Vec<f64> = a.elements.iter().map(|e| e.s0).collect();
        chainages.push(a.length);
        a.joints = chainages.iter().map(|&s| a.frame_at(s).0).collect();
        a.index = StationIndex::build(&a.elements, &a.joints);
        a
    }

    /// Chainage of joint `j` (start of element `j`, or the end of the alignment).
    fn joint_chainage(&self, j: usize) -> f64 {
        self.elements.get(j).map_or(self.length, |e| e.s0)
    }

    /// Total design length, m.
    pub fn length(&self) -> f64 {
        self.length
    }
    /// The elements as specified in a TOML design; empty for a geometric alignment
    /// ([`Alignment::from_geometry`]), whose pieces are not straights or arcs of one
    /// gradient.
    pub fn specs(&self) -> &[ElementSpec] {
        &self.specs
    }

    fn element_at(&self, s: f64) -> &Element {
        let i = self
            .elements
            .partition_point(|e| e.s0 <= s)
            .saturating_sub(1);
        &self.elements[i]
    }

    /// The section frame at chainage `s`: (centreline point, tangent X, left Y, up Z), in
    /// the roadway frame. Beyond either end the end element is extended along its tangent.
    pub fn frame_at(&self, s: f64) -> ([f64; 3], [f64; 3], [f64; 3], [f64; 3]) {
        let e = self.element_at(s);
        let t = s - e.s0;
        if t > e.length {
            let (c, x, y, z) = e.frame(e.length);
            let d = t - e.length;
            return ([c[0] + d * x[0], c[1] + d * x[1], c[2] + d * x[2]], x, y, z);
        }
        if t < 0.0 {
            let (c, x, y, z) = e.frame(0.0);
            return ([c[0] + t * x[0], c[1] + t * x[1], c[2] + t * x[2]], x, y, z);
        }
        e.frame(t)
    }

    /// Places a station back in the roadway frame.
    pub fn place(&self, st: Station) -> Point<Roadway> {
        let (c, _, y, z) = self.frame_at(st.chainage);
        Point::new(
            c[0] + st.y * y[0] + st.z * z[0],
            c[1] + st.y * y[1] + st.z * z[1],
            c[2] + st.y * y[2] + st.z * z[2],
        )
    }

    /// Maps a roadway-frame point to its station. Where section planes of two elements
    /// could both hold the point (inside of a bend), the nearer centreline wins. On the
    /// outside of a vertical kink, where no section plane holds the point, the nearest
    /// joint is taken.
    ///
    /// O(log n) in the elements for points near the alignment (see `station_index`); the
    /// same station as [`Alignment::locate_brute`] for every point within [`FAR_M`].
    pub fn locate(&self, p: Point<Roadway>) -> Station {
        let p = p.to_array();
        if self.elements.len() == 1 {
            return self.station_on(&self.elements[0], p, true, true);
        }
        let last = self.elements.len() - 1;
        // (y² + z², element, station): the least distance, then the lower index, as the
        // linear search's strict `<` in index order keeps.
        let mut best: Option<(f64, usize, Station)> = None;
        let mut consider = |i: usize| {
            if let Some((d2, st)) = self.inside_station(i, p) {
                if best.is_none_or(|(b, bi, _)| d2 < b || (d2 == b && i < bi)) {
                    best = Some((d2, i, st));
                }
            }
            best.map_or(f64::INFINITY, |b| b.0)
        };
        consider(0);
        let bound = consider(last);
        let near = p.iter().all(|v| v.abs() <= FAR_M);
        if near {
            self.index.walk(p, consider, bound);
        }
        match best {
            Some((_, _, st)) => st,
            None if near => {
                // The nearest joint, lower index on a tie: every joint whose tree distance
                // is within rounding of the least is measured as the linear search does.
                let mut pick: Option<(f64, usize)> = None;
                let mut cut = f64::INFINITY;
                for (j, d2) in self.index.joints_by_distance(p) {
                    if d2 > cut {
                        break;
                    }
                    if cut.is_infinite() {
                        cut = d2 * (1.0 + 1e-9) + f64::MIN_POSITIVE;
                    }
                    let d = self.joint_distance2(j, p);
                    if pick.is_none_or(|(b, bj)| d < b || (d == b && j < bj)) {
                        pick = Some((d, j));
                    }
                }
                self.station_at_joint(pick.map_or(0, |x| x.1), p)
            }
            None => self.station_at_joint(0, p),
        }
    }

    /// The station search trying every element (the search as it was before the index):
    /// the reference [`Alignment::locate`] is tested against. O(n) per point.
    pub fn locate_brute(&self, p: Point<Roadway>) -> Station {
        let p = p.to_array();
        if self.elements.len() == 1 {
            return self.station_on(&self.elements[0], p, true, true);
        }
        let mut best: Option<(f64, Station)> = None;
        for i in 0..self.elements.len() {
            if let Some((d2, st)) = self.inside_station(i, p) {
                if best.is_none_or(|(b, _)| d2 < b) {
                    best = Some((d2, st));
                }
            }
        }
        match best {
            Some((_, st)) => st,
            // On the outside of a vertical kink no plane holds p: take the joint nearest.
            None => {
                let mut near = (f64::INFINITY, 0.0);
                for e in &self.elements {
                    for t in [e.s0, e.s0 + e.length] {
                        let (c, _, _, _) = self.frame_at(t);
                        let d = (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>();
                        if d < near.0 {
                            near = (d, t);
                        }
                    }
                }
                let (c, _, y, z) = self.frame_at(near.1);
                let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                Station {
                    chainage: near.1,
                    y: (0..3).map(|k| d[k] * y[k]).sum(),
                    z: (0..3).map(|k| d[k] * z[k]).sum(),
                }
            }
        }
    }

    /// The station of `p` on element `i` and its `y² + z²`, if its section plane there
    /// holds `p` (within the element, or on the straight extension of an end element).
    fn inside_station(&self, i: usize, p: [f64; 3]) -> Option<(f64, Station)> {
        let last = self.elements.len() - 1;
        let e = &self.elements[i];
        let st = self.station_on(e, p, i == 0, i == last);
        let t = st.chainage - e.s0;
        let inside = (i == 0 || t >= -1e-9) && (i == last || t <= e.length + 1e-9);
        inside.then_some((st.y * st.y + st.z * st.z, st))
    }

    fn joint_distance2(&self, j: usize, p: [f64; 3]) -> f64 {
        let c = self.joints[j];
        (0..3).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>()
    }

    fn station_at_joint(&self, j: usize, p: [f64; 3]) -> Station {
        let s = self.joint_chainage(j);
        let (c, _, y, z) = self.frame_at(s);
        let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        Station {
            chainage: s,
            y: (0..3).map(|k| d[k] * y[k]).sum(),
            z: (0..3).map(|k| d[k] * z[k]).sum(),
        }
    }

    fn station_on(&self, e: &Element, p: [f64; 3], first: bool, last: bool) -> Station {
        let mut t = e.project(p);
        // The extensions beyond the ends are straight: project onto the tangent line.
        if (first && t < 0.0) || (last && t > e.length) {
            let t_end = if t < 0.0 { 0.0 } else { e.length };
            let (c, x, _, _) = e.frame(t_end);
            t = t_end + (0..3).map(|k| (p[k] - c[k]) * x[k]).sum::<f64>();
        }
        let s = e.s0 + t;
        let (c, _, y, z) = self.frame_at(s);
        let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        Station {
            chainage: s,
            y: (0..3).map(|k| d[k] * y[k]).sum(),
            z: (0..3).map(|k| d[k] * z[k]).sum(),
        }
    }

    /// Rate of change of the plan azimuth at chainage `s` (signed curvature κ, 1/m,
    /// positive left; 0 on straights and beyond the ends).
    pub fn curvature_at(&self, s: f64) -> f64 {
        if s < 0.0 || s > self.length {
            return 0.0;
        }
        let e = self.element_at(s);
        match &e.piece {
            Some(p) => p.plan_rate(s - e.s0),
            None => e.kappa * e.grade_cos,
        }
    }

    /// Whether the map from a roadway point to its section coordinates (y, z) is
    /// 1-Lipschitz everywhere near the alignment: every curve level (a graded curve twists
    /// its sections as they advance, a little more than 1: 1.0008 at the roof of a 30 m
    /// curve at 0.3 rad) and every joint tangent (at a kink (y, z) jumps where the nearest
    /// joint is taken). Then it is an orthogonal projection on straights, the cylindrical
    /// projection about a level curve's vertical axis, continuous across the joints — and
    /// a bound on how far δ can grow along a segment holds (`plan::safety`).
    pub fn sections_are_one_lipschitz(&self) -> bool {
        let level_curves = self.elements.iter().all(|e| match &e.piece {
            Some(p) => p.is_simple(),
            None => e.kappa == 0.0 || e.grade_sin == 0.0,
        });
        let tangent_joints = self.elements.windows(2).all(|w| {
            let (_, x0, _, z0) = w[0].frame(w[0].length);
            let (_, x1, _, z1) = w[1].frame(0.0);
            let d =
                |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max);
            d(x0, x1) <= 1e-9 && d(z0, z1) <= 1e-9
        });
        level_curves && tangent_joints
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn curvy() -> Alignment {
        Alignment::new(
            "alignment",
            &[
                ElementSpec {
                    length_m: 20.0,
                    radius_m: None,
                    gradient: 0.03,
                    azimuth: None,
                },
                ElementSpec {
                    length_m: 30.0,
                    radius_m: Some(40.0),
                    gradient: 0.03,
                    azimuth: None,
                },
                ElementSpec {
                    length_m: 15.0,
                    radius_m: None,
                    gradient: 0.03,
                    azimuth: None,
                },
                ElementSpec {
                    length_m: 25.0,
                    radius_m: Some(-60.0),
                    gradient: 0.03,
                    azimuth: None,
                },
            ],
        )
        .unwrap()
    }

    #[test]
    fn straight_level_is_the_roadway_frame() {
        let a = Alignment::straight(50.0).unwrap();
        let st = a.locate(Point::new(12.5, -1.0, 2.0));
        assert!(
            (st.chainage - 12.5).abs() < 1e-12
                && (st.y + 1.0).abs() < 1e-12
                && (st.z - 2.0).abs() < 1e-12
        );
    }

    #[test]
    fn curve_geometry_by_hand() {
        // A quarter circle of radius 40 to the left, level: ends at (40, 40), heading +Y.
        let a = Alignment::new(
            "a",
            &[ElementSpec {
                length_m: 40.0 * std::f64::consts::FRAC_PI_2,
                radius_m: Some(40.0),
                gradient: 0.0,
                azimuth: None,
            }],
        )
        .unwrap();
        let (c, x, _, _) = a.frame_at(a.length());
        assert!((c[0] - 40.0).abs() < 1e-9 && (c[1] - 40.0).abs() < 1e-9);
        assert!((x[1] - 1.0).abs() < 1e-12);
        // The curve centre (0, 40) is 40 m to the left of every station.
        let st = a.locate(Point::new(0.0, 39.0, 0.0));
        assert!((st.y - 39.0).abs() < 1e-9, "{st:?}");
    }

    #[test]
    fn kink_is_rejected() {
        let e = Alignment::new(
            "alignment",
            &[
                ElementSpec {
                    length_m: 10.0,
                    radius_m: None,
                    gradient: 0.0,
                    azimuth: None,
                },
                ElementSpec {
                    length_m: 10.0,
                    radius_m: None,
                    gradient: 0.0,
                    azimuth: Some(0.2),
                },
            ],
        )
        .unwrap_err();
        assert!(e.to_string().contains("alignment[1].azimuth_deg"), "{e}");
    }

    proptest! {
        #[test]
        fn station_round_trips_on_curves(s in 0.0f64..90.0, y in -3.0f64..3.0, z in -0.5f64..5.0) {
            let a = curvy();
            let p = a.place(Station { chainage: s, y, z });
            let st = a.locate(p);
            prop_assert!((st.chainage - s).abs() < 1e-9, "s {} -> {}", s, st.chainage);
            prop_assert!((st.y - y).abs() < 1e-9);
            prop_assert!((st.z - z).abs() < 1e-9);
            let q = a.place(st);
            prop_assert!(q.distance(&p) < 1e-9);
        }

        /// Where the gradient changes, section planes overlap in a wedge (about
        /// height × grade change wide) and a point has two valid stations; the nearer
        /// centreline is taken, and placing it back must still give the same point.
        #[test]
        fn locate_then_place_is_identity_across_grade_kinks(s in 0.0f64..60.0, y in -3.0f64..3.0, z in -0.5f64..5.0) {
            let a = Alignment::new("a", &[
                ElementSpec { length_m: 20.0, radius_m: None, gradient: 0.0, azimuth: None },
                ElementSpec { length_m: 20.0, radius_m: Some(50.0), gradient: 0.05, azimuth: None },
                ElementSpec { length_m: 20.0, radius_m: None, gradient: -0.02, azimuth: None },
            ]).unwrap();
            let p = a.place(Station { chainage: s, y, z });
            let q = a.place(a.locate(p));
            prop_assert!(q.distance(&p) < 1e-9, "{:?} vs {:?}", p, q);
        }
    }
}

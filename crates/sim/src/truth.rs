//! Truth in the twin (issue 17): what the as-built roadway really is, measured on its own
//! deviation field rather than on a map of scans of it. The demo reports these beside
//! the map's figures, so that a plan that is safe in the measured frame but cuts beyond
//! the limit in truth shows.
//!
//! Every node of the [`AsBuilt`] field stands for `ds × du` of the surface (half that on
//! the field's first and last rows); only the excavated part counts (the node's chainage
//! at most the face's there). The bands are the report's: under-excavation where the
//! true surface lies inside the outline by more than `t_neg` (δ < −t_neg), over-excavation
//! where it lies beyond the outline by more than `t_pos` (δ > t_pos), each band taken
//! on the node's surface (floor or not) as the design's tolerance says.

use std::collections::{HashMap, HashSet};

use cutmap_core::classes::ClassifiedCell;
use cutmap_core::design::Surface;
use cutmap_core::frames::{Point, Roadway};

use crate::{AsBuilt, Result, SimError};

/// Edge of the unrolled patches (chainage × outline length) the over count is given in,
/// m: the demo's 10 cm map cells.
pub const TRUTH_CELL_M: f64 = 0.10;

/// What [`Truth`] measures and on what, as `summary.json` names it.
pub const TRUTH_BASIS: &str = "the twin's true surface (as-built deviation field, every node \
     of the excavated stretch, node area ds x du): under = surface inside the outline by more \
     than t_neg (floor_under: the part on the floor), over = beyond the outline by more than t_pos (the report's bands); over cells \
     = 10 cm x 10 cm patches of chainage x outline length holding an over node; max_cut_* = \
     over the nodes the compensation cut (delta grew), the deepest true surface beyond the \
     outline, and beyond outline + t_pos, >= 0";

/// The true surface at one moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct TruthStage {
    /// Surface inside the outline by more than t_neg, m².
    pub under_area_m2: f64,
    /// The part of `under_area_m2` on the floor, m².
    pub floor_under_area_m2: f64,
    /// Surface beyond the outline by more than t_pos, m².
    pub over_area_m2: f64,
    /// 10 cm patches holding a node beyond t_pos.
    pub over_cells_10cm: u64,
    /// Largest true δ of the excavated stretch (≥ 0), m.
    pub max_beyond_outline_m: f64,
}

/// The truth before the first cut and after the last round, and what the cutting did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Truth {
    /// What the figures are and on what.
    pub basis: &'static str,
    /// Under-excavated area before, m².
    pub under_area_m2_before: f64,
    /// Under-excavated area after, m².
    pub under_area_m2_after: f64,
    /// Under-excavated floor before (part of `under_area_m2_before`), m².
    pub floor_under_area_m2_before: f64,
    /// Under-excavated floor after, m².
    pub floor_under_area_m2_after: f64,
    /// Over-excavated area (beyond t_pos) before, m².
    pub over_area_m2_before: f64,
    /// Over-excavated area (beyond t_pos) after, m².
    pub over_area_m2_after: f64,
    /// 10 cm patches beyond t_pos before.
    pub over_cells_10cm_before: u64,
    /// 10 cm patches beyond t_pos after.
    pub over_cells_10cm_after: u64,
    /// Deepest true surface beyond the outline where the cutting removed rock (≥ 0), m.
    pub max_cut_beyond_outline_m: f64,
    /// Deepest true surface beyond outline + t_pos where the cutting removed rock
    /// (≥ 0; > 0 is a cut beyond the limit), m.
    pub max_cut_beyond_tolerance_m: f64,
    /// Field nodes the cutting changed.
    pub nodes_cut: u64,
}

/// Per u node: the band (t_neg, t_pos), the outline point's section coordinates and
/// whether it is floor.
fn columns(ab: &AsBuilt) -> Vec<(f64, f64, [f64; 2], bool)> {
    let outline = ab.design().section.outline();
    let tol = ab.design().tolerance;
    let (_, du) = ab.grid_spacing();
    let (_, nu) = ab.grid_shape();
    (0..nu)
        .map(|j| {
            let u = j as f64 * du;
            let surface = Surface::from_normal(outline.normal_at(u));
            let band = tol.band(surface);
            (
                band.under_m,
                band.over_m,
                outline.point_at(u),
                surface == Surface::Floor,
            )
        })
        .collect()
}

/// Measures the true surface of `ab`.
pub fn stage(ab: &AsBuilt) -> TruthStage {
    let (ns, _) = ab.grid_shape();
    let (ds, du) = ab.grid_spacing();
    let cols = columns(ab);
    let mut out = TruthStage::default();
    let mut over_cells = HashSet::new();
    for i in 0..ns {
        let w = if i == 0 || i + 1 == ns { 0.5 } else { 1.0 };
        for (j, &(t_neg, t_pos, yz, floor)) in cols.iter().enumerate() {
            let (s, u) = ab.node_su(i, j);
            if s > ab.face_at(yz[0], yz[1]) {
                continue;
            }
            let d = ab.node_delta(i, j);
            out.max_beyond_outline_m = out.max_beyond_outline_m.max(d);
            if d < -t_neg {
                out.under_area_m2 += w * ds * du;
                if floor {
                    out.floor_under_area_m2 += w * ds * du;
                }
            } else if d > t_pos {
                out.over_area_m2 += w * ds * du;
                let key = (
                    ((s - ab.spec().s_min_m) / TRUTH_CELL_M).floor() as i64,
                    (u / TRUTH_CELL_M).floor() as i64,
                );
                over_cells.insert(key);
            }
        }
    }
    out.over_cells_10cm = over_cells.len() as u64;
    out
}

/// Where the true surface of `ab` is under-excavated (inside the outline by more than
/// t_neg, as [`stage`] counts it): each such node's rock surface point (roadway frame)
/// and the area it stands for, m².
pub fn under_nodes(ab: &AsBuilt) -> Vec<(Point<Roadway>, f64)> {
    let (ns, _) = ab.grid_shape();
    let (ds, du) = ab.grid_spacing();
    let cols = columns(ab);
    let mut out = Vec::new();
    for i in 0..ns {
        let w = if i == 0 || i + 1 == ns { 0.5 } else { 1.0 };
        for (j, &(t_neg, _, yz, _)) in cols.iter().enumerate() {
            let (s, _) = ab.node_su(i, j);
            if s <= ab.face_at(yz[0], yz[1]) && ab.node_delta(i, j) < -t_neg {
                out.push((ab.node_surface(i, j).0, w * ds * du));
            }
        }
    }
    out
}

/// How much of the true under-excavated area of `ab` ([`under_nodes`]) a map saw,
/// m²: `(seen, unseen)`, a node seen if a cell of `cells` has its centre within
/// `reach_m` of the node's surface point on every axis (one cell size: the map holds the
/// surface there). Under-excavation the map did not see is no fault of the loop's
/// cutting, but of the scans' coverage.
pub fn under_area_seen(ab: &AsBuilt, cells: &[ClassifiedCell], reach_m: f64) -> (f64, f64) {
    assert!(
        reach_m.is_finite() && reach_m >= 1e-3,
        "reach {reach_m} m: at least a millimetre"
    );
    let key = |p: [f64; 3]| p.map(|v| (v / reach_m).floor() as i64);
    let mut voxels: HashMap<[i64; 3], Vec<[f64; 3]>> = HashMap::new();
    for c in cells {
        let q = c.centre_roadway.to_array();
        voxels.entry(key(q)).or_default().push(q);
    }
    let (mut seen, mut unseen) = (0.0, 0.0);
    for (p, a) in under_nodes(ab) {
        let p = p.to_array();
        let k = key(p);
        let near = (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dz| {
                    voxels
                        .get(&[k[0] + dx, k[1] + dy, k[2] + dz])
                        .is_some_and(|qs| {
                            qs.iter()
                                .any(|q| (0..3).all(|i| (q[i] - p[i]).abs() <= reach_m))
                        })
                })
            })
        });
        if near {
            seen += a;
        } else {
            unseen += a;
        }
    }
    (seen, unseen)
}

/// Compares the twin before the first cut with the twin after the last: both stages,
/// and how deep beyond the outline (and beyond outline + t_pos) the true surface lies
/// where the cutting removed rock. Errors if the two are not the same field.
pub fn compare(before: &AsBuilt, after: &AsBuilt) -> Result<Truth> {
    if before.grid_shape() != after.grid_shape()
        || before.grid_spacing() != after.grid_spacing()
        || before.spec().s_min_m != after.spec().s_min_m
    {
        return Err(SimError::Placement {
            field: "truth".into(),
            message: format!(
                "the as-built before ({:?} nodes) and after ({:?} nodes) are not the same field",
                before.grid_shape(),
                after.grid_shape()
            ),
        });
    }
    let (b, a) = (stage(before), stage(after));
    let (ns, _) = after.grid_shape();
    let cols = columns(after);
    let (mut beyond, mut beyond_tol, mut nodes) = (0f64, 0f64, 0u64);
    for i in 0..ns {
        for (j, &(_, t_pos, _, _)) in cols.iter().enumerate() {
            let d = after.node_delta(i, j);
            if d > before.node_delta(i, j) {
                nodes += 1;
                beyond = beyond.max(d);
                beyond_tol = beyond_tol.max(d - t_pos);
            }
        }
    }
    Ok(Truth {
        basis: TRUTH_BASIS,
        under_area_m2_before: b.under_area_m2,
        under_area_m2_after: a.under_area_m2,
        floor_under_area_m2_before: b.floor_under_area_m2,
        floor_under_area_m2_after: a.floor_under_area_m2,
        over_area_m2_before: b.over_area_m2,
        over_area_m2_after: a.over_area_m2,
        over_cells_10cm_before: b.over_cells_10cm,
        over_cells_10cm_after: a.over_cells_10cm,
        max_cut_beyond_outline_m: beyond.max(0.0),
        max_cut_beyond_tolerance_m: beyond_tol.max(0.0),
        nodes_cut: nodes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AsBuiltSpec, Hump};
    use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
    use cutmap_core::frames::Point;
    use std::f64::consts::PI;

    /// Grid spacing of the analytic field, m.
    const H: f64 = 0.005;

    /// A 4.2 m × 3.2 m rectangle, ±10 cm, cut exactly to the design over 0–3 m (face
    /// at 3 m) at 5 mm, plus one hump on the left wall (u 2.1–5.3 m: z = u − 2.1):
    /// 0.2 m high, 1.0 m × 0.8 m with 0.2 m cosine edges, centred at s 1.5 m, u 3.7 m.
    fn twin() -> AsBuilt {
        let design = Design::new(
            Alignment::straight(10.0).unwrap(),
            Section::new(
                "s",
                Shape::Rectangle {
                    width: 4.2,
                    height: 3.2,
                },
            )
            .unwrap(),
            Tolerance::default(),
        )
        .unwrap();
        let mut spec = AsBuiltSpec::perfect(0.0, 3.0, 3.0);
        spec.resolution_m = H;
        spec.humps.push(Hump {
            chainage_m: 1.5,
            u_m: 3.7,
            length_m: 1.0,
            width_m: 0.8,
            height_m: 0.2,
            ramp_m: 0.2,
        });
        AsBuilt::new(design, &spec).unwrap()
    }

    /// The hump is deeper than t_neg = 0.1 where 0.2·w > 0.1, w = ½(1 + cos(π x / 0.2))
    /// past the flat top: x < 0.1 m, so a rectangle (0.3 + 0.1)·2 × (0.2 + 0.1)·2.
    const UNDER_M2: f64 = 0.8 * 0.6;

    /// Node counting misses at most a grid step along the region's perimeter.
    fn close(got: f64, want: f64, perimeter: f64) {
        let tol = H * perimeter / 2.0 + H * H;
        assert!(
            (got - want).abs() <= tol,
            "area {got} m², closed form {want} m² (tolerance {tol})"
        );
    }

    #[test]
    fn hump_under_area_is_the_closed_form() {
        let ab = twin();
        let s = stage(&ab);
        close(s.under_area_m2, UNDER_M2, 2.8);
        assert_eq!(s.over_area_m2, 0.0);
        assert_eq!(s.over_cells_10cm, 0);
        assert!(s.max_beyond_outline_m.abs() < 1e-9);
        // A wall hump: none of it on the floor.
        assert_eq!(s.floor_under_area_m2, 0.0);
    }

    /// The same hump on the left floor (u 0–2.1 m; centred at u 1.0 m its footprint
    /// spans u 0.6–1.4 m): all of its under area is floor.
    #[test]
    fn a_floor_hump_is_floor_under_area() {
        let mut spec = twin().spec().clone();
        spec.humps[0].u_m = 1.0;
        let ab = AsBuilt::new(twin().design().clone(), &spec).unwrap();
        let s = stage(&ab);
        close(s.under_area_m2, UNDER_M2, 2.8);
        assert_eq!(s.floor_under_area_m2, s.under_area_m2);
    }

    /// A ball of radius R = 0.35 m whose centre lies h = −0.15 m from the right wall
    /// (inside the opening; wall at y = −2.1, outward −y) cuts the wall to δ(ρ) = h +
    /// √(R² − ρ²): deepest R + h = 0.20 m beyond the outline, 0.10 m beyond t_pos, and
    /// beyond t_pos over a disc of radius² R² − (t_pos − h)² = 0.06 m².
    #[test]
    fn ball_beyond_the_limit_is_measured_in_closed_form() {
        let before = twin();
        let mut after = before.clone();
        after
            .cut_ball(Point::new(1.5, -2.1 + 0.15, 1.6), 0.35)
            .unwrap();
        let t = compare(&before, &after).unwrap();
        let disc = 0.35f64.powi(2) - (0.10f64 + 0.15).powi(2);
        close(t.over_area_m2_after, PI * disc, 2.0 * PI * disc.sqrt());
        assert_eq!(t.over_area_m2_before, 0.0);
        assert!((t.max_cut_beyond_outline_m - 0.20).abs() < 1e-4, "{t:?}");
        assert!((t.max_cut_beyond_tolerance_m - 0.10).abs() < 1e-4, "{t:?}");
        // The hump on the other wall is untouched.
        assert_eq!(t.under_area_m2_before, t.under_area_m2_after);
        close(t.under_area_m2_after, UNDER_M2, 2.8);
        // 10 cm patches: the disc (radius 0.245 m) centred on a patch corner covers
        // whole patches of the 4 × 4 around it and parts of 12 more.
        assert!(
            (16..=32).contains(&t.over_cells_10cm_after),
            "{}",
            t.over_cells_10cm_after
        );
    }

    /// A ball that stays within the band (deepest 0.05 m beyond the outline) reports
    /// its depth beyond the outline and nothing beyond the limit.
    #[test]
    fn ball_within_the_band_is_not_beyond_the_limit() {
        let before = twin();
        let mut after = before.clone();
        after
            .cut_ball(Point::new(1.5, -2.1 + 0.30, 1.6), 0.35)
            .unwrap();
        let t = compare(&before, &after).unwrap();
        assert!((t.max_cut_beyond_outline_m - 0.05).abs() < 1e-4, "{t:?}");
        assert_eq!(t.max_cut_beyond_tolerance_m, 0.0);
        assert_eq!(t.over_area_m2_after, 0.0);
        assert!(t.nodes_cut > 0);
    }

    /// A ball cutting into the hump takes part of its under area off: the ball (R =
    /// 0.5 m, centre 0.52 m inside the left wall at the hump's centre, crown 2 cm inside
    /// the outline) pushes every node within ρ of the centre to at least −0.1 m where
    /// −0.52 + √(R² − ρ²) ≥ −0.1, ρ² ≤ 0.25 − 0.42² = 0.0736 (ρ = 0.271 m, inside the
    /// hump's 0.8 m × 0.6 m under rectangle): that disc leaves the under area, and
    /// nothing is cut beyond the outline.
    #[test]
    fn cutting_the_hump_reduces_the_under_area() {
        let before = twin();
        let mut after = before.clone();
        after
            .cut_ball(Point::new(1.5, 2.1 - 0.52, 1.6), 0.5)
            .unwrap();
        let t = compare(&before, &after).unwrap();
        let r2 = 0.25 - 0.42f64.powi(2);
        close(
            t.under_area_m2_after,
            UNDER_M2 - PI * r2,
            2.8 + 2.0 * PI * r2.sqrt(),
        );
        assert!(t.nodes_cut > 0);
        assert_eq!(t.max_cut_beyond_outline_m, 0.0);
        assert_eq!(t.max_cut_beyond_tolerance_m, 0.0);
    }

    #[test]
    fn different_fields_are_refused() {
        let a = twin();
        let mut spec = AsBuiltSpec::perfect(0.0, 3.0, 3.0);
        spec.resolution_m = 0.02;
        let b = AsBuilt::new(a.design().clone(), &spec).unwrap();
        let e = compare(&a, &b).unwrap_err().to_string();
        assert!(e.contains("truth"), "{e}");
    }
}

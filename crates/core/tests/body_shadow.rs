//! Issue 17: the body mask's shadow (`filter::BodyMask`) against analytic geometry and an
//! independent distance computation, and in the engine: the mixed returns off a body
//! edge are dropped and counted, the rock beside the shadow is kept.

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::{BodyBox, BodyMask, BodyVerdict, FaceRule, ScanFilter};
use cutmap_core::frames::{Body, Cloud, Lidar, Roadway, RotationConvention, Transform};
use cutmap_core::raster::CellSize;
use proptest::prelude::*;

fn unit_box() -> BodyBox {
    BodyBox {
        name: "apron".into(),
        min: [0.0, -1.0, 0.0],
        max: [2.0, 1.0, 1.0],
    }
}

/// Distance from the point `a + t (b − a)` to the box, the smallest over t ∈ [0, 1] by
/// golden-section search (the distance to a convex set along a line is convex in t): an
/// independent way to tell whether the segment meets the box.
fn segment_box_distance(b: &BodyBox, a: [f64; 3], c: [f64; 3]) -> f64 {
    let dist = |t: f64| {
        let p = [0, 1, 2].map(|i| a[i] + t * (c[i] - a[i]));
        let d = [0, 1, 2].map(|i| (b.min[i] - p[i]).max(p[i] - b.max[i]).max(0.0));
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..200 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if dist(x1) < dist(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    dist(0.5 * (lo + hi)).min(dist(0.0)).min(dist(1.0))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    /// `crosses` is true exactly when the segment comes within 0 of the box (cases within
    /// a micrometre of touching are left out: there the two methods round differently).
    #[test]
    fn crosses_agrees_with_the_distance_to_the_box(
        a in prop::array::uniform3(-3.0f64..5.0),
        c in prop::array::uniform3(-3.0f64..5.0),
    ) {
        let b = unit_box();
        let d = segment_box_distance(&b, a, c);
        prop_assume!(d == 0.0 || d > 1e-6);
        prop_assert_eq!(b.crosses(a, c), d == 0.0, "a {:?} c {:?} distance {}", a, c, d);
    }
}

/// A scanner 3 m above the floor over the middle of a 1 m high box 2 m wide: the box's
/// shadow on the floor beside it ends where the ray over the box's top edge lands,
/// y = 1 · 3 / (3 − 1) = 1.5 m. Floor points inside the box are the box, those out to
/// 1.5 m its shadow, those beyond free.
#[test]
fn the_shadow_on_the_floor_ends_where_the_ray_over_the_edge_lands() {
    let boxes = [unit_box()];
    let mask = BodyMask::new(&boxes, Some([1.0, 0.0, 3.0]));
    for k in 0..=200 {
        let y = k as f64 * 0.01;
        let p = [1.0, y, 0.0];
        let want = if y <= 1.0 {
            BodyVerdict::Inside
        } else if y < 1.5 - 1e-9 {
            BodyVerdict::Shadow
        } else {
            BodyVerdict::Free
        };
        // y = 1.5 exactly grazes the edge: either answer is right.
        if (y - 1.5).abs() > 1e-9 {
            assert_eq!(mask.judge(p), want, "y {y}");
        }
    }
    // Points above the box's top or in front of it cast no shadow.
    assert_eq!(mask.judge([1.0, 0.5, 1.5]), BodyVerdict::Free);
    assert_eq!(mask.judge([1.0, 0.0, 2.9]), BodyVerdict::Free);
    // Without a scanner, only the inside counts.
    let no_shadow = BodyMask::new(&boxes, None);
    assert_eq!(no_shadow.judge([1.0, 1.2, 0.0]), BodyVerdict::Free);
    assert_eq!(no_shadow.judge([1.0, 0.2, 0.5]), BodyVerdict::Inside);
}

/// A scanner inside a box (a mask drawn round the lidar's mast) would have every ray
/// cross it: that box casts no shadow, its points are still the machine, and the other
/// boxes still cast theirs.
#[test]
fn a_box_round_the_scanner_casts_no_shadow() {
    let boxes = [
        unit_box(),
        BodyBox {
            name: "mast".into(),
            min: [0.8, -0.2, 2.5],
            max: [1.2, 0.2, 3.5],
        },
    ];
    let mask = BodyMask::new(&boxes, Some([1.0, 0.0, 3.0]));
    assert_eq!(mask.judge([1.0, 1.8, 0.0]), BodyVerdict::Free);
    assert_eq!(mask.judge([1.0, 1.2, 0.0]), BodyVerdict::Shadow);
    assert_eq!(mask.judge([1.0, 0.1, 3.2]), BodyVerdict::Inside);
    assert_eq!(mask.judge([5.0, 2.5, 3.0]), BodyVerdict::Free);
    // A scanner at no place casts no shadow (NaN would pass every slab test).
    let lost = BodyMask::new(&boxes, Some([f64::NAN, 0.0, 3.0]));
    assert_eq!(lost.judge([1.0, 1.2, 0.0]), BodyVerdict::Free);
    assert_eq!(lost.judge([1.0, 0.2, 0.5]), BodyVerdict::Inside);
}

fn design() -> Design {
    Design::new(
        Alignment::straight(12.0).unwrap(),
        Section::new(
            "section",
            Shape::Rectangle {
                width: 5.0,
                height: 3.5,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

/// In the engine: a lidar 2.2 m up on a machine whose apron (x 2–4, |y| ≤ 1.2, z 0–0.5
/// of the body frame, body origin at chainage 2) stands on the floor. The floor is
/// sampled every 2 cm where the lidar sees it; in the apron's shadow hang 600 "mixed"
/// returns, each on the ray past the apron's top edge, between the edge and the floor.
/// They make under-excavated cells unless the shadow is in the mask; with it, exactly
/// they are dropped (counted in `body_shadow`) and the floor is all within.
#[test]
fn mixed_returns_behind_a_body_edge_are_dropped_and_counted() {
    let apron = BodyBox {
        name: "apron".into(),
        min: [2.0, -1.2, 0.0],
        max: [4.0, 1.2, 0.5],
    };
    let lidar_body = [1.0, 0.0, 2.2];
    let mount =
        Transform::<Lidar, Body>::assume_pose(RotationConvention::PaperXyz, [0.0; 3], lidar_body);
    let pose = Transform::<Body, Roadway>::assume_pose(
        RotationConvention::YawPitchRoll,
        [0.0; 3],
        [2.0, 0.0, 0.0],
    );
    let d = design();
    let boxes = [apron.clone()];
    let judge = BodyMask::new(&boxes, Some(lidar_body));
    // Body frame → roadway: x + 2. The floor from chainage 7 to 11 (body x 5–9), where
    // rays to it pass over the apron or beside it, kept only where the lidar sees it.
    let mut floor = Vec::new();
    for a in 0..200 {
        for b in 0..240 {
            let p = [
                5.0 + a as f64 * 0.02 + 0.01,
                -2.4 + b as f64 * 0.02 + 0.01,
                0.0,
            ];
            if judge.judge(p) == BodyVerdict::Free {
                floor.push(p);
            }
        }
    }
    // The mixed returns: rays that graze the apron's top front edge (x 4, z 0.5) at
    // |y| < 1.1 end between the edge and the floor, 0.2–0.4 m above it.
    let mut mixed = Vec::new();
    for k in 0..600 {
        let y_edge = -1.1 + 2.2 * (k as f64 + 0.5) / 600.0;
        let edge = [4.0 + 1e-3, y_edge, 0.5 - 1e-3];
        let dir = [0, 1, 2].map(|i| edge[i] - lidar_body[i]);
        let z = 0.2 + 0.2 * ((k * 7 % 600) as f64 / 600.0);
        let t = (lidar_body[2] - z) / (lidar_body[2] - edge[2]);
        mixed.push([0, 1, 2].map(|i| lidar_body[i] + t * dir[i]));
    }
    assert!(mixed.iter().all(|p| judge.judge(*p) == BodyVerdict::Shadow));
    let to_lidar = |pts: &[[f64; 3]]| -> Cloud<Lidar> {
        Cloud::assume_frame(
            pts.iter()
                .map(|p| {
                    [
                        p[0] - lidar_body[0],
                        p[1] - lidar_body[1],
                        p[2] - lidar_body[2],
                    ]
                })
                .collect(),
        )
    };
    let mut all = floor.clone();
    all.extend(&mixed);
    let map_with = |shadow: bool| {
        let c = MapConfig {
            min_hits: 1,
            filter: ScanFilter {
                face: FaceRule::None,
                body_mask: vec![apron.clone()],
                body_shadow: shadow,
                clearing: false,
                ..ScanFilter::default()
            },
            ..MapConfig::default()
        };
        let mut m = RoadwayMap::new(&d, CellSize::cube(0.1).unwrap(), c).unwrap();
        let s = m.add_lidar_scan(&to_lidar(&all), &mount, &pose);
        (s, m.report())
    };
    let (s, r) = map_with(true);
    assert_eq!(s.removed.body_shadow, mixed.len() as u64);
    assert_eq!(s.removed.body_mask, 0);
    assert_eq!(r.removed.body_shadow, mixed.len() as u64);
    assert_eq!(r.cells.under, 0, "{:?}", r.cells);
    assert_eq!(s.points_in_raster, floor.len() as u64);
    let (s, r) = map_with(false);
    assert_eq!(s.removed.body_shadow, 0);
    assert!(r.cells.under > 20, "{:?}", r.cells);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]
    /// The mask's verdict (one inverse direction for all boxes, the box round them, the
    /// cones from the scanner) equals the verdict box by box: inside any box, else crossing one that does not
    /// hold the scanner, else free.
    #[test]
    fn the_masks_verdict_is_the_verdict_box_by_box(
        corners in prop::collection::vec(
            (prop::array::uniform3(-3.0f64..3.0), prop::array::uniform3(0.0f64..2.0)),
            1..6,
        ),
        scanner in prop::array::uniform3(-4.0f64..4.0),
        p in prop::array::uniform3(-6.0f64..6.0),
    ) {
        let boxes: Vec<BodyBox> = corners
            .iter()
            .enumerate()
            .map(|(i, (lo, size))| BodyBox {
                name: format!("box {i}"),
                min: *lo,
                max: [lo[0] + size[0], lo[1] + size[1], lo[2] + size[2]],
            })
            .collect();
        let want = if boxes.iter().any(|b| b.contains(p)) {
            BodyVerdict::Inside
        } else if boxes.iter().any(|b| !b.contains(scanner) && b.crosses(scanner, p)) {
            BodyVerdict::Shadow
        } else {
            BodyVerdict::Free
        };
        prop_assert_eq!(BodyMask::new(&boxes, Some(scanner)).judge(p), want);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]
    /// Rays that graze a box — through a point of its surface (a corner, an edge, a face;
    /// `at` picks it), to a return beyond it — get the verdict box by box: the cone
    /// round the box never passes over a ray the slab test finds crossing it.
    #[test]
    fn grazing_rays_get_the_verdict_box_by_box(
        lo in prop::array::uniform3(-3.0f64..3.0),
        size in prop::array::uniform3(0.01f64..2.0),
        at in prop::array::uniform3(0usize..3),
        frac in prop::array::uniform3(0.0f64..1.0),
        scanner in prop::array::uniform3(-8.0f64..8.0),
        beyond in 1.0f64..4.0,
    ) {
        let b = BodyBox {
            name: "grazed".into(),
            min: lo,
            max: [lo[0] + size[0], lo[1] + size[1], lo[2] + size[2]],
        };
        // at[i]: 0 the min face, 1 the max face, 2 anywhere between, per axis.
        let q = [0, 1, 2].map(|i| match at[i] {
            0 => b.min[i],
            1 => b.max[i],
            _ => b.min[i] + frac[i] * size[i],
        });
        let p = [0, 1, 2].map(|i| scanner[i] + beyond * (q[i] - scanner[i]));
        let boxes = [b];
        let want = if boxes[0].contains(p) {
            BodyVerdict::Inside
        } else if !boxes[0].contains(scanner) && boxes[0].crosses(scanner, p) {
            BodyVerdict::Shadow
        } else {
            BodyVerdict::Free
        };
        prop_assert_eq!(BodyMask::new(&boxes, Some(scanner)).judge(p), want);
    }
}

/// A mask of more than 64 casting boxes (the cones' bit mask holds 64): a box past the
/// 64th still casts its shadow, and a return inside it is the machine.
#[test]
fn boxes_past_the_64th_cast_shadows_too() {
    let mut boxes: Vec<BodyBox> = (0..70)
        .map(|i| BodyBox {
            name: format!("far {i}"),
            min: [100.0 + i as f64, 100.0, 100.0],
            max: [100.5 + i as f64, 100.5, 100.5],
        })
        .collect();
    boxes[68] = unit_box();
    let mask = BodyMask::new(&boxes, Some([1.0, 0.0, 3.0]));
    assert_eq!(mask.judge([1.0, 0.0, -1.0]), BodyVerdict::Shadow);
    assert_eq!(mask.judge([1.0, 0.0, 0.5]), BodyVerdict::Inside);
    assert_eq!(mask.judge([1.0, 3.0, 0.0]), BodyVerdict::Free);
}

/// A ray too long to square (|d|² overflows, d·axis does not) and a return at infinity
/// are slab-tested, not passed over by the cone: the verdict box by box.
#[test]
fn rays_too_long_for_the_cone_get_the_verdict_box_by_box() {
    let far = BodyBox {
        name: "far".into(),
        min: [10.0, -5.0, -5.0],
        max: [11.0, 5.0, 5.0],
    };
    let k = 1.5e154 / 132f64.sqrt();
    let p = [10.0 * k, 4.0 * k, 4.0 * k];
    let boxes = [far.clone()];
    assert!(far.crosses([0.0; 3], p));
    assert_eq!(
        BodyMask::new(&boxes, Some([0.0; 3])).judge(p),
        BodyVerdict::Shadow
    );
    let near = [BodyBox {
        name: "near".into(),
        min: [2.0, -0.5, -0.5],
        max: [3.0, 0.5, 0.5],
    }];
    let p = [f64::NEG_INFINITY, 0.0, 0.0];
    let want = if near[0].crosses([0.0; 3], p) {
        BodyVerdict::Shadow
    } else {
        BodyVerdict::Free
    };
    assert_eq!(BodyMask::new(&near, Some([0.0; 3])).judge(p), want);
}

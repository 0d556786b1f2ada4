//! `cutmap fit`'s solver against scans of known corridors (issue 18): a design surface
//! sampled at a known placement, with 5 mm noise and clutter — pipes and a cable tray
//! under the roof, a person and a machine on the floor, a doorway opening into a room,
//! stray points in the opening. The fit finds the placement within 1 cm and 0.05° and
//! the dimensions within 1 cm.

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::fit::{fit_placement, fit_section, FitOptions, Placement, ShapeKind};
use cutmap_core::frames::{Point, Roadway, RotationConvention, Transform};

/// A small deterministic generator (splitmix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.next().max(1e-12), self.next());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

const TRUTH: Placement = Placement {
    origin_m: [1250.0, 4380.0, 62.5],
    azimuth_deg: 37.0,
    gradient_deg: 2.0,
};
const LENGTH: f64 = 30.0;

/// The roadway frame → the scan's, with the gradient.
fn to_scan(p: [f64; 3]) -> [f64; 3] {
    let t = Transform::<Roadway, cutmap_core::frames::Mine>::assume_pose(
        RotationConvention::YawPitchRoll,
        [TRUTH.azimuth_deg.to_radians(), 0.0, 0.0],
        TRUTH.origin_m,
    );
    let g = TRUTH.gradient_deg.to_radians();
    // The gradient: the centreline rises along x, the section stands square to it.
    let (s, z) = (
        p[0] * g.cos() - p[2] * g.sin(),
        p[0] * g.sin() + p[2] * g.cos(),
    );
    t.apply(Point::from_array([s, p[1], z])).to_array()
}

/// The outline of `shape` sampled every `step` m of its length, (y, z).
fn ring(shape: &Shape, step: f64) -> Vec<[f64; 2]> {
    let section = Section::new("s", shape.clone()).unwrap();
    let o = section.outline();
    let n = (o.length() / step) as usize;
    (0..n)
        .map(|k| o.point_at((k as f64 + 0.5) * step))
        .collect()
}

/// The scan: the surface with 5 mm noise, a doorway in the right wall at 12–13 m with a
/// room's back wall 3 m behind it, and the clutter.
fn scan(shape: &Shape, width: f64, height: f64, rng: &mut Rng) -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    let r = ring(shape, 0.04);
    let mut s = 0.0;
    while s < LENGTH {
        for p in &r {
            let door = s > 12.0 && s < 13.0 && p[0] < -width / 2.0 + 0.01 && p[1] < 2.1;
            let y = if door { p[0] - 3.0 } else { p[0] };
            pts.push([s, y + 0.005 * rng.normal(), p[1] + 0.005 * rng.normal()]);
        }
        s += 0.04;
    }
    // Two pipes (r 0.1 m) and a cable tray under the roof, along the whole length.
    for (cy, cz, rad) in [(1.2, height - 0.4, 0.1), (0.8, height - 0.45, 0.1)] {
        for k in 0..(LENGTH / 0.04) as usize {
            for a in 0..16 {
                let t = a as f64 / 16.0 * std::f64::consts::TAU;
                pts.push([k as f64 * 0.04, cy + rad * t.cos(), cz + rad * t.sin()]);
            }
        }
    }
    for k in 0..(LENGTH / 0.04) as usize {
        for a in 0..15 {
            pts.push([k as f64 * 0.04, -1.4 + a as f64 * 0.04, height - 0.3]);
        }
    }
    // A person (0.5 × 0.4 × 1.8 m) and a machine (2.5 × 1.6 × 1.5 m) on the floor.
    for (x0, y0, dx, dy, dz) in [(6.0, 0.8, 0.5, 0.4, 1.8), (18.0, -1.0, 2.5, 1.6, 1.5)] {
        for _ in 0..(dx * dz * 2.0 * 900.0) as usize {
            let (u, v, w) = (rng.next(), rng.next(), rng.next());
            let side = (rng.next() * 4.0) as usize;
            let p = match side {
                0 => [x0 + u * dx, y0, w * dz],
                1 => [x0 + u * dx, y0 + dy, w * dz],
                2 => [x0, y0 + v * dy, w * dz],
                _ => [x0 + u * dx, y0 + v * dy, dz],
            };
            pts.push(p);
        }
    }
    // Stray points in the opening (dust, a second scanner's shadows): 3 % of the scan.
    let n = pts.len() * 3 / 100;
    for _ in 0..n {
        pts.push([
            rng.next() * LENGTH,
            (rng.next() - 0.5) * width * 0.9,
            rng.next() * height * 0.9,
        ]);
    }
    pts.into_iter().map(to_scan).collect()
}

/// The opening point's offset from the truth: (along, left, up), m.
fn offset(p: &Placement) -> [f64; 3] {
    let d: Vec<f64> = (0..3).map(|k| p.origin_m[k] - TRUTH.origin_m[k]).collect();
    let (az, g) = (
        TRUTH.azimuth_deg.to_radians(),
        TRUTH.gradient_deg.to_radians(),
    );
    let axis = [g.cos() * az.cos(), g.cos() * az.sin(), g.sin()];
    let left = [-az.sin(), az.cos(), 0.0];
    let up = [-g.sin() * az.cos(), -g.sin() * az.sin(), g.cos()];
    let f = |a: [f64; 3]| d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
    [f(axis), f(left), f(up)]
}

fn check(kind: ShapeKind, shape: Shape, truth: &[f64], width: f64, height: f64) {
    let mut rng = Rng(42);
    let pts = scan(&shape, width, height, &mut rng);
    let f = fit_section(&pts, kind, &FitOptions::default()).unwrap();
    let o = offset(&f.placement);
    eprintln!("{kind:?}: {:?} dims {:?} ± {:?}; offset {o:?}; {} of {} inliers, scatter {:.4}, {} iterations",
        f.placement, f.dims_m, f.dims_sigma_m, f.inliers, f.points, f.scatter_m, f.iterations);
    assert!(
        o[1].abs() <= 0.01 && o[2].abs() <= 0.01,
        "origin across {o:?}"
    );
    // Along the axis the opening point is the scan's first inliers: within 5 cm.
    assert!(o[0].abs() <= 0.05, "origin along {o:?}");
    assert!((f.length_m - LENGTH).abs() <= 0.1, "length {}", f.length_m);
    assert!(
        (f.placement.azimuth_deg - TRUTH.azimuth_deg).abs() <= 0.05,
        "{:?}",
        f.placement
    );
    assert!(
        (f.placement.gradient_deg - TRUTH.gradient_deg).abs() <= 0.05,
        "{:?}",
        f.placement
    );
    for (k, (got, want)) in f.dims_m.iter().zip(truth).enumerate() {
        assert!(
            (got - want).abs() <= 0.01,
            "{} {got} against {want}",
            kind.keys()[k]
        );
    }
    assert!(f.scatter_m < 0.01, "{}", f.scatter_m);
    assert!(f.placement_sigma.left_m < 0.01 && f.dims_sigma_m.iter().all(|s| *s < 0.01));
}

#[test]
fn a_rectangular_corridor_with_clutter_is_placed_and_sized() {
    check(
        ShapeKind::Rectangle,
        Shape::Rectangle {
            width: 4.6,
            height: 3.4,
        },
        &[4.6, 3.4],
        4.6,
        3.4,
    );
}

#[test]
fn a_semicircular_arch_with_clutter_is_placed_and_sized() {
    check(
        ShapeKind::SemicircularArch,
        Shape::SemicircularArch {
            width: 4.2,
            wall_height: 1.8,
        },
        &[4.2, 1.8],
        4.2,
        3.9,
    );
}

#[test]
fn a_known_design_is_placed_from_a_placement_25_cm_and_1_degree_off() {
    let shape = Shape::Rectangle {
        width: 4.6,
        height: 3.4,
    };
    let mut rng = Rng(7);
    let pts = scan(&shape, 4.6, 3.4, &mut rng);
    let mut alignment = Alignment::straight(LENGTH).unwrap();
    alignment = Alignment::new(
        "alignment",
        &[cutmap_core::design::ElementSpec {
            gradient: TRUTH.gradient_deg.to_radians(),
            ..alignment.specs()[0]
        }],
    )
    .unwrap();
    let design = Design::new(
        alignment,
        Section::new("s", shape).unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    let start = Placement {
        origin_m: [
            TRUTH.origin_m[0] + 0.15,
            TRUTH.origin_m[1] - 0.20,
            TRUTH.origin_m[2] + 0.1,
        ],
        azimuth_deg: TRUTH.azimuth_deg - 1.0,
        gradient_deg: 0.0,
    };
    let f = fit_placement(
        &pts,
        &design,
        &start.mine_to_roadway(),
        &FitOptions::default(),
    )
    .unwrap();
    let o = offset(&f.placement);
    eprintln!("{:?} offset {o:?} σ {:?}", f.placement, f.placement_sigma);
    assert!(o[1].abs() <= 0.01 && o[2].abs() <= 0.01, "{o:?}");
    assert!((f.placement.azimuth_deg - TRUTH.azimuth_deg).abs() <= 0.05);
    // The design's points at the fitted placement lie on the scan's walls: a check of
    // the placement through the design's own station map.
    let t = f.placement.mine_to_roadway();
    let q = t.apply(Point::from_array(to_scan([10.0, 2.3, 1.5])));
    let (st, dev) = design.deviation(q);
    assert!(dev.delta.abs() < 0.01, "{st:?} {dev:?}");
}

#[test]
fn a_curved_corridor_is_fitted_with_its_radius() {
    use cutmap_core::design::ElementSpec;
    use cutmap_core::design::Station;
    let radius = 250.0;
    let alignment = Alignment::new(
        "alignment",
        &[ElementSpec {
            length_m: LENGTH,
            radius_m: Some(radius),
            gradient: 0.0,
            ..Alignment::straight(1.0).unwrap().specs()[0]
        }],
    )
    .unwrap();
    let shape = Shape::Rectangle {
        width: 4.6,
        height: 3.4,
    };
    let design = Design::new(
        alignment,
        Section::new("s", shape.clone()).unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    let t = Transform::<Roadway, cutmap_core::frames::Mine>::assume_pose(
        RotationConvention::YawPitchRoll,
        [TRUTH.azimuth_deg.to_radians(), 0.0, 0.0],
        TRUTH.origin_m,
    );
    let mut rng = Rng(3);
    let r = ring(&shape, 0.04);
    let mut pts = Vec::new();
    let mut s = 0.0;
    while s < LENGTH {
        for p in &r {
            let q = design.alignment.place(Station {
                chainage: s,
                y: p[0] + 0.005 * rng.normal(),
                z: p[1] + 0.005 * rng.normal(),
            });
            pts.push(t.apply(q).to_array());
        }
        s += 0.04;
    }
    let opts = FitOptions {
        curved: true,
        azimuth_near_deg: Some(TRUTH.azimuth_deg),
        ..FitOptions::default()
    };
    let f = fit_section(&pts, ShapeKind::Rectangle, &opts).unwrap();
    eprintln!(
        "curved: {:?} R {:?} ± {:?} dims {:?}",
        f.placement, f.radius_m, f.radius_sigma_m, f.dims_m
    );
    let got = f.radius_m.unwrap();
    assert!((got - radius).abs() <= 0.02 * radius, "radius {got}");
    assert!(
        (f.dims_m[0] - 4.6).abs() <= 0.01 && (f.dims_m[1] - 3.4).abs() <= 0.01,
        "{:?}",
        f.dims_m
    );
    // The opening point: the scan's first ring, on the truth's centreline.
    let o = f.placement.origin_m;
    let d = ((o[0] - TRUTH.origin_m[0]).powi(2) + (o[1] - TRUTH.origin_m[1]).powi(2)).sqrt();
    assert!(
        d <= 0.06 && (o[2] - TRUTH.origin_m[2]).abs() <= 0.01,
        "{o:?}"
    );
    assert!(
        (f.placement.azimuth_deg - TRUTH.azimuth_deg).abs() <= 0.1,
        "{:?}",
        f.placement
    );
    assert!(f.scatter_m < 0.01);
}

#[test]
fn a_three_centred_arch_with_clutter_is_placed_and_sized() {
    check(
        ShapeKind::ThreeCentredArch,
        Shape::ThreeCentredArch {
            width: 4.4,
            wall_height: 2.0,
            rise: 1.3,
            shoulder_radius: 0.9,
        },
        &[4.4, 2.0, 1.3, 0.9],
        4.4,
        3.3,
    );
}

#[test]
fn a_placement_a_wall_width_off_is_refused_not_fitted_to_one_wall() {
    let shape = Shape::Rectangle {
        width: 4.6,
        height: 3.4,
    };
    let mut rng = Rng(11);
    let pts = scan(&shape, 4.6, 3.4, &mut rng);
    let design = Design::new(
        Alignment::new(
            "alignment",
            &[cutmap_core::design::ElementSpec {
                gradient: TRUTH.gradient_deg.to_radians(),
                ..Alignment::straight(LENGTH).unwrap().specs()[0]
            }],
        )
        .unwrap(),
        Section::new("s", shape).unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    let az = TRUTH.azimuth_deg.to_radians();
    // 2.5 m to the left: the design's right wall lands near the scan's left wall.
    let start = Placement {
        origin_m: [
            TRUTH.origin_m[0] - 2.5 * az.sin(),
            TRUTH.origin_m[1] + 2.5 * az.cos(),
            TRUTH.origin_m[2],
        ],
        azimuth_deg: TRUTH.azimuth_deg,
        gradient_deg: 0.0,
    };
    let e = fit_placement(
        &pts,
        &design,
        &start.mine_to_roadway(),
        &FitOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("wall") || e.contains("settle"), "{e}");
}

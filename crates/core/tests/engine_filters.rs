//! Independent truth (issue 2): every filter removes exactly what it should, counted here
//! from the inputs; nothing panics on bad numbers; the working face keeps unexcavated rock
//! from being called under-excavation.

use cutmap_core::classes::CellClass;
use cutmap_core::design::{Alignment, Design, Section, Shape, Station, Tolerance};
use cutmap_core::engine::{MapConfig, Report, RoadwayMap};
use cutmap_core::filter::{BodyBox, FaceRule, ScanFilter};
use cutmap_core::frames::{Body, Cloud, Lidar, Point, Roadway, RotationConvention, Transform};
use cutmap_core::raster::CellSize;

struct Lcg(u64);
impl Lcg {
    fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

fn design(length: f64) -> Design {
    Design::new(
        Alignment::straight(length).unwrap(),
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

fn cfg(face: FaceRule, min_hits: u32) -> MapConfig {
    MapConfig {
        min_hits,
        filter: ScanFilter {
            face,
            ..ScanFilter::default()
        },
        ..MapConfig::default()
    }
}

fn cell() -> CellSize {
    CellSize::cube(0.10).unwrap()
}

/// The design surface, exactly on the outline, every 2 cm from s0 to s1 (roadway frame).
fn surface(d: &Design, s0: f64, s1: f64) -> Vec<[f64; 3]> {
    let o = d.section.outline();
    let nu = (o.length() / 0.02).floor() as usize;
    let ns = ((s1 - s0) / 0.02).round() as usize;
    let mut v = Vec::with_capacity(ns * nu);
    for a in 0..ns {
        let s = s0 + (a as f64 + 0.25) * 0.02;
        for b in 0..nu {
            let [y, z] = o.point_at((b as f64 + 0.25) * 0.02);
            v.push(d.alignment.place(Station { chainage: s, y, z }).to_array());
        }
    }
    v
}

fn body_to_roadway() -> Transform<Body, Roadway> {
    Transform::assume_pose(RotationConvention::YawPitchRoll, [0.0; 3], [2.0, 0.0, 0.0])
}
fn lidar_to_body() -> Transform<Lidar, Body> {
    Transform::assume_pose(RotationConvention::PaperXyz, [0.0; 3], [1.5, 0.0, 1.8])
}

/// Roadway points → lidar frame of the chain above.
fn to_lidar(pts: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let back = lidar_to_body().then(&body_to_roadway()).inverse();
    pts.iter()
        .map(|p| back.apply(Point::<Roadway>::from_array(*p)).to_array())
        .collect()
}

#[test]
fn body_mask_removes_exactly_the_points_inside() {
    let d = design(12.0);
    let mut rng = Lcg(7);
    // The machine: a box in the body frame from x 0..4, y −1.2..1.2, z 0.05..1.6 (clear of
    // the floor; the body origin is at roadway x = 2), and a second box for the boom.
    let boxes = vec![
        BodyBox {
            name: "chassis".into(),
            min: [0.0, -1.2, 0.05],
            max: [4.0, 1.2, 1.6],
        },
        BodyBox {
            name: "boom".into(),
            min: [4.0, -0.4, 1.0],
            max: [6.0, 0.4, 2.2],
        },
    ];
    let walls = surface(&d, 1.0, 11.0);
    // Machine points: 1,234 random points inside the boxes, plus 500 just outside them.
    let mut machine_body = Vec::new();
    for i in 0..1234 {
        let b = &boxes[i % 2];
        machine_body.push([
            rng.range(b.min[0], b.max[0]),
            rng.range(b.min[1], b.max[1]),
            rng.range(b.min[2], b.max[2]),
        ]);
    }
    let mut near_body = Vec::new();
    for _ in 0..500 {
        // 5 cm above the chassis roof (and not in the boom box: x < 4).
        near_body.push([rng.range(0.1, 3.9), rng.range(-1.1, 1.1), 1.65]);
    }
    // Independent count: how many of all points fall in some box, in the body frame.
    let b2r = body_to_roadway();
    let r2b = b2r.inverse();
    let wall_body: Vec<[f64; 3]> = walls
        .iter()
        .map(|p| r2b.apply(Point::<Roadway>::from_array(*p)).to_array())
        .collect();
    let inside = |p: &[f64; 3]| {
        boxes
            .iter()
            .any(|b| (0..3).all(|k| p[k] >= b.min[k] && p[k] <= b.max[k]))
    };
    let walls_in_box = wall_body.iter().filter(|p| inside(p)).count();
    assert_eq!(
        walls_in_box, 0,
        "test set-up: the boxes must not touch the walls"
    );
    assert!(machine_body.iter().all(inside) && !near_body.iter().any(inside));

    let mut all_roadway = walls.clone();
    for p in machine_body.iter().chain(&near_body) {
        all_roadway.push(b2r.apply(Point::<Body>::from_array(*p)).to_array());
    }
    let mut c = cfg(FaceRule::None, 1);
    c.filter.body_mask = boxes;
    // The walls are sampled everywhere, also behind the chassis where no lidar on it
    // could see them: only the inside is tested here (the shadow: tests/body_shadow.rs).
    c.filter.body_shadow = false;
    c.filter.min_range_m = 0.0; // some points above the chassis are within 0.3 m of the lidar
    let mut det = RoadwayMap::new(&d, cell(), c).unwrap();
    let s = det.add_lidar_scan(
        &Cloud::assume_frame(to_lidar(&all_roadway)),
        &lidar_to_body(),
        &body_to_roadway(),
    );
    assert_eq!(s.removed.body_mask, 1234);
    assert_eq!(s.removed.out_of_range, 0);
    assert_eq!(s.points, all_roadway.len() as u64);
    assert_eq!(s.points_in_raster, (walls.len() + 500) as u64);
    let r = det.report();
    assert_eq!(r.removed.body_mask, 1234);
    // The 500 points above the chassis are in the opening: under-excavation cells.
    assert!(r.cells.under > 0);
    // Without the near-body points, the walls alone are all within.
    let mut c = cfg(FaceRule::None, 1);
    c.filter.body_mask = det.config().filter.body_mask.clone();
    c.filter.body_shadow = false;
    let mut det = RoadwayMap::new(&d, cell(), c).unwrap();
    let mut pts = walls.clone();
    pts.extend(
        machine_body
            .iter()
            .map(|p| b2r.apply(Point::<Body>::from_array(*p)).to_array()),
    );
    det.add_lidar_scan(
        &Cloud::assume_frame(to_lidar(&pts)),
        &lidar_to_body(),
        &body_to_roadway(),
    );
    let r = det.report();
    assert_eq!(
        (r.cells.under, r.cells.over, r.removed.body_mask),
        (0, 0, 1234),
        "{:?}",
        r.cells
    );
}

#[test]
fn range_limits_remove_exactly_near_and_far_returns() {
    let d = design(40.0);
    let walls = surface(&d, 0.0, 40.0);
    let lidar = to_lidar(&walls);
    let (lo, hi) = (2.0, 20.0);
    let want = lidar
        .iter()
        .filter(|p| {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            r < lo || r > hi
        })
        .count() as u64;
    assert!(want > 1000);
    let mut c = cfg(FaceRule::None, 1);
    c.filter.min_range_m = lo;
    c.filter.max_range_m = hi;
    let mut det = RoadwayMap::new(&d, cell(), c).unwrap();
    let s = det.add_lidar_scan(
        &Cloud::assume_frame(lidar.clone()),
        &lidar_to_body(),
        &body_to_roadway(),
    );
    assert_eq!(s.removed.out_of_range, want);
    assert_eq!(s.points_in_raster, lidar.len() as u64 - want);
    // Same on a roadway-frame scan with the scanner position given.
    let origin = lidar_to_body()
        .then(&body_to_roadway())
        .apply(Point::new(0.0, 0.0, 0.0));
    let mut c = cfg(FaceRule::None, 1);
    c.filter.min_range_m = lo;
    c.filter.max_range_m = hi;
    let mut det = RoadwayMap::new(&d, cell(), c).unwrap();
    let s = det.add_roadway_scan(&Cloud::assume_frame(walls.clone()), Some(origin));
    // Distances in the two frames agree to rounding; allow a point or two on the edge.
    assert!(
        (s.removed.out_of_range as i64 - want as i64).abs() <= 2,
        "{} vs {want}",
        s.removed.out_of_range
    );
}

#[test]
fn non_finite_points_are_counted_never_panic() {
    let d = design(10.0);
    let mut pts = surface(&d, 1.0, 3.0);
    let good = pts.len();
    let bad = [
        [f64::NAN, 0.0, 1.0],
        [1.0, f64::INFINITY, 1.0],
        [1.0, 0.0, f64::NEG_INFINITY],
        [f64::NAN, f64::NAN, f64::NAN],
        [f64::MAX, f64::MAX, f64::MAX], // finite but absurd: outside the raster
        [-f64::MAX, 0.0, 0.0],
    ];
    pts.extend_from_slice(&bad);
    let mut det = RoadwayMap::new(&d, cell(), cfg(FaceRule::None, 1)).unwrap();
    let s = det.add_roadway_scan(&Cloud::assume_frame(pts.clone()), None);
    assert_eq!(s.removed.non_finite, 4);
    assert_eq!(s.removed.outside_raster, 2);
    assert_eq!(s.points_in_raster, good as u64);
    // Lidar frame too (NaN before the transform, so it cannot poison other points).
    let mut det = RoadwayMap::new(&d, cell(), cfg(FaceRule::Auto, 1)).unwrap();
    let s = det.add_lidar_scan(
        &Cloud::assume_frame(to_lidar(&pts)),
        &lidar_to_body(),
        &body_to_roadway(),
    );
    assert_eq!(s.removed.non_finite, 4);
    assert_eq!(
        s.points_in_raster + s.removed.outside_raster + s.removed.out_of_range,
        good as u64 + 2
    );
    let r = det.report();
    assert_report_finite(&r);
    assert_eq!(r.cells.under + r.cells.over, 0, "{:?}", r.cells);
}

#[test]
fn points_far_outside_the_roadway_are_outside_raster() {
    let d = design(10.0);
    let mut pts = surface(&d, 1.0, 3.0);
    let n = pts.len();
    let outside = [
        [5.0, 30.0, 1.0],  // 27.5 m beyond the left wall (margin 1 m)
        [5.0, -4.0, 1.0],  // 1.5 m beyond the right wall
        [5.0, 0.0, -2.0],  // 2 m below the floor
        [5.0, 0.0, 6.0],   // 2.5 m above the roof
        [-3.0, 0.0, 1.0],  // before the opening point
        [10.5, 0.0, 1.0],  // beyond the design end
        [1.0e7, 0.0, 0.0], // far away
    ];
    pts.extend_from_slice(&outside);
    // Just inside the margin: kept.
    pts.push([5.0, 3.4, 1.0]);
    let mut det = RoadwayMap::new(&d, cell(), cfg(FaceRule::None, 1)).unwrap();
    let s = det.add_roadway_scan(&Cloud::assume_frame(pts), None);
    assert_eq!(s.removed.outside_raster, outside.len() as u64);
    assert_eq!(s.points_in_raster, n as u64 + 1);
    let r = det.report();
    assert_eq!(r.removed.outside_raster, outside.len() as u64);
    assert_eq!(
        r.cells.over, 1,
        "the point 0.9 m beyond the left wall is over-break"
    );
}

/// Every number of the report is finite (what serde_json would write as null is NaN).
fn assert_report_finite(r: &Report) {
    let v = &r.volume_m3;
    let mut nums = vec![
        r.data_reduction,
        r.evaluated_length_m,
        v.under,
        v.over,
        v.under_beyond_tolerance,
        v.over_beyond_tolerance,
        v.under_per_m,
        v.over_per_m,
        r.cell_size_m.along,
    ];
    for s in &r.sections {
        nums.extend([
            s.chainage_from_m,
            s.chainage_to_m,
            s.design_area_m2,
            s.under_area_m2,
            s.over_area_m2,
            s.max_over.deviation_m,
            s.max_under.deviation_m,
            s.coverage,
        ]);
        // Absent below the design's coverage; when present, finite.
        nums.extend(s.as_built_area_m2);
        nums.extend(s.deviation_percent);
    }
    for (i, x) in nums.iter().enumerate() {
        assert!(x.is_finite(), "number {i} is {x}");
    }
}

#[test]
fn empty_cloud_gives_a_zero_report() {
    let d = design(10.0);
    for face in [FaceRule::None, FaceRule::Auto, FaceRule::Given(5.0)] {
        let mut det = RoadwayMap::new(&d, cell(), cfg(face, 2)).unwrap();
        let r0 = det.report(); // no scan at all
        let s = det.add_roadway_scan(&Cloud::assume_frame(Vec::new()), None);
        assert_eq!((s.points, s.points_in_raster), (0, 0));
        let s = det.add_lidar_scan(
            &Cloud::assume_frame(Vec::new()),
            &lidar_to_body(),
            &body_to_roadway(),
        );
        assert_eq!((s.points, s.points_in_raster), (0, 0));
        let r = det.report();
        for r in [&r0, &r] {
            assert_eq!(r.points_in, 0);
            assert_eq!(r.points_mapped, 0);
            assert_eq!(r.occupied_cells, 0);
            assert_eq!(r.data_reduction, 0.0);
            assert_eq!(
                (
                    r.cells.under,
                    r.cells.over,
                    r.cells.within,
                    r.cells.not_excavated
                ),
                (0, 0, 0, 0)
            );
            assert_eq!(r.volume_m3.under, 0.0);
            assert_eq!(r.volume_m3.over, 0.0);
            assert_eq!(r.removed.isolated, 0);
            assert!(r.sections.is_empty());
            assert_report_finite(r);
        }
    }
}

#[test]
fn isolated_return_filter() {
    let d = design(10.0);
    let mut pts = surface(&d, 0.0, 10.0);
    // One lone return in the middle of the opening (dust): chainage 5.05, y 0.05, z 1.55.
    pts.push([5.05, 0.05, 1.55]);
    let lone = (50, 0, 15);
    for min_hits in [1, 2] {
        let mut det = RoadwayMap::new(&d, cell(), cfg(FaceRule::None, min_hits)).unwrap();
        det.add_roadway_scan(&Cloud::assume_frame(pts.clone()), None);
        let r = det.report();
        let cells = det.classified_cells();
        let has_lone = cells.iter().any(|c| (c.key.i, c.key.j, c.key.k) == lone);
        if min_hits == 1 {
            assert_eq!(r.cells.under, 1, "{:?}", r.cells);
            let c = cells
                .iter()
                .find(|c| (c.key.i, c.key.j, c.key.k) == lone)
                .unwrap();
            assert_eq!(c.class, CellClass::Under);
            assert_eq!(c.points, 1);
            assert_eq!(r.removed.isolated, 0);
        } else {
            assert_eq!(r.cells.under, 0, "{:?}", r.cells);
            assert!(!has_lone);
            assert!(r.removed.isolated >= 1);
            // Nothing but lone points went: every counted cell has ≥ 2 hits, and the
            // mapped + isolated points are all the points.
            assert!(cells.iter().all(|c| c.points >= 2));
            assert_eq!(r.points_mapped + r.removed.isolated, pts.len() as u64);
        }
    }
}

/// Rock ahead of the working face: a given face at 6 m; residual rock (a hump 0.5 m
/// inside the left wall) at 3–4 m and at 7–8 m, and the face itself at 9 m.
#[test]
fn given_face_rock_beyond_is_not_excavated_never_under() {
    let d = design(12.0);
    let mut pts = surface(&d, 0.0, 9.0);
    let hump = |s0: f64, pts: &mut Vec<[f64; 3]>| {
        for a in 0..50 {
            for b in 0..50 {
                pts.push([s0 + 0.005 + a as f64 * 0.02, 2.0, 1.005 + b as f64 * 0.02]);
            }
        }
    };
    hump(3.0, &mut pts);
    hump(7.0, &mut pts);
    // The face: a plane at s = 9.01 across the whole section.
    for a in 0..250 {
        for b in 0..175 {
            pts.push([9.01, -2.49 + a as f64 * 0.02, 0.01 + b as f64 * 0.02]);
        }
    }
    let face = 6.0;
    let setback = ScanFilter::default().face_setback_m;
    let mut det = RoadwayMap::new(&d, cell(), cfg(FaceRule::Given(face), 1)).unwrap();
    det.add_roadway_scan(&Cloud::assume_frame(pts), None);
    let r = det.report();
    assert_eq!(r.face_chainage_m, Some(face));
    for c in det.classified_cells() {
        let s = c.centre.chainage;
        if s >= face - setback {
            assert_eq!(c.class, CellClass::NotExcavated, "{c:?}");
        } else {
            assert_ne!(c.class, CellClass::NotExcavated, "{c:?}");
        }
        if c.class == CellClass::Under {
            assert!(
                (3.0..4.0).contains(&s) && c.centre.y > 1.9 && c.centre.y < 2.1,
                "{c:?}"
            );
        }
    }
    // The 3–4 m hump: 10 slices × 10 rows (y = 2.0 is a cell boundary: one or two layers).
    assert!(
        r.cells.under >= 100 && r.cells.under <= 200,
        "{:?}",
        r.cells
    );
    assert!(r.cells.not_excavated > 0);
    // No volume is measured beyond the face.
    assert!(
        r.evaluated_length_m <= face - setback + 1e-9,
        "{}",
        r.evaluated_length_m
    );
}

#[test]
fn auto_face_is_found_at_a_planar_face() {
    let d = design(20.0);
    let mut pts = surface(&d, 0.0, 8.0);
    let mut rng = Lcg(3);
    // A planar face at chainage 8 m (±1 cm roughness) over the whole section, 2 cm grid.
    let face = 8.0;
    for a in 0..250 {
        for b in 0..175 {
            let s = face + rng.range(-0.01, 0.01);
            pts.push([s, -2.49 + a as f64 * 0.02, 0.01 + b as f64 * 0.02]);
        }
    }
    let c = cfg(FaceRule::Auto, 1);
    let setback = c.filter.face_setback_m;
    let mut det = RoadwayMap::new(&d, cell(), c).unwrap();
    let s = det.add_roadway_scan(&Cloud::assume_frame(pts), None);
    let found = s.face_chainage_m.expect("a face must be found");
    eprintln!("auto face found at {found} m (true face {face} m)");
    assert!(
        (found - face).abs() <= 0.10 + setback,
        "face found at {found}, is at {face}"
    );
    // The face itself (all drivable-zone cells) is never under-excavation.
    let r = det.report();
    assert_eq!(r.cells.under, 0, "{:?}", r.cells);
    assert!(r.cells.not_excavated > 0);
    // Without the face rule the same face is a wall of residual rock.
    let mut det = RoadwayMap::new(&d, cell(), cfg(FaceRule::None, 1)).unwrap();
    let mut pts = surface(&d, 0.0, 8.0);
    pts.push([face, 0.05, 1.55]);
    det.add_roadway_scan(&Cloud::assume_frame(pts), None);
    assert_eq!(det.report().cells.under, 1);
}

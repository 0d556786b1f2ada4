//! `cutmap compare`'s measure in the twin (issue 18): the paper rig's roadway scanned
//! twice, the second time with a 5 cm layer (shotcrete) sprayed on part of the right
//! wall and fresh range noise; the comparison of the two maps recovers the layer's
//! thickness within 5 mm and its area within 5 %, and finds nothing elsewhere.
//!
//! Both scan sets are registered with the same measured poses: the comparison measures
//! the surface, and a misregistration between the two would show as change (see
//! docs/compare.md).

use cutmap_core::compare::compare;
use cutmap_core::engine::RoadwayMap;
use cutmap_core::raster::CellSize;
use cutmap_sim::{Hump, Scanner, Scenario, SimRun};

/// The layer: 5 cm thick, flat, 2 cm edges, 2.6 m along × 2.4 m of the right wall's
/// 3.2 m (over the wall's hump at 8.6 m too: a layer follows the rock).
fn layer() -> Hump {
    Hump {
        chainage_m: 8.0,
        u_m: 11.0,
        length_m: 2.6,
        width_m: 2.4,
        height_m: 0.05,
        ramp_m: 0.02,
    }
}

fn map(sc: &Scenario, run: &SimRun) -> RoadwayMap {
    let mut m = RoadwayMap::new(
        &sc.design,
        CellSize::cube(0.05).unwrap(),
        sc.detect_config(),
    )
    .unwrap();
    for s in &run.scans {
        m.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
    }
    m
}

#[test]
fn a_sprayed_layer_is_measured_in_thickness_and_area() {
    let before = Scenario::paper_rig().unwrap();
    let mut after = before.clone();
    after.as_built.humps.push(layer());
    // Fresh range noise for the second survey.
    if let Scanner::TwoAxis(s) = &mut after.scanner {
        s.seed ^= 0xA5A5_0001;
    }
    let (ra, rb) = (before.run().unwrap(), after.run().unwrap());
    assert_ne!(
        ra.scans[0].cloud.as_slice()[100],
        rb.scans[0].cloud.as_slice()[100],
        "the noise differs"
    );
    let (ma, mb) = (map(&before, &ra), map(&after, &rb));
    let threshold = 0.025;
    let c = compare(&ma, &mb, threshold, 1.0).unwrap();
    let t = c.total;
    // The truth: the rectangle where the layer is at least half its thickness.
    let half = layer().footprint_deeper_than(threshold).unwrap();
    let area = (half.s_max_m - half.s_min_m) * (half.u_max_m - half.u_min_m);
    // Every column of that rectangle must have been compared, or the test is not
    // measuring what it says.
    let e = 0.05;
    let inside = |x: &cutmap_core::compare::ColumnChange| {
        x.chainage_m > half.s_min_m + e
            && x.chainage_m < half.s_max_m - e
            && x.u_m > half.u_min_m + e
            && x.u_m < half.u_max_m - e
    };
    let seen: f64 = c
        .columns
        .iter()
        .filter(|x| inside(x))
        .map(|x| x.area_m2)
        .sum();
    let inner = (half.s_max_m - half.s_min_m - 2.0 * e) * (half.u_max_m - half.u_min_m - 2.0 * e);
    assert!(
        seen > 0.95 * inner,
        "the scans see the layer: {seen:.2} of {inner:.2} m²"
    );
    let thick = t.mean_inward_m.unwrap();
    eprintln!(
        "layer: {:.4} m over {:.3} m² (truth 0.05 m over {area:.3} m²); outward {:.3} m²; {} columns compared",
        thick, t.inward_area_m2, t.outward_area_m2, t.columns_compared
    );
    assert!((thick - 0.05).abs() <= 0.005, "thickness {thick}");
    assert!(
        (t.inward_area_m2 - area).abs() <= 0.05 * area,
        "area {} against {area}",
        t.inward_area_m2
    );
    // Outward changes: mixed returns at the machine's edges land elsewhere in each
    // survey (the twin's returns since issue 17) and move a few columns' surfaces.
    assert!(t.outward_area_m2 <= 0.02 * area, "{t:?}");
    // The change is where the layer is. Elsewhere a few columns change by the noise's
    // choice of cells on the steep flanks of the other defects (a 25 cm hump rises over
    // 20 cm: 6 cm across one column), and by mixed returns at the machine's edges.
    let near_layer = |x: &cutmap_core::compare::ColumnChange| {
        x.chainage_m > half.s_min_m - 0.15
            && x.chainage_m < half.s_max_m + 0.15
            && x.u_m > half.u_min_m - 0.15
            && x.u_m < half.u_max_m + 0.15
    };
    let far: Vec<_> = c
        .columns
        .iter()
        .filter(|x| x.change_m.abs() >= threshold && !near_layer(x))
        .collect();
    let far_area: f64 = far.iter().map(|x| x.area_m2).sum();
    let outline_length = before.design.section.outline().length();
    let on_defects = |x: &cutmap_core::compare::ColumnChange| {
        before
            .as_built
            .humps
            .iter()
            .map(|h| h.footprint())
            .chain(before.as_built.pockets.iter().map(|p| p.footprint()))
            .any(|f| f.grown(0.1).contains(x.chainage_m, x.u_m, outline_length))
    };
    let plain: f64 = far
        .iter()
        .filter(|x| !on_defects(x))
        .map(|x| x.area_m2)
        .sum();
    eprintln!(
        "changed away from the layer: {} columns, {far_area:.3} m² ({plain:.3} m² off the defects)",
        far.len()
    );
    assert!(
        far_area <= 0.05 * area,
        "{far_area} m² changed away from the layer"
    );
    // On plain surfaces: columns of few points at grazing incidence, where the twin's
    // range noise grows to 2–4 cm (σ / cos θ), pass the threshold now and then — at
    // most half a percent of the compared surface.
    assert!(
        plain <= 0.005 * t.area_compared_m2,
        "{plain} m² changed on plain surfaces: {far:#?}"
    );
    // Per section: each 1 m window over the layer holds its share of it (its length
    // over the layer × the layer's width, within 15 %), the others the noise only.
    for s in &c.sections {
        let along =
            (s.chainage_to_m.min(half.s_max_m) - s.chainage_from_m.max(half.s_min_m)).max(0.0);
        let share = along * (half.u_max_m - half.u_min_m);
        if share > 0.5 {
            assert!(
                (s.inward_area_m2 - share).abs() <= 0.15 * share,
                "{s:?}: {share}"
            );
        } else if share == 0.0 {
            assert!(s.inward_area_m2 <= 0.05, "{s:?}");
        }
    }
    // The same map against itself: nothing changed.
    let same = compare(&ma, &ma, threshold, 1.0).unwrap();
    assert_eq!(same.total.inward_area_m2 + same.total.outward_area_m2, 0.0);
    assert_eq!(same.total.max_change_m, Some(0.0));
}

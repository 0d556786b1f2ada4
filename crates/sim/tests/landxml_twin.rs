//! The twin on a LandXML design (issue #18): the example roadway of
//! `examples/designs/landxml.toml` — line, clothoid, arc R 30 m, clothoid, line, with a
//! crest curve — cut exactly to the design and scanned by the paper's two-axis scanner
//! from three stops through the clothoid and the arc, is all within tolerance; the
//! report's sections carry the file's stations through its equation.

use std::path::Path;

use cutmap_core::engine::RoadwayMap;
use cutmap_core::raster::CellSize;
use cutmap_sim::{Advance, AsBuiltSpec, Scanner, Scenario, TwoAxisScanner};

#[test]
fn perfect_landxml_roadway_scanned_in_the_twin_is_all_within_tolerance() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = cutmap_io::config::load_design(&root.join("examples/designs/landxml.toml")).unwrap();
    let mut sc = Scenario::paper_rig().unwrap();
    sc.design = cfg.design.clone();
    // Field from h ≈ 20 m (the first clothoid) to 66 m, the face at 62 m in the second
    // clothoid; stops at 46, 50, 54 m on the arc (the head reaches 6.45 m ahead).
    sc.as_built = AsBuiltSpec::perfect(20.0, 62.0, 66.0);
    sc.advance = Advance {
        start_chainage_m: 46.0,
        step_m: 4.0,
        scans: 3,
        pose_noise_m: 0.0,
        pose_noise_deg: 0.0,
        seed: 18,
    };
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        range_noise_m: 0.01,
        ..TwoAxisScanner::paper_rig()
    });
    let run = sc.run().unwrap();
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for s in &run.scans {
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.true_pose);
    }
    let r = det.report();
    assert_eq!(r.cells.under, 0, "{:?}", r.cells);
    assert_eq!(r.cells.over, 0, "{:?}", r.cells);
    assert!(r.cells.within > 3000, "{:?}", r.cells);
    // The sections' chainages map to the file's stations: 1000 + h before internal
    // station 1060, 1055 + (h − 60) after it.
    let a = &sc.design.alignment;
    let mut seen_after = false;
    for w in &r.sections {
        let h = a.horizontal_at(w.chainage_from_m);
        let st = a.file_station(w.chainage_from_m);
        let want = if h < 60.0 {
            1000.0 + h
        } else {
            1055.0 + (h - 60.0)
        };
        assert!(
            (st - want).abs() < 1e-9,
            "{} m: {st} vs {want}",
            w.chainage_from_m
        );
        seen_after |= h > 60.0;
        // The chainage is the 3D length: longer than the horizontal distance on grades.
        assert!(w.chainage_from_m >= h);
    }
    assert!(seen_after, "no section past the station equation");
}

/// The same scan with a 25 cm hump on the left wall on the arc: it is found there, and
/// only there (the geometry is not "within" whatever the rock does).
#[test]
fn a_hump_on_the_curved_wall_is_found_where_placed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = cutmap_io::config::load_design(&root.join("examples/designs/landxml.toml")).unwrap();
    let mut sc = Scenario::paper_rig().unwrap();
    sc.design = cfg.design.clone();
    let mut spec = AsBuiltSpec::perfect(20.0, 62.0, 66.0);
    // Outline coordinate: left floor 0–2.25 m, left wall 2.25–4.05 m.
    spec.humps.push(cutmap_sim::Hump {
        chainage_m: 51.0,
        u_m: 3.15,
        length_m: 1.2,
        width_m: 1.0,
        height_m: 0.25,
        ramp_m: 0.2,
    });
    sc.as_built = spec;
    sc.advance = Advance {
        start_chainage_m: 46.0,
        step_m: 4.0,
        scans: 2,
        pose_noise_m: 0.0,
        pose_noise_deg: 0.0,
        seed: 18,
    };
    let run = sc.run().unwrap();
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for s in &run.scans {
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.true_pose);
    }
    let r = det.report();
    eprintln!("{:?}", r.cells);
    assert!(r.cells.under >= 20, "{:?}", r.cells);
    assert_eq!(r.cells.over, 0, "{:?}", r.cells);
    for w in &r.sections {
        if w.cells_under > 0 {
            assert!(
                w.chainage_to_m > 50.4 && w.chainage_from_m < 51.6,
                "{} – {} m",
                w.chainage_from_m,
                w.chainage_to_m
            );
        }
    }
    // The worst under-excavation is on the left wall, within the hump's flat top.
    let m = &r
        .sections
        .iter()
        .max_by(|a, b| {
            a.max_under
                .deviation_m
                .abs()
                .total_cmp(&b.max_under.deviation_m.abs())
        })
        .unwrap()
        .max_under;
    assert!(
        m.y_m > 2.0 && (m.z_m - 0.9).abs() < 0.6 && (m.chainage_m - 51.0).abs() < 0.6,
        "{m:?}"
    );
}

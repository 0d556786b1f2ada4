//! Scans run through the map engine: a perfect roadway is all within tolerance, and
//! every placed hump (and pocket) is found where it was placed, and nothing else.

use cutmap_core::classes::CellClass;
use cutmap_core::engine::RoadwayMap;
use cutmap_core::frames::{Cloud, Lidar, Point};
use cutmap_core::raster::CellSize;
use cutmap_sim::{AsBuiltSpec, HitKind, Scanner, Scenario, SimScan, TwoAxisScanner};

/// The scan without its mixed returns (the twin labels them), in cloud order, and the
/// kinds of the points kept.
fn unmixed(s: &SimScan) -> (Cloud<Lidar>, Vec<HitKind>) {
    let keep: Vec<usize> = (0..s.mixed.len()).filter(|&i| !s.mixed[i]).collect();
    (
        Cloud::assume_frame(keep.iter().map(|&i| s.cloud.as_slice()[i]).collect()),
        keep.iter().map(|&i| s.kinds[i]).collect(),
    )
}

/// A perfect roadway with 1 cm noise is all within tolerance, mixed returns or not: the
/// mixed returns at the machine's edges hang in the body's shadow and are dropped with
/// it (`docs/filters.md`). What can still make an under cell is a return off the body's
/// near side whose noise puts it in front of the body by more than the mask's margin
/// (5 σ0: 5 cm for this test's doubled noise): those are counted here from the twin's own
/// true ranges and bounded, and every under cell is at the body's surface.
#[test]
fn perfect_roadway_is_all_within_tolerance() {
    let mut sc = Scenario::paper_rig().unwrap();
    sc.as_built = AsBuiltSpec::perfect(0.0, 13.5, 16.0);
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        range_noise_m: 0.01,
        ..TwoAxisScanner::paper_rig()
    });
    let run = sc.run().unwrap();
    let map = || RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config());
    let (mut det, mut all) = (map().unwrap(), map().unwrap());
    let mut clean = Vec::new();
    for s in &run.scans {
        // 46,104 rays, all but the 0.3 % dropouts return.
        assert_eq!(s.rays, 46_104);
        let lost = 1.0 - s.cloud.len() as f64 / s.rays as f64;
        assert!((lost - 0.003).abs() < 0.0015, "{lost}");
        let (cloud, kinds) = unmixed(s);
        det.add_lidar_scan(&cloud, &sc.machine.mount, &s.true_pose);
        all.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.true_pose);
        clean.push((cloud, kinds));
    }
    let r = det.report();
    let with_mixed = all.report();
    let mixed: usize = run
        .scans
        .iter()
        .map(|s| s.mixed.iter().filter(|m| **m).count())
        .sum();
    assert!(
        mixed > 0,
        "the paper rig's beam mixes at the machine's edges"
    );
    // The mixed returns add no under cell and no over cell.
    assert_eq!(
        with_mixed.cells.under, r.cells.under,
        "{:?}",
        with_mixed.cells
    );
    assert_eq!(r.cells.over, 0, "{:?}", r.cells);
    assert_eq!(with_mixed.cells.over, 0, "{:?}", with_mixed.cells);
    assert!(r.cells.within > 3000, "{:?}", r.cells);
    assert!(with_mixed.removed.body_shadow > r.removed.body_shadow);

    // The body's returns, from the twin's truth: inside the grown boxes, behind their own
    // surface (positive range error: the ray crossed the body, so they are its shadow),
    // or in front of the boxes by more than the margin.
    let mask = sc.machine.mask(sc.mask_margin_m());
    let (mut inside, mut body, mut behind, mut in_front) = (0u64, 0u64, 0u64, 0u64);
    for s in &run.scans {
        for (k, p) in s.cloud.as_slice().iter().enumerate() {
            if s.mixed[k] {
                continue;
            }
            let b = sc.machine.mount.apply(Point::from_array(*p)).to_array();
            let is_in = mask.iter().any(|m| m.contains(b));
            inside += is_in as u64;
            if s.kinds[k] == HitKind::Body {
                body += 1;
                let range = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                if !is_in && range > s.true_range_m[k] {
                    behind += 1;
                } else if !is_in {
                    in_front += 1;
                }
            }
        }
    }
    assert!(body > 10_000, "{body}");
    assert_eq!(r.removed.body_mask, inside);
    assert!(
        r.removed.body_shadow >= behind,
        "{} < {behind}",
        r.removed.body_shadow
    );
    // 80 of 27,457 (0.3 %) on this seed.
    assert!(
        in_front * 200 < body,
        "{in_front} of {body} body returns in front of the mask"
    );
    // Those few make the only under cells, at the body's surface: within a cell of a box
    // of the body where some scan saw it.
    assert!(r.cells.under <= in_front, "{:?}", r.cells);
    for c in det.classified_cells() {
        if c.class != CellClass::Under {
            continue;
        }
        let at_body = run.scans.iter().any(|s| {
            let b = s.true_pose.inverse().apply(c.centre_roadway).to_array();
            sc.machine
                .body
                .iter()
                .any(|m| (0..3).all(|a| b[a] >= m.min[a] - 0.1 && b[a] <= m.max[a] + 0.1))
        });
        assert!(
            at_body,
            "under cell {:?} is not at the machine's body",
            c.centre_roadway
        );
    }
}

#[test]
fn paper_rig_humps_are_found_where_placed_and_nothing_else() {
    let sc = Scenario::paper_rig().unwrap();
    let run = sc.run().unwrap();
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for s in &run.scans {
        assert_eq!(s.rays, 46_104, "one scan = the paper's 46,104 rays");
        let lost = 1.0 - s.cloud.len() as f64 / s.rays as f64;
        assert!((lost - 0.003).abs() < 0.0015, "dropouts {lost}");
        // The map is given what the positioning system measured.
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
    }
    let r = det.report();
    let outline = sc.design.section.outline();
    let l = outline.length();
    // A cell centre is at most half a cell diagonal from its points: grow footprints.
    let grow = 0.1 * 3f64.sqrt() / 2.0 + 0.02;
    let mut per_hump = vec![0; sc.as_built.humps.len()];
    let mut per_pocket = vec![0; sc.as_built.pockets.len()];
    let cells = det.classified_cells();
    for c in &cells {
        let u = outline.deviation([c.centre.y, c.centre.z]).u;
        let s = c.centre.chainage;
        match c.class {
            CellClass::Under => {
                let i = sc
                    .as_built
                    .humps
                    .iter()
                    .position(|h| h.footprint().grown(grow).contains(s, u, l))
                    .unwrap_or_else(|| panic!("under cell at s {s:.2} u {u:.2} is on no hump"));
                per_hump[i] += 1;
            }
            CellClass::Over => {
                let i = sc
                    .as_built
                    .pockets
                    .iter()
                    .position(|h| h.footprint().grown(grow).contains(s, u, l))
                    .unwrap_or_else(|| panic!("over cell at s {s:.2} u {u:.2} is on no pocket"));
                per_pocket[i] += 1;
            }
            _ => {}
        }
    }
    eprintln!(
        "under per hump {per_hump:?}, over per pocket {per_pocket:?}, cells {:?}, occupied {}",
        r.cells, r.occupied_cells
    );
    for (i, n) in per_hump.iter().enumerate() {
        assert!(*n >= 20, "hump {i}: only {n} under cells ({per_hump:?})");
    }
    for (i, n) in per_pocket.iter().enumerate() {
        assert!(*n >= 10, "pocket {i}: only {n} over cells ({per_pocket:?})");
    }
    // And the core of every hump (deeper than tolerance + margin) that was seen is under.
    let mut checked = 0;
    for (i, h) in sc.as_built.humps.iter().enumerate() {
        let core = h.footprint_deeper_than(0.16).unwrap();
        let seen_core = cells.iter().filter(|c| {
            let u = outline.deviation([c.centre.y, c.centre.z]).u;
            core.contains(c.centre.chainage, u, l) && c.class != CellClass::NotExcavated
        });
        for c in seen_core {
            if c.mean_delta_m > -0.12 {
                continue; // a cell at the hump's surface behind the top (shadow side)
            }
            checked += 1;
            assert_eq!(
                c.class,
                CellClass::Under,
                "hump {i} core cell {:?}",
                c.centre
            );
        }
    }
    assert!(checked >= 20, "only {checked} hump core cells checked");
    assert!(
        r.occupied_cells > 2000 && r.occupied_cells < 20_000,
        "{}",
        r.occupied_cells
    );
    // Ground truth: every body return lies in the (grown) mask boxes.
    let mask = sc.machine.mask(sc.mask_margin_m());
    for s in &run.scans {
        // (A mixed return of a body ray lies between the body and the rock behind it by
        // design: returns.rs tests those.)
        for ((p, k), mixed) in s.cloud.iter().zip(&s.kinds).zip(&s.mixed) {
            if *k == HitKind::Body && !mixed {
                let b = sc.machine.mount.apply(p).to_array();
                assert!(mask.iter().any(|m| m.contains(b)), "{b:?}");
            }
        }
    }
}

#[test]
fn cutting_a_hump_away_clears_its_cells_on_a_rescan() {
    let sc = Scenario::paper_rig().unwrap();
    let mut run = sc.run().unwrap();
    let h = sc.as_built.humps[0]; // left wall, s 9.0, z 1.8
    let z0 = h.u_m - 2.1;
    let r = 0.4;
    let mut z = z0 - h.width_m / 2.0 - 0.1;
    while z <= z0 + h.width_m / 2.0 + 0.1 {
        let y = 2.1 - r; // the ball's crown touches the design wall
        run.as_built
            .cut_sweep(
                Point::new(h.chainage_m - h.length_m / 2.0 - 0.2, y, z),
                Point::new(h.chainage_m + h.length_m / 2.0 + 0.2, y, z),
                r,
            )
            .unwrap();
        z += 0.05;
    }
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for p in &run.poses {
        let s = sc.scan(&run.as_built, p).unwrap();
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
    }
    let outline = sc.design.section.outline();
    let l = outline.length();
    let (mut on_cut, mut elsewhere) = (0, 0);
    for c in det.classified_cells() {
        if c.class != CellClass::Under {
            continue;
        }
        let u = outline.deviation([c.centre.y, c.centre.z]).u;
        if h.footprint().grown(0.1).contains(c.centre.chainage, u, l) {
            on_cut += 1;
        } else {
            elsewhere += 1;
        }
    }
    assert_eq!(on_cut, 0, "the cut hump still shows under cells");
    assert!(
        elsewhere > 50,
        "the other humps are still there: {elsewhere}"
    );
}

//! The floor in the twin (issue 17): the demo's scans see it, and the floor defect of the
//! built-in scenario (an under-excavated hump on the left floor) is in the map.

use cutmap_core::classes::CellClass;
use cutmap_core::design::Surface;
use cutmap_core::engine::RoadwayMap;
use cutmap_core::raster::CellSize;
use cutmap_sim::{HitKind, Scenario};

/// Returns of each scan that lie on the floor (the surface point's outline normal is the
/// floor's), counted with the true pose.
#[test]
fn every_demo_scan_sees_the_floor_and_the_map_finds_the_floor_defect() {
    let sc = Scenario::paper_rig().unwrap();
    let run = sc.run().unwrap();
    let outline = sc.design.section.outline();
    let floor_hump = sc
        .as_built
        .humps
        .iter()
        .find(|h| {
            Surface::from_normal(outline.normal_at(h.u_m)) == Surface::Floor
                && h.height_m > sc.design.tolerance.floor_under_m
        })
        .expect("the scenario has a floor defect deeper than t_neg");
    let mut counts = Vec::new();
    for s in &run.scans {
        let to_road = sc.machine.mount.then(&s.true_pose);
        let (mut floor, mut on_hump) = (0, 0);
        for (p, k) in s.cloud.iter().zip(&s.kinds) {
            if *k != HitKind::Surface {
                continue;
            }
            let (st, dev) = sc.design.deviation(to_road.apply(p));
            if Surface::from_normal(outline.normal_at(dev.u)) == Surface::Floor {
                floor += 1;
                if std::env::var("FLOOR_DUMP").is_ok() {
                    let q = to_road.apply(p);
                    let q = q.to_array();
                    println!("F {} {:.2} {:.2} {:.2}", s.serial, q[0], q[1], q[2]);
                }
                if floor_hump
                    .footprint()
                    .contains(st.chainage, dev.u, outline.length())
                {
                    on_hump += 1;
                }
            }
        }
        counts.push((floor, on_hump));
    }
    println!("floor returns per scan (all, on the floor defect): {counts:?}");
    assert!(
        counts.iter().any(|&(f, _)| f > 1000),
        "no scan sees the floor: {counts:?}"
    );
    assert!(
        counts.iter().any(|&(_, h)| h > 100),
        "no scan sees the floor defect: {counts:?}"
    );
    // The map: under cells on the floor, on the defect.
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for s in &run.scans {
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
    }
    let grown = floor_hump.footprint().grown(0.1);
    let found = det
        .classified_cells()
        .iter()
        .filter(|c| c.class == CellClass::Under)
        .filter(|c| {
            let u = outline.deviation([c.centre.y, c.centre.z]).u;
            grown.contains(c.centre.chainage, u, outline.length())
        })
        .count();
    println!("under cells on the floor defect: {found}");
    assert!(
        found >= 10,
        "the map finds only {found} under cells on the floor defect"
    );
}

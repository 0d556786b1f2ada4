//! Free-space clearing: a re-scan empties the cells whose rock is gone, on a straight and
//! on curves (left and right), and leaves the rest.

use cutmap_core::design::{Alignment, Design, ElementSpec, Section, Shape, Station, Tolerance};
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::{FaceRule, ScanFilter};
use cutmap_core::frames::{Cloud, Roadway};
use cutmap_core::raster::CellSize;

fn design(radius: Option<f64>) -> Design {
    Design::new(
        Alignment::new(
            "a",
            &[ElementSpec {
                length_m: 20.0,
                radius_m: radius,
                gradient: 0.0,
                azimuth: None,
            }],
        )
        .unwrap(),
        Section::new(
            "section",
            Shape::Rectangle {
                width: 4.0,
                height: 3.0,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

/// The left wall and the floor between chainage 4 and 12 m, every 1.5 cm, with rock
/// 0.3 m proud of the left wall at chainage 7–8 m, 1–2 m up, if `bump`.
fn scan(d: &Design, bump: bool) -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    let mut s = 4.0;
    while s < 12.0 {
        let mut z = 0.02;
        while z < 2.98 {
            let proud = bump && (7.0..8.0).contains(&s) && (1.0..2.0).contains(&z);
            pts.push(
                d.alignment
                    .place(Station {
                        chainage: s,
                        y: if proud { 1.7 } else { 2.0 },
                        z,
                    })
                    .to_array(),
            );
            z += 0.015;
        }
        let mut y = -1.98;
        while y < 1.98 {
            pts.push(
                d.alignment
                    .place(Station {
                        chainage: s,
                        y,
                        z: 0.0,
                    })
                    .to_array(),
            );
            y += 0.015;
        }
        s += 0.015;
    }
    pts
}

#[test]
fn rescans_clear_cut_rock_on_straights_and_curves() {
    for radius in [None, Some(30.0), Some(-30.0), Some(15.0)] {
        let d = design(radius);
        let cfg = MapConfig {
            filter: ScanFilter {
                face: FaceRule::None,
                ..ScanFilter::default()
            },
            ..MapConfig::default()
        };
        let mut det = RoadwayMap::new(&d, CellSize::cube(0.1).unwrap(), cfg).unwrap();
        // The scanner on the centreline, 1.5 m up, 3 m before the bump.
        let origin = d.alignment.place(Station {
            chainage: 4.5,
            y: 0.0,
            z: 1.5,
        });
        det.add_roadway_scan(
            &Cloud::<Roadway>::assume_frame(scan(&d, true)),
            Some(origin),
        );
        let before = det.report();
        assert!(before.cells.under > 20, "{radius:?}: {:?}", before.cells);
        let within = before.cells.within;
        for _ in 0..2 {
            let s = det.add_roadway_scan(
                &Cloud::<Roadway>::assume_frame(scan(&d, false)),
                Some(origin),
            );
            assert!(s.faults.is_empty(), "{radius:?}: {:?}", s.faults);
        }
        let after = det.report();
        assert_eq!(
            after.cells.under, 0,
            "{radius:?}: the cut rock's cells must be cleared"
        );
        // The wall itself stays (the re-scans hit it).
        assert!(
            after.cells.within as f64 > 0.9 * within as f64,
            "{radius:?}: {} → {}",
            within,
            after.cells.within
        );
    }
}

/// The map keeps the last scan's range image, emptied, for the next (its memory is not
/// zeroed anew each scan): every scan after the first reuses one. A clone of the map
/// starts without a spare, so each re-scan onto a clone uses a new image; the cells must
/// be the same, bit for bit, after each of several scans from different places.
#[test]
fn a_reused_range_image_clears_as_a_new_one() {
    let d = design(Some(30.0));
    let cfg = MapConfig {
        filter: ScanFilter {
            face: FaceRule::None,
            ..ScanFilter::default()
        },
        ..MapConfig::default()
    };
    let mut reused = RoadwayMap::new(&d, CellSize::cube(0.1).unwrap(), cfg).unwrap();
    let mut fresh = reused.clone();
    let mut prev_bump = false;
    for (n, (chainage, bump)) in [
        (4.5, true),
        (4.5, false),
        (6.0, true),
        (6.0, false),
        (9.0, false),
    ]
    .into_iter()
    .enumerate()
    {
        let origin = d.alignment.place(Station {
            chainage,
            y: 0.3,
            z: 1.5,
        });
        let cloud = Cloud::<Roadway>::assume_frame(scan(&d, bump));
        let a = reused.add_roadway_scan(&cloud, Some(origin));
        fresh = fresh.clone();
        let b = fresh.add_roadway_scan(&cloud, Some(origin));
        assert_eq!(a.cleared_cells, b.cleared_cells, "scan {n}");
        if prev_bump && !bump {
            assert!(
                a.cleared_cells > 0,
                "scan {n}: a re-scan without the bump clears"
            );
        }
        prev_bump = bump;
        assert!(
            reused.cells_raw() == fresh.cells_raw(),
            "scan {n}: the cells differ"
        );
    }
}

//! Criterion-style micro-benchmarks of the hot kernels (divan): `cargo bench -p cutmap-core`.
//! Compare kernels within one run; the machine is shared and noisy.

use cutmap_core::design::{Alignment, Design, ElementSpec, Section, Shape, Station, Tolerance};
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::{FaceRule, ScanFilter};
use cutmap_core::frames::{Cloud, Point, Roadway};
use cutmap_core::raster::{CellSize, RangeImage};

fn main() {
    divan::main();
}

fn arch() -> Section {
    Section::new(
        "section",
        Shape::SemicircularArch {
            width: 5.0,
            wall_height: 3.0,
        },
    )
    .unwrap()
}

fn straight() -> Design {
    Design::new(
        Alignment::straight(60.0).unwrap(),
        arch(),
        Tolerance::default(),
    )
    .unwrap()
}

fn curved() -> Design {
    let e = |l: f64, r: Option<f64>| ElementSpec {
        length_m: l,
        radius_m: r,
        gradient: 0.02,
        azimuth: None,
    };
    Design::new(
        Alignment::new("a", &[e(20.0, None), e(20.0, Some(60.0)), e(20.0, None)]).unwrap(),
        arch(),
        Tolerance::default(),
    )
    .unwrap()
}

/// Points on the design surface, every 2 cm of chainage over 20 m, in the roadway frame.
fn surface(d: &Design) -> Vec<[f64; 3]> {
    let o = d.section.outline();
    let n = (o.length() / 0.05) as usize;
    let mut pts = Vec::new();
    let mut s = 20.0;
    while s < 40.0 {
        for k in 0..n {
            let p = o.point_at(k as f64 * o.length() / n as f64);
            pts.push(
                d.alignment
                    .place(Station {
                        chainage: s,
                        y: p[0],
                        z: p[1],
                    })
                    .to_array(),
            );
        }
        s += 0.02;
    }
    pts
}

#[divan::bench]
fn deviation_exact(b: divan::Bencher) {
    let o = arch().outline().clone();
    b.counter(divan::counter::ItemsCount::new(1000usize))
        .bench(|| {
            let mut acc = 0.0;
            for k in 0..1000 {
                let t = k as f64 * 0.001;
                acc += o.deviation([-2.6 + 5.2 * t, 5.6 * t]).delta;
            }
            divan::black_box(acc)
        });
}

#[divan::bench]
fn deviation_field(b: divan::Bencher) {
    let d = straight();
    let det = RoadwayMap::new(&d, CellSize::cube(0.05).unwrap(), MapConfig::default()).unwrap();
    let f = det.grid().field().clone();
    b.counter(divan::counter::ItemsCount::new(1000usize))
        .bench(|| {
            let mut acc = 0.0f32;
            for k in 0..1000 {
                let t = k as f64 * 0.001;
                acc += f.sample(-2.6 + 5.2 * t, 5.6 * t);
            }
            divan::black_box(acc)
        });
}

#[divan::bench(args = ["straight", "curved"])]
fn locate(b: divan::Bencher, which: &str) {
    let d = if which == "straight" {
        straight()
    } else {
        curved()
    };
    let pts: Vec<Point<Roadway>> = surface(&d)
        .into_iter()
        .take(1000)
        .map(Point::from_array)
        .collect();
    b.counter(divan::counter::ItemsCount::new(pts.len()))
        .bench(|| {
            let mut acc = 0.0;
            for p in &pts {
                acc += d.alignment.locate(*p).chainage;
            }
            divan::black_box(acc)
        });
}

/// The engine's update (locate, points, score), no clearing and no face, with the scan
/// checks on: the scan's points wait for the verdict.
#[divan::bench(args = [0.05, 0.10])]
fn map_scan(b: divan::Bencher, cell: f64) {
    bench_map(b, cell, true);
}

/// The same with the checks off: the points go straight into the map.
#[divan::bench(args = [0.05, 0.10])]
fn map_scan_direct(b: divan::Bencher, cell: f64) {
    bench_map(b, cell, false);
}

fn bench_map(b: divan::Bencher, cell: f64, checks: bool) {
    let d = straight();
    let pts = surface(&d);
    let mut cfg = MapConfig {
        filter: ScanFilter {
            face: FaceRule::None,
            clearing: false,
            ..ScanFilter::default()
        },
        ..MapConfig::default()
    };
    cfg.faults.reject = checks;
    b.counter(divan::counter::ItemsCount::new(pts.len()))
        .with_inputs(|| {
            (
                RoadwayMap::new(&d, CellSize::cube(cell).unwrap(), cfg.clone()).unwrap(),
                Cloud::<Roadway>::assume_frame(pts.clone()),
            )
        })
        .bench_local_values(|(mut map, cloud)| {
            map.add_roadway_scan(&cloud, None);
            map
        });
}

#[divan::bench]
fn range_image_add(b: divan::Bencher) {
    let d = straight();
    let pts = surface(&d);
    let o = [25.0, 0.0, 1.5];
    b.counter(divan::counter::ItemsCount::new(pts.len()))
        .bench(|| {
            let mut img = RangeImage::new(0.25);
            for p in &pts {
                img.add([p[0] - o[0], p[1] - o[1], p[2] - o[2]]);
            }
            divan::black_box(img)
        });
}

/// The engine's update with free-space clearing: a second scan of the same surface
/// from 3 m farther along, so every cell near the scanner is tested.
#[divan::bench]
fn map_scan_clearing(b: divan::Bencher) {
    let d = straight();
    let pts = Cloud::<Roadway>::assume_frame(surface(&d));
    let cfg = MapConfig {
        filter: ScanFilter {
            clear_bin_deg: 0.5,
            face: FaceRule::None,
            ..ScanFilter::default()
        },
        ..MapConfig::default()
    };
    let o1 = Point::<Roadway>::from_array([27.0, 0.0, 1.5]);
    let o2 = Point::<Roadway>::from_array([30.0, 0.0, 1.5]);
    b.counter(divan::counter::ItemsCount::new(pts.len()))
        .with_inputs(|| {
            let mut map = RoadwayMap::new(&d, CellSize::cube(0.05).unwrap(), cfg.clone()).unwrap();
            map.add_roadway_scan(&pts, Some(o1));
            map
        })
        .bench_local_values(|mut map| {
            map.add_roadway_scan(&pts, Some(o2));
            map
        });
}

/// One clearing test per call: a cell 10 m out against an image of 0.5° bins.
#[divan::bench]
fn rays_through(b: divan::Bencher) {
    let d = straight();
    let pts = surface(&d);
    let o = [25.0, 0.0, 1.5];
    let mut img = RangeImage::new(0.5);
    for p in &pts {
        img.add([p[0] - o[0], p[1] - o[1], p[2] - o[2]]);
    }
    let cells: Vec<[f64; 3]> = (0..1000)
        .map(|k| [-10.0 + 0.02 * k as f64, 2.0, 0.5 + 0.001 * k as f64])
        .collect();
    b.counter(divan::counter::ItemsCount::new(cells.len()))
        .bench(|| {
            cells
                .iter()
                .map(|v| img.rays_through(*v, 0.025, 0.0433, 0.01))
                .sum::<u32>()
        });
}

/// The body mask's verdict per return: a roadheader's boxes (an EBZ-class body, boom
/// and head as the twin builds them) and its lidar on top, over a roadway surface
/// scanned from the machine.
#[divan::bench]
fn body_mask_judge(b: divan::Bencher) {
    use cutmap_core::filter::{BodyBox, BodyMask, BodyVerdict};
    let d = straight();
    let at = [25.0, 0.0, 0.0];
    let pts: Vec<[f64; 3]> = surface(&d)
        .iter()
        .map(|p| [p[0] - at[0], p[1] - at[1], p[2] - at[2]])
        .collect();
    let bx = |name: &str, min: [f64; 3], max: [f64; 3]| BodyBox {
        name: name.into(),
        min,
        max,
    };
    let mut boxes = vec![
        bx("main_body", [-6.03, -1.33, -0.03], [0.63, 1.33, 1.63]),
        bx("front_frame", [0.57, -1.03, -0.03], [2.03, 1.03, 1.03]),
        bx("apron", [1.97, -1.63, -0.03], [3.83, 1.63, 0.38]),
        bx("turntable", [1.97, -0.63, 0.32], [3.23, 0.63, 1.1]),
    ];
    for k in 0..4 {
        let x = 2.6 + 0.9 * k as f64;
        boxes.push(bx(
            "boom",
            [x, -0.45, 1.0 + 0.2 * k as f64],
            [x + 1.0, 0.45, 1.9 + 0.2 * k as f64],
        ));
    }
    boxes.push(bx("head", [6.2, -0.55, 1.4], [7.3, 0.55, 2.5]));
    let mask = BodyMask::new(&boxes, Some([0.8, 0.0, 2.1]));
    b.counter(divan::counter::ItemsCount::new(pts.len()))
        .bench(|| {
            pts.iter()
                .filter(|p| mask.judge(**p) != BodyVerdict::Free)
                .count()
        });
}

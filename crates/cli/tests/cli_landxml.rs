//! `cutmap detect` on a LandXML design (issue #18): the example roadway of
//! `examples/designs/landxml.xml` (line–clothoid–arc–clothoid–line with a crest curve and
//! a station equation), its design surface scanned in the mine frame, is 100 % within
//! tolerance, and `sections.csv` gives the file's stations beside the chainage.

use std::path::Path;
use std::process::Command;

use cutmap_core::design::Station;

const BIN: &str = env!("CARGO_BIN_EXE_cutmap");

const DESIGN: &str = r#"name = "landxml-e2e"

[alignment]
file = "road.xml"
name = "haulage-2"

[section]
shape = "semicircular_arch"
width_m = 4.5
wall_height_m = 1.8

[raster]
cell_m = 0.10

[detect]
face = "none"
min_hits = 1
section_step_m = 5.0
"#;

/// Points every `step` m over the arch's outline (floor, walls, half-circle roof) in the
/// section plane.
fn outline_points(step: f64) -> Vec<[f64; 2]> {
    let (w, h) = (4.5f64, 1.8f64);
    let r = w / 2.0;
    let mut v = Vec::new();
    let n = (w / step).round() as usize;
    for i in 0..n {
        v.push([-r + (i as f64 + 0.5) * w / n as f64, 0.0]);
    }
    let n = (h / step).round() as usize;
    for i in 0..n {
        let z = (i as f64 + 0.5) * h / n as f64;
        v.push([r, z]);
        v.push([-r, z]);
    }
    let n = (std::f64::consts::PI * r / step).round() as usize;
    for i in 0..n {
        let a = (i as f64 + 0.5) * std::f64::consts::PI / n as f64;
        v.push([r * a.cos(), h + r * a.sin()]);
    }
    v
}

#[test]
fn detect_on_a_landxml_roadway_is_all_within_tolerance_with_file_stations() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::copy(
        root.join("examples/designs/landxml.xml"),
        dir.path().join("road.xml"),
    )
    .unwrap();
    let design = dir.path().join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let cfg = cutmap_io::config::load_design(&design).unwrap();
    let a = &cfg.design.alignment;
    let to_mine = cfg.placement.unwrap().inverse();
    // The design surface every 5 cm, in mine coordinates (E ≈ 2000, N ≈ 5000, z ≈ 100).
    let ring = outline_points(0.05);
    let n = (a.length() / 0.05) as usize;
    let mut pts = Vec::with_capacity(n * ring.len());
    for k in 0..n {
        let s = (k as f64 + 0.5) * 0.05;
        for p in &ring {
            let q = a.place(Station {
                chainage: s,
                y: p[0],
                z: p[1],
            });
            pts.push(to_mine.apply(q).to_array());
        }
    }
    let scan = dir.path().join("scan.ply");
    cutmap_io::write_points_ply(&scan, &pts).unwrap();
    let out = dir.path().join("out");
    let o = Command::new(BIN)
        .args([
            "detect",
            "--design",
            "design.toml",
            "--frame",
            "mine",
            "--out",
            "out",
            "scan.ply",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "exit {:?}\n{stderr}", o.status);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let cells = &report["cells"];
    assert_eq!(
        report["points_mapped"].as_u64(),
        Some(pts.len() as u64),
        "{report:#}"
    );
    assert_eq!(cells["under"].as_u64(), Some(0), "{cells}");
    assert_eq!(cells["over"].as_u64(), Some(0), "{cells}");
    assert!(cells["within"].as_u64().unwrap() > 10_000, "{cells}");

    // sections.csv: the file's stations beside the chainage, through the equation at
    // internal station 1060 (back 1060, ahead 1055).
    let csv = std::fs::read_to_string(out.join("sections.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..4],
        [
            "chainage_from_m",
            "chainage_to_m",
            "station_from",
            "station_to"
        ]
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').take(4).map(|v| v.parse().unwrap()).collect())
        .collect();
    // Windows of 5 m over the 100.03 m roadway (the raster's whole slices).
    assert!(rows.len() >= 20, "{}", rows.len());
    assert!((rows[0][2] - 1000.0).abs() < 1e-3, "{:?}", rows[0]);
    let last = rows.last().unwrap();
    // The end of the roadway is station 1095 (100 m of plan, 5 m given back).
    assert!(last[3] > 1094.0 && last[3] < 1095.0 + 1e-3, "{last:?}");
    let mut jumps = 0;
    for r in &rows {
        // Each station is the file's: staStart + horizontal distance, through the equation.
        let (h0, h1) = (a.horizontal_at(r[0]), a.horizontal_at(r[1]));
        let st = |h: f64| {
            if h < 60.0 {
                1000.0 + h
            } else {
                1055.0 + (h - 60.0)
            }
        };
        assert!(
            (r[2] - st(h0)).abs() < 1.5e-3 && (r[3] - st(h1)).abs() < 1.5e-3,
            "{r:?}"
        );
        // On the grades the 3D window is longer than its stations' span.
        if h0 < 60.0 && h1 > 60.0 {
            jumps += 1;
            assert!((r[3] - r[2] - (h1 - h0 - 5.0)).abs() < 2e-3);
        } else {
            assert!(r[3] - r[2] < r[1] - r[0] + 1e-9);
        }
    }
    assert_eq!(jumps, 1);
    // report.json holds the same stations, in the file's unit (metres here).
    assert_eq!(report["station_unit_m"].as_f64(), Some(1.0), "{report:#}");
    let sections = report["sections"].as_array().unwrap();
    assert_eq!(sections.len(), rows.len());
    for (s, r) in sections.iter().zip(&rows) {
        let st = s["station_from"].as_f64().unwrap();
        assert!((st - r[2]).abs() < 1e-3, "{s} against {r:?}");
        assert!((s["station_to"].as_f64().unwrap() - r[3]).abs() < 1e-3);
    }
    // And the page shows them.
    let o = Command::new(BIN)
        .args(["report", "out"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("<th>station from (m)</th>"),
        "no stations on the page"
    );
    assert!(html.contains(&format!("<td>{:.3}</td>", rows[0][2])));
}

//! `cutmap compare` end to end (issue 18): two synthetic surveys of a rectangular roadway,
//! the second with a 5 cm layer on a known rectangle of the left wall; from the scans and
//! from the maps `detect` saved, the same change: the layer's thickness and area, nothing
//! elsewhere. And maps that cannot be compared are refused with the reason.

use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cutmap");

/// 4.0 m wide, 3.0 m high, 8 m long.
const W: f64 = 4.0;
const H: f64 = 3.0;

const DESIGN: &str = r#"name = "cli-compare"

[[alignment.element]]
kind = "straight"
length_m = 8.0

[section]
shape = "rectangle"
width_m = 4.0
height_m = 3.0

[raster]
cell_m = 0.05

[detect]
face = "none"
min_hits = 1
"#;

/// The layer on the left wall (y = +W/2): chainage 2–4 m, height 0.5–2.0 m, 5 cm thick.
const LAYER: (f64, f64, f64, f64, f64) = (2.0, 4.0, 0.5, 2.0, 0.05);

/// The surface every 1 cm (offset a quarter step from the cell edges): floor, both walls,
/// roof; with the layer, the left wall's points in its rectangle stand 5 cm inward.
fn surface(layer: bool) -> Vec<[f64; 3]> {
    let step = 0.01;
    let (s0, s1, z0, z1, t) = LAYER;
    let mut v = Vec::new();
    for a in 0..800 {
        let s = (a as f64 + 0.25) * step;
        for b in 0..400 {
            let y = -W / 2.0 + (b as f64 + 0.25) * step;
            v.push([s, y, 0.0]);
            v.push([s, y, H]);
        }
        for b in 0..300 {
            let z = (b as f64 + 0.25) * step;
            let on = layer && s > s0 && s < s1 && z > z0 && z < z1;
            v.push([s, W / 2.0 - if on { t } else { 0.0 }, z]);
            v.push([s, -W / 2.0, z]);
        }
    }
    v
}

fn cutmap(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run cutmap")
}

fn ok(o: &Output) -> String {
    let (so, se) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "exit {:?}\n{se}\n{so}", o.status);
    so.into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn compare_measures_a_layer_from_scans_and_from_saved_maps_alike() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("design.toml"), DESIGN).unwrap();
    cutmap_io::write_points_ply(&d.join("before.ply"), &surface(false)).unwrap();
    cutmap_io::write_points_ply(&d.join("after.ply"), &surface(true)).unwrap();
    let so = ok(&cutmap(
        d,
        &[
            "compare",
            "--design",
            "design.toml",
            "--before",
            "before.ply",
            "--after",
            "after.ply",
            "--threshold",
            "0.025",
            "--out",
            "cmp",
        ],
    ));
    assert!(so.contains("inward"), "{so}");
    let c = json(&d.join("cmp/compare.json"));
    let t = &c["total"];
    let (s0, s1, z0, z1, thick) = LAYER;
    let area = (s1 - s0) * (z1 - z0);
    let got = t["inward_area_m2"].as_f64().unwrap();
    eprintln!("{t:#}");
    let mean = t["mean_inward_m"].as_f64().unwrap();
    assert!((mean - thick).abs() <= 0.002, "thickness {mean}: {c:#}");
    assert!((got - area).abs() <= 0.05 * area, "area {got} of {area}");
    assert!(
        (t["inward_volume_m3"].as_f64().unwrap() - area * thick).abs() <= 0.05 * area * thick,
        "{t}"
    );
    assert_eq!(t["outward_area_m2"].as_f64(), Some(0.0), "{t}");
    // The sections over the layer hold it, the others nothing.
    for s in c["sections"].as_array().unwrap() {
        let (a, b) = (
            s["chainage_from_m"].as_f64().unwrap(),
            s["chainage_to_m"].as_f64().unwrap(),
        );
        let over = b > s0 && a < s1;
        assert_eq!(s["inward_area_m2"].as_f64().unwrap() > 0.0, over, "{s}");
    }
    // The tables: one row a compared column, one a section; every file in the manifest.
    let rows = std::fs::read_to_string(d.join("cmp/changes.csv")).unwrap();
    assert_eq!(
        rows.lines().count() - 1,
        t["columns_compared"].as_u64().unwrap() as usize
    );
    let sections = std::fs::read_to_string(d.join("cmp/change_sections.csv")).unwrap();
    assert_eq!(
        sections.lines().count() - 1,
        c["sections"].as_array().unwrap().len()
    );
    let manifest = std::fs::read_to_string(d.join("cmp/manifest.json")).unwrap();
    for f in [
        "compare.json",
        "changes.csv",
        "change_sections.csv",
        "change.png",
        "before/map.cutmap",
        "after/map.cutmap",
    ] {
        assert!(d.join("cmp").join(f).is_file(), "{f}");
        assert!(manifest.contains(&format!("\"{f}\"")), "{f} in {manifest}");
    }

    // The same surveys as maps saved by detect: the same change, figure for figure.
    for (scan, out) in [("before.ply", "d1"), ("after.ply", "d2")] {
        ok(&cutmap(
            d,
            &[
                "detect",
                "--design",
                "design.toml",
                "--no-pictures",
                "--out",
                out,
                scan,
            ],
        ));
    }
    ok(&cutmap(
        d,
        &[
            "compare",
            "--design",
            "design.toml",
            "--before",
            "d1",
            "--after",
            "d2/map.cutmap",
            "--threshold",
            "0.025",
            "--no-pictures",
            "--out",
            "cmp2",
        ],
    ));
    let c2 = json(&d.join("cmp2/compare.json"));
    assert_eq!(c2["total"], c["total"]);
    assert_eq!(c2["sections"], c["sections"]);
    assert!(!d.join("cmp2/change.png").exists());
}

#[test]
fn maps_that_cannot_be_compared_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("design.toml"), DESIGN).unwrap();
    std::fs::write(
        d.join("other.toml"),
        DESIGN.replace("width_m = 4.0", "width_m = 4.5"),
    )
    .unwrap();
    cutmap_io::write_points_ply(&d.join("scan.ply"), &surface(false)).unwrap();
    ok(&cutmap(
        d,
        &[
            "detect",
            "--design",
            "other.toml",
            "--no-pictures",
            "--out",
            "other",
            "scan.ply",
        ],
    ));
    // A map of another design.
    let o = cutmap(
        d,
        &[
            "compare",
            "--design",
            "design.toml",
            "--before",
            "other",
            "--after",
            "scan.ply",
            "--out",
            "cmp",
        ],
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(
        se.contains("--before other") && se.contains("design"),
        "{se}"
    );
    assert!(!d.join("cmp").exists(), "no half-written output");
    // A missing survey file.
    let o = cutmap(
        d,
        &[
            "compare",
            "--design",
            "design.toml",
            "--before",
            "scan.ply",
            "--after",
            "nothere.ply",
            "--out",
            "cmp",
        ],
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(
        se.contains("--after nothere.ply") && se.contains("nothere.ply"),
        "{se}"
    );
    // A negative threshold.
    let o = cutmap(
        d,
        &[
            "compare",
            "--design",
            "design.toml",
            "--before",
            "scan.ply",
            "--after",
            "scan.ply",
            "--threshold=-0.01",
            "--out",
            "cmp",
        ],
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(se.contains("--threshold -0.01: expected"), "{se}");
    // The output folder is an input map: refused, the map left as it was.
    ok(&cutmap(
        d,
        &[
            "detect",
            "--design",
            "design.toml",
            "--no-pictures",
            "--out",
            "mine",
            "scan.ply",
        ],
    ));
    let before = std::fs::read(d.join("mine/map.cutmap")).unwrap();
    let o = cutmap(
        d,
        &[
            "compare",
            "--design",
            "design.toml",
            "--before",
            "mine",
            "--after",
            "scan.ply",
            "--out",
            "mine",
        ],
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(
        se.contains("the --before map outside the output folder"),
        "{se}"
    );
    assert_eq!(std::fs::read(d.join("mine/map.cutmap")).unwrap(), before);
    assert!(d.join("mine/report.json").is_file());
}

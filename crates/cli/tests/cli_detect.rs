//! `cutmap detect` end to end (issue 2): the built binary on a generated PLY with a hump,
//! its outputs, its help, a bad design file, and the real Satsop scan.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::{FaceRule, ScanFilter};
use cutmap_core::frames::{Cloud, Roadway};
use cutmap_core::raster::CellSize;

const BIN: &str = env!("CARGO_BIN_EXE_cutmap");

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(args: &[&str], cwd: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run cutmap")
}

const DESIGN: &str = r#"name = "cli-test"

[[alignment.element]]
kind = "straight"
length_m = 10.0

[section]
shape = "rectangle"
width_m = 5.0
height_m = 3.5

[raster]
cell_m = 0.10

[detect]
face = "none"
min_hits = 1
"#;

/// The design surface of a 5 × 3.5 m rectangle every 2 cm over 10 m, with a hump 0.30 m
/// proud of the left wall (y = +2.5) at chainage 4–5 m, z 1–2 m.
fn hump_scan() -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    for a in 0..500 {
        let s = (a as f64 + 0.25) * 0.02;
        // Floor and roof.
        for b in 0..250 {
            let y = -2.5 + (b as f64 + 0.25) * 0.02;
            v.push([s, y, 0.0]);
            v.push([s, y, 3.5]);
        }
        // Walls.
        for b in 0..175 {
            let z = (b as f64 + 0.25) * 0.02;
            let hump = (4.0..5.0).contains(&s) && (1.0..2.0).contains(&z);
            v.push([s, if hump { 2.2 } else { 2.5 }, z]);
            v.push([s, -2.5, z]);
        }
    }
    v
}

fn json_get<'a>(v: &'a serde_json::Value, dotted: &str) -> &'a serde_json::Value {
    dotted.split('.').fold(v, |v, k| {
        v.get(k)
            .unwrap_or_else(|| panic!("report.json has no {dotted}"))
    })
}

/// Reads the binary cells.ply written by cutmap: header, then 49-byte records
/// (x y z chainage: f64, class: u8, delta delta_centre: f32, hits: u32, score: u8, rgb).
struct Cell {
    xyz: [f64; 3],
    chainage: f64,
    class: u8,
    delta: f32,
    delta_centre: f32,
    hits: u32,
    score: u8,
}
fn read_cells_ply(path: &Path) -> (String, Vec<Cell>) {
    let bytes = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let h = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("end_header")
        + end.len();
    let header = String::from_utf8(bytes[..h].to_vec()).unwrap();
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let data = &bytes[h..];
    assert_eq!(data.len(), n * 49, "cells.ply size");
    let f64_at = |r: &[u8], o: usize| f64::from_le_bytes(r[o..o + 8].try_into().unwrap());
    let f32_at = |r: &[u8], o: usize| f32::from_le_bytes(r[o..o + 4].try_into().unwrap());
    let cells = data
        .chunks_exact(49)
        .map(|r| Cell {
            xyz: [f64_at(r, 0), f64_at(r, 8), f64_at(r, 16)],
            chainage: f64_at(r, 24),
            class: r[32],
            delta: f32_at(r, 33),
            delta_centre: f32_at(r, 37),
            hits: u32::from_le_bytes(r[41..45].try_into().unwrap()),
            score: r[45],
        })
        .collect();
    (header, cells)
}

#[test]
fn detect_on_a_generated_hump() {
    let dir = tempfile::tempdir().unwrap();
    let design = dir.path().join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let scan = dir.path().join("scan.ply");
    let pts = hump_scan();
    cutmap_io::write_points_ply(&scan, &pts).unwrap();
    let out = dir.path().join("out");
    let o = run(
        &[
            "detect",
            "--design",
            design.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            scan.to_str().unwrap(),
        ],
        dir.path(),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "exit {:?}\n{stderr}", o.status);

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for k in [
        "points_mapped",
        "occupied_cells",
        "data_reduction",
        "cells.under",
        "cells.over",
        "cells.within",
        "volume_m3.under",
        "volume_m3.over",
        "sections",
    ] {
        json_get(&report, k);
    }
    assert_eq!(
        json_get(&report, "points_in").as_u64(),
        Some(pts.len() as u64)
    );
    assert_eq!(
        json_get(&report, "points_mapped").as_u64(),
        Some(pts.len() as u64)
    );
    // The hump: 10 slices × 10 rows, at y = 2.2 exactly on a 10 cm boundary → one layer
    // (j = 22 or 21, whichever the rounding gives), nothing else out of tolerance.
    assert_eq!(
        json_get(&report, "cells.under").as_u64(),
        Some(100),
        "{report:#}"
    );
    assert_eq!(json_get(&report, "cells.over").as_u64(), Some(0));
    assert!(json_get(&report, "cells.within").as_u64().unwrap() > 1000);
    let vu = json_get(&report, "volume_m3.under").as_f64().unwrap();
    assert!((vu - 0.30).abs() < 0.1, "under volume {vu} vs 0.30 m³");
    let occ = json_get(&report, "occupied_cells").as_f64().unwrap();
    let dr = json_get(&report, "data_reduction").as_f64().unwrap();
    assert!((dr - (1.0 - occ / pts.len() as f64)).abs() < 1e-12);
    assert_eq!(json_get(&report, "sections").as_array().unwrap().len(), 10);

    let csv = std::fs::read_to_string(out.join("sections.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("chainage_from_m,chainage_to_m,"),
        "{header}"
    );
    let cols = header.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 10);
    assert!(rows.iter().all(|r| r.split(',').count() == cols));
    let col = |name: &str| {
        header
            .split(',')
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("sections.csv has no {name}: {header}"))
    };
    let (under_col, low_col, area_col, dev_col) = (
        col("cells_under"),
        col("low_coverage"),
        col("as_built_area_m2"),
        col("deviation_percent"),
    );
    let hump_row = rows.iter().find(|r| r.starts_with("4.000,")).unwrap();
    assert_eq!(
        hump_row.split(',').nth(under_col),
        Some("100"),
        "{hump_row}"
    );
    // Every window is fully scanned: none is flagged, all give an as-built area; the
    // hump's window lacks its 0.30 m × 1 m of section (design 5 × 3.5 = 17.5 m²).
    for r in &rows {
        let f: Vec<&str> = r.split(',').collect();
        assert_eq!(f[low_col], "false", "{r}");
        let area: f64 = f[area_col].parse().unwrap();
        let dev: f64 = f[dev_col].parse().unwrap();
        let want = if r.starts_with("4.000,") { 17.2 } else { 17.5 };
        assert!(
            (area - want).abs() < 0.01,
            "{r}: as-built {area} m², want {want}"
        );
        assert!((dev - 100.0 * (want - 17.5) / 17.5).abs() < 0.06, "{r}");
    }

    let ply = std::fs::read(out.join("cells.ply")).unwrap();
    assert!(ply.starts_with(b"ply\n"));
    let (header, cells) = read_cells_ply(&out.join("cells.ply"));
    assert!(header.contains("property uchar class\n"), "{header}");
    assert!(header.contains("property float delta\n"), "{header}");
    assert_eq!(cells.len() as f64, occ);
    let under: Vec<&Cell> = cells.iter().filter(|c| c.class == 1).collect();
    assert_eq!(under.len(), 100);
    assert!(under
        .iter()
        .all(|c| (4.0..5.0).contains(&c.chainage) && (c.xyz[1] - 2.2).abs() < 0.1));
    // The hump's points lie at y = 2.2 exactly: δ = −0.30 in every under cell, whatever
    // its centre; each holds the 5 × 5 points of a 10 cm square at 2 cm, scored 2 a
    // point up to 15.
    for c in &under {
        assert!((c.delta + 0.30).abs() < 1e-4, "under cell δ {}", c.delta);
        assert!(
            (c.delta_centre + 0.30).abs() <= 0.05 + 1e-6,
            "{}",
            c.delta_centre
        );
        assert_eq!((c.hits, c.score), (25, 15));
    }
    // Every point is counted (no cell holds more than 127, min_hits = 1).
    assert_eq!(
        cells.iter().map(|c| c.hits as u64).sum::<u64>(),
        pts.len() as u64
    );
}

#[test]
fn detect_help_mentions_units() {
    let o = run(&["detect", "--help"], &repo_root());
    assert!(o.status.success());
    let h = String::from_utf8_lossy(&o.stdout);
    assert!(
        h.contains("--design") && h.contains("--out") && h.contains("--cell"),
        "{h}"
    );
    // Lengths are in metres: "Cell edge, m", "a chainage in m".
    assert!(h.contains("Cell edge, m"), "{h}");
    assert!(h.contains(" m"), "{h}");
}

#[test]
fn bad_design_file_fails_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let design = dir.path().join("design.toml");
    let bad = DESIGN.replace("width_m = 5.0", "width_m = -5.0");
    let line = bad.lines().position(|l| l.starts_with("width_m")).unwrap() + 1;
    std::fs::write(&design, &bad).unwrap();
    let scan = dir.path().join("scan.ply");
    cutmap_io::write_points_ply(&scan, &[[1.0, 0.0, 1.0], [2.0, 0.0, 1.0]]).unwrap();
    let out = dir.path().join("out");
    let o = run(
        &[
            "detect",
            "--design",
            design.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            scan.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(&format!("design.toml:{line}: section.width_m = -5")),
        "{e}"
    );
    assert!(!out.join("report.json").exists());
}

#[test]
fn empty_report_serialises_without_nan() {
    // The binary refuses empty files, so check the library's empty report as JSON here.
    let d = Design::new(
        Alignment::straight(10.0).unwrap(),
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
    .unwrap();
    let mut det = RoadwayMap::new(
        &d,
        CellSize::cube(0.1).unwrap(),
        MapConfig {
            filter: ScanFilter {
                face: FaceRule::Auto,
                ..ScanFilter::default()
            },
            ..MapConfig::default()
        },
    )
    .unwrap();
    det.add_roadway_scan(&Cloud::<Roadway>::assume_frame(Vec::new()), None);
    let text = serde_json::to_string(&det.report()).unwrap();
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    // serde_json writes NaN as null: the only nulls allowed are optional fields.
    fn walk(v: &serde_json::Value, path: &str) {
        match v {
            serde_json::Value::Null => assert!(
                ["face_chainage_m", "as_built_area_m2", "deviation_percent"]
                    .iter()
                    .any(|f| path.ends_with(f)),
                "null at {path}"
            ),
            serde_json::Value::Number(n) => assert!(n.as_f64().unwrap().is_finite(), "{path}"),
            serde_json::Value::Array(a) => a
                .iter()
                .enumerate()
                .for_each(|(i, x)| walk(x, &format!("{path}[{i}]"))),
            serde_json::Value::Object(o) => {
                o.iter().for_each(|(k, x)| walk(x, &format!("{path}.{k}")))
            }
            _ => {}
        }
    }
    walk(&v, "");
    assert_eq!(v["points_mapped"], 0);
    assert_eq!(v["data_reduction"], 0.0);
    assert_eq!(v["cells"]["under"], 0);
}

#[test]
fn satsop_real_scan() {
    let root = repo_root();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("satsop");
    let t = std::time::Instant::now();
    let o = run(
        &[
            "detect",
            "--design",
            "examples/satsop/design.toml",
            "--frame",
            "mine",
            "--out",
            out.to_str().unwrap(),
            "../shared/data/real/subt_urban_satsop_alpha_lowerfloor/satsop_alpha_lowerfloor.laz",
        ],
        &root,
    );
    let secs = t.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!("satsop detect took {secs:.2} s");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["points_in"], 259_086);
    let under = report["cells"]["under"].as_u64().unwrap();
    let within = report["cells"]["within"].as_u64().unwrap();
    assert!(
        under > 100,
        "pipes and services inside the opening: {under}"
    );
    assert!(within > 1000, "{within}");
    // The walls at chainage 20–40 m, z 0.5–3.5 m (clean concrete below the services):
    // cells whose centre is within 25 cm of y = ±2.47.
    let (_, cells) = read_cells_ply(&out.join("cells.ply"));
    for left in [true, false] {
        let wall = if left { 2.47 } else { -2.47 };
        let on: Vec<&Cell> = cells
            .iter()
            .filter(|c| {
                (20.0..40.0).contains(&c.chainage)
                    && (0.5..3.5).contains(&c.xyz[2])
                    && (c.xyz[1] - wall).abs() < 0.25
            })
            .collect();
        let ok = on.iter().filter(|c| c.class == 0).count();
        assert!(on.len() > 200, "left {left}: only {} wall cells", on.len());
        let frac = ok as f64 / on.len() as f64;
        eprintln!(
            "satsop wall (left {left}): {ok}/{} within ({:.1} %)",
            on.len(),
            100.0 * frac
        );
        assert!(frac > 0.8, "left {left}: {ok}/{} within", on.len());
    }
}

/// A scan given in another frame than it was taken in (issue 19): its points land far
/// from the raster. The run still maps what lands, but says so on stderr and in
/// report.json, whatever the frame.
#[test]
fn a_scan_mostly_outside_the_raster_is_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("design.toml"), DESIGN).unwrap();
    // The hump scan shifted 30 m sideways, plus a tenth of it where it belongs.
    let mut pts: Vec<[f64; 3]> = hump_scan()
        .iter()
        .map(|p| [p[0], p[1] + 30.0, p[2]])
        .collect();
    pts.extend(hump_scan().iter().step_by(10));
    let scan = dir.path().join("scan.ply");
    cutmap_io::write_points_ply(&scan, &pts).unwrap();
    let out = dir.path().join("out");
    let o = run(
        &[
            "detect",
            "--design",
            "design.toml",
            "--no-pictures",
            "--out",
            "out",
            "scan.ply",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("scan.ply: warning:") && err.contains("outside the raster"),
        "{err}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let w = &report["scans"][0]["warnings"];
    assert_eq!(w[0]["fault"], "wrong_roadway", "{w}");
    assert_eq!(w[1]["fault"], "outside_raster", "{w}");
    assert!(w[1]["outside_fraction"].as_f64().unwrap() > 0.85, "{w}");
}

/// `cutmap detect … | head -0`: the reader gone before the summary is printed. The job is
/// done all the same (its outputs are its folder): exit 0, not a panic's 101.
#[test]
fn a_closed_stdout_ends_quietly_with_the_outputs_written() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("design.toml"), DESIGN).unwrap();
    cutmap_io::write_points_ply(&dir.path().join("scan.ply"), &hump_scan()).unwrap();
    let mut child = Command::new(BIN)
        .args([
            "detect",
            "--design",
            "design.toml",
            "--no-pictures",
            "--out",
            "out",
            "scan.ply",
        ])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(dir.path().join("out/report.json").is_file());
}

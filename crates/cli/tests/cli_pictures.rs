//! `cutmap detect` writes its pictures by default (issue 5), none with --no-pictures, and
//! `cutmap report DIR` turns the folder into one self-contained report.html.

use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cutmap");

fn run(args: &[&str], cwd: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run cutmap")
}

const DESIGN: &str = r#"name = "pictures-test"

[[alignment.element]]
kind = "straight"
length_m = 8.0

[section]
shape = "rectangle"
width_m = 4.0
height_m = 3.0

[raster]
cell_m = 0.10

[detect]
face = "none"
"#;

/// The design surface every 4 cm, with a hump 0.3 m proud of the left wall at 3–4 m.
fn scan() -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    for a in 0..200 {
        let s = (a as f64 + 0.3) * 0.04;
        for b in 0..100 {
            let y = -2.0 + (b as f64 + 0.3) * 0.04;
            v.push([s, y, 0.0]);
            v.push([s, y, 3.0]);
        }
        for b in 0..75 {
            let z = (b as f64 + 0.3) * 0.04;
            let hump = (3.0..4.0).contains(&s) && (1.0..2.0).contains(&z);
            v.push([s, if hump { 1.7 } else { 2.0 }, z]);
            v.push([s, -2.0, z]);
        }
    }
    v
}

/// Width and height of a PNG file, from its IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is a PNG", path.display());
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}

fn pngs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".png"))
        .collect();
    v.sort();
    v
}

#[test]
fn detect_writes_pictures_and_report_inlines_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("design.toml"), DESIGN).unwrap();
    cutmap_io::write_points_ply(&d.join("scan.ply"), &scan()).unwrap();
    let o = run(
        &[
            "detect",
            "--design",
            "design.toml",
            "--out",
            "out",
            "scan.ply",
        ],
        d,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = d.join("out");
    let files = pngs(&out);
    let sections: Vec<&String> = files.iter().filter(|n| n.starts_with("section_")).collect();
    assert!(sections.len() >= 3, "{files:?}");
    // The station of the deepest under-excavation is among them.
    assert!(
        sections.iter().any(|n| {
            let s: f64 = n["section_".len()..n.len() - 4].parse().unwrap();
            (3.0..4.0).contains(&s)
        }),
        "{sections:?}"
    );
    for n in &sections {
        assert_eq!(png_size(&out.join(n)), (1000, 800), "{n}");
    }
    assert_eq!(png_size(&out.join("unrolled.png")), (1400, 700));
    assert_eq!(png_size(&out.join("view3d.png")), (1400, 640));

    let o = run(&["report", "out"], d);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(
        html.matches("<img src=\"data:image/png;base64,").count(),
        files.len()
    );
    assert!(html.contains("Per section window"));

    // --no-pictures: none.
    let o = run(
        &[
            "detect",
            "--design",
            "design.toml",
            "--out",
            "plain",
            "--no-pictures",
            "scan.ply",
        ],
        d,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(pngs(&d.join("plain")).is_empty());
    assert!(d.join("plain/report.json").is_file());
}

#[test]
fn report_of_an_empty_folder_fails_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["report", "."], dir.path());
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("report.json"), "{e}");
}

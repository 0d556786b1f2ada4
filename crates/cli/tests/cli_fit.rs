//! `cutmap fit` on the real Satsop corridor scan (DARPA SubT Urban, survey coordinates,
//! with pipes, cable trays, doors, side corridors and rooms; issue 18): from nothing
//! (`--shape rectangle`) and from the example's placement moved 30 cm and 1.5° off
//! (`--fit-placement`), the fit lands on the hand-fitted values of
//! `examples/satsop/design.toml` (walls at survey x = −7.77 and −2.83, floor at
//! z = −8.43, along +y) within a few centimetres; the fitted design file is one `detect`
//! reads. And bad input is refused with the reason.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_cutmap");
const SCAN: &str =
    "../shared/data/real/subt_urban_satsop_alpha_lowerfloor/satsop_alpha_lowerfloor.laz";

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(args: &[&str], dir: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run cutmap")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn fit_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("fit.json")).unwrap()).unwrap()
}

fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn satsop_corridor_fitted_from_nothing_matches_the_hand_fit() {
    let root = repo_root();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fit");
    ok(&run(
        &[
            "fit",
            SCAN,
            "--shape",
            "rectangle",
            "--azimuth-near",
            "90",
            "--out",
            out.to_str().unwrap(),
        ],
        &root,
    ));
    let f = fit_json(&out);
    let p = &f["placement"];
    let (x, z) = (num(&p["origin_m"][0]), num(&p["origin_m"][2]));
    let (w, h) = (num(&f["dims_m"][0]), num(&f["dims_m"][1]));
    eprintln!(
        "fitted: centreline x {x:.4}, floor {z:.4}, width {w:.4}, height {h:.4}, azimuth {}",
        p["azimuth_deg"]
    );
    assert!((x - -5.30).abs() <= 0.04, "centreline x {x}");
    assert!((z - -8.43).abs() <= 0.03, "floor {z}");
    assert!((w - 4.94).abs() <= 0.03, "width {w}");
    // The hand fit took the ceiling slab's lowest parts; the slab stands 5–10 cm above
    // them in places (examples/satsop/README.md).
    assert!(h > 7.66 && h < 7.80, "height {h}");
    assert!((num(&p["azimuth_deg"]) - 90.0).abs() <= 0.2, "{p}");
    // The design file written is one detect reads: its walls within tolerance there.
    let design = out.join("design.toml");
    let text = std::fs::read_to_string(&design).unwrap();
    assert!(
        text.contains("width_m = 4.9") && text.contains("# ±"),
        "{text}"
    );
    let det = dir.path().join("det");
    ok(&run(
        &[
            "detect",
            "--design",
            design.to_str().unwrap(),
            "--frame",
            "mine",
            "--min-hits",
            "1",
            "--no-pictures",
            "--out",
            det.to_str().unwrap(),
            SCAN,
        ],
        &root,
    ));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(det.join("report.json")).unwrap()).unwrap();
    assert!(num(&r["cells"]["within"]) > 30_000.0, "{}", r["cells"]);
}

#[test]
fn satsop_placement_refined_from_a_start_30_cm_and_1_5_degrees_off() {
    let root = repo_root();
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root.join("examples/satsop/design.toml"))
        .unwrap()
        .replace(
            "origin_m = [-5.30, 10.0, -8.43]",
            "origin_m = [-5.55, 10.0, -8.25]",
        )
        .replace("azimuth_deg = 90.0", "azimuth_deg = 91.5");
    assert!(text.contains("-5.55"));
    let moved = dir.path().join("moved.toml");
    std::fs::write(&moved, text).unwrap();
    let out = dir.path().join("fit");
    ok(&run(
        &[
            "fit",
            SCAN,
            "--design",
            moved.to_str().unwrap(),
            "--fit-placement",
            "--out",
            out.to_str().unwrap(),
        ],
        &root,
    ));
    let f = fit_json(&out);
    let p = &f["placement"];
    let (x, z) = (num(&p["origin_m"][0]), num(&p["origin_m"][2]));
    eprintln!("placement {p}");
    assert!((x - -5.30).abs() <= 0.04, "centreline x {x}");
    assert!((z - -8.43).abs() <= 0.03, "floor {z}");
    assert!((num(&p["azimuth_deg"]) - 90.0).abs() <= 0.1, "{p}");
    // The design file keeps the original's comments, with the new placement.
    let text = std::fs::read_to_string(out.join("design.toml")).unwrap();
    assert!(text.contains("Fitted by hand from the scan"), "{text}");
    assert!(!text.contains("-5.55"), "{text}");
}

#[test]
fn fit_refuses_what_it_cannot_fit() {
    let root = repo_root();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An unknown shape.
    let o = run(
        &[
            "fit",
            SCAN,
            "--shape",
            "oval",
            "--out",
            d.join("a").to_str().unwrap(),
        ],
        &root,
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(se.contains("unknown shape \"oval\""), "{se}");
    // A handful of points: no corridor in them.
    let few = d.join("few.ply");
    cutmap_io::write_points_ply(&few, &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        .unwrap();
    let o = run(
        &[
            "fit",
            few.to_str().unwrap(),
            "--shape",
            "rectangle",
            "--out",
            d.join("b").to_str().unwrap(),
        ],
        &root,
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(
        se.contains("3 points") && se.contains("at least 1000"),
        "{se}"
    );
    assert!(!d.join("b").exists(), "no half-written output");
    // A design with no placement to start from.
    let design = d.join("noplace.toml");
    std::fs::write(
        &design,
        "name = \"x\"\n[[alignment.element]]\nkind = \"straight\"\nlength_m = 10.0\n[section]\nshape = \"rectangle\"\nwidth_m = 4.0\nheight_m = 3.0\n",
    )
    .unwrap();
    let o = run(
        &[
            "fit",
            SCAN,
            "--design",
            design.to_str().unwrap(),
            "--fit-placement",
            "--out",
            d.join("c").to_str().unwrap(),
        ],
        &root,
    );
    assert!(!o.status.success());
    let se = String::from_utf8_lossy(&o.stderr);
    assert!(
        se.contains("noplace.toml") && se.contains("[placement]"),
        "{se}"
    );
}

/// A curved corridor (R = 120 m to the right, 25 m, 4.0 × 3.0 m) sampled in survey
/// coordinates: `fit --curved` writes a curve that `detect` maps the same scan onto
/// within tolerance everywhere.
#[test]
fn a_curved_fit_writes_a_design_detect_finds_the_scan_on() {
    use cutmap_core::design::{Alignment, Design, ElementSpec, Section, Shape, Station, Tolerance};
    use cutmap_core::frames::{Mine, Roadway, RotationConvention, Transform};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let shape = Shape::Rectangle {
        width: 4.0,
        height: 3.0,
    };
    let alignment = Alignment::new(
        "alignment",
        &[ElementSpec {
            length_m: 25.0,
            radius_m: Some(-120.0),
            ..Alignment::straight(1.0).unwrap().specs()[0]
        }],
    )
    .unwrap();
    let design = Design::new(
        alignment,
        Section::new("s", shape).unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    let to_mine = Transform::<Roadway, Mine>::assume_pose(
        RotationConvention::YawPitchRoll,
        [(-20.0f64).to_radians(), 0.0, 0.0],
        [512_300.0, 4_210_800.0, 310.0],
    );
    let outline = design.section.outline();
    let n = (outline.length() / 0.03) as usize;
    let mut pts = Vec::new();
    for k in 0..(25.0 / 0.03) as usize {
        for j in 0..n {
            let [y, z] = outline.point_at((j as f64 + 0.5) * 0.03);
            let q = design.alignment.place(Station {
                chainage: (k as f64 + 0.5) * 0.03,
                y,
                z,
            });
            pts.push(to_mine.apply(q).to_array());
        }
    }
    let scan = d.join("curve.ply");
    cutmap_io::write_points_ply(&scan, &pts).unwrap();
    let so = ok(&run(
        &[
            "fit",
            "curve.ply",
            "--shape",
            "rectangle",
            "--curved",
            "--azimuth-near",
            "-20",
            "--out",
            "fit",
        ],
        d,
    ));
    assert!(so.contains("(right)"), "{so}");
    let f = fit_json(&d.join("fit"));
    let r = num(&f["radius_m"]);
    assert!((r - -120.0).abs() <= 2.0, "radius {r}");
    ok(&run(
        &[
            "detect",
            "--design",
            "fit/design.toml",
            "--frame",
            "mine",
            "--no-pictures",
            "--out",
            "det",
            "curve.ply",
        ],
        d,
    ));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("det/report.json")).unwrap()).unwrap();
    assert_eq!(num(&rep["cells"]["under"]), 0.0, "{}", rep["cells"]);
    assert_eq!(num(&rep["cells"]["over"]), 0.0, "{}", rep["cells"]);
    // Nearly all points in the raster (the ends lie beyond the fitted length's quantiles).
    assert!(
        num(&rep["points_mapped"]) > 0.99 * pts.len() as f64 * 0.9,
        "{rep}"
    );
}

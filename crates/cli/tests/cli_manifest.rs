//! Run id and manifest (issue 19, items 3 and 6): every file the run writes carries the
//! run id or is listed with it, with its size and xxh3 hash, in `manifest.json`;
//! `cutmap report` reads only what the manifest lists, as the run wrote it (no links, no
//! other run's parts, PNGs only, size limits).

mod common_outputs;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use common_outputs::*;

#[test]
fn every_file_is_listed_with_size_hash_and_run_id() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    inputs(d);
    ok(&run(&detect("x", &["a.ply"]), d));
    ok(&run(&detect("y", &["a.ply"]), d));
    ok(&run(&detect("z", &["b.ply"]), d));
    let id = |out: &str| {
        manifest(&d.join(out))["run_id"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(id("x"), id("y"), "same inputs, same run id");
    assert_ne!(id("x"), id("z"), "other scan, other run id");
    for out in ["x", "z"] {
        let dir = d.join(out);
        let m = manifest(&dir);
        assert_eq!(m["command"], "detect");
        let mut files = snapshot(&dir);
        files.remove("manifest.json");
        let listed: BTreeMap<String, (u64, String)> = m["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                (
                    e["path"].as_str().unwrap().to_string(),
                    (
                        e["size"].as_u64().unwrap(),
                        e["xxh3_64"].as_str().unwrap().to_string(),
                    ),
                )
            })
            .collect();
        assert_eq!(
            files.keys().collect::<Vec<_>>(),
            listed.keys().collect::<Vec<_>>()
        );
        for (k, bytes) in &files {
            let (size, h) = &listed[k];
            assert_eq!(*size, bytes.len() as u64, "{k}");
            assert_eq!(
                *h,
                format!("{:016x}", xxhash_rust::xxh3::xxh3_64(bytes)),
                "{k}"
            );
        }
        let report: serde_json::Value = serde_json::from_slice(&files["report.json"]).unwrap();
        assert_eq!(report["run_id"].as_str().unwrap(), id(out));
        let csv = String::from_utf8(files["sections.csv"].clone()).unwrap();
        let mut lines = csv.lines();
        assert!(lines.next().unwrap().ends_with(",run_id"));
        for l in lines {
            assert!(l.ends_with(&format!(",{}", id(out))), "{l}");
        }
    }
    // plan: the run id in plan.json and in every row of commands.csv (the roadway of
    // cli_plan.rs: rock 0.25 m proud of the left wall at 7.0–7.6 m, in reach from 1.3 m).
    let mut pts = Vec::new();
    for a in 0..500 {
        let s = 2.0 + a as f64 * 0.02;
        for b in 0..155 {
            let z = 0.05 + b as f64 * 0.02;
            let hump = (7.0..7.6).contains(&s) && (1.2..1.8).contains(&z);
            pts.push([s, if hump { 1.85 } else { 2.1 }, z]);
        }
        for b in 0..205 {
            pts.push([s, -2.05 + b as f64 * 0.02, 0.0]);
        }
    }
    cutmap_io::write_points_ply(&d.join("plan.ply"), &pts).unwrap();
    std::fs::write(
        d.join("plan.toml"),
        "[[alignment.element]]\nkind = \"straight\"\nlength_m = 20.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 4.2\nheight_m = 3.2\n\n[detect]\nface = \"none\"\n",
    )
    .unwrap();
    let machine =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/machines/ebz_class.toml");
    ok(&run(
        &[
            "plan",
            "--design",
            "plan.toml",
            "--machine",
            machine.to_str().unwrap(),
            "--pose",
            "1.3,0,0,0,0,0",
            "--no-pictures",
            "--out",
            "p",
            "plan.ply",
        ],
        d,
    ));
    let p = d.join("p");
    assert_eq!(manifest(&p)["command"], "plan");
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.join("plan.json")).unwrap()).unwrap();
    assert_eq!(plan["run_id"].as_str().unwrap(), id("p"));
    assert_ne!(id("p"), id("x"));
    let csv = std::fs::read_to_string(p.join("commands.csv")).unwrap();
    assert!(csv.lines().count() > 1, "the hump gives commands");
    assert!(csv
        .lines()
        .skip(1)
        .all(|l| l.ends_with(&format!(",{}", id("p")))));
    ok(&run(&["report", "p"], d));
}

#[test]
fn report_refuses_a_mixed_folder_and_reads_only_the_runs_pictures() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    inputs(d);
    ok(&run(&detect("a", &["a.ply"]), d));
    ok(&run(&detect("b", &["b.ply"]), d));
    let a = d.join("a");
    let good = snapshot(&a);
    let restore = || {
        for (k, v) in &good {
            let p = a.join(k);
            let _ = std::fs::remove_file(&p);
            std::fs::write(p, v).unwrap();
        }
    };
    // Parts of another run.
    for f in ["report.json", "unrolled.png"] {
        std::fs::copy(d.join("b").join(f), a.join(f)).unwrap();
        let e = failed(&run(&["report", "a"], d));
        assert!(
            e.contains(f) && e.contains("mixes outputs of different runs"),
            "{f}: {e}"
        );
        restore();
    }
    // The hash matches but the run id does not (a manifest edited by hand).
    let b_report = std::fs::read(d.join("b/report.json")).unwrap();
    std::fs::write(a.join("report.json"), &b_report).unwrap();
    relist(&a, "report.json");
    let e = failed(&run(&["report", "a"], d));
    assert!(e.contains("expected run_id"), "{e}");
    restore();
    // The run's own report with a key renamed (the run id and the listing kept): the page
    // reads a typed report, so it is refused naming the key, never shown as "—".
    let text = std::fs::read_to_string(a.join("report.json")).unwrap();
    assert!(text.contains("\"points_in\""));
    std::fs::write(
        a.join("report.json"),
        text.replace("\"points_in\"", "\"points_read\""),
    )
    .unwrap();
    relist(&a, "report.json");
    let e = failed(&run(&["report", "a"], d));
    assert!(
        e.contains("report.json") && e.contains("expected the report") && e.contains("points_in"),
        "{e}"
    );
    restore();
    // No manifest.
    std::fs::remove_file(a.join("manifest.json")).unwrap();
    let e = failed(&run(&["report", "a"], d));
    assert!(
        e.contains("manifest.json") && e.contains("report.json"),
        "{e}"
    );
    restore();
    // A link to a system file named like a picture is not the run's: never read.
    std::os::unix::fs::symlink("/etc/passwd", a.join("x.png")).unwrap();
    ok(&run(&["report", "a"], d));
    let html = std::fs::read_to_string(a.join("report.html")).unwrap();
    assert_eq!(html.matches("<img src=").count(), listed_pngs(&a).len());
    std::fs::remove_file(a.join("x.png")).unwrap();
    // A listed picture replaced by a link (even to its own bytes): refused.
    let png = listed_pngs(&a)[0].clone();
    std::fs::rename(a.join(&png), d.join("copy.png")).unwrap();
    std::os::unix::fs::symlink(d.join("copy.png"), a.join(&png)).unwrap();
    let e = failed(&run(&["report", "a"], d));
    assert!(e.contains("symbolic link"), "{e}");
    std::fs::remove_file(a.join(&png)).unwrap();
    restore();
    // A listed "picture" that is not a PNG.
    std::fs::write(a.join(&png), b"GIF89a not a png at all").unwrap();
    relist(&a, &png);
    let e = failed(&run(&["report", "a"], d));
    assert!(e.contains(&png) && e.contains("expected a PNG"), "{e}");
    restore();
    // Size limits: a 700 MB report.json and a 6 GB picture (sparse files), refused
    // before reading.
    for (f, size) in [("report.json", 700u64 << 20), (png.as_str(), 6u64 << 30)] {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(a.join(f))
            .unwrap();
        file.set_len(size).unwrap();
        drop(file);
        relist(&a, f);
        let t0 = Instant::now();
        let e = failed(&run(&["report", "a"], d));
        assert!(e.contains(f) && e.contains("expected at most"), "{e}");
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "{f}: read before refusing"
        );
        restore();
    }
    ok(&run(&["report", "a"], d));
}

/// The demo's `summary.json` (one round, no pictures, to stay fast): every group of
/// figures names its basis and every figure is finite; the paper-basis scan file is
/// listed in the manifest and its distinct 10 cm cells, counted here from the file and
/// the raster summary.json gives (a set of floor((p − origin)·axis / cell) keys), equal
/// the engine's `cells_10cm` for that scan.
#[test]
fn demo_summary_names_its_bases_and_its_paper_basis_counts_again() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    ok(&run(
        &[
            "demo",
            "--out",
            "demo",
            "--max-rounds",
            "1",
            "--no-pictures",
        ],
        d,
    ));
    let dir = d.join("demo");
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    for group in [
        "paper",
        "paper_basis",
        "superposed",
        "compensation",
        "truth",
    ] {
        let b = s[group]["basis"].as_str().unwrap_or_default();
        assert!(b.len() > 20, "{group} names no basis: {}", s[group]);
    }
    let finite = |v: &serde_json::Value, k: &str| {
        let x = v[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} missing in {v}"));
        assert!(x.is_finite(), "{k} = {x}");
        x
    };
    for k in [
        "under_area_m2_before",
        "under_area_m2_after",
        "over_area_m2_before",
        "over_area_m2_after",
        "max_cut_beyond_outline_m",
        "max_cut_beyond_tolerance_m",
    ] {
        assert!(finite(&s["truth"], k) >= 0.0, "truth.{k}");
    }
    assert!(
        finite(&s["truth"], "under_area_m2_before") > 0.0,
        "the humps are under"
    );
    // Issue 17: the floor defect is in the truth, and scans take the rig's time.
    let floor = finite(&s["truth"], "floor_under_area_m2_before");
    assert!(
        floor > 0.0 && floor < finite(&s["truth"], "under_area_m2_before"),
        "floor {floor}"
    );
    for r in s["scans"].as_array().unwrap() {
        assert!(finite(r, "scan_time_s") > 60.0, "{r}");
    }
    let rescans = finite(&s["compensation"], "rescan_time_s");
    assert!(rescans > 0.0);
    assert!(
        (finite(&s["compensation"], "loop_time_s")
            - finite(&s["compensation"], "cutting_time_s")
            - rescans)
            .abs()
            < 1e-6
    );
    let scans = s["paper_basis"]["scans"].as_array().unwrap();
    assert_eq!(scans.len(), 3);
    for r in scans {
        let (p, c, red) = (
            finite(r, "points"),
            finite(r, "cells_10cm"),
            finite(r, "data_reduction"),
        );
        assert!(c > 0.0 && c < p);
        assert!((red - (1.0 - c / p)).abs() < 1e-12);
    }
    for k in ["cells_10cm", "cells_5cm"] {
        finite(&s["superposed"][k], "data_reduction");
    }
    finite(&s["compensation"], "min_clearance_m");
    // The scan file, listed, counted again.
    let file = s["paper_basis"]["scan_file"].as_str().unwrap();
    let m = manifest(&dir);
    assert!(
        m["files"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["path"] == file),
        "{file} not in the manifest"
    );
    let pts = cutmap_io::read_ply(&dir.join(file)).unwrap().xyz;
    assert_eq!(pts.len() as f64, finite(&scans[0], "points"));
    let r = &s["paper_basis"]["raster"];
    let v3 = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let origin = v3(&r["origin"]);
    let axes: Vec<Vec<f64>> = r["axes"].as_array().unwrap().iter().map(v3).collect();
    let (first, count) = (v3(&r["first"]), v3(&r["count"]));
    let inv = 1.0 / r["cell_m"].as_f64().unwrap();
    let mut keys = std::collections::HashSet::new();
    for p in &pts {
        let key: Vec<i64> = (0..3)
            .map(|a| {
                let v: f64 = (0..3).map(|b| (p[b] - origin[b]) * axes[a][b]).sum();
                (v * inv).floor() as i64
            })
            .collect();
        if (0..3).all(|a| key[a] as f64 >= first[a] && (key[a] as f64) < first[a] + count[a]) {
            keys.insert(key);
        }
    }
    assert_eq!(keys.len() as f64, finite(&scans[0], "cells_10cm"));
}

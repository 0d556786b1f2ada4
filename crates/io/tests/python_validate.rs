//! Round trips through readers and writers nobody here wrote (Python's plyfile, laspy +
//! lazrs, pypcd4). Ignored by default (they need those Python packages from PyPI):
//! `.ci/io-validate.sh` installs them and runs these with `--ignored`.

mod common;

use std::path::Path;
use std::process::Command;

use cutmap_io::{
    read_las, read_pcd, read_ply, write_cells_ply, write_classified_las,
    write_classified_points_pcd, write_classified_points_ply, write_las, CellRecord,
    LAS_CLASS_BASE,
};
use serde_json::{json, Value};

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/validate.py");

fn python(cmd: &str, dir: &Path) {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let out = Command::new(&py)
        .arg(SCRIPT)
        .arg(cmd)
        .arg(dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "validate.py {cmd} failed: {}",
        out.status
    );
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
#[ignore = "needs Python plyfile, laspy, lazrs, pypcd4: .ci/io-validate.sh installs them and runs this with --ignored"]
fn python_reads_what_cutmap_writes() {
    let d = scratch("py-check");
    let n = 2000;
    let xyz: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let t = i as f64;
            [
                500_000.0 + t * 0.0137,
                4_100_000.0 - t * 0.021,
                (t * 0.01).sin() * 3.0,
            ]
        })
        .collect();
    let class: Vec<u8> = (0..n).map(|i| (i % 5) as u8).collect();
    let delta: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin() * 0.2).collect();
    let las_class: Vec<u8> = class
        .iter()
        .map(|&c| if c <= 3 { LAS_CLASS_BASE + c } else { 1 })
        .collect();
    let cells: Vec<CellRecord> = (0..4)
        .map(|k| CellRecord {
            x: k as f64 * 0.1,
            y: 1.0,
            z: -2.5,
            chainage: 10.0 + k as f64,
            class: k as u8,
            delta: k as f32 * 0.01 - 0.02,
            delta_centre: k as f32 * 0.05 - 0.05,
            hits: 3 + k,
            score: 15 - k as u8,
        })
        .collect();
    write_classified_points_ply(&d.join("classified.ply"), &xyz, &class, &delta).unwrap();
    write_classified_points_pcd(&d.join("classified.pcd"), &xyz, &class, &delta).unwrap();
    write_classified_las(&d.join("classified.las"), &xyz, &class, &delta).unwrap();
    write_classified_las(&d.join("classified.laz"), &xyz, &class, &delta).unwrap();
    write_las(&d.join("points.las"), &xyz).unwrap();
    write_cells_ply(&d.join("cells.ply"), &cells).unwrap();
    let cells_json: Vec<Value> = cells
        .iter()
        .map(|c| {
            json!({"x": c.x, "y": c.y, "z": c.z, "chainage": c.chainage, "class": c.class,
                   "delta": c.delta, "delta_centre": c.delta_centre, "hits": c.hits,
                   "score": c.score})
        })
        .collect();
    let m = json!({"xyz": xyz, "class": class, "delta": delta, "las_class": las_class,
                   "cells": cells_json});
    std::fs::write(d.join("expected.json"), m.to_string()).unwrap();
    python("check", &d);
}

/// Equal within 1e-12 relative (serde_json's default float parsing may be 1 ulp off).
fn assert_near(a: &[[f64; 3]], b: &[[f64; 3]], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: count");
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        for k in 0..3 {
            let t = tol + 1e-12 * q[k].abs();
            assert!(
                (p[k] - q[k]).abs() <= t,
                "{what}: point {i}: {p:?} vs {q:?}"
            );
        }
    }
}

fn arr3(v: &Value) -> Vec<[f64; 3]> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let p = p.as_array().unwrap();
            [
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            ]
        })
        .collect()
}

#[test]
#[ignore = "needs Python plyfile, laspy, lazrs, pypcd4: .ci/io-validate.sh installs them and runs this with --ignored"]
fn cutmap_reads_what_python_writes() {
    let d = scratch("py-write");
    python("write", &d);
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("python.json")).unwrap()).unwrap();
    let local = arr3(&m["local_xyz"]);
    let las_xyz = arr3(&m["las_xyz"]);
    let inten: Vec<f32> = m["intensity"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    for f in ["py_be.ply", "py_ascii.ply"] {
        let t = read_ply(&d.join(f)).unwrap();
        assert_near(&t.xyz, &local, 0.0, f);
        assert_eq!(t.intensity.as_deref(), Some(&inten[..]), "{f}");
    }
    for f in ["py_c.pcd", "py_a.pcd", "py_b.pcd"] {
        let t = read_pcd(&d.join(f)).unwrap();
        // pypcd4 writes ascii with 10 decimals.
        let tol = if f == "py_a.pcd" { 1e-9 } else { 0.0 };
        assert_near(&t.xyz, &local, tol, f);
        assert_eq!(t.intensity.as_deref(), Some(&inten[..]), "{f}");
        // Magic detection too.
        assert_eq!(cutmap_io::read_points(&d.join(f)).unwrap().xyz, t.xyz);
    }
    for f in ["py14.las", "py14.laz"] {
        let t = read_las(&d.join(f)).unwrap();
        assert_near(&t.xyz, &las_xyz, 1e-9, f);
        assert_eq!(t.intensity.as_deref(), Some(&inten[..]), "{f}");
    }
}

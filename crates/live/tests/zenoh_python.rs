//! A publisher no one here wrote — Python's `eclipse-zenoh`, messages encoded by hand from
//! the ROS 2 message definitions (tests/py/ros2_publisher.py) — feeds `cutmap live` over a
//! real Zenoh session on loopback: float32 and float64 fields, an extra intensity field
//! with padded points, padded rows, big-endian, an organised cloud with NaN points, a
//! message cut short, a wrong type hash. The map live keeps equals, to the bit, `cutmap
//! detect` on the same points with the poses live recorded; those poses equal the twin's
//! measured poses.

mod common;

use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use common::*;
use cutmap_live::twin::{self, TwinLidar, TWIN_EPOCH_NS};

const VARIANTS: [&str; 8] = [
    "f32",
    "f64",
    "intensity_padded",
    "padded_rows",
    "wrong_hash",
    "big_endian",
    "organised_nan",
    "cut_short",
];

fn write_raw(path: &Path, pts: &[[f64; 3]]) {
    let mut b = Vec::with_capacity(pts.len() * 24);
    for p in pts {
        for v in p {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn a_python_ros2_publisher_feeds_the_same_map_as_detect() {
    let (py, site) = python_with_zenoh();
    let dir = scratch("zenoh-python");
    let sc = twin::scenario(TwinLidar::PaperRig, 3, None).unwrap();
    let (design, machine) = twin::write_files(&sc, &dir, None).unwrap();
    let run = sc.run().unwrap();
    let port = free_port();
    let config = live_toml(&dir, port, 1, "");
    let state = dir.join("state");
    let valid = VARIANTS
        .iter()
        .filter(|v| !matches!(**v, "wrong_hash" | "cut_short"))
        .count();
    // Every scan that reaches the map's door: the valid ones and the one cut short.
    let handled = VARIANTS.len() - 1;
    let mut scans = Vec::new();
    let mut detect_list = String::new();
    let mut expected_poses = Vec::new();
    for (i, v) in VARIANTS.iter().enumerate() {
        let k = i % run.scans.len();
        let scan = &run.scans[k];
        let pts = scan.cloud.as_slice();
        let raw = dir.join(format!("scan{i}.bin"));
        write_raw(&raw, pts);
        let m = scan.measured_pose;
        let q = nalgebra::UnitQuaternion::from_matrix(&m.rotation());
        scans.push(serde_json::json!({
            "variant": v,
            "points": raw,
            "stamp_ns": TWIN_EPOCH_NS + i as i64 * 100_000_000,
            "position_m": m.translation(),
            "quaternion_xyzw": [q.i, q.j, q.k, q.w],
        }));
        if !matches!(*v, "wrong_hash" | "cut_short") {
            // What live receives: float32 fields round the coordinates.
            let got: Vec<[f64; 3]> = if *v == "f64" {
                pts.to_vec()
            } else {
                pts.iter().map(|p| p.map(|c| c as f32 as f64)).collect()
            };
            let ply = dir.join(format!("scan{i}.ply"));
            cutmap_io::write_points_ply(&ply, &got).unwrap();
            expected_poses.push((format!("scan{i}.ply"), run.poses[k].measured_xyz_ypr));
        }
    }
    let job = dir.join("job.json");
    std::fs::write(
        &job,
        serde_json::to_vec_pretty(&serde_json::json!({
            "endpoint": format!("tcp/127.0.0.1:{port}"),
            "domain": 0,
            "cloud_topic": "/lidar/points",
            "pose_topic": "/machine/pose",
            "events": state.join("events.jsonl"),
            "wait_s": 120,
            "scans": scans,
        }))
        .unwrap(),
    )
    .unwrap();
    let n = handled.to_string();
    let mut live = LiveProc::start(&live_args(
        &design,
        &machine,
        &state,
        &config,
        &[OsStr::new("--exit-after-scans"), OsStr::new(&n)],
    ));
    live.wait_for("subscribed to", 2, Duration::from_secs(60));
    let out = Command::new(&py)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/ros2_publisher.py"
        ))
        .arg(&job)
        .env("PYTHONPATH", &site)
        .output()
        .unwrap();
    eprintln!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "the Python publisher failed");
    let st = live.finish(Duration::from_secs(120));
    assert!(st.success(), "cutmap-live failed: {st}");

    // What live said and counted.
    let s = common::state(&state);
    let c = &s["counters"];
    assert_eq!(c["scans_mapped"], valid, "{s:#}");
    assert_eq!(c["scans_refused"], 1, "the message cut short: {s:#}");
    assert_eq!(c["scans_rejected"], 0, "{s:#}");
    assert!(
        c["messages_refused"].as_u64().unwrap() >= 1,
        "the wrong type hash: {s:#}"
    );
    assert!(
        live.log.iter().any(|l| l.contains("RIHS01_0000")),
        "the wrong hash is named in the log"
    );
    let ev = events(&state);
    assert_eq!(ev.len(), handled);
    let refused: Vec<_> = ev.iter().filter(|e| e["outcome"] == "refused").collect();
    assert_eq!(refused.len(), 1);
    let why = refused[0]["reasons"][0].as_str().unwrap();
    assert!(why.contains("CDR byte offset"), "{why}");

    // The poses live recorded are the twin's measured poses (quaternion → angles).
    let mapped: Vec<_> = ev.iter().filter(|e| e["outcome"] == "mapped").collect();
    assert_eq!(mapped.len(), expected_poses.len());
    for (e, (file, (xyz, ypr))) in mapped.iter().zip(&expected_poses) {
        let p: Vec<f64> = e["pose"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for a in 0..3 {
            assert!(
                (p[a] - xyz[a]).abs() < 1e-12,
                "{file}: position {p:?} vs {xyz:?}"
            );
            assert!(
                (p[3 + a] - ypr[a]).abs() < 1e-9,
                "{file}: angles {p:?} vs {ypr:?}"
            );
        }
        detect_list.push_str(&format!(
            "{file} {} {} {} {} {} {}\n",
            p[0], p[1], p[2], p[3], p[4], p[5]
        ));
    }

    // `cutmap detect` on the same points with the same poses: the same map, to the bit.
    std::fs::write(dir.join("scans.txt"), &detect_list).unwrap();
    let out_dir = dir.join("detect");
    detect_scan_list(&design, &machine, &dir.join("scans.txt"), &out_dir);
    assert_same_map(&state.join("map.cutmap"), &out_dir.join("map.cutmap"));
}

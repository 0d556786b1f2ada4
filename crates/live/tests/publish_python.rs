//! What `cutmap live` publishes ([publish], docs/messages.md), read by a subscriber no one
//! here wrote: Python's `eclipse-zenoh` and `json` (tests/py/mine_subscriber.py), over a
//! real Zenoh session on loopback, while the twin drives the machine. Every message it got
//! live, and every history answer, is a line of the machine's outbox, under the key the
//! documentation gives; the numbers run from 1 without a gap; the last window's sections
//! are the machine's `state.json`'s.

mod common;

use std::ffi::OsStr;
use std::process::Command;
use std::time::Duration;

use common::*;
use serde_json::Value;

const SCANS: u64 = 4;

#[test]
fn a_python_subscriber_reads_what_the_machine_publishes_and_its_history() {
    let (py, site) = python_with_zenoh();
    let dir = scratch("publish-python");
    let port = free_port();
    // A snapshot after every scan: the surface goes out with it, none is left for the exit.
    let config = live_toml(
        &dir,
        port,
        1,
        "\n[publish]\nsite = \"north\"\nroadway = \"r1\"\nmachine = \"m1\"\n",
    );
    let state = dir.join("state");
    let mut live = LiveProc::start(&[
        OsStr::new("--twin"),
        OsStr::new("--twin-scans"),
        OsStr::new(&SCANS.to_string()),
        OsStr::new("--twin-period"),
        OsStr::new("2.0"),
        OsStr::new("--state"),
        state.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
        OsStr::new("--exit-when-idle"),
        OsStr::new("60"),
    ]);
    live.wait_for("history at", 1, Duration::from_secs(120));
    let out = dir.join("received.json");
    let job = dir.join("job.json");
    std::fs::write(
        &job,
        serde_json::json!({
            "endpoint": format!("tcp/127.0.0.1:{port}"),
            "subscribe": "cutmap/v1/north/**",
            "history": "cutmap/v1/north/r1/m1/history",
            "cells": "cutmap/v1/north/r1/m1/cells",
            "scans": SCANS,
            "timeout_s": 300,
            "out": out,
        })
        .to_string(),
    )
    .unwrap();
    let py_out = Command::new(&py)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/mine_subscriber.py"
        ))
        .arg(&job)
        .env("PYTHONPATH", &site)
        .output()
        .unwrap();
    eprintln!(
        "{}{}",
        String::from_utf8_lossy(&py_out.stdout),
        String::from_utf8_lossy(&py_out.stderr)
    );
    assert!(py_out.status.success(), "the Python subscriber failed");
    stop(&mut live);

    let got: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let outbox: Vec<Value> = std::fs::read_to_string(state.join("outbox.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let texts = |k: &str| -> Vec<(String, Value)> {
        got[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| {
                assert!(m.get("error").is_none(), "{k}: {m}");
                (
                    m["key"].as_str().unwrap().to_string(),
                    serde_json::from_str(m["text"].as_str().unwrap()).unwrap(),
                )
            })
            .collect()
    };
    // The outbox: numbered 1..=N, each a documented envelope.
    for (i, m) in outbox.iter().enumerate() {
        assert_eq!(m["seq"], i as u64 + 1);
        assert_eq!(m["v"], 1);
        assert_eq!(
            (
                m["site"].as_str(),
                m["roadway"].as_str(),
                m["machine"].as_str()
            ),
            (Some("north"), Some("r1"), Some("m1"))
        );
        assert!(
            ["scan", "sections", "plan", "surface"].contains(&m["kind"].as_str().unwrap()),
            "{m}"
        );
        assert!(m["time_unix_s"].as_f64().unwrap() > 1.7e9);
    }
    let scans: Vec<&Value> = outbox.iter().filter(|m| m["kind"] == "scan").collect();
    assert_eq!(scans.len() as u64, SCANS);
    assert!(
        outbox.iter().any(|m| m["kind"] == "plan"),
        "the twin's humps are planned"
    );
    // The unrolled map, in runs of slices whose millimetres changed: each decodes to its
    // size (base64 of slices × columns i16), and the first snapshot's runs do not overlap.
    let surface: Vec<&Value> = outbox.iter().filter(|m| m["kind"] == "surface").collect();
    assert!(!surface.is_empty(), "no surface sent");
    for m in &surface {
        let b = &m["body"];
        let n = b["slices"].as_u64().unwrap() * b["u_bins"].as_u64().unwrap();
        assert_eq!(
            b["delta_mm"].as_str().unwrap().len() as u64,
            (2 * n).div_ceil(3) * 4,
            "{b}"
        );
    }
    let first: Vec<u64> = surface
        .iter()
        .filter(|m| m["body"]["map_scan"] == surface[0]["body"]["map_scan"])
        .map(|m| m["body"]["first_slice"].as_u64().unwrap())
        .collect();
    assert!(first.windows(2).all(|w| w[0] < w[1]), "{first:?}");
    // Live: each message is the outbox's line of its seq, under `…/<kind>`.
    let live_msgs = texts("live");
    assert!(live_msgs.len() >= 3, "{} live messages", live_msgs.len());
    for (key, m) in &live_msgs {
        let seq = m["seq"].as_u64().unwrap() as usize;
        assert_eq!(m, &outbox[seq - 1]);
        assert_eq!(
            key,
            &format!("cutmap/v1/north/r1/m1/{}", m["kind"].as_str().unwrap())
        );
    }
    // History: all of it, after 3, the newest; under the history key.
    let h0 = texts("since0");
    assert_eq!(
        h0.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>(),
        outbox
    );
    assert!(h0.iter().all(|(k, _)| k == "cutmap/v1/north/r1/m1/history"));
    assert_eq!(
        texts("since3")
            .into_iter()
            .map(|(_, m)| m)
            .collect::<Vec<_>>(),
        outbox[3..].to_vec()
    );
    assert_eq!(
        texts("last")
            .into_iter()
            .map(|(_, m)| m)
            .collect::<Vec<_>>(),
        vec![outbox.last().unwrap().clone()]
    );
    let bad = got["bad"].as_array().unwrap();
    assert!(
        bad.len() == 1
            && bad[0]["error"]
                .as_str()
                .is_some_and(|e| e.contains("since=\"abc\"")),
        "{bad:?}"
    );
    // The cells of 6–8 m (the twin's first stop is at 5 m, its map starts past 6): a reply
    // per whole metre, the documented fields, in the roadway frame (the twin's design is
    // not placed), each centre in its chunk's metre (the twin's roadway is straight: x is
    // the chainage), class by class as many as the machine's own map (opened from its
    // state folder) holds there.
    let cells = texts("cells");
    let starts: Vec<f64> = cells
        .iter()
        .map(|c| c.1["from_m"].as_f64().unwrap())
        .collect();
    assert_eq!(starts, [6.0, 7.0]);
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    for (i, (key, c)) in cells.iter().enumerate() {
        assert_eq!(key, "cutmap/v1/north/r1/m1/cells");
        assert_eq!(
            (c["v"].as_u64(), c["machine"].as_str()),
            (Some(1), Some("m1"))
        );
        assert_eq!(c["frame"], "roadway");
        assert_eq!(c["to_m"].as_f64(), Some(7.0 + i as f64));
        assert_eq!(
            (c["slices"].as_u64(), c["cell_m"][0].as_f64()),
            (Some(10), Some(0.1))
        );
        for class in ["under", "over", "within", "not_excavated"] {
            for p in c[class].as_array().unwrap() {
                let x = p[0].as_f64().unwrap();
                assert!(
                    (6.0 + i as f64..7.0 + i as f64).contains(&x),
                    "{class} {p} in chunk {i}"
                );
            }
            *counts.entry(class).or_default() += c[class].as_array().unwrap().len();
        }
    }
    let own = cutmap_live::service::LiveMap::open(
        &state.join("twin-design.toml"),
        &state.join("twin-machine.toml"),
        &state,
        cutmap_live::config::LiveConfig::default(),
        "the test".into(),
    )
    .unwrap();
    let truth = own.map().classified_cells_between(6.0, 8.0);
    assert!(truth.len() > 500, "{} cells", truth.len());
    for (class, k) in [
        ("under", cutmap_core::classes::CellClass::Under),
        ("over", cutmap_core::classes::CellClass::Over),
        ("within", cutmap_core::classes::CellClass::Within),
        (
            "not_excavated",
            cutmap_core::classes::CellClass::NotExcavated,
        ),
    ] {
        let want = truth.iter().filter(|t| t.class == k).count();
        assert_eq!(counts[class], want, "{class}");
    }
    let bad = got["cells_bad"].as_array().unwrap();
    assert!(
        bad.len() == 1
            && bad[0]["error"]
                .as_str()
                .is_some_and(|e| e.contains("expected from < to")),
        "{bad:?}"
    );
    let twice = got["cells_twice"].as_array().unwrap();
    assert!(
        twice.len() == 1
            && twice[0]["error"]
                .as_str()
                .is_some_and(|e| e.contains("parameter \"from\": given twice")),
        "{twice:?}"
    );
    // The last sections message is the machine's own last window.
    let st = common::state(&state);
    let last_sections = outbox
        .iter()
        .rev()
        .find(|m| m["kind"] == "sections")
        .unwrap();
    assert_eq!(last_sections["body"]["sections"], st["window"]["sections"]);
    assert_eq!(
        last_sections["body"]["volume_m3"],
        st["window"]["volume_m3"]
    );
}

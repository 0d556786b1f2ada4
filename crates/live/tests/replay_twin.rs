//! The twin over a real Zenoh session, its recording replayed, and `cutmap simulate
//! --mcap`'s recording replayed: the same map each time.

mod common;

use std::ffi::OsStr;
use std::time::Duration;

use common::*;

#[test]
fn the_twin_live_its_recording_and_simulate_mcap_give_one_map() {
    let dir = scratch("replay-twin");
    let port = free_port();
    let config = live_toml(&dir, port, 2, "");
    let a = dir.join("live");
    let mut live = LiveProc::start(&[
        OsStr::new("--twin"),
        OsStr::new("--twin-scans"),
        OsStr::new("3"),
        OsStr::new("--twin-period"),
        OsStr::new("3.0"),
        OsStr::new("--state"),
        a.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
        OsStr::new("--exit-after-scans"),
        OsStr::new("3"),
    ]);
    let st = live.finish(Duration::from_secs(300));
    assert!(st.success(), "cutmap-live --twin failed");
    let s = state(&a);
    assert_eq!(s["counters"]["scans_mapped"], 3, "{s:#}");
    assert_eq!(s["counters"]["scans_skipped"], 0, "{s:#}");
    assert!(
        s["window"]["cells"]["under"].as_u64().unwrap() > 0,
        "the twin's humps are under-excavated: {s:#}"
    );
    assert!(
        s["plan"]["commands"].as_u64().unwrap() > 0,
        "a re-cut is planned: {s:#}"
    );
    // `--status` reads the same state back, and a reader that stops reading (`| head`)
    // ends it quietly, not in a panic.
    let out = std::process::Command::new(LIVE)
        .arg("--status")
        .arg(&a)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains(", mapped 3, rejected 0"), "{text}");
    let mut child = std::process::Command::new(LIVE)
        .arg("--status")
        .arg(&a)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Planned on its own thread, the plan in the final state is current for the last
    // scan (made after it, or after an earlier scan with the same inputs); each plan made
    // is a line of plans.jsonl, and plan.json is the state's plan.
    assert_eq!(
        s["plan"]["current_at_scan"], s["last_scan"]["map_scan"],
        "{s:#}"
    );
    let plans: Vec<serde_json::Value> = std::fs::read_to_string(a.join("plans.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let last = plans.last().expect("a plan was made");
    assert_eq!(last["plan_id"], s["plan"]["plan_id"], "{plans:?}");
    for p in &plans {
        assert!(
            p["latency_ms"].as_f64().unwrap() >= p["plan_ms"].as_f64().unwrap(),
            "{p}"
        );
    }
    let plan_doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("plan.json")).unwrap()).unwrap();
    assert_eq!(plan_doc["plan_id"], s["plan"]["plan_id"]);
    assert_eq!(
        plan_doc["pose"].as_array().map(Vec::len),
        Some(6),
        "{plan_doc}"
    );
    assert!(s["plan_pending"].is_null(), "{s:#}");
    let design = a.join("twin-design.toml");
    let machine = a.join("twin-machine.toml");

    // The live run's own recording, replayed as fast as possible.
    let logs: Vec<_> = std::fs::read_dir(a.join("log"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    let b = dir.join("replayed");
    let mut r = LiveProc::start(&live_args(
        &design,
        &machine,
        &b,
        &config,
        &[
            OsStr::new("--replay"),
            logs[0].as_os_str(),
            OsStr::new("--fast"),
        ],
    ));
    assert!(r.finish(Duration::from_secs(300)).success());
    assert_same_map(&a.join("map.cutmap"), &b.join("map.cutmap"));

    // `cutmap simulate --mcap`: the twin's messages written by the batch command.
    let sim = dir.join("sim");
    simulate_mcap(&sim, &dir.join("twin.mcap"));
    let c = dir.join("from-simulate");
    let mut r = LiveProc::start(&live_args(
        &design,
        &machine,
        &c,
        &config,
        &[
            OsStr::new("--replay"),
            dir.join("twin.mcap").as_os_str(),
            OsStr::new("--fast"),
        ],
    ));
    assert!(r.finish(Duration::from_secs(300)).success());
    assert_same_map(&a.join("map.cutmap"), &c.join("map.cutmap"));
}

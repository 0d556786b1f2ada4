//! What `cutmap live` sends to an MQTT broker (`[publish.mqtt]`, docs/messages.md), through
//! a broker and a subscriber no one here wrote: Debian's Mosquitto on loopback, with a
//! password file and an ACL (each machine writes under its own topics, the office reads
//! all), and Python's Eclipse paho-mqtt (tests/py/mqtt_subscriber.py).
//!
//! - A machine with its password: every message it published is its outbox line, under
//!   its key as topic, in order, with the configured QoS, none missing.
//! - A machine with a wrong password: refused by the broker, logged, and it maps all its
//!   scans; nothing of it arrives.
//! - The machine's user publishing into another roadway's topics: the broker denies it
//!   (MQTT 5 reason 135, "not authorized", and "Denied PUBLISH" in its log); nothing
//!   arrives.
//!
//! Ignored in `cargo test`: it needs the `mosquitto` program; `.ci/mqtt.sh` installs it
//! from Debian and runs it.

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;
use cutmap_testkit::mosquitto::Broker;
use serde_json::Value;

const PY_PAHO: &str = "paho-mqtt==2.1.0";
const SCANS: u64 = 3;

fn start_broker(dir: &Path, port: u16) -> Broker {
    Broker::start(
        dir,
        port,
        &[("m1", "m1-pass"), ("office", "office-pass")],
        "user m1\ntopic write cutmap/v1/north/r1/m1/#\n\nuser office\ntopic read cutmap/v1/#\n",
        "",
    )
}

/// A twin run of `SCANS` scans publishing as machine m1 of roadway r1 with `user`/`pass`.
fn run_machine(dir: &Path, broker: u16, pass: &str) -> (PathBuf, LiveProc) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("mqtt.pw"), format!("{pass}\n")).unwrap();
    // A snapshot after every scan: the surface goes out with it, none is left for the exit.
    let config = live_toml(
        dir,
        free_port(),
        1,
        &format!(
            "\n[publish]\nsite = \"north\"\nroadway = \"r1\"\nmachine = \"m1\"\n\n[publish.mqtt]\nbroker = \"127.0.0.1:{broker}\"\nusername = \"m1\"\npassword_file = \"mqtt.pw\"\nqos = 1\n"
        ),
    );
    let state = dir.join("state");
    let mut live = LiveProc::start(&[
        OsStr::new("--twin"),
        OsStr::new("--twin-scans"),
        OsStr::new(&SCANS.to_string()),
        OsStr::new("--twin-period"),
        OsStr::new("1.0"),
        OsStr::new("--exit-after-scans"),
        OsStr::new(&SCANS.to_string()),
        OsStr::new("--state"),
        state.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
    ]);
    assert!(
        live.finish(Duration::from_secs(600)).success(),
        "cutmap-live failed"
    );
    (state, live)
}

fn outbox(state: &Path) -> Vec<Value> {
    std::fs::read_to_string(state.join("outbox.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
#[ignore = "needs Debian's mosquitto: .ci/mqtt.sh installs it and runs this"]
fn a_broker_gets_what_the_machine_publishes_and_refuses_what_its_acl_does_not_allow() {
    let (py, site) = python_with(PY_PAHO, "paho.mqtt.client", "py-mqtt");
    let dir = scratch("mqtt");
    let port = free_port();
    let broker = start_broker(&dir, port);

    let (ready, stop_file, out) = (dir.join("ready"), dir.join("stop"), dir.join("got.json"));
    let job = dir.join("job.json");
    std::fs::write(
        &job,
        serde_json::json!({
            "host": "127.0.0.1", "port": port, "user": "office", "password": "office-pass",
            "filter": "cutmap/v1/#", "ready": ready, "stop": stop_file, "out": out,
            "timeout_s": 900,
            "publish_as": {"user": "m1", "password": "m1-pass",
                           "topic": "cutmap/v1/north/r2/m1/scan", "payload": "{\"not\":\"allowed\"}"},
        })
        .to_string(),
    )
    .unwrap();
    let mut sub = Command::new(&py)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/mqtt_subscriber.py"
        ))
        .arg(&job)
        .env("PYTHONPATH", &site)
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while !ready.exists() {
        assert!(
            sub.try_wait().unwrap().is_none(),
            "the subscriber stopped before subscribing; the broker said:\n{}",
            broker.log()
        );
        assert!(
            Instant::now() < deadline,
            "the subscriber did not subscribe"
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    // The machine with its password, then one with a wrong one.
    let (state_a, live_a) = run_machine(&dir.join("a"), port, "m1-pass");
    let (state_b, live_b) = run_machine(&dir.join("b"), port, "not-the-password");

    std::fs::write(&stop_file, "").unwrap();
    assert!(sub.wait().unwrap().success(), "the subscriber failed");
    let got: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let log = broker.log();

    // A: every outbox line, in order, under its key, at QoS 1.
    let box_a = outbox(&state_a);
    assert!(box_a.len() as u64 > SCANS, "{} messages", box_a.len());
    let msgs = got["messages"].as_array().unwrap();
    let received: Vec<(String, Value)> = msgs
        .iter()
        .map(|m| {
            assert_eq!(m["qos"], 1, "{m}");
            (
                m["topic"].as_str().unwrap().to_string(),
                serde_json::from_str(m["text"].as_str().unwrap()).unwrap(),
            )
        })
        .collect();
    let expected: Vec<(String, Value)> = box_a
        .iter()
        .map(|m| {
            (
                format!("cutmap/v1/north/r1/m1/{}", m["kind"].as_str().unwrap()),
                m.clone(),
            )
        })
        .collect();
    let short = |v: &[(String, Value)]| -> Vec<String> {
        v.iter()
            .map(|(t, m)| format!("{t} seq {} {}", m["seq"], m["machine"]))
            .collect()
    };
    assert_eq!(
        short(&received),
        short(&expected),
        "the broker's messages are not machine A's outbox; the broker said:\n{log}"
    );
    assert!(
        received == expected,
        "a message's content differs from its outbox line"
    );
    assert!(live_a
        .log
        .iter()
        .any(|l| l.contains("MQTT") && l.contains("connected")));

    // B: refused, said so, mapped its scans all the same; nothing of it arrived (A's
    // messages alone were received, above).
    assert!(
        live_b
            .log
            .iter()
            .any(|l| l.contains("refused") && l.contains("MQTT")),
        "machine B did not say the broker refused it:\n{}",
        live_b.log.join("\n")
    );
    let st_b = state(&state_b);
    assert_eq!(
        outbox(&state_b)
            .iter()
            .filter(|m| m["kind"] == "scan")
            .count() as u64,
        SCANS,
        "machine B's scans: {st_b}"
    );

    // The ACL: m1 may not publish into r2.
    assert_eq!(got["publish_as_reason"], 135, "{got}");
    assert!(
        log.contains("Denied PUBLISH from test-publisher-m1"),
        "the broker did not log the denial:\n{log}"
    );
}

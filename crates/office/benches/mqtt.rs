//! The office's ingest through an MQTT broker, the whole process: `cargo bench -p
//! cutmap-office --bench mqtt` (needs Debian's `mosquitto`). A Mosquitto on loopback, one
//! `cutmap-office serve --mqtt` process into an SQLite file, and a publisher sending 100
//! machines' next 20 scans (a summary and a 14-section update each, 4,000 messages) at
//! QoS 1 as fast as the broker takes them; the time is from the first publish to the last
//! message in the database, read there. Measured with Mosquitto's default window of 20
//! unacknowledged messages per subscriber and a wider one (`max_inflight_messages`): the
//! office acknowledges a message only once its batch is committed, so the window bounds
//! each batch. Three runs each; the median is printed.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::batch;
use cutmap_messages::Origin;
use cutmap_office::store::Store;
use cutmap_testkit::mosquitto::Broker;
use rumqttc::{Client, Event, MqttOptions, Packet, QoS};

const MACHINES: usize = 100;
const SCANS: usize = 20;

fn main() {
    println!("| broker window (messages) | summaries (with their sections) stored per second, median of 3 | publisher done after, s |");
    println!("|---|---|---|");
    for window in [20, 1000] {
        let mut runs: Vec<(f64, f64)> = (0..3).map(|_| run(window)).collect();
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (rate, published) = runs[1];
        println!("| {window} | {rate:.0} | {published:.2} |");
    }
}

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

fn stored(db: &str) -> u64 {
    Store::open(db)
        .and_then(|mut s| s.machines())
        .map(|m| m.values().map(|v| v.0).sum())
        .unwrap_or(0)
}

/// One run: (summaries stored per second, s until the publisher had every PUBACK).
fn run(window: usize) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let _broker = Broker::start(
        dir.path(),
        port,
        &[("office", "office-pass"), ("m", "m-pass")],
        "user office\ntopic read cutmap/v1/#\n\nuser m\ntopic write cutmap/v1/#\n",
        &format!("max_inflight_messages {window}\nmax_queued_messages 0\nlog_type error\n"),
    );
    let db = dir.path().join("office.sqlite").display().to_string();
    Store::migrate(&db).unwrap();
    let pw = dir.path().join("office.pw");
    std::fs::write(&pw, "office-pass\n").unwrap();
    let log = dir.path().join("office.log");
    let mut office = Command::new(env!("CARGO_BIN_EXE_cutmap-office"))
        .args(["serve", "--db", &db, "--site", "north", "--mqtt"])
        .arg(format!("127.0.0.1:{port}"))
        .args(["--mqtt-user", "office", "--mqtt-password-file"])
        .arg(&pw)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    wait_for(&log, "session kept");

    let machines: Vec<Origin> = (0..MACHINES)
        .map(|i| Origin::new("north", &format!("r{}", i % 20), &format!("m{i}")).unwrap())
        .collect();
    let mut seq = 0;
    let msgs: Vec<_> = (0..SCANS)
        .flat_map(|_| batch(&machines, &mut seq))
        .map(|e| (e.key(), e.encode()))
        .collect();
    let total = msgs.len();
    let mut o = MqttOptions::new("bench-publisher", "127.0.0.1", port);
    o.set_credentials("m", "m-pass");
    o.set_inflight(1000);
    o.set_max_packet_size(16 << 20, 16 << 20);
    let (client, mut conn) = Client::new(o, total + 16);
    let t0 = Instant::now();
    let acks = std::thread::spawn(move || {
        let mut n = 0;
        for e in conn.iter() {
            if let Ok(Event::Incoming(Packet::PubAck(_))) = e {
                n += 1;
                if n == total {
                    return t0.elapsed().as_secs_f64();
                }
            }
        }
        f64::NAN
    });
    for (k, m) in msgs {
        client.publish(k, QoS::AtLeastOnce, false, m).unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(600);
    while stored(&db) < total as u64 {
        assert!(Instant::now() < deadline, "the office did not store all");
        std::thread::sleep(Duration::from_millis(5));
    }
    let t = t0.elapsed().as_secs_f64();
    let published = acks.join().unwrap();
    let _ = client.disconnect();
    let _ = office.kill();
    let _ = office.wait();
    ((total / 2) as f64 / t, published)
}

fn wait_for(log: &Path, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(log)
        .unwrap_or_default()
        .contains(what)
    {
        assert!(Instant::now() < deadline, "{}: no {what:?}", log.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

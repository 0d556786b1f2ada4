//! A machine that no longer has what the office asks for (its outbox turned over while the
//! office was away): the office stores what the machine still has, notes the rest lost
//! once — in the store, where `cutmap-office status` shows it — and a restarted office
//! does not ask for it again. The machine is a real Zenoh peer on loopback whose history
//! queryable answers as `cutmap live`'s does (docs/messages.md) from an outbox holding
//! seqs 5..=8 only.

mod common;

use std::time::{Duration, Instant};

use common::*;
use cutmap_messages::{Body, Envelope, Origin, ScanSummary};
use zenoh::Wait;

fn wait_until(what: &str, log: &Proc, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !done() {
        assert!(Instant::now() < deadline, "no {what}:\n{}", log.log());
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn what_the_machine_no_longer_has_is_noted_lost_once_and_not_asked_for_again() {
    let dir = scratch("lost");
    let port = free_port();
    let origin = Origin::new(SITE, "r1", "m1").unwrap();
    let outbox: Vec<Envelope> = (5..=8)
        .map(|s| {
            let scan = ScanSummary {
                map_scan: Some(s),
                outcome: "mapped".into(),
                ..Default::default()
            };
            Envelope::new(origin.clone(), s, 1.8e9 + s as f64, Body::Scan(scan))
        })
        .collect();

    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let machine = zenoh::open(c).wait().unwrap();
    let asked = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let (key, answers, log) = (origin.history_key(), outbox.clone(), asked.clone());
    let _history = machine
        .declare_queryable(origin.history_key())
        .callback(move |q| {
            log.lock()
                .unwrap()
                .push(q.parameters().as_str().to_string());
            let since: u64 = match q.parameters().get("since") {
                Some(n) => n.parse().unwrap(),
                None if q.parameters().contains_key("last") => 7,
                None => 0,
            };
            for e in answers.iter().filter(|e| e.seq > since) {
                q.reply(key.clone(), e.encode()).wait().unwrap();
            }
        })
        .wait()
        .unwrap();

    let db = dir.join("office.sqlite").display().to_string();
    let office_exe = program("cutmap-office", "cutmap-office");
    let serve = |n: usize| {
        Proc::start(
            &office_exe,
            &[
                "serve".into(),
                "--db".into(),
                db.clone(),
                "--site".into(),
                SITE.into(),
                "--connect".into(),
                format!("tcp/127.0.0.1:{port}"),
                "--sweep-s".into(),
                "0.5".into(),
            ],
            dir.join(format!("office{n}.log")),
        )
    };

    // First run: told of seq 8, the office asks for all from 1 and gets 5..=8.
    let mut office = serve(1);
    wait_until("4 stored and 1..=4 lost", &office, || {
        stored(&db) == 4 && office.log().contains("messages 1..=4 did not come")
    });
    office.term();
    assert!(office.log().contains(", lost 4,"), "{}", office.log());
    let status = std::process::Command::new(&office_exe)
        .args(["status", "--db", &db])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "{text}");
    assert_eq!(
        text.trim(),
        format!("{origin}: 4 messages, last seq 8; lost for good 1..=4")
    );

    // Restarted: what it holds and what is lost leave no gap, so it asks only past 8.
    asked.lock().unwrap().clear();
    let mut office = serve(2);
    wait_until("sweeps", &office, || {
        asked
            .lock()
            .unwrap()
            .iter()
            .filter(|p| p.as_str() == "since=8")
            .count()
            >= 2
    });
    office.term();
    let log = office.log();
    assert!(log.contains(", lost 0,"), "{log}");
    assert!(!log.contains("did not come"), "{log}");
    let asked = asked.lock().unwrap().clone();
    assert!(!asked.iter().any(|p| p.as_str() == "since=0"), "{asked:?}");
    assert_eq!(stored(&db), 4);
}

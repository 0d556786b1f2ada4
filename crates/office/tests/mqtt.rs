//! Two offices share a site's ingest through an MQTT broker no one here wrote (Debian's
//! Mosquitto on loopback, a password file and an ACL): three `cutmap-live --twin` machines
//! publish with `[publish.mqtt]` at QoS 1, and two `cutmap-office serve --mqtt …
//! --mqtt-group offices` processes hold one shared subscription, so the broker hands each
//! message to one of them. One office is killed (SIGKILL) in the middle and started again
//! under its client id. Afterwards the database holds every message of every machine's
//! outbox once, each office stored a part, and a section asked for by roadway and
//! chainage is the machine's own. A message of a roadway the offices do not keep, and one
//! that is no message, are refused and logged; an office with a wrong password is refused
//! by the broker and says so.
//!
//! Ignored in `cargo test`: it needs the `mosquitto` program; `.ci/mqtt.sh` installs it
//! from Debian and runs it.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use cutmap_messages::{Body, Envelope, Origin, ScanSummary};
use cutmap_office::store::{unix_now, Store};
use cutmap_testkit::mosquitto::Broker;
use rumqttc::{Client, MqttOptions, QoS};

fn office(dir: &Path, db: &str, broker: u16, id: &str, password: &str, n: usize) -> Proc {
    let pw = dir.join(format!("{id}-{n}.pw"));
    std::fs::write(&pw, format!("{password}\n")).unwrap();
    Proc::start(
        &PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office")),
        &[
            "serve".into(),
            "--db".into(),
            db.to_string(),
            "--site".into(),
            SITE.into(),
            "--roadways".into(),
            "r0,r1,r2".into(),
            "--mqtt".into(),
            format!("127.0.0.1:{broker}"),
            "--mqtt-user".into(),
            "office".into(),
            "--mqtt-password-file".into(),
            pw.display().to_string(),
            "--mqtt-client-id".into(),
            id.into(),
            "--mqtt-group".into(),
            "offices".into(),
        ],
        dir.join(format!("{id}-{n}.log")),
    )
}

/// "stored N" of an office's last line.
fn stored_by(p: &Proc) -> u64 {
    let log = p.log();
    let line = log
        .lines()
        .rfind(|l| l.starts_with("cutmap-office: stored "))
        .unwrap_or_else(|| panic!("{}: no summary:\n{log}", p.log.display()));
    line["cutmap-office: stored ".len()..]
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
#[ignore = "needs Debian's mosquitto: .ci/mqtt.sh installs it and runs this"]
fn two_offices_share_three_machines_through_mosquitto_one_killed_midway() {
    let dir = scratch("mqtt-site");
    let db = dir.join("office.sqlite").display().to_string();
    Store::migrate(&db).unwrap();
    let port = free_port();
    let mut acl = String::from("user office\ntopic read cutmap/v1/north/#\n\n");
    let mut users = vec![("office", "office-pass"), ("m9", "m9-pass")];
    let names: Vec<(String, String)> = (0..3)
        .map(|i| (format!("m{i}"), format!("m{i}-pass")))
        .collect();
    for (i, (u, p)) in names.iter().enumerate() {
        users.push((u, p));
        acl += &format!("user {u}\ntopic write cutmap/v1/north/r{i}/{u}/#\n\n");
    }
    acl += "user m9\ntopic write cutmap/v1/north/r9/m9/#\n";
    // QoS 1 messages for an office away are kept for it (Mosquitto's default is 1,000).
    let broker = Broker::start(&dir, port, &users, &acl, "max_queued_messages 100000\n");

    let machines = machines(&dir);
    let mut office_a = office(&dir, &db, port, "office-a", "office-pass", 1);
    let mut office_b = office(&dir, &db, port, "office-b", "office-pass", 1);
    let mut intruder = office(&dir, &db, port, "office-c", "not-the-password", 1);
    // Both subscribed before the machines publish: a shared group's message goes to
    // whoever is in it then.
    let deadline = Instant::now() + Duration::from_secs(60);
    while !(office_a.log().contains("session kept") && office_b.log().contains("session kept")) {
        assert!(
            Instant::now() < deadline,
            "the offices did not connect:\n{}\n{}\n{}",
            office_a.log(),
            office_b.log(),
            broker.log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    for (i, (_, p)) in names.iter().enumerate() {
        std::fs::write(dir.join(format!("m{i}.pw")), format!("{p}\n")).unwrap();
    }
    let mut lives = start_machines(&dir, &machines, |i| {
        format!(
            "\n[publish.mqtt]\nbroker = \"127.0.0.1:{port}\"\nusername = \"m{i}\"\npassword_file = \"m{i}.pw\"\nqos = 1\n"
        )
    });

    // Mid-ingest: kill -9 office A, keep it away for a while, start it again.
    let deadline = Instant::now() + Duration::from_secs(300);
    while stored(&db) < 6 {
        assert!(
            Instant::now() < deadline,
            "the offices stored nothing:\n{}\n{}\n{}",
            office_a.log(),
            office_b.log(),
            broker.log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    office_a.kill();
    std::thread::sleep(Duration::from_secs(4));
    let mut office_a2 = office(&dir, &db, port, "office-a", "office-pass", 2);

    // m9 may write its own topics, but r9 is no roadway of these offices.
    let (forger, mut conn) = Client::new(
        {
            let mut o = MqttOptions::new("forger-m9", "127.0.0.1", port);
            o.set_credentials("m9", "m9-pass");
            o
        },
        64,
    );
    // Its event loop; it ends with the test.
    std::thread::spawn(move || for _ in conn.iter().take_while(|e| e.is_ok()) {});
    let forged = Envelope::new(
        Origin::new(SITE, "r9", "m9").unwrap(),
        1,
        unix_now(),
        Body::Scan(ScanSummary::default()),
    );
    let mut forged_once = false;
    wait_all_in(
        &db,
        &machines,
        || {
            format!(
                "{}\n{}\n{}\n{}",
                office_a2.log(),
                office_b.log(),
                lives.iter().map(Proc::log).collect::<Vec<_>>().join("\n"),
                broker.log()
            )
        },
        || {
            if !forged_once {
                forged_once = true;
                for _ in 0..2 {
                    forger
                        .publish(forged.key(), QoS::AtLeastOnce, false, forged.encode())
                        .unwrap();
                    forger
                        .publish(
                            "cutmap/v1/north/r9/m9/scan",
                            QoS::AtLeastOnce,
                            false,
                            b"{\"v\":1,\"seq\":".to_vec(),
                        )
                        .unwrap();
                }
            }
        },
    );
    // The forged ones: they reach an office (QoS 1 through the group) before it stops.
    let deadline = Instant::now() + Duration::from_secs(60);
    let refused = |logs: &str| {
        logs.contains("roadway \"r9\" is not one of this office's")
            && logs.contains("refused: key cutmap/v1/north/r9/m9/scan: byte")
    };
    while !refused(&format!("{}{}", office_a2.log(), office_b.log())) {
        assert!(
            Instant::now() < deadline,
            "the forged messages were not refused:\n{}\n{}",
            office_a2.log(),
            office_b.log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = forger.disconnect();
    office_a2.term();
    office_b.term();
    intruder.term();
    for l in &mut lives {
        l.term();
    }

    let mut store = Store::open(&db).unwrap();
    assert_every_outbox_stored_once(&mut store, &machines);
    assert!(store.machines().unwrap().keys().all(|o| o.roadway != "r9"));
    // The work was shared: each office (A before or after its kill, and B) stored a part.
    let total = store.machines().unwrap().values().map(|v| v.0).sum::<u64>();
    let b = stored_by(&office_b);
    assert!(b > 0, "office B stored nothing:\n{}", office_b.log());
    assert!(b < total, "office B stored all {total}: nothing was shared");
    // A's session outlived its kill: the broker kept its subscription (and what it held).
    assert!(
        office_a2.log().contains("session kept: true"),
        "{}",
        office_a2.log()
    );
    for p in [&office_a2, &office_b] {
        assert!(p.log().contains(", conflicts 0"), "{}", p.log());
    }
    // The intruder: refused by the broker, and said so; it stored nothing.
    assert!(
        intruder.log().contains("refused office-c"),
        "{}",
        intruder.log()
    );
    assert_eq!(stored_by(&intruder), 0);
}

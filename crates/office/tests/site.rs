//! A site of three machines: three `cutmap-live --twin` processes on three roadways publish
//! over a real Zenoh session to one `cutmap-office`, which is killed (SIGKILL) in the middle
//! and started again. Afterwards the database holds every message each machine's outbox
//! holds, once, and a section asked for by roadway and chainage is, field by field, the one
//! in that machine's own `state.json`; the unrolled map put together from the surface rows
//! is, to the millimetre, the machine's own map, drawn alike by `cutmap-office map` and the
//! office's page. A forged message (an unknown roadway, garbage) is
//! refused and logged.

mod common;
mod pg;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::*;
use cutmap_messages::{Body, Envelope, Origin, ScanSummary};
use cutmap_office::store::{unix_now, Store};
use zenoh::Wait;

fn office(dir: &Path, db: &str, machines: &[Machine], n: usize) -> Proc {
    let connect: Vec<String> = machines
        .iter()
        .map(|m| format!("tcp/127.0.0.1:{}", m.port))
        .collect();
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
            "--connect".into(),
            connect.join(","),
            "--sweep-s".into(),
            "0.5".into(),
        ],
        dir.join(format!("office{n}.log")),
    )
}

#[test]
fn three_machines_one_office_killed_midway_nothing_lost_nothing_doubled() {
    let dir = scratch("site");
    let db = dir.join("office.sqlite").display().to_string();
    site(&dir, &db);
}

#[test]
#[ignore = "needs a PostgreSQL server: .ci/run starts one (.ci/postgres.sh) and runs this with --ignored"]
fn three_machines_into_postgresql_as_the_office_role() {
    let dir = scratch("site-pg");
    let roles = pg::fresh();
    cutmap_office::store::Store::migrate(&roles.owner).unwrap();
    pg::grant(&roles);
    site(&dir, &roles.writer);
}

fn site(dir: &Path, db: &str) {
    let dir = dir.to_path_buf();
    let machines = machines(&dir);
    let mut office_proc = office(&dir, db, &machines, 1);
    let mut lives = start_machines(&dir, &machines, |_| String::new());

    // Mid-ingest: some messages stored, the machines still mapping: kill -9 the office,
    // keep it away for a while (what the machines put meanwhile goes nowhere), restart it.
    let deadline = std::time::Instant::now() + Duration::from_secs(300);
    while stored(db) < 6 {
        assert!(
            std::time::Instant::now() < deadline,
            "the office stored nothing:\n{}",
            office_proc.log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    office_proc.kill();
    let killed_at = unix_now();
    std::thread::sleep(Duration::from_secs(4));
    let restarted_at = unix_now();
    let mut office_proc = office(&dir, db, &machines, 2);

    // A forged message for a roadway the office does not keep, and one that is no message.
    let s = zenoh::open({
        let mut c = zenoh::Config::default();
        c.insert_json5(
            "connect/endpoints",
            &format!("[\"tcp/127.0.0.1:{}\"]", machines[0].port),
        )
        .unwrap();
        c.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        c
    })
    .wait()
    .unwrap();
    let forged = Envelope::new(
        Origin::new(SITE, "r9", "m9").unwrap(),
        1,
        unix_now(),
        Body::Scan(ScanSummary::default()),
    );

    // Every machine maps all its scans; the office holds every message of every outbox.
    wait_all_in(
        db,
        &machines,
        || {
            format!(
                "{}\n{}",
                office_proc.log(),
                lives.iter().map(Proc::log).collect::<Vec<_>>().join("\n")
            )
        },
        || {
            s.put(forged.key(), forged.encode()).wait().unwrap();
            s.put("cutmap/v1/north/r0/m0/scan", b"{\"v\":1,\"seq\":".to_vec())
                .wait()
                .unwrap();
        },
    );
    std::thread::sleep(Duration::from_secs(1));
    office_proc.term();
    for l in &mut lives {
        l.term();
    }
    drop(s);

    let mut store = Store::open(db).unwrap();
    let log = format!(
        "{}\n{}",
        std::fs::read_to_string(dir.join("office1.log")).unwrap(),
        office_proc.log()
    );
    assert_every_outbox_stored_once(&mut store, &machines);
    assert_the_office_map_is_each_machines(db, &machines, &dir);
    assert_the_page_draws_each_roadway(db, &machines, &dir);
    if !db.starts_with("postgres") {
        assert_damaged_rows_are_named(db, &machines, &dir);
    }
    // The forged ones: refused, logged, not stored.
    assert!(store.machines().unwrap().keys().all(|o| o.roadway != "r9"));
    assert!(
        log.contains("roadway \"r9\" is not one of this office's"),
        "{log}"
    );
    assert!(
        log.contains("refused: key cutmap/v1/north/r0/m0/scan: byte"),
        "{log}"
    );
    // The restarted office caught up what the machines sent while it was down: messages
    // made between the kill and the restart, stored after it.
    let caught_up = store
        .count_made_stored_after((killed_at, restarted_at), restarted_at)
        .unwrap();
    assert!(
        caught_up > 0,
        "no message of the office's down time was caught up"
    );
    let last = office_proc.log();
    assert!(
        !last.contains("no longer in the machine's outbox"),
        "{last}"
    );
    assert!(last.contains(", lost 0"), "{last}");
    // A log sent to a file is plain text: no terminal colour codes.
    assert!(!last.contains('\x1b'), "{last:?}");
}

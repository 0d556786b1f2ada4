//! A machine's link to the office cut for a minute: a `cutmap-live --twin` machine keeps
//! mapping while the relay between it and `cutmap-office` swallows every byte (no close,
//! no reset: each end finds out by its own lease); when the link is mended the office
//! reconnects, asks the machine's history for what it missed, and the database holds
//! every message of the machine's outbox once — those made during the cut among them,
//! stored after it — and a section asked for by chainage is the machine's own.

mod common;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use common::relay::Relay;
use common::*;
use cutmap_office::store::{unix_now, Store};

/// Six scans (the twin's roadway) twelve seconds apart: the machine maps on through the
/// whole minute.
const PACE: (usize, f64) = (6, 12.0);
const CUT: Duration = Duration::from_secs(60);

#[test]
fn a_link_cut_for_a_minute_loses_nothing_and_doubles_nothing() {
    let dir = scratch("link");
    let db = dir.join("office.sqlite").display().to_string();
    let machines: Vec<Machine> = machines(&dir).into_iter().take(1).collect();
    let relay = Relay::start(machines[0].port);
    let mut office = Proc::start(
        &PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office")),
        &[
            "serve".into(),
            "--db".into(),
            db.clone(),
            "--site".into(),
            SITE.into(),
            "--roadways".into(),
            "r0".into(),
            "--connect".into(),
            format!("tcp/127.0.0.1:{}", relay.port),
            "--sweep-s".into(),
            "0.5".into(),
        ],
        dir.join("office.log"),
    );
    let mut lives =
        start_machines_paced(&dir, &machines, PACE, |_| String::new(), |_| String::new());
    let logs = || format!("{}\n{}", office.log(), lives[0].log());

    // The link carries the first scan's messages; then it is cut.
    let deadline = Instant::now() + Duration::from_secs(300);
    while stored(&db) < 3 {
        assert!(Instant::now() < deadline, "nothing stored:\n{}", logs());
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(relay.carried() > 0);
    let cut_at = unix_now();
    relay.cut();
    std::thread::sleep(CUT);

    // The cut was a cut: nothing the machine made during it reached the office.
    let made_during = |m: &Machine, upto: f64| {
        outbox_lines(m)
            .iter()
            .filter(|e| e.time_unix_s > cut_at + 0.5 && e.time_unix_s < upto)
            .count() as u64
    };
    let mended_at = unix_now();
    let during = made_during(&machines[0], mended_at);
    assert!(
        during > 0,
        "the machine made nothing during the cut:\n{}",
        logs()
    );
    assert_eq!(
        Store::open(&db)
            .unwrap()
            .count_made_stored_after((cut_at + 0.5, mended_at), 0.0)
            .unwrap(),
        0,
        "messages passed the cut"
    );
    relay.mend();

    wait_all_in_of(&db, &machines, PACE.0, logs, || {});
    office.term();
    lives[0].term();

    let mut store = Store::open(&db).unwrap();
    assert_every_outbox_stored_once(&mut store, &machines);
    // What was made during the cut came after it, all of it.
    assert_eq!(
        store
            .count_made_stored_after((cut_at + 0.5, mended_at), mended_at)
            .unwrap(),
        during
    );
    let log = office.log();
    assert!(!log.contains("no longer in the machine's outbox"), "{log}");
    assert!(log.contains(", lost 0"), "{log}");
}

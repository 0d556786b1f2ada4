//! The office's Zenoh links.
//!
//! - A machine's link cut for a minute: a `cutmap-live --twin` machine keeps mapping while
//!   the relay between it and `cutmap-office` swallows every byte (no close, no reset:
//!   each end finds out by its own lease); when the link is mended the office reconnects,
//!   asks the machine's history for what it missed, and the database holds every message
//!   of the machine's outbox once — those made during the cut among them, stored after
//!   it — and a section asked for by chainage is the machine's own.
//! - Who may speak: the office listens with a user–password dictionary and access
//!   control (Zenoh's own); two machines connect as themselves and every message of
//!   theirs is stored once, while a peer with a wrong password, one with none, and a
//!   machine with its own password putting another's keys are refused, stored nowhere,
//!   and named in the office's log.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::relay::Relay;
use common::*;
use cutmap_office::store::{unix_now, Store};

/// Six scans (the twin's roadway) twelve seconds apart: the machine maps on through the
/// whole minute.
const PACE: (usize, f64) = (6, 12.0);
const CUT: Duration = Duration::from_secs(60);

/// `cutmap-office serve` of the site's `roadways`, asking every half second, its Zenoh
/// links as `links` says; its log in `dir/office.log`.
fn office(dir: &Path, db: &str, roadways: &str, links: &[String]) -> Proc {
    let mut args: Vec<String> = ["serve", "--db", db, "--site", SITE, "--roadways", roadways]
        .map(String::from)
        .to_vec();
    args.extend(["--sweep-s".into(), "0.5".into()]);
    args.extend_from_slice(links);
    Proc::start(
        &PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office")),
        &args,
        dir.join("office.log"),
    )
}

#[test]
fn a_link_cut_for_a_minute_loses_nothing_and_doubles_nothing() {
    let dir = scratch("link");
    let db = dir.join("office.sqlite").display().to_string();
    let machines: Vec<Machine> = machines(&dir).into_iter().take(1).collect();
    let relay = Relay::start(machines[0].port);
    let mut office = office(
        &dir,
        &db,
        "r0",
        &["--connect".into(), format!("tcp/127.0.0.1:{}", relay.port)],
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

/// A Zenoh peer of the test that connects to the office, presenting `credentials`.
fn peer(port: u16, credentials: Option<(&str, &str)>) -> zenoh::Session {
    use zenoh::Wait;
    let mut c = zenoh::Config::default();
    let mut set = |k: &str, v: String| c.insert_json5(k, &v).unwrap();
    set("connect/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]"));
    set("scouting/multicast/enabled", "false".into());
    if let Some((user, password)) = credentials {
        set("transport/auth/usrpwd/user", format!("{user:?}"));
        set("transport/auth/usrpwd/password", format!("{password:?}"));
    }
    zenoh::open(c).wait().unwrap()
}

#[test]
fn machines_prove_who_they_are_and_speak_only_for_themselves() {
    use cutmap_messages::{Body, Envelope, Origin, ScanSummary};
    use zenoh::Wait;

    let dir = scratch("auth");
    let db = dir.join("office.sqlite").display().to_string();
    let machines: Vec<Machine> = machines(&dir).into_iter().take(2).collect();
    let users = dir.join("users.txt");
    std::fs::write(&users, "m0:pw-of-m0\nm1:pw-of-m1\n").unwrap();
    for i in 0..2 {
        std::fs::write(dir.join(format!("zenoh{i}.pw")), format!("pw-of-m{i}\n")).unwrap();
        // Who may connect to the machine: its twin lidar, which presents the machine's
        // own user (Zenoh's check works both ways).
        std::fs::write(
            dir.join(format!("zenoh-users{i}.txt")),
            format!("m{i}:pw-of-m{i}\n"),
        )
        .unwrap();
    }
    let port = free_port();
    let mut office = office(
        &dir,
        &db,
        "r0,r1,r2",
        &[
            "--listen".into(),
            format!("tcp/127.0.0.1:{port}"),
            "--zenoh-users".into(),
            users.display().to_string(),
        ],
    );
    // The machines connect to the office as themselves (the password file beside their
    // live.toml).
    let mut lives = start_machines_paced(
        &dir,
        &machines,
        (SCANS, 1.5),
        |i| {
            format!(
                "connect = [\"tcp/127.0.0.1:{port}\"]\nuser = \"m{i}\"\npassword_file = \"zenoh{i}.pw\"\nusers_file = \"zenoh-users{i}.txt\""
            )
        },
        |_| String::new(),
    );

    // Three who try to speak for a machine: one with a wrong password, one with none, and
    // m0 with its own password putting m1's key (and a machine's the site has none of).
    let forged = |roadway: &str, machine: &str| {
        let e = Envelope::new(
            Origin::new(SITE, roadway, machine).unwrap(),
            10_000,
            unix_now(),
            Body::Scan(ScanSummary::default()),
        );
        (e.key(), e.encode())
    };
    let wrong = peer(port, Some(("m1", "guess")));
    let none = peer(port, None);
    let m0 = peer(port, Some(("m0", "pw-of-m0")));

    wait_all_in(
        &db,
        &machines,
        || {
            format!(
                "{}\n{}",
                office.log(),
                lives.iter().map(Proc::log).collect::<Vec<_>>().join("\n")
            )
        },
        || {
            for (s, (key, bytes)) in [
                (&wrong, forged("r1", "m1")),
                (&none, forged("r0", "m0")),
                (&m0, forged("r1", "m1")),
                (&m0, forged("r2", "m2")),
            ] {
                s.put(key, bytes).wait().unwrap();
            }
        },
    );
    std::thread::sleep(Duration::from_secs(2));
    office.term();
    for l in &mut lives {
        l.term();
    }

    // The machines' own messages, every one once; none of the forged.
    let mut store = Store::open(&db).unwrap();
    assert_every_outbox_stored_once(&mut store, &machines);
    let origins: Vec<Origin> = store.machines().unwrap().keys().cloned().collect();
    assert_eq!(
        origins,
        machines
            .iter()
            .map(|m| m.origin.clone())
            .collect::<Vec<_>>()
    );
    // Refused by Zenoh, and said so in the office's log.
    let log = office.log();
    for want in [
        "refused a Zenoh link: UsrPwd extension - Recv OpenSyn. Invalid password.",
        "refused a Zenoh link: UsrPwd extension - Recv InitSyn. Expected extension.",
        "refused by Zenoh access control:",
        "is unauthorized to Put (ingress) on cutmap/v1/north/r1/m1/scan",
        "is unauthorized to Put (ingress) on cutmap/v1/north/r2/m2/scan",
    ] {
        assert!(log.contains(want), "no {want:?} in:\n{log}");
    }
    assert!(log.contains(", lost 0"), "{log}");
    // What the machines themselves do is allowed: no refusal of theirs (their sessions'
    // subscriptions to their own lidar topics reach the office too).
    assert!(!log.contains("Subscriber (ingress)"), "{log}");
    // And the machines tried no links among themselves (each would refuse the other).
    for l in &lives {
        assert!(!l.log().contains("ERROR zenoh"), "{}", l.log());
    }
}

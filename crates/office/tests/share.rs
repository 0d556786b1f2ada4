//! Two offices divide a site's roadways over Zenoh (`cutmap-office serve --share-as`):
//! three `cutmap-live --twin` machines on three roadways, office A listening and connected
//! to them, office B connected to them and to A, both writing one database. Each office
//! sees the other's liveliness token, each stores only its roadways and passes over the
//! rest; office B is killed (SIGKILL) while the machines still map, A hears it go, takes
//! B's roadways and asks their outboxes for what B did not store. Afterwards the
//! database holds every message of every outbox once, and what B's roadways made after
//! the kill is among it.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use cutmap_office::share::owner;
use cutmap_office::store::{unix_now, Store};

/// Six scans 4 s apart: the machines map on after B is killed.
const PACE: (usize, f64) = (6, 4.0);

fn office(dir: &Path, db: &str, id: &str, links: &[String]) -> Proc {
    let mut args: Vec<String> = [
        "serve",
        "--db",
        db,
        "--site",
        SITE,
        "--sweep-s",
        "0.5",
        "--share-as",
        id,
    ]
    .map(String::from)
    .to_vec();
    args.extend_from_slice(links);
    Proc::start(
        &PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office")),
        &args,
        dir.join(format!("office-{id}.log")),
    )
}

/// The number after `what` in the office's summary line.
fn summary(p: &Proc, what: &str) -> u64 {
    let log = p.log();
    let line = log
        .lines()
        .rfind(|l| l.starts_with("cutmap-office: stored "))
        .unwrap_or_else(|| panic!("{}: no summary:\n{log}", p.log.display()));
    let at = line.find(what).unwrap_or_else(|| panic!("{what}: {line}")) + what.len();
    line[at..]
        .split(',')
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

fn wait_for(what: &str, mut done: impl FnMut() -> bool, logs: impl Fn() -> String) {
    let deadline = Instant::now() + Duration::from_secs(300);
    while !done() {
        assert!(Instant::now() < deadline, "{what}:\n{}", logs());
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn two_offices_divide_three_roadways_and_one_killed_leaves_its_part_to_the_other() {
    let dir = scratch("share");
    let db = dir.join("office.sqlite").display().to_string();
    Store::migrate(&db).unwrap();
    let machines = machines(&dir);
    let b_keeps: Vec<String> = (0..3)
        .map(|i| format!("r{i}"))
        .filter(|r| owner(["a", "b"], r) == Some("b"))
        .collect();
    assert!(
        (1..3).contains(&b_keeps.len()),
        "ids a and b do not divide r0..r2 ({b_keeps:?}): pick others"
    );
    let to_machines: Vec<String> = machines
        .iter()
        .map(|m| format!("tcp/127.0.0.1:{}", m.port))
        .collect();
    let a_at = format!("tcp/127.0.0.1:{}", free_port());
    let mut a = office(
        &dir,
        &db,
        "a",
        &[
            "--listen".into(),
            a_at.clone(),
            "--connect".into(),
            to_machines.join(","),
        ],
    );
    let mut b = office(
        &dir,
        &db,
        "b",
        &[
            "--connect".into(),
            format!("{a_at},{}", to_machines.join(",")),
        ],
    );
    let both = format!("offices sharing site {SITE}: a, b;");
    wait_for(
        "the offices did not see each other",
        || a.log().contains(&both) && b.log().contains(&both),
        || format!("{}\n{}", a.log(), b.log()),
    );
    let mut lives =
        start_machines_paced(&dir, &machines, PACE, |_| String::new(), |_| String::new());
    let logs = |a: &Proc, b: &Proc, lives: &[Proc]| {
        format!(
            "{}\n{}\n{}",
            a.log(),
            b.log(),
            lives.iter().map(Proc::log).collect::<Vec<_>>().join("\n")
        )
    };

    // Both store while the machines map (each machine's first messages in); then B is
    // killed.
    let held = |m: &Machine| {
        Store::open(&db)
            .and_then(|mut s| s.seqs(&m.origin))
            .map_or(0, |s| s.len())
    };
    wait_for(
        "not every machine's messages stored",
        || machines.iter().all(|m| held(m) >= 2),
        || logs(&a, &b, &lives),
    );
    let scans_done = |m: &Machine| {
        std::fs::read_to_string(m.state.join("events.jsonl"))
            .unwrap_or_default()
            .lines()
            .count()
    };
    assert!(
        machines.iter().any(|m| scans_done(m) < PACE.0 - 2),
        "the machines were done before the kill: make them slower"
    );
    let said_before = a.log().len();
    b.kill();
    let killed_at = unix_now();
    wait_for(
        "A did not hear B go",
        || a.log()[said_before..].contains(&format!("offices sharing site {SITE}: a;")),
        || logs(&a, &b, &lives),
    );
    wait_all_in_of(&db, &machines, PACE.0, || logs(&a, &b, &lives), || {});
    a.term();
    for l in &mut lives {
        l.term();
    }

    let mut store = Store::open(&db).unwrap();
    assert_every_outbox_stored_once(&mut store, &machines);
    // B's roadways made messages after B was gone: A stored them.
    let after: usize = machines
        .iter()
        .filter(|m| b_keeps.contains(&m.origin.roadway))
        .map(|m| {
            outbox_lines(m)
                .iter()
                .filter(|e| e.time_unix_s > killed_at + 0.5)
                .count()
        })
        .sum();
    assert!(
        after > 0,
        "B's roadways made nothing after the kill:\n{}",
        logs(&a, &b, &lives)
    );
    // While B was there, A passed B's roadways over, and said whose they were.
    assert!(summary(&a, "other offices' ") > 0, "{}", a.log());
    assert!(summary(&a, "stored ") > 0, "{}", a.log());
    assert!(a.log().contains(", conflicts 0"), "{}", a.log());
    // Each heard of every roadway after it saw the other: each named the same owner.
    for r in ["r0", "r1", "r2"] {
        let bs = b_keeps.iter().any(|k| k == r);
        for (p, mine) in [(&a, !bs), (&b, bs)] {
            let whose = if mine {
                "this office"
            } else {
                "another office"
            };
            let said = format!("roadway {r} heard of: kept by {whose}");
            assert!(p.log().contains(&said), "{said}:\n{}", p.log());
        }
    }
}

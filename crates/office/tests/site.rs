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
use std::process::Command;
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
    // The 3D cells of 6–9 m asked of machine r1 while it runs; asked again, stored once.
    let cells = ask_cells(db, &machines[1], (6.0, 9.0));
    assert_eq!(cells["machines"], serde_json::json!(["m1"]), "{cells}");
    assert!(cells["chunks"].as_u64().unwrap() >= 3, "{cells}");
    assert_eq!(cells["stored"], cells["chunks"], "{cells}");
    let again = ask_cells(db, &machines[1], (6.5, 8.5));
    assert_eq!(again["stored"], 0, "{again}");
    assert_eq!(again["duplicate"], cells["chunks"], "{again}");
    // A range the map does not reach: the machine says so, and the command fails.
    let beyond = Command::new(env!("CARGO_BIN_EXE_cutmap-office"))
        .args(cells_args(db, &machines[1], (500.0, 501.0)))
        .output()
        .unwrap();
    assert!(!beyond.status.success());
    let why = String::from_utf8_lossy(&beyond.stderr);
    assert!(
        why.contains("no occupied cell of the map lies there"),
        "{why}"
    );
    office_proc.term();
    for l in &mut lives {
        l.term();
    }
    drop(s);
    assert_the_cells_are_the_machines_own(db, &machines[1], 1, (6.0, 9.0));

    let mut store = Store::open(db).unwrap();
    let log = format!(
        "{}\n{}",
        std::fs::read_to_string(dir.join("office1.log")).unwrap(),
        office_proc.log()
    );
    assert_every_outbox_stored_once(&mut store, &machines);
    assert_sections_are_found_where_they_are_in_the_mine(&mut store, db, &machines);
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

/// The sections are found by where they lie in the mine: 3 m above the middle of each
/// machine's first reported section, within 3.5 m, that section of that roadway comes
/// first, 3 m away, and no other roadway's (they are some 100 m apart) — by the store, and
/// by `cutmap-office near`. On PostgreSQL, PostGIS's own measure of every stored
/// centreline is its section's length.
fn assert_sections_are_found_where_they_are_in_the_mine(
    store: &mut Store,
    db: &str,
    machines: &[Machine],
) {
    for (i, m) in machines.iter().enumerate() {
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(m.state.join("state.json")).unwrap())
                .unwrap();
        let s = &state["window"]["sections"][0];
        let (a, b) = (
            s["chainage_from_m"].as_f64().unwrap(),
            s["chainage_to_m"].as_f64().unwrap(),
        );
        let mut p = mine_point(i, 0.5 * (a + b));
        p[2] += 3.0;
        let near = store.sections_near(SITE, p, 3.5, unix_now()).unwrap();
        assert!(!near.is_empty(), "{}: nothing near {p:?}", m.origin);
        assert_eq!(near[0].stored.origin, m.origin);
        assert_eq!(near[0].stored.section.chainage_from_m, a);
        assert!((near[0].distance_m - 3.0).abs() < 0.002, "{:?}", near[0]);
        assert!(near.iter().all(|n| n.stored.origin == m.origin));
        if i == 0 {
            let out = std::process::Command::new(env!("CARGO_BIN_EXE_cutmap-office"))
                .args([
                    "near", "--db", db, "--site", SITE, "--within", "3.5", "--point",
                ])
                .arg(format!("{},{},{}", p[0], p[1], p[2]))
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v.as_array().unwrap().len(), near.len());
            assert_eq!(v[0]["origin"]["roadway"], "r0");
            assert_eq!(v[0]["section"]["chainage_from_m"].as_f64(), Some(a));
            assert!(v[0]["centre_wkt"]
                .as_str()
                .unwrap()
                .starts_with("LINESTRING Z ("));
        }
    }
    if db.starts_with("postgres") {
        let mut c = postgres::Client::connect(db, postgres::NoTls).unwrap();
        let rows = c
            .query(
                "SELECT ST_3DLength(centre), to_m - from_m, GeometryType(centre), ST_SRID(centre)
                 FROM sections",
                &[],
            )
            .unwrap();
        assert!(rows.len() > 30, "{} sections", rows.len());
        for r in rows {
            let (len, want): (Option<f64>, f64) = (r.get(0), r.get(1));
            let len = len.expect("a section stored without its centreline");
            assert!(
                (len - want).abs() < 0.0015,
                "PostGIS measures {len} m for a {want} m section"
            );
            assert_eq!(r.get::<_, String>(2), "LINESTRING");
            assert_eq!(r.get::<_, i32>(3), 0);
        }
    }
}

fn cells_args(db: &str, m: &Machine, (from, to): (f64, f64)) -> Vec<String> {
    [
        "cells",
        "--db",
        db,
        "--site",
        SITE,
        "--roadway",
        &m.origin.roadway,
        "--from",
        &from.to_string(),
        "--to",
        &to.to_string(),
        "--connect",
        &format!("tcp/127.0.0.1:{}", m.port),
        "--wait-s",
        "10",
    ]
    .map(String::from)
    .to_vec()
}

/// `cutmap-office cells` asking machine `m` for a range; its JSON.
fn ask_cells(db: &str, m: &Machine, range: (f64, f64)) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_cutmap-office"))
        .args(cells_args(db, m, range))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The cells stored for `range` are, class by class and point by point (to the mm the
/// machine rounds to), the machine's own map's cells there — opened from its state folder
/// as the machine opens it — placed in the mine by the test's own rotation of machine
/// `i`'s placement; on PostgreSQL, PostGIS counts the same points.
fn assert_the_cells_are_the_machines_own(db: &str, m: &Machine, i: usize, range: (f64, f64)) {
    let own = cutmap_live::service::LiveMap::open(
        &m.state.join("twin-design.toml"),
        &m.state.join("twin-machine.toml"),
        &m.state,
        cutmap_live::config::LiveConfig::default(),
        "the test".into(),
    )
    .unwrap();
    let mut store = Store::open(db).unwrap();
    let got = store
        .cells_at(SITE, &m.origin.roadway, range, unix_now())
        .unwrap();
    assert!(got
        .iter()
        .all(|c| c.frame == "mine" && c.origin == m.origin));
    let (lo, hi) = (
        got.iter().map(|c| c.from_m).fold(f64::MAX, f64::min),
        got.iter().map(|c| c.to_m).fold(f64::MIN, f64::max),
    );
    assert!(
        lo <= range.0 && hi >= range.1,
        "chunks {lo}..{hi} for {range:?}"
    );
    let (o, az) = placement(i);
    let (c, s) = (az.to_radians().cos(), az.to_radians().sin());
    let to_mine = |p: [f64; 3]| {
        [
            o[0] + p[0] * c - p[1] * s,
            o[1] + p[0] * s + p[1] * c,
            o[2] + p[2],
        ]
    };
    let class = |k: cutmap_core::classes::CellClass| {
        use cutmap_core::classes::CellClass::*;
        match k {
            Under => "under",
            Over => "over",
            Within => "within",
            NotExcavated => "not_excavated",
        }
    };
    let truth = own.map().classified_cells_between(lo, hi);
    assert!(truth.len() > 500, "{} cells", truth.len());
    for name in ["under", "over", "within", "not_excavated"] {
        let want: Vec<[f64; 3]> = truth
            .iter()
            .filter(|t| class(t.class) == name)
            .map(|t| to_mine(t.centre_roadway.to_array()))
            .collect();
        let have: Vec<[f64; 3]> = got
            .iter()
            .filter(|c| c.class == name)
            .flat_map(|c| c.points.iter().copied())
            .collect();
        assert_eq!(have.len(), want.len(), "{}: {name} cells", m.origin);
        // Each stored point within the mm rounding of a cell of the machine's (the cells
        // are 10 cm apart, so a 5 cm bucket and its neighbours find it).
        let bucket = |p: &[f64; 3]| p.map(|v| (v / 0.05).floor() as i64);
        let mut grid: std::collections::HashMap<[i64; 3], Vec<[f64; 3]>> = Default::default();
        for w in &want {
            grid.entry(bucket(w)).or_default().push(*w);
        }
        for h in &have {
            let b = bucket(h);
            let near = (0..27).any(|n| {
                let k = [b[0] + n % 3 - 1, b[1] + n / 3 % 3 - 1, b[2] + n / 9 - 1];
                grid.get(&k).is_some_and(|ws| {
                    ws.iter()
                        .any(|w| (0..3).all(|a| (w[a] - h[a]).abs() <= 0.0005 + 1e-9))
                })
            });
            assert!(
                near,
                "{}: a stored {name} cell {h:?} is none of the machine's",
                m.origin
            );
        }
    }
    assert!(got
        .iter()
        .any(|c| !c.points.is_empty() && c.class == "within"));
    assert!(got
        .iter()
        .all(|c| c.map_scan == own.meta().scans.len() as u64));
    if db.starts_with("postgres") {
        let mut pg = postgres::Client::connect(db, postgres::NoTls).unwrap();
        let n: i64 = pg
            .query_one(
                "SELECT SUM(ST_NumGeometries(points))::bigint FROM cells WHERE roadway = $1",
                &[&m.origin.roadway],
            )
            .unwrap()
            .get(0);
        assert_eq!(
            n as usize,
            got.iter().map(|c| c.points.len()).sum::<usize>()
        );
    }
}

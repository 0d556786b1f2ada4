//! One contract, two databases: a message delivered twice is stored once, a number given
//! again to other content is a conflict, the latest section at or before a time answers,
//! so does the unrolled map at a date,
//! the schema is migrated once. On an SQLite file always; on a PostgreSQL server when
//! `.ci/run` starts one (`.ci/postgres.sh`), with the roles of docs/scale.md: the owner
//! migrates, the office's role writes, a reader can read and cannot write.

mod pg;

use cutmap_core::engine::SectionReport;
use cutmap_messages::{
    Body, CellsChunk, Envelope, Origin, PlanEvent, ScanSummary, SectionsUpdate, SurfaceRows,
    UNSEEN_MM,
};
use cutmap_office::store::{CellsStored, Ingested, Store};

fn sections(o: &Origin, seq: u64, t: f64, from: f64, area: f64) -> Envelope {
    let s = |a: f64, b: f64| SectionReport {
        chainage_from_m: a,
        chainage_to_m: b,
        design_area_m2: 12.0,
        as_built_area_m2: Some(area),
        ..Default::default()
    };
    Envelope::new(
        o.clone(),
        seq,
        t,
        Body::Sections(SectionsUpdate {
            map_scan: seq,
            from_m: from,
            to_m: from + 2.0,
            sections: vec![s(from, from + 1.0), s(from + 1.0, from + 2.0)],
            ..Default::default()
        }),
    )
}

fn ingested(new: u64, duplicate: u64, conflicts: u64) -> Ingested {
    Ingested {
        new,
        duplicate,
        conflicts,
    }
}

/// The contract, on a store opened (and migrated) from `spec`.
fn contract(spec: &str) {
    let mut st = Store::open(spec).unwrap();
    assert_eq!(st.version().unwrap(), 5);
    let o = Origin::new("s", "r1", "m1").unwrap();
    let scan = Envelope::new(o.clone(), 1, 10.0, Body::Scan(ScanSummary::default()));
    let a = sections(&o, 2, 11.0, 5.0, 12.5);
    let b = sections(&o, 3, 12.0, 5.0, 12.2);
    assert_eq!(
        st.ingest(&[scan.clone(), a.clone()]).unwrap(),
        ingested(2, 0, 0)
    );
    assert_eq!(st.ingest(&[a.clone(), b, scan]).unwrap(), ingested(1, 2, 0));
    assert_eq!(st.seqs(&o).unwrap(), vec![1, 2, 3]);
    // Seq 3 again with other content (a machine numbering anew): kept out, counted.
    let c = sections(&o, 3, 13.0, 5.0, 11.0);
    assert_eq!(st.ingest(&[c]).unwrap(), ingested(0, 1, 1));
    assert_eq!(st.rows("sections", &o).unwrap(), 4);
    assert_eq!(st.rows("scans", &o).unwrap(), 1);
    // Within one batch: a new message twice and once more with other content, a stored one
    // twice, a plan event; counted as message by message, the first copy kept.
    let o5 = Origin::new("s", "r5", "m5").unwrap();
    let d = sections(&o5, 1, 14.0, 5.0, 10.0);
    let d_other = sections(&o5, 1, 14.5, 5.0, 9.0);
    let plan = Envelope::new(o5.clone(), 2, 15.0, Body::Plan(PlanEvent::default()));
    let twice = [d.clone(), d, d_other, a.clone(), a.clone(), plan];
    assert_eq!(st.ingest(&twice).unwrap(), ingested(2, 4, 1));
    assert_eq!(st.seqs(&o5).unwrap(), vec![1, 2]);
    assert_eq!(st.rows("sections", &o5).unwrap(), 2);
    assert_eq!(st.rows("plans", &o5).unwrap(), 1);
    let kept = st.section_at("s", "r5", 5.5, 99.0).unwrap().unwrap();
    assert_eq!(kept.section.as_built_area_m2, Some(10.0), "the first copy");
    assert_eq!(kept.time_unix_s, 14.0);
    assert!(st.rows("messages; DROP TABLE scans", &o).is_err());
    let mut at = |c: f64, t: f64| {
        st.section_at("s", "r1", c, t)
            .unwrap()
            .map(|s| (s.seq, s.section.as_built_area_m2))
    };
    assert_eq!(at(5.5, 11.5), Some((2, Some(12.5))));
    assert_eq!(at(6.0, 99.0), Some((3, Some(12.2))));
    assert_eq!(at(7.0, 99.0), None, "past the last window");
    assert_eq!(at(5.5, 10.5), None, "before the first report");
    // Ranges a machine could no longer send: each noted once, however often.
    let o2 = Origin::new("s", "r2", "m9").unwrap();
    st.note_lost(&o, 7, 9).unwrap();
    st.note_lost(&o2, 1, 4).unwrap();
    st.note_lost(&o, 4, 5).unwrap();
    st.note_lost(&o, 7, 9).unwrap();
    let lost = vec![(o.clone(), 4, 5), (o.clone(), 7, 9), (o2.clone(), 1, 4)];
    assert_eq!(st.lost().unwrap(), lost);
    // The unrolled map: of every run of slices, the newest row at or before the date (by
    // time, then seq), its millimetres as sent; another roadway's rows are not in it.
    let run = |seq: u64, t: f64, first: u32, v: i16| {
        let rows: Vec<i16> = (0..6)
            .map(|k| if k == 4 { UNSEEN_MM } else { v + k })
            .collect();
        let body = SurfaceRows::new(seq, (0.05, 3, 0.05), first, &rows);
        Envelope::new(o.clone(), seq, t, Body::Surface(body))
    };
    let other = Envelope::new(
        o2.clone(),
        1,
        20.0,
        Body::Surface(SurfaceRows::new(1, (0.05, 3, 0.05), 0, &[9; 6])),
    );
    let batch = [
        run(4, 20.0, 0, -150),
        run(5, 21.0, 2, 7),
        run(6, 22.0, 0, -90),
        run(7, 22.0, 2, 8),
        other,
    ];
    assert_eq!(st.ingest(&batch).unwrap(), ingested(5, 0, 0));
    assert_eq!(st.rows("surface", &o).unwrap(), 4);
    let mut map = |t: f64| -> Vec<(u32, u64, Vec<i16>)> {
        st.surface_at("s", "r1", t)
            .unwrap()
            .into_iter()
            .map(|r| {
                assert_eq!(
                    (r.slices, r.u_bins, r.slice_m, r.u_bin_m),
                    (2, 3, 0.05, 0.05)
                );
                (r.first_slice, r.seq, r.delta_mm)
            })
            .collect()
    };
    assert_eq!(map(19.9), vec![]);
    assert_eq!(
        map(21.5),
        vec![
            (0, 4, vec![-150, -149, -148, -147, UNSEEN_MM, -145]),
            (2, 5, vec![7, 8, 9, 10, UNSEEN_MM, 12])
        ]
    );
    let late = map(99.0);
    assert_eq!((late[0].0, late[0].1, late[1].1), (0, 6, 7));
    assert_eq!(late[0].2[0], -90);
    // Where a machine's design places its roadway in the mine, each section's centreline
    // is kept as geometry (PostGIS on a server): the section at a chainage gives it back as
    // sent, and the sections near a point of the mine are found by it.
    let line = |a: f64| {
        vec![
            [1000.0 + a, 500.0, -200.0],
            [1000.5 + a, 500.25, -200.0],
            [1001.0 + a, 500.0, -200.0],
        ]
    };
    let placed = |o: &Origin, seq: u64, t: f64, from: f64, area: f64, y: f64| {
        let mut e = sections(o, seq, t, from, area);
        if let Body::Sections(u) = &mut e.body {
            u.centrelines_mine = vec![line(from), line(from + 1.0)];
            for l in &mut u.centrelines_mine {
                l.iter_mut().for_each(|p| p[1] += y);
            }
        }
        e
    };
    let o3 = Origin::new("s", "r3", "m3").unwrap();
    // r8 and r9 ran where r1 runs until t = 40 s; then r8's newest report has no
    // centreline (its design no longer placed) and r9's puts it 1 km away: the newest
    // report decides, so at t = 99 s neither is near.
    let (o8, o9) = (
        Origin::new("s", "r8", "m8").unwrap(),
        Origin::new("s", "r9", "m9").unwrap(),
    );
    let batch = [
        placed(&o, 8, 30.0, 20.0, 12.1, 0.0),
        placed(&o, 9, 40.0, 20.0, 11.9, 0.0),
        placed(&o3, 1, 30.0, 20.0, 12.0, 100.0),
        placed(&o8, 1, 30.0, 20.0, 12.0, 0.0),
        sections(&o8, 2, 40.0, 20.0, 12.0),
        placed(&o9, 1, 30.0, 20.0, 12.0, 0.0),
        placed(&o9, 2, 40.0, 20.0, 12.0, 1000.0),
    ];
    assert_eq!(st.ingest(&batch).unwrap(), ingested(7, 0, 0));
    let here = st.section_at("s", "r1", 20.5, 99.0).unwrap().unwrap();
    assert_eq!(
        here.centre_wkt.as_deref(),
        Some("LINESTRING Z (1020 500 -200,1020.5 500.25 -200,1021 500 -200)")
    );
    let sent = cutmap_office::store::wkt::parse_linestring_z(here.centre_wkt.as_ref().unwrap());
    assert_eq!(sent.unwrap(), line(20.0));
    assert_eq!(
        st.section_at("s", "r1", 5.5, 99.0)
            .unwrap()
            .unwrap()
            .centre_wkt,
        None
    );
    // 3 m left of and 4 m above the middle vertex of section 20–21: 5 m from it, √26 m
    // from section 21–22's middle vertex (1 m on, 3 m left, 4 m up; its first segment
    // comes no nearer); roadway r3 runs 100 m away.
    let p = [1020.5, 503.25, -196.0];
    let mut near = |within: f64, t: f64| -> Vec<(String, f64, u64, f64)> {
        st.sections_near("s", p, within, t)
            .unwrap()
            .into_iter()
            .map(|n| {
                let s = n.stored;
                (
                    s.origin.roadway,
                    s.section.chainage_from_m,
                    s.seq,
                    n.distance_m,
                )
            })
            .collect()
    };
    let d2 = 26f64.sqrt();
    let got = near(5.5, 99.0);
    assert_eq!(got.len(), 2, "{got:?}");
    assert_eq!((got[0].0.as_str(), got[0].1, got[0].2), ("r1", 20.0, 9));
    assert!((got[0].3 - 5.0).abs() < 1e-9, "{got:?}");
    assert_eq!((got[1].1, got[1].2), (21.0, 9));
    assert!((got[1].3 - d2).abs() < 1e-9, "{got:?}");
    // As it was at t = 35 s: r1's earlier report, and r8 and r9 still there; within
    // 5.01 m: one section of each.
    let got = near(5.01, 35.0);
    assert_eq!(
        got.iter()
            .map(|g| (g.0.as_str(), g.1, g.2))
            .collect::<Vec<_>>(),
        vec![("r1", 20.0, 8), ("r8", 20.0, 1), ("r9", 20.0, 1)]
    );
    assert!(near(4.99, 99.0).is_empty());
    assert!(near(5.5, 29.0).is_empty(), "before any centreline was sent");
    let r3 = near(120.0, 99.0);
    assert!(r3.iter().any(|g| g.0 == "r3"), "{r3:?}");
    assert!(st
        .sections_near("s", [f64::NAN, 0.0, 0.0], 1.0, 99.0)
        .is_err());
    // The 3D cells asked for: a point set per chunk and class, a chunk of a map state
    // stored once however often it is asked; of every chunk, the newest answer's classes
    // (a class it no longer has is empty, not the older answer's).
    let chunk = |scan: u64, t: f64, first: u32, under: Vec<[f64; 3]>| CellsChunk {
        v: 1,
        origin: o.clone(),
        map_scan: scan,
        time_unix_s: t,
        frame: "mine".into(),
        cell_m: [0.1, 0.1, 0.1],
        first_slice: first,
        slices: 10,
        from_m: first as f64 * 0.1,
        to_m: first as f64 * 0.1 + 1.0,
        under,
        over: vec![],
        within: vec![[1000.05, 500.05, -199.95], [1000.15, 500.05, -199.95]],
        not_excavated: vec![],
        design_xxh3: None,
    };
    let rock = vec![[1000.05, 501.95, -198.05]];
    let first = [chunk(8, 50.0, 50, rock.clone()), chunk(8, 50.0, 60, vec![])];
    let stored = |new, duplicate, conflicts| CellsStored {
        new,
        duplicate,
        conflicts,
    };
    assert_eq!(st.store_cells(&first).unwrap(), stored(2, 0, 0));
    assert_eq!(st.store_cells(&first).unwrap(), stored(0, 2, 0));
    // The same map state with other cells (a machine numbering its states anew): kept
    // out, and counted.
    let other = [chunk(8, 51.0, 50, vec![])];
    assert_eq!(st.store_cells(&other).unwrap(), stored(0, 1, 1));
    assert_eq!(st.rows("cells", &o).unwrap(), 8, "four classes a chunk");
    // Re-cut: scan 9's answer for chunk 50 has no under cell left.
    let later = [chunk(9, 60.0, 50, vec![])];
    assert_eq!(st.store_cells(&later).unwrap(), stored(1, 0, 0));
    let mut cells = |range: (f64, f64), t: f64| -> Vec<(u32, u64, String, usize)> {
        st.cells_at("s", "r1", range, t)
            .unwrap()
            .into_iter()
            .map(|c| (c.first_slice, c.map_scan, c.class, c.points.len()))
            .collect()
    };
    let at55 = cells((5.0, 7.0), 55.0);
    assert_eq!(at55.len(), 8);
    assert!(at55.contains(&(50, 8, "under".into(), 1)));
    assert!(at55.contains(&(60, 8, "within".into(), 2)));
    let now = cells((5.0, 6.0), 99.0);
    assert_eq!(
        now,
        vec![
            (50, 9, "not_excavated".into(), 0),
            (50, 9, "over".into(), 0),
            (50, 9, "under".into(), 0),
            (50, 9, "within".into(), 2)
        ]
    );
    assert!(cells((5.0, 7.0), 49.0).is_empty());
    assert!(cells((7.0, 8.0), 99.0).is_empty(), "no chunk there");
    let pts = st.cells_at("s", "r1", (5.0, 6.0), 55.0).unwrap();
    let under = pts.iter().find(|c| c.class == "under").unwrap();
    assert_eq!(under.points, rock, "the points as sent");
    assert_eq!(
        (under.from_m, under.to_m, under.frame.as_str()),
        (5.0, 6.0, "mine")
    );
    // Reopened: the schema is not migrated again, and the rows are there.
    drop(st);
    assert_eq!(Store::migrate(spec).unwrap(), 5);
    let mut st = Store::open(spec).unwrap();
    assert_eq!(st.machines().unwrap()[&o], (9, 9));
    assert_eq!(st.lost().unwrap(), lost);
}

/// A file of version 1 (before `lost` and `surface`) is taken to version 5 at open, its
/// rows kept.
#[test]
fn an_sqlite_file_of_version_1_is_migrated_keeping_its_rows() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v1.sqlite");
    let db = rusqlite::Connection::open(&p).unwrap();
    db.execute_batch(cutmap_office::store::SQLITE_MIGRATIONS[0])
        .unwrap();
    db.execute(
        "INSERT INTO messages VALUES ('s', 'r1', 'm1', 1, 'scan', 10.0, 11.0, 5)",
        [],
    )
    .unwrap();
    db.pragma_update(None, "user_version", 1).unwrap();
    drop(db);
    let mut st = Store::open(p.to_str().unwrap()).unwrap();
    assert_eq!(st.version().unwrap(), 5);
    let o = Origin::new("s", "r1", "m1").unwrap();
    assert_eq!(st.machines().unwrap()[&o], (1, 1));
    assert_eq!(st.lost().unwrap(), vec![]);
    st.note_lost(&o, 2, 3).unwrap();
    assert_eq!(st.lost().unwrap(), vec![(o, 2, 3)]);
}

#[test]
fn the_contract_on_an_sqlite_file() {
    let dir = tempfile::tempdir().unwrap();
    contract(dir.path().join("o.sqlite").to_str().unwrap());
    // A file of a newer schema than this program knows is refused.
    let p = dir.path().join("new.sqlite");
    rusqlite::Connection::open(&p)
        .unwrap()
        .pragma_update(None, "user_version", 99)
        .unwrap();
    let e = Store::open(p.to_str().unwrap()).err().unwrap();
    assert!(format!("{e:#}").contains("schema version 99"), "{e:#}");
}

#[test]
fn processes_opening_a_new_file_at_once_migrate_it_once() {
    // The three-machine test once polled the file while the office created it: both
    // migrated, and the office failed on "table messages already exists".
    let dir = tempfile::tempdir().unwrap();
    for round in 0..40 {
        let p = dir
            .path()
            .join(format!("o{round}.sqlite"))
            .display()
            .to_string();
        let start = std::sync::Arc::new(std::sync::Barrier::new(8));
        let opens: Vec<_> = (0..8)
            .map(|_| {
                let (p, start) = (p.clone(), start.clone());
                std::thread::spawn(move || {
                    start.wait();
                    Store::open(&p).map(|mut s| s.version().unwrap())
                })
            })
            .collect();
        for o in opens {
            assert_eq!(o.join().unwrap().unwrap(), 5, "round {round}");
        }
    }
}

#[test]
#[ignore = "needs a PostgreSQL server: .ci/run starts one (.ci/postgres.sh) and runs this with --ignored"]
fn the_contract_on_a_postgresql_server_with_least_privilege_roles() {
    let roles = pg::fresh();
    // The writer cannot migrate an empty database, and is told who can.
    let e = Store::open(&roles.writer).err().unwrap();
    assert!(format!("{e:#}").contains("cutmap-office migrate"), "{e:#}");
    assert!(
        Store::migrate(&roles.writer).is_err(),
        "the writer may not create tables"
    );
    Store::migrate(&roles.owner).unwrap();
    pg::grant(&roles);
    contract(&roles.writer);
    // The reader reads, and cannot write.
    let mut r = Store::open(&roles.reader).unwrap();
    assert!(r.section_at("s", "r1", 5.5, 99.0).unwrap().is_some());
    let o = Origin::new("s", "r1", "m1").unwrap();
    let e = r
        .ingest(&[Envelope::new(o, 9, 1.0, Body::Scan(ScanSummary::default()))])
        .err()
        .unwrap();
    assert!(format!("{e:#}").contains("permission denied"), "{e:#}");
}

/// A PostgreSQL database of version 1 (before `lost` and `surface`) is taken to version 5
/// by its owner's `migrate`, its rows kept; until the tables it added are granted
/// (docs/scale.md) the office's role is refused on them by name, and then works.
#[test]
#[ignore = "needs a PostgreSQL server: .ci/run starts one (.ci/postgres.sh) and runs this with --ignored"]
fn a_postgresql_database_of_version_1_is_migrated_by_its_owner_keeping_its_rows() {
    use cutmap_office::store::POSTGRES_MIGRATIONS;
    let roles = pg::fresh();
    let mut c = postgres::Client::connect(&roles.owner, postgres::NoTls).unwrap();
    c.batch_execute(&format!(
        "CREATE TABLE cutmap_schema (version INTEGER NOT NULL);
         INSERT INTO cutmap_schema VALUES (1);
         {};
         INSERT INTO messages VALUES ('s', 'r1', 'm1', 1, 'scan', 10.0, 11.0, 5);
         GRANT SELECT, INSERT ON messages, scans, sections, plans TO {w};
         GRANT SELECT ON cutmap_schema TO {w};",
        POSTGRES_MIGRATIONS[0],
        w = pg::user(&roles.writer)
    ))
    .unwrap();
    // The office's role cannot open an old schema, and is told what to run.
    let e = Store::open(&roles.writer).err().unwrap();
    assert!(format!("{e:#}").contains("version 1"), "{e:#}");
    assert!(format!("{e:#}").contains("cutmap-office migrate"), "{e:#}");
    assert_eq!(Store::migrate(&roles.owner).unwrap(), 5);
    // Opened now, it still may not touch the new tables: named.
    let o = Origin::new("s", "r1", "m1").unwrap();
    let mut w = Store::open(&roles.writer).unwrap();
    assert_eq!(w.machines().unwrap()[&o], (1, 1));
    let e = w.note_lost(&o, 2, 3).err().unwrap();
    assert!(
        format!("{e:#}").contains("permission denied for table lost"),
        "{e:#}"
    );
    drop(w);
    pg::grant(&roles);
    let mut w = Store::open(&roles.writer).unwrap();
    assert_eq!(w.version().unwrap(), 5);
    w.note_lost(&o, 2, 3).unwrap();
    assert_eq!(w.lost().unwrap(), vec![(o.clone(), 2, 3)]);
    assert_eq!(w.surface_at("s", "r1", 99.0).unwrap().len(), 0);
    // Migrating again changes nothing.
    assert_eq!(Store::migrate(&roles.owner).unwrap(), 5);
    assert_eq!(w.machines().unwrap()[&o], (1, 1));
}

/// A database without PostGIS: the owner's `migrate` is refused with what to do (a
/// superuser's `CREATE EXTENSION postgis`), and nothing of the schema is left half made.
#[test]
#[ignore = "needs a PostgreSQL server: .ci/run starts one (.ci/postgres.sh) and runs this with --ignored"]
fn a_database_without_postgis_is_not_migrated_and_says_what_to_do() {
    let url = std::env::var("CUTMAP_TEST_PG_NOGIS").expect(
        "CUTMAP_TEST_PG_NOGIS is not set: this test needs the PostgreSQL server of .ci/postgres.sh",
    );
    let e = Store::migrate(&url).err().unwrap();
    let msg = format!("{e:#}");
    assert!(
        msg.contains("database cutmap_test_nogis has no PostGIS"),
        "{msg}"
    );
    assert!(msg.contains("CREATE EXTENSION postgis"), "{msg}");
    let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    let tables: i64 = c
        .query_one(
            "SELECT COUNT(*) FROM pg_tables WHERE schemaname = 'public'",
            &[],
        )
        .unwrap()
        .get(0);
    assert_eq!(tables, 0, "a refused migration leaves no table behind");
    let e = Store::open(&url).err().unwrap();
    assert!(format!("{e:#}").contains("version 0"), "{e:#}");
}

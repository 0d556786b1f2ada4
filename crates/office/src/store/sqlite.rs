//! The SQLite store (the default: one file, for one machine or a laptop), in WAL mode.
//! The schema carries its version (`PRAGMA user_version`); [`MIGRATIONS`] take an older
//! file to the current one at open, each in its own transaction.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use rusqlite::{params, Connection, OptionalExtension};

use cutmap_messages::{Body, Envelope, Origin};

use cutmap_messages::CellsChunk;

use super::{
    cells_hash, fnv1a, mm_bytes, mm_of, repeated_chunk, unix_now, wkt, CellsStored, Ingested,
    NearSection, StoredCells, StoredSection, StoredSurface, MAX_SECTION_M,
};

/// The schema, version by version: `MIGRATIONS[i]` takes version `i` to `i + 1`.
pub const MIGRATIONS: &[&str] = &[
    // 1: the ledger and the three kinds.
    "CREATE TABLE messages (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq INTEGER NOT NULL,
        kind TEXT NOT NULL, time_unix_s REAL NOT NULL, stored_unix_s REAL NOT NULL,
        hash INTEGER NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq)) WITHOUT ROWID;
     CREATE TABLE scans (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq INTEGER NOT NULL,
        time_unix_s REAL NOT NULL, map_scan INTEGER, stamp_ns INTEGER NOT NULL,
        outcome TEXT NOT NULL, points INTEGER NOT NULL, chainage_m REAL, summary TEXT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq)) WITHOUT ROWID;
     CREATE TABLE sections (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq INTEGER NOT NULL,
        idx INTEGER NOT NULL, time_unix_s REAL NOT NULL, from_m REAL NOT NULL, to_m REAL NOT NULL,
        report TEXT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq, idx)) WITHOUT ROWID;
     CREATE INDEX sections_at ON sections (site, roadway, from_m, time_unix_s);
     CREATE TABLE plans (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq INTEGER NOT NULL,
        time_unix_s REAL NOT NULL, plan_id INTEGER NOT NULL, phase TEXT NOT NULL,
        setpoints INTEGER NOT NULL, event TEXT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq)) WITHOUT ROWID;",
    // 2: the ranges a machine could no longer send (asked for, answered from later on).
    "CREATE TABLE lost (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL,
        lo INTEGER NOT NULL, hi INTEGER NOT NULL, noted_unix_s REAL NOT NULL,
        PRIMARY KEY (site, roadway, machine, lo, hi)) WITHOUT ROWID;",
    // 3: the unrolled map, a row per run of slices sent (δ as little-endian i16 mm).
    "CREATE TABLE surface (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq INTEGER NOT NULL,
        time_unix_s REAL NOT NULL, map_scan INTEGER NOT NULL, first_slice INTEGER NOT NULL,
        slices INTEGER NOT NULL, u_bins INTEGER NOT NULL, slice_m REAL NOT NULL,
        u_bin_m REAL NOT NULL, delta_mm BLOB NOT NULL, design_xxh3 TEXT,
        PRIMARY KEY (site, roadway, machine, seq)) WITHOUT ROWID;
     CREATE INDEX surface_at ON surface (site, roadway, first_slice, time_unix_s, seq);",
    // 4: a section's floor centreline in the mine frame, as WKT (PostgreSQL: PostGIS).
    "ALTER TABLE sections ADD COLUMN centre_wkt TEXT;",
    // 5: the 3D cells asked for, a row per chunk of slices and class (centres as WKT).
    "CREATE TABLE cells (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL,
        map_scan INTEGER NOT NULL, first_slice INTEGER NOT NULL, class TEXT NOT NULL,
        time_unix_s REAL NOT NULL, slices INTEGER NOT NULL, from_m REAL NOT NULL,
        to_m REAL NOT NULL, frame TEXT NOT NULL, cell_m TEXT NOT NULL, n INTEGER NOT NULL,
        points_wkt TEXT NOT NULL, design_xxh3 TEXT, hash INTEGER NOT NULL,
        PRIMARY KEY (site, roadway, machine, map_scan, first_slice, class)) WITHOUT ROWID;
     CREATE INDEX cells_at ON cells (site, roadway, first_slice, time_unix_s);",
];

/// The machine of a row whose first three columns are site, roadway, machine.
fn origin(r: &rusqlite::Row) -> rusqlite::Result<Origin> {
    Ok(Origin {
        site: r.get(0)?,
        roadway: r.get(1)?,
        machine: r.get(2)?,
    })
}

/// Switches the file to WAL. Two processes opening a new file at once contend for the
/// switch, and SQLite answers the loser "database is locked" at once instead of calling
/// the busy handler (it would deadlock on the lock upgrade): so the switch is retried, for
/// up to the same 10 s the busy timeout allows a write.
fn wal(db: &Connection) -> Result<()> {
    let give_up = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        match db.pragma_update(None, "journal_mode", "WAL") {
            Err(rusqlite::Error::SqliteFailure(e, _))
                if e.code == rusqlite::ErrorCode::DatabaseBusy
                    && std::time::Instant::now() < give_up =>
            {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            r => return Ok(r?),
        }
    }
}

/// An SQLite database.
pub struct Sqlite {
    db: Connection,
}

impl Sqlite {
    /// Opens (or creates) the database at `path` and migrates it to the current schema.
    /// A database of a newer schema than this program knows is refused.
    pub fn open(path: &Path) -> Result<Sqlite> {
        let db = Connection::open(path)
            .with_context(|| format!("cannot open the database {}", path.display()))?;
        db.busy_timeout(std::time::Duration::from_secs(10))?;
        wal(&db).with_context(|| format!("{}: cannot switch to WAL", path.display()))?;
        db.pragma_update(None, "synchronous", "NORMAL")?;
        let mut store = Sqlite { db };
        store
            .migrate()
            .with_context(|| format!("{}: cannot bring the schema up to date", path.display()))?;
        Ok(store)
    }

    /// Opens the database at `path` to read it: it must exist and be current (nothing is
    /// created or migrated, and no write lock is taken — a reader does not wait for the
    /// ingest).
    pub fn open_to_read(path: &Path) -> Result<Sqlite> {
        use rusqlite::OpenFlags;
        if !path.is_file() {
            bail!(
                "--db {}: no such database file (cutmap-office serve creates one)",
                path.display()
            );
        }
        let db = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .with_context(|| format!("cannot open the database {}", path.display()))?;
        db.busy_timeout(std::time::Duration::from_secs(10))?;
        let store = Sqlite { db };
        let v = store.version().with_context(|| {
            format!(
                "--db {}: not a database cutmap-office reads",
                path.display()
            )
        })?;
        if v as usize != MIGRATIONS.len() {
            bail!(
                "--db {}: schema version {v}, and this program reads version {}: {}",
                path.display(),
                MIGRATIONS.len(),
                if (v as usize) < MIGRATIONS.len() {
                    "run cutmap-office migrate (or serve) on it first"
                } else {
                    "use a newer cutmap-office"
                }
            );
        }
        Ok(store)
    }

    /// The schema's version.
    pub fn version(&self) -> Result<u32> {
        Ok(self
            .db
            .pragma_query_value(None, "user_version", |r| r.get(0))?)
    }

    fn migrate(&mut self) -> Result<()> {
        // The version is read inside a write transaction (IMMEDIATE takes the file's write
        // lock first): two processes opening a new file at once migrate it once — the
        // second waits, then finds it current.
        let tx = self
            .db
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let v: u32 = tx.pragma_query_value(None, "user_version", |r| r.get(0))?;
        let v = v as usize;
        if v > MIGRATIONS.len() {
            bail!(
                "schema version {v}, and this program knows versions up to {}: use a newer cutmap-office",
                MIGRATIONS.len()
            );
        }
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(v) {
            tx.execute_batch(sql)
                .with_context(|| format!("migration to version {}", i + 1))?;
            tx.pragma_update(None, "user_version", (i + 1) as u32)?;
            tracing::info!(target: "cutmap::office", "schema migrated to version {}", i + 1);
        }
        tx.commit()?;
        Ok(())
    }

    /// Stores a batch in one transaction: each message once, however often it came.
    pub fn ingest(&mut self, batch: &[Envelope]) -> Result<Ingested> {
        let now = unix_now();
        let tx = self.db.transaction()?;
        let mut n = Ingested::default();
        {
            let mut ledger = tx.prepare_cached(
                "INSERT OR IGNORE INTO messages VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            )?;
            let mut stored_hash = tx.prepare_cached(
                "SELECT hash FROM messages WHERE site = ?1 AND roadway = ?2 AND machine = ?3 AND seq = ?4",
            )?;
            let mut scan = tx.prepare_cached(
                "INSERT INTO scans VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
            )?;
            let mut section = tx.prepare_cached(
                "INSERT INTO sections VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            )?;
            let mut plan =
                tx.prepare_cached("INSERT INTO plans VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)")?;
            let mut surface = tx.prepare_cached(
                "INSERT INTO surface VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)",
            )?;
            for e in batch {
                let o = &e.origin;
                // Envelope::decode keeps seq within i64.
                let seq = e.seq as i64;
                let hash = fnv1a(&e.encode()) as i64;
                let fresh = ledger.execute(params![
                    o.site,
                    o.roadway,
                    o.machine,
                    seq,
                    e.body.kind(),
                    e.time_unix_s,
                    now,
                    hash
                ])? == 1;
                if !fresh {
                    let was: i64 = stored_hash
                        .query_row(params![o.site, o.roadway, o.machine, seq], |r| r.get(0))?;
                    n.repeated(o, seq, was, hash);
                    continue;
                }
                n.new += 1;
                match &e.body {
                    Body::Scan(s) => {
                        scan.execute(params![
                            o.site,
                            o.roadway,
                            o.machine,
                            seq,
                            e.time_unix_s,
                            s.map_scan.map(|v| v as i64),
                            s.stamp_ns,
                            s.outcome,
                            s.points as i64,
                            s.chainage_m,
                            serde_json::to_string(s)?
                        ])?;
                    }
                    Body::Sections(u) => {
                        for (i, r) in u.sections.iter().enumerate() {
                            section.execute(params![
                                o.site,
                                o.roadway,
                                o.machine,
                                seq,
                                i as i64,
                                e.time_unix_s,
                                r.chainage_from_m,
                                r.chainage_to_m,
                                serde_json::to_string(r)?,
                                u.centrelines_mine.get(i).map(|l| wkt::linestring_z(l))
                            ])?;
                        }
                    }
                    Body::Plan(p) => {
                        plan.execute(params![
                            o.site,
                            o.roadway,
                            o.machine,
                            seq,
                            e.time_unix_s,
                            p.plan_id as i64,
                            p.phase,
                            p.commands as i64,
                            serde_json::to_string(p)?
                        ])?;
                    }
                    Body::Surface(u) => {
                        // Envelope::decode checked that the rows hold together.
                        let rows = u.rows().map_err(anyhow::Error::msg)?;
                        surface.execute(params![
                            o.site,
                            o.roadway,
                            o.machine,
                            seq,
                            e.time_unix_s,
                            u.map_scan as i64,
                            u.first_slice,
                            u.slices,
                            u.u_bins,
                            u.slice_m,
                            u.u_bin_m,
                            mm_bytes(&rows),
                            u.design_xxh3
                        ])?;
                    }
                }
            }
        }
        tx.commit()?;
        Ok(n)
    }

    /// Per machine: (messages stored, highest seq).
    pub fn machines(&self) -> Result<BTreeMap<Origin, (u64, u64)>> {
        let mut q = self.db.prepare(
            "SELECT site, roadway, machine, COUNT(*), MAX(seq) FROM messages GROUP BY site, roadway, machine",
        )?;
        let rows = q.query_map([], |r| {
            Ok((
                origin(r)?,
                (r.get::<_, i64>(3)? as u64, r.get::<_, i64>(4)? as u64),
            ))
        })?;
        Ok(rows.collect::<rusqlite::Result<_>>()?)
    }

    /// Notes that seqs `lo..=hi` of `o` will not come (noted once, however often).
    pub fn note_lost(&self, o: &Origin, lo: u64, hi: u64) -> Result<()> {
        self.db.execute(
            "INSERT INTO lost VALUES (?1, ?2, ?3, ?4, ?5, ?6) ON CONFLICT DO NOTHING",
            params![
                o.site,
                o.roadway,
                o.machine,
                lo as i64,
                hi as i64,
                unix_now()
            ],
        )?;
        Ok(())
    }

    /// Every range noted lost, by machine and seq.
    pub fn lost(&self) -> Result<Vec<(Origin, u64, u64)>> {
        let mut q = self.db.prepare(
            "SELECT site, roadway, machine, lo, hi FROM lost ORDER BY site, roadway, machine, lo, hi",
        )?;
        let rows = q.query_map([], |r| {
            Ok((
                origin(r)?,
                r.get::<_, i64>(3)? as u64,
                r.get::<_, i64>(4)? as u64,
            ))
        })?;
        Ok(rows.collect::<rusqlite::Result<_>>()?)
    }

    /// The seqs stored of one machine, in order.
    pub fn seqs(&self, o: &Origin) -> Result<Vec<u64>> {
        let mut q = self.db.prepare(
            "SELECT seq FROM messages WHERE site = ?1 AND roadway = ?2 AND machine = ?3 ORDER BY seq",
        )?;
        let rows = q.query_map(params![o.site, o.roadway, o.machine], |r| {
            r.get::<_, i64>(0).map(|v| v as u64)
        })?;
        Ok(rows.collect::<rusqlite::Result<_>>()?)
    }

    /// Rows of a kind's table (`scans`, `sections`, `plans`) of one machine.
    pub fn rows(&self, table: &str, o: &Origin) -> Result<u64> {
        // `table` is one of three names (checked by `Store::rows`).
        let n: i64 = self.db.query_row(
            &format!(
                "SELECT COUNT(*) FROM {table} WHERE site = ?1 AND roadway = ?2 AND machine = ?3"
            ),
            params![o.site, o.roadway, o.machine],
            |r| r.get(0),
        )?;
        Ok(n as u64)
    }

    /// The section of `roadway` holding `chainage_m`, as last reported at or before
    /// `at_unix_s` (by any machine of the roadway).
    pub fn section_at(
        &self,
        site: &str,
        roadway: &str,
        chainage_m: f64,
        at_unix_s: f64,
    ) -> Result<Option<StoredSection>> {
        let row = self
            .db
            .query_row(
                "SELECT machine, seq, time_unix_s, report, centre_wkt FROM sections
                 WHERE site = ?1 AND roadway = ?2 AND from_m > ?3 - ?5 AND from_m <= ?3 AND to_m > ?3
                   AND time_unix_s <= ?4
                 ORDER BY time_unix_s DESC, seq DESC LIMIT 1",
                params![site, roadway, chainage_m, at_unix_s, MAX_SECTION_M],
                |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get::<_, i64>(1)?,
                        r.get::<_, f64>(2)?,
                        r.get::<_, String>(3)?,
                        r.get::<_, Option<String>>(4)?,
                    ))
                },
            )
            .optional()?;
        let Some((machine, seq, t, report, centre_wkt)) = row else {
            return Ok(None);
        };
        Ok(Some(StoredSection {
            origin: Origin {
                site: site.into(),
                roadway: roadway.into(),
                machine,
            },
            seq: seq as u64,
            time_unix_s: t,
            section: serde_json::from_str(&report).context("a stored section")?,
            centre_wkt,
        }))
    }

    /// Stores a query's chunks (a row per chunk and class), a chunk stored before once.
    pub fn store_cells(&mut self, chunks: &[CellsChunk]) -> Result<CellsStored> {
        let tx = self.db.transaction()?;
        let mut n = CellsStored::default();
        {
            let mut ins = tx.prepare_cached(
                "INSERT OR IGNORE INTO cells VALUES
                 (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)",
            )?;
            let mut was = tx.prepare_cached(
                "SELECT hash FROM cells WHERE site = ?1 AND roadway = ?2 AND machine = ?3
                   AND map_scan = ?4 AND first_slice = ?5 AND class = ?6",
            )?;
            for c in chunks {
                let o = &c.origin;
                let (mut fresh, mut same) = (0, true);
                for (class, pts) in c.classes() {
                    let text = wkt::multipoint_z(pts);
                    let hash = cells_hash(c, &text);
                    let rows = ins.execute(params![
                        o.site,
                        o.roadway,
                        o.machine,
                        c.map_scan as i64,
                        c.first_slice as i64,
                        class,
                        c.time_unix_s,
                        c.slices as i64,
                        c.from_m,
                        c.to_m,
                        c.frame,
                        serde_json::to_string(&c.cell_m)?,
                        pts.len() as i64,
                        text,
                        c.design_xxh3,
                        hash
                    ])?;
                    if rows == 0 {
                        let stored: i64 = was.query_row(
                            params![
                                o.site,
                                o.roadway,
                                o.machine,
                                c.map_scan as i64,
                                c.first_slice as i64,
                                class
                            ],
                            |r| r.get(0),
                        )?;
                        same &= stored == hash;
                    }
                    fresh += rows;
                }
                if fresh > 0 {
                    n.new += 1;
                } else {
                    repeated_chunk(&mut n, c, same);
                }
            }
        }
        tx.commit()?;
        Ok(n)
    }

    /// Of every chunk overlapping the range, every class of its newest answer at or
    /// before `at_unix_s`.
    pub fn cells_at(
        &self,
        site: &str,
        roadway: &str,
        (from_m, to_m): (f64, f64),
        at_unix_s: f64,
    ) -> Result<Vec<StoredCells>> {
        let mut q = self.db.prepare(
            "SELECT machine, map_scan, time_unix_s, first_slice, from_m, to_m, class, frame,
                    points_wkt
             FROM cells c
             WHERE site = ?1 AND roadway = ?2 AND from_m < ?4 AND to_m > ?3 AND time_unix_s <= ?5
               AND NOT EXISTS (
                 SELECT 1 FROM cells d
                 WHERE d.site = c.site AND d.roadway = c.roadway AND d.first_slice = c.first_slice
                   AND d.time_unix_s <= ?5
                   AND (d.time_unix_s > c.time_unix_s
                        OR (d.time_unix_s = c.time_unix_s AND d.map_scan > c.map_scan)))
             ORDER BY first_slice, class",
        )?;
        let rows = q.query_map(params![site, roadway, from_m, to_m, at_unix_s], |r| {
            Ok((
                r.get::<_, String>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, f64>(2)?,
                r.get::<_, i64>(3)?,
                r.get::<_, f64>(4)?,
                r.get::<_, f64>(5)?,
                r.get::<_, String>(6)?,
                r.get::<_, String>(7)?,
                r.get::<_, String>(8)?,
            ))
        })?;
        let mut out = Vec::new();
        for r in rows {
            let (machine, map_scan, t, first, from, to, class, frame, text) = r?;
            let points = wkt::parse_multipoint_z(&text).with_context(|| {
                format!("{site}/{roadway}/{machine} cells of slice {first}, {class}: not a MULTIPOINT Z: {text:.80}")
            })?;
            out.push(StoredCells {
                origin: Origin {
                    site: site.into(),
                    roadway: roadway.into(),
                    machine,
                },
                map_scan: map_scan as u64,
                time_unix_s: t,
                first_slice: first as u32,
                from_m: from,
                to_m: to,
                class,
                frame,
                points,
            });
        }
        Ok(out)
    }

    /// The sections whose newest report at or before `at_unix_s` has a centreline within
    /// `within_m` of `p`, nearest first. A scan of the site's sections (SQLite has no
    /// spatial index; PostgreSQL's PostGIS finds the candidates on one).
    pub fn sections_near(
        &self,
        site: &str,
        p: [f64; 3],
        within_m: f64,
        at_unix_s: f64,
    ) -> Result<Vec<NearSection>> {
        let mut q = self.db.prepare(
            "SELECT roadway, machine, seq, time_unix_s, report, centre_wkt, from_m FROM sections
             WHERE site = ?1 AND time_unix_s <= ?2
             ORDER BY roadway, from_m, time_unix_s DESC, seq DESC",
        )?;
        let mut rows = q.query(params![site, at_unix_s])?;
        let mut out = Vec::new();
        let mut last: Option<(String, f64)> = None;
        while let Some(r) = rows.next()? {
            let roadway: String = r.get(0)?;
            let from_m: f64 = r.get(6)?;
            // The newest row of each section comes first (the order above).
            if last.as_ref() == Some(&(roadway.clone(), from_m)) {
                continue;
            }
            last = Some((roadway.clone(), from_m));
            // The newest report decides: one without a centreline is not placed.
            let Some(wkt_text) = r.get::<_, Option<String>>(5)? else {
                continue;
            };
            let seq: i64 = r.get(2)?;
            let machine: String = r.get(1)?;
            let line = wkt::parse_linestring_z(&wkt_text).with_context(|| {
                format!("{site}/{roadway}/{machine} seq {seq}: a stored centreline that is not a LINESTRING Z: {wkt_text:.80}")
            })?;
            let distance_m = wkt::distance_3d(p, &line);
            if distance_m > within_m {
                continue;
            }
            let report: String = r.get(4)?;
            out.push(NearSection {
                stored: StoredSection {
                    origin: Origin {
                        site: site.into(),
                        roadway,
                        machine,
                    },
                    seq: seq as u64,
                    time_unix_s: r.get(3)?,
                    section: serde_json::from_str(&report).context("a stored section")?,
                    centre_wkt: Some(wkt_text),
                },
                distance_m,
            });
        }
        out.sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
        Ok(out)
    }

    /// The unrolled map of `roadway` at `at_unix_s`: the newest row of every run.
    pub fn surface_at(
        &self,
        site: &str,
        roadway: &str,
        at_unix_s: f64,
    ) -> Result<Vec<StoredSurface>> {
        // A row no newer row of its run (by time, then seq) outdoes: the test reads only
        // the index, so only the rows returned are read whole (their blobs).
        let mut q = self.db.prepare_cached(
            "SELECT machine, seq, time_unix_s, map_scan, first_slice, slices, u_bins, slice_m,
                    u_bin_m, delta_mm, design_xxh3
             FROM surface s WHERE site = ?1 AND roadway = ?2 AND time_unix_s <= ?3
               AND NOT EXISTS (SELECT 1 FROM surface t
                   WHERE t.site = ?1 AND t.roadway = ?2 AND t.first_slice = s.first_slice
                     AND t.time_unix_s <= ?3
                     AND (t.time_unix_s > s.time_unix_s
                          OR (t.time_unix_s = s.time_unix_s AND t.seq > s.seq)))
             ORDER BY first_slice",
        )?;
        let rows = q.query_map(params![site, roadway, at_unix_s], |r| {
            Ok(StoredSurface {
                origin: Origin {
                    site: site.into(),
                    roadway: roadway.into(),
                    machine: r.get(0)?,
                },
                seq: r.get::<_, i64>(1)? as u64,
                time_unix_s: r.get(2)?,
                map_scan: r.get::<_, i64>(3)? as u64,
                first_slice: r.get(4)?,
                slices: r.get(5)?,
                u_bins: r.get(6)?,
                slice_m: r.get(7)?,
                u_bin_m: r.get(8)?,
                delta_mm: mm_of(&r.get::<_, Vec<u8>>(9)?),
                design_xxh3: r.get(10)?,
            })
        })?;
        Ok(rows.collect::<rusqlite::Result<_>>()?)
    }

    /// Messages made in `made` and stored after `stored_after` (what a catch-up brought).
    pub fn count_made_stored_after(&self, made: (f64, f64), stored_after: f64) -> Result<u64> {
        let n: i64 = self.db.query_row(
            "SELECT COUNT(*) FROM messages WHERE time_unix_s > ?1 AND time_unix_s < ?2 AND stored_unix_s > ?3",
            params![made.0, made.1, stored_after],
            |r| r.get(0),
        )?;
        Ok(n as u64)
    }
}

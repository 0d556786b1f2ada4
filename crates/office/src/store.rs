//! The office's store: one SQLite database (WAL) holding every message of a site once.
//!
//! - `messages` is the ledger: one row per (site, roadway, machine, seq), so a message
//!   delivered twice — a catch-up overlapping what came live, an office restarted in the
//!   middle of a batch — is stored once (`INSERT OR IGNORE`, in one transaction per batch).
//! - `scans`, `sections`, `plans` hold what the messages say, a row per scan, per section
//!   window, per plan event; a section row is the machine's `SectionReport` as it sent it.
//! - The schema carries its version (`PRAGMA user_version`); [`MIGRATIONS`] take any older
//!   database to the current one at open, in order, each in its own transaction.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use rusqlite::{params, Connection, OptionalExtension};

use cutmap_core::engine::SectionReport;
use cutmap_messages::{Body, Envelope, Origin};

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
];

/// A section window is at most this long: the chainage query looks this far back.
pub const MAX_SECTION_M: f64 = 100.0;

/// What one batch did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ingested {
    /// Messages stored.
    pub new: u64,
    /// Messages already stored (delivered again).
    pub duplicate: u64,
    /// Of those, messages whose (origin, seq) is stored with other content: the machine
    /// numbered anew (a lost outbox, another folder under its names). Kept out, and logged.
    pub conflicts: u64,
}

/// A section as stored, with where it came from.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StoredSection {
    /// The machine that reported it.
    pub origin: Origin,
    /// Its message.
    pub seq: u64,
    /// When the machine sent it, s since 1970.
    pub time_unix_s: f64,
    /// The section, as the machine reported it.
    pub section: SectionReport,
}

/// The database.
pub struct Store {
    db: Connection,
}

impl Store {
    /// Opens (or creates) the database at `path` and migrates it to the current schema.
    /// A database of a newer schema than this program knows is refused.
    pub fn open(path: &Path) -> Result<Store> {
        let db = Connection::open(path)
            .with_context(|| format!("cannot open the database {}", path.display()))?;
        db.pragma_update(None, "journal_mode", "WAL")?;
        db.pragma_update(None, "synchronous", "NORMAL")?;
        db.busy_timeout(std::time::Duration::from_secs(10))?;
        let mut store = Store { db };
        store
            .migrate()
            .with_context(|| format!("{}: cannot bring the schema up to date", path.display()))?;
        Ok(store)
    }

    /// The schema's version.
    pub fn version(&self) -> Result<u32> {
        Ok(self
            .db
            .pragma_query_value(None, "user_version", |r| r.get(0))?)
    }

    fn migrate(&mut self) -> Result<()> {
        let v = self.version()? as usize;
        if v > MIGRATIONS.len() {
            bail!(
                "schema version {v}, and this program knows versions up to {}: use a newer cutmap-office",
                MIGRATIONS.len()
            );
        }
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(v) {
            let tx = self.db.transaction()?;
            tx.execute_batch(sql)
                .with_context(|| format!("migration to version {}", i + 1))?;
            tx.pragma_update(None, "user_version", (i + 1) as u32)?;
            tx.commit()?;
            tracing::info!(target: "cutmap::office", "schema migrated to version {}", i + 1);
        }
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
                "INSERT INTO sections VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
            )?;
            let mut plan =
                tx.prepare_cached("INSERT INTO plans VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)")?;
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
                    n.duplicate += 1;
                    let was: i64 = stored_hash
                        .query_row(params![o.site, o.roadway, o.machine, seq], |r| r.get(0))?;
                    if was != hash {
                        n.conflicts += 1;
                        tracing::error!(target: "cutmap::office", "{o}: seq {seq} came again with other content: the machine numbers its messages anew (its outbox was lost or replaced, or another state folder publishes under its names); the first one is kept");
                    }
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
                                serde_json::to_string(r)?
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
                            p.setpoints.len() as i64,
                            serde_json::to_string(p)?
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
                Origin {
                    site: r.get(0)?,
                    roadway: r.get(1)?,
                    machine: r.get(2)?,
                },
                (r.get::<_, i64>(3)? as u64, r.get::<_, i64>(4)? as u64),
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
        if !["scans", "sections", "plans"].contains(&table) {
            bail!("no table {table:?}: expected scans, sections or plans");
        }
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
                "SELECT machine, seq, time_unix_s, report FROM sections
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
                    ))
                },
            )
            .optional()?;
        let Some((machine, seq, t, report)) = row else {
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
        }))
    }
}

/// FNV-1a, 64 bits: a content check stable across Rust versions (std's hasher is not),
/// over a message's canonical encoding. Not a defence against forgery (that is access
/// control's), only a way to see that a number was given twice.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Seconds since 1970 now.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cutmap_messages::{ScanSummary, SectionsUpdate};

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

    #[test]
    fn a_message_twice_is_stored_once_and_the_latest_section_answers() {
        let dir = tempfile::tempdir().unwrap();
        let mut st = Store::open(&dir.path().join("o.sqlite")).unwrap();
        assert_eq!(st.version().unwrap(), MIGRATIONS.len() as u32);
        let o = Origin::new("s", "r1", "m1").unwrap();
        let scan = Envelope::new(o.clone(), 1, 10.0, Body::Scan(ScanSummary::default()));
        let a = sections(&o, 2, 11.0, 5.0, 12.5);
        let b = sections(&o, 3, 12.0, 5.0, 12.2);
        assert_eq!(
            st.ingest(&[scan.clone(), a.clone()]).unwrap(),
            Ingested {
                new: 2,
                duplicate: 0,
                conflicts: 0
            }
        );
        assert_eq!(
            st.ingest(&[a.clone(), b, scan]).unwrap(),
            Ingested {
                new: 1,
                duplicate: 2,
                conflicts: 0
            }
        );
        assert_eq!(st.seqs(&o).unwrap(), vec![1, 2, 3]);
        // Seq 3 again with other content (a machine numbering anew): kept out, counted.
        let c = sections(&o, 3, 13.0, 5.0, 11.0);
        assert_eq!(
            st.ingest(&[c]).unwrap(),
            Ingested {
                new: 0,
                duplicate: 1,
                conflicts: 1
            }
        );
        assert_eq!(st.rows("sections", &o).unwrap(), 4);
        let at = |c: f64, t: f64| {
            st.section_at("s", "r1", c, t)
                .unwrap()
                .map(|s| (s.seq, s.section.as_built_area_m2))
        };
        assert_eq!(at(5.5, 11.5), Some((2, Some(12.5))));
        assert_eq!(at(6.0, 99.0), Some((3, Some(12.2))));
        assert_eq!(at(7.0, 99.0), None, "past the last window");
        assert_eq!(at(5.5, 10.5), None, "before the first report");
        // Reopened: the schema is not migrated again, and the rows are there.
        drop(st);
        let st = Store::open(&dir.path().join("o.sqlite")).unwrap();
        assert_eq!(st.machines().unwrap()[&o], (3, 3));
    }

    #[test]
    fn a_newer_schema_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("o.sqlite");
        Connection::open(&p)
            .unwrap()
            .pragma_update(None, "user_version", 99)
            .unwrap();
        let e = Store::open(&p).err().unwrap();
        assert!(format!("{e:#}").contains("schema version 99"), "{e:#}");
    }
}

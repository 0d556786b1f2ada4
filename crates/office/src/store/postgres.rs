//! The PostgreSQL store: a site's server, the same tables as the SQLite file.
//!
//! Roles, least privilege: the database's owner runs [`Postgres::migrate`]
//! (`cutmap-office migrate`), which creates the tables; the office's ingest role needs
//! only `SELECT, INSERT` on them, a reader only `SELECT` (docs/scale.md has the `GRANT`s).
//! [`Postgres::open`] does not migrate: a role that may only write finds the schema
//! current, or is told to have it migrated.
//!
//! The version is in `cutmap_schema`; [`MIGRATIONS`] take version `i` to `i + 1`, each
//! in its own transaction, holding an advisory lock so two offices starting at once do not
//! both migrate.

use std::collections::BTreeMap;

use anyhow::{bail, Context, Result};
use postgres::{Client, NoTls};

use cutmap_messages::{Envelope, Origin};

use cutmap_messages::CellsChunk;

use super::{
    cells_hash, mm_of, pg_batch, repeated_chunk, unix_now, wkt, CellsStored, Ingested, NearSection,
    StoredCells, StoredSection, StoredSurface, MAX_SECTION_M,
};

/// The schema, version by version (the SQLite store's, in PostgreSQL's types).
pub const MIGRATIONS: &[&str] = &[
    // 1: the ledger and the three kinds.
    "CREATE TABLE messages (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq BIGINT NOT NULL,
        kind TEXT NOT NULL, time_unix_s DOUBLE PRECISION NOT NULL,
        stored_unix_s DOUBLE PRECISION NOT NULL, hash BIGINT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq));
     CREATE TABLE scans (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq BIGINT NOT NULL,
        time_unix_s DOUBLE PRECISION NOT NULL, map_scan BIGINT, stamp_ns BIGINT NOT NULL,
        outcome TEXT NOT NULL, points BIGINT NOT NULL, chainage_m DOUBLE PRECISION,
        summary TEXT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq));
     CREATE TABLE sections (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq BIGINT NOT NULL,
        idx INTEGER NOT NULL, time_unix_s DOUBLE PRECISION NOT NULL,
        from_m DOUBLE PRECISION NOT NULL, to_m DOUBLE PRECISION NOT NULL, report TEXT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq, idx));
     CREATE INDEX sections_at ON sections (site, roadway, from_m, time_unix_s);
     CREATE TABLE plans (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq BIGINT NOT NULL,
        time_unix_s DOUBLE PRECISION NOT NULL, plan_id BIGINT NOT NULL, phase TEXT NOT NULL,
        setpoints BIGINT NOT NULL, event TEXT NOT NULL,
        PRIMARY KEY (site, roadway, machine, seq));",
    // 2: the ranges a machine could no longer send (asked for, answered from later on).
    "CREATE TABLE lost (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL,
        lo BIGINT NOT NULL, hi BIGINT NOT NULL, noted_unix_s DOUBLE PRECISION NOT NULL,
        PRIMARY KEY (site, roadway, machine, lo, hi));",
    // 3: the unrolled map, a row per run of slices sent (δ as little-endian i16 mm).
    "CREATE TABLE surface (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL, seq BIGINT NOT NULL,
        time_unix_s DOUBLE PRECISION NOT NULL, map_scan BIGINT NOT NULL,
        first_slice INTEGER NOT NULL, slices INTEGER NOT NULL, u_bins INTEGER NOT NULL,
        slice_m DOUBLE PRECISION NOT NULL, u_bin_m DOUBLE PRECISION NOT NULL,
        delta_mm BYTEA NOT NULL, design_xxh3 TEXT,
        PRIMARY KEY (site, roadway, machine, seq));
     CREATE INDEX surface_at ON surface (site, roadway, first_slice, time_unix_s, seq);",
    // 4: a section's floor centreline in the mine frame, a PostGIS line (needs PostGIS in
    // the database: `migrate` checks first), on an n-D GiST index (3D distance queries).
    "ALTER TABLE sections ADD COLUMN centre geometry(LineStringZ);
     CREATE INDEX sections_centre ON sections USING GIST (centre gist_geometry_ops_nd);",
    // 5: the 3D cells asked for, a row per chunk of slices and class, the centres as a
    // PostGIS point set.
    "CREATE TABLE cells (
        site TEXT NOT NULL, roadway TEXT NOT NULL, machine TEXT NOT NULL,
        map_scan BIGINT NOT NULL, first_slice INTEGER NOT NULL, class TEXT NOT NULL,
        time_unix_s DOUBLE PRECISION NOT NULL, slices INTEGER NOT NULL,
        from_m DOUBLE PRECISION NOT NULL, to_m DOUBLE PRECISION NOT NULL, frame TEXT NOT NULL,
        cell_m TEXT NOT NULL, n INTEGER NOT NULL, points geometry(MultiPointZ) NOT NULL,
        design_xxh3 TEXT, hash BIGINT NOT NULL,
        PRIMARY KEY (site, roadway, machine, map_scan, first_slice, class));
     CREATE INDEX cells_at ON cells (site, roadway, first_slice, time_unix_s);
     CREATE INDEX cells_points ON cells USING GIST (points gist_geometry_ops_nd);",
];

/// The first migration that needs PostGIS.
const POSTGIS_FROM: usize = 3;

/// The machine of a row whose first three columns are site, roadway, machine.
pub(super) fn origin(r: &postgres::Row) -> Origin {
    Origin {
        site: r.get(0),
        roadway: r.get(1),
        machine: r.get(2),
    }
}

/// A connection to the server.
pub struct Postgres {
    db: Client,
    /// The ingest's statements, prepared at the first batch.
    ingest: Option<pg_batch::Statements>,
}

fn connect(url: &str) -> Result<Client> {
    // Credentials are in the connection string (or PGPASSFILE's file): the error names the
    // server, never the password.
    Client::connect(url, NoTls).with_context(|| {
        let shown = url.split('@').next_back().unwrap_or(url);
        format!("cannot connect to the PostgreSQL server {shown}")
    })
}

fn version(db: &mut Client) -> Result<u32> {
    let exists: bool = db
        .query_one("SELECT to_regclass('cutmap_schema') IS NOT NULL", &[])?
        .get(0);
    if !exists {
        return Ok(0);
    }
    let v: i32 = db
        .query_one("SELECT version FROM cutmap_schema", &[])?
        .get(0);
    Ok(v as u32)
}

/// Makes sure the database has PostGIS: there already (a superuser's `CREATE EXTENSION
/// postgis`, the usual way: the extension is not a trusted one), or created now where the
/// migrating role may; else an error that says who must do what.
fn postgis(tx: &mut postgres::Transaction) -> Result<()> {
    let there = tx
        .query_opt("SELECT 1 FROM pg_extension WHERE extname = 'postgis'", &[])?
        .is_some();
    if there {
        return Ok(());
    }
    let mut sp = tx.transaction()?;
    match sp.batch_execute("CREATE EXTENSION postgis") {
        Ok(()) => {
            sp.commit()?;
            tracing::info!(target: "cutmap::office", "PostGIS created in the database");
            Ok(())
        }
        Err(e) => {
            let why = e
                .as_db_error()
                .map_or_else(|| e.to_string(), |d| d.message().to_string());
            drop(sp);
            let db: String = tx.query_one("SELECT current_database()", &[])?.get(0);
            bail!(
                "the schema's version 4 keeps sections as PostGIS geometry, and database {db} has no PostGIS ({why}): as a superuser run `CREATE EXTENSION postgis;` in {db} (Debian: install postgresql-<version>-postgis-3 first), then `cutmap-office migrate` again"
            )
        }
    }
}

impl Postgres {
    /// Connects; the schema must be current.
    pub fn open(url: &str) -> Result<Postgres> {
        let mut db = connect(url)?;
        let v = version(&mut db)?;
        if v as usize != MIGRATIONS.len() {
            bail!(
                "the database's schema is at version {v}, this program's at {}: run `cutmap-office migrate --db …` as the database's owner",
                MIGRATIONS.len()
            );
        }
        Ok(Postgres { db, ingest: None })
    }

    /// Brings the schema up to date (as a role that may create tables). Returns the
    /// version.
    pub fn migrate(url: &str) -> Result<u32> {
        let mut db = connect(url)?;
        // Current already: nothing to create (so a role that may not create is fine).
        if version(&mut db)? as usize == MIGRATIONS.len() {
            return Ok(MIGRATIONS.len() as u32);
        }
        let mut tx = db.transaction()?;
        // One migrating office at a time.
        tx.execute("SELECT pg_advisory_xact_lock(7447001)", &[])?;
        tx.batch_execute("CREATE TABLE IF NOT EXISTS cutmap_schema (version INTEGER NOT NULL)")?;
        if tx
            .query_opt("SELECT version FROM cutmap_schema", &[])?
            .is_none()
        {
            tx.execute("INSERT INTO cutmap_schema VALUES (0)", &[])?;
        }
        let v: i32 = tx
            .query_one("SELECT version FROM cutmap_schema", &[])?
            .get(0);
        if v as usize > MIGRATIONS.len() {
            bail!(
                "schema version {v}, and this program knows versions up to {}: use a newer cutmap-office",
                MIGRATIONS.len()
            );
        }
        if (v as usize) <= POSTGIS_FROM {
            postgis(&mut tx)?;
        }
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(v as usize) {
            tx.batch_execute(sql)
                .with_context(|| format!("migration to version {}", i + 1))?;
            tx.execute(
                "UPDATE cutmap_schema SET version = $1",
                &[&((i + 1) as i32)],
            )?;
            tracing::info!(target: "cutmap::office", "schema migrated to version {}", i + 1);
        }
        tx.commit()?;
        Ok(MIGRATIONS.len() as u32)
    }

    /// The schema's version.
    pub fn version(&mut self) -> Result<u32> {
        version(&mut self.db)
    }

    /// Stores a batch in one transaction: each message once, however often it came
    /// (`pg_batch`: a few statements a batch).
    pub fn ingest(&mut self, batch: &[Envelope]) -> Result<Ingested> {
        if self.ingest.is_none() {
            self.ingest = Some(pg_batch::Statements::prepare(&mut self.db)?);
        }
        let st = self.ingest.as_ref().expect("prepared above");
        let mut tx = self.db.transaction()?;
        let n = pg_batch::ingest(&mut tx, st, batch, unix_now())?;
        tx.commit()?;
        Ok(n)
    }

    /// Per machine: (messages stored, highest seq).
    pub fn machines(&mut self) -> Result<BTreeMap<Origin, (u64, u64)>> {
        let rows = self.db.query(
            "SELECT site, roadway, machine, COUNT(*), MAX(seq) FROM messages GROUP BY site, roadway, machine",
            &[],
        )?;
        Ok(rows
            .iter()
            .map(|r| {
                (
                    origin(r),
                    (r.get::<_, i64>(3) as u64, r.get::<_, i64>(4) as u64),
                )
            })
            .collect())
    }

    /// Notes that seqs `lo..=hi` of `o` will not come (noted once, however often; needs
    /// only `INSERT`).
    pub fn note_lost(&mut self, o: &Origin, lo: u64, hi: u64) -> Result<()> {
        self.db.execute(
            "INSERT INTO lost VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT DO NOTHING",
            &[
                &o.site,
                &o.roadway,
                &o.machine,
                &(lo as i64),
                &(hi as i64),
                &unix_now(),
            ],
        )?;
        Ok(())
    }

    /// Every range noted lost, by machine and seq.
    pub fn lost(&mut self) -> Result<Vec<(Origin, u64, u64)>> {
        let rows = self.db.query(
            "SELECT site, roadway, machine, lo, hi FROM lost ORDER BY site, roadway, machine, lo, hi",
            &[],
        )?;
        Ok(rows
            .iter()
            .map(|r| {
                (
                    origin(r),
                    r.get::<_, i64>(3) as u64,
                    r.get::<_, i64>(4) as u64,
                )
            })
            .collect())
    }

    /// The seqs stored of one machine, in order.
    pub fn seqs(&mut self, o: &Origin) -> Result<Vec<u64>> {
        let rows = self.db.query(
            "SELECT seq FROM messages WHERE site = $1 AND roadway = $2 AND machine = $3 ORDER BY seq",
            &[&o.site, &o.roadway, &o.machine],
        )?;
        Ok(rows.iter().map(|r| r.get::<_, i64>(0) as u64).collect())
    }

    /// Rows of a kind's table of one machine (`table` checked by `Store::rows`).
    pub fn rows(&mut self, table: &str, o: &Origin) -> Result<u64> {
        let n: i64 = self
            .db
            .query_one(
                &format!("SELECT COUNT(*) FROM {table} WHERE site = $1 AND roadway = $2 AND machine = $3"),
                &[&o.site, &o.roadway, &o.machine],
            )?
            .get(0);
        Ok(n as u64)
    }

    /// The section of `roadway` holding `chainage_m`, as last reported at or before
    /// `at_unix_s`.
    pub fn section_at(
        &mut self,
        site: &str,
        roadway: &str,
        chainage_m: f64,
        at_unix_s: f64,
    ) -> Result<Option<StoredSection>> {
        let row = self.db.query_opt(
            "SELECT machine, seq, time_unix_s, report, ST_AsText(centre) FROM sections
             WHERE site = $1 AND roadway = $2 AND from_m > $3::float8 - $5::float8
               AND from_m <= $3::float8 AND to_m > $3::float8 AND time_unix_s <= $4::float8
             ORDER BY time_unix_s DESC, seq DESC LIMIT 1",
            &[&site, &roadway, &chainage_m, &at_unix_s, &MAX_SECTION_M],
        )?;
        let Some(r) = row else { return Ok(None) };
        let report: String = r.get(3);
        Ok(Some(StoredSection {
            origin: Origin {
                site: site.into(),
                roadway: roadway.into(),
                machine: r.get(0),
            },
            seq: r.get::<_, i64>(1) as u64,
            time_unix_s: r.get(2),
            section: serde_json::from_str(&report).context("a stored section")?,
            centre_wkt: r.get(4),
        }))
    }

    /// Stores a query's chunks (a row per chunk and class, the centres a PostGIS point
    /// set), a chunk stored before once.
    pub fn store_cells(&mut self, chunks: &[CellsChunk]) -> Result<CellsStored> {
        let mut tx = self.db.transaction()?;
        let ins = tx.prepare(
            "INSERT INTO cells VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13,
                 ST_GeomFromText($14::text), $15, $16)
             ON CONFLICT DO NOTHING",
        )?;
        let was = tx.prepare(
            "SELECT hash FROM cells WHERE site = $1 AND roadway = $2 AND machine = $3
               AND map_scan = $4 AND first_slice = $5 AND class = $6",
        )?;
        let mut n = CellsStored::default();
        for c in chunks {
            let o = &c.origin;
            let (mut fresh, mut same) = (0, true);
            for (class, pts) in c.classes() {
                let text = wkt::multipoint_z(pts);
                let hash = cells_hash(c, &text);
                let rows = tx.execute(
                    &ins,
                    &[
                        &o.site,
                        &o.roadway,
                        &o.machine,
                        &(c.map_scan as i64),
                        &(c.first_slice as i32),
                        &class,
                        &c.time_unix_s,
                        &(c.slices as i32),
                        &c.from_m,
                        &c.to_m,
                        &c.frame,
                        &serde_json::to_string(&c.cell_m)?,
                        &(pts.len() as i32),
                        &text,
                        &c.design_xxh3,
                        &hash,
                    ],
                )?;
                if rows == 0 {
                    let stored: i64 = tx
                        .query_one(
                            &was,
                            &[
                                &o.site,
                                &o.roadway,
                                &o.machine,
                                &(c.map_scan as i64),
                                &(c.first_slice as i32),
                                &class,
                            ],
                        )?
                        .get(0);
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
        tx.commit()?;
        Ok(n)
    }

    /// Of every chunk overlapping the range, every class of its newest answer at or
    /// before `at_unix_s`.
    pub fn cells_at(
        &mut self,
        site: &str,
        roadway: &str,
        (from_m, to_m): (f64, f64),
        at_unix_s: f64,
    ) -> Result<Vec<StoredCells>> {
        let rows = self.db.query(
            "SELECT machine, map_scan, time_unix_s, first_slice, from_m, to_m, class, frame,
                    ST_AsText(points)
             FROM cells c
             WHERE site = $1 AND roadway = $2 AND from_m < $4::float8 AND to_m > $3::float8
               AND time_unix_s <= $5::float8
               AND NOT EXISTS (
                 SELECT 1 FROM cells d
                 WHERE d.site = c.site AND d.roadway = c.roadway AND d.first_slice = c.first_slice
                   AND d.time_unix_s <= $5::float8
                   AND (d.time_unix_s > c.time_unix_s
                        OR (d.time_unix_s = c.time_unix_s AND d.map_scan > c.map_scan)))
             ORDER BY first_slice, class",
            &[&site, &roadway, &from_m, &to_m, &at_unix_s],
        )?;
        rows.iter()
            .map(|r| {
                let (machine, first, class): (String, i32, String) = (r.get(0), r.get(3), r.get(6));
                let text: String = r.get(8);
                let points = wkt::parse_multipoint_z(&text).with_context(|| {
                    format!("{site}/{roadway}/{machine} cells of slice {first}, {class}: not a MULTIPOINT Z: {text:.80}")
                })?;
                Ok(StoredCells {
                    origin: Origin {
                        site: site.into(),
                        roadway: roadway.into(),
                        machine,
                    },
                    map_scan: r.get::<_, i64>(1) as u64,
                    time_unix_s: r.get(2),
                    first_slice: first as u32,
                    from_m: r.get(4),
                    to_m: r.get(5),
                    class,
                    frame: r.get(7),
                    points,
                })
            })
            .collect()
    }

    /// The sections whose newest report at or before `at_unix_s` has a centreline within
    /// `within_m` of `p`, nearest first: the candidates by PostGIS's `ST_3DDWithin` on the
    /// n-D GiST index `sections_centre`, each one's newest report by `sections_at`.
    pub fn sections_near(
        &mut self,
        site: &str,
        p: [f64; 3],
        within_m: f64,
        at_unix_s: f64,
    ) -> Result<Vec<NearSection>> {
        // The candidates from the spatial index (any report of theirs passed near), then
        // each one's newest report at the date from `sections_at`: that one decides.
        let rows = self.db.query(
            "WITH near AS (
               SELECT DISTINCT roadway, from_m FROM sections
               WHERE site = $1 AND time_unix_s <= $6::float8
                 AND ST_3DDWithin(centre, ST_MakePoint($2, $3, $4), $5::float8))
             SELECT n.roadway, n.machine, n.seq, n.time_unix_s, n.report, ST_AsText(n.centre),
                    ST_3DDistance(n.centre, ST_MakePoint($2, $3, $4)) AS d
             FROM near, LATERAL (
               SELECT * FROM sections s
               WHERE s.site = $1 AND s.roadway = near.roadway AND s.from_m = near.from_m
                 AND s.time_unix_s <= $6::float8
               ORDER BY s.time_unix_s DESC, s.seq DESC LIMIT 1) n
             WHERE ST_3DDWithin(n.centre, ST_MakePoint($2, $3, $4), $5::float8)
             ORDER BY d, n.roadway",
            &[&site, &p[0], &p[1], &p[2], &within_m, &at_unix_s],
        )?;
        rows.iter()
            .map(|r| {
                let report: String = r.get(4);
                Ok(NearSection {
                    stored: StoredSection {
                        origin: Origin {
                            site: site.into(),
                            roadway: r.get(0),
                            machine: r.get(1),
                        },
                        seq: r.get::<_, i64>(2) as u64,
                        time_unix_s: r.get(3),
                        section: serde_json::from_str(&report).context("a stored section")?,
                        centre_wkt: r.get(5),
                    },
                    distance_m: r.get(6),
                })
            })
            .collect()
    }

    /// The unrolled map of `roadway` at `at_unix_s`: the newest row of every run.
    pub fn surface_at(
        &mut self,
        site: &str,
        roadway: &str,
        at_unix_s: f64,
    ) -> Result<Vec<StoredSurface>> {
        let rows = self.db.query(
            "SELECT DISTINCT ON (first_slice) machine, seq, time_unix_s, map_scan, first_slice,
                    slices, u_bins, slice_m, u_bin_m, delta_mm, design_xxh3
             FROM surface WHERE site = $1 AND roadway = $2 AND time_unix_s <= $3::float8
             ORDER BY first_slice, time_unix_s DESC, seq DESC",
            &[&site, &roadway, &at_unix_s],
        )?;
        Ok(rows
            .iter()
            .map(|r| StoredSurface {
                origin: Origin {
                    site: site.into(),
                    roadway: roadway.into(),
                    machine: r.get(0),
                },
                seq: r.get::<_, i64>(1) as u64,
                time_unix_s: r.get(2),
                map_scan: r.get::<_, i64>(3) as u64,
                first_slice: r.get::<_, i32>(4) as u32,
                slices: r.get::<_, i32>(5) as u32,
                u_bins: r.get::<_, i32>(6) as u32,
                slice_m: r.get(7),
                u_bin_m: r.get(8),
                delta_mm: mm_of(r.get::<_, &[u8]>(9)),
                design_xxh3: r.get(10),
            })
            .collect())
    }

    /// Messages made in `made` and stored after `stored_after`.
    pub fn count_made_stored_after(&mut self, made: (f64, f64), stored_after: f64) -> Result<u64> {
        let n: i64 = self
            .db
            .query_one(
                "SELECT COUNT(*) FROM messages WHERE time_unix_s > $1 AND time_unix_s < $2 AND stored_unix_s > $3",
                &[&made.0, &made.1, &stored_after],
            )?
            .get(0);
        Ok(n as u64)
    }
}

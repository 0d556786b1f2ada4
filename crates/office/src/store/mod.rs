//! The office's store: every message of a site once, in one database.
//!
//! - `messages` is the ledger: one row per (site, roadway, machine, seq) with a hash of the
//!   message, so a message delivered twice — a catch-up overlapping what came live, an
//!   office restarted in the middle of a batch — is stored once, and a number given again
//!   to other content is seen (a conflict).
//! - `scans`, `sections`, `plans` hold what the messages say: a row per scan, per section
//!   window, per plan event; a section row is the machine's `SectionReport` as it sent it.
//! - `surface` holds the unrolled map as the machines sent it: a row per run of slices
//!   (about 1 m) whose millimetres changed, δ per column as `i16` mm; the map at a date
//!   is the newest row of every run at or before it ([`Store::surface_at`]).
//! - `lost` holds the ranges of seqs a machine could no longer send when asked.
//! - `cells` holds the 3D cells of the chainage ranges the office asked machines for
//!   (`cutmap-office cells`): a row per chunk of about a metre and class, its cells' centres
//!   as a point set (PostGIS `MultiPointZ` on a server), by the map state (`map_scan`) they
//!   are of.
//! - A batch is one transaction: a kill in the middle stores all of it or none.
//!
//! Two databases, one schema: SQLite (a file: the default for one machine or a laptop)
//! and PostgreSQL (a site's server, with roles: the owner migrates, the office writes,
//! readers read; docs/scale.md).

mod pg_batch;
mod postgres;
mod sqlite;
pub mod wkt;

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;

use cutmap_core::engine::SectionReport;
use cutmap_messages::{Envelope, Origin};

pub use postgres::{Postgres, MIGRATIONS as POSTGRES_MIGRATIONS};
pub use sqlite::{Sqlite, MIGRATIONS as SQLITE_MIGRATIONS};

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

impl Ingested {
    /// Counts a message whose (origin, seq) was stored before, with the stored hash `was`;
    /// another content is a conflict, logged (both backends keep the first).
    fn repeated(&mut self, o: &Origin, seq: i64, was: i64, hash: i64) {
        self.duplicate += 1;
        if was != hash {
            self.conflicts += 1;
            tracing::error!(target: "cutmap::office", "{o}: seq {seq} came again with other content: the machine numbers its messages anew (its outbox was lost or replaced, or another state folder publishes under its names); the first one is kept");
        }
    }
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
    /// Its floor centreline in the mine frame as WKT (`LINESTRING Z (x y z,…)`, m), where
    /// the machine sent one (its design places the roadway in the mine).
    pub centre_wkt: Option<String>,
}

/// A section near a point of the mine ([`Store::sections_near`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct NearSection {
    /// The section, as last reported at or before the time asked.
    #[serde(flatten)]
    pub stored: StoredSection,
    /// Its centreline's distance from the point, m (3D).
    pub distance_m: f64,
}

/// A chunk's cells of one class as stored ([`Store::cells_at`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StoredCells {
    /// The machine that answered.
    pub origin: Origin,
    /// The map's scans when it answered (the map's state the cells are of).
    pub map_scan: u64,
    /// When it answered, s since 1970.
    pub time_unix_s: f64,
    /// The chunk's first slice.
    pub first_slice: u32,
    /// Its chainage range, m.
    pub from_m: f64,
    /// Its chainage range, m.
    pub to_m: f64,
    /// `under`, `over`, `within` or `not_excavated`.
    pub class: String,
    /// `mine` or `roadway`: the frame of the points.
    pub frame: String,
    /// The cells' centres, m.
    pub points: Vec<[f64; 3]>,
}

/// What storing a query's chunks did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CellsStored {
    /// Chunks stored.
    pub new: u64,
    /// Chunks of a map state stored before (asked again).
    pub duplicate: u64,
    /// Of those, chunks stored before with other cells: the machine numbers its map
    /// states anew (a new state folder under its names). Kept out, and logged.
    pub conflicts: u64,
}

/// The content check of a chunk's class row: its frame, edges, range and points.
fn cells_hash(c: &cutmap_messages::CellsChunk, points_wkt: &str) -> i64 {
    let text = format!(
        "{}|{:?}|{:?}|{:?}|{}",
        c.frame, c.cell_m, c.from_m, c.to_m, points_wkt
    );
    fnv1a(text.as_bytes()) as i64
}

/// Counts a chunk whose rows were stored before, with the stored hashes `was`.
fn repeated_chunk(n: &mut CellsStored, c: &cutmap_messages::CellsChunk, same: bool) {
    n.duplicate += 1;
    if !same {
        n.conflicts += 1;
        tracing::error!(target: "cutmap::office", "{}: the cells of slice {} at map state {} came again with other content: the machine numbers its map states anew (a new state folder under its names?); the first is kept", c.origin, c.first_slice, c.map_scan);
    }
}

/// A run of slices of the unrolled map as stored, with where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredSurface {
    /// The machine that sent it.
    pub origin: Origin,
    /// Its message.
    pub seq: u64,
    /// When the machine sent it, s since 1970.
    pub time_unix_s: f64,
    /// The scan after which the slices were so.
    pub map_scan: u64,
    /// The first slice.
    pub first_slice: u32,
    /// Slices in the run.
    pub slices: u32,
    /// Columns around the outline.
    pub u_bins: u32,
    /// Slice length, m.
    pub slice_m: f64,
    /// Column length, m.
    pub u_bin_m: f64,
    /// δ per column, mm ([`cutmap_messages::UNSEEN_MM`]: unseen), slice by slice; empty
    /// where the stored blob is not whole `i16` (an odd length: a damaged row).
    pub delta_mm: Vec<i16>,
    /// The machine's design file hash (16 hex digits), where it sent one.
    pub design_xxh3: Option<String>,
}

/// `i16` little-endian, as stored.
fn mm_bytes(rows: &[i16]) -> Vec<u8> {
    rows.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// The stored bytes as `i16` (none of an odd length: the row's check names it).
fn mm_of(bytes: &[u8]) -> Vec<i16> {
    if !bytes.len().is_multiple_of(2) {
        return Vec::new();
    }
    bytes
        .chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect()
}

/// The database: `--db FILE` (SQLite) or `--db postgres://…` (PostgreSQL).
pub enum Store {
    /// A file.
    Sqlite(Sqlite),
    /// A server.
    Postgres(Box<Postgres>),
}

macro_rules! each {
    ($self:ident, $s:ident => $e:expr) => {
        match $self {
            Store::Sqlite($s) => $e,
            Store::Postgres($s) => $e,
        }
    };
}

impl Store {
    /// Opens `spec`: a `postgres://` or `postgresql://` connection string is a server
    /// (whose schema must be current: [`Store::migrate`]), anything else an SQLite file
    /// (created and migrated if needed).
    pub fn open(spec: &str) -> Result<Store> {
        if is_server(spec) {
            Ok(Store::Postgres(Box::new(Postgres::open(spec)?)))
        } else {
            Ok(Store::Sqlite(Sqlite::open(Path::new(spec))?))
        }
    }

    /// Opens `spec` to read it: an SQLite file must exist and be current (nothing is
    /// created, migrated or locked for writing); a server as [`Store::open`].
    pub fn open_to_read(spec: &str) -> Result<Store> {
        if is_server(spec) {
            Ok(Store::Postgres(Box::new(Postgres::open(spec)?)))
        } else {
            Ok(Store::Sqlite(Sqlite::open_to_read(Path::new(spec))?))
        }
    }

    /// Brings the schema up to date (PostgreSQL: as a role that may create tables — the
    /// database's owner; SQLite: at every open).
    pub fn migrate(spec: &str) -> Result<u32> {
        if is_server(spec) {
            Postgres::migrate(spec)
        } else {
            Sqlite::open(Path::new(spec))?.version()
        }
    }

    /// The schema's version.
    pub fn version(&mut self) -> Result<u32> {
        each!(self, s => s.version())
    }

    /// Stores a batch in one transaction: each message once, however often it came.
    pub fn ingest(&mut self, batch: &[Envelope]) -> Result<Ingested> {
        each!(self, s => s.ingest(batch))
    }

    /// Per machine: (messages stored, highest seq).
    pub fn machines(&mut self) -> Result<BTreeMap<Origin, (u64, u64)>> {
        each!(self, s => s.machines())
    }

    /// Notes that seqs `lo..=hi` of `o` will not come: the machine, asked for them, answered
    /// from a later seq. Kept so a restarted office does not ask again, and so a reader
    /// sees what the record is missing for good.
    pub fn note_lost(&mut self, o: &Origin, lo: u64, hi: u64) -> Result<()> {
        each!(self, s => s.note_lost(o, lo, hi))
    }

    /// Every range noted lost: (machine, lo, hi), in order.
    pub fn lost(&mut self) -> Result<Vec<(Origin, u64, u64)>> {
        each!(self, s => s.lost())
    }

    /// The seqs stored of one machine, in order.
    pub fn seqs(&mut self, o: &Origin) -> Result<Vec<u64>> {
        each!(self, s => s.seqs(o))
    }

    /// Rows of a kind's table (`scans`, `sections`, `plans`, `surface`, `cells`) of one
    /// machine.
    pub fn rows(&mut self, table: &str, o: &Origin) -> Result<u64> {
        if !["scans", "sections", "plans", "surface", "cells"].contains(&table) {
            anyhow::bail!("no table {table:?}: expected scans, sections, plans, surface or cells");
        }
        each!(self, s => s.rows(table, o))
    }

    /// The section of `roadway` holding `chainage_m`, as last reported at or before
    /// `at_unix_s` (by any machine of the roadway).
    pub fn section_at(
        &mut self,
        site: &str,
        roadway: &str,
        chainage_m: f64,
        at_unix_s: f64,
    ) -> Result<Option<StoredSection>> {
        each!(self, s => s.section_at(site, roadway, chainage_m, at_unix_s))
    }

    /// The sections of `site` whose newest report at or before `at_unix_s` has a
    /// centreline within `within_m` of the mine-frame point `p`, nearest first (a section
    /// whose newest report has none, or has it elsewhere, is not near): on PostgreSQL a
    /// PostGIS query on the sections' GiST index, on an SQLite file a scan of the site's
    /// sections (a laptop's store).
    pub fn sections_near(
        &mut self,
        site: &str,
        p: [f64; 3],
        within_m: f64,
        at_unix_s: f64,
    ) -> Result<Vec<NearSection>> {
        if !(within_m.is_finite() && within_m >= 0.0) || p.iter().any(|v| !v.is_finite()) {
            anyhow::bail!("a point of finite coordinates and a finite distance ≥ 0 m: found {p:?} within {within_m} m");
        }
        each!(self, s => s.sections_near(site, p, within_m, at_unix_s))
    }

    /// Stores the cells a machine answered, chunk by chunk in one transaction: a row per
    /// (chunk, class), as PostGIS points on PostgreSQL; a chunk of a map state stored
    /// before (the same machine, `map_scan` and first slice) is not stored again.
    pub fn store_cells(&mut self, chunks: &[cutmap_messages::CellsChunk]) -> Result<CellsStored> {
        each!(self, s => s.store_cells(chunks))
    }

    /// The cells of `roadway` in the chunks that overlap `[from_m, to_m)`, as last asked
    /// for at or before `at_unix_s`: of every chunk, every class of its newest answer, by
    /// first slice and class.
    pub fn cells_at(
        &mut self,
        site: &str,
        roadway: &str,
        (from_m, to_m): (f64, f64),
        at_unix_s: f64,
    ) -> Result<Vec<StoredCells>> {
        each!(self, s => s.cells_at(site, roadway, (from_m, to_m), at_unix_s))
    }

    /// The unrolled map of `roadway` as it was at `at_unix_s`: of every run of slices, the
    /// newest row sent at or before then (by any machine of the roadway), by first slice.
    pub fn surface_at(
        &mut self,
        site: &str,
        roadway: &str,
        at_unix_s: f64,
    ) -> Result<Vec<StoredSurface>> {
        each!(self, s => s.surface_at(site, roadway, at_unix_s))
    }

    /// Messages made in `made` and stored after `stored_after` (what a catch-up brought).
    pub fn count_made_stored_after(&mut self, made: (f64, f64), stored_after: f64) -> Result<u64> {
        each!(self, s => s.count_made_stored_after(made, stored_after))
    }
}

fn is_server(spec: &str) -> bool {
    spec.starts_with("postgres://") || spec.starts_with("postgresql://")
}

/// FNV-1a, 64 bits: a content check stable across Rust versions (std's hasher is not),
/// over a message's canonical encoding. Not a defence against forgery (that is access
/// control's), only a way to see that a number was given twice.
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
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

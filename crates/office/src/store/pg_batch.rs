//! The PostgreSQL ingest: a batch in a handful of statements, not one per row.
//!
//! A statement is a round trip to the server, and a batch of 100 machines' next scan is
//! some 1,700 rows (a summary and 14 sections each, and the ledger's row per message): one
//! `INSERT` per row spent the batch waiting on loopback (415–445 summaries a second on
//! 2026-12-25, below the mine-scale floor of 1,000). Here each table takes its rows as
//! arrays, one parameter per column, spread by `UNNEST` into one `INSERT … SELECT`: the
//! ledger first (`ON CONFLICT DO NOTHING RETURNING` names the messages it had not seen),
//! then the stored hashes of those it had (one `SELECT`, for the conflict check), then one
//! statement per table for the fresh ones. `COPY` would be faster still but cannot skip
//! a row it has, which the ledger must.
//!
//! The outcome is the per-row ingest's, message by message: a message repeated within the
//! batch counts as delivered again, compared with the copy that was stored.

use std::collections::hash_map::Entry;
use std::collections::HashMap;

use anyhow::Result;
use postgres::{Client, Statement, Transaction};

use cutmap_messages::{Body, Envelope, Origin};

use super::{fnv1a, mm_bytes, wkt, Ingested};

/// The statements of the ingest, prepared once per connection.
pub(super) struct Statements {
    ledger: Statement,
    stored_hashes: Statement,
    scans: Statement,
    sections: Statement,
    plans: Statement,
    surface: Statement,
}

impl Statements {
    pub(super) fn prepare(db: &mut Client) -> Result<Statements> {
        Ok(Statements {
            ledger: db.prepare(
                "INSERT INTO messages
                 SELECT s, r, m, q, k, t, $7::float8, h FROM UNNEST($1::text[], $2::text[], $3::text[],
                    $4::bigint[], $5::text[], $6::float8[], $8::bigint[]) AS u(s, r, m, q, k, t, h)
                 ON CONFLICT DO NOTHING RETURNING site, roadway, machine, seq",
            )?,
            stored_hashes: db.prepare(
                "SELECT m.site, m.roadway, m.machine, m.seq, m.hash FROM messages m
                 JOIN UNNEST($1::text[], $2::text[], $3::text[], $4::bigint[]) AS u(s, r, c, q)
                 ON m.site = u.s AND m.roadway = u.r AND m.machine = u.c AND m.seq = u.q",
            )?,
            scans: db.prepare(
                "INSERT INTO scans SELECT * FROM UNNEST($1::text[], $2::text[], $3::text[],
                    $4::bigint[], $5::float8[], $6::bigint[], $7::bigint[], $8::text[],
                    $9::bigint[], $10::float8[], $11::text[])",
            )?,
            sections: db.prepare(
                "INSERT INTO sections
                 SELECT s, r, m, q, i, t, a, b, p, ST_GeomFromText(w) FROM UNNEST($1::text[],
                    $2::text[], $3::text[], $4::bigint[], $5::int[], $6::float8[], $7::float8[],
                    $8::float8[], $9::text[], $10::text[]) AS u(s, r, m, q, i, t, a, b, p, w)",
            )?,
            plans: db.prepare(
                "INSERT INTO plans SELECT * FROM UNNEST($1::text[], $2::text[], $3::text[],
                    $4::bigint[], $5::float8[], $6::bigint[], $7::text[], $8::bigint[],
                    $9::text[])",
            )?,
            surface: db.prepare(
                "INSERT INTO surface SELECT * FROM UNNEST($1::text[], $2::text[], $3::text[],
                    $4::bigint[], $5::float8[], $6::bigint[], $7::int[], $8::int[], $9::int[],
                    $10::float8[], $11::float8[], $12::bytea[], $13::text[])",
            )?,
        })
    }
}

/// The first four columns of every table: whose message.
#[derive(Default)]
struct Keys {
    site: Vec<String>,
    roadway: Vec<String>,
    machine: Vec<String>,
    seq: Vec<i64>,
}

impl Keys {
    fn push(&mut self, o: &Origin, seq: i64) {
        self.site.push(o.site.clone());
        self.roadway.push(o.roadway.clone());
        self.machine.push(o.machine.clone());
        self.seq.push(seq);
    }
    fn is_empty(&self) -> bool {
        self.seq.is_empty()
    }
}

type Key = (Origin, i64);

fn key(o: &Origin, seq: u64) -> Key {
    // Envelope::decode keeps seq within i64.
    (o.clone(), seq as i64)
}

/// A statement's arrays carry at most about this many bytes of messages: PostgreSQL
/// takes no parameter, nor message, over 1 GB, and a catch-up batch of 2,000 messages with
/// unrolled-map runs of up to 2 MiB each would come near it.
const PART_BYTES: usize = 64 << 20;

/// Stores `batch` in `tx` (committed by the caller), in parts of at most [`PART_BYTES`]
/// (one after another in the transaction: a later part sees what an earlier one stored,
/// so the counts are the same as of one part).
pub(super) fn ingest(
    tx: &mut Transaction,
    st: &Statements,
    batch: &[Envelope],
    now: f64,
) -> Result<Ingested> {
    let (mut sizes, mut hashes) = (Vec::new(), Vec::new());
    for e in batch {
        let text = e.encode();
        sizes.push(text.len());
        hashes.push(fnv1a(&text) as i64);
    }
    let mut n = Ingested::default();
    for r in parts(&sizes, PART_BYTES) {
        let m = part(tx, st, &batch[r.clone()], &hashes[r], now)?;
        n.new += m.new;
        n.duplicate += m.duplicate;
        n.conflicts += m.conflicts;
    }
    Ok(n)
}

/// Consecutive ranges of `sizes` of at most `limit` bytes each (a larger item alone).
fn parts(sizes: &[usize], limit: usize) -> Vec<std::ops::Range<usize>> {
    let (mut out, mut from, mut bytes) = (Vec::new(), 0, 0);
    for (i, &size) in sizes.iter().enumerate() {
        if i > from && bytes + size > limit {
            out.push(from..i);
            (from, bytes) = (i, 0);
        }
        bytes += size;
    }
    if from < sizes.len() {
        out.push(from..sizes.len());
    }
    out
}

/// One part of a batch.
fn part(
    tx: &mut Transaction,
    st: &Statements,
    batch: &[Envelope],
    hashes: &[i64],
    now: f64,
) -> Result<Ingested> {
    let mut n = Ingested::default();
    // Each (origin, seq) once; a later copy in the batch is compared after the ledger.
    let mut first: HashMap<Key, usize> = HashMap::new();
    let mut unique = Vec::with_capacity(batch.len());
    let mut again = Vec::new();
    for (i, e) in batch.iter().enumerate() {
        let k = key(&e.origin, e.seq);
        match first.entry(k) {
            Entry::Occupied(_) => again.push(i),
            Entry::Vacant(v) => {
                v.insert(i);
                unique.push(i);
            }
        }
    }
    // In key order: two offices writing the same messages at once lock them in one order
    // (no deadlock between their transactions).
    unique
        .sort_by(|&i, &j| (&batch[i].origin, batch[i].seq).cmp(&(&batch[j].origin, batch[j].seq)));
    let mut ledger = Keys::default();
    let (mut kind, mut time, mut hash) = (Vec::new(), Vec::new(), Vec::new());
    for &i in &unique {
        let e = &batch[i];
        ledger.push(&e.origin, e.seq as i64);
        kind.push(e.body.kind());
        time.push(e.time_unix_s);
        hash.push(hashes[i]);
    }
    // By the batch's index of each message's first copy: whether the ledger took it now,
    // and else the hash it held before.
    let mut fresh = vec![false; batch.len()];
    if !ledger.is_empty() {
        for r in tx.query(
            &st.ledger,
            &[
                &ledger.site,
                &ledger.roadway,
                &ledger.machine,
                &ledger.seq,
                &kind,
                &time,
                &now,
                &hash,
            ],
        )? {
            fresh[first[&(super::postgres::origin(&r), r.get(3))]] = true;
        }
    }
    let mut had = Keys::default();
    for &i in unique.iter().filter(|&&i| !fresh[i]) {
        had.push(&batch[i].origin, batch[i].seq as i64);
    }
    let mut held: Vec<Option<i64>> = vec![None; batch.len()];
    if !had.is_empty() {
        for r in tx.query(
            &st.stored_hashes,
            &[&had.site, &had.roadway, &had.machine, &had.seq],
        )? {
            held[first[&(super::postgres::origin(&r), r.get(3))]] = Some(r.get(4));
        }
    }
    for &i in &unique {
        if fresh[i] {
            n.new += 1;
        } else {
            let e = &batch[i];
            let was = held[i].unwrap_or(hashes[i]);
            n.repeated(&e.origin, e.seq as i64, was, hashes[i]);
        }
    }
    for &i in &again {
        let e = &batch[i];
        // The copy the database holds: the one stored before, or this batch's first.
        let f = first[&key(&e.origin, e.seq)];
        let was = held[f].unwrap_or(hashes[f]);
        n.repeated(&e.origin, e.seq as i64, was, hashes[i]);
    }
    // The fresh messages, a statement per table.
    let mut rows = Rows::default();
    for &i in unique.iter().filter(|&&i| fresh[i]) {
        rows.add(&batch[i])?;
    }
    rows.store(tx, st)?;
    Ok(n)
}

/// The fresh messages' rows, a vector per column and table.
#[derive(Default)]
struct Rows {
    scans: Keys,
    scan_time: Vec<f64>,
    scan_map: Vec<Option<i64>>,
    scan_stamp: Vec<i64>,
    scan_outcome: Vec<String>,
    scan_points: Vec<i64>,
    scan_chainage: Vec<Option<f64>>,
    scan_summary: Vec<String>,

    sections: Keys,
    section_idx: Vec<i32>,
    section_time: Vec<f64>,
    section_from: Vec<f64>,
    section_to: Vec<f64>,
    section_report: Vec<String>,
    section_centre: Vec<Option<String>>,

    plans: Keys,
    plan_time: Vec<f64>,
    plan_id: Vec<i64>,
    plan_phase: Vec<String>,
    plan_setpoints: Vec<i64>,
    plan_event: Vec<String>,

    surface: Keys,
    surface_time: Vec<f64>,
    surface_map: Vec<i64>,
    surface_first: Vec<i32>,
    surface_slices: Vec<i32>,
    surface_bins: Vec<i32>,
    surface_slice_m: Vec<f64>,
    surface_bin_m: Vec<f64>,
    surface_delta: Vec<Vec<u8>>,
    surface_design: Vec<Option<String>>,
}

impl Rows {
    fn add(&mut self, e: &Envelope) -> Result<()> {
        let o = &e.origin;
        let seq = e.seq as i64;
        match &e.body {
            Body::Scan(s) => {
                self.scans.push(o, seq);
                self.scan_time.push(e.time_unix_s);
                self.scan_map.push(s.map_scan.map(|v| v as i64));
                self.scan_stamp.push(s.stamp_ns);
                self.scan_outcome.push(s.outcome.clone());
                self.scan_points.push(s.points as i64);
                self.scan_chainage.push(s.chainage_m);
                self.scan_summary.push(serde_json::to_string(s)?);
            }
            Body::Sections(u) => {
                for (i, r) in u.sections.iter().enumerate() {
                    self.sections.push(o, seq);
                    self.section_idx.push(i as i32);
                    self.section_time.push(e.time_unix_s);
                    self.section_from.push(r.chainage_from_m);
                    self.section_to.push(r.chainage_to_m);
                    self.section_report.push(serde_json::to_string(r)?);
                    self.section_centre
                        .push(u.centrelines_mine.get(i).map(|l| wkt::linestring_z(l)));
                }
            }
            Body::Plan(p) => {
                self.plans.push(o, seq);
                self.plan_time.push(e.time_unix_s);
                self.plan_id.push(p.plan_id as i64);
                self.plan_phase.push(p.phase.clone());
                self.plan_setpoints.push(p.commands as i64);
                self.plan_event.push(serde_json::to_string(p)?);
            }
            Body::Surface(u) => {
                // Envelope::decode checked that the rows hold together.
                let rows = u.rows().map_err(anyhow::Error::msg)?;
                self.surface.push(o, seq);
                self.surface_time.push(e.time_unix_s);
                self.surface_map.push(u.map_scan as i64);
                self.surface_first.push(u.first_slice as i32);
                self.surface_slices.push(u.slices as i32);
                self.surface_bins.push(u.u_bins as i32);
                self.surface_slice_m.push(u.slice_m);
                self.surface_bin_m.push(u.u_bin_m);
                self.surface_delta.push(mm_bytes(&rows));
                self.surface_design.push(u.design_xxh3.clone());
            }
        }
        Ok(())
    }

    fn store(&self, tx: &mut Transaction, st: &Statements) -> Result<()> {
        if !self.scans.is_empty() {
            let k = &self.scans;
            tx.execute(
                &st.scans,
                &[
                    &k.site,
                    &k.roadway,
                    &k.machine,
                    &k.seq,
                    &self.scan_time,
                    &self.scan_map,
                    &self.scan_stamp,
                    &self.scan_outcome,
                    &self.scan_points,
                    &self.scan_chainage,
                    &self.scan_summary,
                ],
            )?;
        }
        if !self.sections.is_empty() {
            let k = &self.sections;
            tx.execute(
                &st.sections,
                &[
                    &k.site,
                    &k.roadway,
                    &k.machine,
                    &k.seq,
                    &self.section_idx,
                    &self.section_time,
                    &self.section_from,
                    &self.section_to,
                    &self.section_report,
                    &self.section_centre,
                ],
            )?;
        }
        if !self.plans.is_empty() {
            let k = &self.plans;
            tx.execute(
                &st.plans,
                &[
                    &k.site,
                    &k.roadway,
                    &k.machine,
                    &k.seq,
                    &self.plan_time,
                    &self.plan_id,
                    &self.plan_phase,
                    &self.plan_setpoints,
                    &self.plan_event,
                ],
            )?;
        }
        if !self.surface.is_empty() {
            let k = &self.surface;
            tx.execute(
                &st.surface,
                &[
                    &k.site,
                    &k.roadway,
                    &k.machine,
                    &k.seq,
                    &self.surface_time,
                    &self.surface_map,
                    &self.surface_first,
                    &self.surface_slices,
                    &self.surface_bins,
                    &self.surface_slice_m,
                    &self.surface_bin_m,
                    &self.surface_delta,
                    &self.surface_design,
                ],
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::parts;

    #[test]
    fn a_batch_is_cut_into_parts_of_at_most_the_limit() {
        assert!(parts(&[], 10).is_empty());
        assert_eq!(parts(&[3, 3, 3, 3], 10), vec![0..3, 3..4]);
        assert_eq!(parts(&[3, 3, 4, 1], 10), vec![0..3, 3..4]);
        // An item over the limit goes alone.
        assert_eq!(parts(&[2, 25, 2], 10), vec![0..1, 1..2, 2..3]);
        assert_eq!(parts(&[10, 10], 10), vec![0..1, 1..2]);
    }
}

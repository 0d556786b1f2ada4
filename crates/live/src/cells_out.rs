//! The cells of a chainage range, on request (docs/messages.md, "cells"): a Zenoh
//! queryable `…/<machine>/cells?from=A;to=B` whose queries are answered by the worker —
//! the one thread that owns the map — between two scans, one reply per chunk of slices
//! (about 1 m, the `surface` runs' chunks; the range is widened to whole chunks, so a chunk
//! of a map state is always the same cells however it was asked for).
//!
//! The queryable's thread only parses and waits: it hands the range to the worker
//! ([`CellsDesk`], at most [`QUEUED`] waiting; more are refused as busy), and replies what
//! the worker sends back, or a timeout after [`ANSWER_WITHIN`].

use std::collections::BTreeMap;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{anyhow, Result};
use zenoh::Wait;

use cutmap_core::classes::CellClass;
use cutmap_core::engine::RoadwayMap;
use cutmap_core::frames::{Mine, Roadway, Transform};
use cutmap_messages::{parse_cells_range, CellsChunk, Origin, VERSION};

/// Requests waiting for the worker at most.
const QUEUED: usize = 4;

/// The longest a query waits for the worker (a scan being mapped, a snapshot written).
const ANSWER_WITHIN: Duration = Duration::from_secs(10);

/// A range asked for, and where its chunks go.
pub struct CellsRequest {
    /// Chainage range, m.
    pub from_m: f64,
    /// Chainage range, m.
    pub to_m: f64,
    /// The chunks, or why there are none.
    pub reply: mpsc::SyncSender<Vec<CellsChunk>>,
}

/// The worker's side: the requests the queryable hands over.
pub struct CellsDesk {
    rx: mpsc::Receiver<CellsRequest>,
}

impl CellsDesk {
    /// The requests waiting now (never blocks).
    pub fn waiting(&self) -> Vec<CellsRequest> {
        self.rx.try_iter().collect()
    }
}

/// The queryable; dropping it undeclares it (and its thread ends).
pub struct CellsQueryable {
    _queryable: zenoh::query::Queryable<()>,
}

/// Declares `…/cells` for `origin` on `session`; the worker takes the requests from the
/// returned desk.
pub fn declare(session: &zenoh::Session, origin: &Origin) -> Result<(CellsQueryable, CellsDesk)> {
    let (to_worker, rx) = mpsc::sync_channel::<CellsRequest>(QUEUED);
    let (qtx, qrx) = mpsc::sync_channel::<zenoh::query::Query>(QUEUED);
    let key = CellsChunk::key_of(origin);
    let queryable = session
        .declare_queryable(&key)
        .callback(move |q| {
            if let Err(mpsc::TrySendError::Full(q)) = qtx.try_send(q) {
                let _ = q
                    .reply_err("the machine is answering other cells queries: ask again")
                    .wait();
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot declare the cells queryable {key}: {e}"))?;
    let who = origin.clone();
    std::thread::Builder::new()
        .name("cells".into())
        .spawn(move || {
            for q in qrx {
                answer(&q, &who, &to_worker);
            }
        })?;
    Ok((
        CellsQueryable {
            _queryable: queryable,
        },
        CellsDesk { rx },
    ))
}

fn answer(q: &zenoh::query::Query, origin: &Origin, to_worker: &mpsc::SyncSender<CellsRequest>) {
    let p = q.parameters();
    // Only from and to, each once: a repeated or unknown one is a mistake to name, not
    // something to pass over (Zenoh's `get` would take the first).
    let mut seen: Vec<&str> = Vec::new();
    for (k, _) in p.iter() {
        if !["from", "to"].contains(&k) || seen.contains(&k) {
            let why = if seen.contains(&k) {
                "given twice"
            } else {
                "unknown"
            };
            let _ = q
                .reply_err(format!("parameter {k:?}: {why}; expected from=A;to=B"))
                .wait();
            return;
        }
        seen.push(k);
    }
    let (from_m, to_m) = match parse_cells_range(p.get("from"), p.get("to")) {
        Ok(r) => r,
        Err(e) => {
            let _ = q.reply_err(e).wait();
            return;
        }
    };
    let (reply, chunks) = mpsc::sync_channel(1);
    let asked = to_worker.try_send(CellsRequest {
        from_m,
        to_m,
        reply,
    });
    if asked.is_err() {
        let _ = q
            .reply_err("the machine is answering other cells queries: ask again")
            .wait();
        return;
    }
    match chunks.recv_timeout(ANSWER_WITHIN) {
        Ok(chunks) if chunks.is_empty() => {
            let _ = q
                .reply_err(format!(
                    "from={from_m}, to={to_m}: no occupied cell of the map lies there"
                ))
                .wait();
        }
        Ok(chunks) => {
            let key = CellsChunk::key_of(origin);
            for c in chunks {
                if let Err(e) = q.reply(&key, c.encode()).wait() {
                    tracing::warn!(target: "cutmap::publish", "cannot answer a cells query: {e}");
                    return;
                }
            }
        }
        Err(_) => {
            let _ = q
                .reply_err(format!(
                    "the machine's map did not answer within {} s (it is busy mapping): ask again",
                    ANSWER_WITHIN.as_secs()
                ))
                .wait();
        }
    }
}

/// The occupied cells of the slices of `[from_m, to_m)` widened to whole chunks of about
/// a metre, chunk by chunk: centres by class, in the mine frame through `to_mine` (the
/// design's placement) or else the roadway frame, to the mm.
pub fn chunks(
    map: &RoadwayMap,
    (origin, map_scan, design_hash): (&Origin, u64, u64),
    to_mine: Option<&Transform<Roadway, Mine>>,
    from_m: f64,
    to_m: f64,
) -> Vec<CellsChunk> {
    let grid = map.grid();
    let cell = grid.cell();
    let slice_m = cell.along;
    let chunk = ((1.0 / slice_m).round() as i64).max(1);
    let first = ((from_m / slice_m).floor() as i64).div_euclid(chunk) * chunk;
    let last = ((to_m / slice_m).ceil() as i64 + chunk - 1).div_euclid(chunk) * chunk;
    let (lo, hi) = (first.max(0), last.min(grid.slices() as i64));
    if lo >= hi {
        return Vec::new();
    }
    let time_unix_s = crate::state::unix_now();
    let mm = |v: f64| (v * 1000.0).round() / 1000.0;
    let mut by_chunk: BTreeMap<i64, CellsChunk> = BTreeMap::new();
    let cells = map.classified_cells_between(lo as f64 * slice_m, hi as f64 * slice_m);
    for c in cells {
        let i = c.key.i as i64;
        if i < lo || i >= hi {
            continue;
        }
        let start = i.div_euclid(chunk) * chunk;
        let out = by_chunk.entry(start).or_insert_with(|| {
            let end = (start + chunk).min(grid.slices() as i64);
            CellsChunk {
                v: VERSION,
                origin: origin.clone(),
                map_scan,
                time_unix_s,
                frame: if to_mine.is_some() { "mine" } else { "roadway" }.into(),
                cell_m: [cell.along, cell.across, cell.up],
                first_slice: start as u32,
                slices: (end - start) as u32,
                from_m: start as f64 * slice_m,
                to_m: end as f64 * slice_m,
                under: Vec::new(),
                over: Vec::new(),
                within: Vec::new(),
                not_excavated: Vec::new(),
                design_xxh3: Some(format!("{design_hash:016x}")),
            }
        });
        let p = match to_mine {
            Some(t) => t.apply(c.centre_roadway).to_array(),
            None => c.centre_roadway.to_array(),
        }
        .map(mm);
        match c.class {
            CellClass::Under => out.under.push(p),
            CellClass::Over => out.over.push(p),
            CellClass::Within => out.within.push(p),
            CellClass::NotExcavated => out.not_excavated.push(p),
        }
    }
    by_chunk.into_values().collect()
}

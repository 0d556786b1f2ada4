//! `cutmap-office cells`: asks the machines of a roadway for the 3D cells of a chainage
//! range (their `…/cells?from=A;to=B` queryable, docs/messages.md) over a Zenoh session of
//! its own, and keeps every chunk they answer as point sets by class ([`Store::store_cells`]:
//! PostGIS `MultiPointZ` on a server). The office keeps the unrolled surface of every
//! roadway all the time; the cells, some 120 kB a metre, only where a surveyor asks.

use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use zenoh::Wait;

use cutmap_messages::{CellsChunk, Origin, KEY_PREFIX};

use crate::ingest::OfficeOptions;
use crate::store::{CellsStored, Store};

/// An ask stores at most this many chunks (100 m at 1 m chunks is 101 a machine) …
pub const MAX_ASK_CHUNKS: u64 = 2_000;

/// … and this many cells (100 m at 2 cm cells is some 10 M); the rest is refused.
pub const MAX_ASK_CELLS: u64 = 20_000_000;

/// What one ask brought.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Asked {
    /// Chunks answered and taken (every machine's).
    pub chunks: u64,
    /// Cells in them.
    pub cells: u64,
    /// Chunks stored now.
    pub stored: u64,
    /// Chunks of a map state stored before, the same.
    pub duplicate: u64,
    /// Chunks of a map state stored before with other cells (a machine that numbers its
    /// map states anew: a new state folder): the first kept, logged.
    pub conflicts: u64,
    /// Machines that answered.
    pub machines: Vec<String>,
    /// What machines answered instead of cells (a range refused, a busy map), and answers
    /// refused here (not a chunk, another roadway's, outside the range, past the limits).
    pub errors: Vec<String>,
}

/// Asks every machine of `roadway` (through `opts`' endpoints and credentials) for the
/// cells of `[from_m, to_m)`, waiting up to `wait` for their answers, and stores each
/// chunk in `opts.db` as it comes (one chunk in memory at a time).
pub fn ask(
    opts: &OfficeOptions,
    roadway: &str,
    (from_m, to_m): (f64, f64),
    wait: Duration,
) -> Result<Asked> {
    cutmap_messages::parse_cells_range(Some(&from_m.to_string()), Some(&to_m.to_string()))
        .map_err(|e| anyhow!("--from {from_m} --to {to_m}: {e}"))?;
    Origin::new(&opts.site, roadway, "x").map_err(|e| anyhow!("--site/--roadway: {e}"))?;
    let session = zenoh::open(crate::zenoh_intake::zenoh_config(opts)?)
        .wait()
        .map_err(|e| {
            anyhow!(
                "cannot open the Zenoh session (connect {:?}): {e}",
                opts.connect
            )
        })?;
    // Let the session reach its peers before it asks (a query finds only the queryables
    // declared to it by then).
    std::thread::sleep(Duration::from_millis(500));
    let key = format!(
        "{KEY_PREFIX}/{}/{roadway}/*/cells?from={from_m};to={to_m}",
        opts.site
    );
    let replies = session
        .get(&key)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .target(zenoh::query::QueryTarget::All)
        .timeout(wait)
        .wait()
        .map_err(|e| anyhow!("cannot ask {key}: {e}"))?;
    let mut asked = Asked::default();
    // Opened at the first chunk: an ask nobody answers leaves no database behind.
    let mut store: Option<Store> = None;
    let refuse = |asked: &mut Asked, why: String| {
        tracing::warn!(target: "cutmap::office", "refused: {why}");
        if asked.errors.len() < 100 {
            asked.errors.push(why);
        }
    };
    while let Ok(reply) = replies.recv() {
        let sample = match reply.result() {
            Ok(s) => s,
            Err(e) => {
                let why = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                refuse(&mut asked, format!("{key}: {why}"));
                continue;
            }
        };
        let at = sample.key_expr().as_str().to_string();
        let c = match CellsChunk::decode(&at, &sample.payload().to_bytes()) {
            Ok(c) => c,
            Err(why) => {
                refuse(&mut asked, why);
                continue;
            }
        };
        if c.origin.site != opts.site || c.origin.roadway != roadway {
            refuse(
                &mut asked,
                format!(
                    "{at}: a chunk of {}, not of {}/{roadway}",
                    c.origin, opts.site
                ),
            );
            continue;
        }
        if !(c.from_m < to_m && c.to_m > from_m) {
            refuse(
                &mut asked,
                format!(
                    "{at}: a chunk of {:?}..{:?} m, outside the {from_m}..{to_m} m asked",
                    c.from_m, c.to_m
                ),
            );
            continue;
        }
        if asked.chunks >= MAX_ASK_CHUNKS || asked.cells + c.cells() as u64 > MAX_ASK_CELLS {
            refuse(&mut asked, format!(
                "{at}: more than {MAX_ASK_CHUNKS} chunks or {MAX_ASK_CELLS} cells in one ask: the rest is not stored"
            ));
            continue;
        }
        asked.chunks += 1;
        asked.cells += c.cells() as u64;
        if !asked.machines.contains(&c.origin.machine) {
            asked.machines.push(c.origin.machine.clone());
        }
        let st = match &mut store {
            Some(s) => s,
            None => store.insert(Store::open(&opts.db)?),
        };
        let n: CellsStored = st.store_cells(std::slice::from_ref(&c))?;
        asked.stored += n.new;
        asked.duplicate += n.duplicate;
        asked.conflicts += n.conflicts;
    }
    drop(session);
    if asked.chunks == 0 {
        if asked.errors.is_empty() {
            bail!(
                "no machine of {}/{roadway} answered {key} within {} s (is one running with [publish], and is {:?} reachable?)",
                opts.site,
                wait.as_secs_f64(),
                opts.connect
            );
        }
        bail!("no cells came for {key}: {}", asked.errors.join("; "));
    }
    Ok(asked)
}

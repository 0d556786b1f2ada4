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

/// What one ask brought.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Asked {
    /// Chunks answered (every machine's).
    pub chunks: u64,
    /// Cells in them.
    pub cells: u64,
    /// Chunks stored now.
    pub stored: u64,
    /// Chunks of a map state stored before.
    pub duplicate: u64,
    /// Machines that answered.
    pub machines: Vec<String>,
    /// What machines answered instead of cells (a range refused, a busy map), and answers
    /// refused here (not a chunk, another roadway's).
    pub errors: Vec<String>,
}

/// Asks every machine of `roadway` (through `opts`' endpoints and credentials) for the
/// cells of `[from_m, to_m)`, waiting up to `wait` for their answers, and stores them in
/// `opts.db`.
pub fn ask(
    opts: &OfficeOptions,
    roadway: &str,
    (from_m, to_m): (f64, f64),
    wait: Duration,
) -> Result<Asked> {
    cutmap_messages::parse_cells_range(Some(&from_m.to_string()), Some(&to_m.to_string()))
        .map_err(|e| anyhow!("--from {from_m} --to {to_m}: {e}"))?;
    Origin::new(&opts.site, roadway, "x").map_err(|e| anyhow!("--site/--roadway: {e}"))?;
    let mut store = Store::open(&opts.db)?;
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
    let mut chunks = Vec::new();
    while let Ok(reply) = replies.recv() {
        let sample = match reply.result() {
            Ok(s) => s,
            Err(e) => {
                let why = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                tracing::warn!(target: "cutmap::office", "{key}: {why}");
                asked.errors.push(why);
                continue;
            }
        };
        let at = sample.key_expr().as_str().to_string();
        match CellsChunk::decode(&at, &sample.payload().to_bytes()) {
            Ok(c) if c.origin.site == opts.site && c.origin.roadway == roadway => {
                asked.chunks += 1;
                asked.cells += c.cells() as u64;
                if !asked.machines.contains(&c.origin.machine) {
                    asked.machines.push(c.origin.machine.clone());
                }
                chunks.push(c);
            }
            Ok(c) => asked.errors.push(format!(
                "{at}: a chunk of {}, not of {}/{roadway}: refused",
                c.origin, opts.site
            )),
            Err(why) => {
                tracing::warn!(target: "cutmap::office", "refused: {why}");
                asked.errors.push(why);
            }
        }
    }
    drop(session);
    if chunks.is_empty() {
        if asked.errors.is_empty() {
            bail!(
                "no machine of {}/{roadway} answered {key} within {} s (is one running with [publish], and reachable at {:?}?)",
                opts.site,
                wait.as_secs_f64(),
                opts.connect
            );
        }
        bail!("no cells came for {key}: {}", asked.errors.join("; "));
    }
    let CellsStored { new, duplicate } = store.store_cells(&chunks)?;
    (asked.stored, asked.duplicate) = (new, duplicate);
    Ok(asked)
}

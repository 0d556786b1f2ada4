//! The office's ingest: a Zenoh subscription to every machine of a site, a writer thread
//! storing the messages in batches, and a catch-up thread asking a machine's history
//! queryable for what the office did not get live.
//!
//! Each machine's messages are numbered from 1 without gaps (its outbox). The writer keeps,
//! per machine, the highest seq up to which it holds every message; a message beyond the
//! next one, a restart, and a sweep every few seconds (for a loss at the end of a burst,
//! which no later message reveals) ask the machine for everything after it. A machine that
//! no longer has the asked-for messages (its outbox turned over while the office was away)
//! answers from a later seq: the office logs what is lost and goes on from there.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use zenoh::Wait;

use cutmap_messages::{Envelope, Origin};

use crate::store::Store;

/// How the office runs.
#[derive(Clone, Debug)]
pub struct OfficeOptions {
    /// The database.
    pub db: PathBuf,
    /// The site whose machines it keeps.
    pub site: String,
    /// Roadways it accepts (empty: any); a message for another is refused and logged.
    pub roadways: Vec<String>,
    /// Zenoh endpoints to connect to (the machines, or the site's router).
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on.
    pub listen: Vec<String>,
    /// How often every known machine is asked for what the office may have missed.
    pub sweep: Duration,
}

/// Counters since start.
#[derive(Debug, Default)]
pub struct OfficeCounters {
    /// Messages stored.
    pub stored: AtomicU64,
    /// Messages delivered again (already stored).
    pub duplicates: AtomicU64,
    /// Messages refused (undecodable, another site or an unknown roadway).
    pub refused: AtomicU64,
    /// Messages a machine no longer had when asked.
    pub lost: AtomicU64,
}

enum Item {
    Message(Box<Envelope>),
    /// The machine's history starts after `seq`: what is before it is gone.
    GoneUpTo(Origin, u64),
}

/// Per machine: every seq up to `complete` is stored; `above` are stored seqs past it.
#[derive(Default)]
struct Track {
    complete: u64,
    above: BTreeSet<u64>,
    asked: Option<Instant>,
}

impl Track {
    fn stored(&mut self, seq: u64) {
        if seq > self.complete {
            self.above.insert(seq);
        }
        while self.above.remove(&(self.complete + 1)) {
            self.complete += 1;
        }
    }
    fn gap(&self) -> bool {
        !self.above.is_empty()
    }
}

/// Runs the office until `stop`.
pub fn run(
    opts: OfficeOptions,
    stop: Arc<AtomicBool>,
    counters: Arc<OfficeCounters>,
) -> Result<()> {
    let mut store = Store::open(&opts.db)?;
    let mut tracks: HashMap<Origin, Track> = HashMap::new();
    for (o, (count, max)) in store.machines()? {
        let mut t = Track::default();
        if count == max {
            t.complete = max;
        } else {
            for s in store.seqs(&o)? {
                t.stored(s);
            }
        }
        tracks.insert(o, t);
    }
    let session = zenoh::open(zenoh_config(&opts)?).wait().map_err(|e| {
        anyhow!(
            "cannot open the Zenoh session (connect {:?}, listen {:?}): {e}",
            opts.connect,
            opts.listen
        )
    })?;

    let (tx, rx) = mpsc::sync_channel::<Item>(20_000);
    let key = Origin::site_messages(&opts.site);
    let (live_tx, refused, site, roadways) = (
        tx.clone(),
        counters.clone(),
        opts.site.clone(),
        opts.roadways.clone(),
    );
    let _sub = session
        .declare_subscriber(&key)
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if key.ends_with("/history") {
                return;
            }
            match accept(key, &sample.payload().to_bytes(), &site, &roadways) {
                Ok(e) => {
                    // A full queue drops the message: the gap brings it back by catch-up.
                    let _ = live_tx.try_send(Item::Message(Box::new(e)));
                }
                Err(why) => {
                    refused.refused.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(target: "cutmap::office", "refused: {why}");
                }
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot subscribe to {key}: {e}"))?;
    tracing::info!(target: "cutmap::office", "subscribed to {key}; database {}", opts.db.display());

    // Catch-up: (machine or wildcard key, since) asked on a thread of its own.
    let (ask_tx, ask_rx) = mpsc::channel::<(String, Option<Origin>, u64)>();
    {
        let (session, tx, site, roadways, counters) = (
            session.clone(),
            tx.clone(),
            opts.site.clone(),
            opts.roadways.clone(),
            counters.clone(),
        );
        std::thread::Builder::new()
            .name("catch-up".into())
            .spawn(move || {
                for (key, origin, since) in ask_rx {
                    catch_up(
                        &session, &key, origin, since, &tx, &site, &roadways, &counters,
                    );
                }
            })?;
    }
    drop(tx);
    // At start: which machines the site has (each answers its newest message; one the
    // office does not hold all of is then asked for the rest).
    let _ = ask_tx.send((
        format!("{}?last", Origin::site_histories(&opts.site)),
        None,
        0,
    ));

    let mut last_sweep = Instant::now();
    let mut batch = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(first) => {
                let deadline = Instant::now() + Duration::from_millis(20);
                let mut items = vec![first];
                while items.len() < 2_000 {
                    match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                        Ok(i) => items.push(i),
                        Err(_) => break,
                    }
                }
                for i in items {
                    match i {
                        Item::Message(e) => batch.push(*e),
                        Item::GoneUpTo(o, upto) => {
                            let t = tracks.entry(o.clone()).or_default();
                            if upto > t.complete {
                                let lost = (t.complete + 1..=upto)
                                    .filter(|s| !t.above.contains(s))
                                    .count();
                                counters.lost.fetch_add(lost as u64, Ordering::Relaxed);
                                tracing::warn!(target: "cutmap::office", "{o}: messages {}..={upto} are no longer in the machine's outbox: {lost} lost", t.complete + 1);
                                for s in t.complete + 1..=upto {
                                    t.stored(s);
                                }
                            }
                        }
                    }
                }
                if !batch.is_empty() {
                    let n = store.ingest(&batch)?;
                    counters.stored.fetch_add(n.new, Ordering::Relaxed);
                    counters
                        .duplicates
                        .fetch_add(n.duplicate, Ordering::Relaxed);
                    for e in batch.drain(..) {
                        tracks.entry(e.origin.clone()).or_default().stored(e.seq);
                    }
                }
                // A gap: ask the machine (once per sweep period while it lasts).
                for (o, t) in tracks.iter_mut() {
                    if t.gap() && t.asked.is_none_or(|a| a.elapsed() >= opts.sweep) {
                        t.asked = Some(Instant::now());
                        let _ = ask_tx.send((
                            format!("{}?since={}", o.history_key(), t.complete),
                            Some(o.clone()),
                            t.complete,
                        ));
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_sweep.elapsed() >= opts.sweep {
            last_sweep = Instant::now();
            for (o, t) in tracks.iter_mut() {
                t.asked = Some(Instant::now());
                let _ = ask_tx.send((
                    format!("{}?since={}", o.history_key(), t.complete),
                    Some(o.clone()),
                    t.complete,
                ));
            }
            // Machines the office has not heard of yet.
            let _ = ask_tx.send((
                format!("{}?last", Origin::site_histories(&opts.site)),
                None,
                0,
            ));
        }
    }
    Ok(())
}

/// Decodes a message (live, or a history answer) and checks that the office takes it.
fn accept(key: &str, bytes: &[u8], site: &str, roadways: &[String]) -> Result<Envelope, String> {
    let e = if key.ends_with("/history") {
        Envelope::decode_history(key, bytes)
    } else {
        Envelope::decode(key, bytes)
    }
    .map_err(|e| e.to_string())?;
    if e.origin.site != site {
        return Err(format!(
            "key {key}: site {:?}, and this office keeps {site:?}",
            e.origin.site
        ));
    }
    if !roadways.is_empty() && !roadways.contains(&e.origin.roadway) {
        return Err(format!(
            "key {key}: roadway {:?} is not one of this office's ({})",
            e.origin.roadway,
            roadways.join(", ")
        ));
    }
    Ok(e)
}

/// Asks `key` (a machine's history, or every machine's) and queues what comes back.
#[allow(clippy::too_many_arguments)]
fn catch_up(
    session: &zenoh::Session,
    key: &str,
    origin: Option<Origin>,
    since: u64,
    tx: &mpsc::SyncSender<Item>,
    site: &str,
    roadways: &[String],
    counters: &OfficeCounters,
) {
    // No consolidation: every answer comes under the one history key, and Zenoh's
    // default would keep only the latest of them.
    let replies = match session
        .get(key)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(10))
        .wait()
    {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(target: "cutmap::office", "cannot ask {key}: {e}");
            return;
        }
    };
    // Per machine: the first seq answered and how many.
    let mut first: HashMap<Origin, (u64, u64, u64)> = HashMap::new();
    while let Ok(reply) = replies.recv() {
        match reply.result() {
            Ok(sample) => {
                let k = sample.key_expr().as_str();
                match accept(k, &sample.payload().to_bytes(), site, roadways) {
                    Ok(e) => {
                        let f = first.entry(e.origin.clone()).or_insert((e.seq, 0, e.seq));
                        f.1 += 1;
                        f.2 = f.2.max(e.seq);
                        if tx.send(Item::Message(Box::new(e))).is_err() {
                            return;
                        }
                    }
                    Err(why) => {
                        counters.refused.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(target: "cutmap::office", "refused in a catch-up: {why}");
                    }
                }
            }
            Err(e) => {
                tracing::warn!(target: "cutmap::office", "{key}: {}", String::from_utf8_lossy(&e.payload().to_bytes()))
            }
        }
    }
    // Only an answer to one machine's `since` says what it no longer has.
    let Some(origin) = origin else { return };
    for (o, (lo, n, hi)) in first.into_iter().filter(|(o, _)| *o == origin) {
        if lo > since + 1 {
            let _ = tx.send(Item::GoneUpTo(o.clone(), lo - 1));
        }
        // A full answer: there may be more after it.
        if n as usize >= HISTORY_LIMIT {
            catch_up(
                session,
                &format!("{}?since={hi}", o.history_key()),
                Some(o),
                hi,
                tx,
                site,
                roadways,
                counters,
            );
        }
    }
}

/// What one machine's history answers at most per query (the live side's
/// `outbox::HISTORY_LIMIT`).
const HISTORY_LIMIT: usize = 2_000;

fn zenoh_config(o: &OfficeOptions) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let mut set = |k: &str, v: serde_json::Value| {
        c.insert_json5(k, &v.to_string())
            .map_err(|e| anyhow!("zenoh setting {k} = {v}: {e}"))
    };
    set("mode", serde_json::json!("peer"))?;
    set("connect/endpoints", serde_json::json!(o.connect))?;
    set("listen/endpoints", serde_json::json!(o.listen))?;
    set("scouting/multicast/enabled", serde_json::json!(false))?;
    Ok(c)
}

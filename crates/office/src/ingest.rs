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

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use zenoh::Wait;

use cutmap_messages::{Envelope, Origin};

use crate::store::Store;

/// How the office runs.
#[derive(Clone, Debug)]
pub struct OfficeOptions {
    /// The database: an SQLite file, or a `postgres://` connection string.
    pub db: String,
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
    /// Messages a machine no longer had when asked (or whose copy it answered with the
    /// office refused).
    pub lost: AtomicU64,
    /// Messages whose (origin, seq) was stored with other content: the machine numbered
    /// anew (its outbox was lost, or another folder publishes under its names).
    pub conflicts: AtomicU64,
    /// Live messages dropped because the writer's queue was full (caught up later).
    pub dropped: AtomicU64,
}

enum Item {
    /// A message as it came (decoded on the writer's thread, not Zenoh's).
    Raw(String, Vec<u8>),
    /// A message from a catch-up (decoded there).
    Message(Box<Envelope>),
    /// The machine did not answer these seqs when asked for them: gone from its outbox,
    /// or answered with something the office refused.
    Gone(Origin, u64, u64),
}

/// Live messages waiting for the writer may hold at most this many bytes.
const QUEUE_BYTES: usize = 256 << 20;

/// Per machine: every seq up to `complete` is stored (or known gone); `above` are stored
/// seqs past it, `gone` ranges known gone past it.
#[derive(Default)]
struct Track {
    complete: u64,
    above: BTreeSet<u64>,
    gone: BTreeMap<u64, u64>,
    asked: Option<Instant>,
}

impl Track {
    fn stored(&mut self, seq: u64) {
        if seq > self.complete {
            self.above.insert(seq);
        }
        self.advance();
    }
    /// Seqs `lo..=hi` will not come; returns how many of them were not stored.
    fn gone(&mut self, lo: u64, hi: u64) -> u64 {
        let lo = lo.max(self.complete + 1);
        if lo > hi {
            return 0;
        }
        let have = self.above.range(lo..=hi).count() as u64;
        self.gone.insert(lo, hi);
        self.advance();
        (hi - lo + 1) - have
    }
    fn advance(&mut self) {
        loop {
            let next = self.complete + 1;
            if self.above.remove(&next) {
                self.complete = next;
            } else if let Some(hi) = self.gone.remove(&next) {
                self.complete = hi;
                self.above = self.above.split_off(&(hi + 1));
                self.gone = self.gone.split_off(&(hi + 1));
            } else {
                break;
            }
        }
    }
    fn gap(&self) -> bool {
        !self.above.is_empty()
    }
}

/// An ask of the catch-up thread: one machine's history after a seq, or (None) every
/// machine's newest message.
type Ask = Option<(Origin, u64)>;

/// Runs the office until `stop`.
pub fn run(
    opts: OfficeOptions,
    stop: Arc<AtomicBool>,
    counters: Arc<OfficeCounters>,
) -> Result<()> {
    let mut store = Store::open(&opts.db)?;
    let mut tracks: HashMap<Origin, Track> = HashMap::new();
    for (o, (count, max)) in store.machines()? {
        // Only what this office keeps is swept (a database can hold other sites).
        if accepts(&o, &opts.site, &opts.roadways).is_err() {
            continue;
        }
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
    let queued = Arc::new(AtomicUsize::new(0));
    let key = Origin::site_messages(&opts.site);
    let (live_tx, live_queued, live_counters) = (tx.clone(), queued.clone(), counters.clone());
    let _sub = session
        .declare_subscriber(&key)
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if key.ends_with("/history") {
                return;
            }
            let bytes = sample.payload().to_bytes().into_owned();
            let n = bytes.len();
            // A full queue drops the message: its gap brings it back by catch-up.
            if live_queued.fetch_add(n, Ordering::Relaxed) + n > QUEUE_BYTES
                || live_tx.try_send(Item::Raw(key.to_string(), bytes)).is_err()
            {
                live_queued.fetch_sub(n, Ordering::Relaxed);
                live_counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot subscribe to {key}: {e}"))?;
    tracing::info!(target: "cutmap::office", "subscribed to {key}; database {}", shown(&opts.db));

    // Catch-up on a thread of its own; at most one ask per machine queued or running.
    let (ask_tx, ask_rx) = mpsc::channel::<Ask>();
    let in_flight: Arc<Mutex<HashSet<Ask>>> = Arc::default();
    let ask = |a: Ask| {
        if in_flight
            .lock()
            .is_ok_and(|mut f| f.insert(a.as_ref().map(|(o, _)| (o.clone(), 0))))
        {
            let _ = ask_tx.send(a);
        }
    };
    {
        let (session, tx, site, roadways, counters, in_flight) = (
            session.clone(),
            tx.clone(),
            opts.site.clone(),
            opts.roadways.clone(),
            counters.clone(),
            in_flight.clone(),
        );
        std::thread::Builder::new()
            .name("catch-up".into())
            .spawn(move || {
                for a in ask_rx {
                    let done = a.as_ref().map(|(o, _)| (o.clone(), 0));
                    let more = match a {
                        None => {
                            newest(&session, &site, &tx, &roadways, &counters);
                            true
                        }
                        Some((o, since)) => {
                            catch_up(&session, &o, since, &tx, &site, &roadways, &counters)
                        }
                    };
                    if let Ok(mut f) = in_flight.lock() {
                        f.remove(&done);
                    }
                    if !more {
                        return;
                    }
                }
            })?;
    }
    drop(tx);
    // At start: which machines the site has (each answers its newest message; one the
    // office does not hold all of is then asked for the rest).
    ask(None);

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
                        Item::Raw(key, bytes) => {
                            queued.fetch_sub(bytes.len(), Ordering::Relaxed);
                            match accept(&key, &bytes, &opts.site, &opts.roadways) {
                                Ok(e) => batch.push(e),
                                Err(why) => {
                                    counters.refused.fetch_add(1, Ordering::Relaxed);
                                    tracing::warn!(target: "cutmap::office", "refused: {why}");
                                }
                            }
                        }
                        Item::Message(e) => batch.push(*e),
                        Item::Gone(o, lo, hi) => {
                            let lost = tracks.entry(o.clone()).or_default().gone(lo, hi);
                            if lost > 0 {
                                counters.lost.fetch_add(lost, Ordering::Relaxed);
                                tracing::warn!(target: "cutmap::office", "{o}: messages {lo}..={hi} did not come when asked for (no longer in the machine's outbox, or refused here): {lost} lost");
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
                    counters.conflicts.fetch_add(n.conflicts, Ordering::Relaxed);
                    for e in batch.drain(..) {
                        tracks.entry(e.origin.clone()).or_default().stored(e.seq);
                    }
                }
                // A gap: ask the machine (once per sweep period while it lasts).
                for (o, t) in tracks.iter_mut() {
                    if t.gap() && t.asked.is_none_or(|a| a.elapsed() >= opts.sweep) {
                        t.asked = Some(Instant::now());
                        ask(Some((o.clone(), t.complete)));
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
                ask(Some((o.clone(), t.complete)));
            }
            // Machines the office has not heard of yet.
            ask(None);
        }
    }
    Ok(())
}

/// A database spec without its password.
fn shown(db: &str) -> &str {
    db.rsplit('@').next().unwrap_or(db)
}

/// Whether the office keeps this origin's messages.
fn accepts(o: &Origin, site: &str, roadways: &[String]) -> Result<(), String> {
    if o.site != site {
        return Err(format!("site {:?}, and this office keeps {site:?}", o.site));
    }
    if !roadways.is_empty() && !roadways.contains(&o.roadway) {
        return Err(format!(
            "roadway {:?} is not one of this office's ({})",
            o.roadway,
            roadways.join(", ")
        ));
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
    accepts(&e.origin, site, roadways).map_err(|why| format!("key {key}: {why}"))?;
    Ok(e)
}

/// Replies of a query, no consolidation: every answer comes under the one history key,
/// and Zenoh's default would keep only the latest of them.
fn ask_replies(
    session: &zenoh::Session,
    key: &str,
) -> Option<zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>> {
    match session
        .get(key)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(10))
        .wait()
    {
        Ok(r) => Some(r),
        Err(e) => {
            tracing::warn!(target: "cutmap::office", "cannot ask {key}: {e}");
            None
        }
    }
}

/// Every machine's newest message (`…/history?last`).
fn newest(
    session: &zenoh::Session,
    site: &str,
    tx: &mpsc::SyncSender<Item>,
    roadways: &[String],
    counters: &OfficeCounters,
) {
    let key = format!("{}?last", Origin::site_histories(site));
    let Some(replies) = ask_replies(session, &key) else {
        return;
    };
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            match accept(
                sample.key_expr().as_str(),
                &sample.payload().to_bytes(),
                site,
                roadways,
            ) {
                Ok(e) => {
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
    }
}

/// Asks one machine for everything after `since`, answer after answer, and queues what
/// comes; a seq the answers skip is reported gone. Returns false once the writer is gone.
fn catch_up(
    session: &zenoh::Session,
    origin: &Origin,
    mut since: u64,
    tx: &mpsc::SyncSender<Item>,
    site: &str,
    roadways: &[String],
    counters: &OfficeCounters,
) -> bool {
    loop {
        let key = format!("{}?since={since}", origin.history_key());
        let Some(replies) = ask_replies(session, &key) else {
            return true;
        };
        let (mut next, mut answered) = (since + 1, 0usize);
        while let Ok(reply) = replies.recv() {
            let sample = match reply.result() {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!(target: "cutmap::office", "{key}: {}", String::from_utf8_lossy(&e.payload().to_bytes()));
                    continue;
                }
            };
            answered += 1;
            match accept(
                sample.key_expr().as_str(),
                &sample.payload().to_bytes(),
                site,
                roadways,
            ) {
                Ok(e) if e.origin == *origin && e.seq >= next => {
                    if e.seq > next
                        && tx
                            .send(Item::Gone(origin.clone(), next, e.seq - 1))
                            .is_err()
                    {
                        return false;
                    }
                    next = e.seq + 1;
                    if tx.send(Item::Message(Box::new(e))).is_err() {
                        return false;
                    }
                }
                Ok(e) => {
                    tracing::warn!(target: "cutmap::office", "{key}: answered {} seq {} out of order: passed over", e.origin, e.seq);
                }
                Err(why) => {
                    counters.refused.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(target: "cutmap::office", "refused in a catch-up: {why}");
                }
            }
        }
        // A full answer: there may be more after it.
        if answered < HISTORY_LIMIT {
            return true;
        }
        since = next - 1;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_closes_its_gaps_by_stored_and_gone_seqs() {
        let mut t = Track::default();
        for s in [1, 2, 4, 5, 9] {
            t.stored(s);
        }
        assert_eq!((t.complete, t.gap()), (2, true));
        // 3 is gone; 6..=8 gone except what is stored.
        assert_eq!(t.gone(3, 3), 1);
        assert_eq!(t.complete, 5);
        assert_eq!(t.gone(6, 10), 4, "9 was stored");
        assert_eq!((t.complete, t.gap()), (10, false));
        // A range far ahead is kept until the seqs before it come; no step per seq.
        assert_eq!(t.gone(1_000, u64::MAX / 2), u64::MAX / 2 - 999);
        assert_eq!(t.complete, 10);
        for s in 11..1_000 {
            t.stored(s);
        }
        assert_eq!((t.complete, t.gap()), (u64::MAX / 2, false));
        // Gone below what is complete changes nothing.
        assert_eq!(t.gone(1, 5), 0);
    }
}

//! The office's ingest: the writer storing a site's messages in batches, from one of two
//! sources — a Zenoh subscription with catch-up from each machine's outbox
//! ([`crate::zenoh_intake`]), or an MQTT broker's subscription ([`crate::mqtt`]).
//!
//! Each machine's messages are numbered from 1 without gaps (its outbox). Over Zenoh the
//! writer keeps, per machine, the highest seq up to which it holds every message; a
//! message beyond the next one, a restart, and a sweep every few seconds (for a loss at
//! the end of a burst, which no later message reveals) ask the machine for everything
//! after it. A machine that no longer has the asked-for messages (its outbox turned over
//! while the office was away) answers from a later seq: the office logs what is lost, notes
//! the range in the store (`lost`: not asked for again, shown by `cutmap-office status`)
//! and goes on from there. Over MQTT the broker's persistent session is the catch-up: a
//! message is acknowledged only after the batch holding it is committed.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::Result;

use cutmap_messages::{Envelope, Origin};

use crate::mqtt::MqttSource;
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
    /// Take the messages from this MQTT broker instead of Zenoh.
    pub mqtt: Option<MqttSource>,
    /// Zenoh: the users that may open links to the office, each a machine that may speak
    /// only for itself (`zenoh_guard`); none: any peer that reaches the office.
    pub zenoh_users: Option<crate::zenoh_guard::Users>,
    /// Zenoh: what the office presents when it opens a link to a peer that checks.
    pub zenoh_credentials: Option<crate::zenoh_guard::Credentials>,
    /// Zenoh: share the site with the other offices that do, as this id, each keeping a
    /// part of the roadways ([`crate::share`]).
    pub share_as: Option<String>,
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
    /// Messages of roadways another office keeps (`--share-as`), passed over.
    pub others: AtomicU64,
}

/// What acknowledges a delivered message to its source once it is stored or refused.
pub(crate) type Ack = Box<dyn FnOnce() + Send>;

pub(crate) enum Item {
    /// A message as it came (decoded on the writer's thread, not the transport's), and
    /// what to acknowledge it with.
    Raw(String, Vec<u8>, Option<Ack>),
    /// A message from a catch-up (decoded there).
    Message(Box<Envelope>),
    /// The machine did not answer these seqs when asked for them: gone from its outbox,
    /// or answered with something the office refused.
    Gone(Origin, u64, u64),
}

/// Live messages waiting for the writer may hold at most this many bytes.
pub(crate) const QUEUE_BYTES: usize = 256 << 20;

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

/// Runs the office until `stop`.
pub fn run(
    opts: OfficeOptions,
    stop: Arc<AtomicBool>,
    counters: Arc<OfficeCounters>,
) -> Result<()> {
    let mut store = Store::open(&opts.db)?;
    let share = opts
        .share_as
        .as_deref()
        .map(|me| Arc::new(crate::share::Share::new(me)));
    let keeps = |o: &Origin| {
        accepts(o, &opts.site, &opts.roadways).is_ok()
            && share.as_ref().is_none_or(|s| s.keeps(&o.roadway))
    };
    let mut tracks = tracks_from(&mut store, &keeps)?;
    // The roadways heard of (in the database or since start): whose each is, logged.
    let mut known: BTreeSet<String> = (store.machines()?.into_keys())
        .filter(|o| accepts(o, &opts.site, &opts.roadways).is_ok())
        .map(|o| o.roadway)
        .collect();
    let heard = |known: &mut BTreeSet<String>, e: &Envelope| {
        if let Some(s) = share
            .as_ref()
            .filter(|_| !known.contains(&e.origin.roadway))
        {
            known.insert(e.origin.roadway.clone());
            let whose = if s.keeps(&e.origin.roadway) {
                "this office"
            } else {
                "another office"
            };
            tracing::info!(target: "cutmap::office", "roadway {} heard of: kept by {whose}", e.origin.roadway);
        }
    };
    let (tx, rx) = mpsc::sync_channel::<Item>(20_000);
    let queued = Arc::new(AtomicUsize::new(0));
    // Exactly one source: with MQTT there is nothing to ask (the broker redelivers).
    let (zenoh, _mqtt) = match &opts.mqtt {
        Some(m) => (
            None,
            Some(crate::mqtt::start(m, &opts.site, tx, queued.clone())?),
        ),
        None => {
            let z = crate::zenoh_intake::start(
                &opts,
                tx,
                queued.clone(),
                counters.clone(),
                share.clone(),
            )?;
            // At start: which machines the site has (each answers its newest message; one
            // the office does not hold all of is then asked for the rest).
            z.ask(None);
            (Some(z), None)
        }
    };
    tracing::info!(target: "cutmap::office", "storing site {} in {}", opts.site, shown(&opts.db));

    let mut last_sweep = Instant::now();
    // None: the first look logs the set as it is then (the watch may have changed it
    // before this line, and a change seen only by comparing would go unsaid).
    let mut shared_as: Option<u64> = None;
    let mut sweep_now = false;
    let mut batch = Vec::new();
    let mut acks: Vec<Ack> = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        // The site's offices changed: this office's roadways are read again from the
        // database (another office stored them until now) and asked for at once, before
        // the next items are taken (so a roadway newly kept starts from what is stored).
        if let Some(s) = share.as_ref().filter(|s| Some(s.changes()) != shared_as) {
            shared_as = Some(s.changes());
            tracks = tracks_from(&mut store, &keeps)?;
            let mine: Vec<&str> = known
                .iter()
                .filter(|r| s.keeps(r))
                .map(String::as_str)
                .collect();
            tracing::info!(target: "cutmap::office", "offices sharing site {}: {}; this one keeps, of the roadways heard of ({}): {}", opts.site, s.offices().join(", "), known.len(), mine.join(", "));
            sweep_now = true;
        }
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
                        Item::Raw(key, bytes, ack) => {
                            queued.fetch_sub(bytes.len(), Ordering::Relaxed);
                            acks.extend(ack);
                            let e = accept(&key, &bytes, &opts.site, &opts.roadways);
                            if let Ok(e) = &e {
                                heard(&mut known, e);
                            }
                            match e {
                                Ok(e) if !keeps(&e.origin) => {
                                    counters.others.fetch_add(1, Ordering::Relaxed);
                                }
                                Ok(e) => batch.push(e),
                                Err(why) => {
                                    counters.refused.fetch_add(1, Ordering::Relaxed);
                                    tracing::warn!(target: "cutmap::office", "refused: {why}");
                                }
                            }
                        }
                        Item::Message(e) => {
                            heard(&mut known, &e);
                            if keeps(&e.origin) {
                                batch.push(*e);
                            } else {
                                counters.others.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                        // Another office's roadway now: that office asks on its own.
                        Item::Gone(o, ..) if !keeps(&o) => {}
                        Item::Gone(o, lo, hi) => {
                            let lost = tracks.entry(o.clone()).or_default().gone(lo, hi);
                            if lost > 0 {
                                store.note_lost(&o, lo, hi)?;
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
                // Committed (or refused): acknowledged, in the order they came.
                for a in acks.drain(..) {
                    a();
                }
                // A gap: ask the machine (once per sweep period while it lasts).
                if let Some(z) = &zenoh {
                    for (o, t) in tracks.iter_mut() {
                        if t.gap() && t.asked.is_none_or(|a| a.elapsed() >= opts.sweep) {
                            t.asked = Some(Instant::now());
                            z.ask(Some((o.clone(), t.complete)));
                        }
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if let Some(z) = zenoh
            .as_ref()
            .filter(|_| sweep_now || last_sweep.elapsed() >= opts.sweep)
        {
            sweep_now = false;
            last_sweep = Instant::now();
            for (o, t) in tracks.iter_mut() {
                t.asked = Some(Instant::now());
                z.ask(Some((o.clone(), t.complete)));
            }
            // Machines the office has not heard of yet.
            z.ask(None);
        }
    }
    Ok(())
}

/// What the store holds of every machine the office keeps (`keeps`), as tracks, with the
/// ranges found lost before (not asked for again).
fn tracks_from(
    store: &mut Store,
    keeps: &impl Fn(&Origin) -> bool,
) -> Result<HashMap<Origin, Track>> {
    let mut tracks: HashMap<Origin, Track> = HashMap::new();
    for (o, (count, max)) in store.machines()? {
        // Only what this office keeps is swept (a database can hold other sites).
        if !keeps(&o) {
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
    for (o, lo, hi) in store.lost()? {
        if let Some(t) = tracks.get_mut(&o) {
            t.gone(lo, hi);
        }
    }
    Ok(tracks)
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
pub(crate) fn accept(
    key: &str,
    bytes: &[u8],
    site: &str,
    roadways: &[String],
) -> Result<Envelope, String> {
    let e = if key.ends_with("/history") {
        Envelope::decode_history(key, bytes)
    } else {
        Envelope::decode(key, bytes)
    }
    .map_err(|e| e.to_string())?;
    accepts(&e.origin, site, roadways).map_err(|why| format!("key {key}: {why}"))?;
    Ok(e)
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

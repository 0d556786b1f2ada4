//! The office's Zenoh side: the live subscription to every machine of a site, and the
//! catch-up thread that asks a machine's history queryable (`…/history?since=N`, answered
//! from its outbox) for what the office did not get live.

use std::collections::HashSet;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use zenoh::Wait;

use cutmap_messages::Origin;

use crate::ingest::{accept, Item, OfficeCounters, OfficeOptions, QUEUE_BYTES};

/// An ask of the catch-up thread: one machine's history after a seq, or (None) every
/// machine's newest message.
pub(crate) type Ask = Option<(Origin, u64)>;

/// The session, its subscription and the catch-up thread; dropping it ends all three.
pub(crate) struct ZenohIntake {
    _session: zenoh::Session,
    _sub: zenoh::pubsub::Subscriber<()>,
    _membership: Option<crate::share::Membership>,
    ask_tx: mpsc::Sender<Ask>,
    in_flight: Arc<Mutex<HashSet<Ask>>>,
}

impl ZenohIntake {
    /// Queues an ask; at most one per machine is queued or running.
    pub(crate) fn ask(&self, a: Ask) {
        if self
            .in_flight
            .lock()
            .is_ok_and(|mut f| f.insert(a.as_ref().map(|(o, _)| (o.clone(), 0))))
        {
            let _ = self.ask_tx.send(a);
        }
    }
}

/// Subscribes to the site's messages and starts the catch-up thread, both feeding `tx`.
pub(crate) fn start(
    opts: &OfficeOptions,
    tx: mpsc::SyncSender<Item>,
    queued: Arc<AtomicUsize>,
    counters: Arc<OfficeCounters>,
    share: Option<Arc<crate::share::Share>>,
) -> Result<ZenohIntake> {
    let session = zenoh::open(zenoh_config(opts)?).wait().map_err(|e| {
        anyhow!(
            "cannot open the Zenoh session (connect {:?}, listen {:?}): {e}",
            opts.connect,
            opts.listen
        )
    })?;
    let key = Origin::site_messages(&opts.site);
    let (live_tx, live_counters) = (tx.clone(), counters.clone());
    let sub = session
        .declare_subscriber(&key)
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if key.ends_with("/history") {
                return;
            }
            let bytes = sample.payload().to_bytes().into_owned();
            let n = bytes.len();
            // A full queue drops the message: its gap brings it back by catch-up.
            if queued.fetch_add(n, Ordering::Relaxed) + n > QUEUE_BYTES
                || live_tx
                    .try_send(Item::Raw(key.to_string(), bytes, None))
                    .is_err()
            {
                queued.fetch_sub(n, Ordering::Relaxed);
                live_counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot subscribe to {key}: {e}"))?;
    tracing::info!(target: "cutmap::office", "subscribed to Zenoh {key}");
    let membership = match share {
        Some(s) => Some(crate::share::join(&session, &opts.site, s)?),
        None => None,
    };

    let (ask_tx, ask_rx) = mpsc::channel::<Ask>();
    let in_flight: Arc<Mutex<HashSet<Ask>>> = Arc::default();
    let (s, site, roadways, f) = (
        session.clone(),
        opts.site.clone(),
        opts.roadways.clone(),
        in_flight.clone(),
    );
    std::thread::Builder::new()
        .name("catch-up".into())
        .spawn(move || {
            for a in ask_rx {
                let done = a.as_ref().map(|(o, _)| (o.clone(), 0));
                let more = match a {
                    None => {
                        newest(&s, &site, &tx, &roadways, &counters);
                        true
                    }
                    Some((o, since)) => catch_up(&s, &o, since, &tx, &site, &roadways, &counters),
                };
                if let Ok(mut f) = f.lock() {
                    f.remove(&done);
                }
                if !more {
                    return;
                }
            }
        })?;
    Ok(ZenohIntake {
        _session: session,
        _sub: sub,
        _membership: membership,
        ask_tx,
        in_flight,
    })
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

pub(crate) fn zenoh_config(o: &OfficeOptions) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let mut set = |k: &str, v: serde_json::Value| {
        c.insert_json5(k, &v.to_string())
            .map_err(|e| anyhow!("zenoh setting {k} = {v}: {e}"))
    };
    set("mode", serde_json::json!("peer"))?;
    set("connect/endpoints", serde_json::json!(o.connect))?;
    set("listen/endpoints", serde_json::json!(o.listen))?;
    set("scouting/multicast/enabled", serde_json::json!(false))?;
    crate::zenoh_guard::configure(
        &mut c,
        &o.site,
        o.zenoh_users.as_ref(),
        o.zenoh_credentials.as_ref(),
    )?;
    Ok(c)
}

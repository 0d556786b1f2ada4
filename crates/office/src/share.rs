//! Offices that share a site's ingest over Zenoh, dividing the roadways among themselves.
//!
//! `cutmap-office serve --share-as ID` declares a Zenoh liveliness token
//! `cutmap/v1/<site>/@offices/<ID>` and asks twice a second which of the site's others
//! are alive (Zenoh answers with the tokens declared and not gone: undeclared, or their
//! session's links closed or silent past the lease); one left out of two answers in a row
//! is gone. Every roadway belongs to one office of those alive,
//! chosen by rendezvous hashing: the office whose xxh3 of `ID/roadway` is highest. Every
//! office computes the same owner from the same set, needs no election and no messages of
//! its own, and when an office comes or goes only the roadways it held or now takes change
//! hands.
//!
//! An office stores only its roadways' messages and passes the others over (counted, not
//! refused). When the set changes it reads again from the database — the one truth they
//! share — what it holds of each machine of its roadways and asks the machines' outboxes
//! for the rest, as after a restart. While two offices see different sets, a roadway may
//! have two owners (harmless: the ingest is idempotent) or, between an office's death and
//! the others hearing of it, none: what that roadway's machines publish meanwhile comes by
//! that catch-up. The set seen is logged at every change.
//!
//! Why not a crate or an election: Zenoh's liveliness already is the membership a
//! partition needs; rendezvous hashing is one line over it.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::time::Duration;

use anyhow::{anyhow, Result};
use zenoh::Wait;

/// The site's offices' liveliness tokens.
pub fn offices_key(site: &str) -> String {
    format!("cutmap/v1/{site}/@offices")
}

/// The office of `offices` that keeps `roadway` (rendezvous hashing); none if empty.
pub fn owner<'a>(offices: impl IntoIterator<Item = &'a str>, roadway: &str) -> Option<&'a str> {
    offices.into_iter().max_by_key(|o| {
        (
            xxhash_rust::xxh3::xxh3_64(format!("{o}/{roadway}").as_bytes()),
            *o,
        )
    })
}

/// This office's view of the site's offices.
#[derive(Debug)]
pub struct Share {
    me: String,
    offices: RwLock<BTreeSet<String>>,
    changes: AtomicU64,
}

impl Share {
    /// An office `me` alone (until it hears of others).
    pub fn new(me: &str) -> Share {
        Share {
            me: me.to_string(),
            offices: RwLock::new(BTreeSet::from([me.to_string()])),
            changes: AtomicU64::new(0),
        }
    }

    /// Whether this office keeps `roadway`.
    pub fn keeps(&self, roadway: &str) -> bool {
        let offices = self.offices.read().unwrap_or_else(|p| p.into_inner());
        owner(offices.iter().map(String::as_str), roadway) == Some(self.me.as_str())
    }

    /// How many times the set has changed: the writer compares it between batches.
    pub fn changes(&self) -> u64 {
        self.changes.load(Ordering::SeqCst)
    }

    /// The offices seen now.
    pub fn offices(&self) -> Vec<String> {
        let offices = self.offices.read().unwrap_or_else(|p| p.into_inner());
        offices.iter().cloned().collect()
    }

    /// The offices alive now (this one is, whatever the answer).
    fn now(&self, mut alive: BTreeSet<String>) {
        alive.insert(self.me.clone());
        let mut offices = self.offices.write().unwrap_or_else(|p| p.into_inner());
        if *offices != alive {
            *offices = alive;
            self.changes.fetch_add(1, Ordering::SeqCst);
        }
    }
}

/// How often an office asks which offices are alive.
const LOOK_EVERY: Duration = Duration::from_millis(500);

/// This office's token and its look at the others'; dropping it withdraws both.
pub(crate) struct Membership {
    _token: zenoh::liveliness::LivelinessToken,
    stop: Arc<AtomicBool>,
}

impl Drop for Membership {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Declares `share`'s token on `session` and keeps `share` up to date with the others.
///
/// The others are asked for (a liveliness query every [`LOOK_EVERY`]) rather than
/// subscribed to: each answer is the whole set alive, so nothing rests on having been
/// told of every appearance and departure in turn.
pub(crate) fn join(session: &zenoh::Session, site: &str, share: Arc<Share>) -> Result<Membership> {
    let base = offices_key(site);
    let mine = format!("{base}/{}", share.me);
    let token = session
        .liveliness()
        .declare_token(&mine)
        .wait()
        .map_err(|e| anyhow!("cannot declare this office's liveliness token {mine}: {e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let (s, halt, prefix) = (session.clone(), stop.clone(), format!("{base}/"));
    let me = share.me.clone();
    std::thread::Builder::new()
        .name("offices".into())
        .spawn(move || {
            // The previous answer: an office is taken as gone only when two answers in a
            // row leave it out (one slow to answer must not move its roadways away and back).
            let mut before = BTreeSet::new();
            while !halt.load(Ordering::Relaxed) {
                let started = std::time::Instant::now();
                match s
                    .liveliness()
                    .get(format!("{prefix}*"))
                    .timeout(LOOK_EVERY)
                    .wait()
                {
                    Ok(replies) => {
                        let mut alive = BTreeSet::new();
                        while let Ok(r) = replies.recv() {
                            if let Ok(sample) = r.result() {
                                if let Some(id) = sample.key_expr().as_str().strip_prefix(&prefix) {
                                    alive.insert(id.to_string());
                                }
                            }
                        }
                        let seen: BTreeSet<String> = alive.union(&before).cloned().collect();
                        before = alive;
                        share.now(seen);
                    }
                    Err(e) => {
                        tracing::warn!(target: "cutmap::office", "cannot ask which offices share the site: {e}");
                    }
                }
                std::thread::sleep(LOOK_EVERY.saturating_sub(started.elapsed()));
            }
        })?;
    tracing::info!(target: "cutmap::office", "sharing site {site} with the offices that declare {base}/*, as {me}");
    Ok(Membership {
        _token: token,
        stop,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roadways(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("r{i}")).collect()
    }

    #[test]
    fn every_roadway_has_one_owner_and_the_shares_are_even() {
        let offices = ["east", "west", "north"];
        let rs = roadways(3_000);
        let mut count = [0usize; 3];
        for r in &rs {
            let o = owner(offices, r).unwrap();
            count[offices.iter().position(|x| *x == o).unwrap()] += 1;
            // The order the offices are seen in does not matter.
            assert_eq!(owner(offices.iter().rev().copied(), r), Some(o));
        }
        for c in count {
            assert!((900..=1_100).contains(&c), "{count:?}");
        }
        assert_eq!(owner([], "r0"), None);
    }

    #[test]
    fn an_office_gone_moves_only_its_roadways() {
        let rs = roadways(1_000);
        let (three, two) = (["a", "b", "c"], ["a", "c"]);
        for r in &rs {
            let before = owner(three, r).unwrap();
            let after = owner(two, r).unwrap();
            if before != "b" {
                assert_eq!(before, after, "{r} moved from {before} to {after}");
            }
        }
    }

    #[test]
    fn an_office_keeps_what_it_owns_of_those_it_sees() {
        let s = Share::new("a");
        assert!(
            roadways(50).iter().all(|r| s.keeps(r)),
            "alone, it keeps all"
        );
        let set = |ids: &[&str]| ids.iter().map(|i| i.to_string()).collect::<BTreeSet<_>>();
        s.now(set(&["b"]));
        s.now(set(&["a", "b"]));
        assert_eq!(
            (s.changes(), s.offices()),
            (1, vec!["a".into(), "b".into()])
        );
        for r in &roadways(50) {
            assert_eq!(s.keeps(r), owner(["a", "b"], r) == Some("a"));
        }
        s.now(set(&[]));
        assert_eq!(s.changes(), 2);
        assert!(roadways(50).iter().all(|r| s.keeps(r)));
    }
}

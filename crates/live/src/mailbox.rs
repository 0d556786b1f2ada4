//! The one-scan mailbox between the receiving side and the mapping worker.
//!
//! Back-pressure for a lidar: a scan that waits while a newer one arrives is worth less
//! than the newer one, and a queue that grows when scans come faster than they are mapped
//! grows without bound. So the mailbox holds one scan: a new one replaces the waiting one,
//! and the replaced ones are counted (they are in the recording, never lost silently).
//! `std::sync::mpsc` and crossbeam's bounded channels block or refuse the sender when full;
//! neither replaces, hence these forty lines.

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// What [`Mailbox::take`] found.
#[derive(Debug)]
pub enum Taken<T> {
    /// The newest item.
    Item(T),
    /// Nothing arrived within the timeout, or the taker was nudged ([`Mailbox::nudge`]).
    Timeout,
    /// Closed and empty: no item will come.
    Closed,
}

struct Slot<T> {
    item: Option<T>,
    replaced: u64,
    closed: bool,
    nudged: bool,
}

/// A single-slot, newest-wins mailbox.
pub struct Mailbox<T> {
    slot: Mutex<Slot<T>>,
    ready: Condvar,
    taken: Condvar,
}

impl<T> Default for Mailbox<T> {
    fn default() -> Self {
        Mailbox {
            slot: Mutex::new(Slot {
                item: None,
                replaced: 0,
                closed: false,
                nudged: false,
            }),
            ready: Condvar::new(),
            taken: Condvar::new(),
        }
    }
}

impl<T> Mailbox<T> {
    fn lock(&self) -> MutexGuard<'_, Slot<T>> {
        // A panic while holding the lock cannot leave the slot half-written (it is one
        // Option); keep going with what it holds.
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Puts `item` in, replacing the waiting one (counted). Returns whether one was
    /// replaced.
    pub fn put(&self, item: T) -> bool {
        let mut s = self.lock();
        let replaced = s.item.replace(item).is_some();
        if replaced {
            s.replaced += 1;
        }
        drop(s);
        self.ready.notify_one();
        replaced
    }

    /// Takes the waiting item, waiting up to `timeout` for one.
    pub fn take(&self, timeout: Duration) -> Taken<T> {
        let s = self.lock();
        let (mut s, _) = self
            .ready
            .wait_timeout_while(s, timeout, |s| s.item.is_none() && !s.closed && !s.nudged)
            .unwrap_or_else(|e| e.into_inner());
        s.nudged = false;
        match s.item.take() {
            Some(t) => {
                self.taken.notify_all();
                Taken::Item(t)
            }
            None if s.closed => Taken::Closed,
            None => Taken::Timeout,
        }
    }

    /// Waits until the waiting item has been taken (a replay as fast as possible hands
    /// over every scan instead of replacing them).
    pub fn wait_taken(&self) {
        let s = self.lock();
        let _s = self
            .taken
            .wait_while(s, |s| s.item.is_some() && !s.closed)
            .unwrap_or_else(|e| e.into_inner());
    }

    /// No more items will be put; `take` returns what waits, then `Closed`.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
        self.taken.notify_all();
    }

    /// Wakes a waiting (or the next) `take` without an item: it returns `Timeout` (the
    /// worker has other news: a plan made on its own thread).
    pub fn nudge(&self) {
        self.lock().nudged = true;
        self.ready.notify_all();
    }

    /// Items replaced before they were taken, so far.
    pub fn replaced(&self) -> u64 {
        self.lock().replaced
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn the_newest_wins_and_the_rest_are_counted() {
        let m = Mailbox::default();
        for i in 0..10 {
            m.put(i);
        }
        assert!(matches!(m.take(Duration::ZERO), Taken::Item(9)));
        assert_eq!(m.replaced(), 9);
        assert!(matches!(m.take(Duration::from_millis(1)), Taken::Timeout));
        m.close();
        assert!(matches!(m.take(Duration::from_secs(5)), Taken::Closed));
    }

    #[test]
    fn a_nudge_wakes_the_taker_without_an_item() {
        let m = Arc::new(Mailbox::<u32>::default());
        let m2 = m.clone();
        let t = std::thread::spawn(move || {
            let t0 = std::time::Instant::now();
            (m2.take(Duration::from_secs(30)), t0.elapsed())
        });
        std::thread::sleep(Duration::from_millis(20));
        m.nudge();
        let (taken, waited) = t.join().map_err(|_| ()).unwrap();
        assert!(matches!(taken, Taken::Timeout));
        assert!(waited < Duration::from_secs(20));
        // The nudge is used up: the next take waits its timeout.
        assert!(matches!(m.take(Duration::from_millis(1)), Taken::Timeout));
    }

    #[test]
    fn a_waiting_taker_wakes_on_put() {
        let m = Arc::new(Mailbox::default());
        let m2 = m.clone();
        let t = std::thread::spawn(move || m2.take(Duration::from_secs(30)));
        std::thread::sleep(Duration::from_millis(20));
        m.put(7u32);
        assert!(matches!(t.join().map_err(|_| ()), Ok(Taken::Item(7))));
    }
}

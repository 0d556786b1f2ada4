//! Slowing a password guesser: after [`FREE_FAILURES`] wrong logins from one address, or
//! [`FREE_FAILURES_PER_USER`] for one user name from anywhere, every further attempt must
//! wait 2^(n − free) seconds after the last failure, up to [`MAX_WAIT`]; an attempt that
//! comes sooner is refused at once, without an argon2 verification, so a flood costs the
//! machine almost nothing. The name's allowance is larger so that a few wrong guesses
//! from elsewhere do not lock the operator out of her own login (a guesser with many
//! addresses still meets the name's waits). A correct login clears its address's and its
//! name's count. The table is bounded ([`MAX_ENTRIES`]: the oldest entries go first).
//!
//! On top, the page runs one argon2 verification at a time (a semaphore in `routes.rs`), so
//! guessers from many addresses share one core at most and the scan processing keeps the
//! other.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Wrong logins from one address before its waits start.
pub const FREE_FAILURES: u32 = 5;
/// Wrong logins for one user name, from anywhere, before its waits start.
pub const FREE_FAILURES_PER_USER: u32 = 20;
/// The longest wait.
pub const MAX_WAIT: Duration = Duration::from_secs(60);
/// Entries kept at most.
pub const MAX_ENTRIES: usize = 4096;

#[derive(Clone, Copy)]
struct Entry {
    failures: u32,
    last: Instant,
}

/// What failures are counted by, and how many are free.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Key {
    name: String,
    free: u32,
}

impl Key {
    /// A client address.
    pub fn address(ip: std::net::IpAddr) -> Key {
        Key {
            name: format!("ip:{ip}"),
            free: FREE_FAILURES,
        }
    }
    /// A user name (as typed).
    pub fn user(name: &str) -> Key {
        Key {
            name: format!("user:{name}"),
            free: FREE_FAILURES_PER_USER,
        }
    }
}

/// Failure counts per key.
#[derive(Default)]
pub struct Throttle {
    map: Mutex<HashMap<String, Entry>>,
}

fn wait_after(failures: u32, free: u32) -> Duration {
    if failures < free {
        return Duration::ZERO;
    }
    let n = (failures - free).min(16);
    Duration::from_secs(1u64 << n).min(MAX_WAIT)
}

impl Throttle {
    /// How long the keys must still wait (zero: an attempt may be checked now).
    pub fn wait(&self, keys: &[Key]) -> Duration {
        let m = self.map.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        keys.iter()
            .filter_map(|k| m.get(&k.name).map(|e| (e, k.free)))
            .map(|(e, free)| (e.last + wait_after(e.failures, free)).saturating_duration_since(now))
            .max()
            .unwrap_or(Duration::ZERO)
    }

    /// Counts a wrong login for the keys; the failures now counted (the largest).
    pub fn failed(&self, keys: &[Key]) -> u32 {
        let mut m = self.map.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        if m.len() + keys.len() > MAX_ENTRIES {
            // Forget what is least recent: the oldest half.
            let mut ages: Vec<Instant> = m.values().map(|e| e.last).collect();
            ages.sort_unstable();
            let cut = ages[ages.len() / 2];
            m.retain(|_, e| e.last > cut);
        }
        let mut most = 0;
        for k in keys {
            let e = m.entry(k.name.clone()).or_insert(Entry {
                failures: 0,
                last: now,
            });
            e.failures = e.failures.saturating_add(1);
            e.last = now;
            most = most.max(e.failures);
        }
        most
    }

    /// Clears the keys after a correct login.
    pub fn cleared(&self, keys: &[Key]) {
        let mut m = self.map.lock().unwrap_or_else(|e| e.into_inner());
        for k in keys {
            m.remove(&k.name);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_start_after_the_free_failures_and_double() {
        let t = Throttle::default();
        let ip = |s: &str| Key::address(s.parse().unwrap());
        let k = vec![ip("127.0.0.1"), Key::user("ana")];
        for _ in 0..FREE_FAILURES - 1 {
            t.failed(&k);
            assert_eq!(t.wait(&k), Duration::ZERO);
        }
        t.failed(&k);
        let w = t.wait(&k);
        assert!(
            w > Duration::from_millis(900) && w <= Duration::from_secs(1),
            "{w:?}"
        );
        t.failed(&k);
        assert!(t.wait(&k) > Duration::from_millis(1900));
        // The name from another address: free until its own allowance is spent.
        assert_eq!(t.wait(&[ip("10.0.0.2"), Key::user("ana")]), Duration::ZERO);
        for _ in 0..FREE_FAILURES_PER_USER {
            t.failed(&[Key::user("ana")]);
        }
        assert!(t.wait(&[ip("10.0.0.2"), Key::user("ana")]) > Duration::ZERO);
        assert_eq!(t.wait(&[ip("10.0.0.2"), Key::user("bob")]), Duration::ZERO);
        t.cleared(&k);
        assert_eq!(t.wait(&k), Duration::ZERO);
        assert_eq!(wait_after(1000, FREE_FAILURES), MAX_WAIT);
    }

    #[test]
    fn the_table_stays_bounded() {
        let t = Throttle::default();
        for i in 0..(MAX_ENTRIES * 3) {
            t.failed(&[Key::user(&i.to_string())]);
        }
        assert!(t.map.lock().unwrap().len() <= MAX_ENTRIES);
    }
}

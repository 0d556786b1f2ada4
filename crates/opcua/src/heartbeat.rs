//! The controller's heartbeat: a counter the PLC changes; when it stops changing for
//! longer than the timeout (or never started), the controller is taken as gone — the
//! live process withdraws a released plan and approves none until it is back.

use std::sync::Mutex;
use std::time::{Duration, Instant};

struct Inner {
    last_value: Option<u32>,
    last_change: Instant,
    lost: Option<String>,
}

/// The heartbeat's watch.
pub struct Heartbeat {
    timeout: Duration,
    inner: Mutex<Inner>,
}

/// What [`Heartbeat::check`] found changed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Change {
    /// The heartbeat is missing: why.
    Lost(String),
    /// It is back.
    Back,
}

/// Why there is no controller before its first heartbeat.
pub const NEVER: &str = "no heartbeat from the controller yet";

impl Heartbeat {
    /// Lost until the first beat.
    pub fn new(timeout: Duration) -> Heartbeat {
        Heartbeat {
            timeout,
            inner: Mutex::new(Inner {
                last_value: None,
                last_change: Instant::now(),
                lost: Some(NEVER.into()),
            }),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The PLC wrote `n`; only a changed value counts.
    pub fn beat(&self, n: u32) {
        let mut g = self.lock();
        if g.last_value != Some(n) {
            g.last_value = Some(n);
            g.last_change = Instant::now();
        }
    }

    /// What changed since the last check, at `now`.
    pub fn check(&self, now: Instant) -> Option<Change> {
        let mut g = self.lock();
        let silent = now.saturating_duration_since(g.last_change);
        let alive = g.last_value.is_some() && silent <= self.timeout;
        match (&g.lost, alive) {
            (None, false) => {
                let why = format!(
                    "the controller's heartbeat has not changed for {:.1} s (timeout {:.1} s)",
                    silent.as_secs_f64(),
                    self.timeout.as_secs_f64()
                );
                g.lost = Some(why.clone());
                Some(Change::Lost(why))
            }
            (Some(_), true) => {
                g.lost = None;
                Some(Change::Back)
            }
            _ => None,
        }
    }

    /// The active fault, if any.
    pub fn fault(&self) -> Option<String> {
        self.lock().lost.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lost_until_a_beat_then_lost_again_when_the_counter_stops() {
        let h = Heartbeat::new(Duration::from_millis(50));
        let t0 = Instant::now();
        assert_eq!(h.fault().as_deref(), Some(NEVER));
        assert_eq!(h.check(t0), None, "still lost, no change");
        h.beat(1);
        assert_eq!(h.check(Instant::now()), Some(Change::Back));
        assert_eq!(h.fault(), None);
        std::thread::sleep(Duration::from_millis(30));
        h.beat(2);
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(h.check(Instant::now()), None, "changed 30 ms ago");
        // The same value again is no beat.
        h.beat(2);
        std::thread::sleep(Duration::from_millis(40));
        assert!(matches!(h.check(Instant::now()), Some(Change::Lost(_))));
        assert!(h.fault().unwrap().contains("has not changed"));
        h.beat(3);
        assert_eq!(h.check(Instant::now()), Some(Change::Back));
    }
}

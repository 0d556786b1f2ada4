//! The machine's poses, kept by header stamp, and the match of a scan to its pose.
//!
//! ROS 2 publishes the pose (PoseStamped, or Odometry) on its own topic at its own rate; a
//! scan is matched to the pose at its header stamp the way tf2 does: the two poses that
//! bracket the stamp, interpolated (position linearly, orientation by slerp), if both lie
//! within `max_gap` of it; the nearest one if only one side does. A scan whose stamp is
//! newer than every pose waits (up to the configured time) for the pose after it, so the
//! match does not depend on which message happened to arrive first — and replaying the
//! recording gives the same poses as the live run.

use std::collections::BTreeMap;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// How many poses are kept (a 100 Hz pose source: 40 s).
pub const KEPT_POSES: usize = 4096;
/// A pose stamp this far behind the newest one is a clock that jumped back.
pub const CLOCK_JUMP_NS: i64 = 1_000_000_000;

/// One pose as received: position (m) and unit orientation, in the pose topic's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position_m: [f64; 3],
    /// Orientation (normalised).
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// A pose from a message's position and quaternion (x, y, z, w): refused unless the
    /// quaternion has norm 1 within 1e-3 (a driver that sends zeros has no orientation).
    pub fn from_message(position_m: [f64; 3], xyzw: [f64; 4]) -> Result<Pose, String> {
        let q = Quaternion::new(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
        let n = q.norm();
        if !n.is_finite() || (n - 1.0).abs() > 1e-3 || position_m.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "position {position_m:?}, quaternion {xyzw:?} (norm {n}): expected finite numbers and a unit quaternion"
            ));
        }
        Ok(Pose {
            position_m,
            orientation: UnitQuaternion::from_quaternion(q),
        })
    }

    fn lerp(&self, other: &Pose, t: f64) -> Pose {
        let a = Vector3::from(self.position_m);
        let b = Vector3::from(other.position_m);
        Pose {
            position_m: (a + (b - a) * t).into(),
            orientation: self.orientation.slerp(&other.orientation, t),
        }
    }
}

/// The outcome of matching a scan stamp.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseMatch {
    /// The pose at the stamp, and how far the nearest pose used lies from it, ns.
    Found(Pose, i64),
    /// No pose at or after the stamp yet: wait for one.
    Wait,
    /// No pose near the stamp: why.
    Missing(String),
}

/// The poses received so far, by stamp (ns).
#[derive(Default)]
pub struct PoseBuffer {
    poses: BTreeMap<i64, Pose>,
}

impl PoseBuffer {
    /// Adds a pose. A stamp more than [`CLOCK_JUMP_NS`] behind the newest means the clock
    /// jumped back: the buffer is cleared (the old timeline cannot be matched any more) and
    /// the jump returned, for the log.
    pub fn insert(&mut self, stamp_ns: i64, pose: Pose) -> Option<i64> {
        let jump = self
            .poses
            .last_key_value()
            .map(|(&t, _)| t - stamp_ns)
            .filter(|&back| back > CLOCK_JUMP_NS);
        if jump.is_some() {
            self.poses.clear();
        }
        self.poses.insert(stamp_ns, pose);
        while self.poses.len() > KEPT_POSES {
            self.poses.pop_first();
        }
        jump
    }

    /// Poses kept.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether no pose is kept.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The pose at `stamp_ns` within `max_gap_ns`. With `final_try`, a stamp newer than
    /// every pose takes the newest pose (if within the gap) instead of waiting.
    pub fn at(&self, stamp_ns: i64, max_gap_ns: i64, final_try: bool) -> PoseMatch {
        let before = self.poses.range(..=stamp_ns).next_back();
        let after = self.poses.range(stamp_ns..).next();
        match (before, after) {
            (Some((&t0, p0)), Some((&t1, p1))) => {
                let (g0, g1) = (stamp_ns - t0, t1 - stamp_ns);
                if t0 == t1 {
                    PoseMatch::Found(*p0, 0)
                } else if g0 <= max_gap_ns && g1 <= max_gap_ns {
                    let t = g0 as f64 / (t1 - t0) as f64;
                    PoseMatch::Found(p0.lerp(p1, t), g0.min(g1))
                } else if g0 <= max_gap_ns {
                    PoseMatch::Found(*p0, g0)
                } else if g1 <= max_gap_ns {
                    PoseMatch::Found(*p1, g1)
                } else {
                    missing(g0.min(g1), max_gap_ns)
                }
            }
            (Some((&t0, p0)), None) => {
                if !final_try {
                    PoseMatch::Wait
                } else if stamp_ns - t0 <= max_gap_ns {
                    PoseMatch::Found(*p0, stamp_ns - t0)
                } else {
                    missing(stamp_ns - t0, max_gap_ns)
                }
            }
            (None, Some((&t1, p1))) => {
                if t1 - stamp_ns <= max_gap_ns {
                    PoseMatch::Found(*p1, t1 - stamp_ns)
                } else {
                    missing(t1 - stamp_ns, max_gap_ns)
                }
            }
            (None, None) if final_try => PoseMatch::Missing("no pose received yet".into()),
            (None, None) => PoseMatch::Wait,
        }
    }
}

fn missing(gap_ns: i64, max_gap_ns: i64) -> PoseMatch {
    PoseMatch::Missing(format!(
        "the nearest pose is {:.1} ms from the scan's stamp (limit {:.1} ms)",
        gap_ns as f64 * 1e-6,
        max_gap_ns as f64 * 1e-6
    ))
}

/// A [`PoseBuffer`] shared between the receiving side and the worker, which waits on it.
#[derive(Default)]
pub struct PoseHub {
    buffer: Mutex<PoseBuffer>,
    arrived: Condvar,
}

impl PoseHub {
    fn lock(&self) -> MutexGuard<'_, PoseBuffer> {
        self.buffer.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Adds a pose (see [`PoseBuffer::insert`]) and wakes a waiting worker.
    pub fn insert(&self, stamp_ns: i64, pose: Pose) -> Option<i64> {
        let j = self.lock().insert(stamp_ns, pose);
        self.arrived.notify_all();
        j
    }

    /// The pose at `stamp_ns`, waiting up to `wait` for a pose at or after it.
    pub fn wait_for(&self, stamp_ns: i64, max_gap_ns: i64, wait: Duration) -> PoseMatch {
        let deadline = Instant::now() + wait;
        let mut b = self.lock();
        loop {
            match b.at(stamp_ns, max_gap_ns, false) {
                PoseMatch::Wait => {}
                m => return m,
            }
            let now = Instant::now();
            if now >= deadline {
                return b.at(stamp_ns, max_gap_ns, true);
            }
            b = self
                .arrived
                .wait_timeout(b, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
    }

    /// The match as a live scan would see it now: `Wait` while no pose at or after
    /// `stamp_ns` is in the buffer.
    pub fn peek(&self, stamp_ns: i64, max_gap_ns: i64) -> PoseMatch {
        self.lock().at(stamp_ns, max_gap_ns, false)
    }

    /// The pose at `stamp_ns` without waiting (replay of a recording: every pose up to the
    /// window after the scan has been read).
    pub fn now_at(&self, stamp_ns: i64, max_gap_ns: i64) -> PoseMatch {
        self.lock().at(stamp_ns, max_gap_ns, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, yaw_deg: f64) -> Pose {
        Pose {
            position_m: [x, 0.0, 0.0],
            orientation: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()),
        }
    }

    #[test]
    fn a_stamp_between_two_poses_is_interpolated() {
        let mut b = PoseBuffer::default();
        b.insert(1_000, pose(1.0, 0.0));
        b.insert(3_000, pose(3.0, 20.0));
        let PoseMatch::Found(p, gap) = b.at(1_500, 10_000, false) else {
            panic!("no pose")
        };
        assert!((p.position_m[0] - 1.5).abs() < 1e-12);
        assert!((p.orientation.euler_angles().2.to_degrees() - 5.0).abs() < 1e-9);
        assert_eq!(gap, 500);
    }

    #[test]
    fn a_stamp_after_every_pose_waits_then_takes_the_newest_within_the_gap() {
        let mut b = PoseBuffer::default();
        b.insert(1_000, pose(1.0, 0.0));
        assert_eq!(b.at(1_400, 500, false), PoseMatch::Wait);
        assert!(matches!(b.at(1_400, 500, true), PoseMatch::Found(_, 400)));
        assert!(matches!(b.at(1_600, 500, true), PoseMatch::Missing(_)));
    }

    #[test]
    fn far_poses_are_missing_and_a_clock_jump_clears() {
        let mut b = PoseBuffer::default();
        b.insert(10_000_000_000, pose(1.0, 0.0));
        b.insert(12_000_000_000, pose(2.0, 0.0));
        assert!(matches!(
            b.at(11_000_000_000, 50_000_000, false),
            PoseMatch::Missing(_)
        ));
        assert_eq!(
            b.insert(5_000, pose(0.0, 0.0)),
            Some(12_000_000_000 - 5_000)
        );
        assert_eq!(b.len(), 1);
    }

    #[test]
    fn a_quaternion_that_is_not_unit_is_refused() {
        assert!(Pose::from_message([0.0; 3], [0.0; 4]).is_err());
        assert!(Pose::from_message([0.0; 3], [0.0, 0.0, 0.0, 1.0]).is_ok());
        assert!(Pose::from_message([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).is_err());
    }
}

//! `builtin_interfaces/msg/Time` and `std_msgs/msg/Header`, the start of every stamped
//! message (`int32 sec`, `uint32 nanosec`, `string frame_id`).

use super::cdr::{CdrReader, CdrWriter, DecodeError};

/// builtin_interfaces/msg/Time: seconds and nanoseconds since the epoch of the sender's
/// clock (ROS time or the system clock).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Stamp {
    /// Whole seconds (may be negative).
    pub sec: i32,
    /// Nanoseconds within the second, normally `0..1_000_000_000`.
    pub nanosec: u32,
}

const NS: i64 = 1_000_000_000;

impl Stamp {
    /// Nanoseconds since the epoch (`sec * 1e9 + nanosec`; never overflows: |sec| < 2^31).
    pub fn as_ns(self) -> i64 {
        i64::from(self.sec) * NS + i64::from(self.nanosec)
    }

    /// The stamp of `ns` nanoseconds (nanosec in `0..1e9`, also for negative times). Times
    /// beyond the `int32` seconds of the message (before 1901, after 2038) are clamped to the
    /// first or last representable stamp.
    pub fn from_ns(ns: i64) -> Stamp {
        let sec = ns.div_euclid(NS);
        let nanosec = ns.rem_euclid(NS) as u32;
        if sec > i64::from(i32::MAX) {
            Stamp {
                sec: i32::MAX,
                nanosec: (NS - 1) as u32,
            }
        } else if sec < i64::from(i32::MIN) {
            Stamp {
                sec: i32::MIN,
                nanosec: 0,
            }
        } else {
            Stamp {
                sec: sec as i32,
                nanosec,
            }
        }
    }
}

/// Reads a `std_msgs/msg/Header`: the stamp and the frame id.
pub(crate) fn read_header(r: &mut CdrReader<'_>) -> Result<(Stamp, String), DecodeError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    Ok((Stamp { sec, nanosec }, frame_id))
}

/// Writes a `std_msgs/msg/Header`.
pub(crate) fn write_header(w: &mut CdrWriter, stamp: Stamp, frame_id: &str) {
    w.i32(stamp.sec);
    w.u32(stamp.nanosec);
    w.string(frame_id);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_round_trip_through_nanoseconds() {
        for ns in [
            0i64,
            1,
            999_999_999,
            1_000_000_000,
            -1,
            -1_500_000_000,
            1_700_000_000_123_456_789,
        ] {
            let s = Stamp::from_ns(ns);
            assert!(s.nanosec < 1_000_000_000);
            assert_eq!(s.as_ns(), ns, "{s:?}");
        }
        assert_eq!(
            Stamp::from_ns(-1),
            Stamp {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        assert_eq!(Stamp::from_ns(i64::MAX).sec, i32::MAX);
        assert_eq!(
            Stamp::from_ns(i64::MIN),
            Stamp {
                sec: i32::MIN,
                nanosec: 0
            }
        );
    }
}

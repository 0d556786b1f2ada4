//! Poses from a list instead of a topic (`[ros] pose_list`): for a lidar whose machine
//! publishes no pose, with the poses surveyed or computed afterwards, the way a scan list
//! gives `cutmap detect` the pose of each scan file.
//!
//! One pose per line, whitespace or commas: `stamp_s x_m y_m z_m a1_deg a2_deg a3_deg` —
//! the scan list's columns with the scan's header stamp (seconds since 1970, as in the
//! PointCloud2 header, up to nine decimals) in place of the file; the angles in the machine
//! file's `[navigation] rotation` order. `#` starts a comment. Stamps strictly increase.
//! A scan takes the pose whose stamp is nearest its own, within `max_pose_gap_ms`; the
//! angles are used as written (no quaternion in between), so a scan mapped live with a
//! pose list gives the cells `cutmap detect --scan-list` gives with the same numbers.

use std::path::{Path, PathBuf};

use cutmap_io::config::ConfigError;

/// The largest pose list read, bytes (as a scan list).
pub const MAX_POSE_LIST_BYTES: u64 = 64 << 20;

/// A pose list, loaded and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseList {
    /// The file.
    pub path: PathBuf,
    /// (stamp ns, position m, angles degrees), by stamp.
    entries: Vec<(i64, [f64; 3], [f64; 3])>,
}

/// `"1800000000.25"` → ns, exactly (no float in between); `None` unless digits, an
/// optional point and at most nine decimals, within i64.
fn stamp_ns(s: &str) -> Option<i64> {
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    let digits = |t: &str| t.chars().all(|c| c.is_ascii_digit());
    if int.is_empty() || !digits(int) || !digits(frac) || frac.len() > 9 {
        return None;
    }
    let secs: i64 = int.parse().ok()?;
    let nanos: i64 = if frac.is_empty() {
        0
    } else {
        format!("{frac:0<9}").parse().ok()?
    };
    secs.checked_mul(1_000_000_000)?.checked_add(nanos)
}

impl PoseList {
    /// Reads `path`; an error names the file and line.
    pub fn load(path: &Path) -> Result<PoseList, ConfigError> {
        let io = |e: std::io::Error| ConfigError::Read {
            path: path.into(),
            source: e,
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        let at = |line: usize, message: String| ConfigError::Syntax {
            path: path.into(),
            line,
            message,
        };
        if !meta.is_file() {
            return Err(at(0, "not a regular file".into()));
        }
        if meta.len() > MAX_POSE_LIST_BYTES {
            return Err(at(
                0,
                format!(
                    "{} bytes: a pose list is at most {MAX_POSE_LIST_BYTES}",
                    meta.len()
                ),
            ));
        }
        let bytes = std::fs::read(path).map_err(io)?;
        let text = String::from_utf8(bytes).map_err(|e| {
            at(
                0,
                format!("byte {}: not UTF-8 text", e.utf8_error().valid_up_to()),
            )
        })?;
        let mut entries: Vec<(i64, [f64; 3], [f64; 3])> = Vec::new();
        const NAMES: [&str; 6] = ["x_m", "y_m", "z_m", "a1_deg", "a2_deg", "a3_deg"];
        for (n, raw) in text.lines().enumerate() {
            let line = n + 1;
            let Some((cols, count)) = cutmap_io::config::list_columns(raw) else {
                continue;
            };
            if count != 7 {
                return Err(at(
                    line,
                    format!(
                        "{count} columns: expected 7: stamp_s x_m y_m z_m a1_deg a2_deg a3_deg"
                    ),
                ));
            }
            let stamp = stamp_ns(cols[0]).ok_or_else(|| {
                at(
                    line,
                    format!(
                        "column 1 (stamp_s) = {:?}: expected seconds since 1970 such as 1800000000.100",
                        cols[0].chars().take(40).collect::<String>()
                    ),
                )
            })?;
            if let Some(&(prev, ..)) = entries.last() {
                if stamp <= prev {
                    return Err(at(
                        line,
                        format!(
                            "stamp {} s is not after the previous line's {} s: stamps must increase",
                            cols[0],
                            prev as f64 * 1e-9
                        ),
                    ));
                }
            }
            let mut v = [0.0; 6];
            for i in 0..6 {
                v[i] = cols[i + 1]
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        at(
                            line,
                            format!(
                                "column {} ({}) = {:?}: expected a finite number",
                                i + 2,
                                NAMES[i],
                                cols[i + 1].chars().take(40).collect::<String>()
                            ),
                        )
                    })?;
                let limit = if i < 3 { 1.0e5 } else { 360.0 };
                if v[i].abs() > limit {
                    return Err(at(
                        line,
                        format!(
                            "column {} ({}) = {}: expected within ±{limit}",
                            i + 2,
                            NAMES[i],
                            v[i]
                        ),
                    ));
                }
            }
            entries.push((stamp, [v[0], v[1], v[2]], [v[3], v[4], v[5]]));
        }
        if entries.is_empty() {
            return Err(at(0, "no pose: expected a line per scan".into()));
        }
        Ok(PoseList {
            path: path.into(),
            entries,
        })
    }

    /// The pose nearest `stamp_ns` within `max_gap_ns`: (position, angles, gap ns).
    pub fn at(&self, stamp_ns: i64, max_gap_ns: i64) -> Result<([f64; 3], [f64; 3], i64), String> {
        let i = self.entries.partition_point(|e| e.0 < stamp_ns);
        // abs_diff: a list stamp near i64::MAX and a negative scan stamp must not overflow.
        let near = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| self.entries.get(k))
            .min_by_key(|e| e.0.abs_diff(stamp_ns));
        let max_gap = max_gap_ns.max(0).unsigned_abs();
        match near {
            Some(&(s, p, a)) if s.abs_diff(stamp_ns) <= max_gap => {
                Ok((p, a, i64::try_from(s.abs_diff(stamp_ns)).unwrap_or(i64::MAX)))
            }
            Some(&(s, ..)) => Err(format!(
                "{}: the nearest pose ({:.3} s) is {:.1} ms from the scan's stamp {:.3} s (max_pose_gap_ms {:.1})",
                self.path.display(),
                s as f64 * 1e-9,
                s.abs_diff(stamp_ns) as f64 * 1e-6,
                stamp_ns as f64 * 1e-9,
                max_gap_ns as f64 * 1e-6
            )),
            None => Err(format!("{}: no pose", self.path.display())),
        }
    }

    /// Poses in the list.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the list is empty (a loaded list never is).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn list(text: &str) -> Result<PoseList, String> {
        let p = std::env::temp_dir().join(format!(
            "cutmap-pose-list-{}-{}.txt",
            std::process::id(),
            text.len()
        ));
        std::fs::write(&p, text).unwrap();
        let r = PoseList::load(&p).map_err(|e| e.to_string());
        let _ = std::fs::remove_file(&p);
        r
    }

    #[test]
    fn stamps_are_read_exactly_and_the_nearest_pose_within_the_gap_is_taken() {
        assert_eq!(
            stamp_ns("1800000000.000000001"),
            Some(1_800_000_000_000_000_001)
        );
        assert_eq!(stamp_ns("1.5"), Some(1_500_000_000));
        assert_eq!(stamp_ns("7"), Some(7_000_000_000));
        for bad in [
            "",
            ".5",
            "1.0000000001",
            "-1",
            "1e9",
            "1.5.5",
            "99999999999999999999",
        ] {
            assert_eq!(stamp_ns(bad), None, "{bad}");
        }
        let l = list("# poses\n10.0 1 2 3 0 0 0\n11.0, 4, 5, 6, 10, 0, 0 # second\n\n").unwrap();
        assert_eq!(l.len(), 2);
        assert_eq!(
            l.at(10_020_000_000, 50_000_000),
            Ok(([1.0, 2.0, 3.0], [0.0; 3], 20_000_000))
        );
        assert_eq!(
            l.at(10_990_000_000, 50_000_000).unwrap().1,
            [10.0, 0.0, 0.0]
        );
        let e = l.at(10_500_000_000, 50_000_000).unwrap_err();
        assert!(e.contains("500.0 ms"), "{e}");
        // Extreme stamps: refused, no overflow.
        let far = list("9223372036.854775807 1 2 3 0 0 0\n").unwrap();
        assert!(far.at(i64::MIN, 50_000_000).is_err());
        assert!(far.at(0, i64::MAX).is_ok());
    }

    #[test]
    fn a_bad_line_is_named_with_its_file_line_and_column() {
        for (text, want) in [
            ("10 1 2 3 0 0\n", ":1: 6 columns"),
            (
                "10 1 2 3 0 0 0\n9 1 2 3 0 0 0\n",
                ":2: stamp 9 s is not after",
            ),
            ("10 1 2 3 0 0 0\n11 1 nan 3 0 0 0\n", ":2: column 3 (y_m)"),
            ("x 1 2 3 0 0 0\n", ":1: column 1 (stamp_s)"),
            ("10 1 2 3 0 0 400\n", ":1: column 7 (a3_deg) = 400"),
            ("# nothing\n", "no pose"),
        ] {
            let e = list(text).unwrap_err();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }
}

//! How much of the recording is kept (`[state] log_keep_mb`).
//!
//! Every message is recorded before it is mapped (`intake.rs`), so a shift can be
//! replayed — and a 128-beam lidar records about 2 GB a minute. With a cap, the oldest
//! recording files go once the folder passes it, but never one that crash recovery could
//! still need. Recovery (`recover.rs`) maps what follows the snapshot's last scan, matching
//! each scan to the poses around its stamp exactly as live did — and the pose just before
//! a scan may have been recorded files earlier (a slow pose stream, big scans in small
//! files). So a file stays if it holds the snapshot's last scan or comes after it, if it
//! is the file before that one, or if it holds a pose stamped within `max_pose_gap` of the
//! snapshot's last scan or later ([`PoseFiles`], filled as poses are recorded and as
//! recovery reads the recording). The cap bounds what is old, not the folder: a snapshot
//! that lags keeps everything since it. 0 keeps every file.

use std::collections::BTreeMap;
use std::sync::Mutex;

use std::path::Path;

use cutmap_io::ros2::Recorder;

const MIB: f64 = 1024.0 * 1024.0;

/// What one pass removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Pruned {
    /// Files deleted.
    pub files: usize,
    /// Their bytes.
    pub bytes: u64,
    /// Bytes the recording folder holds after the pass.
    pub kept_bytes: u64,
}

/// The newest pose stamp recorded in each recording file (by file number), for
/// [`prune`] to keep the poses recovery will match the next scans with.
#[derive(Debug, Default)]
pub struct PoseFiles(Mutex<BTreeMap<u64, i64>>);

impl PoseFiles {
    /// A pose stamped `stamp_ns` was recorded in file `file`.
    pub fn note(&self, file: u64, stamp_ns: i64) {
        let mut m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let e = m.entry(file).or_insert(stamp_ns);
        *e = (*e).max(stamp_ns);
    }

    /// The first file holding a pose stamped at or after `cutoff_ns` (`None`: no such
    /// file known).
    pub fn first_at_or_after(&self, cutoff_ns: i64) -> Option<u64> {
        let m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        m.iter().find(|(_, s)| **s >= cutoff_ns).map(|(f, _)| *f)
    }

    /// Forgets the files before `file` (deleted).
    fn forget_before(&self, file: u64) {
        let mut m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        *m = m.split_off(&file);
    }
}

/// The first file to keep after a snapshot whose last scan (stamped `stamp_ns`) is in
/// file `scan_file`: the file before it, or the first file holding a pose recovery may
/// match a later scan with (stamped `max_pose_gap_ns` before it or later), whichever
/// comes first.
pub fn keep_from(scan_file: u64, stamp_ns: i64, max_pose_gap_ns: i64, poses: &PoseFiles) -> u64 {
    let before = scan_file.saturating_sub(1);
    poses
        .first_at_or_after(stamp_ns.saturating_sub(max_pose_gap_ns))
        .map_or(before, |f| f.min(before))
}

/// Deletes the oldest recording files of `dir` (prefix `prefix`) while the folder holds
/// more than `keep_bytes`, keeping file `keep_from` and every later one (numbers as
/// [`Recorder`] names them), and forgets the deleted ones in `poses`. `keep_bytes == 0`
/// deletes nothing. Only regular files are deleted; a file that cannot be measured or
/// deleted is logged and kept (and ends the pass: only the oldest go).
pub fn prune(
    dir: &Path,
    prefix: &str,
    keep_bytes: u64,
    keep_from: u64,
    poses: &PoseFiles,
) -> Pruned {
    let files = match Recorder::numbered_files(dir, prefix) {
        Ok(f) => f,
        Err(e) => {
            tracing::warn!(target: "cutmap::live", "recording retention: cannot list {}: {e}", dir.display());
            return Pruned::default();
        }
    };
    // symlink_metadata: a link is not a recording (and its target's size is not freed).
    let sized: Vec<(u64, std::path::PathBuf, Option<u64>)> = files
        .into_iter()
        .map(|(n, p)| {
            let len = std::fs::symlink_metadata(&p)
                .ok()
                .filter(|m| m.file_type().is_file())
                .map(|m| m.len());
            (n, p, len)
        })
        .collect();
    let mut out = Pruned {
        kept_bytes: sized.iter().filter_map(|f| f.2).sum(),
        ..Pruned::default()
    };
    if keep_bytes == 0 {
        return out;
    }
    for (n, path, len) in sized {
        if out.kept_bytes <= keep_bytes || n >= keep_from {
            break;
        }
        let Some(len) = len else {
            tracing::warn!(target: "cutmap::live", "recording retention: {} is not a regular file: kept, and nothing after it deleted", path.display());
            break;
        };
        match std::fs::remove_file(&path) {
            Ok(()) => {
                out.files += 1;
                out.bytes += len;
                out.kept_bytes -= len;
                poses.forget_before(n + 1);
            }
            Err(e) => {
                tracing::warn!(target: "cutmap::live", "recording retention: cannot delete {}: {e}", path.display());
                break;
            }
        }
    }
    if out.files > 0 {
        tracing::info!(
            target: "cutmap::live",
            "recording retention: {} old files ({:.1} MiB) deleted, {:.1} MiB kept (cap {:.1} MiB)",
            out.files,
            out.bytes as f64 / MIB,
            out.kept_bytes as f64 / MIB,
            keep_bytes as f64 / MIB
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(sizes: &[(u64, usize)]) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        for &(n, len) in sizes {
            std::fs::write(d.path().join(format!("live-{n:06}.mcap")), vec![0u8; len]).unwrap();
        }
        std::fs::write(d.path().join("notes.txt"), b"not a recording").unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn the_oldest_files_go_until_the_folder_is_under_the_cap() {
        let d = folder(&[(1, 100), (2, 100), (3, 100), (4, 100), (5, 100)]);
        let p = prune(d.path(), "live", 250, 4, &PoseFiles::default());
        assert_eq!((p.files, p.bytes, p.kept_bytes), (3, 300, 200));
        assert_eq!(
            names(d.path()),
            ["live-000004.mcap", "live-000005.mcap", "notes.txt"]
        );
    }

    #[test]
    fn what_recovery_needs_stays_whatever_the_cap() {
        // The snapshot's last scan is in file 3: files 2 (its poses before) and later stay.
        let d = folder(&[(1, 100), (2, 100), (3, 100), (4, 100)]);
        let poses = PoseFiles::default();
        let p = prune(d.path(), "live", 1, keep_from(3, 0, 0, &poses), &poses);
        assert_eq!((p.files, p.kept_bytes), (1, 300));
        assert_eq!(
            names(d.path()),
            [
                "live-000002.mcap",
                "live-000003.mcap",
                "live-000004.mcap",
                "notes.txt"
            ]
        );
    }

    #[test]
    fn no_cap_keeps_every_file() {
        let d = folder(&[(1, 100), (2, 100), (3, 100)]);
        let poses = PoseFiles::default();
        assert_eq!(prune(d.path(), "live", 0, 3, &poses).files, 0);
        assert_eq!(names(d.path()).len(), 4);
        let absent = d.path().join("absent");
        assert_eq!(prune(&absent, "live", 10, 3, &poses), Pruned::default());
    }

    #[test]
    fn a_pose_recovery_may_match_keeps_its_file() {
        // Poses at 2 Hz, big scans: the pose before the snapshot's last scan (stamp 10 s,
        // in file 6) is in file 3; the gap allows 0.6 s.
        let poses = PoseFiles::default();
        for (file, stamp_s) in [(1, 8.0), (2, 8.5), (3, 9.5), (6, 10.5)] {
            poses.note(file, (stamp_s * 1e9) as i64);
        }
        let from = keep_from(6, 10_000_000_000, 600_000_000, &poses);
        assert_eq!(from, 3);
        let d = folder(&[(1, 100), (2, 100), (3, 100), (4, 100), (5, 100), (6, 100)]);
        let p = prune(d.path(), "live", 1, from, &poses);
        assert_eq!(p.files, 2);
        assert_eq!(names(d.path())[0], "live-000003.mcap");
        assert_eq!(
            poses.first_at_or_after(0),
            Some(3),
            "deleted files forgotten"
        );
        // No pose that late anywhere: the file before the scan's.
        assert_eq!(keep_from(6, 20_000_000_000, 600_000_000, &poses), 5);
    }

    #[cfg(unix)]
    #[test]
    fn a_link_or_a_folder_with_a_recording_name_is_never_deleted_nor_counted() {
        let d = folder(&[(2, 100), (3, 100)]);
        let target = d.path().join("elsewhere.bin");
        std::fs::write(&target, vec![0u8; 1000]).unwrap();
        std::os::unix::fs::symlink(&target, d.path().join("live-000001.mcap")).unwrap();
        let p = prune(d.path(), "live", 1, 3, &PoseFiles::default());
        assert_eq!((p.files, p.kept_bytes), (0, 200), "the link stops the pass");
        assert!(target.exists() && d.path().join("live-000001.mcap").exists());
        std::fs::remove_file(d.path().join("live-000001.mcap")).unwrap();
        std::fs::create_dir(d.path().join("live-000001.mcap")).unwrap();
        let p = prune(d.path(), "live", 1, 3, &PoseFiles::default());
        assert_eq!((p.files, p.kept_bytes), (0, 200), "nor a folder");
    }
}

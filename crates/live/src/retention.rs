//! How much of the recording is kept (`[state] log_keep_mb`).
//!
//! Every message is recorded before it is mapped (`intake.rs`), so a shift can be
//! replayed — and a 128-beam lidar records about 1.6 GB a minute. With a cap, the oldest
//! recording files go once the folder passes it, but never one that crash recovery could
//! still need: recovery replays what follows the snapshot's last scan, with the poses
//! around it (`recover.rs`), so the file holding that scan, the file before it (poses
//! recorded just before) and every later file stay, whatever the cap. The cap is a floor
//! for the oldest deletable file, not a promise about the folder's size: a snapshot that
//! lags (or never comes) keeps everything since it. 0 keeps every file.

use std::path::Path;

use cutmap_io::ros2::Recorder;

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

/// Deletes the oldest recording files of `dir` (prefix `prefix`) while the folder holds
/// more than `keep_bytes`, keeping file `needed_from − 1` and every later one (numbers as
/// [`Recorder`] names them). `keep_bytes == 0` deletes nothing. A file that cannot be
/// measured or deleted is logged and kept.
pub fn prune(dir: &Path, prefix: &str, keep_bytes: u64, needed_from: u64) -> Pruned {
    let files = match Recorder::numbered_files(dir, prefix) {
        Ok(f) => f,
        Err(e) => {
            tracing::warn!(target: "cutmap::live", "recording retention: cannot list {}: {e}", dir.display());
            return Pruned::default();
        }
    };
    let sized: Vec<(u64, std::path::PathBuf, u64)> = files
        .into_iter()
        .map(|(n, p)| {
            let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            (n, p, len)
        })
        .collect();
    let mut out = Pruned {
        kept_bytes: sized.iter().map(|f| f.2).sum(),
        ..Pruned::default()
    };
    if keep_bytes == 0 {
        return out;
    }
    let keep_from = needed_from.saturating_sub(1);
    for (n, path, len) in sized {
        if out.kept_bytes <= keep_bytes || n >= keep_from {
            break;
        }
        match std::fs::remove_file(&path) {
            Ok(()) => {
                out.files += 1;
                out.bytes += len;
                out.kept_bytes -= len;
            }
            Err(e) => {
                tracing::warn!(target: "cutmap::live", "recording retention: cannot delete {}: {e}", path.display());
            }
        }
    }
    if out.files > 0 {
        tracing::info!(
            target: "cutmap::live",
            "recording retention: {} old files ({:.1} MB) deleted, {:.1} MB kept (cap {:.1} MB)",
            out.files,
            out.bytes as f64 / 1e6,
            out.kept_bytes as f64 / 1e6,
            keep_bytes as f64 / 1e6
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
        let p = prune(d.path(), "live", 250, 5);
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
        let p = prune(d.path(), "live", 1, 3);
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
        assert_eq!(prune(d.path(), "live", 0, 3).files, 0);
        assert_eq!(names(d.path()).len(), 4);
        assert_eq!(
            prune(d.path().join("absent").as_path(), "live", 10, 3),
            Pruned::default()
        );
    }
}

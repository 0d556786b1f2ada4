//! Scans arriving faster than they are mapped: the process keeps the newest scan, counts
//! the ones it skipped, and its memory does not grow with the number of scans.
//! (The ten-minute run of the issue is `cutmap-bench live --backlog-minutes 10`.)

mod common;

use std::path::Path;

use common::*;
use cutmap_io::ros2::{write_mcap, MsgType};
use cutmap_live::twin::{self, TwinLidar};
use cutmap_sim::ros2::{cloud_message, pose_message};

/// Runs a replay; the peak resident memory the process reported (VmHWM), KiB.
fn run_and_peak(
    design: &Path,
    machine: &Path,
    config: &Path,
    rec: &Path,
    state: &Path,
) -> (u64, serde_json::Value) {
    // The process reports its own peak (VmHWM of /proc/self/status) in the state file.
    replay_into(design, machine, config, rec, state, &["--speed", "20"]);
    let s = common::state(state);
    (s["peak_rss_kib"].as_u64().unwrap(), s)
}

#[test]
fn the_newest_scan_is_mapped_the_skipped_counted_memory_flat() {
    let dir = scratch("backpressure");
    let sc = twin::scenario(TwinLidar::Beams(32), 3, None).unwrap();
    let (design, machine) = twin::write_files(&sc, &dir, None).unwrap();
    let run = sc.run().unwrap();
    let config = live_toml(&dir, free_port(), 50, "");
    let mut peaks = Vec::new();
    for (k, repeats) in [(0, 20usize), (1, 80)] {
        // The three scans over and over, 10 ms apart at 20× (2 ms of wall time): far
        // faster than a scan is mapped.
        let mut msgs = Vec::new();
        for r in 0..repeats {
            for (i, scan) in run.scans.iter().enumerate() {
                let n = r * run.scans.len() + i;
                let ns = twin::TWIN_EPOCH_NS + n as i64 * 10_000_000;
                let stamp = cutmap_io::ros2::Stamp::from_ns(ns);
                msgs.push((
                    "/machine/pose".to_string(),
                    MsgType::PoseStamped,
                    ns as u64,
                    pose_message(stamp, &scan.measured_pose),
                ));
                msgs.push((
                    "/lidar/points".to_string(),
                    MsgType::PointCloud2,
                    ns as u64,
                    cloud_message(stamp, &scan.cloud),
                ));
            }
        }
        let rec = dir.join(format!("burst{k}.mcap"));
        write_mcap(&rec, &msgs).unwrap();
        let state_dir = dir.join(format!("state{k}"));
        let (peak, s) = run_and_peak(&design, &machine, &config, &rec, &state_dir);
        let c = &s["counters"];
        let received = c["scans_received"].as_u64().unwrap();
        let skipped = c["scans_skipped"].as_u64().unwrap();
        let handled = c["scans_mapped"].as_u64().unwrap()
            + c["scans_rejected"].as_u64().unwrap()
            + c["scans_refused"].as_u64().unwrap();
        eprintln!("{repeats}×3 scans: received {received}, handled {handled}, skipped {skipped}, peak RSS {peak} KiB");
        assert_eq!(received, (repeats * 3) as u64);
        assert!(
            skipped > 0,
            "scans came faster than they were mapped: some are skipped"
        );
        assert_eq!(
            handled + skipped,
            received,
            "every scan is handled or counted as skipped"
        );
        // The newest scan is always handled: the last event is the last scan recorded.
        let ev = events(&state_dir);
        let last = ev.last().unwrap();
        assert_eq!(
            last["log"]["index"].as_u64().unwrap(),
            (repeats * 3 * 2 - 1) as u64,
            "the last message of the recording is the last scan mapped"
        );
        peaks.push(peak);
    }
    // Four times the scans, the same memory (within 15 % and 20 MB: the map holds the
    // cells of more mapped scans; the replay reads its file a record at a time).
    assert!(
        peaks[1] as f64 <= peaks[0] as f64 * 1.15 + 20_000.0,
        "peak RSS grew with the number of scans: {peaks:?} KiB"
    );
}

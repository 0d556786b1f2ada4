//! `kill -9` at random moments of a run (snapshots after every scan, so some kills land
//! mid-snapshot): after a restart every scan that was received is in the map, and the map
//! equals an uninterrupted run over the same scans.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::*;
use cutmap_io::ros2::{read_log, write_mcap, MsgType};
use cutmap_live::twin::{self, TwinLidar};

/// The twin's scans and poses, one scan every `period_ms`, as recording messages.
fn twin_log(sc: &cutmap_sim::Scenario, period_ms: u64) -> Vec<(String, MsgType, u64, Vec<u8>)> {
    let run = sc.run().unwrap();
    twin::twin_messages(
        &run,
        Duration::from_millis(period_ms),
        "/lidar/points",
        "/machine/pose",
    )
    .into_iter()
    .map(|(t, ty, ns, b)| (t, ty, ns as u64, b))
    .collect()
}

/// PointCloud2 messages in a state folder's recording.
fn recorded_scans(state: &Path) -> usize {
    let mut n = 0;
    let Ok(dir) = std::fs::read_dir(state.join("log")) else {
        return 0;
    };
    let mut files: Vec<_> = dir.map(|e| e.unwrap().path()).collect();
    files.sort();
    for f in files {
        read_log(&f, &mut |m| {
            if m.schema_name == MsgType::PointCloud2.ros_name() {
                n += 1;
            }
            Ok(())
        })
        .unwrap();
    }
    n
}

#[test]
fn kill_9_at_random_moments_loses_no_received_scan() {
    let dir = scratch("crash");
    let mut sc = twin::scenario(TwinLidar::Beams(16), 8, None).unwrap();
    sc.advance.step_m = 0.25;
    let (design, machine) = twin::write_files(&sc, &dir, None).unwrap();
    let as_log = twin_log(&sc, 700);
    let rec = dir.join("rec.mcap");
    write_mcap(&rec, &as_log).unwrap();
    let config = live_toml(&dir, free_port(), 1, "");

    // A reproducible spread of kill times over the replay (8 scans at 0.7 s).
    let kills_ms = [900u64, 2300, 3500, 4700];
    for (trial, kill_ms) in kills_ms.iter().enumerate() {
        let state = dir.join(format!("killed{trial}"));
        let mut live = start_replay(&design, &machine, &state, &config, &rec);
        let t0 = Instant::now();
        while !state.join("log").exists() && t0.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(*kill_ms));
        live.child.kill().unwrap(); // SIGKILL
        let _ = live.finish(Duration::from_secs(30));
        let received = recorded_scans(&state);
        eprintln!("trial {trial}: killed after {kill_ms} ms with {received} scans received");

        // Restart: recover from the recording, stop.
        recover_only(&design, &machine, &state, &config);
        let snap = cutmap_io::mapfile::read_map(&state.join("map.cutmap")).unwrap();
        assert_eq!(
            snap.meta.scans.len(),
            received,
            "trial {trial}: every received scan is in the map"
        );

        let run = Files {
            dir: &dir,
            design: &design,
            machine: &machine,
            config: &config,
        };
        assert_map_of_first_scans(&run, &as_log, received, &state, &format!("{trial}"));
    }
}

/// A run's files.
struct Files<'a> {
    dir: &'a Path,
    design: &'a Path,
    machine: &'a Path,
    config: &'a Path,
}

/// The map in `state` equals an uninterrupted run over the first `received` scans of
/// `as_log` (with the poses among them), replayed into `reference<name>`.
fn assert_map_of_first_scans(
    run: &Files<'_>,
    as_log: &[(String, MsgType, u64, Vec<u8>)],
    received: usize,
    state: &Path,
    name: &str,
) {
    let mut prefix = Vec::new();
    let mut scans = 0;
    for m in as_log {
        if m.1 == MsgType::PointCloud2 {
            if scans == received {
                break;
            }
            scans += 1;
        }
        prefix.push(m.clone());
    }
    let pre = run.dir.join(format!("prefix{name}.mcap"));
    write_mcap(&pre, &prefix).unwrap();
    let reference = run.dir.join(format!("reference{name}"));
    replay_into(
        run.design,
        run.machine,
        run.config,
        &pre,
        &reference,
        &["--fast"],
    );
    assert_same_map(&state.join("map.cutmap"), &reference.join("map.cutmap"));
}

/// The recording deleted (to free the disk, say) after a run: the next run's recording is
/// numbered after the snapshot's last file, so a crash in it loses no scan — recovery
/// takes every position after the snapshot's last one as new, and a new file under an
/// old name would have its first scans taken for ones already in the map.
#[test]
fn a_deleted_recording_does_not_make_a_later_crash_lose_scans() {
    let dir = scratch("crash-deleted-log");
    let sc = twin::scenario(TwinLidar::Beams(16), 6, None).unwrap();
    let (design, machine) = twin::write_files(&sc, &dir, None).unwrap();
    let as_log = twin_log(&sc, 600);
    let rec = dir.join("rec.mcap");
    write_mcap(&rec, &as_log).unwrap();
    // No snapshot but the one at stop.
    let config = live_toml(&dir, free_port(), 1000, "");
    let state = dir.join("state");
    replay_into(&design, &machine, &config, &rec, &state, &["--fast"]);
    let first = cutmap_io::mapfile::read_map(&state.join("map.cutmap"))
        .unwrap()
        .meta
        .scans
        .len();
    assert_eq!(first, 6);
    std::fs::remove_dir_all(state.join("log")).unwrap();

    // A second run, killed after a few scans.
    let mut live = start_replay(&design, &machine, &state, &config, &rec);
    live.wait_for("Mapped", 3, Duration::from_secs(120));
    live.child.kill().unwrap(); // SIGKILL
    let _ = live.finish(Duration::from_secs(30));
    let names: Vec<String> = std::fs::read_dir(state.join("log"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        vec!["live-000002.mcap".to_string()],
        "numbered after the snapshot's file"
    );
    let received = recorded_scans(&state);
    assert!(received >= 3);
    recover_only(&design, &machine, &state, &config);
    let snap = cutmap_io::mapfile::read_map(&state.join("map.cutmap")).unwrap();
    assert_eq!(
        snap.meta.scans.len(),
        first + received,
        "every received scan is in the map"
    );
}

/// A recording capped at 1 MB (`log_keep_mb`, 1 MB files): old files go as the run goes,
/// yet a kill -9 loses no received scan — the files recovery needs stay — and the
/// recovered map equals an uninterrupted run over the same scans.
#[test]
fn a_capped_recording_deletes_old_files_but_not_what_recovery_needs() {
    let dir = scratch("crash-capped-log");
    let mut sc = twin::scenario(TwinLidar::Beams(16), 24, None).unwrap();
    sc.advance.step_m = 0.2;
    let (design, machine) = twin::write_files(&sc, &dir, None).unwrap();
    let as_log = twin_log(&sc, 300);
    let scan_payloads: Vec<&Vec<u8>> = as_log
        .iter()
        .filter(|m| m.1 == MsgType::PointCloud2)
        .map(|m| &m.3)
        .collect();
    assert!(
        scan_payloads.iter().all(|p| p.len() > 300_000),
        "a scan fills a third of a 1 MB file at least"
    );
    let rec = dir.join("rec.mcap");
    write_mcap(&rec, &as_log).unwrap();
    let config = live_toml(&dir, free_port(), 2, "log_rotate_mb = 1\nlog_keep_mb = 1\n");
    let state = dir.join("state");
    let mut live = start_replay(&design, &machine, &state, &config, &rec);
    live.wait_for("Mapped", 19, Duration::from_secs(120));
    live.child.kill().unwrap(); // SIGKILL
    let _ = live.finish(Duration::from_secs(30));

    let files = cutmap_io::ros2::Recorder::numbered_files(&state.join("log"), "live").unwrap();
    assert!(files[0].0 > 2, "old files deleted: {files:?}");
    // Kept: the file of the snapshot's last scan, the one before it, every later one.
    let snap = cutmap_io::mapfile::read_map(&state.join("map.cutmap")).unwrap();
    let last = cutmap_live::service::parse_position(&snap.meta.scans.last().unwrap().path)
        .and_then(|p| p.file_number())
        .unwrap();
    let numbers: Vec<u64> = files.iter().map(|f| f.0).collect();
    let expected: Vec<u64> = (last - 1..=*numbers.last().unwrap()).collect();
    assert_eq!(numbers, expected, "what recovery needs is kept");
    // The newest scan recorded is the last received (the replay publishes in order).
    let mut newest = None;
    for (_, f) in &files {
        read_log(f, &mut |m| {
            if m.schema_name == MsgType::PointCloud2.ros_name() {
                let k = scan_payloads.iter().position(|p| **p == m.data).unwrap();
                newest = newest.max(Some(k));
            }
            Ok(())
        })
        .unwrap();
    }
    let received = newest.unwrap() + 1;
    recover_only(&design, &machine, &state, &config);
    let snap = cutmap_io::mapfile::read_map(&state.join("map.cutmap")).unwrap();
    assert_eq!(
        snap.meta.scans.len(),
        received,
        "every received scan is in the map"
    );
    // Plan ids never repeat on the folder: the killed run's, then the recovery's.
    let ids: Vec<u64> = std::fs::read_to_string(state.join("plans.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|v| v["plan_id"].as_u64().unwrap())
        .collect();
    assert!(ids.len() > 2, "{ids:?}");
    assert!(
        ids.windows(2).all(|w| w[0] < w[1]),
        "plan ids increase: {ids:?}"
    );

    let run = Files {
        dir: &dir,
        design: &design,
        machine: &machine,
        config: &config,
    };
    assert_map_of_first_scans(&run, &as_log, received, &state, "");
}

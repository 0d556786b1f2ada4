//! Poses from a list (`[ros] pose_list`) instead of a topic: a recording's scans mapped
//! live with a pose per scan from the list give, to the bit, the map `cutmap detect
//! --scan-list` makes of the same points with the same pose numbers; a scan the list has
//! no pose for is refused with the list's name, and a bad list stops the start with its
//! file and line.

mod common;

use std::ffi::OsStr;
use std::fmt::Write as _;
use std::process::Command;

use common::*;
use cutmap_io::ros2::{decode_point_cloud2, read_log};

#[test]
fn a_pose_list_maps_a_recording_as_detect_maps_its_scan_list() {
    let dir = scratch("pose-list");
    // The twin's scans and measured poses: files and a recording.
    let sim = dir.join("sim");
    simulate_mcap(&sim, &dir.join("twin.mcap"));
    // The poses of simulate's scan list, line by line (the numbers as written).
    let poses: Vec<Vec<String>> = std::fs::read_to_string(sim.join("scans.txt"))
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
        .map(|l| l.split_whitespace().skip(1).map(String::from).collect())
        .collect();
    // The recording's clouds, decoded as live decodes them, written as the files detect
    // reads, with their stamps for the pose list.
    let mut clouds = Vec::new();
    read_log(&dir.join("twin.mcap"), &mut |m| {
        if m.topic == "/lidar/points" {
            clouds.push(decode_point_cloud2(&m.data, u64::MAX).unwrap());
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(clouds.len(), poses.len());
    assert!(clouds.len() >= 2);
    let (mut list, mut scan_list) = (String::new(), String::new());
    for (k, (c, p)) in clouds.iter().zip(&poses).enumerate() {
        let ns = c.stamp.as_ns();
        writeln!(
            list,
            "{}.{:09} {}",
            ns / 1_000_000_000,
            ns % 1_000_000_000,
            p.join(" ")
        )
        .unwrap();
        let f = format!("scan{k}.ply");
        cutmap_io::write_points_ply(&dir.join(&f), &c.xyz).unwrap();
        writeln!(scan_list, "{f} {}", p.join(" ")).unwrap();
    }
    std::fs::write(dir.join("poses.txt"), &list).unwrap();
    std::fs::write(dir.join("scans.txt"), &scan_list).unwrap();
    let config = dir.join("live.toml");
    std::fs::write(
        &config,
        "[ros]\npose_topic = \"\"\npose_list = \"poses.txt\"\n",
    )
    .unwrap();
    let (design, machine) = (sim.join("design.toml"), sim.join("machine.toml"));
    let state = dir.join("live");
    let rec = dir.join("twin.mcap");
    replay_into(&design, &machine, &config, &rec, &state, &["--fast"]);
    let s = common::state(&state);
    assert_eq!(s["counters"]["scans_mapped"], poses.len() as u64, "{s:#}");
    // The live map's recorded poses are the list's numbers.
    let ev = events(&state);
    for (e, p) in ev.iter().zip(&poses) {
        let got: Vec<f64> = e["pose"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want: Vec<f64> = p.iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(got, want);
    }
    let out = dir.join("detect");
    detect_scan_list(&design, &machine, &dir.join("scans.txt"), &out);
    assert_same_map(&state.join("map.cutmap"), &out.join("map.cutmap"));

    // A list that lacks the last scan's pose: that scan is refused, naming the list.
    let short: String = list
        .lines()
        .take(poses.len() - 1)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(dir.join("poses.txt"), short).unwrap();
    let state2 = dir.join("live-short");
    replay_into(&design, &machine, &config, &rec, &state2, &["--fast"]);
    let s = common::state(&state2);
    assert_eq!(s["counters"]["scans_refused"], 1, "{s:#}");
    let last = events(&state2).pop().unwrap();
    assert_eq!(last["outcome"], "refused");
    assert!(
        last["reasons"][0].as_str().unwrap().contains("poses.txt"),
        "{last}"
    );

    // A bad line stops the start with the list's file and line.
    std::fs::write(
        dir.join("poses.txt"),
        format!("{}1 2 3\n", list.lines().next().unwrap().to_owned() + "\n"),
    )
    .unwrap();
    let o = Command::new(LIVE)
        .args(live_args(
            &design,
            &machine,
            &dir.join("live-bad"),
            &config,
            &[OsStr::new("--recover-only")],
        ))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("poses.txt:2: 3 columns"), "{err}");
    assert!(err.contains("live.toml:3"), "{err}");
}

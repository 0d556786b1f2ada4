//! Bad input to the live map: a message in an unknown encoding, a pose far from the
//! design, a clock that jumps back, a pose that is not a rotation — each is logged,
//! counted and kept out of the map, and the map goes on; a configuration error stops the
//! process at start with file:line.

mod common;

use std::time::Instant;

use common::*;
use cutmap_io::ros2::{encode_point_cloud2, LogPosition, Stamp};
use cutmap_live::config::LiveConfig;
use cutmap_live::intake::ScanMsg;
use cutmap_live::poses::{Pose, PoseHub, PoseMatch};
use cutmap_live::service::LiveMap;
use cutmap_live::state::Outcome;
use cutmap_live::twin::{self, TwinLidar, TWIN_EPOCH_NS};

fn msg(i: u64, payload: Vec<u8>) -> ScanMsg {
    ScanMsg {
        log: LogPosition {
            file: "test.mcap".into(),
            index: i,
        },
        payload,
        at: Instant::now(),
    }
}

#[test]
fn bad_scans_are_kept_out_and_the_map_goes_on() {
    let dir = scratch("bad-input");
    let sc = twin::scenario(TwinLidar::Beams(16), 1, None).unwrap();
    let (design, machine) = twin::write_files(&sc, &dir, None).unwrap();
    let run = sc.run().unwrap();
    let mut live = LiveMap::open(
        &design,
        &machine,
        &dir.join("state"),
        LiveConfig::default(),
        "test".into(),
    )
    .unwrap();
    let scan = &run.scans[0];
    let xyz: Vec<[f32; 3]> = scan
        .cloud
        .as_slice()
        .iter()
        .map(|p| p.map(|c| c as f32))
        .collect();
    let m = scan.measured_pose;
    let q = nalgebra::UnitQuaternion::from_matrix(&m.rotation());
    let good = Pose::from_message(m.translation(), [q.i, q.j, q.k, q.w]).unwrap();
    let hub = PoseHub::default();
    let t1 = TWIN_EPOCH_NS;
    hub.insert(t1, good);

    // An unknown CDR encapsulation.
    let mut bytes = encode_point_cloud2(Stamp::from_ns(t1), "lidar", &xyz, None);
    bytes[1] = 0x11;
    assert!(live.decode(msg(0, bytes), false).is_none());
    let last = live.state().last_scan.clone().unwrap();
    assert_eq!(last.outcome, Outcome::Refused);
    assert!(
        last.reasons[0].contains("CDR byte offset 0"),
        "{:?}",
        last.reasons
    );

    // A good scan is mapped.
    let d = live
        .decode(
            msg(
                1,
                encode_point_cloud2(Stamp::from_ns(t1), "lidar", &xyz, None),
            ),
            false,
        )
        .unwrap();
    let e = live.map_scan(d, &|t| hub.now_at(t, 50_000_000), false);
    assert_eq!(e.outcome, Outcome::Mapped, "{:?}", e.reasons);

    // A clock that jumped back.
    let d = live
        .decode(
            msg(
                2,
                encode_point_cloud2(Stamp::from_ns(t1 - 1_000_000_000), "lidar", &xyz, None),
            ),
            false,
        )
        .unwrap();
    let e = live.map_scan(d, &|t| hub.now_at(t, 50_000_000), false);
    assert_eq!(e.outcome, Outcome::Refused);
    assert!(
        e.reasons[0].contains("clock jumped back"),
        "{:?}",
        e.reasons
    );

    // No pose near the stamp.
    let t3 = t1 + 5_000_000_000;
    let d = live
        .decode(
            msg(
                3,
                encode_point_cloud2(Stamp::from_ns(t3), "lidar", &xyz, None),
            ),
            false,
        )
        .unwrap();
    let e = live.map_scan(d, &|t| hub.now_at(t, 50_000_000), false);
    assert_eq!(e.outcome, Outcome::Refused);
    assert!(e.reasons[0].contains("nearest pose"), "{:?}", e.reasons);

    // A pose 40 m off the design: the engine's scan checks keep the scan out.
    let t4 = t3 + 1_000_000_000;
    let mut far = good;
    far.position_m[1] += 40.0;
    hub.insert(t4, far);
    let d = live
        .decode(
            msg(
                4,
                encode_point_cloud2(Stamp::from_ns(t4), "lidar", &xyz, None),
            ),
            false,
        )
        .unwrap();
    let e = live.map_scan(d, &|t| hub.now_at(t, 50_000_000), false);
    assert_eq!(e.outcome, Outcome::Rejected, "{:?}", e.reasons);
    assert!(!e.reasons.is_empty());
    // A scan the checks kept out (its pose is wrong) re-plans nothing: every plan made is
    // of the good scan, and none is left pending.
    live.finish_plans();
    let plans: Vec<serde_json::Value> =
        std::fs::read_to_string(dir.join("state").join("plans.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    assert!(!plans.is_empty(), "the good scan was planned");
    assert!(
        plans
            .iter()
            .all(|p| Some(p["plan_id"].as_u64().unwrap()) != e.map_scan),
        "{plans:?}"
    );
    assert_eq!(live.state().plan_pending, None);

    // The map holds the one good scan; the counters say what happened.
    let c = live.state().counters;
    assert_eq!(
        (c.scans_mapped, c.scans_rejected, c.scans_refused),
        (1, 1, 3)
    );
    assert_eq!(
        live.meta().scans.len(),
        2,
        "the engine saw the good and the far scan"
    );
    assert_eq!(hub.now_at(t1, 0), PoseMatch::Found(good, 0));
    assert!(Pose::from_message([0.0; 3], [0.0, 0.0, 0.0, 0.0]).is_err());
}

#[test]
fn a_configuration_error_stops_at_start_with_file_and_line() {
    let dir = scratch("bad-config");
    let cfg = dir.join("live.toml");
    std::fs::write(
        &cfg,
        "[zenoh]\nmode = \"peer\"\n\n[ros]\npose_type = \"Twist\"\n",
    )
    .unwrap();
    let out = std::process::Command::new(LIVE)
        .arg("--twin")
        .arg("--state")
        .arg(dir.join("s"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("live.toml:5") && err.contains("Twist"),
        "{err}"
    );
}

#[test]
fn odometry_poses_match_like_pose_stamped_and_bad_ones_are_refused() {
    use cutmap_io::ros2::{encode_odometry, encode_pose_stamped, MsgType, PoseMsg};
    use cutmap_live::intake::route_pose;
    let msg = |ns: i64, xyzw: [f64; 4]| PoseMsg {
        stamp: Stamp::from_ns(ns),
        frame_id: "roadway".into(),
        child_frame_id: "base_link".into(),
        position_m: [5.0, 0.1, 0.0],
        orientation_xyzw: xyzw,
        covariance: Some([0.0; 36]),
    };
    let (s, c) = (0.1f64.sin(), 0.1f64.cos());
    let hub = PoseHub::default();
    route_pose(
        &hub,
        MsgType::Odometry,
        &encode_odometry(&msg(1_000, [0.0, 0.0, s, c])),
    )
    .unwrap();
    route_pose(
        &hub,
        MsgType::PoseStamped,
        &encode_pose_stamped(&msg(3_000, [0.0, 0.0, s, c])),
    )
    .unwrap();
    let PoseMatch::Found(p, _) = hub.now_at(2_000, 10_000) else {
        panic!("no pose")
    };
    assert_eq!(p.position_m, [5.0, 0.1, 0.0]);
    // Yaw 0.2 rad (the quaternion of half-angle 0.1).
    assert!((p.orientation.euler_angles().2 - 0.2).abs() < 1e-12);
    // A zero quaternion, a message cut short, a cloud on the pose topic: refused.
    let e = route_pose(
        &hub,
        MsgType::Odometry,
        &encode_odometry(&msg(4_000, [0.0; 4])),
    )
    .unwrap_err();
    assert!(e.contains("unit quaternion"), "{e}");
    let b = encode_odometry(&msg(5_000, [0.0, 0.0, s, c]));
    let e = route_pose(&hub, MsgType::Odometry, &b[..b.len() / 2]).unwrap_err();
    assert!(e.contains("CDR byte offset"), "{e}");
    assert!(route_pose(&hub, MsgType::PointCloud2, &b).is_err());
}

#[test]
fn a_second_process_on_a_state_folder_is_refused_and_a_dead_ones_lock_is_not() {
    let dir = scratch("lock");
    let first = cutmap_live::service::lock_state(&dir).unwrap();
    let e = cutmap_live::service::lock_state(&dir)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("another cutmap live") && e.contains(&std::process::id().to_string()),
        "{e}"
    );
    // The holder gone (its file closed, as at a crash), the folder is free again. An flock
    // lives as long as any descriptor of the open file: a process the other tests in this
    // binary spawn holds a copy between its fork and its exec (then CLOEXEC closes it), so
    // the lock may outlive `drop` by that moment. Retry briefly; a lock that never frees fails.
    drop(first);
    let t0 = std::time::Instant::now();
    loop {
        match cutmap_live::service::lock_state(&dir) {
            Ok(_) => break,
            Err(e) if t0.elapsed() < std::time::Duration::from_secs(5) => {
                let _ = e;
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Err(e) => panic!("the lock stayed held 5 s after its holder closed it: {e}"),
        }
    }
}

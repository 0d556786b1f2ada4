//! The twin's scans as ROS 2 messages: what `cutmap live --twin` publishes over Zenoh and
//! `cutmap simulate --mcap` writes into a recording — one function, so the two are the
//! same messages.

use std::time::Duration;

use cutmap_io::ros2::{encode_point_cloud2, encode_pose_stamped, MsgType, PoseMsg, Stamp};

use cutmap_core::frames::{Body, Cloud, Lidar, Roadway, Transform};

use crate::SimRun;

/// The twin's first stamp: a fixed time, so that recordings of the twin are reproducible.
pub const TWIN_EPOCH_NS: i64 = 1_800_000_000_000_000_000;

/// A scan's measured pose as a PoseStamped (frame `roadway`) at `stamp`.
pub fn pose_message(stamp: Stamp, pose: &Transform<Body, Roadway>) -> Vec<u8> {
    let q = nalgebra::UnitQuaternion::from_matrix(&pose.rotation());
    encode_pose_stamped(&PoseMsg {
        stamp,
        frame_id: "roadway".into(),
        child_frame_id: String::new(),
        position_m: pose.translation(),
        orientation_xyzw: [q.i, q.j, q.k, q.w],
        covariance: None,
    })
}

/// A scan's points as a PointCloud2 (frame `lidar`, float32 x y z) at `stamp`.
pub fn cloud_message(stamp: Stamp, cloud: &Cloud<Lidar>) -> Vec<u8> {
    let xyz: Vec<[f32; 3]> = cloud
        .as_slice()
        .iter()
        .map(|p| p.map(|c| c as f32))
        .collect();
    encode_point_cloud2(stamp, "lidar", &xyz, None)
}

/// The ROS 2 messages of a twin run: for scan `i` at stamp `TWIN_EPOCH + i·period`, the
/// measured pose ([`pose_message`]) then the cloud ([`cloud_message`]).
/// (topic, type, stamp ns, CDR bytes), in publishing order.
pub fn twin_messages(
    run: &SimRun,
    period: Duration,
    cloud_topic: &str,
    pose_topic: &str,
) -> Vec<(String, MsgType, i64, Vec<u8>)> {
    let mut out = Vec::new();
    for (i, scan) in run.scans.iter().enumerate() {
        let ns = TWIN_EPOCH_NS + i as i64 * period.as_nanos() as i64;
        let stamp = Stamp::from_ns(ns);
        let pose = pose_message(stamp, &scan.measured_pose);
        out.push((pose_topic.to_string(), MsgType::PoseStamped, ns, pose));
        let cloud = cloud_message(stamp, &scan.cloud);
        out.push((cloud_topic.to_string(), MsgType::PointCloud2, ns, cloud));
    }
    out
}

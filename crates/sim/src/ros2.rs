//! The twin's scans as ROS 2 messages: what `cutmap live --twin` publishes over Zenoh and
//! `cutmap simulate --mcap` writes into a recording — one function, so the two are the
//! same messages.

use std::time::Duration;

use cutmap_io::ros2::{encode_point_cloud2, encode_pose_stamped, MsgType, PoseMsg, Stamp};

use crate::SimRun;

/// The twin's first stamp: a fixed time, so that recordings of the twin are reproducible.
pub const TWIN_EPOCH_NS: i64 = 1_800_000_000_000_000_000;

/// The ROS 2 messages of a twin run: for scan `i` at stamp `TWIN_EPOCH + i·period`, the
/// measured pose (PoseStamped, frame `roadway`) then the cloud (PointCloud2, frame
/// `lidar`, float32 x y z). (topic, type, stamp ns, CDR bytes), in publishing order.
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
        let m = scan.measured_pose;
        let q = nalgebra::UnitQuaternion::from_matrix(&m.rotation());
        let pose = PoseMsg {
            stamp,
            frame_id: "roadway".into(),
            child_frame_id: String::new(),
            position_m: m.translation(),
            orientation_xyzw: [q.i, q.j, q.k, q.w],
            covariance: None,
        };
        out.push((
            pose_topic.to_string(),
            MsgType::PoseStamped,
            ns,
            encode_pose_stamped(&pose),
        ));
        let xyz: Vec<[f32; 3]> = scan
            .cloud
            .as_slice()
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect();
        out.push((
            cloud_topic.to_string(),
            MsgType::PointCloud2,
            ns,
            encode_point_cloud2(stamp, "lidar", &xyz, None),
        ));
    }
    out
}

//! Pose messages: `geometry_msgs/msg/PoseStamped` and `nav_msgs/msg/Odometry` (its pose
//! with covariance; the twist is read to check the message is whole, then dropped).
//!
//! Layouts: `PoseStamped = Header header, Pose pose`; `Pose = Point position (float64 x, y,
//! z), Quaternion orientation (float64 x, y, z, w)`; `Odometry = Header header, string
//! child_frame_id, PoseWithCovariance pose (Pose pose, float64[36] covariance),
//! TwistWithCovariance twist (Twist twist = Vector3 linear, Vector3 angular; float64[36]
//! covariance)`.

use super::cdr::{CdrReader, CdrWriter, DecodeError};
use super::header::{read_header, write_header, Stamp};

/// A pose message: geometry_msgs/msg/PoseStamped, or the pose of nav_msgs/msg/Odometry.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseMsg {
    /// The header's stamp.
    pub stamp: Stamp,
    /// The header's frame id: the frame the pose is expressed in.
    pub frame_id: String,
    /// Odometry's child_frame_id (empty for PoseStamped).
    pub child_frame_id: String,
    /// Position, metres, in `frame_id`.
    pub position_m: [f64; 3],
    /// Quaternion x, y, z, w as sent (not normalised here).
    pub orientation_xyzw: [f64; 4],
    /// Odometry's 6x6 pose covariance, row-major (None for PoseStamped).
    pub covariance: Option<[f64; 36]>,
}

fn read_pose(r: &mut CdrReader<'_>, at: &str) -> Result<([f64; 3], [f64; 4]), DecodeError> {
    let p = [
        r.f64(&format!("{at}.position.x"))?,
        r.f64(&format!("{at}.position.y"))?,
        r.f64(&format!("{at}.position.z"))?,
    ];
    let q = [
        r.f64(&format!("{at}.orientation.x"))?,
        r.f64(&format!("{at}.orientation.y"))?,
        r.f64(&format!("{at}.orientation.z"))?,
        r.f64(&format!("{at}.orientation.w"))?,
    ];
    Ok((p, q))
}

fn write_pose(w: &mut CdrWriter, p: &PoseMsg) {
    for v in p.position_m.iter().chain(p.orientation_xyzw.iter()) {
        w.f64(*v);
    }
}

/// Decodes a CDR-encoded geometry_msgs/msg/PoseStamped (with its encapsulation header).
pub fn decode_pose_stamped(bytes: &[u8]) -> Result<PoseMsg, DecodeError> {
    let mut r = CdrReader::new(bytes)?;
    let (stamp, frame_id) = read_header(&mut r)?;
    let (position_m, orientation_xyzw) = read_pose(&mut r, "pose")?;
    Ok(PoseMsg {
        stamp,
        frame_id,
        child_frame_id: String::new(),
        position_m,
        orientation_xyzw,
        covariance: None,
    })
}

/// Decodes a CDR-encoded nav_msgs/msg/Odometry: header, child frame, pose and its
/// covariance. The twist must be present (a message cut inside it is an error) but is not
/// returned.
pub fn decode_odometry(bytes: &[u8]) -> Result<PoseMsg, DecodeError> {
    let mut r = CdrReader::new(bytes)?;
    let (stamp, frame_id) = read_header(&mut r)?;
    let child_frame_id = r.string("child_frame_id")?;
    let (position_m, orientation_xyzw) = read_pose(&mut r, "pose.pose")?;
    let covariance = r.f64_array::<36>("pose.covariance")?;
    r.f64_array::<6>("twist.twist")?;
    r.f64_array::<36>("twist.covariance")?;
    Ok(PoseMsg {
        stamp,
        frame_id,
        child_frame_id,
        position_m,
        orientation_xyzw,
        covariance: Some(covariance),
    })
}

/// Encodes a geometry_msgs/msg/PoseStamped (XCDR1 little endian); `child_frame_id` and
/// `covariance` are not part of the message and are ignored.
pub fn encode_pose_stamped(p: &PoseMsg) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(96 + p.frame_id.len());
    write_header(&mut w, p.stamp, &p.frame_id);
    write_pose(&mut w, p);
    w.finish()
}

/// Encodes a nav_msgs/msg/Odometry (XCDR1 little endian): the pose, its covariance as given
/// (zeros when `None`), a zero twist with a zero covariance.
pub fn encode_odometry(p: &PoseMsg) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(720 + p.frame_id.len() + p.child_frame_id.len());
    write_header(&mut w, p.stamp, &p.frame_id);
    w.string(&p.child_frame_id);
    write_pose(&mut w, p);
    for v in p.covariance.unwrap_or([0.0; 36]) {
        w.f64(v);
    }
    for _ in 0..6 + 36 {
        w.f64(0.0);
    }
    w.finish()
}

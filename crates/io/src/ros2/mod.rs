//! ROS 2 messages and MCAP logs for `cutmap live`: the CDR wire format, the three message
//! types cutmap reads and writes (`sensor_msgs/msg/PointCloud2`,
//! `geometry_msgs/msg/PoseStamped`, `nav_msgs/msg/Odometry`), the Zenoh key expressions
//! rmw_zenoh gives their topics, and the MCAP recorder and reader. `docs/ros2.md` describes
//! what goes over the wire and into the files.
//!
//! Why the CDR code is hand-written (`cdr.rs`) rather than the `cdr` crate (0.2, serde),
//! from reading its deserializer (`hrektts/cdr-rs`, `src/de.rs`): it reads from an
//! `io::Read` into owned buffers, so a `uint8[]` point blob of 10 MB is always copied (and a
//! `Vec<u8>` field without `serde_bytes` goes through serde's sequence path one byte at a
//! time) — it can never be borrowed from the message; its errors are an `io::Error`
//! (unexpected end of file) or a message with no byte offset and no field name; it keeps its
//! position modulo 8 and aligns to the full primitive size, so plain XCDR2 (alignment capped
//! at 4) decodes wrongly, and it knows the encapsulations `00 00`…`00 03` only; and it needs
//! a struct per message mirroring the .msg file, where cutmap wants to skip fields (extra
//! PointFields, the odometry twist) and check a header's sizes against the bytes really
//! there before anything is allocated. The cursor here borrows the point data, names the
//! field and offset of every failure, and reads both byte orders and both XCDR versions.
//!
//! Files: `cdr.rs` the reader and writer, `header.rs` the stamp and `std_msgs/Header`,
//! `pointcloud2.rs` and `pose.rs` the messages, `keys.rs` the types and key expressions,
//! `log.rs` the MCAP recorder and reader.

mod cdr;
mod header;
mod keys;
mod log;
pub(crate) mod pointcloud2;
mod pose;

pub use cdr::{CdrReader, CdrWriter, DecodeError};
pub use header::Stamp;
pub use keys::{
    check_type_hash, data_key, parse_data_key, subscription_key, DataKey, MsgType,
    TYPE_HASH_NOT_SUPPORTED,
};
pub use log::{read_log, write_mcap, LogEnd, LogMessage, LogPosition, Recorder};
pub use pointcloud2::{decode_point_cloud2, encode_point_cloud2, PointCloud2};
pub use pose::{
    decode_odometry, decode_pose_stamped, encode_odometry, encode_pose_stamped, PoseMsg,
};

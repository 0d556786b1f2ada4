//! The message types cutmap live reads and writes, their names, type hashes and schema
//! texts, and the Zenoh key expressions rmw_zenoh gives their topics.
//!
//! rmw_zenoh (ROS 2 Jazzy and later; Humble's backport sends `TypeHashNotSupported`)
//! publishes a topic's samples on the key
//! `<domain id>/<topic without its leading '/'>/<DDS type name>/<type hash>`, for example
//! `0/lidar/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9198…`. The payload is the
//! CDR-serialized message with its 4-byte encapsulation header.

/// The message types cutmap live reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MsgType {
    /// sensor_msgs/msg/PointCloud2: a scan.
    PointCloud2,
    /// geometry_msgs/msg/PoseStamped: a machine pose.
    PoseStamped,
    /// nav_msgs/msg/Odometry: a machine pose with covariance.
    Odometry,
}

/// The separator line ros2 bag and the MCAP ROS 2 writers put between a schema and each
/// type it depends on.
macro_rules! dep {
    ($name:literal) => {
        concat!(
            "\n================================================================================\nMSG: ",
            $name,
            "\n"
        )
    };
}

/// sensor_msgs/msg/PointCloud2 with std_msgs/Header, builtin_interfaces/Time and
/// sensor_msgs/PointField (the .msg files of ROS 2 Jazzy, comments left out).
const POINTCLOUD2_SCHEMA: &str = concat!(
    "std_msgs/Header header\n",
    "uint32 height\nuint32 width\n",
    "sensor_msgs/PointField[] fields\n",
    "bool is_bigendian\nuint32 point_step\nuint32 row_step\n",
    "uint8[] data\n",
    "bool is_dense\n",
    dep!("std_msgs/Header"),
    "builtin_interfaces/Time stamp\nstring frame_id\n",
    dep!("builtin_interfaces/Time"),
    "int32 sec\nuint32 nanosec\n",
    dep!("sensor_msgs/PointField"),
    "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\n",
    "uint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n",
    "string name\nuint32 offset\nuint8  datatype\nuint32 count\n",
);

/// geometry_msgs/msg/PoseStamped with its dependencies.
const POSE_STAMPED_SCHEMA: &str = concat!(
    "std_msgs/Header header\n",
    "geometry_msgs/Pose pose\n",
    dep!("std_msgs/Header"),
    "builtin_interfaces/Time stamp\nstring frame_id\n",
    dep!("builtin_interfaces/Time"),
    "int32 sec\nuint32 nanosec\n",
    dep!("geometry_msgs/Pose"),
    "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    dep!("geometry_msgs/Point"),
    "float64 x\nfloat64 y\nfloat64 z\n",
    dep!("geometry_msgs/Quaternion"),
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
);

/// nav_msgs/msg/Odometry with its dependencies.
const ODOMETRY_SCHEMA: &str = concat!(
    "std_msgs/Header header\n",
    "string child_frame_id\n",
    "geometry_msgs/PoseWithCovariance pose\n",
    "geometry_msgs/TwistWithCovariance twist\n",
    dep!("std_msgs/Header"),
    "builtin_interfaces/Time stamp\nstring frame_id\n",
    dep!("builtin_interfaces/Time"),
    "int32 sec\nuint32 nanosec\n",
    dep!("geometry_msgs/PoseWithCovariance"),
    "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    dep!("geometry_msgs/Pose"),
    "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    dep!("geometry_msgs/Point"),
    "float64 x\nfloat64 y\nfloat64 z\n",
    dep!("geometry_msgs/Quaternion"),
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    dep!("geometry_msgs/TwistWithCovariance"),
    "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    dep!("geometry_msgs/Twist"),
    "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    dep!("geometry_msgs/Vector3"),
    "float64 x\nfloat64 y\nfloat64 z\n",
);

impl MsgType {
    /// Every type, in a fixed order.
    pub const ALL: [MsgType; 3] = [
        MsgType::PointCloud2,
        MsgType::PoseStamped,
        MsgType::Odometry,
    ];

    /// The ROS 2 name, e.g. "sensor_msgs/msg/PointCloud2".
    pub fn ros_name(self) -> &'static str {
        match self {
            MsgType::PointCloud2 => "sensor_msgs/msg/PointCloud2",
            MsgType::PoseStamped => "geometry_msgs/msg/PoseStamped",
            MsgType::Odometry => "nav_msgs/msg/Odometry",
        }
    }

    /// rmw_zenoh's mangled name: "sensor_msgs::msg::dds_::PointCloud2_".
    pub fn dds_name(self) -> &'static str {
        match self {
            MsgType::PointCloud2 => "sensor_msgs::msg::dds_::PointCloud2_",
            MsgType::PoseStamped => "geometry_msgs::msg::dds_::PoseStamped_",
            MsgType::Odometry => "nav_msgs::msg::dds_::Odometry_",
        }
    }

    /// ROS 2 Jazzy's RIHS01 type hash, "RIHS01_<64 hex>".
    ///
    /// Source: the type descriptions installed in Jazzy's `share/<package>/msg/*.json`, as
    /// listed in copper-rs's `all_rihs.md`; the same values appear in rmw_zenoh captures and
    /// in other ROS 2 client libraries.
    pub fn type_hash(self) -> &'static str {
        match self {
            MsgType::PointCloud2 => {
                "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"
            }
            MsgType::PoseStamped => {
                "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
            }
            MsgType::Odometry => {
                "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
            }
        }
    }

    /// The .msg text of the type (for the MCAP schema record, encoding "ros2msg"), with the
    /// dependent types appended the way ros2 bag and the MCAP ROS 2 writers do: a line of 80
    /// `=`, `MSG: <package>/<Type>`, its text. Comments are left out.
    pub fn schema_text(self) -> &'static str {
        match self {
            MsgType::PointCloud2 => POINTCLOUD2_SCHEMA,
            MsgType::PoseStamped => POSE_STAMPED_SCHEMA,
            MsgType::Odometry => ODOMETRY_SCHEMA,
        }
    }

    /// The type of a ROS 2 name: "sensor_msgs/msg/PointCloud2", or the ROS 1 / bag form
    /// "sensor_msgs/PointCloud2".
    pub fn from_ros_name(name: &str) -> Option<MsgType> {
        MsgType::ALL.into_iter().find(|t| {
            let full = t.ros_name();
            name == full || name == full.replacen("/msg/", "/", 1)
        })
    }

    /// The type of an rmw_zenoh mangled name ("sensor_msgs::msg::dds_::PointCloud2_").
    pub fn from_dds_name(name: &str) -> Option<MsgType> {
        MsgType::ALL.into_iter().find(|t| t.dds_name() == name)
    }
}

/// The rmw_zenoh data key of a topic: "<domain>/<topic without leading slash>/<dds name>/<type hash>".
pub fn data_key(domain: u32, topic: &str, ty: MsgType) -> String {
    format!(
        "{domain}/{}/{}/{}",
        topic.trim_start_matches('/'),
        ty.dds_name(),
        ty.type_hash()
    )
}

/// The subscription key expression that accepts any type hash: "<domain>/<topic>/<dds name>/*".
pub fn subscription_key(domain: u32, topic: &str, ty: MsgType) -> String {
    format!(
        "{domain}/{}/{}/*",
        topic.trim_start_matches('/'),
        ty.dds_name()
    )
}

/// A parsed data key. Topics may contain '/', so parse from the right:
/// last segment hash, the one before it the dds type name, first segment the domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataKey {
    /// ROS domain id.
    pub domain: u32,
    /// Topic, with its leading '/' (`/lidar/points`).
    pub topic: String,
    /// The DDS type name (`sensor_msgs::msg::dds_::PointCloud2_`).
    pub type_name: String,
    /// The type hash (`RIHS01_…` or `TypeHashNotSupported`).
    pub type_hash: String,
}

impl DataKey {
    /// The message type the key names, if it is one cutmap knows.
    pub fn msg_type(&self) -> Option<MsgType> {
        MsgType::from_dds_name(&self.type_name)
    }
}

/// Parses an rmw_zenoh data key `<domain>/<topic…>/<dds type name>/<type hash>`.
///
/// Errors (a sentence quoting the key): fewer than four segments, an empty segment, a domain
/// that is not a number.
pub fn parse_data_key(key: &str) -> Result<DataKey, String> {
    let bad = |why: String| {
        Err(format!(
            "zenoh key {key:?}: expected <domain>/<topic>/<type name>/<type hash>, found {why}"
        ))
    };
    let parts: Vec<&str> = key.split('/').collect();
    if parts.len() < 4 {
        return bad(format!("{} segment(s)", parts.len()));
    }
    if let Some(i) = parts.iter().position(|p| p.is_empty()) {
        return bad(format!("an empty segment {}", i + 1));
    }
    let Ok(domain) = parts[0].parse::<u32>() else {
        return bad(format!("domain {:?}, not a number", parts[0]));
    };
    let n = parts.len();
    Ok(DataKey {
        domain,
        topic: format!("/{}", parts[1..n - 2].join("/")),
        type_name: parts[n - 2].to_string(),
        type_hash: parts[n - 1].to_string(),
    })
}

/// What rmw_zenoh on Humble sends in place of a type hash.
pub const TYPE_HASH_NOT_SUPPORTED: &str = "TypeHashNotSupported";

/// Whether a key's hash is acceptable for the type: its RIHS01 hash, or
/// "TypeHashNotSupported" (rmw_zenoh on Humble). Anything else: Err(reason naming both).
pub fn check_type_hash(ty: MsgType, hash: &str) -> Result<(), String> {
    if hash == ty.type_hash() || hash == TYPE_HASH_NOT_SUPPORTED {
        return Ok(());
    }
    Err(format!(
        "type hash of {}: expected {} (ROS 2 Jazzy) or {TYPE_HASH_NOT_SUPPORTED} (Humble), \
         found {:?} (a different definition of the type, or another ROS distribution)",
        ty.ros_name(),
        ty.type_hash(),
        crate::guard::shown_n(hash, 80)
    ))
}

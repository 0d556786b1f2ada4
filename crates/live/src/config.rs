//! `live.toml`: where scans and poses come from (the Zenoh endpoint, the ROS 2 domain and
//! topics), how a scan finds its pose, how often the map is snapshotted and the recording
//! rotated. Every key has a default (`cutmap live` runs without the file); an unknown key
//! or a wrong value stops the process at start with `file:line`.
//!
//! ```toml
//! [zenoh]
//! mode = "peer"                      # or "client" (to a zenohd router)
//! listen = ["tcp/127.0.0.1:7447"]    # where publishers (rmw_zenoh nodes) connect
//! connect = []                       # routers or peers to connect to
//! # user = "m1"                      # what this machine presents to a peer that checks
//! # password_file = "zenoh.pw"       #   (an office's --zenoh-users); the password on line 1
//! # users_file = "zenoh-users.txt"   # only these `user:password` may open links to it
//! #                                  #   (needed with user: Zenoh checks both ways)
//!
//! [ros]
//! domain = 0
//! cloud_topic = "/lidar/points"      # sensor_msgs/msg/PointCloud2, lidar frame
//! pose_topic = "/machine/pose"       # body pose in the roadway frame; "" = pose_list or fixed_pose
//! pose_type = "PoseStamped"          # or "Odometry"
//! max_pose_gap_ms = 50               # a scan's pose must lie this close to its stamp
//! pose_wait_ms = 200                 # how long a scan waits for the pose after it
//! # pose_list = "poses.txt"          # stamp_s x y z a1 a2 a3 per scan (pose_list.rs)
//! # fixed_pose = { position_m = [5, 0, 0], angles_deg = [0, 0, 0] }
//!
//! [state]
//! snapshot_every_scans = 20
//! snapshot_every_s = 30
//! log_rotate_mb = 512
//! log_keep_mb = 0                    # delete the oldest recording files past this; 0 keeps all
//! max_points_per_scan = 4000000
//!
//! [plan]
//! enabled = true                     # re-plan the re-cut after every scan
//! behind_m = 2.0                     # the region around the machine that is reported
//! ahead_m = 12.0                     # and planned
//!
//! [publish]                          # the message set (docs/messages.md); absent = none
//! site = "north"
//! roadway = "r1"
//! machine = "m1"
//! outbox_rotate_mb = 64
//!
//! [publish.mqtt]                     # the same messages to a broker too; absent = none
//! broker = "10.0.0.5:1883"
//! username = "m1"                    # the broker's password file and ACL decide
//! password_file = "mqtt.pw"          # relative to this file; the password on line 1
//! qos = 1
//! queue = 1000                       # messages held while the broker is away
//! ```

use std::path::Path;
use std::time::Duration;

use serde::Deserialize;

use cutmap_io::config::{ConfigError, TomlFile};
use cutmap_io::ros2::MsgType;

#[derive(Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[serde(default)]
    zenoh: RawZenoh,
    #[serde(default)]
    ros: RawRos,
    #[serde(default)]
    state: RawState,
    #[serde(default)]
    plan: RawPlan,
    publish: Option<RawPublish>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawPublish {
    site: String,
    roadway: String,
    machine: String,
    #[serde(default = "default_outbox_mb")]
    outbox_rotate_mb: f64,
    mqtt: Option<RawMqtt>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawMqtt {
    broker: String,
    #[serde(default)]
    client_id: String,
    #[serde(default)]
    username: String,
    #[serde(default)]
    password_file: String,
    #[serde(default = "default_qos")]
    qos: u8,
    #[serde(default = "default_mqtt_queue")]
    queue: usize,
}

fn default_qos() -> u8 {
    1
}

fn default_mqtt_queue() -> usize {
    1000
}

fn default_outbox_mb() -> f64 {
    64.0
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields, default)]
struct RawZenoh {
    mode: String,
    listen: Vec<String>,
    connect: Vec<String>,
    multicast_scouting: bool,
    user: String,
    password_file: String,
    users_file: String,
}

impl Default for RawZenoh {
    fn default() -> Self {
        RawZenoh {
            mode: "peer".into(),
            listen: vec![DEFAULT_ENDPOINT.into()],
            connect: Vec::new(),
            multicast_scouting: false,
            user: String::new(),
            password_file: String::new(),
            users_file: String::new(),
        }
    }
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields, default)]
struct RawRos {
    domain: u32,
    cloud_topic: String,
    pose_topic: String,
    pose_type: String,
    max_pose_gap_ms: f64,
    pose_wait_ms: f64,
    pose_list: String,
    fixed_pose: Option<RawFixedPose>,
}

impl Default for RawRos {
    fn default() -> Self {
        RawRos {
            domain: 0,
            cloud_topic: "/lidar/points".into(),
            pose_topic: "/machine/pose".into(),
            pose_type: "PoseStamped".into(),
            max_pose_gap_ms: 50.0,
            pose_wait_ms: 200.0,
            pose_list: String::new(),
            fixed_pose: None,
        }
    }
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawFixedPose {
    position_m: [f64; 3],
    angles_deg: [f64; 3],
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields, default)]
struct RawState {
    snapshot_every_scans: u32,
    snapshot_every_s: f64,
    log_rotate_mb: f64,
    log_keep_mb: f64,
    max_points_per_scan: u64,
}

impl Default for RawState {
    fn default() -> Self {
        RawState {
            snapshot_every_scans: 20,
            snapshot_every_s: 30.0,
            log_rotate_mb: 512.0,
            log_keep_mb: 0.0,
            max_points_per_scan: 4_000_000,
        }
    }
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields, default)]
struct RawPlan {
    enabled: bool,
    behind_m: f64,
    ahead_m: f64,
}

impl Default for RawPlan {
    fn default() -> Self {
        RawPlan {
            enabled: true,
            behind_m: 2.0,
            ahead_m: 12.0,
        }
    }
}

/// The default endpoint: loopback only (nothing listens beyond the machine unless asked).
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// How the Zenoh session is opened.
#[derive(Clone, Debug, PartialEq)]
pub struct ZenohSettings {
    /// "peer" or "client".
    pub mode: String,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Multicast scouting (off by default: a mine network is configured, not discovered).
    pub multicast_scouting: bool,
    /// Who may open links to this machine, and what it presents when it opens one.
    pub auth: ZenohAuth,
}

/// Zenoh's user–password authentication (its `usrpwd` handshake: an HMAC of the
/// password over the other side's nonce, so the password never crosses the link).
#[derive(Clone, Default, PartialEq)]
pub struct ZenohAuth {
    /// User and password presented when this machine opens a link to a peer that checks.
    pub credentials: Option<(String, String)>,
    /// A `user:password` dictionary file: only these may open links to this machine.
    pub users_file: Option<std::path::PathBuf>,
}

impl std::fmt::Debug for ZenohAuth {
    // The password stays out of logs.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohAuth")
            .field("user", &self.credentials.as_ref().map(|c| &c.0))
            .field("users_file", &self.users_file)
            .finish()
    }
}

/// Where a scan's pose comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseSource {
    /// A ROS 2 topic of PoseStamped or Odometry messages.
    Topic {
        /// The topic, e.g. `/machine/pose`.
        topic: String,
        /// Its type.
        ty: MsgType,
    },
    /// A pose per scan from a list, by header stamp (`pose_list.rs`).
    List(std::sync::Arc<crate::pose_list::PoseList>),
    /// One pose for every scan: position (m) and angles (degrees, the machine file's
    /// `[navigation] rotation` order).
    Fixed {
        /// Body origin in the roadway frame, m.
        position_m: [f64; 3],
        /// Angles, degrees.
        angles_deg: [f64; 3],
    },
}

/// The ROS 2 side.
#[derive(Clone, Debug, PartialEq)]
pub struct RosSettings {
    /// ROS_DOMAIN_ID.
    pub domain: u32,
    /// The PointCloud2 topic.
    pub cloud_topic: String,
    /// The poses.
    pub pose: PoseSource,
    /// Largest distance between a scan's stamp and the pose used, ns.
    pub max_pose_gap_ns: i64,
    /// How long a scan waits for the pose after its stamp.
    pub pose_wait: Duration,
}

/// Snapshots, recording, limits.
#[derive(Clone, Debug, PartialEq)]
pub struct StateSettings {
    /// Snapshot the map after this many mapped scans…
    pub snapshot_every_scans: u32,
    /// …or this long after the last snapshot, whichever comes first.
    pub snapshot_every: Duration,
    /// Start a new recording file past this size, bytes.
    pub log_rotate_bytes: u64,
    /// Delete the oldest recording files once the folder passes this, bytes, keeping
    /// what recovery needs (`retention.rs`); 0 keeps every file.
    pub log_keep_bytes: u64,
    /// A scan with more points is refused (a header cannot make us allocate more).
    pub max_points_per_scan: u64,
}

/// The region around the machine that is reported and re-planned after every scan.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSettings {
    /// Re-plan after every scan.
    pub enabled: bool,
    /// From this far behind the machine's chainage, m…
    pub behind_m: f64,
    /// …to this far ahead.
    pub ahead_m: f64,
}

/// What the machine tells the mine (`[publish]`, docs/messages.md): its names, and how
/// large its outbox grows.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishSettings {
    /// Site, roadway and machine: the keys' parts.
    pub origin: cutmap_messages::Origin,
    /// The outbox file is set aside (one older file kept) past this size, bytes.
    pub outbox_rotate_bytes: u64,
    /// The same messages to an MQTT broker too (`[publish.mqtt]`).
    pub mqtt: Option<MqttSettings>,
}

/// An MQTT broker that gets every message too, as plain JSON under the message's key as
/// topic (docs/messages.md), for the mine's telemetry systems.
#[derive(Clone, PartialEq)]
pub struct MqttSettings {
    /// The broker's host.
    pub host: String,
    /// Its port.
    pub port: u16,
    /// The MQTT client id (by default `cutmap-<site>-<roadway>-<machine>`).
    pub client_id: String,
    /// User name and password (read from `password_file`), or none.
    pub credentials: Option<(String, String)>,
    /// 0, 1 or 2.
    pub qos: u8,
    /// Messages held while the broker is away; past it the newest are dropped and counted.
    pub queue: usize,
}

impl std::fmt::Debug for MqttSettings {
    // The password stays out of logs.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MqttSettings")
            .field("host", &self.host)
            .field("port", &self.port)
            .field("client_id", &self.client_id)
            .field("user", &self.credentials.as_ref().map(|c| &c.0))
            .field("qos", &self.qos)
            .field("queue", &self.queue)
            .finish()
    }
}

/// The whole `live.toml`.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveConfig {
    /// The Zenoh session.
    pub zenoh: ZenohSettings,
    /// Domain, topics, pose matching.
    pub ros: RosSettings,
    /// Snapshots and recording.
    pub state: StateSettings,
    /// Reporting and planning window.
    pub plan: PlanSettings,
    /// Publishing to the mine (off without a `[publish]` table).
    pub publish: Option<PublishSettings>,
}

impl Default for LiveConfig {
    fn default() -> Self {
        // The defaults of the raw file are valid by construction.
        check(Raw::default(), None, &|field, msg| ConfigError::Invalid {
            path: "(defaults)".into(),
            line: 0,
            field: field.into(),
            message: msg,
        })
        .unwrap_or_else(|e| unreachable!("the built-in live settings are valid: {e}"))
    }
}

impl LiveConfig {
    /// Reads and checks a `live.toml`.
    pub fn load(path: &Path) -> Result<LiveConfig, ConfigError> {
        let f = TomlFile::<Raw>::load(path)?;
        let raw = f.value.clone();
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        check(raw, Some(dir), &|field, msg| f.invalid(field, msg))
    }
}

/// Checks `[publish.mqtt]`; the password file is read here, so a missing one stops the
/// process at start.
fn mqtt(
    m: RawMqtt,
    origin: &cutmap_messages::Origin,
    dir: Option<&Path>,
    bad: &dyn Fn(&str, String) -> ConfigError,
) -> Result<MqttSettings, ConfigError> {
    let (host, port) = match m
        .broker
        .rsplit_once(':')
        .map(|(h, p)| (h, p.parse::<u16>()))
    {
        Some((h, Ok(p))) if !h.is_empty() && p > 0 => (h.to_string(), p),
        _ => {
            return Err(bad(
                "publish.mqtt.broker",
                format!(
                    "broker = {:?}: expected host:port, such as \"127.0.0.1:1883\"",
                    m.broker
                ),
            ))
        }
    };
    if m.qos > 2 {
        return Err(bad(
            "publish.mqtt.qos",
            format!("qos = {}: expected 0, 1 or 2", m.qos),
        ));
    }
    if !(1..=1_000_000).contains(&m.queue) {
        return Err(bad(
            "publish.mqtt.queue",
            format!("queue = {}: expected 1 to 1000000 messages", m.queue),
        ));
    }
    let client_id = if m.client_id.is_empty() {
        format!(
            "cutmap-{}-{}-{}",
            origin.site, origin.roadway, origin.machine
        )
    } else {
        m.client_id
    };
    let credentials = credentials(
        ("publish.mqtt", "username"),
        m.username,
        &m.password_file,
        dir,
        bad,
    )?;
    Ok(MqttSettings {
        host,
        port,
        client_id,
        credentials,
        qos: m.qos,
        queue: m.queue,
    })
}

/// A user and the password on the first line of `password_file` (beside the config
/// file), both or neither; `table.user_key` names the user field in errors.
fn credentials(
    (table, user_key): (&str, &str),
    user: String,
    password_file: &str,
    dir: Option<&Path>,
    bad: &dyn Fn(&str, String) -> ConfigError,
) -> Result<Option<(String, String)>, ConfigError> {
    let field = format!("{table}.password_file");
    match (user.is_empty(), password_file.is_empty()) {
        (true, true) => Ok(None),
        (false, false) => {
            let file = dir.unwrap_or(Path::new(".")).join(password_file);
            let pw = read_small(&file).map_err(|e| {
                bad(
                    &field,
                    format!("password_file: cannot read {}: {e}", file.display()),
                )
            })?;
            let pw = pw.lines().next().unwrap_or("").trim_end().to_string();
            if pw.is_empty() {
                return Err(bad(
                    &field,
                    format!(
                        "password_file: {} is empty: expected the password on its first line",
                        file.display()
                    ),
                ));
            }
            Ok(Some((user, pw)))
        }
        (false, true) => Err(bad(
            &format!("{table}.{user_key}"),
            format!("{user_key} without password_file: give both, or neither"),
        )),
        (true, false) => Err(bad(
            &field,
            format!("password_file without {user_key}: give both, or neither"),
        )),
    }
}

fn topic_ok(t: &str) -> bool {
    // ROS 2 names: '/'-separated tokens of letters, digits and '_', not starting with a digit.
    let t = t.strip_prefix('/').unwrap_or(t);
    !t.is_empty()
        && t.split('/').all(|tok| {
            !tok.is_empty()
                && tok.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                && !tok.starts_with(|c: char| c.is_ascii_digit())
        })
}

/// A small text file read whole: a regular file of at most 1 MiB (a FIFO or a device
/// named by mistake would hang the machine's start or fill its memory).
fn read_small(file: &Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    const MAX: u64 = 1 << 20;
    let meta = std::fs::metadata(file)?;
    if !meta.is_file() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a regular file"));
    }
    if meta.len() > MAX {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!("{} bytes: expected at most {MAX}", meta.len()),
        ));
    }
    let mut text = String::new();
    std::fs::File::open(file)?
        .take(MAX)
        .read_to_string(&mut text)?;
    Ok(text)
}

/// Zenoh's dictionary as Zenoh reads it (`user:password` a line, blank lines skipped):
/// checked here so that a bad line is named now, not as a failed session later.
fn users_file_ok(file: &Path) -> Result<(), String> {
    let text =
        read_small(file).map_err(|e| format!("users_file: cannot read {}: {e}", file.display()))?;
    let mut users = 0;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        match line.split_once(':') {
            Some((u, p)) if !u.trim().is_empty() && !p.trim().is_empty() => users += 1,
            _ => {
                return Err(format!(
                    "users_file: {} line {}: expected user:password, both not empty",
                    file.display(),
                    n + 1
                ))
            }
        }
    }
    if users == 0 {
        return Err(format!(
            "users_file: {}: no users: expected user:password lines",
            file.display()
        ));
    }
    Ok(())
}

fn endpoint_ok(e: &str) -> Result<(), String> {
    e.parse::<zenoh::config::EndPoint>()
        .map(|_| ())
        .map_err(|err| {
            format!("{e:?} is not a Zenoh endpoint (expected e.g. \"tcp/127.0.0.1:7447\"): {err}")
        })
}

/// Checks the raw file; `dir` (the file's folder) resolves `pose_list`.
fn check(
    raw: Raw,
    dir: Option<&Path>,
    bad: &dyn Fn(&str, String) -> ConfigError,
) -> Result<LiveConfig, ConfigError> {
    let z = raw.zenoh;
    if z.mode != "peer" && z.mode != "client" {
        return Err(bad(
            "zenoh.mode",
            format!("{:?}: expected \"peer\" or \"client\"", z.mode),
        ));
    }
    for (k, list) in [("zenoh.listen", &z.listen), ("zenoh.connect", &z.connect)] {
        for e in list {
            endpoint_ok(e).map_err(|m| bad(k, m))?;
        }
    }
    if z.mode == "client" && z.connect.is_empty() {
        return Err(bad(
            "zenoh.connect",
            "mode \"client\" needs at least one endpoint to connect to (a zenohd router)".into(),
        ));
    }
    if z.listen.is_empty() && z.connect.is_empty() {
        return Err(bad(
            "zenoh.listen",
            "no endpoint: give listen or connect endpoints".into(),
        ));
    }
    if !z.user.is_empty() && z.users_file.is_empty() {
        return Err(bad(
            "zenoh.user",
            "user without users_file: Zenoh's user-password check works both ways, so a \
             machine that presents a user also refuses every link opened to it by one not in \
             its users_file; list its lidar driver there (and, with --twin, this user)"
                .into(),
        ));
    }
    // Zenoh trims the passwords of a dictionary at both ends: so is the one presented.
    let zenoh_credentials = credentials(
        ("zenoh", "user"),
        z.user.clone(),
        &z.password_file,
        dir,
        bad,
    )?
    .map(|(u, p)| (u, p.trim().to_string()));
    if let Some((user, _)) = &zenoh_credentials {
        // The office lets a user speak only as the machine of that id.
        let machine = raw.publish.as_ref().map(|p| p.machine.as_str());
        if let Err(e) = cutmap_messages::Origin::new("site", "roadway", user) {
            return Err(bad(
                "zenoh.user",
                format!("user {user:?}: not a machine id: {e}"),
            ));
        }
        if machine.is_some_and(|m| m != user) {
            return Err(bad(
                "zenoh.user",
                format!(
                    "user {user:?} but [publish] machine {:?}: an office lets a user publish only as the machine of its name",
                    machine.unwrap_or_default()
                ),
            ));
        }
    }
    let auth = ZenohAuth {
        credentials: zenoh_credentials,
        users_file: match z.users_file.as_str() {
            "" => None,
            f => {
                let file = dir.unwrap_or(Path::new(".")).join(f);
                users_file_ok(&file).map_err(|m| bad("zenoh.users_file", m))?;
                Some(std::path::absolute(&file).unwrap_or(file))
            }
        },
    };
    let r = raw.ros;
    if !topic_ok(&r.cloud_topic) {
        return Err(bad(
            "ros.cloud_topic",
            format!(
                "{:?}: expected a ROS 2 topic name such as \"/lidar/points\"",
                r.cloud_topic
            ),
        ));
    }
    let pose = if !r.pose_list.is_empty() {
        if !r.pose_topic.is_empty() || r.fixed_pose.is_some() {
            return Err(bad(
                "ros.pose_list",
                "give one of pose_topic, pose_list and fixed_pose (set pose_topic = \"\" for a pose list)"
                    .into(),
            ));
        }
        let p = dir.unwrap_or(Path::new(".")).join(&r.pose_list);
        let list = crate::pose_list::PoseList::load(&p)
            .map_err(|e| bad("ros.pose_list", e.to_string()))?;
        PoseSource::List(std::sync::Arc::new(list))
    } else if r.pose_topic.is_empty() {
        let Some(f) = r.fixed_pose else {
            return Err(bad(
                "ros.fixed_pose",
                "no pose_topic, no pose_list and no fixed_pose: expected one of them".into(),
            ));
        };
        if f.position_m
            .iter()
            .chain(&f.angles_deg)
            .any(|v| !v.is_finite())
        {
            return Err(bad("ros.fixed_pose", "expected finite numbers".into()));
        }
        PoseSource::Fixed {
            position_m: f.position_m,
            angles_deg: f.angles_deg,
        }
    } else {
        if r.fixed_pose.is_some() {
            return Err(bad(
                "ros.fixed_pose",
                "give pose_topic or fixed_pose, not both (set pose_topic = \"\" for a fixed pose)"
                    .into(),
            ));
        }
        if !topic_ok(&r.pose_topic) {
            return Err(bad(
                "ros.pose_topic",
                format!(
                    "{:?}: expected a ROS 2 topic name such as \"/machine/pose\"",
                    r.pose_topic
                ),
            ));
        }
        let ty = match r.pose_type.as_str() {
            "PoseStamped" | "geometry_msgs/msg/PoseStamped" => MsgType::PoseStamped,
            "Odometry" | "nav_msgs/msg/Odometry" => MsgType::Odometry,
            other => {
                return Err(bad(
                    "ros.pose_type",
                    format!("{other:?}: expected \"PoseStamped\" or \"Odometry\""),
                ))
            }
        };
        PoseSource::Topic {
            topic: r.pose_topic,
            ty,
        }
    };
    let ms = |field: &str, v: f64, max: f64| -> Result<f64, ConfigError> {
        if v.is_finite() && v >= 0.0 && v <= max {
            Ok(v)
        } else {
            Err(bad(field, format!("{v}: expected 0 to {max}")))
        }
    };
    let gap = ms("ros.max_pose_gap_ms", r.max_pose_gap_ms, 10_000.0)?;
    let wait = ms("ros.pose_wait_ms", r.pose_wait_ms, 10_000.0)?;
    let s = raw.state;
    if s.snapshot_every_scans == 0 {
        return Err(bad(
            "state.snapshot_every_scans",
            "0: expected at least 1".into(),
        ));
    }
    let every = ms("state.snapshot_every_s", s.snapshot_every_s, 86_400.0)?;
    let mb = ms("state.log_rotate_mb", s.log_rotate_mb, 1e6)?;
    if mb < 1.0 {
        return Err(bad(
            "state.log_rotate_mb",
            format!("{mb}: expected at least 1"),
        ));
    }
    let keep = ms("state.log_keep_mb", s.log_keep_mb, 1e9)?;
    if keep > 0.0 && keep < mb {
        return Err(bad(
            "state.log_keep_mb",
            format!("log_keep_mb = {keep}: expected 0 (keep every file) or at least log_rotate_mb ({mb})"),
        ));
    }
    if s.max_points_per_scan == 0 {
        return Err(bad(
            "state.max_points_per_scan",
            "0: expected at least 1".into(),
        ));
    }
    let p = raw.plan;
    let behind = ms("plan.behind_m", p.behind_m, 1000.0)?;
    let ahead = ms("plan.ahead_m", p.ahead_m, 1000.0)?;
    if behind + ahead <= 0.0 {
        return Err(bad(
            "plan.ahead_m",
            "the window is empty: expected behind_m + ahead_m > 0".into(),
        ));
    }
    let publish = match raw.publish {
        None => None,
        Some(p) => {
            let origin = cutmap_messages::Origin::new(&p.site, &p.roadway, &p.machine)
                .map_err(|e| bad(&format!("publish.{}", e.field), e.to_string()))?;
            let mb = ms("publish.outbox_rotate_mb", p.outbox_rotate_mb, 1e6)?;
            if mb < 1.0 {
                return Err(bad(
                    "publish.outbox_rotate_mb",
                    format!("{mb}: expected at least 1"),
                ));
            }
            let mqtt = match p.mqtt {
                None => None,
                Some(m) => Some(mqtt(m, &origin, dir, bad)?),
            };
            Some(PublishSettings {
                origin,
                outbox_rotate_bytes: (mb * 1024.0 * 1024.0) as u64,
                mqtt,
            })
        }
    };
    Ok(LiveConfig {
        publish,
        zenoh: ZenohSettings {
            mode: z.mode,
            listen: z.listen,
            connect: z.connect,
            multicast_scouting: z.multicast_scouting,
            auth,
        },
        ros: RosSettings {
            domain: r.domain,
            cloud_topic: r.cloud_topic,
            pose,
            max_pose_gap_ns: (gap * 1e6) as i64,
            pose_wait: Duration::from_secs_f64(wait * 1e-3),
        },
        state: StateSettings {
            snapshot_every_scans: s.snapshot_every_scans,
            snapshot_every: Duration::from_secs_f64(every),
            log_rotate_bytes: (mb * 1024.0 * 1024.0) as u64,
            log_keep_bytes: (keep * 1024.0 * 1024.0) as u64,
            max_points_per_scan: s.max_points_per_scan,
        },
        plan: PlanSettings {
            enabled: p.enabled,
            behind_m: behind,
            ahead_m: ahead,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<LiveConfig, String> {
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let p = dir.path().join("live.toml");
        std::fs::write(&p, text).map_err(|e| e.to_string())?;
        LiveConfig::load(&p).map_err(|e| e.to_string())
    }

    #[test]
    fn the_defaults_listen_on_loopback_for_pose_stamped() {
        let c = LiveConfig::default();
        assert_eq!(c.zenoh.listen, vec![DEFAULT_ENDPOINT.to_string()]);
        assert!(matches!(
            c.ros.pose,
            PoseSource::Topic {
                ty: MsgType::PoseStamped,
                ..
            }
        ));
        assert_eq!(load("").ok(), Some(c));
    }

    #[test]
    fn mqtt_settings_are_checked_and_the_password_read_beside_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("live.toml");
        let head =
            "[publish]\nsite = \"north\"\nroadway = \"r1\"\nmachine = \"m1\"\n\n[publish.mqtt]\n";
        let try_load = |mqtt: &str| {
            std::fs::write(&p, format!("{head}{mqtt}")).unwrap();
            LiveConfig::load(&p).map_err(|e| e.to_string())
        };
        std::fs::write(dir.path().join("pw"), "s3cret\n").unwrap();
        let c =
            try_load("broker = \"127.0.0.1:1883\"\nusername = \"m1\"\npassword_file = \"pw\"\n")
                .unwrap();
        let m = c.publish.unwrap().mqtt.unwrap();
        assert_eq!((m.host.as_str(), m.port, m.qos), ("127.0.0.1", 1883, 1));
        assert_eq!(m.client_id, "cutmap-north-r1-m1");
        assert_eq!(m.credentials, Some(("m1".into(), "s3cret".into())));
        assert!(
            !format!("{m:?}").contains("s3cret"),
            "the password is logged"
        );
        for (mqtt, line, says) in [
            (
                "broker = \"localhost\"\n",
                7,
                "broker = \"localhost\": expected host:port",
            ),
            (
                "broker = \"h:1883\"\nqos = 3\n",
                8,
                "qos = 3: expected 0, 1 or 2",
            ),
            (
                "broker = \"h:1883\"\nusername = \"m1\"\n",
                8,
                "without password_file",
            ),
            (
                "broker = \"h:1883\"\nusername = \"m1\"\npassword_file = \"nope\"\n",
                9,
                "password_file: cannot read",
            ),
            (
                "broker = \"h:1883\"\nqueue = 0\n",
                8,
                "queue = 0: expected 1 to 1000000",
            ),
        ] {
            let e = try_load(mqtt).err().unwrap_or_default();
            assert!(e.contains(&format!("live.toml:{line}: ")), "{mqtt}: {e}");
            assert!(e.contains(says), "{mqtt}: {e}");
        }
    }

    #[test]
    fn zenoh_credentials_and_users_are_read_beside_the_file_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("live.toml");
        let try_load = |zenoh: &str| {
            std::fs::write(&p, format!("[zenoh]\n{zenoh}")).unwrap();
            LiveConfig::load(&p).map_err(|e| e.to_string())
        };
        std::fs::write(dir.path().join("pw"), "s3cret\nnot this\n").unwrap();
        std::fs::write(dir.path().join("users"), "lidar:a\n\noffice: b\n").unwrap();
        std::fs::write(dir.path().join("bad-users"), "lidar:a\noffice\n").unwrap();
        let c =
            try_load("user = \"m1\"\npassword_file = \"pw\"\nusers_file = \"users\"\n").unwrap();
        let a = &c.zenoh.auth;
        assert_eq!(a.credentials, Some(("m1".into(), "s3cret".into())));
        assert_eq!(
            a.users_file,
            Some(std::path::absolute(dir.path().join("users")).unwrap())
        );
        assert!(
            !format!("{c:?}").contains("s3cret"),
            "the password is logged"
        );
        let z = crate::zenoh_source::zenoh_config(&c.zenoh).unwrap();
        assert_eq!(z.get_json("transport/auth/usrpwd/user").unwrap(), "\"m1\"");
        for (zenoh, line, says) in [
            (
                "user = \"m1\"\nusers_file = \"users\"\n",
                2,
                "user without password_file",
            ),
            (
                "user = \"m1\"\npassword_file = \"pw\"\n",
                2,
                "user without users_file",
            ),
            ("password_file = \"pw\"\n", 2, "password_file without user"),
            (
                "user = \"m2\"\npassword_file = \"pw\"\nusers_file = \"users\"\n[publish]\nsite = \"north\"\nroadway = \"r1\"\nmachine = \"m1\"\n",
                2,
                "user \"m2\" but [publish] machine \"m1\"",
            ),
            (
                "user = \"m 2\"\npassword_file = \"pw\"\nusers_file = \"users\"\n",
                2,
                "not a machine id",
            ),
            ("users_file = \"/dev/zero\"\n", 2, "not a regular file"),
            ("users_file = \"nope\"\n", 2, "users_file: cannot read"),
            (
                "users_file = \"bad-users\"\n",
                2,
                "bad-users line 2: expected user:password",
            ),
        ] {
            let e = try_load(zenoh).err().unwrap_or_default();
            assert!(e.contains(&format!("live.toml:{line}: ")), "{zenoh}: {e}");
            assert!(e.contains(says), "{zenoh}: {e}");
        }
    }

    #[test]
    fn errors_name_the_line() {
        let e = load("[ros]\ndomain = 3\npose_type = \"Twist\"\n")
            .err()
            .unwrap_or_default();
        assert!(e.contains("live.toml:3") && e.contains("Twist"), "{e}");
        let e = load("[zenoh]\n\nlisten = [\"udp:nothing\"]\n")
            .err()
            .unwrap_or_default();
        assert!(e.contains("live.toml:3") && e.contains("endpoint"), "{e}");
        let e = load("[ros]\nunknown_key = 1\n").err().unwrap_or_default();
        assert!(e.contains("live.toml:2"), "{e}");
        let e = load("[ros]\npose_topic = \"\"\n").err().unwrap_or_default();
        assert!(e.contains("fixed_pose"), "{e}");
        let e = load("[ros]\ncloud_topic = \"/9lidar\"\n")
            .err()
            .unwrap_or_default();
        assert!(e.contains("live.toml:2"), "{e}");
        let e = load("[state]\nlog_rotate_mb = 64\nlog_keep_mb = 10\n")
            .err()
            .unwrap_or_default();
        assert!(
            e.contains("live.toml:3") && e.contains("log_keep_mb") && e.contains("at least"),
            "{e}"
        );
        let e = load("[publish]\nsite = \"north\"\nroadway = \"r/12\"\nmachine = \"m\"\n")
            .err()
            .unwrap_or_default();
        assert!(
            e.contains("live.toml:3") && e.contains("roadway") && e.contains("r/12"),
            "{e}"
        );
        let c =
            load("[publish]\nsite = \"north\"\nroadway = \"r12\"\nmachine = \"ebz-7\"\n").unwrap();
        assert_eq!(
            c.publish.map(|p| p.origin.key("scan")).as_deref(),
            Some("cutmap/v1/north/r12/ebz-7/scan")
        );
        let c = load("[state]\nlog_rotate_mb = 64\nlog_keep_mb = 128\n").unwrap();
        assert_eq!(c.state.log_keep_bytes, 128 << 20);
    }

    #[test]
    fn a_fixed_pose_replaces_the_topic() {
        let c = load("[ros]\npose_topic = \"\"\nfixed_pose = { position_m = [5, 0, 0], angles_deg = [0, 1, 0] }\n")
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(
            c.ros.pose,
            PoseSource::Fixed {
                position_m: [5.0, 0.0, 0.0],
                ..
            }
        ));
    }
}

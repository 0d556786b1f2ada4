//! The receiving side: every message on the configured topics is recorded first (so a
//! crash loses nothing received), then routed — a pose into the pose buffer, a scan into
//! the one-scan mailbox of the mapping worker. Zenoh's callbacks, the replay of a
//! recording and the twin all deliver here, so they share one code path.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use cutmap_io::ros2::{decode_odometry, decode_pose_stamped, LogPosition, MsgType, Recorder};

use crate::mailbox::Mailbox;
use crate::poses::{Pose, PoseHub};
use crate::retention::PoseFiles;

/// A scan as received: its place in the recording, its bytes, when it arrived.
#[derive(Clone, Debug)]
pub struct ScanMsg {
    /// Where the recorder put it.
    pub log: LogPosition,
    /// The CDR-encoded PointCloud2.
    pub payload: Vec<u8>,
    /// When it arrived.
    pub at: Instant,
}

/// A message as a source delivers it.
#[derive(Clone, Debug)]
pub struct Received {
    /// ROS 2 topic, with its leading '/'.
    pub topic: String,
    /// Its type (the source checked the key's type name and hash).
    pub ty: MsgType,
    /// Receive (or recorded) time, ns since 1970.
    pub log_time_ns: u64,
    /// The CDR payload.
    pub payload: Vec<u8>,
}

/// Counters the receiving side keeps (atomics: Zenoh calls from its own threads).
#[derive(Default, Debug)]
pub struct IntakeCounters {
    /// PointCloud2 messages received.
    pub scans: AtomicU64,
    /// Pose messages received.
    pub poses: AtomicU64,
    /// Messages refused on arrival.
    pub refused: AtomicU64,
}

/// Where and how the recording is written.
#[derive(Clone, Debug)]
pub struct LogSpec {
    /// The folder.
    pub dir: std::path::PathBuf,
    /// File names `<prefix>-NNNNNN.mcap`.
    pub prefix: &'static str,
    /// A new file past this size, bytes.
    pub rotate_bytes: u64,
    /// Files are numbered at least this (after the snapshot's last).
    pub first_file: u64,
}

impl LogSpec {
    /// A recorder numbering its first file at least `first_file` and at least `after`.
    fn open(&self, after: u64) -> Result<Recorder, cutmap_io::IoError> {
        Recorder::open_from(
            &self.dir,
            self.prefix,
            self.rotate_bytes,
            self.first_file.max(after),
        )
    }
}

/// What the receiving side needs.
pub struct Intake {
    recorder: Mutex<Recorder>,
    log: LogSpec,
    poses: Arc<PoseHub>,
    scans: Arc<Mailbox<ScanMsg>>,
    cloud_topic: String,
    pose: Option<(String, MsgType)>,
    /// Which recording file holds which poses (for the retention).
    pose_files: Arc<PoseFiles>,
    /// The counters.
    pub counters: IntakeCounters,
}

impl Intake {
    /// An intake recording into a [`Recorder`] as `log` says, for the cloud topic and the
    /// pose topic.
    pub fn new(
        log: LogSpec,
        poses: Arc<PoseHub>,
        scans: Arc<Mailbox<ScanMsg>>,
        cloud_topic: String,
        pose: Option<(String, MsgType)>,
        pose_files: Arc<PoseFiles>,
    ) -> anyhow::Result<Intake> {
        let recorder = log.open(0)?;
        Ok(Intake {
            recorder: Mutex::new(recorder),
            log,
            poses,
            scans,
            cloud_topic,
            pose,
            pose_files,
            counters: IntakeCounters::default(),
        })
    }

    /// Counts and logs a message refused before it was recorded (wrong key or type hash).
    pub fn refuse(&self, what: &str, why: &str) {
        self.counters.refused.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(target: "cutmap::live", "{what}: refused: {why}");
    }

    /// Records a message and routes it.
    pub fn receive(&self, m: Received) {
        let at = Instant::now();
        let is_scan = m.topic == self.cloud_topic && m.ty == MsgType::PointCloud2;
        let is_pose = self
            .pose
            .as_ref()
            .is_some_and(|(t, ty)| *t == m.topic && *ty == m.ty);
        if !is_scan && !is_pose {
            self.refuse(
                &m.topic,
                &format!(
                    "{} is not a topic cutmap live reads (cloud {}, pose {:?})",
                    m.ty.ros_name(),
                    self.cloud_topic,
                    self.pose
                ),
            );
            return;
        }
        let pos = {
            let mut r = self.recorder.lock().unwrap_or_else(|e| e.into_inner());
            r.append(&m.topic, m.ty, m.log_time_ns, m.log_time_ns, &m.payload)
        };
        let pos = match pos {
            Ok(p) => p,
            Err(e) => {
                // Not recorded means not crash-safe: the message is kept out (counted), and
                // the recording starts a new file, so that positions stay what a reader counts.
                self.refuse(
                    &m.topic,
                    &format!("cannot record it ({e}): kept out of the map"),
                );
                let mut r = self.recorder.lock().unwrap_or_else(|e| e.into_inner());
                // After the failed recorder's numbers, even if the folder was emptied
                // meanwhile: a later position under an earlier name would be taken by
                // recovery for one already in the snapshot.
                match self.log.open(r.next_number()) {
                    Ok(fresh) => *r = fresh,
                    Err(e) => {
                        tracing::error!(target: "cutmap::live", "cannot start a new recording file: {e}")
                    }
                }
                return;
            }
        };
        if is_scan {
            self.counters.scans.fetch_add(1, Ordering::Relaxed);
            self.scans.put(ScanMsg {
                log: pos,
                payload: m.payload,
                at,
            });
        } else {
            self.counters.poses.fetch_add(1, Ordering::Relaxed);
            match route_pose(&self.poses, m.ty, &m.payload) {
                Ok(stamp) => {
                    if let Some(f) = pos.file_number() {
                        self.pose_files.note(f, stamp);
                    }
                }
                Err(why) => self.refuse(&m.topic, &why),
            }
        }
    }

    /// fsyncs the recording (before a snapshot names its positions).
    pub fn sync(&self) -> anyhow::Result<()> {
        let mut r = self.recorder.lock().unwrap_or_else(|e| e.into_inner());
        r.sync()?;
        Ok(())
    }

    /// Closes the recording (footer written).
    pub fn finish(self) -> anyhow::Result<()> {
        let r = self
            .recorder
            .into_inner()
            .unwrap_or_else(|e| e.into_inner());
        r.finish()?;
        Ok(())
    }
}

/// Decodes a pose message into the buffer; its header stamp, ns.
pub fn route_pose(hub: &PoseHub, ty: MsgType, payload: &[u8]) -> Result<i64, String> {
    let msg = match ty {
        MsgType::PoseStamped => decode_pose_stamped(payload),
        MsgType::Odometry => decode_odometry(payload),
        MsgType::PointCloud2 => return Err("a PointCloud2 on the pose topic".into()),
    }
    .map_err(|e| format!("{}: {e}", ty.ros_name()))?;
    let pose = Pose::from_message(msg.position_m, msg.orientation_xyzw)
        .map_err(|e| format!("{}: {e}", ty.ros_name()))?;
    if let Some(back) = hub.insert(msg.stamp.as_ns(), pose) {
        tracing::warn!(target: "cutmap::live", "pose stamp jumped back by {:.3} s: the clock was reset; earlier poses dropped", back as f64 * 1e-9);
    }
    Ok(msg.stamp.as_ns())
}

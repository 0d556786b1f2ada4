//! Crash recovery: after a stop of any kind, the map is the snapshot plus every scan the
//! recording holds after the snapshot's last one, mapped in recording order with the poses
//! the recording holds — the same intake decisions and the same pose matching as live,
//! with "the pose after the scan" taken from the recording instead of waited for.

use std::collections::VecDeque;
use std::path::Path;

use anyhow::Result;

use cutmap_io::ros2::{decode_point_cloud2, read_log, LogPosition, MsgType, Recorder};

use crate::config::PoseSource;
use crate::intake::route_pose;
use crate::intake::ScanMsg;
use crate::poses::{PoseHub, PoseMatch};
use crate::service::{Decoded, LiveMap, LOG_PREFIX};

/// Scans decoded but waiting for the pose after them: more than this, and the oldest is
/// matched with what there is (a pose stream that stopped must not hold every scan).
const MAX_PENDING: usize = 4;

/// What recovery did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Recovered {
    /// Recording files read.
    pub files: usize,
    /// Scans mapped (or refused) again.
    pub scans: u64,
    /// Scans already in the snapshot, passed over.
    pub in_snapshot: u64,
}

/// Maps every scan of the recording in `log_dir` that the map does not hold yet.
pub fn recover(live: &mut LiveMap, log_dir: &Path) -> Result<Recovered> {
    let mut out = Recovered::default();
    if !log_dir.exists() {
        return Ok(out);
    }
    let after = live.last_mapped_position();
    let hub = PoseHub::default();
    let cfg = live.config().clone();
    let pose_topic = match &cfg.ros.pose {
        PoseSource::Topic { topic, ty } => Some((topic.clone(), *ty)),
        PoseSource::Fixed { .. } | PoseSource::List(_) => None,
    };
    let gap = cfg.ros.max_pose_gap_ns;
    let mut pending: VecDeque<Decoded> = VecDeque::new();
    let map_one = |live: &mut LiveMap, d: Decoded, hub: &PoseHub| {
        live.map_scan(d, &|t| hub.now_at(t, gap), true);
    };
    for file in Recorder::files(log_dir, LOG_PREFIX)? {
        out.files += 1;
        let name = file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut index = 0u64;
        let end = read_log(&file, &mut |m| {
            let pos = LogPosition {
                file: name.clone(),
                index,
            };
            index += 1;
            let ty = MsgType::from_ros_name(&m.schema_name);
            if ty.is_some()
                && pose_topic
                    .as_ref()
                    .is_some_and(|(t, pty)| *t == m.topic && Some(*pty) == ty)
            {
                if let Some(ty) = ty {
                    // A bad pose was refused live too; here it is only passed over.
                    if let (Ok(stamp), Some(f)) = (route_pose(&hub, ty, &m.data), pos.file_number())
                    {
                        live.pose_files().note(f, stamp);
                    }
                }
                while let Some(front) = pending.front() {
                    if hub.peek(front.stamp_ns(), gap) == PoseMatch::Wait {
                        break;
                    }
                    if let Some(d) = pending.pop_front() {
                        map_one(live, d, &hub);
                    }
                }
            } else if ty == Some(MsgType::PointCloud2) && m.topic == cfg.ros.cloud_topic {
                if after
                    .as_ref()
                    .is_some_and(|a| pos.order_key() <= a.order_key())
                {
                    out.in_snapshot += 1;
                    if after.as_ref() == Some(&pos) {
                        // The snapshot's last scan: its stamp is what the next must follow
                        // (the clock-jump check goes on where the stopped run left it).
                        if let Ok(c) =
                            decode_point_cloud2(&m.data, live.config().state.max_points_per_scan)
                        {
                            live.follow_stamp(c.stamp.as_ns());
                        }
                    }
                    return Ok(());
                }
                out.scans += 1;
                let msg = ScanMsg {
                    log: pos,
                    payload: m.data,
                    at: std::time::Instant::now(),
                };
                if let Some(d) = live.decode(msg, true) {
                    if pose_topic.is_none() {
                        map_one(live, d, &hub);
                    } else {
                        pending.push_back(d);
                    }
                }
                while pending.len() > MAX_PENDING {
                    if let Some(d) = pending.pop_front() {
                        map_one(live, d, &hub);
                    }
                }
            }
            Ok(())
        });
        // A damaged record inside a file ends that file, not the start-up.
        let end = match end {
            Ok(e) => e,
            Err(e) => {
                tracing::error!(target: "cutmap::live", "{}: a damaged record: {e}; the scans after it in this file are not recovered", file.display());
                continue;
            }
        };
        if let Some(at) = end.cut_short_at {
            tracing::warn!(target: "cutmap::live", "{}: cut short at byte {at} (the process was stopped while writing): recovered the messages before it", file.display());
        }
    }
    while let Some(d) = pending.pop_front() {
        map_one(live, d, &hub);
    }
    Ok(out)
}

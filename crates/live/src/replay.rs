//! `cutmap live --replay FILE.mcap`: a recording of the same topics played through the
//! same intake as the live subscription — at the recorded rate, `--speed N` times it, or
//! as fast as the map takes the scans (then no scan is skipped).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use cutmap_io::ros2::{read_log, MsgType};

use crate::intake::ScanMsg;
use crate::intake::{Intake, Received};
use crate::mailbox::Mailbox;

/// How fast to replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace {
    /// `speed` × the recorded rate.
    Rate(f64),
    /// Each scan as soon as the previous one has been taken.
    AsFast,
}

/// What a replay delivered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Replayed {
    /// Messages given to the intake.
    pub messages: u64,
    /// Messages on other topics or schemas (not ours), passed over.
    pub other: u64,
}

/// Plays `path` into `intake` — a recording, or a state folder's `log/` folder of
/// rotated recordings (in order) — stopping early when `stop()` says so.
pub fn replay(
    path: &Path,
    intake: &Intake,
    mailbox: &Mailbox<ScanMsg>,
    pace: Pace,
    stop: &dyn Fn() -> bool,
) -> Result<Replayed> {
    if !path.is_dir() {
        return replay_file(path, intake, mailbox, pace, stop);
    }
    let files = cutmap_io::ros2::Recorder::files(path, crate::service::LOG_PREFIX)?;
    if files.is_empty() {
        anyhow::bail!(
            "{}: no recording in this folder (expected {}-NNNNNN.mcap files)",
            path.display(),
            crate::service::LOG_PREFIX
        );
    }
    let mut out = Replayed::default();
    for f in files {
        let r = replay_file(&f, intake, mailbox, pace, stop)?;
        out.messages += r.messages;
        out.other += r.other;
    }
    Ok(out)
}

fn replay_file(
    path: &Path,
    intake: &Intake,
    mailbox: &Mailbox<ScanMsg>,
    pace: Pace,
    stop: &dyn Fn() -> bool,
) -> Result<Replayed> {
    let mut out = Replayed::default();
    let mut start: Option<(u64, Instant)> = None;
    let end = read_log(path, &mut |m| {
        if stop() {
            return Ok(());
        }
        let Some(ty) = MsgType::from_ros_name(&m.schema_name) else {
            out.other += 1;
            return Ok(());
        };
        if m.message_encoding != "cdr" {
            out.other += 1;
            return Ok(());
        }
        if let Pace::Rate(speed) = pace {
            let (t0, w0) = *start.get_or_insert((m.log_time_ns, Instant::now()));
            let after =
                Duration::try_from_secs_f64(m.log_time_ns.saturating_sub(t0) as f64 * 1e-9 / speed)
                    .unwrap_or(Duration::MAX);
            let due = w0.checked_add(after);
            // Sleep in short slices: a stop (or a wild log time) must not hold the replay.
            while let Some(wait) = due.and_then(|d| d.checked_duration_since(Instant::now())) {
                if stop() {
                    return Ok(());
                }
                std::thread::sleep(wait.min(Duration::from_millis(100)));
            }
        }
        let scan = ty == MsgType::PointCloud2;
        intake.receive(Received {
            topic: m.topic,
            ty,
            log_time_ns: m.log_time_ns,
            payload: m.data,
        });
        out.messages += 1;
        if scan && pace == Pace::AsFast {
            mailbox.wait_taken();
        }
        Ok(())
    })
    .with_context(|| format!("replaying {}", path.display()))?;
    if let Some(at) = end.cut_short_at {
        tracing::warn!(target: "cutmap::live", "{}: the recording ends at byte {at} before its footer (a recorder that was killed): replayed what it holds", path.display());
    }
    Ok(out)
}

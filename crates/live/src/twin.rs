//! `cutmap live --twin`: the digital twin as the publisher. The twin (the paper's rig, or
//! a 16–128 beam lidar, on the advancing machine) scans its as-built roadway; each scan
//! goes out as a ROS 2 `PointCloud2` and its measured pose as a `PoseStamped` with the same
//! stamp, over a Zenoh session of its own connected to the live process's endpoint on
//! loopback — the path a real lidar driver's messages take. `cutmap simulate --mcap`
//! writes the same messages into a recording ([`twin_messages`], in the twin's crate).

use std::path::Path;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use zenoh::Wait;

use cutmap_io::ros2::{data_key, MsgType};
pub use cutmap_sim::ros2::{twin_messages, TWIN_EPOCH_NS};
use cutmap_sim::{MultiBeamLidar, Scanner, Scenario};

use crate::config::ZenohSettings;

/// Which lidar the twin carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TwinLidar {
    /// The paper's two-axis rig (46,104 points a scan).
    PaperRig,
    /// A spinning unit with this many beams (16, 32, 64, 128).
    Beams(u32),
}

/// The twin's scenario: the paper's roadway and machine, `scans` stops one metre apart.
pub fn scenario(lidar: TwinLidar, scans: usize, from_m: Option<f64>) -> Result<Scenario> {
    let mut s = Scenario::paper_rig()?;
    if let Some(c) = from_m {
        s.advance.start_chainage_m = c;
    }
    if let TwinLidar::Beams(n) = lidar {
        s.scanner = Scanner::MultiBeam(MultiBeamLidar::with_beams(n)?);
    }
    s.advance.scans = scans;
    Ok(s)
}

/// Writes the twin's design and machine files into `dir` (what `live` then loads), the
/// design placed in the mine at `placement` (opening point, azimuth in degrees) if given.
pub fn write_files(
    s: &Scenario,
    dir: &Path,
    placement: Option<([f64; 3], f64)>,
) -> Result<(std::path::PathBuf, std::path::PathBuf)> {
    let machine = cutmap_core::plan::MachineModel::ebz_class_example();
    let d = dir.join("twin-design.toml");
    let m = dir.join("twin-machine.toml");
    let mut design = cutmap_sim::files::design_toml(s).map_err(|e| anyhow!(e))?;
    if let Some((o, az)) = placement {
        design.push_str(&format!(
            "\n[placement]\norigin_m = [{:?}, {:?}, {:?}]\nazimuth_deg = {az:?}\n",
            o[0], o[1], o[2]
        ));
    }
    let mach = cutmap_sim::files::machine_toml(s, &machine).map_err(|e| anyhow!(e))?;
    cutmap_io::report::write_atomic(&d, design.as_bytes())?;
    cutmap_io::report::write_atomic(&m, mach.as_bytes())?;
    Ok((d, m))
}

/// Publishes the messages over a Zenoh session connected to `live_endpoints`, one scan
/// every `period` of wall time, presenting `credentials` (the machine's own: the twin
/// stands in for its lidar) to a machine that checks. Returns the scans published.
pub fn publish(
    messages: &[(String, MsgType, i64, Vec<u8>)],
    domain: u32,
    live_endpoints: &[String],
    credentials: Option<(String, String)>,
    period: Duration,
    stop: &dyn Fn() -> bool,
) -> Result<usize> {
    let z = ZenohSettings {
        mode: "peer".into(),
        listen: Vec::new(),
        connect: live_endpoints.to_vec(),
        multicast_scouting: false,
        auth: crate::config::ZenohAuth {
            credentials,
            users_file: None,
        },
    };
    let session = crate::zenoh_source::open_session(&z).context("the twin's Zenoh session")?;
    // Let the session reach the live process's subscriber before the first message.
    std::thread::sleep(Duration::from_millis(500));
    let mut published = 0;
    for (topic, ty, _, bytes) in messages {
        if stop() {
            break;
        }
        let key = data_key(domain, topic, *ty);
        session
            .put(&key, bytes.clone())
            // Reliable, as a ROS 2 driver with a reliable QoS publishes: block, never drop.
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("the twin cannot publish on {key}: {e}"))?;
        if *ty == MsgType::PointCloud2 {
            published += 1;
            tracing::info!(target: "cutmap::twin", "published scan {published} ({} bytes) on {key}", bytes.len());
            // The period in short steps: a stop does not wait for a long period's end.
            let until = std::time::Instant::now() + period;
            while !stop() {
                let left = until.saturating_duration_since(std::time::Instant::now());
                if left.is_zero() {
                    break;
                }
                std::thread::sleep(left.min(Duration::from_millis(100)));
            }
        }
    }
    let _ = session.close().wait();
    Ok(published)
}

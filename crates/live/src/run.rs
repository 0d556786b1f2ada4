//! One `cutmap live` process from start to stop: lock the state folder, open the map and
//! recover it from the recording, start the source (Zenoh, a replay, the twin), map scans
//! until told to stop, snapshot and close the recording.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};

use crate::config::{LiveConfig, PoseSource};
use crate::intake::ScanMsg;
use crate::intake::{Intake, LogSpec};
use crate::mailbox::{Mailbox, Taken};
use crate::poses::PoseHub;
use crate::recover::recover;
use crate::replay::{replay, Pace};
use crate::service::{lock_state, LiveMap, LOG_PREFIX};
use crate::twin::TwinLidar;

/// Where scans come from.
#[derive(Clone, Debug)]
pub enum Source {
    /// The Zenoh subscription of the configuration.
    Zenoh,
    /// A recording, at a pace.
    Replay(PathBuf, Pace),
    /// Nothing: recover the map from the recording, snapshot it, stop.
    RecoverOnly,
    /// The twin publishing over Zenoh on loopback, into the Zenoh subscription.
    Twin {
        /// Its lidar.
        lidar: TwinLidar,
        /// Scans (stops one metre apart).
        scans: usize,
        /// The first stop's chainage, m (the twin's own: 5 m).
        from_m: Option<f64>,
        /// Wall time between scans.
        period: Duration,
        /// Where the twin's roadway lies in the mine: the opening point (m) and the
        /// azimuth of its X axis (°), its design's `[placement]`; none: not placed.
        placement: Option<([f64; 3], f64)>,
    },
}

/// Everything a run needs.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Design file (None with the twin: its own).
    pub design: Option<PathBuf>,
    /// Machine file (None with the twin: its own).
    pub machine: Option<PathBuf>,
    /// `--state DIR`.
    pub state: PathBuf,
    /// `live.toml`'s content.
    pub config: LiveConfig,
    /// The source.
    pub source: Source,
    /// Stop after this long without a scan.
    pub exit_when_idle: Option<Duration>,
    /// Stop after this many scans handled.
    pub exit_after_scans: Option<u64>,
    /// The operator's page.
    pub page: Option<PageOptions>,
    /// The controller's OPC UA interface.
    pub opcua: Option<OpcuaOptions>,
}

/// `--opcua ADDR --users FILE`.
#[derive(Clone, Debug)]
pub struct OpcuaOptions {
    /// Where the server listens.
    pub addr: std::net::SocketAddr,
    /// Who may log in.
    pub users: cutmap_page::Users,
    /// What anonymous sessions may do.
    pub anonymous: cutmap_opcua::Anonymous,
    /// A heartbeat unchanged for this long withdraws a released plan.
    pub heartbeat_timeout: Duration,
}

/// `--http ADDR --users FILE`.
#[derive(Clone, Debug)]
pub struct PageOptions {
    /// Where the page listens.
    pub addr: std::net::SocketAddr,
    /// Who may log in.
    pub users: cutmap_page::Users,
    /// TLS (`--tls-cert`, `--tls-key`), if given.
    pub tls: Option<Arc<cutmap_page::rustls::ServerConfig>>,
}

/// What a run did.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunSummary {
    /// Scans recovered from the recording at start.
    pub recovered: u64,
    /// Scans handled after start.
    pub handled: u64,
}

/// Runs until the source ends (a replay), a stop condition holds, or SIGINT/SIGTERM.
pub fn run(opts: RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
    let _lock = lock_state(&opts.state)?;
    let cfg = opts.config.clone();
    let (design, machine) = match (&opts.design, &opts.machine, &opts.source) {
        (Some(d), Some(m), _) => (d.clone(), m.clone()),
        (
            None,
            None,
            Source::Twin {
                lidar,
                scans,
                from_m,
                placement,
                ..
            },
        ) => crate::twin::write_files(
            &crate::twin::scenario(*lidar, *scans, *from_m)?,
            &opts.state,
            *placement,
        )?,
        _ => {
            bail!("give --design DESIGN.toml and --machine MACHINE.toml (only --twin has its own)")
        }
    };
    if let Source::Replay(p, _) = &opts.source {
        let own = opts.state.join("log");
        if let (Ok(p), Ok(own)) = (p.canonicalize(), own.canonicalize()) {
            if p.starts_with(&own) {
                bail!(
                    "--replay {}: this is the state folder's own recording, which the map already holds \
                     (it is recovered at start); replay it into another --state",
                    p.display()
                );
            }
        }
    }
    let source_name = match &opts.source {
        Source::Zenoh => format!(
            "zenoh {} listen {:?} connect {:?}",
            cfg.zenoh.mode, cfg.zenoh.listen, cfg.zenoh.connect
        ),
        Source::Replay(p, pace) => format!("replay {} ({pace:?})", p.display()),
        Source::RecoverOnly => "the recording only (--recover-only)".into(),
        Source::Twin { lidar, scans, .. } => format!(
            "twin {lidar:?}, {scans} scans, over zenoh {:?}",
            cfg.zenoh.listen
        ),
    };
    let mut live = LiveMap::open(&design, &machine, &opts.state, cfg.clone(), source_name)?;
    let log_dir = live.paths().log_dir();
    let rec = recover(&mut live, &log_dir)?;
    if rec.scans > 0 {
        live.counters_mut().scans_recovered = rec.scans;
        tracing::info!(target: "cutmap::live", "recovered {} scans from the recording ({} already in the snapshot)", rec.scans, rec.in_snapshot);
        live.snapshot()?;
    }
    if matches!(opts.source, Source::RecoverOnly) {
        live.snapshot()?;
        live.finish_plans();
        live.flush_state();
        return Ok(RunSummary {
            recovered: rec.scans,
            handled: 0,
        });
    }
    let hub = Arc::new(PoseHub::default());
    let mailbox = Arc::new(Mailbox::<ScanMsg>::default());
    if let Some(p) = live.planner() {
        // A plan made wakes the worker to put it in the state.
        let m = mailbox.clone();
        p.on_done(move || m.nudge());
    }
    // The operator's page: before the source, so a taken port stops the start.
    let _page = match &opts.page {
        Some(po) => {
            let release = live.release();
            let m = mailbox.clone();
            release.on_change(move || m.nudge());
            if !po.addr.ip().is_loopback() && po.tls.is_none() {
                tracing::warn!(target: "cutmap::page", "--http {}: not a loopback address, and the page has no certificate (--tls-cert, --tls-key): passwords and sessions cross the network in clear text", po.addr);
            }
            let board = live.attach_board();
            Some(cutmap_page::Page::start(
                po.addr,
                po.users.clone(),
                po.tls.clone(),
                board,
                release,
            )?)
        }
        None => None,
    };
    // The controller's interface: before the source, like the page.
    let _opcua = match &opts.opcua {
        Some(o) => {
            let release = live.release();
            let m = mailbox.clone();
            release.on_change(move || m.nudge());
            let pki = opts.state.join("opcua");
            tracing::info!(target: "cutmap::opcua", "a controller's certificate is trusted once it is in {}/trusted (an unknown one is put in {}/rejected)", pki.display(), pki.display());
            let link = live.controller_link();
            let c = Arc::new(cutmap_opcua::Controller::start(
                cutmap_opcua::Options {
                    addr: o.addr,
                    pki_dir: pki,
                    users: o.users.clone(),
                    anonymous: o.anonymous,
                    heartbeat_timeout: o.heartbeat_timeout,
                },
                link.clone(),
            )?);
            live.attach_controller(c.clone(), link.clone());
            Some((c, link))
        }
        None => None,
    };
    let pose_topic = match &cfg.ros.pose {
        PoseSource::Topic { topic, ty } => Some((topic.clone(), *ty)),
        PoseSource::Fixed { .. } | PoseSource::List(_) => None,
    };
    let intake = Arc::new(Intake::new(
        LogSpec {
            dir: live.paths().log_dir(),
            prefix: LOG_PREFIX,
            rotate_bytes: cfg.state.log_rotate_bytes,
            // Numbered after the snapshot's last scan's file even if the recording was
            // deleted: recovery takes every position after that one as new.
            first_file: live
                .last_mapped_position()
                .and_then(|p| p.file_number())
                .map_or(1, |n| n.saturating_add(1)),
        },
        hub.clone(),
        mailbox.clone(),
        cfg.ros.cloud_topic.clone(),
        pose_topic,
        live.pose_files(),
    )?);

    // The controller's poses (if the configuration reads a PoseStamped topic) go in as
    // that topic's messages: recorded and matched like a driver's.
    if let (
        Some((_, link)),
        PoseSource::Topic {
            topic,
            ty: cutmap_io::ros2::MsgType::PoseStamped,
        },
    ) = (&_opcua, &cfg.ros.pose)
    {
        link.take_poses_into(intake.clone(), topic.clone());
    }

    // The Zenoh session: the live source's, and what the machine publishes (`[publish]`)
    // — a replay that publishes opens one too.
    let session = match (&opts.source, &cfg.publish) {
        (Source::Zenoh | Source::Twin { .. }, _) | (Source::Replay(..), Some(_)) => {
            Some(crate::zenoh_source::open_session(&cfg.zenoh)?)
        }
        _ => None,
    };
    let _publishing = match (&session, live.outbox_mut()) {
        (Some(s), Some(o)) => Some(crate::publish::attach(s, o, opts.state.clone())?),
        _ => None,
    };
    // The cells of a chainage range on request (`…/cells?from=A;to=B`), answered by this
    // thread between scans.
    let _cells = match (&session, live.outbox_mut().map(|o| o.origin().clone())) {
        (Some(s), Some(origin)) => {
            let (q, desk) = crate::cells_out::declare(s, &origin)?;
            live.attach_cells(desk);
            Some(q)
        }
        _ => None,
    };
    let _mqtt = match (
        cfg.publish.as_ref().and_then(|p| p.mqtt.as_ref()),
        live.outbox_mut(),
    ) {
        (Some(m), Some(o)) => Some(crate::mqtt::attach(m, o)?),
        _ => None,
    };

    // The source.
    let mut zenoh = None;
    let mut feeder = None;
    match &opts.source {
        Source::Replay(path, pace) => {
            let (path, pace) = (path.clone(), *pace);
            let (intake, mailbox, stop) = (intake.clone(), mailbox.clone(), stop.clone());
            feeder = Some(std::thread::spawn(move || {
                let r = replay(&path, &intake, &mailbox, pace, &|| {
                    stop.load(Ordering::Relaxed)
                });
                mailbox.close();
                r.map(|_| ())
            }));
        }
        Source::RecoverOnly => {}
        Source::Zenoh | Source::Twin { .. } => {
            let Some(session) = session.clone() else {
                bail!("the Zenoh session is opened for a Zenoh source")
            };
            let subs = crate::zenoh_source::subscribe(&session, &cfg, intake.clone())?;
            zenoh = Some((session, subs));
            if let Source::Twin {
                lidar,
                scans,
                period,
                from_m,
                ..
            } = &opts.source
            {
                let run = crate::twin::scenario(*lidar, *scans, *from_m)?.run()?;
                let (cloud, pose) = match &cfg.ros.pose {
                    PoseSource::Topic { topic, .. } => (cfg.ros.cloud_topic.clone(), topic.clone()),
                    PoseSource::Fixed { .. } | PoseSource::List(_) => {
                        bail!("--twin publishes its poses: the configuration needs a pose_topic")
                    }
                };
                let msgs = crate::twin::twin_messages(&run, *period, &cloud, &pose);
                let (domain, eps, credentials, period, stop) = (
                    cfg.ros.domain,
                    cfg.zenoh.listen.clone(),
                    cfg.zenoh.auth.credentials.clone(),
                    *period,
                    stop.clone(),
                );
                feeder = Some(std::thread::spawn(move || {
                    crate::twin::publish(&msgs, domain, &eps, credentials, period, &|| {
                        stop.load(Ordering::Relaxed)
                    })
                    .map(|_| ())
                }));
            }
        }
    }

    // The worker: this thread.
    let mut summary = RunSummary {
        recovered: rec.scans,
        handled: 0,
    };
    let mut last_activity = Instant::now();
    let pose_wait = live.pose_wait();
    let gap = live.max_pose_gap_ns();
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let taken = mailbox.take(Duration::from_millis(100));
        sync_counters(&mut live, &intake, &mailbox);
        live.collect_plan();
        live.collect_release();
        live.collect_plan_request();
        live.answer_cells();
        match taken {
            Taken::Item(msg) => {
                last_activity = Instant::now();
                if let Some(d) = live.decode(msg, false) {
                    live.map_scan(d, &|t| hub.wait_for(t, gap, pose_wait), false);
                }
                summary.handled += 1;
                live.maybe_snapshot(&mut || intake.sync())?;
                if opts.exit_after_scans.is_some_and(|n| summary.handled >= n) {
                    break;
                }
            }
            Taken::Timeout => {
                live.maybe_snapshot(&mut || intake.sync())?;
                // A replay that ended without closing the mailbox (its thread failed).
                if matches!(opts.source, Source::Replay(..))
                    && feeder.as_ref().is_some_and(|f| f.is_finished())
                {
                    break;
                }
                if opts
                    .exit_when_idle
                    .is_some_and(|idle| last_activity.elapsed() >= idle)
                {
                    tracing::info!(target: "cutmap::live", "no scan for {:.1} s: stopping", last_activity.elapsed().as_secs_f64());
                    break;
                }
            }
            Taken::Closed => break,
        }
    }
    stop.store(true, Ordering::Relaxed);
    // A fast replay waits for its scan to be taken: closing releases it.
    mailbox.close();
    if let Some(f) = feeder {
        match f.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                tracing::error!(target: "cutmap::live", "the source stopped: {}", cutmap_io::error_text(e.as_ref()))
            }
            Err(_) => tracing::error!(target: "cutmap::live", "the source thread panicked"),
        }
    }
    drop(zenoh);
    // The plan the last scan started is waited for while the message set is still
    // attached, so its message goes out on Zenoh and MQTT, not to the outbox alone.
    live.finish_plans();
    live.publish_surface();
    live.flush_state();
    drop(_cells);
    drop(_publishing);
    drop(_mqtt);
    drop(session);
    sync_counters(&mut live, &intake, &mailbox);
    intake.sync()?;
    live.snapshot()?;
    live.flush_state();
    match Arc::try_unwrap(intake) {
        Ok(i) => i.finish()?,
        Err(_) => {
            tracing::warn!(target: "cutmap::live", "the recording is still shared at exit: synced, footer not written")
        }
    }
    Ok(summary)
}

fn sync_counters(live: &mut LiveMap, intake: &Intake, mailbox: &Mailbox<ScanMsg>) {
    let c = live.counters_mut();
    c.scans_received = intake.counters.scans.load(Ordering::Relaxed);
    c.poses_received = intake.counters.poses.load(Ordering::Relaxed);
    c.messages_refused = intake.counters.refused.load(Ordering::Relaxed);
    c.scans_skipped = mailbox.replaced();
}

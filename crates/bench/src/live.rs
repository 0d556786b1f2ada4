//! `cutmap-bench live`: the live loop's latency over the real Zenoh transport on
//! loopback. The twin's scans (the paper's rig, 46,104 points, or a 128-beam lidar, about
//! 230 k) are published at a fixed rate, each with a pose of the same stamp, to a
//! `cutmap live` run (the library's `run`, mapping on one thread) in this process; every
//! scan's latency — received → state written (classification and window report),
//! received → plan written (on the planning thread), and published → state written —
//! comes from the run's own `events.jsonl` and `plans.jsonl`. Reports p50/p99,
//! scans skipped (back-pressure) and the slope of the resident memory after the first
//! minute.
//!
//! ```sh
//! cargo run --release -p cutmap-bench -- live --lidar paper --seconds 60
//! cargo run --release -p cutmap-bench -- live --lidar 128 --seconds 600   # the 10-minute floor
//! ```

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use zenoh::Wait;

use cutmap_io::ros2::{data_key, encode_point_cloud2, MsgType, Stamp};
use cutmap_live::config::LiveConfig;
use cutmap_live::run::{run, RunOptions, Source};
use cutmap_live::twin::{self, TwinLidar};

/// `cutmap-bench live` flags.
#[derive(Parser, Debug)]
#[command(name = "cutmap-bench live")]
struct LiveArgs {
    /// The twin's lidar: paper (46 k points a scan) or 16, 32, 64, 128 beams.
    #[arg(long, default_value = "paper")]
    lidar: String,
    /// Seconds of publishing.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Scans a second.
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
    /// Leave the re-plan out of the loop (map, classify and report only).
    #[arg(long)]
    no_plan: bool,
    /// Keep the operator's page open: logged in, subscribed to the state events, fetching
    /// the changed map after each (what publishing to the page adds).
    #[arg(long)]
    page: bool,
    /// Serve the controller's OPC UA interface (anonymous read-only) with a client
    /// subscribed to every output (Python asyncua from `target/py-opcua`, installed from
    /// PyPI on first use): what publishing to OPC UA adds.
    #[arg(long)]
    opcua: bool,
    /// Publish to the mine (`[publish]`, docs/messages.md): every scan's summary and section
    /// update appended to the outbox and put over the Zenoh session, with a subscriber of
    /// them here: what telling the mine adds.
    #[arg(long)]
    publish: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// A loopback address with a port nothing listens on now.
fn free_loopback() -> Result<std::net::SocketAddr> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?)
}

fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// Runs the live benchmark with `args` (everything after `live`).
pub fn main(args: Vec<String>) -> Result<()> {
    let a = LiveArgs::parse_from(std::iter::once("cutmap-bench live".to_string()).chain(args));
    let lidar = match a.lidar.as_str() {
        "paper" => TwinLidar::PaperRig,
        n => TwinLidar::Beams(
            n.parse()
                .map_err(|_| anyhow!("--lidar {n}: expected paper, 16, 32, 64 or 128"))?,
        ),
    };
    if !(a.rate_hz > 0.0 && a.seconds > 0.0) {
        bail!("--rate-hz and --seconds must be positive");
    }
    let dir = PathBuf::from("target/bench").join(format!("live-{}", a.lidar));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let sc = twin::scenario(lidar, 3, None)?;
    let (design, machine) = twin::write_files(&sc, &dir, None)?;
    let sim = sc.run()?;
    let clouds: Vec<Vec<[f32; 3]>> = sim
        .scans
        .iter()
        .map(|s| {
            s.cloud
                .as_slice()
                .iter()
                .map(|p| p.map(|c| c as f32))
                .collect()
        })
        .collect();
    let points = clouds.iter().map(Vec::len).sum::<usize>() / clouds.len();
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let cfg_path = dir.join("live.toml");
    std::fs::write(
        &cfg_path,
        format!(
            "[zenoh]\nlisten = [\"{endpoint}\"]\n[state]\nsnapshot_every_scans = 100\nsnapshot_every_s = 60\n[plan]\nenabled = {}\n{}",
            !a.no_plan,
            if a.publish {
                "[publish]\nsite = \"bench\"\nroadway = \"r1\"\nmachine = \"m1\"\n"
            } else {
                ""
            }
        ),
    )?;
    let config = LiveConfig::load(&cfg_path)?;
    let state = dir.join("state");
    let stop = Arc::new(AtomicBool::new(false));
    let opts = RunOptions {
        design: Some(design),
        machine: Some(machine),
        state: state.clone(),
        config: config.clone(),
        source: Source::Zenoh,
        exit_when_idle: None,
        exit_after_scans: None,
        page: None,
        opcua: None,
    };
    let mut opts = opts;
    let page_addr = free_loopback()?;
    // One user for the page's login (the OPC UA client reads anonymously).
    let users = cutmap_page::Users::parse(&format!(
        "[[user]]\nname = \"bench\"\nrole = \"operator\"\npassword = \"{}\"\n",
        cutmap_page::hash_password("bench")?
    ))?;
    if a.page {
        opts.page = Some(cutmap_live::run::PageOptions {
            addr: page_addr,
            users: users.clone(),
            tls: None,
        });
    }
    let opcua_addr = free_loopback()?;
    let mut subscriber = None;
    if a.opcua {
        opts.opcua = Some(cutmap_live::run::OpcuaOptions {
            addr: opcua_addr,
            users: users.clone(),
            anonymous: cutmap_opcua::Anonymous::Read,
            heartbeat_timeout: Duration::from_secs(2),
        });
        subscriber = Some(crate::opcua_watch::start(&format!(
            "opc.tcp://{opcua_addr}/"
        ))?);
    }
    let live_stop = stop.clone();
    let live = std::thread::spawn(move || run(opts, live_stop));
    let watcher = a.page.then(|| {
        let stop = stop.clone();
        std::thread::spawn(move || {
            // The page starts after the map is opened.
            let t0 = Instant::now();
            loop {
                match crate::page_watch::watch(page_addr, "bench", "bench", &stop) {
                    Ok(w) => return Ok(w),
                    Err(e) if t0.elapsed() < Duration::from_secs(20) => {
                        let _ = e;
                        std::thread::sleep(Duration::from_millis(200));
                    }
                    Err(e) => return Err(e),
                }
            }
        })
    });
    // Wait for the subscriber, then publish at the rate.
    std::thread::sleep(Duration::from_millis(1500));
    let session = zenoh::open({
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, k: &str, v: &str| {
            c.insert_json5(k, v).map_err(|e| anyhow!("{k}: {e}"))
        };
        set(&mut c, "mode", "\"peer\"")?;
        set(&mut c, "connect/endpoints", &format!("[\"{endpoint}\"]"))?;
        set(&mut c, "listen/endpoints", "[]")?;
        set(&mut c, "scouting/multicast/enabled", "false")?;
        c
    })
    .wait()
    .map_err(|e| anyhow!("publisher session: {e}"))?;
    // The mine's subscriber of what the machine publishes (`--publish`).
    let told = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let _mine = if a.publish {
        let told = told.clone();
        Some(
            session
                .declare_subscriber(cutmap_messages::Origin::site_messages("bench"))
                .callback(move |_| {
                    told.fetch_add(1, Ordering::Relaxed);
                })
                .wait()
                .map_err(|e| anyhow!("the mine's subscriber: {e}"))?,
        )
    } else {
        None
    };
    std::thread::sleep(Duration::from_millis(500));
    let cloud_key = data_key(0, &config.ros.cloud_topic, MsgType::PointCloud2);
    let pose_key = data_key(0, "/machine/pose", MsgType::PoseStamped);
    let period = Duration::from_secs_f64(1.0 / a.rate_hz);
    let start = Instant::now();
    let mut rss = Vec::new();
    // The worker's time publishing one state to the page and OPC UA, sampled each second.
    let mut publish_ms: Vec<f64> = Vec::new();
    // Its time telling the mine of one scan (`--publish`), sampled each second.
    let mut outbox_ms: Vec<f64> = Vec::new();
    let mut published = 0usize;
    let mut next = Instant::now();
    while start.elapsed().as_secs_f64() < a.seconds {
        let k = published % clouds.len();
        let ns = now_ns();
        let stamp = Stamp::from_ns(ns);
        let pose = cutmap_sim::ros2::pose_message(stamp, &sim.scans[k].measured_pose);
        session
            .put(&pose_key, pose)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        session
            .put(
                &cloud_key,
                encode_point_cloud2(stamp, "lidar", &clouds[k], None),
            )
            // A reliable publisher (a ROS 2 driver with reliable QoS): block, never drop.
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        published += 1;
        if published.is_multiple_of((a.rate_hz.ceil() as usize).max(1)) {
            if let Ok(text) = std::fs::read_to_string(state.join("state.json")) {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                    if let Some(r) = v["rss_kib"].as_u64() {
                        rss.push((start.elapsed().as_secs_f64(), r as f64));
                    }
                    if let Some(p) = v["publish_ms"].as_f64() {
                        publish_ms.push(p);
                    }
                    if let Some(p) = v["outbox_ms"].as_f64().filter(|_| a.publish) {
                        outbox_ms.push(p);
                    }
                }
            }
        }
        next += period;
        if let Some(w) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
    std::thread::sleep(Duration::from_millis(1000));
    stop.store(true, Ordering::Relaxed);
    let _ = session.close().wait();
    live.join()
        .map_err(|_| anyhow!("the live thread panicked"))??;
    let watched = match watcher {
        Some(w) => Some(
            w.join()
                .map_err(|_| anyhow!("the page watcher panicked"))??,
        ),
        None => None,
    };
    let subscribed = subscriber.map(crate::opcua_watch::finish).transpose()?;
    let mut opcua_delay = subscribed
        .as_ref()
        .map(|s| s.scan_delays_ms.clone())
        .unwrap_or_default();
    let mut page_delay = watched
        .as_ref()
        .map(|w| w.delays_ms.clone())
        .unwrap_or_default();

    // The run's events.
    let text = std::fs::read_to_string(state.join("events.jsonl")).context("events.jsonl")?;
    let ev: Vec<serde_json::Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mapped: Vec<&serde_json::Value> = ev.iter().filter(|e| e["outcome"] == "mapped").collect();
    let mut lat: Vec<f64> = mapped
        .iter()
        .filter_map(|e| e["latency_ms"].as_f64())
        .collect();
    let mut map_ms: Vec<f64> = mapped.iter().filter_map(|e| e["map_ms"].as_f64()).collect();
    let mut rp_ms: Vec<f64> = mapped
        .iter()
        .filter_map(|e| e["report_ms"].as_f64())
        .collect();
    // The plans the planning thread made (a line each).
    let plans: Vec<serde_json::Value> = std::fs::read_to_string(state.join("plans.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let mut plan_lat: Vec<f64> = plans
        .iter()
        .filter_map(|e| e["latency_ms"].as_f64())
        .collect();
    let mut plan_ms: Vec<f64> = plans.iter().filter_map(|e| e["plan_ms"].as_f64()).collect();
    let plans_refused = plans.iter().filter(|e| e["state"] == "refused").count();
    let mut e2e: Vec<f64> = mapped
        .iter()
        .filter_map(|e| {
            Some((e["done_unix_s"].as_f64()? * 1e9 - e["stamp_ns"].as_i64()? as f64) * 1e-6)
        })
        .collect();
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(state.join("state.json"))?)?;
    let skipped = st["counters"]["scans_skipped"].as_u64().unwrap_or(0);
    let received = st["counters"]["scans_received"].as_u64().unwrap_or(0);
    // RSS slope after the first minute (or the first third of a shorter run), KiB/min.
    let from = if a.seconds > 90.0 {
        60.0
    } else {
        a.seconds / 3.0
    };
    let tail: Vec<(f64, f64)> = rss.iter().copied().filter(|(t, _)| *t >= from).collect();
    let slope = if tail.len() >= 2 {
        let n = tail.len() as f64;
        let (mt, mr) = (
            tail.iter().map(|p| p.0).sum::<f64>() / n,
            tail.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let cov: f64 = tail.iter().map(|p| (p.0 - mt) * (p.1 - mr)).sum();
        let var: f64 = tail.iter().map(|p| (p.0 - mt).powi(2)).sum();
        cov / var * 60.0
    } else {
        f64::NAN
    };
    let mut out = serde_json::json!({
        "lidar": a.lidar,
        "points_per_scan": points,
        "rate_hz": a.rate_hz,
        "seconds": a.seconds,
        "plan": !a.no_plan,
        "published": published,
        "received": received,
        "mapped": mapped.len(),
        "skipped": skipped,
        "latency_ms_p50": pct(&mut lat, 0.5),
        "latency_ms_p99": pct(&mut lat, 0.99),
        "map_ms_p50": pct(&mut map_ms, 0.5),
        "map_ms_p99": pct(&mut map_ms, 0.99),
        "report_ms_p50": pct(&mut rp_ms, 0.5),
        "report_ms_p99": pct(&mut rp_ms, 0.99),
        "plans": plans.len(),
        "plans_refused": plans_refused,
        "plan_latency_ms_p50": pct(&mut plan_lat, 0.5),
        "plan_latency_ms_p99": pct(&mut plan_lat, 0.99),
        "plan_ms_p50": pct(&mut plan_ms, 0.5),
        "plan_ms_p99": pct(&mut plan_ms, 0.99),
        "published_to_state_ms_p50": pct(&mut e2e, 0.5),
        "published_to_state_ms_p99": pct(&mut e2e, 0.99),
        "page": a.page,
        "page_events": watched.as_ref().map(|w| w.delays_ms.len()),
        "page_state_to_event_ms_p50": watched.as_ref().map(|_| pct(&mut page_delay, 0.5)),
        "page_state_to_event_ms_p99": watched.as_ref().map(|_| pct(&mut page_delay, 0.99)),
        "page_first_map_bytes": watched.as_ref().map(|w| w.first_map_bytes),
        "page_map_bytes_per_fetch": watched.as_ref().map(|w| w.map_bytes as f64 / (w.map_fetches.max(1)) as f64),
        "publish_ms_samples": publish_ms.len(),
        "publish_ms_p50": pct(&mut publish_ms.clone(), 0.5),
        "publish_ms_max": publish_ms.iter().cloned().fold(f64::NAN, f64::max),
        "opcua": a.opcua,
        "opcua_nodes_subscribed": subscribed.as_ref().map(|s| s.nodes),
        "opcua_notifications": subscribed.as_ref().map(|s| s.notifications),
        "opcua_scan_notifications": subscribed.as_ref().map(|s| s.scan_delays_ms.len()),
        "opcua_state_to_client_ms_p50": subscribed.as_ref().map(|_| pct(&mut opcua_delay, 0.5)),
        "opcua_state_to_client_ms_p99": subscribed.as_ref().map(|_| pct(&mut opcua_delay, 0.99)),
        "rss_kib_last": rss.last().map(|r| r.1),
        "rss_slope_kib_per_min": slope,
    });
    // (Apart: one json! of them all passes the macro's recursion limit.)
    out["publish"] = a.publish.into();
    out["mine_messages"] = a.publish.then(|| told.load(Ordering::Relaxed)).into();
    out["outbox_ms_samples"] = outbox_ms.len().into();
    out["outbox_ms_p50"] = pct(&mut outbox_ms.clone(), 0.5).into();
    out["outbox_ms_max"] = outbox_ms.iter().cloned().fold(f64::NAN, f64::max).into();
    if a.json {
        println!("{out}");
    } else {
        println!(
            "live loop, {} ({points} points a scan) at {} Hz for {} s, plan {}",
            a.lidar,
            a.rate_hz,
            a.seconds,
            if a.no_plan { "off" } else { "on" }
        );
        println!(
            "  published {published}, received {received}, mapped {}, skipped {skipped}",
            mapped.len()
        );
        println!(
            "  received → state      p50 {:.1} ms  p99 {:.1} ms",
            out["latency_ms_p50"].as_f64().unwrap_or(f64::NAN),
            out["latency_ms_p99"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "    of which map        p50 {:.1} ms  p99 {:.1} ms",
            out["map_ms_p50"].as_f64().unwrap_or(f64::NAN),
            out["map_ms_p99"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "    of which report     p50 {:.1} ms  p99 {:.1} ms",
            out["report_ms_p50"].as_f64().unwrap_or(f64::NAN),
            out["report_ms_p99"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "  plans made {} ({} refused); the other scans' plan stood or was superseded",
            plans.len(),
            plans_refused
        );
        println!(
            "  received → plan       p50 {:.1} ms  p99 {:.1} ms (making it p50 {:.1} ms  p99 {:.1} ms)",
            out["plan_latency_ms_p50"].as_f64().unwrap_or(f64::NAN),
            out["plan_latency_ms_p99"].as_f64().unwrap_or(f64::NAN),
            out["plan_ms_p50"].as_f64().unwrap_or(f64::NAN),
            out["plan_ms_p99"].as_f64().unwrap_or(f64::NAN)
        );
        println!(
            "  published → state     p50 {:.1} ms  p99 {:.1} ms",
            out["published_to_state_ms_p50"]
                .as_f64()
                .unwrap_or(f64::NAN),
            out["published_to_state_ms_p99"]
                .as_f64()
                .unwrap_or(f64::NAN)
        );
        if let Some(w) = &watched {
            println!(
                "  page open: {} events, state written → event at the page p50 {:.1} ms  p99 {:.1} ms; first map {} kB, then {:.0} kB a fetch",
                w.delays_ms.len(),
                out["page_state_to_event_ms_p50"].as_f64().unwrap_or(f64::NAN),
                out["page_state_to_event_ms_p99"].as_f64().unwrap_or(f64::NAN),
                w.first_map_bytes / 1000,
                out["page_map_bytes_per_fetch"].as_f64().unwrap_or(f64::NAN) / 1000.0
            );
        }
        if a.page || a.opcua {
            println!(
                "  publishing a state (page, OPC UA) p50 {:.2} ms  max {:.2} ms over {} samples",
                out["publish_ms_p50"].as_f64().unwrap_or(f64::NAN),
                out["publish_ms_max"].as_f64().unwrap_or(f64::NAN),
                publish_ms.len()
            );
        }
        if a.publish {
            println!(
                "  telling the mine of a scan (outbox, Zenoh put) p50 {:.2} ms  max {:.2} ms over {} samples; {} messages at the mine's subscriber",
                out["outbox_ms_p50"].as_f64().unwrap_or(f64::NAN),
                out["outbox_ms_max"].as_f64().unwrap_or(f64::NAN),
                outbox_ms.len(),
                told.load(Ordering::Relaxed)
            );
        }
        if let Some(o) = &subscribed {
            println!(
                "  OPC UA client subscribed to {} nodes: {} notifications, {} of Detection.Scan; published → at the client p50 {:.1} ms  p99 {:.1} ms",
                o.nodes,
                o.notifications,
                o.scan_delays_ms.len(),
                out["opcua_state_to_client_ms_p50"].as_f64().unwrap_or(f64::NAN),
                out["opcua_state_to_client_ms_p99"].as_f64().unwrap_or(f64::NAN),
            );
        }
        println!(
            "  RSS {:.0} MiB at the end, slope {slope:.1} KiB/min after {from:.0} s",
            rss.last().map_or(f64::NAN, |r| r.1 / 1024.0)
        );
    }
    Ok(())
}

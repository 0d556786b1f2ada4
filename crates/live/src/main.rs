//! `cutmap-live` (run as `cutmap live`): see the crate's documentation and docs/live.md.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;

use cutmap_live::config::LiveConfig;
use cutmap_live::replay::Pace;
use cutmap_live::run::{run, RunOptions, Source};
use cutmap_live::twin::TwinLidar;

/// The on-machine process: scans from a ROS 2 lidar over Zenoh (or a recording, or the
/// twin) into one map, scan by scan; the latest state in --state DIR.
#[derive(Parser, Debug)]
#[command(name = "cutmap live", version)]
struct Args {
    /// The roadway design (TOML).
    #[arg(long)]
    design: Option<PathBuf>,
    /// The machine: lidar mounting, navigation convention, body mask, boom.
    #[arg(long)]
    machine: Option<PathBuf>,
    /// The state folder: map snapshot, recording (log/), state.json, events.jsonl, plan.json.
    #[arg(long)]
    state: Option<PathBuf>,
    /// Zenoh endpoint, ROS 2 domain and topics, snapshot and recording settings.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Play a recording (MCAP) instead of subscribing.
    #[arg(long, conflicts_with = "twin")]
    replay: Option<PathBuf>,
    /// Replay at N times the recorded rate.
    #[arg(long, requires = "replay", conflicts_with = "fast")]
    speed: Option<f64>,
    /// Replay as fast as the map takes the scans (no scan skipped).
    #[arg(long, requires = "replay")]
    fast: bool,
    /// Run the digital twin as the publisher, over Zenoh on loopback.
    #[arg(long)]
    twin: bool,
    /// The twin's lidar: paper (the two-axis rig), 16, 32, 64 or 128 (beams).
    #[arg(long, default_value = "paper", requires = "twin")]
    twin_lidar: String,
    /// The twin's scans (stops one metre apart from chainage 5 m).
    #[arg(long, default_value_t = 3, requires = "twin")]
    twin_scans: usize,
    /// The chainage of the twin's first stop, m (default: the twin's own, 5 m).
    #[arg(long, value_name = "M", requires = "twin")]
    twin_from: Option<f64>,
    /// Seconds between the twin's scans.
    #[arg(long, default_value_t = 1.0, requires = "twin")]
    twin_period: f64,
    /// Place the twin's roadway in the mine frame: its opening point X,Y,Z (m) and the
    /// azimuth of its axis (°), the design's `[placement]`; sections are then published
    /// with their centrelines in the mine.
    #[arg(
        long,
        value_name = "X,Y,Z,AZIMUTH",
        value_delimiter = ',',
        allow_negative_numbers = true,
        requires = "twin"
    )]
    twin_placement: Option<Vec<f64>>,
    /// Map what the recording in --state holds beyond the snapshot, snapshot, and stop
    /// (after a crash, to inspect the state without a source).
    #[arg(long, conflicts_with_all = ["replay", "twin"])]
    recover_only: bool,
    /// Stop after this many seconds without a scan.
    #[arg(long)]
    exit_when_idle: Option<f64>,
    /// Stop after this many scans.
    #[arg(long)]
    exit_after_scans: Option<u64>,
    /// Serve the operator's page on ADDR (default 127.0.0.1:8080); needs --users.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8080", requires = "users")]
    http: Option<std::net::SocketAddr>,
    /// Serve the controller's OPC UA interface on ADDR (default 127.0.0.1:4840); needs
    /// --users (docs/opcua.md).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:4840", requires = "users")]
    opcua: Option<std::net::SocketAddr>,
    /// What anonymous OPC UA sessions may do: off, or read (also without security).
    #[arg(
        long,
        value_name = "off|read",
        default_value = "off",
        requires = "opcua"
    )]
    opcua_anonymous: String,
    /// Seconds the controller's heartbeat may stay unchanged before a released plan is
    /// withdrawn.
    #[arg(long, value_name = "S", default_value_t = 2.0, requires = "opcua")]
    heartbeat_timeout: f64,
    /// Who may log in to the page and the OPC UA server: names, roles, argon2 password
    /// hashes (docs/page.md).
    #[arg(long, value_name = "FILE")]
    users: Option<PathBuf>,
    /// The page's TLS certificate chain (PEM): with it the page speaks HTTPS only.
    #[arg(long, value_name = "FILE", requires_all = ["http", "tls_key"])]
    tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Read a password from standard input, print its argon2 hash for the users file, and
    /// exit.
    #[arg(long, exclusive = true)]
    hash_password: bool,
    /// Print the latest state of a state folder (another process's) and exit.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["design", "machine", "replay", "twin"])]
    status: Option<PathBuf>,
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("cutmap live: error: {}", cutmap_io::error_text(e.as_ref()));
        std::process::exit(1);
    }
}

fn real_main() -> Result<()> {
    let a = Args::parse();
    if a.hash_password {
        let mut line = String::new();
        std::io::stdin()
            .read_line(&mut line)
            .context("cannot read the password from standard input")?;
        let pw = line.trim_end_matches(['\n', '\r']);
        if pw.is_empty() {
            bail!("--hash-password: the password on standard input is empty");
        }
        print_quietly(&format!("{}\n", cutmap_page::hash_password(pw)?));
        return Ok(());
    }
    if let Some(dir) = &a.status {
        print_quietly(&cutmap_live::state::status_text(dir)?);
        return Ok(());
    }
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // Colours on a terminal only: a log sent to a file stays plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"))
                // Zenoh 1.10's session logs its whole configuration at debug level, the
                // [zenoh] password included: never shown.
                .add_directive(
                    "zenoh::api::session=info"
                        .parse()
                        .expect("a valid directive"),
                ),
        )
        .init();
    let state = a
        .state
        .clone()
        .context("give --state DIR (where the map, the recording and the state are kept)")?;
    let config = match &a.config {
        Some(p) => LiveConfig::load(p)?,
        None => LiveConfig::default(),
    };
    let source = if let Some(p) = &a.replay {
        let pace = match (a.fast, a.speed) {
            (true, _) => Pace::AsFast,
            (false, Some(s)) if s.is_finite() && s > 0.0 => Pace::Rate(s),
            (false, Some(s)) => bail!("--speed {s}: expected a positive number"),
            (false, None) => Pace::Rate(1.0),
        };
        Source::Replay(p.clone(), pace)
    } else if a.recover_only {
        Source::RecoverOnly
    } else if a.twin {
        let lidar = match a.twin_lidar.as_str() {
            "paper" => TwinLidar::PaperRig,
            n => match n.parse::<u32>() {
                Ok(b @ (16 | 32 | 64 | 128)) => TwinLidar::Beams(b),
                _ => bail!("--twin-lidar {n}: expected paper, 16, 32, 64 or 128"),
            },
        };
        if !(a.twin_period.is_finite() && a.twin_period >= 0.0) {
            bail!("--twin-period {}: expected seconds >= 0", a.twin_period);
        }
        if let Some(c) = a.twin_from.filter(|c| !(c.is_finite() && *c >= 0.0)) {
            bail!("--twin-from {c}: expected a chainage >= 0 m");
        }
        let placement = match a.twin_placement.as_deref() {
            None => None,
            Some(&[x, y, z, az])
                if [x, y, z]
                    .iter()
                    .all(|v| v.abs() <= cutmap_messages::MAX_COORD_M)
                    && az.abs() <= 360.0 =>
            {
                Some(([x, y, z], az))
            }
            Some(v) => bail!(
                "--twin-placement {v:?}: expected X,Y,Z within ±{:e} m and an AZIMUTH within ±360°",
                cutmap_messages::MAX_COORD_M
            ),
        };
        Source::Twin {
            lidar,
            from_m: a.twin_from,
            scans: a.twin_scans,
            period: Duration::from_secs_f64(a.twin_period),
            placement,
        }
    } else {
        Source::Zenoh
    };
    if a.users.is_some() && a.http.is_none() && a.opcua.is_none() {
        bail!("--users is for the page (--http) or the OPC UA interface (--opcua): give one");
    }
    let users = a
        .users
        .as_deref()
        .map(cutmap_page::Users::load)
        .transpose()?;
    let opcua = match (a.opcua, &users) {
        (Some(addr), Some(u)) => Some(cutmap_live::run::OpcuaOptions {
            addr,
            users: u.clone(),
            anonymous: match a.opcua_anonymous.as_str() {
                "off" => cutmap_opcua::Anonymous::Off,
                "read" => cutmap_opcua::Anonymous::Read,
                x => bail!("--opcua-anonymous {x}: expected off or read"),
            },
            heartbeat_timeout: if a.heartbeat_timeout.is_finite()
                && (0.1..=3600.0).contains(&a.heartbeat_timeout)
            {
                Duration::from_secs_f64(a.heartbeat_timeout)
            } else {
                bail!(
                    "--heartbeat-timeout {}: expected seconds from 0.1 to 3600",
                    a.heartbeat_timeout
                )
            },
        }),
        _ => None,
    };
    let page = match (a.http, &users) {
        (Some(addr), Some(u)) => Some(cutmap_live::run::PageOptions {
            addr,
            users: u.clone(),
            tls: match (&a.tls_cert, &a.tls_key) {
                (Some(c), Some(k)) => Some(cutmap_page::tls::load(c, k)?),
                _ => None,
            },
        }),
        _ => None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the SIGINT/SIGTERM handler")?;
    }
    let s = run(
        RunOptions {
            design: a.design,
            machine: a.machine,
            state: state.clone(),
            config,
            source,
            exit_when_idle: a.exit_when_idle.map(Duration::from_secs_f64),
            exit_after_scans: a.exit_after_scans,
            page,
            opcua,
        },
        stop,
    )?;
    eprintln!(
        "cutmap live: stopped: {} scans handled, {} recovered; state in {}",
        s.handled,
        s.recovered,
        state.display()
    );
    Ok(())
}

/// Prints `text`: a closed stdout (`… | head`) ends what is printed, not the process in a
/// panic (Rust ignores SIGPIPE, and `println!` panics on the EPIPE it then gets).
fn print_quietly(text: &str) {
    use std::io::Write as _;
    let _ = std::io::stdout().write_all(text.as_bytes());
}

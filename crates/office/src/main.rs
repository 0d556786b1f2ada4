//! `cutmap-office`: keep a site's machines in one database, and ask it.
#![forbid(unsafe_code)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use cutmap_office::ingest::{run, OfficeCounters, OfficeOptions};
use cutmap_office::map;
use cutmap_office::mqtt::MqttSource;
use cutmap_office::store::{unix_now, Store};

/// The survey office's store of every machine of a site (docs/messages.md).
#[derive(Parser)]
#[command(name = "cutmap-office", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Subscribe to every machine of a site and store what they publish.
    Serve {
        /// The database: an SQLite file (created and migrated if needed), or a PostgreSQL
        /// connection string `postgres://ROLE:PASSWORD@HOST/DB` (migrated beforehand).
        #[arg(long)]
        db: String,
        /// The site (the keys' `cutmap/v1/<site>/…`).
        #[arg(long)]
        site: String,
        /// Accept only these roadways (comma-separated; default: any).
        #[arg(long, value_delimiter = ',')]
        roadways: Vec<String>,
        /// Zenoh endpoints to connect to: the machines, or the site's router.
        #[arg(long, value_delimiter = ',')]
        connect: Vec<String>,
        /// Zenoh endpoints to listen on.
        #[arg(long, value_delimiter = ',')]
        listen: Vec<String>,
        /// Zenoh: only these users may open links to the office, each a machine that may
        /// publish only its own messages (Zenoh's `user:password` dictionary file; the
        /// machines connect to --listen with `[zenoh] user` and `password_file`).
        #[arg(long, requires = "listen", conflicts_with = "connect")]
        zenoh_users: Option<std::path::PathBuf>,
        /// Zenoh: the user the office presents when it opens a link (its password in
        /// --zenoh-password-file), to machines or a router that check.
        #[arg(long, requires = "zenoh_password_file")]
        zenoh_user: Option<String>,
        /// A file holding the office's Zenoh password (its first line).
        #[arg(long, requires = "zenoh_user")]
        zenoh_password_file: Option<std::path::PathBuf>,
        /// Take the messages from this MQTT broker (HOST:PORT) instead of Zenoh.
        #[arg(long, conflicts_with_all = ["connect", "listen", "zenoh_users", "zenoh_user"])]
        mqtt: Option<String>,
        /// The broker's user name (its password in --mqtt-password-file).
        #[arg(long, requires = "mqtt")]
        mqtt_user: Option<String>,
        /// A file holding the broker password (its first line).
        #[arg(long, requires = "mqtt_user")]
        mqtt_password_file: Option<std::path::PathBuf>,
        /// This office's MQTT client id: its session on the broker (default
        /// cutmap-office-<site>); each office of a group needs its own.
        #[arg(long, requires = "mqtt")]
        mqtt_client_id: Option<String>,
        /// Share the ingest with the other offices of this group (an MQTT shared
        /// subscription: the broker gives each message to one of them).
        #[arg(long, requires = "mqtt")]
        mqtt_group: Option<String>,
        /// Zenoh: share the site with the other offices that do, as this id (unique among
        /// them): each keeps a part of the roadways, and an office gone leaves its part to
        /// the others (the offices must reach each other: one listens, the rest connect;
        /// not with --zenoh-users yet). Every office of the site must write the same
        /// database, and none may narrow its roadways (--roadways): a roadway hashed to an
        /// office that would not take it would be stored by none.
        #[arg(long, conflicts_with_all = ["mqtt", "zenoh_users", "roadways"])]
        share_as: Option<String>,
        /// Ask every known machine for what may have been missed this often, s.
        #[arg(long, default_value_t = 2.0)]
        sweep_s: f64,
    },
    /// Create or bring up to date the database's schema (PostgreSQL: as its owner).
    Migrate {
        /// The database.
        #[arg(long)]
        db: String,
    },
    /// The section of a roadway at a chainage, as last reported at or before a time (JSON).
    Section {
        /// The database.
        #[arg(long)]
        db: String,
        /// The site.
        #[arg(long)]
        site: String,
        /// The roadway.
        #[arg(long)]
        roadway: String,
        /// Chainage, m.
        #[arg(long)]
        chainage: f64,
        /// Time: s since 1970 or UTC, 2026-12-25T07:30:00Z (default: now).
        #[arg(long)]
        at: Option<String>,
    },
    /// Ask the machines of a roadway for the 3D cells of a chainage range (over Zenoh) and
    /// keep them in the database, a point set per chunk of about a metre and class; prints
    /// what came (JSON).
    Cells {
        /// The database.
        #[arg(long)]
        db: String,
        /// The site.
        #[arg(long)]
        site: String,
        /// The roadway.
        #[arg(long)]
        roadway: String,
        /// Chainage range, m (at most 100 m).
        #[arg(long, value_name = "M", allow_negative_numbers = true)]
        from: f64,
        /// Chainage range, m.
        #[arg(long, value_name = "M", allow_negative_numbers = true)]
        to: f64,
        /// Zenoh endpoints to connect to: the machine, or the site's router.
        #[arg(long, value_delimiter = ',', required = true)]
        connect: Vec<String>,
        /// Zenoh user to present to peers that check (`serve --zenoh-user`).
        #[arg(long, requires = "zenoh_password_file")]
        zenoh_user: Option<String>,
        /// A file holding that user's password.
        #[arg(long, requires = "zenoh_user")]
        zenoh_password_file: Option<std::path::PathBuf>,
        /// How long to wait for the answers, s.
        #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
        wait_s: f64,
    },
    /// The sections of a site whose centreline passes within a distance of a point of the
    /// mine, each as last reported at or before a time, nearest first (JSON; the sections
    /// of machines whose design places their roadway in the mine).
    Near {
        /// The database.
        #[arg(long)]
        db: String,
        /// The site.
        #[arg(long)]
        site: String,
        /// The point in the mine frame, X,Y,Z (m).
        #[arg(
            long,
            value_name = "X,Y,Z",
            value_delimiter = ',',
            required = true,
            allow_negative_numbers = true
        )]
        point: Vec<f64>,
        /// Distance, m (3D, to the section's floor centreline).
        #[arg(long, value_name = "M", allow_negative_numbers = true)]
        within: f64,
        /// Time: s since 1970 or UTC, 2026-12-25T07:30:00Z (default: now).
        #[arg(long)]
        at: Option<String>,
    },
    /// A roadway's unrolled map as it was at a date (or the change since an earlier one),
    /// drawn as a PNG from the surface its machines sent, on the design file's grid.
    Map {
        /// The database.
        #[arg(long)]
        db: String,
        /// The site.
        #[arg(long)]
        site: String,
        /// The roadway.
        #[arg(long)]
        roadway: String,
        /// The roadway's design file (the one its machine maps with).
        #[arg(long, value_name = "DESIGN.toml")]
        design: std::path::PathBuf,
        /// The date: s since 1970 or UTC, 2026-12-25T07:30:00Z (default: now).
        #[arg(long)]
        at: Option<String>,
        /// Draw the change from this earlier date to --at instead.
        #[arg(long)]
        since: Option<String>,
        /// With --since: |Δ| from which a column counts as changed, m.
        #[arg(long, default_value_t = 0.01, requires = "since")]
        threshold: f64,
        /// The picture to write.
        #[arg(long, value_name = "FILE.png")]
        out: std::path::PathBuf,
    },
    /// Serve the office's page: the site's roadways, and any roadway's unrolled map at a
    /// date or the change between two (read-only).
    Page {
        /// The database (on PostgreSQL, the reader role's connection string).
        #[arg(long)]
        db: String,
        /// The site.
        #[arg(long)]
        site: String,
        /// A roadway's design file, ROADWAY=DESIGN.toml (repeat for each roadway).
        #[arg(long, value_name = "ROADWAY=DESIGN.toml")]
        design: Vec<String>,
        /// Where to listen (keep it on a trusted network: the page has no login).
        #[arg(long, default_value = "127.0.0.1:8090")]
        listen: std::net::SocketAddr,
    },
    /// Messages stored per machine, and the ranges lost for good.
    Status {
        /// The database.
        #[arg(long)]
        db: String,
    },
}

fn main() -> std::process::ExitCode {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    use tracing_subscriber::Layer;
    let cli = Cli::parse();
    // Zenoh's refusals of links and messages, picked out of its own events, when the
    // office checks who its peers are.
    let checks = matches!(
        &cli.command,
        Cmd::Serve {
            zenoh_users: Some(_),
            ..
        }
    );
    let refusals = checks.then(|| {
        cutmap_office::zenoh_guard::Refusals::start()
            .with_filter(cutmap_office::zenoh_guard::refusal_targets())
    });
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                // Colours on a terminal only: a log sent to a file stays plain text.
                .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
                .with_filter(cutmap_office::zenoh_guard::log_filter("info,zenoh=warn")),
        )
        .with(refusals)
        .init();
    match main_(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cutmap-office: {}", cutmap_io::error_text(e.as_ref()));
            std::process::ExitCode::FAILURE
        }
    }
}

fn main_(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Serve {
            db,
            site,
            roadways,
            connect,
            listen,
            zenoh_users,
            zenoh_user,
            zenoh_password_file,
            mqtt,
            mqtt_user,
            mqtt_password_file,
            mqtt_client_id,
            mqtt_group,
            share_as,
            sweep_s,
        } => {
            let mqtt = match mqtt {
                None => None,
                Some(at) => Some(mqtt_source(
                    &at,
                    mqtt_user,
                    mqtt_password_file,
                    mqtt_client_id.unwrap_or_else(|| format!("cutmap-office-{site}")),
                    mqtt_group,
                )?),
            };
            cutmap_messages::Origin::new(&site, "x", "x").context("--site")?;
            for r in &roadways {
                cutmap_messages::Origin::new(&site, r, "x").context("--roadways")?;
            }
            if let Some(id) = &share_as {
                // The id is a chunk of the office's liveliness key, as a machine id is of
                // its messages' keys.
                cutmap_messages::Origin::new(&site, "x", id).context("--share-as")?;
            }
            if !(0.05..=3600.0).contains(&sweep_s) {
                anyhow::bail!("--sweep-s {sweep_s}: expected 0.05 to 3600");
            }
            let stop = Arc::new(AtomicBool::new(false));
            let s = stop.clone();
            ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))
                .context("cannot install the signal handler")?;
            let counters = Arc::new(OfficeCounters::default());
            run(
                OfficeOptions {
                    db,
                    site,
                    roadways,
                    connect,
                    listen,
                    sweep: Duration::from_secs_f64(sweep_s),
                    mqtt,
                    zenoh_users: zenoh_users
                        .map(|f| cutmap_office::zenoh_guard::Users::read(&f))
                        .transpose()?,
                    zenoh_credentials: match (zenoh_user, zenoh_password_file) {
                        (Some(u), Some(f)) => {
                            Some(cutmap_office::zenoh_guard::Credentials::read(&u, &f)?)
                        }
                        _ => None,
                    },
                    share_as,
                },
                stop,
                counters.clone(),
            )?;
            eprintln!(
                "cutmap-office: stored {}, duplicates {}, refused {}, lost {}, conflicts {}, dropped (caught up) {}, other offices' {}",
                counters.stored.load(Ordering::Relaxed),
                counters.duplicates.load(Ordering::Relaxed),
                counters.refused.load(Ordering::Relaxed),
                counters.lost.load(Ordering::Relaxed),
                counters.conflicts.load(Ordering::Relaxed),
                counters.dropped.load(Ordering::Relaxed),
                counters.others.load(Ordering::Relaxed)
            );
            Ok(())
        }
        Cmd::Section {
            db,
            site,
            roadway,
            chainage,
            at,
        } => {
            if !chainage.is_finite() {
                anyhow::bail!("--chainage {chainage}: expected a chainage in m");
            }
            let at = date("--at", at)?;
            let mut store = Store::open_to_read(&db)?;
            let s = store.section_at(&site, &roadway, chainage, at)?;
            print_quietly(&format!("{}\n", serde_json::to_string_pretty(&s)?));
            Ok(())
        }
        Cmd::Cells {
            db,
            site,
            roadway,
            from,
            to,
            connect,
            zenoh_user,
            zenoh_password_file,
            wait_s,
        } => {
            if !(0.1..=600.0).contains(&wait_s) {
                anyhow::bail!("--wait-s {wait_s}: expected 0.1 to 600");
            }
            let opts = OfficeOptions {
                db,
                site,
                roadways: vec![roadway.clone()],
                connect,
                listen: Vec::new(),
                sweep: Duration::from_secs(60),
                mqtt: None,
                zenoh_users: None,
                zenoh_credentials: match (zenoh_user, zenoh_password_file) {
                    (Some(u), Some(f)) => {
                        Some(cutmap_office::zenoh_guard::Credentials::read(&u, &f)?)
                    }
                    _ => None,
                },
                share_as: None,
            };
            let asked = cutmap_office::cells::ask(
                &opts,
                &roadway,
                (from, to),
                Duration::from_secs_f64(wait_s),
            )?;
            print_quietly(&format!("{}\n", serde_json::to_string_pretty(&asked)?));
            Ok(())
        }
        Cmd::Near {
            db,
            site,
            point,
            within,
            at,
        } => {
            let &[x, y, z] = point.as_slice() else {
                anyhow::bail!("--point {point:?}: expected X,Y,Z");
            };
            if !(within.is_finite() && within >= 0.0) {
                anyhow::bail!("--within {within}: expected a distance >= 0 m");
            }
            cutmap_messages::Origin::new(&site, "x", "x").context("--site")?;
            if ![x, y, z].iter().all(|v| v.is_finite()) {
                anyhow::bail!("--point {point:?}: expected finite coordinates in m");
            }
            let at = date("--at", at)?;
            let mut store = Store::open_to_read(&db)?;
            let near = store.sections_near(&site, [x, y, z], within, at)?;
            print_quietly(&format!("{}\n", serde_json::to_string_pretty(&near)?));
            Ok(())
        }
        Cmd::Map {
            db,
            site,
            roadway,
            design,
            at,
            since,
            threshold,
            out,
        } => {
            let at = date("--at", at)?;
            let since = since
                .map(|t| map::parse_date("--since", &t).map_err(anyhow::Error::msg))
                .transpose()?;
            if let Some(t0) = since {
                if t0.partial_cmp(&at) != Some(std::cmp::Ordering::Less) {
                    anyhow::bail!(
                        "--since {}: expected a date before --at {}",
                        map::show_date(t0),
                        map::show_date(at)
                    );
                }
            }
            if !(0.001..10.0).contains(&threshold) {
                anyhow::bail!(
                    "--threshold {threshold:e} m: expected 0.001 m (the data's millimetre) to below 10 m"
                );
            }
            map::check_out(&out)?;
            let grid = map::Grid::of_design_file(&design)?;
            let mut store = Store::open_to_read(&db)?;
            let now = map::map_at(&mut store, &grid, (&site, &roadway), at)?;
            let text = match since {
                None => {
                    if now.columns.is_empty() {
                        anyhow::bail!(
                            "{site}/{roadway}: no surface stored at or before {}: nothing to draw",
                            map::show_date(at)
                        );
                    }
                    map::draw(
                        &grid,
                        &now.columns,
                        &map::caption(&roadway, at, None),
                        None,
                        &out,
                    )?;
                    format!(
                        "{site}/{roadway} at {}: {} columns from {} runs of slices (newest sent {}); wrote {}\n",
                        map::show_date(at),
                        now.columns.len(),
                        now.rows,
                        now.newest_unix_s.map_or("-".into(), map::show_date),
                        out.display()
                    )
                }
                Some(t0) => {
                    let before = map::map_at(&mut store, &grid, (&site, &roadway), t0)?;
                    let d = map::change(&before, &now, threshold);
                    if d.is_empty() {
                        anyhow::bail!("{site}/{roadway}: no column seen both at {} ({} columns) and at {} ({}): nothing to compare", map::show_date(t0), before.columns.len(), map::show_date(at), now.columns.len());
                    }
                    let changed = d.iter().filter(|c| c.delta.abs() >= threshold).count();
                    map::draw(
                        &grid,
                        &d,
                        &map::caption(&roadway, at, Some(t0)),
                        Some(threshold),
                        &out,
                    )?;
                    format!(
                        "{site}/{roadway} from {} to {}: {} columns seen at both, {changed} changed by {threshold} m or more; wrote {}\n",
                        map::show_date(t0),
                        map::show_date(at),
                        d.len(),
                        out.display()
                    )
                }
            };
            print_quietly(&text);
            Ok(())
        }
        Cmd::Page {
            db,
            site,
            design,
            listen,
        } => {
            cutmap_messages::Origin::new(&site, "x", "x").context("--site")?;
            let mut designs = std::collections::BTreeMap::new();
            for d in design {
                let Some((roadway, file)) = d.split_once('=') else {
                    anyhow::bail!("--design {d:?}: expected ROADWAY=DESIGN.toml");
                };
                cutmap_messages::Origin::new(&site, roadway, "x")
                    .with_context(|| format!("--design {d:?}"))?;
                let grid = map::Grid::of_design_file(std::path::Path::new(file))
                    .with_context(|| format!("--design {d:?}"))?;
                if designs.insert(roadway.to_string(), grid).is_some() {
                    anyhow::bail!("--design {d:?}: roadway {roadway} is given twice");
                }
            }
            // The store must open (and be current) before the page says it is up, and each
            // roadway's rows must be on its design.
            let mut store = Store::open_to_read(&db)?;
            for (roadway, grid) in &designs {
                map::map_at(&mut store, grid, (&site, roadway), unix_now())
                    .with_context(|| format!("--design {roadway}=…"))?;
            }
            drop(store);
            cutmap_office::page::run(
                listen,
                cutmap_office::page::OfficePage { db, site, designs },
            )
        }
        Cmd::Migrate { db } => {
            let v = Store::migrate(&db)?;
            print_quietly(&format!("schema at version {v}\n"));
            Ok(())
        }
        Cmd::Status { db } => {
            let mut store = Store::open_to_read(&db)?;
            let lost = store.lost()?;
            let mut text = String::new();
            for (o, (count, max)) in store.machines()? {
                text += &format!("{o}: {count} messages, last seq {max}");
                let gone: Vec<String> = lost
                    .iter()
                    .filter(|l| l.0 == o)
                    .map(|l| format!("{}..={}", l.1, l.2))
                    .collect();
                if !gone.is_empty() {
                    text += &format!("; lost for good {}", gone.join(", "));
                }
                text += "\n";
            }
            print_quietly(&text);
            Ok(())
        }
    }
}

/// A date option, now if not given.
fn date(field: &str, text: Option<String>) -> Result<f64> {
    match text {
        None => Ok(unix_now()),
        Some(t) => map::parse_date(field, &t).map_err(anyhow::Error::msg),
    }
}

/// The broker's settings from the command line, checked.
fn mqtt_source(
    at: &str,
    user: Option<String>,
    password_file: Option<std::path::PathBuf>,
    client_id: String,
    group: Option<String>,
) -> Result<MqttSource> {
    let (host, port) = at
        .rsplit_once(':')
        .and_then(|(h, p)| Some((h, p.parse::<u16>().ok()?)))
        .filter(|(h, p)| !h.is_empty() && *p > 0)
        .with_context(|| format!("--mqtt {at:?}: expected HOST:PORT"))?;
    // The MQTT spec: a client id of 1..=23 letters and digits is what every broker takes;
    // Mosquitto takes up to 65535 bytes of UTF-8. A filter character would break topics.
    let name_ok = |s: &str| {
        !s.is_empty()
            && s.len() <= 256
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    };
    if !name_ok(&client_id) {
        anyhow::bail!("--mqtt-client-id {client_id:?}: expected 1 to 256 of A-Z a-z 0-9 - _ .");
    }
    if let Some(g) = &group {
        if !name_ok(g) {
            anyhow::bail!("--mqtt-group {g:?}: expected 1 to 256 of A-Z a-z 0-9 - _ . (no / + #)");
        }
    }
    let credentials = match (user, password_file) {
        (None, _) => None,
        (Some(u), None) => Some((u, String::new())),
        (Some(u), Some(f)) => {
            let text = std::fs::read_to_string(&f)
                .with_context(|| format!("--mqtt-password-file {}", f.display()))?;
            let pw = text.lines().next().unwrap_or("").to_string();
            if pw.is_empty() {
                anyhow::bail!(
                    "--mqtt-password-file {}: its first line is empty (expected the password)",
                    f.display()
                );
            }
            Some((u, pw))
        }
    };
    Ok(MqttSource {
        host: host.to_string(),
        port,
        credentials,
        client_id,
        group,
    })
}

/// Prints `text`: a closed stdout (`… | head`) ends what is printed, not the process in a
/// panic (Rust ignores SIGPIPE, and `println!` panics on the EPIPE it then gets).
fn print_quietly(text: &str) {
    use std::io::Write as _;
    let _ = std::io::stdout().write_all(text.as_bytes());
}

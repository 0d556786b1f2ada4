//! `cutmap-office`: keep a site's machines in one database, and ask it.
#![forbid(unsafe_code)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use cutmap_office::ingest::{run, OfficeCounters, OfficeOptions};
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
        /// Time, s since 1970 (default: now).
        #[arg(long)]
        at: Option<f64>,
    },
    /// Messages stored per machine.
    Status {
        /// The database.
        #[arg(long)]
        db: String,
    },
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn".into()),
        )
        .init();
    match main_() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cutmap-office: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn main_() -> Result<()> {
    match Cli::parse().command {
        Cmd::Serve {
            db,
            site,
            roadways,
            connect,
            listen,
            sweep_s,
        } => {
            cutmap_messages::Origin::new(&site, "x", "x").context("--site")?;
            for r in &roadways {
                cutmap_messages::Origin::new(&site, r, "x").context("--roadways")?;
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
                },
                stop,
                counters.clone(),
            )?;
            eprintln!(
                "cutmap-office: stored {}, duplicates {}, refused {}, lost {}, conflicts {}, dropped (caught up) {}",
                counters.stored.load(Ordering::Relaxed),
                counters.duplicates.load(Ordering::Relaxed),
                counters.refused.load(Ordering::Relaxed),
                counters.lost.load(Ordering::Relaxed),
                counters.conflicts.load(Ordering::Relaxed),
                counters.dropped.load(Ordering::Relaxed)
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
            let mut store = Store::open(&db)?;
            let s = store.section_at(&site, &roadway, chainage, at.unwrap_or_else(unix_now))?;
            println!("{}", serde_json::to_string_pretty(&s)?);
            Ok(())
        }
        Cmd::Migrate { db } => {
            let v = Store::migrate(&db)?;
            println!("schema at version {v}");
            Ok(())
        }
        Cmd::Status { db } => {
            let mut store = Store::open(&db)?;
            for (o, (count, max)) in store.machines()? {
                println!("{o}: {count} messages, last seq {max}");
            }
            Ok(())
        }
    }
}

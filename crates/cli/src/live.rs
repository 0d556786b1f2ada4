//! `cutmap live`: runs the `cutmap-live` program beside this one with the same arguments.
//!
//! The live process carries the Zenoh transport (some 750 crates, minutes to build); the
//! batch commands do not need it, so it is its own program, found the way `cargo` finds
//! its subcommands: next to this executable, then on the PATH.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};

use crate::args::LiveArgs;

const PROGRAM: &str = "cutmap-live";

fn find() -> Option<PathBuf> {
    let beside = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(PROGRAM)))
        .filter(|p| p.is_file());
    beside.or_else(|| {
        std::env::var_os("PATH").and_then(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join(PROGRAM))
                .find(|p| p.is_file())
        })
    })
}

/// Runs `cutmap-live ARGS…` and exits with its status.
pub fn run(a: &LiveArgs) -> Result<()> {
    let Some(program) = find() else {
        bail!(
            "{PROGRAM} is not installed beside {} nor on the PATH: build it with \
             `cargo build --release -p cutmap-live` (or run `cargo run --release -p cutmap-live -- ARGS`)",
            std::env::current_exe().map(|p| p.display().to_string()).unwrap_or_else(|_| "cutmap".into())
        );
    };
    let status = Command::new(&program)
        .args(&a.args)
        .status()
        .with_context(|| format!("cannot run {}", program.display()))?;
    if !status.success() {
        // cutmap-live has said why on stderr.
        std::process::exit(status.code().unwrap_or(1));
    }
    Ok(())
}

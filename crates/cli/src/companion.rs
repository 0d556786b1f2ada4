//! `cutmap live` and `cutmap office`: run the `cutmap-live` or `cutmap-office` program
//! beside this one with the same arguments.
//!
//! Both carry the Zenoh transport (some 750 crates, minutes to build); the batch commands
//! do not need it, so each is its own program, found the way `cargo` finds its
//! subcommands: next to this executable, then on the PATH.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};

use crate::args::PassArgs;

fn find(program: &str) -> Option<PathBuf> {
    let beside = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(program)))
        .filter(|p| p.is_file());
    beside.or_else(|| {
        std::env::var_os("PATH").and_then(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join(program))
                .find(|p| p.is_file())
        })
    })
}

/// Runs `PROGRAM ARGS…` (`cutmap-live`, `cutmap-office`: the program's name is its
/// package's) and exits with its status.
pub fn run(name: &str, a: &PassArgs) -> Result<()> {
    let Some(program) = find(name) else {
        bail!(
            "{name} is not installed beside {} nor on the PATH: build it with \
             `cargo build --release -p {name}` (or run `cargo run --release -p {name} -- ARGS`)",
            std::env::current_exe()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|_| "cutmap".into())
        );
    };
    let status = Command::new(&program)
        .args(&a.args)
        .status()
        .with_context(|| format!("cannot run {}", program.display()))?;
    if !status.success() {
        // The program has said why on stderr.
        std::process::exit(status.code().unwrap_or(1));
    }
    Ok(())
}

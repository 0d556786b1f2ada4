//! A subscribed OPC UA client for `cutmap-bench live --opcua`: the Python `asyncua`
//! package (`py/opcua_subscribe.py`), the same client the tests use, installed from PyPI
//! into `target/py-opcua` on first use. Stopped by closing its standard input.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context, Result};

/// The client's version (CRATES.md).
const ASYNCUA: &str = "asyncua==2.1.0";

/// What the client saw.
#[derive(serde::Deserialize)]
pub struct Subscribed {
    /// Nodes subscribed.
    pub nodes: usize,
    /// Data-change notifications received.
    pub notifications: u64,
    /// For each `Detection.Scan` change: its source timestamp → arrival, ms.
    pub scan_delays_ms: Vec<f64>,
}

fn site() -> Result<PathBuf> {
    let site = PathBuf::from("target/py-opcua");
    let has = |s: &Path| {
        Command::new("python3")
            .args(["-c", "import asyncua"])
            .env("PYTHONPATH", s)
            .status()
            .is_ok_and(|s| s.success())
    };
    if !has(&site) {
        let st = Command::new("python3")
            .args([
                "-m",
                "pip",
                "install",
                "-q",
                "--disable-pip-version-check",
                "--target",
            ])
            .arg(&site)
            .arg(ASYNCUA)
            .status()
            .context("cannot run python3 -m pip")?;
        if !st.success() || !has(&site) {
            bail!("cannot install {ASYNCUA} into {}", site.display());
        }
    }
    Ok(site)
}

/// Starts the client on `url` (it retries until the server listens).
pub fn start(url: &str) -> Result<Child> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("py/opcua_subscribe.py");
    Command::new("python3")
        .arg(script)
        .arg(url)
        .env("PYTHONPATH", site()?)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .context("cannot start the OPC UA client")
}

/// Stops the client; what it saw.
pub fn finish(mut c: Child) -> Result<Subscribed> {
    drop(c.stdin.take());
    let out = c.wait_with_output().context("the OPC UA client")?;
    if !out.status.success() {
        bail!("the OPC UA client failed ({})", out.status);
    }
    serde_json::from_slice(&out.stdout).context("the OPC UA client's summary")
}

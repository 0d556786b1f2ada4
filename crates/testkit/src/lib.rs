//! # cutmap-testkit
//!
//! What several crates' test suites share, as a dev-dependency: a Python with a pinned
//! PyPI package, for tests that check cutmap against a client or file writer no one here
//! wrote (Zenoh, OPC UA, Selenium, ezdxf), and a Mosquitto broker ([`mosquitto`]).
#![forbid(unsafe_code)]

pub mod mosquitto;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// One install at a time: tests of one binary run as threads, and two pips writing the
/// same folder at once leave it broken.
static INSTALL: Mutex<()> = Mutex::new(());

/// A Python that imports `module`: the system one (or `$PYTHON`) with `package` (e.g.
/// `"asyncua==2.1.0"`) installed from PyPI into `site` on first use; returns (the
/// program, `site` for `PYTHONPATH`). Fails — never skips — when it cannot be had.
/// `site` is a folder of the build, e.g. `CARGO_TARGET_TMPDIR/../py-opcua`.
pub fn python_with(package: &str, module: &str, site: &Path) -> (String, PathBuf) {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let has = |site: &Path| {
        Command::new(&py)
            .args(["-c", &format!("import {module}")])
            .env("PYTHONPATH", site)
            .status()
            .is_ok_and(|s| s.success())
    };
    let _one = INSTALL.lock().unwrap_or_else(|e| e.into_inner());
    if !has(site) {
        let st = Command::new(&py)
            .args([
                "-m",
                "pip",
                "install",
                "-q",
                "--disable-pip-version-check",
                "--target",
            ])
            .arg(site)
            .arg(package)
            .status()
            .unwrap_or_else(|e| panic!("cannot run {py} -m pip: {e}"));
        assert!(
            st.success(),
            "pip install {package} failed: the test needs the Python package from PyPI"
        );
    }
    assert!(
        has(site),
        "{py} cannot import {module} from {}",
        site.display()
    );
    (py, site.to_path_buf())
}

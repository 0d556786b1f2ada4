//! Shared test helpers.
#![allow(dead_code)]

pub mod gen;

use std::path::PathBuf;

/// A fresh path in Cargo's per-target scratch directory.
pub fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cutmap-io-tests");
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

/// Writes `bytes` to a fresh scratch file and returns its path.
pub fn file(name: &str, bytes: &[u8]) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, bytes).expect("write scratch file");
    p
}

/// A committed test data file.
pub fn data(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data")).join(name)
}

/// A binary PLY header for a single vertex element with the given `(type, name)` properties.
pub fn ply_header(format: &str, count: u64, props: &[(&str, &str)]) -> Vec<u8> {
    let mut h = format!("ply\nformat {format} 1.0\nelement vertex {count}\n");
    for (t, n) in props {
        h.push_str(&format!("property {t} {n}\n"));
    }
    h.push_str("end_header\n");
    h.into_bytes()
}

/// Little-endian `float x, y, z` records.
pub fn le_f32_points(pts: &[[f32; 3]]) -> Vec<u8> {
    pts.iter()
        .flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes()))
        .collect()
}

/// A Python that imports `module`: the system one (or `$PYTHON`) with `package` installed
/// from PyPI into `target/<site>` on first use; (the program, the folder for
/// `PYTHONPATH`). Fails (never skips) when it cannot be had. (The same helper as
/// `crates/live/tests/common`.)
pub fn python_with(package: &str, module: &str, site: &str) -> (String, PathBuf) {
    use std::process::Command;
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let site = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("..")
        .join(site);
    let has = |site: &std::path::Path| {
        Command::new(&py)
            .args(["-c", &format!("import {module}")])
            .env("PYTHONPATH", site)
            .status()
            .is_ok_and(|s| s.success())
    };
    if !has(&site) {
        let st = Command::new(&py)
            .args([
                "-m",
                "pip",
                "install",
                "-q",
                "--disable-pip-version-check",
                "--target",
            ])
            .arg(&site)
            .arg(package)
            .status()
            .unwrap_or_else(|e| panic!("cannot run {py} -m pip: {e}"));
        assert!(
            st.success(),
            "pip install {package} failed: the test needs the Python package from PyPI"
        );
    }
    assert!(
        has(&site),
        "{py} cannot import {module} from {}",
        site.display()
    );
    (py, site)
}

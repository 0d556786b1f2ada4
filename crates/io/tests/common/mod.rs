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

/// A Python that imports `module`, with `package` from PyPI in `target/<site>`
/// ([`cutmap_testkit::python_with`]).
pub fn python_with(package: &str, module: &str, site: &str) -> (String, PathBuf) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("..")
        .join(site);
    cutmap_testkit::python_with(package, module, &dir)
}

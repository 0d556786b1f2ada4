//! The inputs of `cutmap report DIR`: only the files the run's manifest lists, each read
//! through `Manifest::read_listed` (no symbolic link, a regular file, within its size
//! limit, the size and hash the manifest gives), every JSON part carrying the manifest's
//! run id, every picture a PNG. A folder whose parts come from different runs is refused;
//! a PNG the run did not write (a user's photo, a link to a system file) is never read.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::Deserialize;
use serde_json::Value;

use cutmap_core::engine::Report;

use cutmap_io::manifest::{Manifest, MANIFEST_FILE_NAME};
use cutmap_render::html::{page_from, render_html, FolderFiles, PartFiles};

/// Largest `report.json`, `plan.json` or `summary.json` read (a parsed JSON value takes
/// several times its text: a 700 MB report.json took 5.3 GB). A report of 10 km of roadway
/// in 0.5 m section windows is about 12 MB.
pub const MAX_JSON_BYTES: u64 = 64 << 20;

/// Largest picture inlined (the commands' pictures are below 1 MB).
pub const MAX_PNG_BYTES: u64 = 32 << 20;

/// Largest total of the pictures inlined in one page.
pub const MAX_PICTURES_BYTES: u64 = 256 << 20;

const PNG_SIGNATURE: &[u8; 8] = b"\x89PNG\r\n\x1a\n";

/// Writes `dir/report.html` (atomically: a reader never sees half a page) from the files
/// `manifest` lists; `name` is the folder's name for the title. Returns the page's path.
pub fn write_html(dir: &Path, name: &str, manifest: &Manifest) -> Result<PathBuf> {
    let files = gather(dir, name, manifest)?;
    let page = page_from(files)?;
    let path = dir.join("report.html");
    cutmap_io::report::write_atomic(&path, render_html(&page).as_bytes())?;
    Ok(path)
}

/// The folder's report inputs, checked (module docs).
pub fn gather(dir: &Path, name: &str, m: &Manifest) -> Result<FolderFiles> {
    let mut budget = MAX_PICTURES_BYTES;
    let root = part(dir, m, "", &mut budget)?;
    let summary = json(dir, m, "summary.json")?.map(|(v, _)| v);
    let mut subs = Vec::new();
    if root.report.is_none() {
        let mut names: Vec<&str> = m
            .files
            .iter()
            .filter_map(|e| e.path.strip_suffix("/report.json"))
            .filter(|s| !s.contains('/'))
            .collect();
        names.sort();
        for sub in names {
            subs.push((
                sub.to_string(),
                part(dir, m, &format!("{sub}/"), &mut budget)?,
            ));
        }
    }
    Ok(FolderFiles {
        dir: dir.to_path_buf(),
        name: name.to_string(),
        root,
        summary,
        subs,
    })
}

/// The files of the folder `prefix` (`""` or `"before/"`).
fn part(dir: &Path, m: &Manifest, prefix: &str, budget: &mut u64) -> Result<PartFiles> {
    let mut pictures = Vec::new();
    for e in &m.files {
        let Some(file) = e.path.strip_prefix(prefix) else {
            continue;
        };
        if file.contains('/') || !file.ends_with(".png") {
            continue;
        }
        let png = m.read_listed(dir, e, MAX_PNG_BYTES, "a picture")?;
        if png.len() < 16 || &png[..8] != PNG_SIGNATURE || &png[12..16] != b"IHDR" {
            bail!(
                "{}: expected a PNG picture (signature 89 50 4E 47 0D 0A 1A 0A, then IHDR), \
                 found {} bytes that are not",
                dir.join(&e.path).display(),
                png.len()
            );
        }
        if png.len() as u64 > *budget {
            bail!(
                "{}: the pictures of the report reach more than {MAX_PICTURES_BYTES} bytes in \
                 all: expected at most that much",
                dir.join(&e.path).display()
            );
        }
        *budget -= png.len() as u64;
        pictures.push((file.to_string(), png));
    }
    let report = match json(dir, m, &format!("{prefix}report.json"))? {
        Some((v, path)) => Some(Report::deserialize(v).map_err(|err| {
            anyhow::anyhow!(
                "{}: expected the report of cutmap detect (docs/report.md), found: {err}",
                path.display()
            )
        })?),
        None => None,
    };
    Ok(PartFiles {
        report,
        plan: json(dir, m, &format!("{prefix}plan.json"))?.map(|(v, _)| v),
        pictures,
    })
}

/// A listed JSON file, parsed, with the manifest's run id, and its path; `None` if not
/// listed.
fn json(dir: &Path, m: &Manifest, rel: &str) -> Result<Option<(Value, PathBuf)>> {
    let Some(e) = m.entry(rel) else {
        return Ok(None);
    };
    let path = dir.join(rel);
    let bytes = m.read_listed(dir, e, MAX_JSON_BYTES, "a JSON report input")?;
    let v: Value = serde_json::from_slice(&bytes).map_err(|err| {
        anyhow::anyhow!(
            "{}: expected JSON, found invalid JSON at line {}, column {}",
            path.display(),
            err.line(),
            err.column()
        )
    })?;
    let id = v.get("run_id").and_then(Value::as_str);
    if id != Some(m.run_id.as_str()) {
        bail!(
            "{}: expected run_id {:?} of {MANIFEST_FILE_NAME}, found {}: the folder mixes \
             outputs of different runs",
            path.display(),
            m.run_id.as_str(),
            match id {
                Some(s) => format!("{:?}", s.chars().take(40).collect::<String>()),
                None => "none".into(),
            }
        );
    }
    Ok(Some((v, path)))
}

/// Runs `cutmap report DIR`.
pub fn run(dir: &Path) -> Result<()> {
    let m = Manifest::read(dir)?;
    let name = std::fs::canonicalize(dir)
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| dir.display().to_string());
    let path = write_html(dir, &name, &m)
        .with_context(|| format!("cannot write the report of {}", dir.display()))?;
    outln!("wrote {}", path.display());
    Ok(())
}

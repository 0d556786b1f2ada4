//! The saved map of a run (`map.cutmap`): who made it (the design's bytes, the map's
//! settings, the machine file), saved after each scan, continued by `--resume` scan by
//! scan against the run's own scans. The file format is `cutmap_io::mapfile`'s.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use cutmap_core::engine::RoadwayMap;
use cutmap_io::mapfile::{self, MapIdentity, MapMeta, ScanRecord};

/// What a saved map must have been made with to be continued: the design file's bytes,
/// the map's settings, the frame of the scans (`"roadway"` or `"mine"`) and the machine
/// file's hash when the scans came in the lidar frame.
pub fn identity(
    design_file: &Path,
    map: &RoadwayMap,
    frame: &str,
    machine_file: Option<&Path>,
) -> Result<MapIdentity> {
    let design_bytes = std::fs::read(design_file)
        .with_context(|| format!("cannot read {}", design_file.display()))?;
    let machine_hash = match machine_file {
        Some(m) => Some(mapfile::file_fingerprint(m)?.1),
        None => None,
    };
    Ok(MapIdentity::new(
        &design_bytes,
        mapfile::run_settings(map, frame, machine_hash),
    ))
}

/// The map file of a run: saved after each scan, loaded by `--resume`, matched scan by
/// scan against the run's scans.
pub struct MapStore {
    /// Where this run saves its map.
    path: PathBuf,
    /// Design file, as named (for messages).
    design_file: PathBuf,
    meta: MapMeta,
    /// Scans of the resumed map, in order.
    done: Vec<ScanRecord>,
    /// Scans of this run seen so far (done or mapped).
    seen: usize,
    /// The record of the scan being mapped.
    pending: Option<ScanRecord>,
    /// The map file `--resume` continues.
    resume: Option<PathBuf>,
    /// Scans in the map last saved.
    saved: usize,
}

impl MapStore {
    /// A store saving into `dir/map.cutmap` the map `map` of `design_file` (see
    /// [`identity`]), continuing `resume` if given.
    pub fn new(
        dir: &Path,
        design_file: &Path,
        map: &RoadwayMap,
        frame: &str,
        machine_file: Option<&Path>,
        resume: Option<PathBuf>,
    ) -> Result<MapStore> {
        Ok(MapStore {
            path: dir.join(mapfile::MAP_FILE_NAME),
            design_file: design_file.to_path_buf(),
            meta: MapMeta {
                identity: identity(design_file, map, frame, machine_file)?,
                scans: Vec::new(),
            },
            done: Vec::new(),
            seen: 0,
            pending: None,
            resume,
            saved: 0,
        })
    }

    /// With a map to resume, replaces `map` by the saved one (checked against this run's
    /// design and settings). `total`: the scans of this run.
    pub fn resume(&mut self, map: &mut RoadwayMap, total: usize) -> Result<()> {
        let Some(dir) = self.resume.clone() else {
            return Ok(());
        };
        let dir = &dir;
        let (loaded, meta) = mapfile::load_map(
            dir,
            map.design(),
            &self.design_file,
            map.grid().cell(),
            map.config(),
            &self.meta.identity,
        )?;
        // No scans at all: use the map as it was saved (plan --map).
        if meta.scans.len() > total && total > 0 {
            bail!(
                "{}: the map holds {} scans, this run gives only {total}; resume with the \
                 same scans (and more), in the same order",
                dir.display(),
                meta.scans.len()
            );
        }
        eprintln!(
            "resuming from {}: {} of {total} scans already in the map",
            dir.display(),
            meta.scans.len()
        );
        *map = loaded;
        if total == 0 {
            // The map as saved is this run's map (written again into the run's folder).
            self.meta.scans = meta.scans.clone();
        }
        self.done = meta.scans;
        Ok(())
    }

    /// The next scan of the run: `Ok(false)` if the resumed map already holds it (same
    /// path, size, content and pose), `Ok(true)` if it is to be mapped; an error if the
    /// run's scans diverge from the map's.
    pub fn begin(&mut self, file: &Path, pose: Option<[f64; 6]>) -> Result<bool> {
        let (size, hash) = mapfile::file_fingerprint(file)?;
        let path = std::fs::canonicalize(file)
            .unwrap_or_else(|_| file.to_path_buf())
            .display()
            .to_string();
        let rec = ScanRecord {
            path,
            size,
            hash,
            pose,
        };
        let n = self.seen;
        self.seen += 1;
        if let Some(d) = self.done.get(n) {
            if *d != rec {
                let what = if d.path != rec.path {
                    format!("file {} in the map, {} now", d.path, rec.path)
                } else if d.size != rec.size || d.hash != rec.hash {
                    format!(
                        "{} was {} bytes (hash {:016x}) when mapped, is {} bytes (hash {:016x}) now",
                        rec.path, d.size, d.hash, rec.size, rec.hash
                    )
                } else {
                    format!("pose {:?} in the map, {:?} now", d.pose, rec.pose)
                };
                bail!(
                    "cannot resume: scan {} of this run differs from scan {} of the map: {what}; \
                     resume with the same scans in the same order, or start a new map without --resume",
                    n + 1,
                    n + 1
                );
            }
            self.meta.scans.push(rec);
            return Ok(false);
        }
        self.pending = Some(rec);
        Ok(true)
    }

    /// The scan begun last is in `map`: saves the map with it.
    pub fn save(&mut self, map: &RoadwayMap) -> Result<()> {
        if let Some(r) = self.pending.take() {
            self.meta.scans.push(r);
        }
        mapfile::save_map(&self.path, map, &self.meta)
            .with_context(|| format!("cannot save the map {}", self.path.display()))?;
        self.saved = self.meta.scans.len();
        Ok(())
    }

    /// All scans are in: saves the map if the last save does not hold them all (a resumed
    /// run with no new scan).
    pub fn finish(&mut self, map: &RoadwayMap) -> Result<()> {
        if self.meta.scans.len() != self.saved {
            self.save(map)?;
        }
        Ok(())
    }
}

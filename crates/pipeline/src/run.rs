//! A run over files: every scan read (in chunks where it can be), placed in the roadway
//! frame, mapped by the one engine and the map saved after it. What the user sees of it
//! (progress, warnings, a sample of points for pictures) goes to an [`Observer`].

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use cutmap_core::design::Design;
use cutmap_core::engine::{RoadwayMap, ScanSummary};
use cutmap_core::filter::ScanFilter;
use cutmap_core::frames::{Body, Cloud, Lidar, Roadway, Transform};
use cutmap_io::config::{load_machine, MachineConfig};

use crate::settings::MapSettings;
use crate::source::{pose_record, Scans};
use crate::store::MapStore;

/// Points read at a time from a file in the roadway or mine frame: a survey file larger
/// than memory never has to be loaded whole.
pub const CHUNK_POINTS: usize = 1 << 20;

/// What a run tells as it goes. Every method does nothing by default.
pub trait Observer {
    /// Whether the observer wants the points ([`Observer::roadway_points`],
    /// [`Observer::lidar_points`]), also of scans already in a resumed map.
    fn wants_points(&self) -> bool {
        false
    }
    /// A group of `n` scans begins: the point files, then the scan list's.
    fn group_begins(&mut self, _n: usize) {}
    /// The group ends.
    fn group_ends(&mut self) {}
    /// A scan file begins; `points_hint`: its point count if the header says (else 0).
    fn scan_begins(&mut self, _file: &Path, _points_hint: u64) {}
    /// Points of the scan read so far.
    fn points_read(&mut self, _n: u64) {}
    /// The scan file has been read.
    fn scan_read(&mut self, _file: &Path) {}
    /// Points in the roadway frame, as read.
    fn roadway_points(&mut self, _design: &Design, _points: &[[f64; 3]]) {}
    /// A scan in the lidar frame with its mounting, pose and the map's filter.
    fn lidar_points(
        &mut self,
        _design: &Design,
        _cloud: &Cloud<Lidar>,
        _mount: &Transform<Lidar, Body>,
        _pose: &Transform<Body, Roadway>,
        _filter: &ScanFilter,
    ) {
    }
    /// The resumed map already holds this scan.
    fn already_in_map(&mut self, _file: &Path) {}
    /// The scan is in the map (or was kept out of it: see its faults) and the map saved.
    fn mapped(&mut self, _file: &Path, _summary: &ScanSummary) {}
}

/// A run of `detect` or `plan` over files.
pub struct Job {
    /// The design file, as named.
    pub design_file: PathBuf,
    /// The command's overrides of the map's settings (ranges given here win over the
    /// machine file's).
    pub settings: MapSettings,
    /// The scans.
    pub scans: Scans,
    /// The machine file without a scan list (`plan --pose`).
    pub machine_file: Option<PathBuf>,
    /// The folder the map is saved in after each scan.
    pub save_dir: PathBuf,
    /// The map file to continue.
    pub resume: Option<PathBuf>,
}

/// What a run made.
pub struct Mapped {
    /// The map.
    pub map: RoadwayMap,
    /// The machine file, if given.
    pub machine: Option<MachineConfig>,
    /// The machine's pose at the last scan of the scan list.
    pub last_pose: Option<Transform<Body, Roadway>>,
}

/// Maps every scan of `job` into `map` (built from the design and `job.settings` by
/// [`crate::build_map`]), saving the map after each.
pub fn run(job: Job, mut map: RoadwayMap, obs: &mut dyn Observer) -> Result<Mapped> {
    let Job {
        design_file,
        settings,
        scans,
        machine_file,
        save_dir,
        resume,
    } = job;
    // The machine file's settings go into the map before any scan is mapped (and into
    // the map's identity).
    if let Some(list) = &scans.list {
        let config = settings.with_machine(map.config(), &list.machine);
        if &config != map.config() {
            if !scans.files.is_empty() {
                bail!("give either positional scans or --scan-list, not both");
            }
            map = RoadwayMap::new(map.design(), map.grid().cell(), config)
                .context("machine file settings")?;
        }
    }
    let machine_of_list = scans.list.as_ref().map(|l| l.machine_file.as_path());
    let mut store = MapStore::new(
        &save_dir,
        &design_file,
        &map,
        scans.frame(),
        machine_of_list,
        resume,
    )?;
    store.resume(&mut map, scans.len())?;
    let want_points = obs.wants_points();
    obs.group_begins(scans.files.len());
    for path in &scans.files {
        // The format first: a device or an unknown file must not be hashed (or read).
        cutmap_io::detect_format(path)?;
        let fresh = store.begin(path, None)?;
        if !fresh && !want_points {
            obs.scan_read(path);
            obs.already_in_map(path);
            continue;
        }
        // Read in chunks (with the scan checks off and a face rule other than auto the
        // points go straight into the map).
        let hint = cutmap_io::point_count_hint(path)
            .ok()
            .flatten()
            .unwrap_or(0);
        obs.scan_begins(path, hint);
        let mut pending = map.begin_roadway_scan(None);
        let mut so_far = 0u64;
        let read = cutmap_io::read_points_chunked_with_progress(
            path,
            CHUNK_POINTS,
            &mut |chunk| {
                let c = match &scans.mine_to_roadway {
                    Some(t) => t.apply_cloud(&Cloud::assume_frame(chunk.xyz)),
                    None => Cloud::<Roadway>::assume_frame(chunk.xyz),
                };
                if want_points {
                    obs.roadway_points(map.design(), c.as_slice());
                }
                if fresh {
                    map.add_points(&mut pending, &c);
                }
                so_far += c.len() as u64;
                obs.points_read(so_far);
                Ok(())
            },
            &|_| {},
        )?;
        if read == 0 {
            bail!("{}: no points: expected at least one point", path.display());
        }
        obs.scan_read(path);
        if !fresh {
            obs.already_in_map(path);
            continue;
        }
        let s = map.finish_scan(pending);
        store.save(&map)?;
        obs.mapped(path, &s);
    }
    obs.group_ends();
    let mut last_pose = None;
    let machine = if let Some(list) = scans.list {
        obs.group_begins(list.entries.len());
        for e in &list.entries {
            cutmap_io::detect_format(&e.file).with_context(|| list.place(e))?;
            let fresh = store
                .begin(&e.file, Some(pose_record(e)))
                .with_context(|| list.place(e))?;
            if !fresh && !want_points {
                obs.scan_read(&e.file);
                obs.already_in_map(&e.file);
                continue;
            }
            let table = cutmap_io::read_points(&e.file).with_context(|| list.place(e))?;
            let pose = list.pose(e);
            let cloud = Cloud::<Lidar>::assume_frame(table.xyz);
            if want_points {
                obs.lidar_points(
                    map.design(),
                    &cloud,
                    &list.machine.mount,
                    &pose,
                    &map.config().filter,
                );
            }
            obs.scan_read(&e.file);
            if !fresh {
                obs.already_in_map(&e.file);
                continue;
            }
            let s = map.add_lidar_scan(&cloud, &list.machine.mount, &pose);
            store.save(&map)?;
            obs.mapped(&e.file, &s);
        }
        obs.group_ends();
        last_pose = list.entries.last().map(|e| list.pose(e));
        Some(list.machine)
    } else if let Some(p) = &machine_file {
        Some(load_machine(p)?)
    } else {
        None
    };
    store.finish(&map)?;
    Ok(Mapped {
        map,
        machine,
        last_pose,
    })
}

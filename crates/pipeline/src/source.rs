//! Where a run's scans come from and in which frame: point files already in the roadway
//! frame (or the mine frame, mapped by the design's placement), and a scan list of
//! lidar-frame files with the machine's pose at each, read with the machine file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use cutmap_core::frames::{Body, Mine, Roadway, Transform};
use cutmap_io::config::{entry_pose, load_machine, load_scan_list_with, MachineConfig, ScanEntry};
use cutmap_io::outdir::OutDir;

/// A run's scans.
pub struct Scans {
    /// Point files in the roadway frame, or in the mine frame with `mine_to_roadway`.
    pub files: Vec<PathBuf>,
    /// The design's placement, for files in the mine frame.
    pub mine_to_roadway: Option<Transform<Mine, Roadway>>,
    /// Lidar-frame scans with their poses.
    pub list: Option<ScanList>,
}

impl Scans {
    /// How many scans the run gives.
    pub fn len(&self) -> usize {
        self.files.len() + self.list.as_ref().map_or(0, |l| l.entries.len())
    }

    /// Whether the run gives no scan.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The frame the saved map names: `"mine"` for files placed by the design, else
    /// `"roadway"`.
    pub fn frame(&self) -> &'static str {
        if self.mine_to_roadway.is_some() {
            "mine"
        } else {
            "roadway"
        }
    }
}

/// A scan list read with its machine file.
pub struct ScanList {
    /// The list, as named.
    pub path: PathBuf,
    /// The machine file, as named.
    pub machine_file: PathBuf,
    /// The machine: lidar mounting, navigation convention, map settings.
    pub machine: MachineConfig,
    /// The scans, in order.
    pub entries: Vec<ScanEntry>,
}

impl ScanList {
    /// Reads `list` and `machine_file`; files of the list outside its folder are refused
    /// unless `allow_outside`, and files inside the run's output folder always.
    pub fn load(
        list: &Path,
        machine_file: &Path,
        allow_outside: bool,
        out: &OutDir,
    ) -> Result<ScanList> {
        let machine = load_machine(machine_file)?;
        let entries = load_scan_list_with(list, allow_outside)?;
        for e in &entries {
            out.refuse_inside(&e.file, "a scan")
                .with_context(|| format!("{}:{}", list.display(), e.line))?;
        }
        Ok(ScanList {
            path: list.to_path_buf(),
            machine_file: machine_file.to_path_buf(),
            machine,
            entries,
        })
    }

    /// The machine's pose at `entry`.
    pub fn pose(&self, entry: &ScanEntry) -> Transform<Body, Roadway> {
        entry_pose(entry, self.machine.pose_rotation)
    }

    /// Where `entry` is named, for messages: `list:line`.
    pub fn place(&self, entry: &ScanEntry) -> String {
        format!("{}:{}", self.path.display(), entry.line)
    }
}

/// The pose of a scan-list entry as the saved map records it: position (m), then the
/// three angles (degrees) as the list gives them.
pub fn pose_record(e: &ScanEntry) -> [f64; 6] {
    [
        e.position_m[0],
        e.position_m[1],
        e.position_m[2],
        e.angles_deg[0],
        e.angles_deg[1],
        e.angles_deg[2],
    ]
}

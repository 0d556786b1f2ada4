//! The map's settings as a command gives them: the design file's, then the command's
//! overrides, then (for scans in the lidar frame) the machine file's. One function builds
//! the map from them, so `detect`, `plan` and `live` map with the same cells.

use anyhow::{Context, Result};

use cutmap_core::classes::ClassRule;
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::FaceRule;
use cutmap_core::raster::CellSize;
use cutmap_io::config::{DesignConfig, MachineConfig};

/// What a command overrides of the design file's map settings; `None` keeps the file's.
/// The values are checked by the engine when the map is built (errors name the setting).
#[derive(Clone, Debug, Default)]
pub struct MapSettings {
    /// Cell size.
    pub cell: Option<CellSize>,
    /// Points a cell needs to count as occupied.
    pub min_hits: Option<u32>,
    /// Where the working face is.
    pub face: Option<FaceRule>,
    /// How far behind the face the map stops, m.
    pub face_setback_m: Option<f64>,
    /// Length of each reported section window, m.
    pub section_step_m: Option<f64>,
    /// The rule that decides a cell's class.
    pub rule: Option<ClassRule>,
    /// Raster margin beyond the outline's bounding box, m (the caller checks the
    /// alignment's clearance with it first).
    pub margin_m: Option<f64>,
    /// Returns nearer than this are dropped, m; kept over the machine file's.
    pub min_range_m: Option<f64>,
    /// Returns farther than this are dropped, m; kept over the machine file's.
    pub max_range_m: Option<f64>,
    /// Take every scan, even one the scan checks would keep out.
    pub no_scan_checks: bool,
}

impl MapSettings {
    /// The cell size and map settings of `design` with these overrides.
    pub fn resolve(&self, design: &DesignConfig) -> (CellSize, MapConfig) {
        let mut c = design.detect.clone();
        if let Some(n) = self.min_hits {
            c.min_hits = n;
        }
        if let Some(f) = self.face {
            c.filter.face = f;
        }
        if let Some(v) = self.face_setback_m {
            c.filter.face_setback_m = v;
        }
        if let Some(v) = self.section_step_m {
            c.section_step_m = v;
        }
        if let Some(r) = self.rule {
            c.rule = r;
        }
        if let Some(v) = self.margin_m {
            c.margin_m = v;
        }
        if let Some(v) = self.min_range_m {
            c.filter.min_range_m = v;
        }
        if self.no_scan_checks {
            c.faults.reject = false;
        }
        if let Some(v) = self.max_range_m {
            c.filter.max_range_m = v;
        }
        (self.cell.unwrap_or(design.cell), c)
    }

    /// The settings once the machine file's are in (lidar-frame scans: its body mask,
    /// ranges and scan checks); ranges given here win over the file's.
    pub fn with_machine(&self, base: &MapConfig, machine: &MachineConfig) -> MapConfig {
        machine.map_config(base, self.min_range_m.is_some(), self.max_range_m.is_some())
    }
}

/// The map of `design` with `settings` (and the machine file's, if given).
pub fn build_map(
    design: &DesignConfig,
    settings: &MapSettings,
    machine: Option<&MachineConfig>,
) -> Result<RoadwayMap> {
    let (cell, mut config) = settings.resolve(design);
    if let Some(m) = machine {
        config = settings.with_machine(&config, m);
    }
    RoadwayMap::new(&design.design, cell, config).context("invalid detection settings")
}

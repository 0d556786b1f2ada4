//! The live process behind the operator's page (`--http ADDR --users FILE`): the page's
//! geometry from the map, the operator's actions into the plan's [`Release`].

use cutmap_core::engine::RoadwayMap;
use cutmap_page::{Control, Geometry};

use crate::release::Release;

/// The page's drawing of the map's raster.
pub fn geometry(map: &RoadwayMap, name: &str) -> Geometry {
    let grid = map.grid();
    let outline = map.design().section.outline();
    let centre = |u: u32| (u as f64 + 0.5) * grid.u_bin_m();
    let tol = &map.design().tolerance;
    Geometry {
        slices: grid.slices(),
        slice_m: grid.cell().along,
        u_bins: grid.u_bins(),
        u_bin_m: grid.u_bin_m(),
        foot: (0..grid.u_bins())
            .map(|u| outline.point_at(centre(u)))
            .collect(),
        normal: (0..grid.u_bins())
            .map(|u| outline.normal_at(centre(u)))
            .collect(),
        band_under_m: tol.under_m,
        band_over_m: tol.over_m,
        name: name.to_string(),
    }
}

/// The operator's actions go to the release as they are.
impl Control for Release {
    fn approve(&self, user: &str, plan_id: u64) -> Result<String, String> {
        Release::approve(self, user, plan_id)
    }

    fn abort(&self, user: &str) -> Result<String, String> {
        Release::abort(self, user)
    }
}

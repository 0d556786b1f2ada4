//! What a cell is: its class under the paper's centre rule or the point rule, and the
//! classified cells every consumer reads (the planner, the reports, the pictures).

use crate::design::Station;
use crate::frames::{Point, Roadway};
use crate::raster::{CellKey, Zone};

/// A cell's class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CellClass {
    /// Within the tolerance band.
    Within = 0,
    /// Residual rock inside the design beyond −t_neg.
    Under = 1,
    /// Rock cut beyond the design beyond +t_pos.
    Over = 2,
    /// At or beyond the working face: not yet excavated, never under-excavation.
    NotExcavated = 3,
}

/// Which rule decides a cell's class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassRule {
    /// The paper's rule: the zone of the cell centre.
    Centre,
    /// The cell's own points: under if any point lies deeper than −t_neg, over if any
    /// lies beyond +t_pos.
    Points,
}

/// Cell counts per class.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ClassCounts {
    /// Under-excavated cells.
    pub under: u64,
    /// Over-excavated cells.
    pub over: u64,
    /// Cells within tolerance.
    pub within: u64,
    /// Cells at or beyond the working face.
    pub not_excavated: u64,
}

impl ClassCounts {
    /// Counts one more cell of class `c`.
    pub fn add(&mut self, c: CellClass) {
        match c {
            CellClass::Under => self.under += 1,
            CellClass::Over => self.over += 1,
            CellClass::Within => self.within += 1,
            CellClass::NotExcavated => self.not_excavated += 1,
        }
    }
}

/// One counted cell with its class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassifiedCell {
    /// Its address.
    pub key: CellKey,
    /// Its centre as a station.
    pub centre: Station,
    /// Its centre in the roadway frame.
    pub centre_roadway: Point<Roadway>,
    /// Zone of its centre (fixed by the design).
    pub zone: Zone,
    /// Its class under the configured rule.
    pub class: CellClass,
    /// Its class under the other rule.
    pub other_rule_class: CellClass,
    /// Its occupancy score (hits add, rays through it take off).
    pub score: u8,
    /// Points counted in it (at most [`crate::raster::CellPoints::MAX_POINTS`]).
    pub points: u32,
    /// δ of its centre, m.
    pub centre_delta_m: f64,
    /// Mean δ of its points, m (the centre's δ if it has none).
    pub mean_delta_m: f64,
    /// A point lay deeper than −t_neg.
    pub under_point: bool,
    /// A point lay beyond +t_pos.
    pub over_point: bool,
}

/// The class of a counted cell under both rules, `(centre rule, point rule)`: the zone
/// of its centre, and whether any of its points lay beyond the band.
pub fn classes_of(zone: Zone, under_point: bool, over_point: bool) -> (CellClass, CellClass) {
    let centre = match zone {
        Zone::Drivable => CellClass::Under,
        Zone::Undrivable => CellClass::Over,
        _ => CellClass::Within,
    };
    let points = if over_point {
        CellClass::Over
    } else if under_point {
        CellClass::Under
    } else {
        CellClass::Within
    };
    (centre, points)
}

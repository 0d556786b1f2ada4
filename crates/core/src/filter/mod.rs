//! Which returns of a scan are rock of this roadway: the one scan filter every command
//! uses (range limits, the machine's own body, free-space clearing, the working face),
//! with one set of defaults.

use crate::error::{within, CoreError, Result};

mod body;
pub use body::{BodyBox, BodyMask, BodyVerdict};

/// Where the working face is: cells at or beyond it are "not yet excavated".
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaceRule {
    /// No face in the scans (the whole design length is excavated).
    None,
    /// The face chainage is known, m.
    Given(f64),
    /// Find each scan's face: the first chainage where that scan's points cover
    /// [`ScanFilter::face_coverage`] of the drivable area within
    /// [`crate::raster::FACE_WINDOW_M`].
    Auto,
}

/// The range image's bin size a filter may ask for, degrees (what
/// [`crate::raster::RangeImage::new`] can honour: 1 mrad to 0.2 rad).
pub const CLEAR_BIN_DEG: (f64, f64) = (0.06, 11.0);

/// What of a scan reaches the map.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScanFilter {
    /// Lidar returns nearer than this are dropped, m.
    pub min_range_m: f64,
    /// Lidar returns farther than this are dropped, m.
    pub max_range_m: f64,
    /// The machine's own body, in the body frame (lidar scans: they come with the mount).
    pub body_mask: Vec<BodyBox>,
    /// Also drop the returns whose ray from the scanner passes through a box of the
    /// mask: the body's shadow, where mixed returns off its edges hang in free space
    /// ([`BodyMask`]).
    pub body_shadow: bool,
    /// Free-space clearing: a scan whose scanner position is known empties the cells it
    /// sees through, with hysteresis (a point adds 2 to its cell's score, a ray through
    /// it takes 1 off, up to 15).
    pub clearing: bool,
    /// Bin size of the range image used for clearing, degrees (about the scanner's
    /// angular step).
    pub clear_bin_deg: f64,
    /// Range noise allowed for before a ray counts as having passed a cell, m.
    pub clear_noise_m: f64,
    /// Where the working face is.
    pub face: FaceRule,
    /// Cells within this distance before the face belong to the face (a cut face is
    /// not flat), m.
    pub face_setback_m: f64,
    /// Fraction of the drivable area a scan must cover within 0.5 m of chainage for
    /// [`FaceRule::Auto`] to call it the face.
    pub face_coverage: f64,
}

impl Default for ScanFilter {
    fn default() -> Self {
        ScanFilter {
            min_range_m: 0.3,
            max_range_m: 80.0,
            body_mask: Vec::new(),
            body_shadow: true,
            clearing: true,
            clear_bin_deg: 0.25,
            clear_noise_m: 0.01,
            face: FaceRule::Auto,
            face_setback_m: 0.2,
            face_coverage: 0.5,
        }
    }
}

impl ScanFilter {
    /// Checks every setting; errors name the setting as the design file's `[detect]`
    /// section spells it.
    pub fn validate(&self) -> Result<()> {
        if let FaceRule::Given(s) = self.face {
            within("detect.face_chainage_m", s, -1.0e5, 1.0e5, "m")?;
        }
        within("detect.face_setback_m", self.face_setback_m, 0.0, 10.0, "m")?;
        within(
            "detect.face_coverage",
            self.face_coverage,
            0.01,
            1.0,
            "(fraction)",
        )?;
        within("detect.min_range_m", self.min_range_m, 0.0, 1.0e4, "m")?;
        within(
            "detect.max_range_m",
            self.max_range_m,
            self.min_range_m,
            1.0e5,
            "m",
        )?;
        if self.min_range_m >= self.max_range_m {
            return Err(CoreError::InvalidValue {
                field: "detect.min_range_m".into(),
                value: self.min_range_m,
                expected: format!("less than detect.max_range_m ({})", self.max_range_m),
            });
        }
        within(
            "detect.clear_bin_deg",
            self.clear_bin_deg,
            CLEAR_BIN_DEG.0,
            CLEAR_BIN_DEG.1,
            "degrees",
        )?;
        within("detect.clear_noise_m", self.clear_noise_m, 0.0, 1.0, "m")?;
        BodyBox::validate_all(&self.body_mask)
    }
}

//! The `surface` message: the as-built surface of a run of slices of the unrolled map, as
//! whole millimetres of δ per column — what a page or the office draws the map from.
//!
//! Why base64 of little-endian `i16` and not a JSON array: a metre of roadway at 5 cm cells
//! is 20 slices × some 340 columns, 6,800 numbers; as `i16` it is 13.6 kB (18 kB in
//! base64), as a JSON array about 30 kB to write and parse. The layout is the operator
//! page's `/api/map` rows (docs/page.md), one encoding of the map for every reader.

use base64::Engine as _;
use serde::{Deserialize, Serialize};

/// A column no scan has seen.
pub use cutmap_core::engine::UNSEEN_MM;

/// A run of slices is at most this many columns (a 1 m chunk at 1 cm cells of a 30 m
/// outline is 300,000).
pub const MAX_SURFACE_COLUMNS: u64 = 1 << 20;

/// The as-built δ of every column of slices `first_slice .. first_slice + slices`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SurfaceRows {
    /// The scan (`map_scan`) after which the slices were so.
    pub map_scan: u64,
    /// Slice length along the chainage, m (slice `i` covers `[i, i + 1) × slice_m`).
    pub slice_m: f64,
    /// Columns around the outline.
    pub u_bins: u32,
    /// Outline length per column, m.
    pub u_bin_m: f64,
    /// The first slice.
    pub first_slice: u32,
    /// Slices in the run.
    pub slices: u32,
    /// Base64 (standard alphabet, padded) of `slices × u_bins` little-endian `i16`, slice by
    /// slice: δ in mm, [`UNSEEN_MM`] where no scan has seen the column.
    pub delta_mm: String,
    /// The design file the machine maps with, as 16 hex digits of its XXH3-64 (the map
    /// file's design hash): a reader drawing on another design sees that it is another.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design_xxh3: Option<String>,
}

impl SurfaceRows {
    /// The run of `rows.len() / u_bins` slices from `first_slice`.
    pub fn new(
        map_scan: u64,
        (slice_m, u_bins, u_bin_m): (f64, u32, f64),
        first_slice: u32,
        rows: &[i16],
    ) -> SurfaceRows {
        let bytes: Vec<u8> = rows.iter().flat_map(|v| v.to_le_bytes()).collect();
        SurfaceRows {
            map_scan,
            slice_m,
            u_bins,
            u_bin_m,
            first_slice,
            slices: (rows.len() / u_bins.max(1) as usize) as u32,
            delta_mm: base64::engine::general_purpose::STANDARD.encode(bytes),
            design_xxh3: None,
        }
    }

    /// The δ of every column, mm, slice by slice; what does not hold together is named.
    pub fn rows(&self) -> Result<Vec<i16>, String> {
        let n = u64::from(self.slices) * u64::from(self.u_bins);
        if self.slices == 0 || self.u_bins == 0 || n > MAX_SURFACE_COLUMNS {
            return Err(format!(
                "surface: {} slices × {} columns: expected 1 to {MAX_SURFACE_COLUMNS} columns",
                self.slices, self.u_bins
            ));
        }
        let length = |m: f64| m > 0.0 && m.is_finite();
        if !length(self.slice_m) || !length(self.u_bin_m) {
            return Err(format!(
                "surface: slice_m {} and u_bin_m {}: expected lengths above 0",
                self.slice_m, self.u_bin_m
            ));
        }
        // The text is checked for length before it is decoded: a run's size is known.
        let want = (n as usize * 2).div_ceil(3) * 4;
        if self.delta_mm.len() != want {
            return Err(format!(
                "surface: delta_mm has {} characters, expected {want} (base64 of {} × {} i16)",
                self.delta_mm.len(),
                self.slices,
                self.u_bins
            ));
        }
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(&self.delta_mm)
            .map_err(|e| format!("surface: delta_mm: {e}"))?;
        Ok(bytes
            .chunks_exact(2)
            .map(|b| i16::from_le_bytes([b[0], b[1]]))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn rows_come_back_as_they_went(
            u_bins in 1u32..50,
            slices in 1usize..6,
            seed in proptest::collection::vec(any::<i16>(), 300),
        ) {
            let rows: Vec<i16> = seed.iter().cycle().take(slices * u_bins as usize).copied().collect();
            let s = SurfaceRows::new(7, (0.05, u_bins, 0.05), 40, &rows);
            prop_assert_eq!(s.slices as usize, slices);
            prop_assert_eq!(s.rows().unwrap(), rows);
        }
    }

    #[test]
    fn a_run_that_does_not_hold_together_is_named() {
        let good = SurfaceRows::new(1, (0.05, 3, 0.05), 0, &[1, 2, 3, 4, 5, 6]);
        let mut s = good.clone();
        s.slices = 3;
        assert!(
            s.rows().unwrap_err().contains("expected 24"),
            "{:?}",
            s.rows()
        );
        let mut s = good.clone();
        s.delta_mm.replace_range(0..1, "*");
        assert!(
            s.rows().unwrap_err().contains("delta_mm: Invalid"),
            "{:?}",
            s.rows()
        );
        let mut s = good.clone();
        s.u_bins = 0;
        assert!(s.rows().unwrap_err().contains("0 columns"));
        let mut s = good;
        s.slice_m = f64::NAN;
        assert!(s.rows().unwrap_err().contains("slice_m NaN"));
    }
}

//! The unrolled map told to the mine (`surface` messages, docs/messages.md): at each
//! snapshot, every chunk of slices (about 1 m) whose millimetres changed since it was last
//! sent, so the office keeps the roadway's as-built surface by date. Sent at the snapshot
//! (every `snapshot_every_scans` scans or `snapshot_every`), not after every scan: a scan
//! moves the mean of most columns in view by a millimetre, and a window of 14 m sent after
//! every scan would be some 250 kB a scan.

use cutmap_core::engine::{delta_mm, Column, UNSEEN_MM};
use cutmap_core::raster::RasterGrid;
use cutmap_messages::SurfaceRows;

/// What was last sent of every column.
pub struct SurfaceOut {
    /// (slice length, columns, column length).
    geometry: (f64, u32, f64),
    slices: u32,
    /// Slices per message.
    chunk: u32,
    /// The millimetres last sent (or [`UNSEEN_MM`]), slice by slice.
    sent: Vec<i16>,
    /// The design file's hash, as the messages carry it.
    design_xxh3: String,
}

impl SurfaceOut {
    /// Nothing sent yet of a map of `grid`: the first call sends every chunk a scan saw.
    pub fn new(grid: &RasterGrid, design_hash: u64) -> SurfaceOut {
        let slice_m = grid.cell().along;
        SurfaceOut {
            geometry: (slice_m, grid.u_bins(), grid.u_bin_m()),
            slices: grid.slices(),
            chunk: ((1.0 / slice_m).round() as u32).max(1),
            sent: vec![UNSEEN_MM; grid.slices() as usize * grid.u_bins() as usize],
            design_xxh3: format!("{design_hash:016x}"),
        }
    }

    /// The chunks whose millimetres differ in `columns` (every column of the map, as after
    /// scan `map_scan`) from what was sent; they count as sent from now on.
    pub fn changed(&mut self, map_scan: u64, columns: &[Column]) -> Vec<SurfaceRows> {
        let nu = self.geometry.1 as usize;
        let mut now = vec![UNSEEN_MM; self.sent.len()];
        for c in columns {
            let (i, u) = (c.i as usize, c.u_bin as usize);
            if c.i >= 0 && i < self.slices as usize && u < nu {
                if let Some(mm) = delta_mm(c.delta) {
                    now[i * nu + u] = mm;
                }
            }
        }
        let mut out = Vec::new();
        for first in (0..self.slices).step_by(self.chunk as usize) {
            let last = (first + self.chunk).min(self.slices);
            let r = first as usize * nu..last as usize * nu;
            if now[r.clone()] != self.sent[r.clone()] {
                let mut rows = SurfaceRows::new(map_scan, self.geometry, first, &now[r.clone()]);
                rows.design_xxh3 = Some(self.design_xxh3.clone());
                out.push(rows);
                self.sent[r.clone()].copy_from_slice(&now[r]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
    use cutmap_core::raster::CellSize;

    fn column(i: i32, u_bin: u32, delta: f64) -> Column {
        Column {
            i,
            u_bin,
            delta,
            points: 1,
            band_under_m: 0.0,
            band_over_m: 0.0,
            area_m2: 0.0,
        }
    }

    #[test]
    fn only_chunks_whose_millimetres_changed_go_out() {
        let rect = Shape::Rectangle {
            width: 4.2,
            height: 3.2,
        };
        let design = Design::new(
            Alignment::straight(20.0).unwrap(),
            Section::new("section", rect).unwrap(),
            Tolerance::default(),
        )
        .unwrap();
        let grid = RasterGrid::new(&design, CellSize::cube(0.1).unwrap(), 0.3).unwrap();
        let mut s = SurfaceOut::new(&grid, 0xabc);
        let nu = grid.u_bins() as usize;
        // Slices 3 and 25: chunks 0 (slices 0..10) and 2 (20..30).
        let first = s.changed(1, &[column(3, 2, 0.0123), column(25, 0, -0.2)]);
        assert_eq!(
            first.iter().map(|r| r.first_slice).collect::<Vec<_>>(),
            [0, 20]
        );
        let rows = first[0].rows().unwrap();
        assert_eq!(rows.len(), 10 * nu);
        assert_eq!(first[0].design_xxh3.as_deref(), Some("0000000000000abc"));
        assert_eq!(rows[3 * nu + 2], 12);
        assert_eq!(rows.iter().filter(|&&v| v != UNSEEN_MM).count(), 1);
        // 0.4 mm more is the same millimetre: nothing; slice 25 unseen again: chunk 2.
        assert!(s
            .changed(2, &[column(3, 2, 0.0124), column(25, 0, -0.2)])
            .is_empty());
        let again = s.changed(3, &[column(3, 2, 0.0124)]);
        assert_eq!(again.len(), 1);
        assert_eq!((again[0].first_slice, again[0].map_scan), (20, 3));
        assert!(again[0].rows().unwrap().iter().all(|&v| v == UNSEEN_MM));
    }
}

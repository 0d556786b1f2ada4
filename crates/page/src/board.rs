//! What the page shows, as the live process last published it: the state (its
//! `state.json`, as text) and the unrolled map (the as-built δ of every column, mm).
//!
//! The live process publishes; the page's handlers read. The state goes out to every
//! open page as a server-sent event (a `watch` channel: a slow page skips to the newest
//! state, never queues). The unrolled map is kept whole here, with a version per slice,
//! so a page fetches only the slices that changed since the version it holds
//! (`GET /api/map?since=V`): after the first load, a scan costs the page the window the
//! scan re-reported, not the roadway's length.

use std::sync::{Arc, Mutex};

use serde::Serialize;
use tokio::sync::watch;

/// A column no scan has seen (the engine's mark, as the published surface has it too).
pub use cutmap_core::engine::UNSEEN_MM as UNSEEN;

/// The roadway's geometry as the page draws it (sent once).
#[derive(Clone, Debug, Serialize)]
pub struct Geometry {
    /// Slices along the chainage.
    pub slices: u32,
    /// Slice length, m (slice `i` covers `[i, i + 1) × slice_m`).
    pub slice_m: f64,
    /// Columns around the outline.
    pub u_bins: u32,
    /// Outline length per column, m.
    pub u_bin_m: f64,
    /// Section (y, z) of each column's foot on the design outline, m.
    pub foot: Vec<[f64; 2]>,
    /// Outward unit normal of the outline at each foot.
    pub normal: Vec<[f64; 2]>,
    /// Tolerance band inside the outline, m (under-excavation beyond it).
    pub band_under_m: f64,
    /// Tolerance band outside the outline, m.
    pub band_over_m: f64,
    /// Design name or file, for the page's title.
    pub name: String,
}

struct Grid {
    u_bins: usize,
    cells: Vec<i16>,
    slice_version: Vec<u32>,
    version: u32,
}

/// The published state and map.
pub struct Board {
    geometry: Geometry,
    state: watch::Sender<Arc<str>>,
    grid: Mutex<Grid>,
}

impl Board {
    /// An empty board for `geometry`.
    pub fn new(geometry: Geometry) -> Board {
        let (tx, _) = watch::channel(Arc::<str>::from("{}"));
        let n = geometry.slices as usize * geometry.u_bins as usize;
        Board {
            grid: Mutex::new(Grid {
                u_bins: geometry.u_bins as usize,
                cells: vec![UNSEEN; n],
                slice_version: vec![0; geometry.slices as usize],
                version: 0,
            }),
            geometry,
            state: tx,
        }
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Publishes a new state (JSON text).
    pub fn publish_state(&self, json: String) {
        self.state.send_replace(Arc::from(json));
    }

    /// The newest state.
    pub fn state(&self) -> Arc<str> {
        self.state.borrow().clone()
    }

    /// A receiver of every newer state.
    pub fn subscribe(&self) -> watch::Receiver<Arc<str>> {
        self.state.subscribe()
    }

    /// Replaces slices `[from, to)` of the unrolled map by `columns` (slice, column, δ in
    /// m); a column of those slices not given becomes unseen. Columns outside the range or
    /// the grid are ignored. Only the slices whose millimetres changed are marked new.
    pub fn publish_columns(
        &self,
        from: u32,
        to: u32,
        columns: impl IntoIterator<Item = (u32, u32, f64)>,
    ) {
        let mut g = self.grid.lock().unwrap_or_else(|e| e.into_inner());
        let slices = g.slice_version.len() as u32;
        let (from, to) = (from.min(slices), to.min(slices));
        if from >= to {
            return;
        }
        let nu = g.u_bins;
        let mut rows = vec![UNSEEN; (to - from) as usize * nu];
        for (i, u, delta) in columns {
            if i < from || i >= to || u as usize >= nu {
                continue;
            }
            if let Some(mm) = cutmap_core::engine::delta_mm(delta) {
                rows[(i - from) as usize * nu + u as usize] = mm;
            }
        }
        // Only rows that differ get the new version: a page fetches what changed.
        let v = g.version.wrapping_add(1).max(1);
        let mut any = false;
        for (k, row) in rows.chunks_exact(nu).enumerate() {
            let i = from as usize + k;
            let old = &mut g.cells[i * nu..(i + 1) * nu];
            if old != row {
                old.copy_from_slice(row);
                g.slice_version[i] = v;
                any = true;
            }
        }
        if any {
            g.version = v;
        }
    }

    /// The slices changed after version `since`, encoded for the page: little-endian
    /// `u32 version, u32 u_bins, u32 rows`, then per row `u32 slice` and `u_bins × i16`
    /// (mm; [`UNSEEN`] where no scan has seen the column).
    pub fn map_since(&self, since: u32) -> Vec<u8> {
        let g = self.grid.lock().unwrap_or_else(|e| e.into_inner());
        // A page that holds a version from before a restart (or a wrapped counter) gets
        // everything.
        let since = if since > g.version { 0 } else { since };
        let rows: Vec<usize> = (0..g.slice_version.len())
            .filter(|&i| g.slice_version[i] > since)
            .collect();
        let mut out = Vec::with_capacity(12 + rows.len() * (4 + 2 * g.u_bins));
        out.extend_from_slice(&g.version.to_le_bytes());
        out.extend_from_slice(&(g.u_bins as u32).to_le_bytes());
        out.extend_from_slice(&(rows.len() as u32).to_le_bytes());
        for i in rows {
            out.extend_from_slice(&(i as u32).to_le_bytes());
            for v in &g.cells[i * g.u_bins..(i + 1) * g.u_bins] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> Geometry {
        Geometry {
            slices: 10,
            slice_m: 0.1,
            u_bins: 3,
            u_bin_m: 1.0,
            foot: vec![[0.0, 0.0]; 3],
            normal: vec![[0.0, 1.0]; 3],
            band_under_m: 0.05,
            band_over_m: 0.1,
            name: "t".into(),
        }
    }

    fn rows(b: &[u8]) -> Vec<(u32, Vec<i16>)> {
        let u = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let (nu, n) = (u(4) as usize, u(8) as usize);
        (0..n)
            .map(|r| {
                let o = 12 + r * (4 + 2 * nu);
                let v = (0..nu)
                    .map(|k| {
                        i16::from_le_bytes(b[o + 4 + 2 * k..o + 6 + 2 * k].try_into().unwrap())
                    })
                    .collect();
                (u(o), v)
            })
            .collect()
    }

    #[test]
    fn only_the_slices_changed_since_a_version_are_sent() {
        let b = Board::new(geometry());
        let v0 = u32::from_le_bytes(b.map_since(0)[0..4].try_into().unwrap());
        assert_eq!(v0, 0);
        b.publish_columns(
            2,
            4,
            [(2, 0, 0.0123), (3, 2, -0.2), (7, 0, 1.0), (3, 9, 1.0)],
        );
        let all = rows(&b.map_since(0));
        assert_eq!(all.len(), 2, "slices 2 and 3");
        assert_eq!(all[0], (2, vec![12, UNSEEN, UNSEEN]));
        assert_eq!(all[1], (3, vec![UNSEEN, UNSEEN, -200]));
        b.publish_columns(3, 5, [(4, 1, 0.5)]);
        let newer = rows(&b.map_since(1));
        assert_eq!(newer.iter().map(|r| r.0).collect::<Vec<_>>(), vec![3, 4]);
        assert_eq!(newer[0].1, vec![UNSEEN; 3], "slice 3 re-reported empty");
        assert_eq!(rows(&b.map_since(2)).len(), 0);
        assert_eq!(
            rows(&b.map_since(99)).len(),
            3,
            "a version from another run: all"
        );
    }
}

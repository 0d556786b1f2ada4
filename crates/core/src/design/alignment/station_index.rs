//! A spatial index for the station search ([`super::Alignment::locate`]): which elements'
//! section planes can hold the nearest station of a point, without trying all of them.
//!
//! The linear search tries every element and keeps the "inside" station with the least
//! `y² + z²`. That value is the squared distance from the point to the station's
//! centreline point, which lies on the element, so it is at least the squared distance
//! from the point to the element's bounding box. Visiting the elements in order of box
//! distance (an R-tree, `rstar`) and stopping once a box is farther than the best station
//! found gives the same station as the linear search, in O(log n) for points near the
//! alignment. Ties keep the lower element index, as the linear search does.
//!
//! The first and last elements are always tried: their straight extensions beyond the
//! ends are not in any box. The joints between elements (for the fallback on the outside
//! of a vertical kink, where no section plane holds the point) are indexed as points.

use rstar::primitives::{GeomWithData, Rectangle};
use rstar::RTree;

use super::Element;

/// Box padding, m: covers rounding in the centreline points (and the 1e-9 m tolerance of
/// the inside test), so a box distance never exceeds a computed station's distance.
fn pad(extent: f64) -> f64 {
    1e-6 + 1e-12 * extent
}

#[derive(Clone, Debug, Default)]
pub(super) struct StationIndex {
    /// Boxes of the interior elements (not the first or last), with the element index.
    boxes: RTree<GeomWithData<Rectangle<[f64; 3]>, u32>>,
    /// Centreline points of the joints, with the joint index (joint `j` starts element
    /// `j`; joint `n` ends the last one).
    joints: RTree<GeomWithData<[f64; 3], u32>>,
}

impl StationIndex {
    /// `joints[j]` is the centreline point at joint `j`, as `Alignment::frame_at` gives it.
    pub(super) fn build(elements: &[Element], joints: &[[f64; 3]]) -> StationIndex {
        let n = elements.len();
        let boxes = if n > 2 {
            RTree::bulk_load(
                (1..n - 1)
                    .map(|i| GeomWithData::new(element_box(&elements[i]), i as u32))
                    .collect(),
            )
        } else {
            RTree::new()
        };
        let joints = RTree::bulk_load(
            joints
                .iter()
                .enumerate()
                .map(|(j, p)| GeomWithData::new(*p, j as u32))
                .collect(),
        );
        StationIndex { boxes, joints }
    }

    /// Interior elements whose box lies within `sqrt(d2)` of `p` would be visited in order
    /// of box distance; `visit(i)` returns the best squared distance found so far, and the
    /// walk stops at the first box beyond it.
    pub(super) fn walk(&self, p: [f64; 3], mut visit: impl FnMut(usize) -> f64, mut best: f64) {
        for (item, lb2) in self.boxes.nearest_neighbor_iter_with_distance_2(p) {
            if lb2 > best * (1.0 + 1e-12) {
                break;
            }
            best = visit(item.data as usize);
        }
    }

    /// Joints in order of distance from `p`, with the squared distance the tree computed;
    /// the caller stops once it has what it needs.
    pub(super) fn joints_by_distance(
        &self,
        p: [f64; 3],
    ) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.joints
            .nearest_neighbor_iter_with_distance_2(p)
            .map(|(g, d2)| (g.data as usize, d2))
    }
}

/// Bounding box of an element's centreline, padded: the end points, and for a curve the
/// points where the plan azimuth passes a multiple of 90° (the extremes in x and y).
fn element_box(e: &Element) -> Rectangle<[f64; 3]> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut add = |t: f64| {
        let (c, _, _, _) = e.frame(t);
        for k in 0..3 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    };
    add(0.0);
    add(e.length);
    if let Some(p) = &e.piece {
        // Samples every length/32, and the most the centreline can bow between two
        // samples (the sagitta, step² · curvature / 8) as padding.
        let n = 32;
        let step = e.length / n as f64;
        for k in 1..n {
            add(k as f64 * step);
        }
        let bow = step * step * p.max_curvature() / 8.0 * (1.0 + 1e-9);
        let extent = lo
            .iter()
            .chain(hi.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let d = pad(extent) + bow;
        return Rectangle::from_corners(
            [lo[0] - d, lo[1] - d, lo[2] - d],
            [hi[0] + d, hi[1] + d, hi[2] + d],
        );
    }
    if e.kappa != 0.0 {
        let rate = e.kappa * e.grade_cos; // plan azimuth per metre of chainage
        let (a0, a1) = (e.azimuth0, e.azimuth0 + rate * e.length);
        let quarter = std::f64::consts::FRAC_PI_2;
        let (from, to) = (a0.min(a1), a0.max(a1));
        let mut k = (from / quarter).ceil();
        // At most four extremes per turn, and a turn is at most 360° (Alignment::new).
        while k * quarter <= to && k <= (from / quarter).ceil() + 8.0 {
            add((k * quarter - a0) / rate);
            k += 1.0;
        }
    }
    let extent = lo
        .iter()
        .chain(hi.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()))
        + e.kappa.abs().recip().min(1e12);
    let d = pad(extent);
    Rectangle::from_corners(
        [lo[0] - d, lo[1] - d, lo[2] - d],
        [hi[0] + d, hi[1] + d, hi[2] + d],
    )
}

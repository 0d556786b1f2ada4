//! Refusing an alignment that comes back within the raster's reach of itself (a loop, a
//! hairpin too tight for the section): two stretches of raster would then claim the same
//! rock, and the station search would hand points to whichever centreline is nearer.
//!
//! A pair of chainages `s1 < s2` overlaps when their centreline points are closer than
//! the reach although the centreline between them left `c(s1)` (went farther than the
//! reach) or turned around (a net turn in plan of more than 180°, as a loop does that
//! never leaves). The centreline is sampled every quarter reach; an R-tree of the samples
//! (`rstar`) finds the samples near each one, so the check is O(n log n) in the samples.
//! A candidate pair is refined to its closest approach within half a sample step of each
//! sample before it is judged; "left" is judged two steps beyond the reach so that the
//! refinement cannot bring back a neighbour on the same stretch. An approach can thus be
//! missed only where the centreline left by less than half a reach and came back.

use std::f64::consts::PI;

use rstar::primitives::GeomWithData;
use rstar::RTree;

use super::Alignment;
use crate::error::{CoreError, Result};

/// Most centreline samples held (about 40 bytes each); a longer alignment is sampled more
/// coarsely.
const MAX_SAMPLES: f64 = 4.0e6;

impl Alignment {
    /// Checks that the alignment does not come within `half_diagonal_m + margin_m` (the
    /// raster's reach: the section's half-diagonal plus the raster margin) of itself.
    /// `field` prefixes the element named in the error (e.g. `alignment.element`).
    pub fn check_clearance(&self, field: &str, half_diagonal_m: f64, margin_m: f64) -> Result<()> {
        let reach = half_diagonal_m + margin_m;
        if !(reach.is_finite() && reach > 0.0) {
            return Ok(());
        }
        let h = (reach / 4.0).max(self.length / MAX_SAMPLES);
        let n = (self.length / h).ceil() as usize;
        let chain: Vec<f64> = (0..=n).map(|k| (k as f64 * h).min(self.length)).collect();
        let pts: Vec<[f64; 3]> = chain.iter().map(|&s| self.frame_at(s).0).collect();
        let tree = RTree::bulk_load(
            pts.iter()
                .enumerate()
                .map(|(k, p)| GeomWithData::new(*p, k))
                .collect(),
        );
        let away = reach + 2.0 * h;
        let probe = (reach + h).powi(2);
        // Net plan turn from the opening to each sample, rad (unwrapped).
        let mut before = Vec::with_capacity(self.elements.len());
        let mut acc = 0.0;
        for e in &self.elements {
            before.push(acc);
            acc += e.turn(e.length);
        }
        let turn: Vec<f64> = chain
            .iter()
            .map(|&s| {
                let i = self.element_index(s);
                let e = &self.elements[i];
                before[i] + e.turn((s - e.s0).clamp(0.0, e.length))
            })
            .collect();
        // A path that wanders this long inside the ball without leaving or turning around
        // has crossed itself; stop walking there (bounds the walk).
        let wander = 4.0 * PI * away;
        for k in 0..=n {
            let mut e = k + 1;
            while e <= n
                && dist(pts[e], pts[k]) < away
                && (turn[e] - turn[k]).abs() <= PI
                && chain[e] - chain[k] < wander
            {
                e += 1;
            }
            if e > n {
                continue;
            }
            // The closest approach near this sample, over every stretch that came back.
            let mut later: Vec<usize> = tree
                .locate_within_distance(pts[k], probe)
                .map(|g| g.data)
                .filter(|&j| j >= e)
                .collect();
            later.sort_unstable();
            let closest = later
                .into_iter()
                .map(|j| self.closest_near(chain[k], chain[j], h / 2.0))
                .fold(None, |b: Option<(f64, f64, f64)>, c| match b {
                    Some(b) if b.2 <= c.2 => Some(b),
                    _ => Some(c),
                });
            if let Some((s1, s2, d)) = closest.filter(|c| c.2 < reach) {
                let (i1, i2) = (self.element_index(s1), self.element_index(s2));
                return Err(CoreError::Alignment {
                    field: format!("{field}[{i2}]"),
                    message: format!(
                        "the centreline at chainage {s2:.2} m comes within {d:.2} m of itself at chainage {s1:.2} m (element {i1}): closer than the raster's reach of {reach:.2} m (section half-diagonal {half_diagonal_m:.2} m + margin {margin_m:.2} m), so its sections would overlap"
                    ),
                });
            }
        }
        Ok(())
    }

    /// Index of the element holding chainage `s`.
    fn element_index(&self, s: f64) -> usize {
        self.elements
            .partition_point(|e| e.s0 <= s)
            .saturating_sub(1)
    }

    /// Closest approach of the centreline near `s1` and near `s2` (each within `w`,
    /// clamped to the alignment): alternating golden-section searches, m.
    fn closest_near(&self, s1: f64, s2: f64, w: f64) -> (f64, f64, f64) {
        let range = |s: f64| ((s - w).max(0.0), (s + w).min(self.length));
        let (r1, r2) = (range(s1), range(s2));
        let (mut a, mut b) = (s1, s2);
        for _ in 0..3 {
            let pb = self.frame_at(b).0;
            a = golden(r1, |s| dist(self.frame_at(s).0, pb));
            let pa = self.frame_at(a).0;
            b = golden(r2, |s| dist(self.frame_at(s).0, pa));
        }
        let d = dist(self.frame_at(a).0, self.frame_at(b).0);
        // The samples themselves may be closer than the refined pair (a flat minimum).
        let d0 = dist(self.frame_at(s1).0, self.frame_at(s2).0);
        if d0 <= d {
            (s1, s2, d0)
        } else {
            (a, b, d)
        }
    }
}

/// Minimiser of `f` over `[lo, hi]` by golden-section search (24 steps: 1e-5 of the
/// interval, far below a sample step).
fn golden(r: (f64, f64), f: impl Fn(f64) -> f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = r;
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..24 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    if f1 <= f2 {
        x1
    } else {
        x2
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

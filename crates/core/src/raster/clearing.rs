//! Free-space clearing by projecting cells into the scan's range image.
//!
//! A scan's returns are binned by direction from the scanner (a cube map: six faces of
//! square bins, no trigonometry per point); each bin keeps its ray count and its nearest
//! return. An occupied cell near the scanner is *seen through* when every ray in the bins
//! around its centre's direction ends beyond the point where that direction leaves the
//! cell (plus the range noise): the space the cell holds is empty now. The map's
//! hysteresis (`RasterMap::miss`) decides when that empties the cell.
//!
//! Chosen over stepping every ray through the grid (Amanatides–Woo) because the work is
//! per occupied cell near the scanner, not per cell crossed by every ray: `cutmap-bench`
//! measures both.

/// A cube-map range image of one scan, in the scan's own frame, around its origin.
#[derive(Clone, Debug)]
pub struct RangeImage {
    n: usize,
    inv_bin: f64,
    bin_rad: f64,
    /// Per bin: rays, and the nearest return's range (m).
    count: Vec<u16>,
    nearest: Vec<f32>,
}

impl RangeImage {
    /// An empty image with square bins of about `bin_deg` degrees at the face centres.
    pub fn new(bin_deg: f64) -> RangeImage {
        let bin_rad = bin_deg.to_radians().clamp(1e-3, 0.2);
        // A face spans ±45°, i.e. tan ∈ [−1, 1].
        let n = ((2.0 / bin_rad).ceil() as usize).clamp(8, 2048);
        RangeImage {
            n,
            inv_bin: n as f64 / 2.0,
            bin_rad,
            count: vec![0; 6 * n * n],
            nearest: vec![f32::INFINITY; 6 * n * n],
        }
    }

    /// Bin angle, rad.
    pub fn bin_rad(&self) -> f64 {
        self.bin_rad
    }

    #[inline]
    fn face_uv(&self, v: [f64; 3]) -> Option<(usize, f64, f64)> {
        let (ax, ay, az) = (v[0].abs(), v[1].abs(), v[2].abs());
        let (face, m, a, b) = if ax >= ay && ax >= az {
            (if v[0] > 0.0 { 0 } else { 1 }, ax, v[1], v[2])
        } else if ay >= az {
            (if v[1] > 0.0 { 2 } else { 3 }, ay, v[0], v[2])
        } else {
            (if v[2] > 0.0 { 4 } else { 5 }, az, v[0], v[1])
        };
        if m.is_nan() || m <= 0.0 {
            return None;
        }
        let u = (a / m + 1.0) * self.inv_bin;
        let w = (b / m + 1.0) * self.inv_bin;
        Some((face, u, w))
    }

    #[inline]
    fn bin(&self, face: usize, u: isize, w: isize) -> Option<usize> {
        let n = self.n as isize;
        (u >= 0 && w >= 0 && u < n && w < n)
            .then(|| (face * self.n + w as usize) * self.n + u as usize)
    }

    /// Adds one return at `v` (relative to the scan origin, m).
    #[inline]
    pub fn add(&mut self, v: [f64; 3]) {
        if let Some((face, u, w)) = self.face_uv(v) {
            if let Some(b) = self.bin(face, u as isize, w as isize) {
                let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() as f32;
                self.count[b] = self.count[b].saturating_add(1);
                if r < self.nearest[b] {
                    self.nearest[b] = r;
                }
            }
        }
    }

    fn direction(&self, face: usize, u: isize, w: isize) -> [f64; 3] {
        let a = (u as f64 + 0.5) / self.inv_bin - 1.0;
        let b = (w as f64 + 0.5) / self.inv_bin - 1.0;
        let d = match face {
            0 => [1.0, a, b],
            1 => [-1.0, a, b],
            2 => [a, 1.0, b],
            3 => [a, -1.0, b],
            4 => [a, b, 1.0],
            _ => [a, b, -1.0],
        };
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        [d[0] / n, d[1] / n, d[2] / n]
    }

    /// Rays that passed through a cell: over the bins within `half_angle` (rad) of the
    /// direction `v` (the cell centre, relative to the origin), `exit_of(direction)` says
    /// where a ray of that bin's direction leaves the cell (`None`: it misses the cell).
    /// Returns the rays of the bins whose every return lies beyond their exit plus
    /// `noise_m`, or 0 as soon as one bin holds a return inside or before the cell.
    pub fn rays_beyond(
        &self,
        v: [f64; 3],
        half_angle: f64,
        noise_m: f64,
        exit_of: impl Fn([f64; 3]) -> Option<f64>,
    ) -> u32 {
        let Some((face, u, w)) = self.face_uv(v) else {
            return 0;
        };
        let win = ((half_angle / self.bin_rad).ceil() as isize).clamp(0, 8);
        let (u, w) = (u as isize, w as isize);
        let mut rays = 0u32;
        for dw in -win..=win {
            for du in -win..=win {
                let Some(b) = self.bin(face, u + du, w + dw) else {
                    continue;
                };
                let c = self.count[b];
                if c == 0 {
                    continue;
                }
                let Some(exit) = exit_of(self.direction(face, u + du, w + dw)) else {
                    continue;
                };
                if (self.nearest[b] as f64) <= exit + noise_m {
                    return 0;
                }
                rays += c as u32;
            }
        }
        rays
    }
}

/// Where a ray from `o` along the unit direction `d` leaves the axis-aligned box of
/// half-sizes `half` centred at `c` (slab test), or `None` if it misses the box; m.
pub fn box_exit(o: [f64; 3], d: [f64; 3], c: [f64; 3], half: [f64; 3]) -> Option<f64> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        let (lo, hi) = (c[a] - half[a] - o[a], c[a] + half[a] - o[a]);
        if d[a].abs() < 1e-12 {
            if lo > 0.0 || hi < 0.0 {
                return None;
            }
        } else {
            let (p, q) = (lo / d[a], hi / d[a]);
            t0 = t0.max(p.min(q));
            t1 = t1.min(p.max(q));
        }
    }
    (t0 <= t1 && t1 > 0.0).then_some(t1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_exit_by_hand() {
        let e = box_exit([0.0; 3], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.05; 3]).unwrap();
        assert!((e - 5.05).abs() < 1e-12);
        let d = [0.5f64.sqrt(), 0.5f64.sqrt(), 0.0];
        let e = box_exit([0.0; 3], d, [3.0, 3.0, 0.0], [0.05; 3]).unwrap();
        assert!((e - 3.05 * 2f64.sqrt()).abs() < 1e-9);
        assert!(box_exit([0.0; 3], [0.0, 1.0, 0.0], [5.0, 0.0, 0.0], [0.05; 3]).is_none());
    }

    #[test]
    fn rays_beyond_counts_only_rays_that_passed() {
        let mut img = RangeImage::new(0.25);
        for k in 0..5 {
            img.add([10.0, 0.001 * k as f64, 0.0]);
        }
        let cell = |d: [f64; 3]| box_exit([0.0; 3], d, [5.0, 0.0, 0.0], [0.05; 3]);
        assert_eq!(img.rays_beyond([5.0, 0.0, 0.0], 0.0, 0.01, cell), 5);
        let far = |d: [f64; 3]| box_exit([0.0; 3], d, [10.2, 0.0, 0.0], [0.5; 3]);
        assert_eq!(
            img.rays_beyond([10.2, 0.0, 0.0], 0.0, 0.01, far),
            0,
            "rays ending in the cell"
        );
        img.add([4.0, 0.0, 0.0]);
        assert_eq!(
            img.rays_beyond([5.0, 0.0, 0.0], 0.0, 0.01, cell),
            0,
            "an occluded cell is not cleared"
        );
        let side = |d: [f64; 3]| box_exit([0.0; 3], d, [0.0, 5.0, 0.0], [0.05; 3]);
        assert_eq!(
            img.rays_beyond([0.0, 5.0, 0.0], 0.01, 0.01, side),
            0,
            "no rays there"
        );
    }
}

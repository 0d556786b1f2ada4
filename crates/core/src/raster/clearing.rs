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
    inv_bin_rad: f64,
    /// Per bin: rays, and the nearest return's range (m).
    count: Vec<u16>,
    nearest: Vec<f32>,
    /// Farthest return added, m.
    max_range: f32,
    /// Per bin, the unit direction of the nearest return and its range (0: empty), if
    /// kept ([`RangeImage::with_returns`]); one load per bin on the clearing path.
    returns: Vec<[f32; 4]>,
    /// Bins that hold returns, so that [`RangeImage::reset`] costs what the scan used.
    touched: Vec<u32>,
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
            inv_bin_rad: 1.0 / bin_rad,
            count: vec![0; 6 * n * n],
            nearest: vec![f32::INFINITY; 6 * n * n],
            max_range: 0.0,
            returns: Vec::new(),
            touched: Vec::new(),
        }
    }

    /// Empties the image for the next scan, keeping its memory.
    pub fn reset(&mut self) {
        let keep = !self.returns.is_empty();
        for &b in &self.touched {
            let b = b as usize;
            self.count[b] = 0;
            self.nearest[b] = f32::INFINITY;
            if keep {
                self.returns[b] = [0.0; 4];
            }
        }
        self.touched.clear();
        self.max_range = 0.0;
    }

    /// An empty image that also keeps each bin's nearest return, so that
    /// [`RangeImage::rays_through`] tests the ray itself rather than the bin's middle
    /// direction: a bin is wide against a far cell at grazing incidence, and its middle
    /// can pass through a cell its ray missed.
    pub fn with_returns(bin_deg: f64) -> RangeImage {
        let mut img = RangeImage::new(bin_deg);
        img.returns = vec![[0.0; 4]; img.count.len()];
        img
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
        let k = self.inv_bin / m;
        let u = a * k + self.inv_bin;
        let w = b * k + self.inv_bin;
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
                if self.count[b] == 0 {
                    self.touched.push(b as u32);
                }
                self.count[b] = self.count[b].saturating_add(1);
                if r < self.nearest[b] {
                    self.nearest[b] = r;
                    if let Some(q) = self.returns.get_mut(b) {
                        let inv = 1.0 / r as f64;
                        *q = [
                            (v[0] * inv) as f32,
                            (v[1] * inv) as f32,
                            (v[2] * inv) as f32,
                            r,
                        ];
                    }
                }
                if r > self.max_range {
                    self.max_range = r;
                }
            }
        }
    }

    /// The farthest return added, m (0 for an empty image).
    pub fn max_range_m(&self) -> f64 {
        self.max_range as f64
    }

    /// The nearest return in the bin of direction `v` (relative to the origin), if the
    /// bin holds any.
    #[inline]
    pub fn nearest_at(&self, v: [f64; 3]) -> Option<f32> {
        let (face, u, w) = self.face_uv(v)?;
        let b = self.bin(face, u as isize, w as isize)?;
        (self.count[b] > 0).then(|| self.nearest[b])
    }

    /// The rays of this scan that passed through the cell centred at `v` (relative to
    /// the origin), of smallest half-edge `half_min` and half-diagonal `half_diag`: of
    /// the nearest returns kept in the bins the cell can reach, those whose ray passes
    /// within `half_min` of its centre (so through the cell) and ends beyond its far side
    /// by more than `noise_m` — or 0 as soon as a ray that passes within `half_diag` (it
    /// may touch the cell) ends inside it or before it. Balls instead of the box: a ray
    /// counts as through only if it surely crossed, as blocking if it may have. Needs
    /// [`RangeImage::with_returns`].
    #[inline]
    pub fn rays_through(&self, v: [f64; 3], half_min: f64, half_diag: f64, noise_m: f64) -> u32 {
        if self.returns.is_empty() {
            return 0;
        }
        let Some((face, u, w)) = self.face_uv(v) else {
            return 0;
        };
        let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        // The bins the cell can reach: its angular half-size in bins (a face's bins are
        // up to 2× narrower at its corners), at most 3 either side.
        let a = (2.0 * half_diag * self.inv_bin_rad / r2.sqrt().max(1e-6)).min(3.0);
        // Truncation is floor here: u, w ≥ 0 and a ≤ 3 (`floor` is a libm call).
        let fl = |x: f64| (x + 4.0) as isize - 4;
        let n = self.n as isize;
        let (u0, u1) = (fl(u - a).max(0), fl(u + a).min(n - 1));
        let (w0, w1) = (fl(w - a).max(0), fl(w + a).min(n - 1));
        let (hin2, hd2) = (half_min * half_min, half_diag * half_diag);
        let base = face * self.n;
        let mut through = 0u32;
        for wb in w0..=w1 {
            let row = (base + wb as usize) * self.n;
            for ub in u0..=u1 {
                let d = self.returns[row + ub as usize];
                if d[3] == 0.0 {
                    continue;
                }
                let t = v[0] * d[0] as f64 + v[1] * d[1] as f64 + v[2] * d[2] as f64;
                let perp2 = r2 - t * t;
                if perp2 > hd2 || t <= 0.0 {
                    continue;
                }
                if d[3] as f64 <= t + half_diag + noise_m {
                    return 0;
                }
                through += (perp2 <= hin2) as u32;
            }
        }
        through
    }

    /// True if at least one ray passed through the cell ([`RangeImage::rays_through`]).
    #[inline]
    pub fn seen_through(&self, v: [f64; 3], half_min: f64, half_diag: f64, noise_m: f64) -> bool {
        self.rays_through(v, half_min, half_diag, noise_m) > 0
    }

    /// Adds another image of the same bins (the same scan's other points).
    pub fn merge(&mut self, other: &RangeImage) {
        if other.n != self.n {
            return;
        }
        let keep =
            self.returns.len() == self.count.len() && other.returns.len() == self.count.len();
        for &b in &other.touched {
            let b = b as usize;
            let (c, r) = (&other.count[b], &other.nearest[b]);
            if self.count[b] == 0 {
                self.touched.push(b as u32);
            }
            self.count[b] = self.count[b].saturating_add(*c);
            if *r < self.nearest[b] {
                self.nearest[b] = *r;
                if keep {
                    self.returns[b] = other.returns[b];
                }
            }
        }
        self.max_range = self.max_range.max(other.max_range);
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

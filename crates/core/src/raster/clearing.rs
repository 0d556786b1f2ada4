//! Free-space clearing by projecting cells into the scan's range image.
//!
//! A scan's returns are binned by direction from the scanner (a cube map: six faces of
//! square bins, no trigonometry per point); each bin keeps its ray count and its nearest
//! return (direction and range). An occupied cell within reach is *seen through* by the
//! kept rays that pass within its inscribed ball and end beyond it (plus the range
//! noise), unless a kept ray that may touch it (within its circumscribed ball) ends in
//! it or before it: [`RangeImage::rays_through`]. The maps' hysteresis
//! ([`super::Occupancy`], [`super::RasterMap::miss`]) decides when that empties it.
//!
//! Projecting occupied cells into the scan's image, not stepping every ray through the
//! grid (Amanatides–Woo): the work is per occupied cell within reach (about 150 k per
//! scan of the shared 1 M-point tunnel at 5 cm, some 40 ns each), where stepping visits
//! every cell each of the scan's 45 k rays crosses, up to 600 at 30 m. Testing the kept
//! ray itself rather than the bin's middle direction matters at grazing incidence,
//! where a bin is wide against a cell: the middle-direction test emptied 36 k cells of
//! the static tunnel (none should go), this one 1.5 k.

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
        self.face_uvm(v).map(|(f, u, w, _)| (f, u, w))
    }

    /// [`RangeImage::face_uv`] and 1 / the major component of `v`.
    #[inline]
    fn face_uvm(&self, v: [f64; 3]) -> Option<(usize, f64, f64, f64)> {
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
        let inv_m = 1.0 / m;
        let k = self.inv_bin * inv_m;
        let u = a * k + self.inv_bin;
        let w = b * k + self.inv_bin;
        Some((face, u, w, inv_m))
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
        let Some((face, u, w, inv_m)) = self.face_uvm(v) else {
            return 0;
        };
        let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        // The bins the cell can reach, per axis: its angular radius hd / r in bins of
        // tangent, (1 + t_u² + |t_u t_w|) per radian along u on a gnomonic face, with
        // r = m √(1 + t_u² + t_w²); 1 + ½ t_u² + ½ |t_u t_w| bounds their quotient (checked
        // numerically over the face, to 0.6 % at 0.02 rad: 10 % is kept for nearer cells).
        // At most 3 bins either side.
        let (tu, tw) = (u / self.inv_bin - 1.0, w / self.inv_bin - 1.0);
        let base = 1.1 * half_diag * inv_m * self.inv_bin;
        let cross = 0.5 * (tu * tw).abs();
        let au = (base * (1.0 + 0.5 * tu * tu + cross)).min(3.0);
        let aw = (base * (1.0 + 0.5 * tw * tw + cross)).min(3.0);
        let test = Ball {
            v,
            r2,
            hin2: half_min * half_min,
            hd2: half_diag * half_diag,
            beyond: half_diag + noise_m,
        };
        // The centre's own bin first: on a surface cell (the most tested) its ray ends
        // in the cell and settles the test at once.
        if self.rays_in_window(face, u, w, 0.0, 0.0, &test).is_none() {
            return 0;
        }
        let Some(mut through) = self.rays_in_window(face, u, w, au, aw, &test) else {
            return 0;
        };
        // A window over the face's edge goes on in the neighbouring faces.
        let n = self.n as f64;
        if u - au < 0.0 || w - aw < 0.0 || u + au >= n || w + aw >= n {
            // Near another face's edge its bins are up to 2× narrower.
            let a = (2.2 * base / 1.1).min(3.0);
            for other in (0..6).filter(|f| *f != face) {
                if let Some((u2, w2)) = self.uv_on(other, v) {
                    if u2 + a >= 0.0 && w2 + a >= 0.0 && u2 - a < n && w2 - a < n {
                        match self.rays_in_window(other, u2, w2, a, a, &test) {
                            Some(k) => through += k,
                            None => return 0,
                        }
                    }
                }
            }
        }
        through
    }

    /// The window of bins `(u ± au, w ± aw)` of one face for [`RangeImage::rays_through`]:
    /// the rays through the ball, or `None` if a ray ends in the cell or before it.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rays_in_window(
        &self,
        face: usize,
        u: f64,
        w: f64,
        au: f64,
        aw: f64,
        ball: &Ball,
    ) -> Option<u32> {
        let fl = |x: f64| x.max(-4.0).floor() as isize;
        let n = self.n as isize;
        let (u0, u1) = (fl(u - au).max(0), fl(u + au).min(n - 1));
        let (w0, w1) = (fl(w - aw).max(0), fl(w + aw).min(n - 1));
        let base = face * self.n;
        let mut through = 0u32;
        for wb in w0..=w1 {
            let row = (base + wb as usize) * self.n;
            for ub in u0..=u1 {
                let d = self.returns[row + ub as usize];
                if d[3] == 0.0 {
                    continue;
                }
                let v = ball.v;
                let t = v[0] * d[0] as f64 + v[1] * d[1] as f64 + v[2] * d[2] as f64;
                let perp2 = ball.r2 - t * t;
                if perp2 > ball.hd2 || t <= 0.0 {
                    continue;
                }
                if d[3] as f64 <= t + ball.beyond {
                    return None;
                }
                through += (perp2 <= ball.hin2) as u32;
            }
        }
        Some(through)
    }

    /// Bin coordinates of direction `v` on a given face (possibly beyond its edge), if
    /// `v` points into that face's half of space.
    fn uv_on(&self, face: usize, v: [f64; 3]) -> Option<(f64, f64)> {
        let (m, a, b) = match face {
            0 => (v[0], v[1], v[2]),
            1 => (-v[0], v[1], v[2]),
            2 => (v[1], v[0], v[2]),
            3 => (-v[1], v[0], v[2]),
            4 => (v[2], v[0], v[1]),
            _ => (-v[2], v[0], v[1]),
        };
        // Beyond 63° off the face's axis the face holds nothing the window can reach.
        if !(m > 0.0 && a.abs() < 2.0 * m && b.abs() < 2.0 * m) {
            return None;
        }
        let k = self.inv_bin / m;
        Some((a * k + self.inv_bin, b * k + self.inv_bin))
    }

    /// False only if no kept ray passes within `radius` of the segment `a`–`b`
    /// (relative to the origin) — then no cell centred on it within `radius` − its
    /// half-diagonal can be seen through or blocked. True when unsure (a segment too
    /// wide in the image, or over a face's edge).
    pub fn any_ray_near_segment(&self, a: [f64; 3], b: [f64; 3], radius: f64) -> bool {
        self.near_rays(a, b, radius, 2).0
    }

    /// Of `k` points spread evenly along the segment `a`–`b` (relative to the origin;
    /// `a` first, `b` last, 2 ≤ `k` ≤ 32), the bit mask of those that a kept ray may
    /// pass within `radius` of. Points outside the mask have no kept ray within
    /// `radius`; all bits are set when unsure (a segment too wide in the image, or over
    /// a face's edge).
    pub fn points_near_rays(&self, a: [f64; 3], b: [f64; 3], radius: f64, k: u32) -> u32 {
        self.near_rays(a, b, radius, k).1
    }

    /// Whether any kept ray passes within `radius` of the segment, and the mask of
    /// [`RangeImage::points_near_rays`].
    fn near_rays(&self, a: [f64; 3], b: [f64; 3], radius: f64, k: u32) -> (bool, u32) {
        let k = k.clamp(2, 32);
        let all = if k == 32 { u32::MAX } else { (1u32 << k) - 1 };
        if self.returns.is_empty() {
            return (false, 0);
        }
        let m = [
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ];
        let Some((face, _, _, _)) = self.face_uvm(m) else {
            return (true, all);
        };
        // The bins of the segment's two ends on that face, widened by the radius.
        let (Some((ua, wa)), Some((ub, wb))) = (self.uv_on(face, a), self.uv_on(face, b)) else {
            return (true, all);
        };
        let major = |p: [f64; 3]| match face {
            0 | 1 => p[0].abs(),
            2 | 3 => p[1].abs(),
            _ => p[2].abs(),
        };
        let rw = 2.0 * radius * self.inv_bin_rad / major(a).min(major(b)).max(1e-6);
        let n = self.n as f64;
        let (ul, uh) = (ua.min(ub) - rw, ua.max(ub) + rw);
        let (wl, wh) = (wa.min(wb) - rw, wa.max(wb) + rw);
        if ul < 0.0 || wl < 0.0 || uh >= n || wh >= n || (uh - ul + 1.0) * (wh - wl + 1.0) > 64.0 {
            return (true, all);
        }
        let s = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let (u0, u1) = (ul.floor() as usize, uh.floor() as usize);
        let (w0, w1) = (wl.floor() as usize, wh.floor() as usize);
        let ss = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
        let sa = s[0] * a[0] + s[1] * a[1] + s[2] * a[2];
        let aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
        let r2 = radius * radius;
        // A segment within the radius of the scanner itself: a ray's half-line may be
        // near it ahead while its nearest approach lies behind; take every point.
        let s0 = if ss > 0.0 {
            (-sa / ss).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let p0 = [a[0] + s0 * s[0], a[1] + s0 * s[1], a[2] + s0 * s[2]];
        if p0[0] * p0[0] + p0[1] * p0[1] + p0[2] * p0[2] <= r2 {
            return (true, all);
        }
        let last = (k - 1) as f64;
        let mut mask = 0u32;
        let mut any = false;
        for wb in w0..=w1 {
            let row = (face * self.n + wb) * self.n;
            for ub in u0..=u1 {
                let q = self.returns[row + ub];
                if q[3] == 0.0 {
                    continue;
                }
                // The squared distance of the point a + σ s to the ray's line (through
                // the origin along the unit d) is f(σ*) + (|s|² − (d·s)²)(σ − σ*)².
                let d = [q[0] as f64, q[1] as f64, q[2] as f64];
                let ds = d[0] * s[0] + d[1] * s[1] + d[2] * s[2];
                let da = d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
                let den = ss - ds * ds;
                if den <= 1e-12 * ss.max(1e-12) {
                    // Along the segment: every point or none, by the distance at a, if
                    // any part of it lies ahead.
                    if (da > 0.0 || da + ds > 0.0) && aa - da * da <= r2 {
                        return (true, all);
                    }
                    continue;
                }
                let sigma = (ds * da - sa) / den;
                let sc = sigma.clamp(0.0, 1.0);
                let p = [a[0] + sc * s[0], a[1] + sc * s[1], a[2] + sc * s[2]];
                let t = d[0] * p[0] + d[1] * p[1] + d[2] * p[2];
                let pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
                // The ray is a half-line: its nearest approach must lie ahead.
                if !(t > 0.0 && pp - t * t <= r2) {
                    continue;
                }
                any = true;
                let fmin = (aa - da * da) + sigma * 2.0 * (sa - da * ds) + sigma * sigma * den;
                let h = ((r2 - fmin).max(0.0) / den).sqrt();
                // The points whose σ = i / (k − 1) lie within h of σ* (a hair wider).
                let lo = ((sigma - h) * last - 1e-6).ceil().max(0.0);
                let hi = ((sigma + h) * last + 1e-6).floor().min(last);
                if lo <= hi {
                    let (lo, hi) = (lo as u32, hi as u32);
                    let width = hi - lo + 1;
                    mask |= if width >= 32 {
                        all
                    } else {
                        ((1u32 << width) - 1) << lo
                    };
                    if mask == all {
                        return (true, all);
                    }
                }
            }
        }
        (any, mask)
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
}

/// The cell of a clearing test: centre `v` relative to the origin, its squared range,
/// the squared radii of its inscribed and circumscribed balls, and how far beyond the
/// centre a ray must end to have passed it.
struct Ball {
    v: [f64; 3],
    r2: f64,
    hin2: f64,
    hd2: f64,
    beyond: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_through_counts_only_rays_that_passed() {
        let mut img = RangeImage::with_returns(0.25);
        // Five rays along +x ending at 10 m, 1 mm apart (one bin).
        for k in 0..5 {
            img.add([10.0, 0.001 * k as f64, 0.0]);
        }
        let (hmin, hd) = (0.05, 0.05 * 3f64.sqrt());
        assert_eq!(
            img.rays_through([5.0, 0.0, 0.0], hmin, hd, 0.01),
            1,
            "one bin"
        );
        assert_eq!(
            img.rays_through([10.0, 0.0, 0.0], hmin, hd, 0.01),
            0,
            "rays ending in the cell"
        );
        assert_eq!(
            img.rays_through([0.0, 5.0, 0.0], hmin, hd, 0.01),
            0,
            "no rays there"
        );
        img.add([4.0, 0.0, 0.0]);
        assert_eq!(
            img.rays_through([5.0, 0.0, 0.0], hmin, hd, 0.01),
            0,
            "an occluded cell is not cleared"
        );
        assert_eq!(
            RangeImage::new(0.25).rays_through([5.0, 0.0, 0.0], hmin, hd, 0.01),
            0,
            "an image without its returns clears nothing"
        );
    }
}

//! Free-space clearing by projecting cells into the scan's range image.
//!
//! A scan's returns are binned by direction from the scanner (a cube map: six faces of
//! square bins, no trigonometry per point); each bin keeps its ray count and its nearest
//! return (direction and range). An occupied cell within reach is *seen through* by the
//! kept rays that pass within its inscribed ball and end beyond it (plus the range
//! noise), unless a kept ray that may touch it (within its circumscribed ball) ends in
//! it or before it: [`RangeImage::rays_through`]. The maps' hysteresis
//! ([`super::Occupancy`]) decides when that empties it.
//!
//! Projecting occupied cells into the scan's image, not stepping every ray through the
//! grid (Amanatides–Woo): the work is per occupied cell within reach (about 150 k per
//! scan of the shared 1 M-point tunnel at 5 cm, some 40 ns each), where stepping visits
//! every cell each of the scan's 45 k rays crosses, up to 600 at 30 m. Testing the kept
//! ray itself rather than the bin's middle direction matters at grazing incidence,
//! where a bin is wide against a cell: the middle-direction test emptied 36 k cells of
//! the static tunnel (none should go), this one 1.5 k. The occupancy layer tests a
//! block's cells only after its block test ([`RangeImage::points_seen_through`]), which
//! lists the few rays that may pass through any of them ([`ThroughRays`]): a cell none
//! of those passes through is not tested, as it could not be cleared.

mod segment;
mod through;

use through::t_perp2;
pub use through::{ThroughBound, ThroughRays};

/// A cube-map range image of one scan, in the scan's own frame, around its origin.
#[derive(Clone, Debug)]
pub struct RangeImage {
    n: usize,
    inv_bin: f64,
    bin_rad: f64,
    inv_bin_rad: f64,
    /// Farthest return added, m.
    max_range: f32,
    /// Per bin, the unit direction of its nearest return and that return's range, m
    /// (range 0: the bin is empty); one 16-byte load per bin on the clearing path.
    returns: Vec<[f32; 4]>,
    /// Bins that hold returns, so that [`RangeImage::reset`] costs what the scan used.
    touched: Vec<u32>,
    /// The nearest range in each tile of TILE × TILE bins (∞: empty), so that a wide
    /// window (a cell near the scanner) skips the tiles that can neither block it nor
    /// hold a ray through it.
    tiles: Vec<f32>,
    /// Tiles per face edge.
    nt: usize,
}

/// Bins per tile edge.
const TILE: usize = 4;

/// Returns per batch of [`RangeImage::add_all`].
const IMAGE_BATCH: usize = 64;

impl RangeImage {
    /// An empty image with square bins of about `bin_deg` degrees at the face centres
    /// (clamped to 1 mrad … 0.2 rad), 16 bytes a bin: 1.1 MB at 1°, 20 MB at 0.25°.
    pub fn new(bin_deg: f64) -> RangeImage {
        let bin_rad = bin_deg.to_radians().clamp(1e-3, 0.2);
        // A face spans ±45°, i.e. tan ∈ [−1, 1].
        let n = ((2.0 / bin_rad).ceil() as usize).clamp(8, 2048);
        RangeImage {
            n,
            inv_bin: n as f64 / 2.0,
            bin_rad,
            inv_bin_rad: 1.0 / bin_rad,
            max_range: 0.0,
            returns: vec![[0.0; 4]; 6 * n * n],
            touched: Vec::new(),
            tiles: vec![f32::INFINITY; 6 * n.div_ceil(TILE) * n.div_ceil(TILE)],
            nt: n.div_ceil(TILE),
        }
    }

    /// Whether [`RangeImage::new`]`(bin_deg)` would give bins of this image's size.
    pub fn has_bins_of(&self, bin_deg: f64) -> bool {
        bin_deg.to_radians().clamp(1e-3, 0.2) == self.bin_rad
    }

    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        (self.returns.capacity() * 16 + self.touched.capacity() * 4 + self.tiles.capacity() * 4)
            as u64
    }

    /// Empties the image for the next scan, keeping its memory.
    pub fn reset(&mut self) {
        for &b in &self.touched {
            if let Some(q) = self.returns.get_mut(b as usize) {
                *q = [0.0; 4];
            }
        }
        if !self.touched.is_empty() {
            // A few thousand tiles: filling them beats finding each one's index.
            self.tiles.fill(f32::INFINITY);
        }
        self.touched.clear();
        self.max_range = 0.0;
    }

    /// Bins that hold a return.
    pub fn bins_held(&self) -> usize {
        self.touched.len()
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
    #[inline(always)]
    fn face_uvm(&self, v: [f64; 3]) -> Option<(usize, f64, f64, f64)> {
        let (ax, ay, az) = (v[0].abs(), v[1].abs(), v[2].abs());
        let (face, m, a, b) = if ax >= ay && ax >= az {
            (if v[0] > 0.0 { 0 } else { 1 }, ax, v[1], v[2])
        } else if ay >= az {
            (if v[1] > 0.0 { 2 } else { 3 }, ay, v[0], v[2])
        } else {
            (if v[2] > 0.0 { 4 } else { 5 }, az, v[0], v[1])
        };
        // NaN anywhere fails here (`a`, `b` through `m`'s comparisons or `is_finite`).
        if !(m > 0.0 && m.is_finite() && a.is_finite() && b.is_finite()) {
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

    /// Adds one return at `v` (relative to the scan origin, m). Returns that are not
    /// finite are ignored.
    #[inline]
    pub fn add(&mut self, v: [f64; 3]) {
        let Some((face, u, w)) = self.face_uv(v) else {
            return;
        };
        // On a face's diagonal edge (|a| = m) u is n exactly: the last bin holds it.
        let last = self.n as isize - 1;
        let (ui, wi) = ((u as isize).min(last), (w as isize).min(last));
        let Some(b) = self.bin(face, ui, wi) else {
            return;
        };
        let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let inv = 1.0 / r;
        let ret = [
            (v[0] * inv) as f32,
            (v[1] * inv) as f32,
            (v[2] * inv) as f32,
            r as f32,
        ];
        let t = (face * self.nt + wi as usize / TILE) * self.nt + ui as usize / TILE;
        self.put(b, t, ret);
    }

    /// Adds the returns `vs` as [`RangeImage::add`] does one by one, to the bit, in
    /// batches: the bins and directions of a batch are worked out lane by lane without
    /// branches at the CPU's vector level ([`super::Isa`]), then stored. (`add` is the
    /// same arithmetic in scalar form; a test holds the two together.) Measured with
    /// `cutmap-bench` on the project's VM, the live map's image of a 45 k-point scan:
    /// 0.35 ms, against 0.6 point by point.
    pub fn add_all(&mut self, vs: &[[f64; 3]]) {
        let mut bins = [u32::MAX; IMAGE_BATCH];
        let mut tiles = [0u32; IMAGE_BATCH];
        let mut rets = [[0f32; 4]; IMAGE_BATCH];
        for batch in vs.chunks(IMAGE_BATCH) {
            super::isa::run(
                #[inline(always)]
                || self.bins_of(batch, &mut bins, &mut tiles, &mut rets),
            );
            for q in 0..batch.len() {
                if bins[q] != u32::MAX {
                    self.put(bins[q] as usize, tiles[q] as usize, rets[q]);
                }
            }
        }
    }

    /// Per point of `vs` (at most [`IMAGE_BATCH`]): its bin (`u32::MAX` if none), tile
    /// and return (unit direction, range), as [`RangeImage::add`] finds them.
    #[inline(always)]
    fn bins_of(
        &self,
        vs: &[[f64; 3]],
        bins: &mut [u32; IMAGE_BATCH],
        tiles: &mut [u32; IMAGE_BATCH],
        rets: &mut [[f32; 4]; IMAGE_BATCH],
    ) {
        use super::occupancy::low_u32;
        let (n, nt) = (self.n as f64, self.nt as f64);
        let last = n - 1.0;
        let tile = 1.0 / TILE as f64;
        for (q, v) in vs.iter().enumerate().take(IMAGE_BATCH) {
            let (ax, ay, az) = (v[0].abs(), v[1].abs(), v[2].abs());
            // The face of face_uvm, by selects instead of branches.
            let fx = (ax >= ay) & (ax >= az);
            let fy = !fx & (ay >= az);
            let m = if fx {
                ax
            } else if fy {
                ay
            } else {
                az
            };
            let a = if fx { v[1] } else { v[0] };
            let b = if fx | fy { v[2] } else { v[1] };
            let s = if fx {
                v[0]
            } else if fy {
                v[1]
            } else {
                v[2]
            };
            let face = if fx {
                0.0
            } else if fy {
                2.0
            } else {
                4.0
            } + if s > 0.0 { 0.0 } else { 1.0 };
            let ok = (m > 0.0) & m.is_finite() & a.is_finite() & b.is_finite();
            let inv_m = 1.0 / m;
            let k = self.inv_bin * inv_m;
            let u = (a * k + self.inv_bin).trunc().min(last);
            let w = (b * k + self.inv_bin).trunc().min(last);
            let ok = ok & (u >= 0.0) & (w >= 0.0);
            let bin = (face * n + w) * n + u;
            let t = (face * nt + (w * tile).floor()) * nt + (u * tile).floor();
            let keep = (ok as u64).wrapping_neg();
            bins[q] = ((low_u32(bin) & keep) | (!keep & 0xffff_ffff)) as u32;
            tiles[q] = (low_u32(t) & keep) as u32;
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let inv = 1.0 / r;
            rets[q] = [
                (v[0] * inv) as f32,
                (v[1] * inv) as f32,
                (v[2] * inv) as f32,
                r as f32,
            ];
        }
    }

    /// Stores a return in bin `b` (tile `t`): the bin keeps the nearest ([`nearer`]).
    #[inline(always)]
    fn put(&mut self, b: usize, t: usize, ret: [f32; 4]) {
        let Some(q) = self.returns.get_mut(b) else {
            return;
        };
        if q[3] == 0.0 {
            self.touched.push(b as u32);
        }
        if q[3] == 0.0 || nearer(&ret, q) {
            *q = ret;
        }
        self.max_range = self.max_range.max(ret[3]);
        if let Some(m) = self.tiles.get_mut(t) {
            *m = m.min(ret[3]);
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
        let last = self.n as isize - 1;
        let b = self.bin(face, (u as isize).min(last), (w as isize).min(last))?;
        let r = self.returns[b][3];
        (r > 0.0).then_some(r)
    }

    /// The rays of this scan that passed through the cell centred at `v` (relative to
    /// the origin), of smallest half-edge `half_min` and half-diagonal `half_diag`: of
    /// the nearest returns kept in the bins the cell can reach, those whose ray passes
    /// within `half_min` of its centre (so through the cell) and ends beyond its far side
    /// by more than `noise_m` — or 0 as soon as a ray that passes within `half_diag` (it
    /// may touch the cell) ends inside it or before it. Balls instead of the box: a ray
    /// counts as through only if it surely crossed, as blocking if it may have.
    #[inline(always)]
    pub fn rays_through(&self, v: [f64; 3], half_min: f64, half_diag: f64, noise_m: f64) -> u32 {
        let Some((face, u, w, inv_m)) = self.face_uvm(v) else {
            return 0;
        };
        let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        // The bins the cell can reach, per axis: its angular radius hd / r in bins of
        // tangent, (1 + t_u² + |t_u t_w|) per radian along u on a gnomonic face, with
        // r = m √(1 + t_u² + t_w²); 1 + ½ t_u² + ½ |t_u t_w| bounds their quotient (checked
        // numerically over the face, to 0.6 % at 0.02 rad; 25 % is kept for near cells
        // and coarse bins). A cell so near that it spans more than WINDOW_MAX bins either
        // side is not judged (0): returns in it could lie outside any window searched.
        let (tu, tw) = (u / self.inv_bin - 1.0, w / self.inv_bin - 1.0);
        let base = 1.25 * half_diag * inv_m * self.inv_bin;
        let cross = 0.5 * (tu * tw).abs();
        let au = base * (1.0 + 0.5 * tu * tu + cross);
        let aw = base * (1.0 + 0.5 * tw * tw + cross);
        if !(au <= WINDOW_MAX && aw <= WINDOW_MAX) {
            return 0;
        }
        let test = Ball {
            v,
            r2,
            hin2: half_min * half_min,
            hd2: half_diag * half_diag,
            beyond: half_diag + noise_m,
            r: r2.sqrt(),
            inner: (half_min / half_diag).min(1.0),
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
            let a = 2.0 * base;
            if a > WINDOW_MAX {
                return 0;
            }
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
        if u0 > u1 || w0 > w1 {
            return Some(0);
        }
        let mut through = 0u32;
        if (u1 - u0 + 1) * (w1 - w0 + 1) <= 64 {
            self.bins_in(face, (u0, u1), (w0, w1), ball, &mut through)?;
            return Some(through);
        }
        // A wide window, by tiles: a tile whose nearest return lies beyond the cell
        // (range > r + beyond ≥ t + beyond) cannot block it, and holds a ray through it
        // only if it meets the inscribed ball's window.
        let (iu, iw) = (au * ball.inner, aw * ball.inner);
        let (iu0, iu1) = (fl(u - iu), fl(u + iu));
        let (iw0, iw1) = (fl(w - iw), fl(w + iw));
        let far = ((ball.r + ball.beyond) * (1.0 + 1e-6)) as f32;
        let t = TILE as isize;
        for tw in w0 / t..=w1 / t {
            for tu in u0 / t..=u1 / t {
                let Some(&min) = self
                    .tiles
                    .get((face * self.nt + tw as usize) * self.nt + tu as usize)
                else {
                    continue;
                };
                if min == f32::INFINITY {
                    continue;
                }
                let (bu0, bu1) = ((tu * t).max(u0), (tu * t + t - 1).min(u1));
                let (bw0, bw1) = ((tw * t).max(w0), (tw * t + t - 1).min(w1));
                let meets_inner = bu0 <= iu1 && bu1 >= iu0 && bw0 <= iw1 && bw1 >= iw0;
                if min > far && !meets_inner {
                    continue;
                }
                self.bins_in(face, (bu0, bu1), (bw0, bw1), ball, &mut through)?;
            }
        }
        Some(through)
    }

    /// The exact test over bins `u0..=u1` × `w0..=w1` of one face: adds the rays
    /// through the cell, `None` if one ends in it or before it.
    #[inline(always)]
    fn bins_in(
        &self,
        face: usize,
        (u0, u1): (isize, isize),
        (w0, w1): (isize, isize),
        ball: &Ball,
        through: &mut u32,
    ) -> Option<()> {
        let base = face * self.n;
        for wb in w0..=w1 {
            let row = (base + wb as usize) * self.n;
            for ub in u0..=u1 {
                let d = self.returns[row + ub as usize];
                if d[3] == 0.0 {
                    continue;
                }
                let (t, perp2) = t_perp2(ball.v, ball.r2, &d);
                if perp2 > ball.hd2 || t <= 0.0 {
                    continue;
                }
                if d[3] as f64 <= t + ball.beyond {
                    return None;
                }
                *through += (perp2 <= ball.hin2) as u32;
            }
        }
        Some(())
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

    /// True if at least one ray passed through the cell ([`RangeImage::rays_through`]).
    #[inline]
    pub fn seen_through(&self, v: [f64; 3], half_min: f64, half_diag: f64, noise_m: f64) -> bool {
        self.rays_through(v, half_min, half_diag, noise_m) > 0
    }

    /// Adds another image of the same bins (the same scan's other points): each bin
    /// keeps the nearer return. Costs a lookup per bin of `other` that holds a return.
    pub fn merge(&mut self, other: &RangeImage) {
        if other.n != self.n {
            return;
        }
        for &b in &other.touched {
            let b = b as usize;
            let (Some(q), Some(mine)) = (other.returns.get(b), self.returns.get_mut(b)) else {
                continue;
            };
            if mine[3] == 0.0 {
                self.touched.push(b as u32);
            }
            if mine[3] == 0.0 || nearer(q, mine) {
                *mine = *q;
            }
        }
        for (m, o) in self.tiles.iter_mut().zip(&other.tiles) {
            *m = m.min(*o);
        }
        self.max_range = self.max_range.max(other.max_range);
    }
}

/// True if return `a` (unit direction, range) is kept over `b` in a bin: the nearer,
/// and between equal ranges the first by direction. So an image is the same whatever
/// order its returns come in, and however its points were shared out and merged
/// (the threads of the live map take them in runs as they free up).
/// IEEE total order on each field, so −0 and +0 are told apart too.
#[inline]
fn nearer(a: &[f32; 4], b: &[f32; 4]) -> bool {
    a[3].total_cmp(&b[3])
        .then(a[0].total_cmp(&b[0]))
        .then(a[1].total_cmp(&b[1]))
        .then(a[2].total_cmp(&b[2]))
        .is_lt()
}

/// The widest bin window a clearing test searches either side of a cell's direction
/// (81 × 81 bins, through the tiles): at 0.5° bins a 10 cm cell nearer than about 0.3 m
/// spans more and is not judged.
const WINDOW_MAX: f64 = 40.0;

/// The cell of a clearing test: centre `v` relative to the origin, its squared range,
/// the squared radii of its inscribed and circumscribed balls, and how far beyond the
/// centre a ray must end to have passed it.
struct Ball {
    v: [f64; 3],
    r2: f64,
    hin2: f64,
    hd2: f64,
    beyond: f64,
    /// |v| and the inscribed ball's share of the window (half_min / half_diag).
    r: f64,
    inner: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An image's bins to the bit (== would not tell −0 from +0).
    fn bits(img: &RangeImage) -> Vec<[u32; 4]> {
        img.returns.iter().map(|q| q.map(f32::to_bits)).collect()
    }

    /// Numbers in [−0.5, 0.5) from a seed (a linear congruential generator).
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut x = seed;
        move || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    #[test]
    fn rays_through_counts_only_rays_that_passed() {
        let mut img = RangeImage::new(0.25);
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
            "an empty image clears nothing"
        );
    }

    #[test]
    fn an_image_is_the_same_whatever_order_and_split_its_returns_come_in() {
        let mut u = uniform(5);
        // Returns all round, and in one bin ties: equal ranges, other directions.
        let mut pts: Vec<[f64; 3]> = (0..5000)
            .map(|_| [20.0 * u(), 20.0 * u(), 20.0 * u()])
            .collect();
        for k in 0..40 {
            let a = 1e-3 * (k % 7) as f64;
            let (c, s) = (a.cos(), a.sin());
            pts.push([8.0 * c, 8.0 * s, 0.0]);
            pts.push([8.0 * c, 0.0, 8.0 * s]);
        }
        // Directions that differ only in the sign of a zero (after rounding to f32).
        pts.push([8.0, 1e-60, 0.0]);
        pts.push([8.0, -1e-60, 0.0]);
        pts.push([0.0, -7.0, 0.0]);
        pts.push([-0.0, -7.0, 0.0]);
        let image = |pts: &[[f64; 3]]| {
            let mut img = RangeImage::new(1.0);
            for &p in pts {
                img.add(p);
            }
            img
        };
        let same = |a: &RangeImage, b: &RangeImage, what: &str| {
            assert!(bits(a) == bits(b), "{what}: returns");
            assert!(a.tiles == b.tiles, "{what}: tiles");
            assert_eq!(a.max_range, b.max_range, "{what}");
            assert_eq!(a.bins_held(), b.bins_held(), "{what}");
        };
        let want = image(&pts);
        let mut back = pts.clone();
        back.reverse();
        same(&image(&back), &want, "reversed");
        for cut in [1, 1234, 2500, 5079] {
            let (a, b) = pts.split_at(cut);
            let mut ab = image(a);
            ab.merge(&image(b));
            same(&ab, &want, "first part, then the second merged");
            let mut ba = image(b);
            ba.merge(&image(a));
            same(&ba, &want, "second part, then the first merged");
        }
    }

    #[test]
    fn adding_a_batch_is_adding_each_return_to_the_bit() {
        let mut u = uniform(11);
        let mut vs: Vec<[f64; 3]> = (0..3000)
            .map(|_| [30.0 * u(), 30.0 * u(), 30.0 * u()])
            .collect();
        // On axes, on the faces' diagonal edges (|a| = m), signed zeros, and returns
        // no bin takes.
        for s in [1.0, -1.0] {
            vs.extend([
                [s * 5.0, 0.0, 0.0],
                [0.0, s * 5.0, -0.0],
                [-0.0, 0.0, s * 5.0],
                [s * 4.0, 4.0, -4.0],
                [4.0, s * 4.0, 4.0],
                [4.0, -4.0, s * 4.0],
                [s * 3.0, 3.0, 1.0],
                [s * 1e-3, 2e-3, 1e-3],
                [s * 1e30, 1.0, 2.0],
            ]);
        }
        vs.extend([
            [0.0, 0.0, 0.0],
            [f64::NAN, 1.0, 1.0],
            [1.0, f64::INFINITY, 1.0],
            [1.0, 1.0, f64::NEG_INFINITY],
        ]);
        for bin_deg in [0.25, 1.07, 5.0] {
            let mut one = RangeImage::new(bin_deg);
            for &v in &vs {
                one.add(v);
            }
            // Batches cut at odd places, and a short last one.
            let mut all = RangeImage::new(bin_deg);
            for part in vs.chunks(37) {
                all.add_all(part);
            }
            assert!(bits(&all) == bits(&one), "{bin_deg}: returns");
            assert!(all.tiles == one.tiles, "{bin_deg}: tiles");
            assert_eq!(all.touched, one.touched, "{bin_deg}");
            assert_eq!(
                all.max_range.to_bits(),
                one.max_range.to_bits(),
                "{bin_deg}"
            );
        }
    }
}

//! The block test of free-space clearing: which points of a segment (a block's slices)
//! kept rays come near ([`RangeImage::points_near_rays`]), and which they may pass
//! through ([`RangeImage::points_seen_through`]).

use super::through::{ThroughBound, ThroughRays};
use super::RangeImage;

/// The widest window of bins the through rays are listed from.
const THROUGH_WINDOW_MAX: f64 = 64.0;

impl RangeImage {
    /// False only if no kept ray passes within `radius` of the segment `a`–`b`
    /// (relative to the origin) — then no cell centred on it within `radius` − its
    /// half-diagonal can be seen through or blocked. True when unsure (a segment too
    /// wide in the image, or over a face's edge).
    pub fn any_ray_near_segment(&self, a: [f64; 3], b: [f64; 3], radius: f64) -> bool {
        self.near_rays(a, b, radius, 2, u32::MAX).0
    }

    /// Of `k` points spread evenly along the segment `a`–`b` (relative to the origin;
    /// `a` first, `b` last, 2 ≤ `k` ≤ 32), the bit mask of those that a kept ray may
    /// pass within `radius` of. Points outside the mask have no kept ray within
    /// `radius`; all bits are set when unsure (a segment too wide in the image, or over
    /// a face's edge).
    #[inline(always)]
    pub fn points_near_rays(&self, a: [f64; 3], b: [f64; 3], radius: f64, k: u32) -> u32 {
        self.near_rays(a, b, radius, k, u32::MAX).1
    }

    /// Whether any kept ray passes within `radius` of the segment, and the mask of
    /// [`RangeImage::points_near_rays`] — or all bits as soon as the mask holds those
    /// of `want`.
    #[inline(always)]
    fn near_rays(&self, a: [f64; 3], b: [f64; 3], radius: f64, k: u32, want: u32) -> (bool, u32) {
        let k = k.clamp(2, 32);
        let all = if k == 32 { u32::MAX } else { (1u32 << k) - 1 };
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
                    if mask & want == want & all {
                        return (true, all);
                    }
                }
            }
        }
        (any, mask)
    }

    /// Of `k` points spread evenly along the segment `a`–`b` (relative to the origin),
    /// the mask of those whose cells a kept ray may pass through — it passes as
    /// `through` says ([`ThroughBound`]) — within those that a kept ray comes within
    /// `radius` of ([`RangeImage::points_near_rays`]), with the rays listed in `rays`
    /// for the cells ([`ThroughRays::may_pass`]; a list left incomplete says every cell
    /// may be passed through).
    ///
    /// The through rays come first: most blocks near rays have none (the rays end on the
    /// surface they lie on), and then the rays near them need not be found at all.
    #[inline(always)]
    pub fn points_seen_through(
        &self,
        a: [f64; 3],
        b: [f64; 3],
        radius: f64,
        through: &ThroughBound,
        rays: &mut ThroughRays,
        k: u32,
    ) -> u32 {
        let through = self.through_rays(a, b, through, rays, k);
        if through == 0 {
            return 0;
        }
        self.near_rays(a, b, radius, k, through).1 & through
    }

    /// The mask of the points of the segment that a kept ray may pass through as `th`
    /// says, those rays listed in `rays`; all bits (and the list given up) when unsure.
    #[inline(always)]
    fn through_rays(
        &self,
        a: [f64; 3],
        b: [f64; 3],
        th: &ThroughBound,
        rays: &mut ThroughRays,
        k: u32,
    ) -> u32 {
        let k = k.clamp(2, 32);
        let all = if k == 32 { u32::MAX } else { (1u32 << k) - 1 };
        let unsure = |rays: &mut ThroughRays| {
            rays.give_up();
            all
        };
        let m = [
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ];
        let Some((face, _, _, _)) = self.face_uvm(m) else {
            return unsure(rays);
        };
        let (Some((ua, wa)), Some((ub, wb))) = (self.uv_on(face, a), self.uv_on(face, b)) else {
            return unsure(rays);
        };
        let major = |p: [f64; 3]| match face {
            0 | 1 => p[0].abs(),
            2 | 3 => p[1].abs(),
            _ => p[2].abs(),
        };
        // The window of the through radius widened by 1 / 0.9. A ray within D of a
        // point p of the segment (p within the face, m its major component) moves p's
        // tangents on the face by at most √2 D / (m − D): the window holds that while
        // D ≤ m / 4, with bins of up to 0.2 rad (n / 2 ≤ 1.1 / bin angle). The segment's
        // points lie between its ends' bins (a gnomonic face keeps lines straight) and
        // their major component is least at an end.
        let m_min = major(a).min(major(b));
        let radius = th.radius2.sqrt();
        if !(radius > 0.0 && 4.0 * radius / 0.9 <= m_min) {
            return unsure(rays);
        }
        let rw = 2.0 * (radius / 0.9) * self.inv_bin_rad / m_min;
        let n = self.n as f64;
        let (ul, uh) = (ua.min(ub) - rw, ua.max(ub) + rw);
        let (wl, wh) = (wa.min(wb) - rw, wa.max(wb) + rw);
        if !(ul >= 0.0
            && wl >= 0.0
            && uh < n
            && wh < n
            && (uh - ul + 1.0) * (wh - wl + 1.0) <= THROUGH_WINDOW_MAX)
        {
            return unsure(rays);
        }
        let s = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let ss = s[0] * s[0] + s[1] * s[1] + s[2] * s[2];
        let sa = s[0] * a[0] + s[1] * a[1] + s[2] * a[2];
        let aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
        // A ray through a cell passes ahead of the segment's points (they lie more than
        // three radii from the scanner), so its t at the point nearest to it is at least
        // |p| − radius ≥ the segment's least range − radius: a ray that ends short of
        // that plus `beyond` passes through none of them (one comparison a bin).
        let s0 = if ss > 0.0 {
            (-sa / ss).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let p0 = [a[0] + s0 * s[0], a[1] + s0 * s[1], a[2] + s0 * s[2]];
        let r_min = (p0[0] * p0[0] + p0[1] * p0[1] + p0[2] * p0[2]).sqrt();
        let short = (r_min * (1.0 - 1e-6) - radius + th.beyond - 1e-4) as f32;
        let last = (k - 1) as f64;
        let mut mask = 0u32;
        for wb in wl.floor() as usize..=wh.floor() as usize {
            let row = (face * self.n + wb) * self.n;
            for ub in ul.floor() as usize..=uh.floor() as usize {
                let q = self.returns[row + ub];
                if q[3] == 0.0 || q[3] <= short {
                    continue;
                }
                let d = [q[0] as f64, q[1] as f64, q[2] as f64];
                let ds = d[0] * s[0] + d[1] * s[1] + d[2] * s[2];
                let da = d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
                let den = ss - ds * ds;
                if den <= 1e-12 * ss.max(1e-12) {
                    // Along the segment: every point or none.
                    if aa - da * da <= th.radius2 {
                        return unsure(rays);
                    }
                    continue;
                }
                // The points within the radius of the ray's line (not only its
                // half-line: a superset; see `near_rays`), of those the ones the ray
                // ends beyond: its t at a + σ s is d·a + σ d·s.
                let sigma = (ds * da - sa) / den;
                let fmin = (aa - da * da) + sigma * 2.0 * (sa - da * ds) + sigma * sigma * den;
                if fmin > th.radius2 || fmin.is_nan() {
                    continue;
                }
                let h = ((th.radius2 - fmin).max(0.0) / den).sqrt();
                let lo = ((sigma - h) * last - 1e-6).ceil().max(0.0);
                let hi = ((sigma + h) * last + 1e-6).floor().min(last);
                let mut bits = 0u32;
                if lo <= hi {
                    for i in lo as u32..=hi as u32 {
                        let t = da + (i as f64 / last) * ds;
                        bits |= ((q[3] as f64 > t + th.beyond) as u32) << i;
                    }
                }
                if bits != 0 {
                    mask |= bits;
                    rays.push(q, bits);
                }
            }
        }
        mask
    }
}

//! Alignments given as survey offices keep them (LandXML, SPEC §3 extended): a plan of
//! lines, circular arcs and clothoids, and a vertical profile over the horizontal
//! distance, with the stationing as the file states it.
//!
//! The plan and the profile are cut where either changes kind (and so that no piece turns
//! more than [`PIECE_TURN`] in plan or in the vertical), and each piece becomes one
//! element of the [`Alignment`]: its chainage is still the 3D length along the
//! centreline, so the raster and the station search work unchanged. Each piece keeps the
//! horizontal distance at its start, which gives the monotone maps chainage s ↔ horizontal
//! distance h ↔ the file's station.
//!
//! Section frame on a piece, at the local 3D length t: the horizontal distance u(t) from
//! the profile (a grade line's u = t·cos θ, a circle's in closed form, a parabola's by
//! Newton on its arc length), the plan point and heading ψ at u ([`super::spiral`]),
//! tangent X = (cos θ cos ψ, cos θ sin ψ, sin θ), Y = (−sin ψ, cos ψ, 0) horizontal left,
//! Z = X × Y — as on a TOML element, to which it reduces for a line or an arc on a grade.

use super::profile::{segments, Pvi, Vertical};
use super::spiral::plan_offset;
use super::{Alignment, Element};
use crate::error::{CoreError, Result};

/// One plan element: its curvature runs linearly in the horizontal distance from
/// `curvature_start` to `curvature_end` (1/m, positive turning left): a line (both 0), a
/// circular arc (both equal) or a clothoid.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlanElement {
    /// Horizontal length, m.
    pub length_m: f64,
    /// Curvature at the start, 1/m, positive left.
    pub curvature_start: f64,
    /// Curvature at the end, 1/m, positive left.
    pub curvature_end: f64,
}

impl PlanElement {
    /// The end of the element when it starts at the origin heading along +x: (point,
    /// heading change, rad).
    pub fn end_local(&self) -> ([f64; 2], f64) {
        let l = self.length_m;
        let kd = (self.curvature_end - self.curvature_start) / l;
        (
            plan_offset(self.curvature_start, kd, l),
            self.curvature_start * l + 0.5 * kd * l * l,
        )
    }
}

/// A station equation: from internal station `internal` on, stations count from `ahead`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StationEquation {
    /// The internal (continuous) station where the equation applies, m: the start
    /// station plus the horizontal distance.
    pub internal: f64,
    /// The station stated ahead of the equation, m.
    pub ahead: f64,
    /// Stations decrease ahead of the equation.
    pub decreasing: bool,
}

/// How the file counts its stations: the start station and the equations.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Stationing {
    /// Station of the opening point, m.
    pub start: f64,
    /// Station equations, in increasing internal station.
    pub equations: Vec<StationEquation>,
    /// Metres per unit of the file the stations come from (0.3048 for feet), for reports
    /// that give stations in the file's own unit; `None`: metres. Stations here are
    /// always in metres.
    pub unit_m: Option<f64>,
}

impl Stationing {
    /// The station as stated at internal station `internal`.
    pub fn stated(&self, internal: f64) -> f64 {
        let k = self.equations.partition_point(|e| e.internal <= internal);
        match k.checked_sub(1).map(|k| &self.equations[k]) {
            None => internal,
            Some(e) if e.decreasing => e.ahead - (internal - e.internal),
            Some(e) => e.ahead + (internal - e.internal),
        }
    }

    /// Internal stations at which `stated` is stated, in increasing order (more than one
    /// where an equation makes stations repeat).
    pub fn internal(&self, stated: f64) -> Vec<f64> {
        let mut out = Vec::new();
        let n = self.equations.len();
        for k in 0..=n {
            let lo = if k == 0 {
                f64::NEG_INFINITY
            } else {
                self.equations[k - 1].internal
            };
            let hi = self.equations.get(k).map_or(f64::INFINITY, |e| e.internal);
            let i = match k.checked_sub(1).map(|k| &self.equations[k]) {
                None => stated,
                Some(e) if e.decreasing => e.internal + (e.ahead - stated),
                Some(e) => e.internal + (stated - e.ahead),
            };
            if i >= lo && i < hi {
                out.push(i);
            }
        }
        out
    }
}

/// Most a piece turns in plan or in the vertical, rad: bounds the quadrature panels and
/// keeps a piece's station search to one root for points within its radius.
pub(super) const PIECE_TURN: f64 = 0.5;

/// One piece of a geometric alignment: a plan curve of linear curvature under one stretch
/// of profile, relative to its start.
#[derive(Clone, Copy, Debug)]
pub(super) struct Piece {
    /// Horizontal distance of the start from the opening point, m.
    pub(super) h0: f64,
    /// Horizontal length, m.
    pub(super) h_len: f64,
    pub(super) start: [f64; 3],
    pub(super) psi0: f64,
    pub(super) k0: f64,
    pub(super) kd: f64,
    pub(super) vertical: Vertical,
}

impl Piece {
    /// Plan curvature (per horizontal metre) at horizontal offset `u`.
    fn kappa(&self, u: f64) -> f64 {
        self.k0 + self.kd * u
    }

    /// Horizontal offset at local 3D length `t`.
    pub(super) fn u_at(&self, t: f64) -> f64 {
        self.vertical.at(t).0
    }

    /// (centre, tangent, left, up) at local 3D length `t`, and (κ_h·cos²θ, dθ/ds) for the
    /// projection's derivative.
    pub(super) fn frame_rates(&self, t: f64) -> ([[f64; 3]; 4], [f64; 2]) {
        let (u, z, th, th_rate) = self.vertical.at(t);
        let off = plan_offset(self.k0, self.kd, u);
        let (s0, c0) = self.psi0.sin_cos();
        let psi = self.psi0 + u * (self.k0 + 0.5 * self.kd * u);
        let (sp, cp) = psi.sin_cos();
        let (sg, cg) = th.sin_cos();
        (
            [
                [
                    self.start[0] + c0 * off[0] - s0 * off[1],
                    self.start[1] + s0 * off[0] + c0 * off[1],
                    self.start[2] + z,
                ],
                [cg * cp, cg * sp, sg],
                [-sp, cp, 0.0],
                [-sg * cp, -sg * sp, cg],
            ],
            [self.kappa(u) * cg * cg, th_rate],
        )
    }

    pub(super) fn frame(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 3], [f64; 3]) {
        let ([c, x, y, z], _) = self.frame_rates(t);
        (c, x, y, z)
    }

    /// f(t) = (p − c(t))·X(t) and f'(t) = −1 + κ_h cos²θ·y + θ'·z.
    fn foot(&self, p: [f64; 3], t: f64) -> (f64, f64, f64) {
        let ([c, x, y, z], [ky, kz]) = self.frame_rates(t);
        let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let dot = |a: [f64; 3]| d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
        let (f, dy, dz) = (dot(x), dot(y), dot(z));
        (f, -1.0 + ky * dy + kz * dz, dot(d))
    }

    /// Local chainage of the section plane through `p`: inside `[0, length]` when a plane
    /// of the piece holds it (Newton kept in the bracket where f changes sign, bisection
    /// when a step leaves it), else beyond the nearer end.
    pub(super) fn project(&self, p: [f64; 3], length: f64) -> f64 {
        let (f0, _, _) = self.foot(p, 0.0);
        let (f1, _, _) = self.foot(p, length);
        if f0 < 0.0 && f1 < 0.0 {
            return f0.min(-f64::MIN_POSITIVE);
        }
        if f0 > 0.0 && f1 > 0.0 {
            return length + f1.max(f64::MIN_POSITIVE);
        }
        if f0 < 0.0 && f1 > 0.0 {
            // The far side of the centre of curvature: no plane holds p nearby. Report
            // the nearer end, outside.
            let (_, _, d0) = self.foot(p, 0.0);
            let (_, _, d1) = self.foot(p, length);
            return if d0 <= d1 { -1.0 } else { length + 1.0 };
        }
        // f0 ≥ 0 ≥ f1: a foot within the piece.
        let (mut lo, mut hi) = (0.0, length);
        let mut t = if f0 - f1 > 0.0 {
            length * f0 / (f0 - f1)
        } else {
            0.0
        };
        for _ in 0..60 {
            let (f, fp, _) = self.foot(p, t);
            if f == 0.0 {
                return t;
            }
            if f > 0.0 {
                lo = t;
            } else {
                hi = t;
            }
            let mut next = if fp < 0.0 { t - f / fp } else { f64::NAN };
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let step = (next - t).abs();
            t = next;
            if step <= 1e-13 * (1.0 + t.abs()) || hi - lo <= 1e-13 * (1.0 + t.abs()) {
                break;
            }
        }
        t
    }

    /// Plan heading change from the start to local 3D length `t`, rad.
    pub(super) fn turn(&self, t: f64) -> f64 {
        let u = self.u_at(t);
        u * (self.k0 + 0.5 * self.kd * u)
    }

    /// Rate of change of the plan azimuth per metre of chainage at local `t`.
    pub(super) fn plan_rate(&self, t: f64) -> f64 {
        let (u, _, th, _) = self.vertical.at(t);
        self.kappa(u) * th.cos()
    }

    /// Bound on the centreline's curvature on the piece (plan and vertical), 1/m.
    pub(super) fn max_curvature(&self) -> f64 {
        self.k0.abs().max(self.kappa(self.h_len).abs()) + self.vertical.max_rate()
    }

    /// A straight on a constant grade, or a level curve.
    pub(super) fn is_simple(&self) -> bool {
        let constant_grade = matches!(self.vertical, Vertical::Poly { c, .. } if c == 0.0);
        let level = matches!(self.vertical, Vertical::Poly { g0, c } if g0 == 0.0 && c == 0.0);
        (self.k0 == 0.0 && self.kd == 0.0 && constant_grade) || level
    }
}

/// The s ↔ h ↔ station maps of a geometric alignment.
#[derive(Clone, Debug)]
pub(super) struct Horizontal {
    pub(super) stationing: Stationing,
    /// Total horizontal length, m.
    pub(super) h_len: f64,
}

impl Alignment {
    /// Lays out an alignment from a plan and a profile over the horizontal distance, from
    /// the opening point (roadway frame origin) heading along X. Heights are taken
    /// relative to the profile's height at h = 0. `field` prefixes error field names:
    /// `field.plan[i]`, `field.profile[i]`, `field.station_equation[i]`.
    pub fn from_geometry(
        field: &str,
        plan: &[PlanElement],
        profile: &[Pvi],
        stationing: Stationing,
    ) -> Result<Alignment> {
        let bad = |f: String, message: String| CoreError::Alignment { field: f, message };
        if plan.is_empty() {
            return Err(bad(field.into(), "needs at least one plan element".into()));
        }
        // Plan elements laid end to end: (h0, start xy, heading, k0, kd, length).
        let mut els = Vec::with_capacity(plan.len());
        let (mut xy, mut psi, mut h) = ([0.0f64; 2], 0.0f64, 0.0f64);
        for (i, e) in plan.iter().enumerate() {
            let f = format!("{field}.plan[{i}]");
            let l = e.length_m;
            if !(l.is_finite() && l > 0.0 && l <= 1.0e5) {
                return Err(bad(
                    f,
                    format!("length {l} m: must be > 0 and at most 100 km"),
                ));
            }
            for k in [e.curvature_start, e.curvature_end] {
                if !(k.is_finite() && k.abs() <= 0.2) {
                    return Err(bad(
                        f,
                        format!("curvature {k} 1/m: the radius must be at least 5 m"),
                    ));
                }
            }
            let kd = (e.curvature_end - e.curvature_start) / l;
            els.push((h, xy, psi, e.curvature_start, kd, l));
            let (end, turn) = e.end_local();
            let (s, c) = psi.sin_cos();
            xy = [
                xy[0] + c * end[0] - s * end[1],
                xy[1] + s * end[0] + c * end[1],
            ];
            psi += turn;
            h += l;
        }
        let h_end = h;
        let segs = segments(&format!("{field}.profile"), profile, h_end)?;
        let z_origin = segs
            .iter()
            .find(|s| s.h1 >= 0.0)
            .map_or(0.0, |s| s.z_at(0.0));
        for (i, e) in stationing.equations.iter().enumerate() {
            let f = format!("{field}.station_equation[{i}]");
            let ok_order = i == 0 || e.internal > stationing.equations[i - 1].internal;
            if !(e.internal.is_finite() && e.ahead.is_finite() && ok_order) {
                return Err(bad(
                    f,
                    "station equations must be finite and in increasing internal station".into(),
                ));
            }
            let rel = e.internal - stationing.start;
            if !(-1e-6..=h_end + 1e-6).contains(&rel) {
                return Err(bad(
                    f,
                    format!(
                        "internal station {:.4} lies outside the alignment ({:.4} to {:.4})",
                        e.internal,
                        stationing.start,
                        stationing.start + h_end
                    ),
                ));
            }
        }
        // Breakpoints: plan elements and profile stretches, then split by turn.
        let mut cuts: Vec<f64> = els.iter().map(|e| e.0).collect();
        cuts.extend(segs.iter().map(|s| s.h0).filter(|&x| x > 0.0 && x < h_end));
        cuts.push(h_end);
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * (1.0 + b.abs()));
        let mut elements = Vec::new();
        let mut s0 = 0.0;
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let mid = 0.5 * (a + b);
            let ei = els.partition_point(|e| e.0 <= mid).saturating_sub(1);
            let si = segs.partition_point(|s| s.h0 <= mid).saturating_sub(1);
            let (eh0, exy, epsi, ek0, ekd, _) = els[ei];
            let seg = segs[si];
            let kmax = (ek0 + ekd * (a - eh0))
                .abs()
                .max((ek0 + ekd * (b - eh0)).abs())
                + seg.shape.max_rate();
            let n = ((kmax * (b - a)) / PIECE_TURN).ceil().clamp(1.0, 1.0e6) as usize;
            for k in 0..n {
                let ha = a + (b - a) * k as f64 / n as f64;
                let hb = if k + 1 == n {
                    b
                } else {
                    a + (b - a) * (k + 1) as f64 / n as f64
                };
                let u = ha - eh0;
                let off = plan_offset(ek0, ekd, u);
                let (s, c) = epsi.sin_cos();
                let vertical = seg.shape.shifted(ha - seg.h0);
                let piece = Piece {
                    h0: ha,
                    h_len: hb - ha,
                    start: [
                        exy[0] + c * off[0] - s * off[1],
                        exy[1] + s * off[0] + c * off[1],
                        seg.z_at(ha) - z_origin,
                    ],
                    psi0: epsi + u * (ek0 + 0.5 * ekd * u),
                    k0: ek0 + ekd * u,
                    kd: ekd,
                    vertical,
                };
                let length = vertical.length(hb - ha);
                let th = seg.shape.theta_at_u(ha - seg.h0);
                elements.push(Element {
                    s0,
                    length,
                    kappa: 0.0,
                    grade_sin: th.sin(),
                    grade_cos: th.cos(),
                    start: piece.start,
                    azimuth0: piece.psi0,
                    piece: Some(piece),
                });
                s0 += length;
            }
        }
        Ok(Alignment::assemble(
            elements,
            Vec::new(),
            Some(Horizontal {
                stationing,
                h_len: h_end,
            }),
        ))
    }

    /// Horizontal distance from the opening point at chainage `s` (along the straight
    /// extensions beyond the ends), m. The chainage itself on a TOML design, whose
    /// stations count the 3D length.
    pub fn horizontal_at(&self, s: f64) -> f64 {
        if self.horizontal.is_none() {
            return s;
        }
        let e = self.element_at(s);
        let Some(p) = &e.piece else { return s };
        let t = s - e.s0;
        if t < 0.0 {
            return p.h0 + t * e.grade_cos;
        }
        if t > e.length {
            let (_, x, _, _) = p.frame(e.length);
            return p.h0 + p.h_len + (t - e.length) * x[0].hypot(x[1]);
        }
        p.h0 + p.u_at(t)
    }

    /// Chainage (3D length) at horizontal distance `h`, m: the inverse of
    /// [`Alignment::horizontal_at`].
    pub fn chainage_at_horizontal(&self, h: f64) -> f64 {
        if self.horizontal.is_none() {
            return h;
        }
        // horizontal_at is increasing: bisect on the element, then on the chainage.
        let (mut lo, mut hi) = (-1.0e7, self.length + 1.0e7);
        if h >= 0.0 {
            lo = 0.0;
        }
        let total = self.horizontal_at(self.length);
        if h <= total {
            hi = self.length;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.horizontal_at(mid) < h {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-12 * (1.0 + hi.abs()) {
                break;
            }
        }
        0.5 * (lo + hi)
    }

    /// The station as the design file states it at chainage `s`: its start station plus
    /// the horizontal distance, through its station equations. The chainage itself on a
    /// TOML design.
    pub fn file_station(&self, s: f64) -> f64 {
        match &self.horizontal {
            None => s,
            Some(hz) => hz
                .stationing
                .stated(hz.stationing.start + self.horizontal_at(s)),
        }
    }

    /// The chainages at which the file states station `station` (more than one where a
    /// station equation makes stations repeat; none outside the alignment).
    pub fn chainages_at_station(&self, station: f64) -> Vec<f64> {
        match &self.horizontal {
            None => {
                if (0.0..=self.length).contains(&station) {
                    vec![station]
                } else {
                    Vec::new()
                }
            }
            Some(hz) => hz
                .stationing
                .internal(station)
                .into_iter()
                .map(|i| i - hz.stationing.start)
                .filter(|h| (-1e-9..=hz.h_len + 1e-9).contains(h))
                .map(|h| self.chainage_at_horizontal(h).clamp(0.0, self.length))
                .collect(),
        }
    }

    /// The stationing of a geometric alignment (`None` for a TOML design).
    pub fn stationing(&self) -> Option<&Stationing> {
        self.horizontal.as_ref().map(|h| &h.stationing)
    }
}

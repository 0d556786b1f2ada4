//! The vertical profile of a geometric alignment: the floor centreline's height z(h) as a
//! function of the horizontal distance h from the opening point, made of grade lines
//! through points of vertical intersection (PVIs), joined at a PVI by a parabolic or a
//! circular vertical curve (or meeting there in a kink, as a design without a curve does).
//!
//! A parabola of horizontal length L at a PVI between grades g1 and g2 runs from h − L/2
//! to h + L/2 with z'' = (g2 − g1)/L, as road design defines it. A circle of radius R is
//! tangent to both grade lines: its tangent length along them is R·tan(|Δθ|/2), θ the
//! grade angle atan(g), so it starts R·tan(|Δθ|/2)·cos θ1 before the PVI in plan.

use super::spiral::gauss_legendre;
use crate::error::{CoreError, Result};

/// A vertical curve at a PVI.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum VerticalCurve {
    /// A parabola (z'' constant in the horizontal distance) of this horizontal length, m.
    Parabola {
        /// Horizontal length, m, centred on the PVI.
        length_m: f64,
    },
    /// A circular arc of this radius (m) in the vertical plane, tangent to both grades.
    Circle {
        /// Radius, m.
        radius_m: f64,
    },
}

/// A point of vertical intersection: where two grade lines of the profile meet.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Pvi {
    /// Horizontal distance from the opening point along the plan alignment, m.
    pub h_m: f64,
    /// Height, m (any datum: the alignment subtracts the height at h = 0).
    pub z_m: f64,
    /// The vertical curve rounding this PVI, if any (not on the first or last PVI).
    pub curve: Option<VerticalCurve>,
}

/// How far a profile may fall short of either end of the plan alignment, m: it is
/// continued along its end grade (exported files round the first PVI's station).
pub const PROFILE_SHORT_M: f64 = 0.01;

/// The profile's height at horizontal distance `h` (on its vertical curves where they
/// are), m; `None` if the PVIs do not form a profile reaching `h`.
pub fn profile_height_at(pvis: &[Pvi], h: f64) -> Option<f64> {
    let segs = segments("profile", pvis, h.max(0.0)).ok()?;
    let i = segs.partition_point(|s| s.h0 <= h).checked_sub(1)?;
    (h <= segs[i].h1 + 1e-9).then(|| segs[i].z_at(h))
}

/// The shape of a stretch of profile, relative to its start (u = 0, z = 0).
#[derive(Clone, Copy, Debug)]
pub(super) enum Vertical {
    /// z(u) = g0·u + c·u²/2: a grade line (c = 0) or a parabola.
    Poly { g0: f64, c: f64 },
    /// A circle of signed radius r (> 0 sag: the grade angle rises), grade angle θ0 at u = 0.
    Circle { theta0: f64, r: f64 },
}

/// Where a stretch of the profile is at a local 3D length: (horizontal u, height z, grade
/// angle θ, dθ/ds).
pub(super) type VerticalAt = (f64, f64, f64, f64);

impl Vertical {
    /// The same curve restarted at horizontal offset `u` (its height there is not kept).
    pub(super) fn shifted(self, u: f64) -> Vertical {
        match self {
            Vertical::Poly { g0, c } => Vertical::Poly { g0: g0 + c * u, c },
            Vertical::Circle { theta0, r } => Vertical::Circle {
                theta0: (theta0.sin() + u / r).clamp(-1.0, 1.0).asin(),
                r,
            },
        }
    }

    /// Height at horizontal offset `u`.
    pub(super) fn z_at_u(self, u: f64) -> f64 {
        match self {
            Vertical::Poly { g0, c } => u * (g0 + 0.5 * c * u),
            Vertical::Circle { theta0, r } => {
                let th = (theta0.sin() + u / r).clamp(-1.0, 1.0).asin();
                -r * (th.cos() - theta0.cos())
            }
        }
    }

    /// Grade angle at horizontal offset `u`, rad.
    pub(super) fn theta_at_u(self, u: f64) -> f64 {
        match self {
            Vertical::Poly { g0, c } => (g0 + c * u).atan(),
            Vertical::Circle { theta0, r } => (theta0.sin() + u / r).clamp(-1.0, 1.0).asin(),
        }
    }

    /// Most |dθ/ds| on the stretch, 1/m.
    pub(super) fn max_rate(self) -> f64 {
        match self {
            Vertical::Poly { c, .. } => c.abs(),
            Vertical::Circle { r, .. } => 1.0 / r.abs(),
        }
    }

    /// 3D length of the stretch from u = 0 to `u`, m.
    pub(super) fn length(self, u: f64) -> f64 {
        match self {
            Vertical::Poly { g0, c } => {
                if c == 0.0 {
                    u * (1.0 + g0 * g0).sqrt()
                } else {
                    gauss_legendre(0.0, u, 1, |v| {
                        let w = g0 + c * v;
                        [(1.0 + w * w).sqrt(), 0.0]
                    })[0]
                }
            }
            Vertical::Circle { theta0, r } => {
                let th = (theta0.sin() + u / r).clamp(-1.0, 1.0).asin();
                (th - theta0) * r
            }
        }
    }

    /// The point at 3D length `t` from the start.
    pub(super) fn at(self, t: f64) -> VerticalAt {
        match self {
            Vertical::Poly { g0, c } => {
                let u = if c == 0.0 {
                    t / (1.0 + g0 * g0).sqrt()
                } else {
                    // Newton on S(u) = t: S' = √(1 + w²) ≥ 1, S'' bounded, from the
                    // chord's guess; quadratic convergence in 3–4 steps.
                    let mut u = t / (1.0 + g0 * g0).sqrt();
                    for _ in 0..8 {
                        let w = g0 + c * u;
                        let step = (self.length(u) - t) / (1.0 + w * w).sqrt();
                        u -= step;
                        if step.abs() <= 1e-14 * (1.0 + u.abs()) {
                            break;
                        }
                    }
                    u
                };
                let w = g0 + c * u;
                let rate = c / (1.0 + w * w).powf(1.5);
                (u, u * (g0 + 0.5 * c * u), w.atan(), rate)
            }
            Vertical::Circle { theta0, r } => {
                let th = theta0 + t / r;
                (
                    r * (th.sin() - theta0.sin()),
                    -r * (th.cos() - theta0.cos()),
                    th,
                    1.0 / r,
                )
            }
        }
    }
}

/// One stretch of the profile: `[h0, h1]` with height `z0` at `h0`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Segment {
    pub(super) h0: f64,
    pub(super) h1: f64,
    pub(super) z0: f64,
    pub(super) shape: Vertical,
}

impl Segment {
    pub(super) fn z_at(&self, h: f64) -> f64 {
        self.z0 + self.shape.z_at_u(h - self.h0)
    }
}

/// Tightest vertical curve, m (as a plan curve's radius): bounds how finely the
/// alignment is cut into pieces.
const MIN_VERTICAL_RADIUS_M: f64 = 5.0;

/// Largest grade angle a profile may have, rad (±35°, as a TOML element's gradient).
const MAX_GRADE: f64 = 0.61;

/// The profile's stretches covering `[0, h_end]`, from its PVIs. `field` names the PVIs
/// in errors (`field[i]`).
pub(super) fn segments(field: &str, pvis: &[Pvi], h_end: f64) -> Result<Vec<Segment>> {
    let err = |i: usize, message: String| CoreError::Alignment {
        field: format!("{field}[{i}]"),
        message,
    };
    if pvis.len() < 2 {
        return Err(CoreError::Alignment {
            field: field.into(),
            message: format!("a profile needs at least two PVIs, found {}", pvis.len()),
        });
    }
    for (i, p) in pvis.iter().enumerate() {
        if !(p.h_m.is_finite() && p.z_m.is_finite() && p.h_m.abs() < 1e9 && p.z_m.abs() < 1e9) {
            return Err(err(i, "station and height must be finite numbers".into()));
        }
        if i > 0 && p.h_m <= pvis[i - 1].h_m {
            return Err(err(
                i,
                format!(
                    "station {:.4} m is not beyond the previous PVI's ({:.4} m): PVIs must be in increasing station",
                    p.h_m,
                    pvis[i - 1].h_m
                ),
            ));
        }
        if p.curve.is_some() && (i == 0 || i == pvis.len() - 1) {
            return Err(err(
                i,
                "the first and last PVI cannot carry a vertical curve".into(),
            ));
        }
    }
    let grade: Vec<f64> = pvis
        .windows(2)
        .map(|w| (w[1].z_m - w[0].z_m) / (w[1].h_m - w[0].h_m))
        .collect();
    for (i, g) in grade.iter().enumerate() {
        if g.atan().abs() > MAX_GRADE {
            return Err(err(
                i + 1,
                format!(
                    "the grade from the previous PVI is {:.2} % ({:.1}°): at most ±35°",
                    g * 100.0,
                    g.atan().to_degrees()
                ),
            ));
        }
    }
    // (bvc, evc, z at bvc, shape) of each curve, in order.
    let mut curves: Vec<(usize, f64, f64, f64, Vertical)> = Vec::new();
    for (i, p) in pvis.iter().enumerate() {
        let Some(curve) = p.curve else { continue };
        let (g1, g2) = (grade[i - 1], grade[i]);
        match curve {
            VerticalCurve::Parabola { length_m: l } => {
                if !(l.is_finite() && l > 0.0) {
                    return Err(err(i, format!("parabola length {l} m: must be > 0")));
                }
                if l < MIN_VERTICAL_RADIUS_M * (g2 - g1).abs() {
                    return Err(err(
                        i,
                        format!(
                            "a parabola of {l} m for a grade change of {:.2} % bends on a radius of {:.2} m: at least {MIN_VERTICAL_RADIUS_M} m",
                            (g2 - g1) * 100.0,
                            l / (g2 - g1).abs()
                        ),
                    ));
                }
                let h0 = p.h_m - l / 2.0;
                curves.push((
                    i,
                    h0,
                    p.h_m + l / 2.0,
                    p.z_m - g1 * l / 2.0,
                    Vertical::Poly {
                        g0: g1,
                        c: (g2 - g1) / l,
                    },
                ));
            }
            VerticalCurve::Circle { radius_m: r } => {
                if !(r.is_finite() && r >= MIN_VERTICAL_RADIUS_M) {
                    return Err(err(
                        i,
                        format!("circular curve radius {r} m: must be at least {MIN_VERTICAL_RADIUS_M} m"),
                    ));
                }
                let (t1, t2) = (g1.atan(), g2.atan());
                let d = t2 - t1;
                if d == 0.0 {
                    continue;
                }
                let tl = r * (d.abs() / 2.0).tan();
                curves.push((
                    i,
                    p.h_m - tl * t1.cos(),
                    p.h_m + tl * t2.cos(),
                    p.z_m - tl * t1.sin(),
                    Vertical::Circle {
                        theta0: t1,
                        r: r * d.signum(),
                    },
                ));
            }
        }
    }
    let eps = 1e-9;
    for (k, c) in curves.iter().enumerate() {
        let (i, h0, h1) = (c.0, c.1, c.2);
        let before = if k > 0 { curves[k - 1].2 } else { pvis[0].h_m };
        let after = curves.get(k + 1).map_or(pvis[pvis.len() - 1].h_m, |n| n.1);
        if h0 < before - eps || h1 > after + eps {
            return Err(err(
                i,
                format!(
                    "the vertical curve from {h0:.4} m to {h1:.4} m overlaps the previous or next curve or runs past the end of the profile ({before:.4} m to {after:.4} m free)"
                ),
            ));
        }
        // A curve rounds its own PVI only.
        if (i > 1 && h0 < pvis[i - 1].h_m - eps)
            || (i + 1 < pvis.len() && h1 > pvis[i + 1].h_m + eps)
        {
            return Err(err(
                i,
                format!(
                    "the vertical curve from {h0:.4} m to {h1:.4} m reaches past a neighbouring PVI"
                ),
            ));
        }
    }
    let (first, last) = (pvis[0].h_m, pvis[pvis.len() - 1].h_m);
    if first > PROFILE_SHORT_M || last < h_end - PROFILE_SHORT_M {
        return Err(CoreError::Alignment {
            field: field.into(),
            message: format!(
                "the profile runs from {first:.4} m to {last:.4} m but the plan alignment from 0 to {h_end:.4} m: it must cover it (to within {PROFILE_SHORT_M} m)"
            ),
        });
    }
    // Grade lines between the curves, split at every PVI without a curve (a kink).
    let n = pvis.len();
    let grade_line = |from: f64, to: f64, out: &mut Vec<Segment>| {
        for j in 0..n - 1 {
            let lo = if j == 0 { from } else { from.max(pvis[j].h_m) };
            let hi = if j == n - 2 {
                to
            } else {
                to.min(pvis[j + 1].h_m)
            };
            if hi > lo {
                let g = grade[j];
                out.push(Segment {
                    h0: lo,
                    h1: hi,
                    z0: pvis[j].z_m + g * (lo - pvis[j].h_m),
                    shape: Vertical::Poly { g0: g, c: 0.0 },
                });
            }
        }
    };
    let mut out = Vec::new();
    let mut at = first.min(0.0);
    for c in &curves {
        grade_line(at, c.1, &mut out);
        out.push(Segment {
            h0: c.1,
            h1: c.2,
            z0: c.3,
            shape: c.4,
        });
        at = c.2;
    }
    grade_line(at, last.max(h_end), &mut out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parabola_is_the_closed_form() {
        // g1 = +3 %, g2 = −2 %, L = 80 m at PVI (100, 10): z = z_bvc + g1 x + (g2 − g1) x² / 2L.
        let pvis = [
            Pvi {
                h_m: 0.0,
                z_m: 7.0,
                curve: None,
            },
            Pvi {
                h_m: 100.0,
                z_m: 10.0,
                curve: Some(VerticalCurve::Parabola { length_m: 80.0 }),
            },
            Pvi {
                h_m: 200.0,
                z_m: 8.0,
                curve: None,
            },
        ];
        let s = segments("p", &pvis, 200.0).unwrap();
        assert_eq!(s.len(), 3);
        let bvc = &s[1];
        assert!((bvc.h0 - 60.0).abs() < 1e-12 && (bvc.h1 - 140.0).abs() < 1e-12);
        for x in [0.0, 10.0, 40.0, 80.0] {
            let want = 8.8 + 0.03 * x - 0.05 * x * x / 160.0;
            assert!((bvc.z_at(60.0 + x) - want).abs() < 1e-12);
        }
    }

    #[test]
    fn circle_length_and_angle() {
        let v = Vertical::Circle {
            theta0: 0.02,
            r: -500.0,
        };
        let (u, z, th, rate) = v.at(10.0);
        assert!((th - (0.02 - 0.02)).abs() < 1e-15 && (rate + 1.0 / 500.0).abs() < 1e-15);
        assert!((v.length(u) - 10.0).abs() < 1e-12);
        assert!((v.z_at_u(u) - z).abs() < 1e-12);
    }
}

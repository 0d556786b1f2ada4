//! Plan geometry whose curvature is linear in the horizontal distance: the clothoid (Euler
//! spiral), with the straight (κ = 0) and the circular arc (κ constant) as its special
//! cases.
//!
//! Along a clothoid the heading is ψ(u) = ψ0 + κ0·u + κ'·u²/2 and the position is
//! `∫₀ᵘ (cos ψ, sin ψ) dv` — generalised Fresnel integrals. None of the crates this
//! project has checked evaluates them, and the classical route through C(x), S(x)
//! does not serve a clothoid that starts on a curve (a compound spiral between two arcs,
//! κ0 ≠ 0): it becomes the difference of two Fresnel integrals at large, nearly equal
//! arguments, which loses most digits on the flat spirals of a roadway. So they are
//! integrated here directly, by Gauss–Legendre quadrature: 10 nodes, exact for
//! polynomials of degree 19, on panels across which |κ|·width is at most 1 rad. The
//! rule's error term, (n!)⁴/((2n+1)((2n)!)³)·w²¹·max|f⁽²⁰⁾| with |f⁽²⁰⁾| ≲ |κ|²⁰ there,
//! is then below 1e-30 of the panel width w, so the position is exact to rounding (tested
//! against Abramowitz & Stegun's table of C(x), S(x) and against mpmath).

/// Nodes (positive half) and weights of 10-point Gauss–Legendre quadrature on [−1, 1],
/// with the digits the tables print (the compiler rounds them to f64).
#[allow(clippy::excessive_precision)]
const GL_X: [f64; 5] = [
    0.148_874_338_981_631_210_884_826_0,
    0.433_395_394_129_247_190_799_265_9,
    0.679_409_568_299_024_406_234_327_4,
    0.865_063_366_688_984_510_732_096_7,
    0.973_906_528_517_171_720_077_964_0,
];
#[allow(clippy::excessive_precision)]
const GL_W: [f64; 5] = [
    0.295_524_224_714_752_870_173_893_0,
    0.269_266_719_309_996_355_091_226_9,
    0.219_086_362_515_982_043_995_534_9,
    0.149_451_349_150_580_593_145_776_3,
    0.066_671_344_308_688_137_593_568_8,
];

/// Most heading change per unit of |κ|·width on one quadrature panel, rad.
const PANEL_RATE: f64 = 1.0;

/// `∫ₐᵇ f(v) dv` by 10-point Gauss–Legendre on `panels` equal panels.
pub(crate) fn gauss_legendre(
    a: f64,
    b: f64,
    panels: usize,
    f: impl Fn(f64) -> [f64; 2],
) -> [f64; 2] {
    let n = panels.max(1);
    let w = (b - a) / n as f64;
    let mut sum = [0.0; 2];
    for p in 0..n {
        let mid = a + (p as f64 + 0.5) * w;
        let half = w / 2.0;
        let mut acc = [0.0; 2];
        for k in 0..5 {
            let d = half * GL_X[k];
            let (f1, f2) = (f(mid - d), f(mid + d));
            acc[0] += GL_W[k] * (f1[0] + f2[0]);
            acc[1] += GL_W[k] * (f1[1] + f2[1]);
        }
        sum[0] += acc[0] * half;
        sum[1] += acc[1] * half;
    }
    sum
}

/// A plan curve from the origin heading along +x, curvature κ(u) = `k0 + kd·u` (1/m,
/// positive left): the point at horizontal distance `u` (may be negative).
pub(crate) fn plan_offset(k0: f64, kd: f64, u: f64) -> [f64; 2] {
    if kd == 0.0 {
        if k0 == 0.0 {
            return [u, 0.0];
        }
        // 1 − cos a = 2 sin²(a/2): no cancellation on flat arcs.
        let r = 1.0 / k0;
        let a = k0 * u;
        let h = (0.5 * a).sin();
        return [r * a.sin(), 2.0 * r * h * h];
    }
    let kmax = k0.abs().max((k0 + kd * u).abs());
    let panels = ((kmax * u.abs()) / PANEL_RATE).ceil().clamp(1.0, 1.0e6) as usize;
    gauss_legendre(0.0, u, panels, |v| {
        let (s, c) = (v * (k0 + 0.5 * kd * v)).sin_cos();
        [c, s]
    })
}

/// The Fresnel integrals `C(x) = ∫₀ˣ cos(πt²/2) dt`, `S(x) = ∫₀ˣ sin(πt²/2) dt` (the
/// normalisation of Abramowitz & Stegun 7.3.1–2), by the same quadrature as the
/// clothoid: a clothoid of parameter A from a tangent ends at
/// `A√π · (C(L/(A√π)), S(L/(A√π)))`.
pub fn fresnel(x: f64) -> (f64, f64) {
    let p = plan_offset(0.0, std::f64::consts::PI, x);
    (p[0], p[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_is_exact_to_degree_19() {
        // ∫₋₁¹ x^n dx = 2/(n+1) for even n, 0 for odd n.
        for n in 0..=19 {
            let got = gauss_legendre(-1.0, 1.0, 1, |x| [x.powi(n), 0.0])[0];
            let want = if n % 2 == 0 {
                2.0 / (n as f64 + 1.0)
            } else {
                0.0
            };
            assert!((got - want).abs() < 1e-15, "x^{n}: {got} vs {want}");
        }
        // Degree 20 is not exact: the rule really has 10 nodes.
        let got = gauss_legendre(-1.0, 1.0, 1, |x| [x.powi(20), 0.0])[0];
        assert!((got - 2.0 / 21.0).abs() > 1e-6);
    }

    #[test]
    fn arcs_and_lines_are_closed_form() {
        assert_eq!(plan_offset(0.0, 0.0, 3.0), [3.0, 0.0]);
        let p = plan_offset(0.1, 0.0, 10.0 * std::f64::consts::FRAC_PI_2);
        assert!((p[0] - 10.0).abs() < 1e-12 && (p[1] - 10.0).abs() < 1e-12);
        // A clothoid of vanishing kd tends to the arc.
        let q = plan_offset(0.1, 1e-12, 10.0 * std::f64::consts::FRAC_PI_2);
        assert!((q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
    }
}

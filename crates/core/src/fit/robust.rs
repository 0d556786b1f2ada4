//! Robust least squares for the fits: Levenberg–Marquardt on Tukey-weighted residuals
//! (iteratively reweighted), with a numerical Jacobian and an annealed cut-off.
//!
//! Why by hand: the residual of a point is its δ from an outline that is rebuilt for
//! every parameter vector, so there is no closed-form Jacobian to give a solver crate,
//! and the robust weights and the shrinking cut-off are the part that matters; what is
//! left is a k × k solve (k ≤ 9), done with nalgebra.
//!
//! The cut-off starts wide (`start_cutoff_m`: clutter and a rough first guess both lie
//! within it) and shrinks each iteration towards 4.685 robust σ of the inliers (Tukey's
//! 95 %-efficiency constant), never below `min_cutoff_m`. A point beyond the cut-off
//! has no weight: pipes, doors and people in the opening do not pull the fit.

use nalgebra::{DMatrix, DVector};

use super::FitError;

/// What a fit minimises: one residual per point (m), NaN where a point does not take
/// part (outside the roadway's length).
pub trait Residuals {
    /// Number of parameters.
    fn params(&self) -> usize;
    /// The residuals at `p` into `out` (one per point); an error for a parameter
    /// vector that makes no valid model (a negative width).
    fn residuals(&self, p: &[f64], out: &mut [f64]) -> Result<(), FitError>;
    /// Number of points.
    fn points(&self) -> usize;
    /// Step of the numerical derivative per parameter.
    fn steps(&self) -> Vec<f64>;
}

/// Settings of [`solve`].
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// First cut-off, m.
    pub start_cutoff_m: f64,
    /// Smallest cut-off, m.
    pub min_cutoff_m: f64,
    /// Iterations at most.
    pub max_iterations: usize,
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            start_cutoff_m: 0.5,
            min_cutoff_m: 0.02,
            max_iterations: 60,
        }
    }
}

/// What [`solve`] found.
#[derive(Clone, Debug)]
pub struct Solved {
    /// The parameters.
    pub params: Vec<f64>,
    /// Their standard deviations (from the weighted normal matrix and the inliers'
    /// scatter; the residuals of a rough surface are correlated, so these are lower
    /// bounds).
    pub sigma: Vec<f64>,
    /// The last cut-off, m.
    pub cutoff_m: f64,
    /// Robust σ of the inliers' residuals, m.
    pub scatter_m: f64,
    /// The residuals at the solution.
    pub residuals: Vec<f64>,
    /// Points within the cut-off.
    pub inliers: usize,
    /// Iterations made.
    pub iterations: usize,
}

fn tukey(r: f64, c: f64) -> f64 {
    let t = r / c;
    if t.abs() >= 1.0 || !t.is_finite() {
        0.0
    } else {
        (1.0 - t * t).powi(2)
    }
}

fn rho(r: f64, c: f64) -> f64 {
    let t = r / c;
    if !t.is_finite() || t.abs() >= 1.0 {
        c * c / 6.0
    } else {
        c * c / 6.0 * (1.0 - (1.0 - t * t).powi(3))
    }
}

fn cost(r: &[f64], c: f64) -> f64 {
    r.iter().filter(|v| v.is_finite()).map(|&v| rho(v, c)).sum()
}

/// 1.4826 × the median |r| of the residuals within `c`.
fn scatter(r: &[f64], c: f64) -> Option<f64> {
    let mut a: Vec<f64> = r
        .iter()
        .filter(|v| v.is_finite() && v.abs() < c)
        .map(|v| v.abs())
        .collect();
    if a.len() < 10 {
        return None;
    }
    let m = a.len() / 2;
    a.select_nth_unstable_by(m, f64::total_cmp);
    Some(1.4826 * a[m])
}

/// Minimises the Tukey cost of `model`'s residuals from `p0` (module doc).
pub fn solve(model: &dyn Residuals, p0: &[f64], s: &Settings) -> Result<Solved, FitError> {
    let (k, n) = (model.params(), model.points());
    let steps = model.steps();
    let mut p = p0.to_vec();
    let mut r = vec![0.0; n];
    model.residuals(&p, &mut r)?;
    let mut c = s.start_cutoff_m;
    let mut lambda = 1e-3;
    let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
    let mut jac = vec![0.0; n * k];
    let mut iterations = 0;
    let mut settled = false;
    for it in 0..s.max_iterations {
        iterations = it + 1;
        // The Jacobian by central differences; one-sided where a step leaves the valid
        // shapes (an arch's shoulder radius reaching its rise), none where both do.
        for j in 0..k {
            let mut q = p.clone();
            q[j] = p[j] + steps[j];
            let plus = model.residuals(&q, &mut rp).is_ok();
            q[j] = p[j] - steps[j];
            let minus = model.residuals(&q, &mut rm).is_ok();
            for i in 0..n {
                jac[i * k + j] = match (plus, minus) {
                    (true, true) => (rp[i] - rm[i]) / (2.0 * steps[j]),
                    (true, false) => (rp[i] - r[i]) / steps[j],
                    (false, true) => (r[i] - rm[i]) / steps[j],
                    (false, false) => 0.0,
                };
            }
        }
        let (a, g) = normal_equations(&r, &jac, k, c);
        let before = cost(&r, c);
        let mut moved = false;
        for _ in 0..12 {
            let mut m = a.clone();
            for j in 0..k {
                m[(j, j)] += lambda * a[(j, j)].max(1e-12);
            }
            let Some(d) = m.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let q: Vec<f64> = p.iter().zip(d.iter()).map(|(x, y)| x + y).collect();
            let mut rq = vec![0.0; n];
            if model.residuals(&q, &mut rq).is_ok() && cost(&rq, c) <= before {
                let small = d.iter().zip(&steps).all(|(x, h)| x.abs() < 0.05 * h);
                p = q;
                r = rq;
                lambda = (lambda / 3.0).max(1e-9);
                moved = !small;
                break;
            }
            lambda *= 10.0;
        }
        let next = scatter(&r, c)
            .map(|sd| (4.685 * sd).max(s.min_cutoff_m))
            .unwrap_or(c)
            .min(c);
        let shrunk = next < 0.98 * c;
        c = next.max(0.7 * c);
        if !moved && !shrunk {
            settled = true;
            break;
        }
    }
    // Settled, but with the cut-off still wide: the points do not lie on the outline
    // (another shape, a cloud with no such surface).
    if !settled || c > 0.3_f64.max(s.min_cutoff_m) {
        return Err(FitError::NotSettled {
            iterations,
            cutoff_m: c,
        });
    }
    let (a, _) = normal_equations(&r, &jac, k, c);
    let w: Vec<f64> = r.iter().map(|&v| tukey(v, c)).collect();
    let inliers = w.iter().filter(|&&x| x > 0.0).count();
    if inliers <= k + 10 {
        return Err(FitError::TooFewInliers {
            inliers,
            cutoff_m: c,
        });
    }
    let sw: f64 = w.iter().sum();
    let swr: f64 = r
        .iter()
        .zip(&w)
        .filter(|(v, _)| v.is_finite())
        .map(|(v, x)| x * v * v)
        .sum();
    let var = swr / (sw - k as f64).max(1.0);
    let Some(inv) = a.try_inverse() else {
        return Err(FitError::NotFixed(
            "the inliers do not fix every parameter (the normal matrix is singular)".into(),
        ));
    };
    let sigma: Vec<f64> = (0..k)
        .map(|j| (var * inv[(j, j)]).max(0.0).sqrt())
        .collect();
    if !sigma.iter().all(|v| v.is_finite()) {
        return Err(FitError::NotFixed(format!(
            "a parameter's uncertainty is not finite ({sigma:?})"
        )));
    }
    Ok(Solved {
        params: p,
        sigma,
        cutoff_m: c,
        scatter_m: scatter(&r, c).unwrap_or(var.sqrt()),
        residuals: r,
        inliers,
        iterations,
    })
}

/// JᵀWJ and JᵀWr over the points with a finite residual and finite derivatives.
fn normal_equations(r: &[f64], jac: &[f64], k: usize, c: f64) -> (DMatrix<f64>, DVector<f64>) {
    let mut a = DMatrix::<f64>::zeros(k, k);
    let mut g = DVector::<f64>::zeros(k);
    for (i, &ri) in r.iter().enumerate() {
        let w = tukey(ri, c);
        if w == 0.0 {
            continue;
        }
        let row = &jac[i * k..(i + 1) * k];
        if !row.iter().all(|v| v.is_finite()) {
            continue;
        }
        for x in 0..k {
            g[x] += w * row[x] * ri;
            for y in x..k {
                a[(x, y)] += w * row[x] * row[y];
            }
        }
    }
    for x in 0..k {
        for y in 0..x {
            a[(x, y)] = a[(y, x)];
        }
    }
    (a, g)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line z = a + b·x with a fifth of the points far off it.
    struct Line {
        x: Vec<f64>,
        z: Vec<f64>,
    }

    impl Residuals for Line {
        fn params(&self) -> usize {
            2
        }
        fn residuals(&self, p: &[f64], out: &mut [f64]) -> Result<(), FitError> {
            for ((o, x), z) in out.iter_mut().zip(&self.x).zip(&self.z) {
                *o = z - (p[0] + p[1] * x);
            }
            Ok(())
        }
        fn points(&self) -> usize {
            self.x.len()
        }
        fn steps(&self) -> Vec<f64> {
            vec![1e-4, 1e-4]
        }
    }

    #[test]
    fn clutter_beyond_the_cutoff_does_not_pull_the_fit() {
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut x, mut z) = (Vec::new(), Vec::new());
        for i in 0..2000 {
            let xi = i as f64 * 0.01;
            x.push(xi);
            let noise = (next() - 0.5) * 0.01;
            // Every fifth point: clutter 0.2–1.0 m off the line.
            let off = if i % 5 == 0 { 0.2 + 0.8 * next() } else { 0.0 };
            z.push(1.0 + 0.05 * xi + noise + off);
        }
        let line = Line { x, z };
        let s = solve(&line, &[1.1, 0.0], &Settings::default()).unwrap();
        assert!((s.params[0] - 1.0).abs() < 2e-3, "{:?}", s.params);
        assert!((s.params[1] - 0.05).abs() < 2e-4, "{:?}", s.params);
        assert!(s.inliers >= 1590 && s.inliers <= 1700, "{}", s.inliers);
        assert!(s.sigma[0] > 0.0 && s.sigma[0] < 1e-3, "{:?}", s.sigma);
    }
}

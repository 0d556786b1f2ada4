//! A design fitted to a scan (`cutmap fit`): where the roadway frame lies in the scan's
//! coordinates (origin, azimuth, gradient) and, for a standard shape, the section's
//! dimensions — robust to clutter in the opening (pipes, doors, machines, people).
//!
//! Two fits, one solver ([`robust`]): every point's residual is its δ from the design
//! outline, and the Tukey-weighted least squares moves the parameters until the inliers'
//! δ are smallest.
//! - [`fit_section`]: a straight corridor of a [`ShapeKind`], from nothing: a first
//!   guess of the axis and the walls from the scan's flat patches ([`guess`]), then the
//!   placement across the axis, the azimuth, the gradient and the dimensions together;
//!   the opening point and the length from the inliers' extent along the axis.
//! - [`fit_placement`]: a known design (any alignment, any section), from a placement
//!   near the truth: the origin across the roadway and the azimuth. Along a straight
//!   roadway the origin's chainage is not seen in the walls, so it stays where it was.
//!
//! Uncertainties are 1σ from the weighted normal matrix and the inliers' scatter; a
//! rough rock surface makes neighbouring residuals alike, so they are lower bounds.

pub mod dims;
mod guess;
pub mod robust;

pub use dims::ShapeKind;
pub use guess::{corridor, Corridor};

use crate::design::{Design, Deviation};
use crate::frames::{Mine, Point, Roadway, RotationConvention, Transform};

use robust::{solve, Residuals, Settings};

/// Why a fit failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    /// The shape's dimensions make no outline.
    #[error("section: {0}")]
    Shape(String),
    /// No first guess.
    #[error("first guess: {0}")]
    Guess(String),
    /// Too few points fit.
    #[error("only {inliers} points lie within {cutoff_m:.3} m of the fitted outline: the scan does not hold this roadway (another shape, another place?)")]
    TooFewInliers {
        /// Points within the cut-off.
        inliers: usize,
        /// The cut-off, m.
        cutoff_m: f64,
    },
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// The solver did not settle: the start is too far from any fit, or the scan holds
    /// no such roadway.
    #[error("the fit did not settle on a surface ({iterations} iterations, the points' cut-off still {cutoff_m:.3} m): start nearer (a [placement] within about 1 m and 5°), or this scan does not hold that roadway (another shape?)")]
    NotSettled {
        /// Iterations made.
        iterations: usize,
        /// The last cut-off, m.
        cutoff_m: f64,
    },
    /// The inliers leave a parameter free.
    #[error("{0}")]
    NotFixed(String),
}

/// Settings of the fits.
#[derive(Clone, Copy, Debug)]
pub struct FitOptions {
    /// Points the solver uses at most (an even subsample; the report uses all).
    pub max_points: usize,
    /// Length of the residual report's windows, m.
    pub section_step_m: f64,
    /// A point of the corridor (x, y in the scan's frame), for a scan of several
    /// parallel corridors: the walls are those either side of it (`fit_section`).
    pub near: Option<[f64; 2]>,
    /// Roughly which way the roadway runs (azimuth, degrees): the fitted axis is the one
    /// of its two directions within 90° of it (`fit_section`; else the azimuth is in
    /// (−90°, 90°]).
    pub azimuth_near_deg: Option<f64>,
    /// Fit a horizontal curvature too (one circular arc; `fit_section`).
    pub curved: bool,
    /// The solver's settings.
    pub solver: Settings,
}

impl Default for FitOptions {
    fn default() -> FitOptions {
        FitOptions {
            max_points: 40_000,
            section_step_m: 1.0,
            near: None,
            azimuth_near_deg: None,
            curved: false,
            solver: Settings::default(),
        }
    }
}

/// Where the roadway frame lies in the scan's frame: the opening point (floor
/// centreline at chainage 0), the azimuth of the roadway's X axis from the scan's X
/// towards its Y, and the gradient (rising positive).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Placement {
    /// Opening point, m.
    pub origin_m: [f64; 3],
    /// Azimuth, degrees.
    pub azimuth_deg: f64,
    /// Gradient, degrees.
    pub gradient_deg: f64,
}

impl Placement {
    /// The scan's frame → roadway frame, for a straight roadway (the gradient is the
    /// alignment's: it is not in this transform).
    pub fn mine_to_roadway(&self) -> Transform<Mine, Roadway> {
        Transform::<Roadway, Mine>::assume_pose(
            RotationConvention::YawPitchRoll,
            [self.azimuth_deg.to_radians(), 0.0, 0.0],
            self.origin_m,
        )
        .inverse()
    }
}

/// 1σ of a placement: across the roadway (left, up), azimuth, gradient.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlacementSigma {
    /// Of the origin to the left, m.
    pub left_m: f64,
    /// Of the origin up, m.
    pub up_m: f64,
    /// Of the azimuth, degrees.
    pub azimuth_deg: f64,
    /// Of the gradient, degrees (`None`: not fitted).
    pub gradient_deg: Option<f64>,
}

/// The residuals over one window of the roadway.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct WindowResiduals {
    /// Start chainage, m.
    pub chainage_from_m: f64,
    /// End chainage, m.
    pub chainage_to_m: f64,
    /// Points in the window.
    pub points: u64,
    /// Of them within the cut-off.
    pub inliers: u64,
    /// RMS δ of the inliers, m.
    pub rms_m: f64,
    /// Median δ of the inliers, m (a wall standing off the fitted line shows here).
    pub median_m: f64,
}

/// What a fit found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Fitted {
    /// The placement.
    pub placement: Placement,
    /// Its 1σ.
    pub placement_sigma: PlacementSigma,
    /// The shape fitted (`None`: the design's section was kept).
    pub shape: Option<ShapeKind>,
    /// The section's dimensions (the shape's keys, in order), m.
    pub dims_m: Vec<f64>,
    /// Their 1σ, m.
    pub dims_sigma_m: Vec<f64>,
    /// Length of the roadway the inliers cover, m (`fit_section`; the design's for
    /// `fit_placement`).
    pub length_m: f64,
    /// Horizontal radius, m, positive turning left, negative right (`None`: straight, not
    /// fitted, or a curvature within 2σ of none).
    pub radius_m: Option<f64>,
    /// Its 1σ, m.
    pub radius_sigma_m: Option<f64>,
    /// Points given.
    pub points: u64,
    /// Points the solver used.
    pub points_used: u64,
    /// Of all points, those within the cut-off of the fitted outline.
    pub inliers: u64,
    /// The solver's last cut-off, m.
    pub cutoff_m: f64,
    /// Robust σ of the inliers' δ, m.
    pub scatter_m: f64,
    /// Solver iterations.
    pub iterations: usize,
    /// The residuals per window of `section_step_m`.
    pub windows: Vec<WindowResiduals>,
}

fn subsample(points: &[[f64; 3]], n: usize) -> Vec<[f64; 3]> {
    if points.len() <= n {
        return points.to_vec();
    }
    let step = points.len() as f64 / n as f64;
    (0..n).map(|k| points[(k as f64 * step) as usize]).collect()
}

/// A straight corridor's frame from its parameters (origin offsets across the first
/// guess, azimuth, gradient).
#[derive(Clone, Copy)]
struct Straight {
    origin: [f64; 3],
    axis: [f64; 3],
    left: [f64; 3],
    up: [f64; 3],
    /// Horizontal curvature, 1/m, positive turning left (0: straight).
    kappa: f64,
    gradient: f64,
}

impl Straight {
    fn new(base: &Corridor, az0: f64, g0: f64, p: &[f64], kappa: f64) -> Straight {
        let (az, g) = (az0 + p[2], g0 + p[3]);
        let axis = [g.cos() * az.cos(), g.cos() * az.sin(), g.sin()];
        let left = [-az.sin(), az.cos(), 0.0];
        let up = [
            axis[1] * left[2] - axis[2] * left[1],
            axis[2] * left[0] - axis[0] * left[2],
            axis[0] * left[1] - axis[1] * left[0],
        ];
        let o = base.floor_centre;
        Straight {
            origin: [
                o[0] + p[0] * base.left[0] + p[1] * base.up[0],
                o[1] + p[0] * base.left[1] + p[1] * base.up[1],
                o[2] + p[0] * base.left[2] + p[1] * base.up[2],
            ],
            axis,
            left,
            up,
            kappa,
            gradient: g,
        }
    }

    /// (chainage from the origin, y, z) of `q`.
    fn station(&self, q: [f64; 3]) -> [f64; 3] {
        let d = [
            q[0] - self.origin[0],
            q[1] - self.origin[1],
            q[2] - self.origin[2],
        ];
        let f = |a: [f64; 3]| d[0] * a[0] + d[1] * a[1] + d[2] * a[2];
        if self.kappa.abs() < 1e-9 {
            return [f(self.axis), f(self.left), f(self.up)];
        }
        // A circular arc of radius R = 1/κ in plan, starting along the axis: the centre
        // is R to the left; the chainage is R times the angle turned, the offset the
        // distance from the arc; the gradient rises along the chainage.
        let a = self.axis;
        let h = (a[0] * a[0] + a[1] * a[1]).sqrt();
        let (x, y) = ((d[0] * a[0] + d[1] * a[1]) / h, f(self.left));
        let r = 1.0 / self.kappa;
        let sg = r.signum();
        let phi = (x * sg).atan2((r - y) * sg);
        let dist = (x * x + (r - y) * (r - y)).sqrt();
        let plan = r.abs() * phi;
        let (sn, cs) = self.gradient.sin_cos();
        let z = d[2] - plan * sn / cs;
        [plan / cs, r - sg * dist, z * cs]
    }
}

struct SectionModel<'a> {
    points: &'a [[f64; 3]],
    base: Corridor,
    az0: f64,
    g0: f64,
    kind: ShapeKind,
    curved: bool,
}

impl SectionModel<'_> {
    /// Where the dimensions start in the parameters.
    fn dims_at(&self) -> usize {
        if self.curved {
            5
        } else {
            4
        }
    }

    fn frame(&self, p: &[f64]) -> Straight {
        let kappa = if self.curved { p[4] } else { 0.0 };
        Straight::new(&self.base, self.az0, self.g0, p, kappa)
    }
}

impl Residuals for SectionModel<'_> {
    fn params(&self) -> usize {
        self.dims_at() + self.kind.keys().len()
    }
    fn points(&self) -> usize {
        self.points.len()
    }
    fn steps(&self) -> Vec<f64> {
        let mut s = vec![1e-3, 1e-3, 1e-5, 1e-5];
        if self.curved {
            s.push(1e-6);
        }
        s.extend(std::iter::repeat_n(1e-3, self.kind.keys().len()));
        s
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) -> Result<(), FitError> {
        let section = self.kind.section(&p[self.dims_at()..])?;
        let f = self.frame(p);
        let o = section.outline();
        for (q, r) in self.points.iter().zip(out.iter_mut()) {
            let st = f.station(*q);
            *r = o.deviation([st[1], st[2]]).delta;
        }
        Ok(())
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    let k = ((v.len() - 1) as f64 * q) as usize;
    v.select_nth_unstable_by(k, f64::total_cmp);
    v[k]
}

fn windows(stations: &[(f64, f64)], cutoff: f64, step: f64, length: f64) -> Vec<WindowResiduals> {
    // At most a million windows (`check_options` keeps the step ≥ 1 cm).
    let n = ((length / step).ceil().max(1.0) as usize).min(1 << 20);
    let mut acc: Vec<(u64, Vec<f64>)> = vec![(0, Vec::new()); n];
    for &(s, d) in stations {
        if !(s >= 0.0 && s < length && d.is_finite()) {
            continue;
        }
        let k = ((s / step) as usize).min(n - 1);
        acc[k].0 += 1;
        if d.abs() < cutoff {
            acc[k].1.push(d);
        }
    }
    acc.into_iter()
        .enumerate()
        .filter(|(_, (n, _))| *n > 0)
        .map(|(k, (points, mut d))| {
            let inliers = d.len() as u64;
            let rms = if d.is_empty() {
                f64::NAN
            } else {
                (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
            };
            let median = if d.is_empty() {
                f64::NAN
            } else {
                percentile(&mut d, 0.5)
            };
            WindowResiduals {
                chainage_from_m: k as f64 * step,
                chainage_to_m: ((k + 1) as f64 * step).min(length),
                points,
                inliers,
                rms_m: rms,
                median_m: median,
            }
        })
        .collect()
}

/// Refuses a fit whose inliers lie on one side wall only (`normals`: the outline's outward
/// normal at each inlier's foot): a placement that slid a wall's width sideways fits
/// that one wall and finds free space where the other should be.
fn check_both_walls(normals: impl Iterator<Item = [f64; 2]>) -> Result<(), FitError> {
    let (mut left, mut right, mut all) = (0u64, 0u64, 0u64);
    for n in normals {
        all += 1;
        if n[0] > 0.5 {
            left += 1;
        } else if n[0] < -0.5 {
            right += 1;
        }
    }
    let least = all / 50;
    for (side, n) in [("left", left), ("right", right)] {
        if n <= least {
            return Err(FitError::NotFixed(format!(
                "only {n} of the {all} points on the fitted outline lie on its {side} wall: the fit leans on one wall (start nearer, or this scan does not hold that roadway)"
            )));
        }
    }
    Ok(())
}

fn check_options(opts: &FitOptions) -> Result<(), FitError> {
    let st = opts.section_step_m;
    if !(st.is_finite() && (0.01..=10_000.0).contains(&st)) {
        return Err(FitError::Input(format!(
            "section step {st} m: expected 0.01–10000 m"
        )));
    }
    Ok(())
}

fn check_points(points: &[[f64; 3]]) -> Result<(), FitError> {
    if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(FitError::Input(format!(
            "point {i} is not finite: {:?}",
            points[i]
        )));
    }
    Ok(())
}

/// Fits a straight corridor of `kind` to `points` (module doc).
pub fn fit_section(
    points: &[[f64; 3]],
    kind: ShapeKind,
    opts: &FitOptions,
) -> Result<Fitted, FitError> {
    check_options(opts)?;
    check_points(points)?;
    let mut base = corridor(points, opts.near)?;
    if let Some(h) = opts.azimuth_near_deg {
        let (s, c) = h.to_radians().sin_cos();
        if base.axis[0] * c + base.axis[1] * s < 0.0 {
            // The other direction: the up direction (axis × left) stays.
            base.axis = base.axis.map(|v| -v);
            base.left = base.left.map(|v| -v);
        }
    }
    let az0 = base.axis[1].atan2(base.axis[0]);
    let g0 = base.axis[2].asin();
    let used = subsample(points, opts.max_points);
    let model = SectionModel {
        points: &used,
        base,
        az0,
        g0,
        kind,
        curved: opts.curved,
    };
    let mut p0 = vec![0.0, 0.0, 0.0, 0.0];
    if opts.curved {
        p0.push(0.0);
    }
    p0.extend(kind.guess(base.width_m, base.height_m));
    let s = solve(&model, &p0, &opts.solver)?;
    let p = &s.params;
    let f = model.frame(p);
    let at = model.dims_at();
    let section = kind.section(&p[at..])?;
    // The extent along the axis: the inliers of all points.
    let devs: Vec<(f64, Deviation)> = points
        .iter()
        .map(|q| {
            let st = f.station(*q);
            (st[0], section.outline().deviation([st[1], st[2]]))
        })
        .collect();
    check_both_walls(
        devs.iter()
            .filter(|(_, d)| d.delta.abs() < s.cutoff_m)
            .map(|(_, d)| d.normal),
    )?;
    let stations: Vec<(f64, f64)> = devs.iter().map(|(c, d)| (*c, d.delta)).collect();
    let mut along: Vec<f64> = stations
        .iter()
        .filter(|(_, d)| d.abs() < s.cutoff_m)
        .map(|(s, _)| *s)
        .collect();
    if along.len() < 100 {
        return Err(FitError::TooFewInliers {
            inliers: along.len(),
            cutoff_m: s.cutoff_m,
        });
    }
    let inliers = along.len() as u64;
    let (s0, s1) = (percentile(&mut along, 0.002), percentile(&mut along, 0.998));
    // The opening point: on the centreline (the arc, if curved) at chainage s0; there
    // the axis has turned by κ·s0 in plan.
    let (origin, turn) = if f.kappa.abs() < 1e-9 {
        (
            [
                f.origin[0] + s0 * f.axis[0],
                f.origin[1] + s0 * f.axis[1],
                f.origin[2] + s0 * f.axis[2],
            ],
            0.0,
        )
    } else {
        let plan = s0 * f.gradient.cos();
        let (r, phi) = (1.0 / f.kappa, plan * f.kappa);
        let (x, y) = (r * phi.sin(), r * (1.0 - phi.cos()));
        let a = f.axis;
        let h = (a[0] * a[0] + a[1] * a[1]).sqrt();
        (
            [
                f.origin[0] + x * a[0] / h + y * f.left[0],
                f.origin[1] + x * a[1] / h + y * f.left[1],
                f.origin[2] + s0 * f.gradient.sin(),
            ],
            phi,
        )
    };
    let length = s1 - s0;
    let shifted: Vec<(f64, f64)> = stations.iter().map(|(a, d)| (a - s0, *d)).collect();
    let win = windows(&shifted, s.cutoff_m, opts.section_step_m, length);
    Ok(Fitted {
        placement: Placement {
            origin_m: origin,
            azimuth_deg: (az0 + p[2] + turn).to_degrees(),
            gradient_deg: (g0 + p[3]).to_degrees(),
        },
        placement_sigma: PlacementSigma {
            left_m: s.sigma[0],
            up_m: s.sigma[1],
            azimuth_deg: s.sigma[2].to_degrees(),
            gradient_deg: Some(s.sigma[3].to_degrees()),
        },
        shape: Some(kind),
        dims_m: p[at..].to_vec(),
        dims_sigma_m: s.sigma[at..].to_vec(),
        length_m: length,
        // A curvature within two σ of none is a straight.
        radius_m: (opts.curved && p[4].abs() > 2.0 * s.sigma[4]).then(|| 1.0 / p[4]),
        radius_sigma_m: (opts.curved && p[4].abs() > 2.0 * s.sigma[4])
            .then(|| s.sigma[4] / (p[4] * p[4])),
        points: points.len() as u64,
        points_used: used.len() as u64,
        inliers,
        cutoff_m: s.cutoff_m,
        scatter_m: s.scatter_m,
        iterations: s.iterations,
        windows: win,
    })
}

struct PlacementModel<'a> {
    points: &'a [[f64; 3]],
    design: &'a Design,
    origin: [f64; 3],
    azimuth: f64,
}

impl PlacementModel<'_> {
    fn placement(&self, p: &[f64]) -> Placement {
        let (s, c) = self.azimuth.sin_cos();
        Placement {
            origin_m: [
                self.origin[0] - p[0] * s,
                self.origin[1] + p[0] * c,
                self.origin[2] + p[1],
            ],
            azimuth_deg: (self.azimuth + p[2]).to_degrees(),
            gradient_deg: 0.0,
        }
    }
}

fn deviation_within(
    design: &Design,
    to_roadway: &Transform<Mine, Roadway>,
    q: [f64; 3],
) -> (f64, f64) {
    let (st, dev) = design.deviation(to_roadway.apply(Point::from_array(q)));
    (st.chainage, dev.delta)
}

impl Residuals for PlacementModel<'_> {
    fn params(&self) -> usize {
        3
    }
    fn points(&self) -> usize {
        self.points.len()
    }
    fn steps(&self) -> Vec<f64> {
        vec![1e-3, 1e-3, 1e-5]
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) -> Result<(), FitError> {
        let t = self.placement(p).mine_to_roadway();
        let len = self.design.alignment.length();
        for (q, r) in self.points.iter().zip(out.iter_mut()) {
            let (s, d) = deviation_within(self.design, &t, *q);
            *r = if (0.0..=len).contains(&s) {
                d
            } else {
                f64::NAN
            };
        }
        Ok(())
    }
}

/// Fits the placement of `design` (its section and alignment kept) to `points`, from
/// `start` (module doc).
pub fn fit_placement(
    points: &[[f64; 3]],
    design: &Design,
    start: &Transform<Mine, Roadway>,
    opts: &FitOptions,
) -> Result<Fitted, FitError> {
    check_options(opts)?;
    check_points(points)?;
    let to_mine = start.inverse();
    let r = to_mine.rotation();
    if r[(2, 2)] < 1.0 - 1e-9 {
        return Err(FitError::Input(
            "the placement tilts the roadway: a placement is an origin and an azimuth".into(),
        ));
    }
    let used = subsample(points, opts.max_points);
    let model = PlacementModel {
        points: &used,
        design,
        origin: to_mine.translation(),
        azimuth: r[(1, 0)].atan2(r[(0, 0)]),
    };
    // A placement is often off by more than the shape's first guess: a wider first
    // cut-off.
    let settings = Settings {
        start_cutoff_m: opts.solver.start_cutoff_m.max(1.0),
        ..opts.solver
    };
    let s = solve(&model, &[0.0, 0.0, 0.0], &settings)?;
    let placement = model.placement(&s.params);
    let t = placement.mine_to_roadway();
    let length = design.alignment.length();
    let devs: Vec<(f64, Deviation)> = points
        .iter()
        .map(|q| {
            let (st, dev) = design.deviation(t.apply(Point::from_array(*q)));
            (st.chainage, dev)
        })
        .collect();
    check_both_walls(
        devs.iter()
            .filter(|(c, d)| (0.0..=length).contains(c) && d.delta.abs() < s.cutoff_m)
            .map(|(_, d)| d.normal),
    )?;
    let stations: Vec<(f64, f64)> = devs.iter().map(|(c, d)| (*c, d.delta)).collect();
    let inliers = stations
        .iter()
        .filter(|(c, d)| (0.0..=length).contains(c) && d.abs() < s.cutoff_m)
        .count() as u64;
    let win = windows(&stations, s.cutoff_m, opts.section_step_m, length);
    Ok(Fitted {
        placement: Placement {
            gradient_deg: design
                .alignment
                .specs()
                .first()
                .map_or(0.0, |e| e.gradient.to_degrees()),
            ..placement
        },
        placement_sigma: PlacementSigma {
            left_m: s.sigma[0],
            up_m: s.sigma[1],
            azimuth_deg: s.sigma[2].to_degrees(),
            gradient_deg: None,
        },
        shape: None,
        dims_m: Vec::new(),
        dims_sigma_m: Vec::new(),
        length_m: length,
        radius_m: None,
        radius_sigma_m: None,
        points: points.len() as u64,
        points_used: used.len() as u64,
        inliers,
        cutoff_m: s.cutoff_m,
        scatter_m: s.scatter_m,
        iterations: s.iterations,
        windows: win,
    })
}

//! A first guess of where a straight corridor lies in a point cloud, for the fit to start
//! from: its axis from the normals of the flat patches (walls, floor and roof are all
//! parallel to it), then its walls, floor and top from where those patches stand.
//!
//! The cloud is cut into voxels (0.25 m, or coarser for a thin scan); a voxel with enough points whose covariance is
//! flat (smallest eigenvalue under a tenth of the middle one) gives a normal. The axis is
//! the direction least aligned with the normals (the eigenvector of the smallest
//! eigenvalue of Σ m·n·nᵀ, m the voxel's points). Across it, the floor is the strongest
//! position of level patches below the cloud's median height; the walls are the pair of
//! the four strongest wall positions (at least 1 m apart) with the most points within
//! 5 cm of them between the floor and the top (the 99th percentile of the points over
//! the middle half of the width) — or, given a point of the corridor, the nearest wall
//! positions on either side of it (a floor of parallel corridors and rooms).

use std::collections::HashMap;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::FitError;

/// Voxel edges for the normals, m, tried in turn until one gives [`MIN_PATCHES`] flat
/// patches (a thin survey scan's scan lines lie a few decimetres apart).
const VOXELS_M: [f64; 3] = [0.25, 0.5, 1.0];
/// Flat patches a first guess wants.
const MIN_PATCHES: usize = 50;
/// Points a voxel needs.
const MIN_POINTS: usize = 8;

/// The corridor's frame and extent in the cloud's own coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corridor {
    /// Unit axis, pointing along the corridor (azimuth in (−90°, 90°]).
    pub axis: [f64; 3],
    /// Unit horizontal direction to the left of the axis.
    pub left: [f64; 3],
    /// Unit up direction across the axis.
    pub up: [f64; 3],
    /// A point of the axis' line at the floor's centre, in the cloud's coordinates.
    pub floor_centre: [f64; 3],
    /// Wall to wall, m.
    pub width_m: f64,
    /// Floor to top, m.
    pub height_m: f64,
}

/// The 99th percentile of the heights over the middle half between walls `hl` and `hr`.
fn top_of(across: &[[f64; 2]], hl: f64, hr: f64) -> Option<f64> {
    let (hc, w) = (0.5 * (hl + hr), hl - hr);
    let mut top: Vec<f64> = across
        .iter()
        .filter(|q| (q[0] - hc).abs() < 0.25 * w)
        .map(|q| q[1])
        .collect();
    if top.len() < 100 {
        return None;
    }
    let k = ((top.len() - 1) as f64 * 0.99) as usize;
    top.select_nth_unstable_by(k, f64::total_cmp);
    Some(top[k])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// A flat patch: its centroid, normal and point count.
struct Patch {
    centre: [f64; 3],
    normal: [f64; 3],
    points: usize,
}

fn patches(points: &[[f64; 3]], origin: [f64; 3], voxel: f64) -> Vec<Patch> {
    #[derive(Default)]
    struct Acc {
        n: usize,
        s: [f64; 3],
        ss: [f64; 6],
    }
    let mut vox: HashMap<(i64, i64, i64), Acc> = HashMap::new();
    for p in points {
        let q = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
        let key = (
            (q[0] / voxel).floor() as i64,
            (q[1] / voxel).floor() as i64,
            (q[2] / voxel).floor() as i64,
        );
        let a = vox.entry(key).or_default();
        a.n += 1;
        for (s, v) in a.s.iter_mut().zip(q) {
            *s += v;
        }
        a.ss[0] += q[0] * q[0];
        a.ss[1] += q[0] * q[1];
        a.ss[2] += q[0] * q[2];
        a.ss[3] += q[1] * q[1];
        a.ss[4] += q[1] * q[2];
        a.ss[5] += q[2] * q[2];
    }
    let mut out = Vec::new();
    for a in vox.values() {
        if a.n < MIN_POINTS {
            continue;
        }
        let n = a.n as f64;
        let m = [a.s[0] / n, a.s[1] / n, a.s[2] / n];
        let c = |i: usize, x: usize, y: usize| a.ss[i] / n - m[x] * m[y];
        let cov = Matrix3::new(
            c(0, 0, 0),
            c(1, 0, 1),
            c(2, 0, 2),
            c(1, 0, 1),
            c(3, 1, 1),
            c(4, 1, 2),
            c(2, 0, 2),
            c(4, 1, 2),
            c(5, 2, 2),
        );
        let e = SymmetricEigen::new(cov);
        let mut idx = [0, 1, 2];
        idx.sort_by(|&x, &y| e.eigenvalues[x].total_cmp(&e.eigenvalues[y]));
        let (l0, l1) = (e.eigenvalues[idx[0]], e.eigenvalues[idx[1]]);
        if !(l0 < 0.1 * l1 && l1 > 0.0) {
            continue;
        }
        let v = e.eigenvectors.column(idx[0]);
        out.push(Patch {
            centre: [m[0] + origin[0], m[1] + origin[1], m[2] + origin[2]],
            normal: unit([v[0], v[1], v[2]]),
            points: a.n,
        });
    }
    out
}

/// The strongest position of `values` (weighted, 5 cm bins, smoothed over three bins),
/// optionally at least `away_m` from `not_near`.
fn peak(values: &[(f64, f64)], not_near: Option<f64>, away_m: f64) -> Option<f64> {
    let bin = 0.05;
    let mut h: HashMap<i64, f64> = HashMap::new();
    for &(v, w) in values {
        if not_near.is_some_and(|x| (v - x).abs() < away_m) {
            continue;
        }
        *h.entry((v / bin).floor() as i64).or_default() += w;
    }
    let score = |k: i64| {
        h.get(&(k - 1)).unwrap_or(&0.0)
            + 2.0 * h.get(&k).unwrap_or(&0.0)
            + h.get(&(k + 1)).unwrap_or(&0.0)
    };
    let best = h
        .keys()
        .copied()
        .max_by(|&a, &b| score(a).total_cmp(&score(b)).then(b.cmp(&a)))?;
    // The weighted mean of the peak's three bins.
    let (mut sw, mut sv) = (0.0, 0.0);
    for &(v, w) in values {
        let k = (v / bin).floor() as i64;
        if (k - best).abs() <= 1 && !not_near.is_some_and(|x| (v - x).abs() < away_m) {
            sw += w;
            sv += w * v;
        }
    }
    (sw > 0.0).then(|| sv / sw)
}

/// Guesses the corridor in `points` (module doc).
pub fn corridor(points: &[[f64; 3]], near: Option<[f64; 2]>) -> Result<Corridor, FitError> {
    if points.len() < 1000 {
        return Err(FitError::Guess(format!(
            "{} points: a corridor's first guess needs at least 1000",
            points.len()
        )));
    }
    // The anchor of the voxels and moments: the cloud's per-axis median (of a sample),
    // not its first point, which may be a stray return far from the rest.
    let origin = {
        let step = (points.len() / 4096).max(1);
        let mut c = [0.0; 3];
        for (k, v) in c.iter_mut().enumerate() {
            let mut xs: Vec<f64> = points.iter().step_by(step).map(|p| p[k]).collect();
            let m = xs.len() / 2;
            xs.select_nth_unstable_by(m, f64::total_cmp);
            *v = xs[m];
        }
        c
    };
    let mut ps = Vec::new();
    for v in VOXELS_M {
        ps = patches(points, origin, v);
        if ps.len() >= MIN_PATCHES {
            break;
        }
    }
    if ps.len() < 20 {
        return Err(FitError::Guess(format!(
            "{} flat patches found (voxels up to {} m): no walls, floor or roof to take the axis from",
            ps.len(),
            VOXELS_M[VOXELS_M.len() - 1]
        )));
    }
    let mut m = Matrix3::zeros();
    for p in &ps {
        let n = Vector3::from(p.normal);
        m += n * n.transpose() * p.points as f64;
    }
    let e = SymmetricEigen::new(m);
    let k = (0..3)
        .min_by(|&x, &y| e.eigenvalues[x].total_cmp(&e.eigenvalues[y]))
        .unwrap_or(0);
    let v = e.eigenvectors.column(k);
    let mut axis = unit([v[0], v[1], v[2]]);
    if axis[2].abs() > 0.5 {
        return Err(FitError::Guess(format!(
            "the flat patches give an axis {:.0}° from level: not a roadway (a shaft?)",
            axis[2].asin().to_degrees()
        )));
    }
    // Azimuth in (−90°, 90°].
    let az = axis[1].atan2(axis[0]);
    if az <= -std::f64::consts::FRAC_PI_2 || az > std::f64::consts::FRAC_PI_2 {
        axis = [-axis[0], -axis[1], -axis[2]];
    }
    let left = unit(cross([0.0, 0.0, 1.0], axis));
    let up = cross(axis, left);
    let rel = |p: [f64; 3]| [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
    let walls: Vec<(f64, f64)> = ps
        .iter()
        .filter(|p| dot(p.normal, left).abs() > 0.95)
        .map(|p| (dot(rel(p.centre), left), p.points as f64))
        .collect();
    let levels: Vec<(f64, f64)> = ps
        .iter()
        .filter(|p| dot(p.normal, up).abs() > 0.95)
        .map(|p| (dot(rel(p.centre), up), p.points as f64))
        .collect();
    let mut heights: Vec<f64> = points.iter().map(|p| dot(rel(*p), up)).collect();
    let mid = heights.len() / 2;
    heights.select_nth_unstable_by(mid, f64::total_cmp);
    let median = heights[mid];
    let below: Vec<(f64, f64)> = levels.iter().copied().filter(|l| l.0 < median).collect();
    let floor = peak(&below, None, 0.0)
        .ok_or_else(|| FitError::Guess("no floor patches below the cloud's middle".into()))?;
    // The walls: of the four strongest wall positions, the pair (at least 1 m apart)
    // with the most wall points within 5 cm between the floor and the top.
    let mut cands: Vec<f64> = Vec::new();
    let mut rest = walls.clone();
    let n_cands = if near.is_some() { 12 } else { 4 };
    for _ in 0..n_cands {
        let Some(w) = peak(&rest, None, 0.0) else {
            break;
        };
        cands.push(w);
        rest.retain(|x| (x.0 - w).abs() >= 0.5);
    }
    let across: Vec<[f64; 2]> = points
        .iter()
        .map(|p| [dot(rel(*p), left), dot(rel(*p), up) - floor])
        .collect();
    // With a point of the corridor given: its walls are the nearest wall positions on
    // either side of it.
    let at = near.map(|n| (n[0] - origin[0]) * left[0] + (n[1] - origin[1]) * left[1]);
    let mut best: Option<(usize, f64, f64, f64)> = None;
    if let Some(h) = at {
        let hl = cands
            .iter()
            .copied()
            .filter(|&c| c > h)
            .min_by(f64::total_cmp);
        let hr = cands
            .iter()
            .copied()
            .filter(|&c| c < h)
            .max_by(f64::total_cmp);
        if let (Some(hl), Some(hr)) = (hl, hr) {
            if let Some(height) = top_of(&across, hl, hr) {
                best = Some((0, hl, hr, height));
            }
        }
    }
    for (i, &a) in cands.iter().enumerate() {
        if at.is_some() {
            break;
        }
        for &b in &cands[i + 1..] {
            let (hl, hr) = (a.max(b), a.min(b));
            if hl - hr < 1.0 {
                continue;
            }
            let Some(height) = top_of(&across, hl, hr) else {
                continue;
            };
            let near = |x: f64, y: f64| (x - y).abs() < 0.05;
            let score = across
                .iter()
                .filter(|q| {
                    q[1] > -0.05 && q[1] < height + 0.05 && (near(q[0], hl) || near(q[0], hr))
                })
                .count();
            if best.is_none_or(|b| score > b.0) {
                best = Some((score, hl, hr, height));
            }
        }
    }
    let Some((_, hl, hr, height)) = best else {
        return Err(FitError::Guess(
            "one wall only (no two wall positions 1 m apart): the other is not in the scan".into(),
        ));
    };
    let hc = 0.5 * (hl + hr);
    let width = hl - hr;
    // Along the axis: the cloud's median, so that a curved corridor's tangent there is
    // its chord.
    let mut along: Vec<f64> = points.iter().map(|p| dot(rel(*p), axis)).collect();
    let mid = along.len() / 2;
    along.select_nth_unstable_by(mid, f64::total_cmp);
    let sm = along[mid];
    let fc = [
        origin[0] + sm * axis[0] + hc * left[0] + floor * up[0],
        origin[1] + sm * axis[1] + hc * left[1] + floor * up[1],
        origin[2] + sm * axis[2] + hc * left[2] + floor * up[2],
    ];
    Ok(Corridor {
        axis,
        left,
        up,
        floor_centre: fc,
        width_m: width,
        height_m: height,
    })
}

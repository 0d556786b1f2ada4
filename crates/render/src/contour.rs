//! Marching squares: level lines of a field sampled on a regular grid.

/// Level-line segments of `values` (row-major, `nx` per row, NaN = missing) at `level`, in
/// grid coordinates (x = column index, y = row index, fractional). Squares with a missing
/// corner are skipped.
pub(crate) fn segments(nx: usize, ny: usize, values: &[f64], level: f64) -> Vec<[(f64, f64); 2]> {
    let mut out = Vec::new();
    if nx < 2 || ny < 2 {
        return out;
    }
    let v = |ix: usize, iy: usize| values[iy * nx + ix];
    let cross = |p: (f64, f64), vp: f64, q: (f64, f64), vq: f64| {
        let t = ((level - vp) / (vq - vp)).clamp(0.0, 1.0);
        (p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1))
    };
    for iy in 0..ny - 1 {
        for ix in 0..nx - 1 {
            let (x0, y0, x1, y1) = (ix as f64, iy as f64, ix as f64 + 1.0, iy as f64 + 1.0);
            let corners = [
                ((x0, y0), v(ix, iy)),
                ((x1, y0), v(ix + 1, iy)),
                ((x1, y1), v(ix + 1, iy + 1)),
                ((x0, y1), v(ix, iy + 1)),
            ];
            if corners.iter().any(|c| !c.1.is_finite()) {
                continue;
            }
            let above: Vec<bool> = corners.iter().map(|c| c.1 >= level).collect();
            // Crossing on each edge: ab, bc, cd, da.
            let mut pts: [Option<(f64, f64)>; 4] = [None; 4];
            for e in 0..4 {
                let (p, vp) = corners[e];
                let (q, vq) = corners[(e + 1) % 4];
                if above[e] != above[(e + 1) % 4] {
                    pts[e] = Some(cross(p, vp, q, vq));
                }
            }
            let found: Vec<(usize, (f64, f64))> = pts
                .iter()
                .enumerate()
                .filter_map(|(i, p)| p.map(|p| (i, p)))
                .collect();
            match found.len() {
                2 => out.push([found[0].1, found[1].1]),
                4 => {
                    let m = corners.iter().map(|c| c.1).sum::<f64>() / 4.0;
                    let p = |i: usize| pts[i].unwrap_or_default();
                    if (m >= level) == above[0] {
                        out.push([p(0), p(1)]);
                        out.push([p(2), p(3)]);
                    } else {
                        out.push([p(3), p(0)]);
                        out.push([p(1), p(2)]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_level_line_lies_on_the_circle() {
        let n = 41;
        let mut v = vec![0.0; n * n];
        for iy in 0..n {
            for ix in 0..n {
                let (x, y) = (ix as f64 - 20.0, iy as f64 - 20.0);
                v[iy * n + ix] = (x * x + y * y).sqrt();
            }
        }
        let segs = segments(n, n, &v, 10.0);
        assert!(segs.len() > 40);
        for s in segs {
            for p in s {
                let r = ((p.0 - 20.0).powi(2) + (p.1 - 20.0).powi(2)).sqrt();
                assert!((r - 10.0).abs() < 0.1, "r = {r}");
            }
        }
    }

    #[test]
    fn missing_values_are_skipped() {
        let v = [0.0, 1.0, f64::NAN, 1.0];
        assert!(segments(2, 2, &v, 0.5).is_empty());
    }
}

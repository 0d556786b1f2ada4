//! The floor centreline between two chainages as a polyline: what a section of the report
//! is on a mine plan (the office keeps it as a PostGIS line, docs/scale.md).
//!
//! The centreline is sampled every [`SAMPLE_M`] and the samples are thinned by
//! Douglas–Peucker to a chord error of at most `tolerance_m`: a straight stretch is its two
//! ends, a curve keeps what its radius needs. Douglas–Peucker bounds the distance of every
//! sample from the kept polyline; between samples the centreline departs from its own
//! chord by at most `SAMPLE_M² / 8R` (0.25 mm on the 5 m radius, the tightest a design
//! takes), so the whole centreline lies within `tolerance_m + 0.25 mm` of the polyline.
//! Written here rather than taken from `geo`: that crate simplifies in 2D, and a roadway's
//! gradient changes are in 3D.

use super::Alignment;
use crate::frames::{Point, Roadway};

/// Sample step along the centreline, m.
pub const SAMPLE_M: f64 = 0.1;

/// Most samples one polyline takes (a longer stretch is sampled more coarsely).
const MAX_SAMPLES: usize = 10_000;

impl Alignment {
    /// The floor centreline from chainage `from_m` to `to_m` (`from_m < to_m`), in the
    /// roadway frame: both ends, and between them the points a chord error of
    /// `tolerance_m` needs. Beyond the alignment's ends it runs on along the end tangent,
    /// as [`Alignment::frame_at`] does.
    pub fn centreline(&self, from_m: f64, to_m: f64, tolerance_m: f64) -> Vec<Point<Roadway>> {
        let len = to_m - from_m;
        if !(len.is_finite() && len > 0.0) {
            let c = self.frame_at(from_m).0;
            return vec![Point::new(c[0], c[1], c[2])];
        }
        let n = ((len / SAMPLE_M).ceil() as usize).clamp(1, MAX_SAMPLES);
        let samples: Vec<[f64; 3]> = (0..=n)
            .map(|k| self.frame_at(from_m + len * k as f64 / n as f64).0)
            .collect();
        let mut keep = vec![false; samples.len()];
        keep[0] = true;
        keep[n] = true;
        // Iterative Douglas–Peucker (a stack of spans): no recursion depth to bound.
        let mut spans = vec![(0, n)];
        while let Some((a, b)) = spans.pop() {
            let (far, d) = ((a + 1)..b)
                .map(|k| (k, off_chord(samples[k], samples[a], samples[b])))
                .fold((a, 0.0), |best, x| if x.1 > best.1 { x } else { best });
            if d > tolerance_m {
                keep[far] = true;
                spans.push((a, far));
                spans.push((far, b));
            }
        }
        samples
            .iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .map(|(p, _)| Point::new(p[0], p[1], p[2]))
            .collect()
    }
}

/// Distance of `p` from the segment `a`–`b` (3D; a point where `a = b`).
pub fn off_chord(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let ll = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if ll > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / ll).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::ElementSpec;

    #[test]
    fn a_straight_stretch_is_its_two_ends() {
        let a = Alignment::straight(50.0).unwrap();
        let line = a.centreline(12.0, 13.0, 0.001);
        assert_eq!(line.len(), 2);
        assert!((line[0].x() - 12.0).abs() < 1e-12 && (line[1].x() - 13.0).abs() < 1e-12);
        assert!(line
            .iter()
            .all(|p| p.y().abs() < 1e-12 && p.z().abs() < 1e-12));
    }

    /// On a 10 m radius curve (rising 5 %) every point of the true centreline, taken every
    /// centimetre, lies within the tolerance (plus the sampling's 0.25 mm) of the polyline,
    /// and the polyline's points lie on the circle.
    #[test]
    fn a_curve_is_followed_within_the_tolerance() {
        let r = 10.0;
        let a = Alignment::new(
            "alignment",
            &[ElementSpec {
                length_m: 20.0,
                radius_m: Some(r),
                gradient: 0.05,
                azimuth: None,
            }],
        )
        .unwrap();
        let tol = 0.001;
        let line: Vec<[f64; 3]> = a
            .centreline(2.0, 8.0, tol)
            .iter()
            .map(|p| [p.x(), p.y(), p.z()])
            .collect();
        assert!(line.len() > 5 && line.len() < 60, "{}", line.len());
        // Centre of the plan circle: left of the opening point, at (0, r).
        for p in &line {
            let rr = (p[0].powi(2) + (p[1] - r).powi(2)).sqrt();
            assert!(
                (rr - r).abs() < 1e-9,
                "{p:?} is off the circle by {}",
                rr - r
            );
        }
        for k in 0..=600 {
            let c = a.frame_at(2.0 + k as f64 * 0.01).0;
            let d = line
                .windows(2)
                .map(|s| off_chord(c, s[0], s[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d <= tol + 0.00025,
                "chainage {}: {d} m off",
                2.0 + k as f64 * 0.01
            );
        }
    }
}

//! A fine grid of the exact signed deviation δ over the section table, sampled
//! bilinearly per point.
//!
//! Exact δ costs a nearest-piece search (with `atan2` for arcs) per point; the raster's
//! hot loop instead reads four neighbouring nodes of this field, a few nanoseconds. The
//! signed distance of lines and arcs is smooth except on the medial axis deep inside the
//! opening and at vertices, so at a quarter of the cell edge the interpolation stays
//! within 3.5 mm of the exact value at 5 cm cells (the worst is on the crease inside a corner, about a quarter of the node spacing) where classification is decided (near
//! the outline and the tolerance bands); `field_is_close_to_exact` tests that.

use crate::design::Outline;

/// δ at the nodes of a regular (y, z) grid, m.
#[derive(Clone, Debug)]
pub struct DeltaField {
    origin: [f64; 2],
    inv_h: f64,
    nx: usize,
    ny: usize,
    values: Vec<f32>,
}

/// Most nodes a field may have (16 M nodes, 64 MB); coarser spacing beyond.
const MAX_NODES: f64 = 16.0e6;

impl DeltaField {
    /// Samples `outline`'s exact δ over `[lo, hi]` (y, z in m) every `h` m.
    pub fn new(outline: &Outline, lo: [f64; 2], hi: [f64; 2], h: f64) -> DeltaField {
        let (w, ht) = (hi[0] - lo[0], hi[1] - lo[1]);
        let h = h.max((w * ht / MAX_NODES).sqrt());
        let nx = (w / h).ceil() as usize + 2;
        let ny = (ht / h).ceil() as usize + 2;
        let mut values = Vec::with_capacity(nx * ny);
        for iy in 0..ny {
            for ix in 0..nx {
                let p = [lo[0] + ix as f64 * h, lo[1] + iy as f64 * h];
                values.push(outline.deviation(p).delta as f32);
            }
        }
        DeltaField {
            origin: lo,
            inv_h: 1.0 / h,
            nx,
            ny,
            values,
        }
    }

    /// Bilinear δ at (y, z), m; clamped to the field's edge outside it.
    #[inline]
    pub fn sample(&self, y: f64, z: f64) -> f32 {
        // max/min rather than clamp: no assertion, no libm on the hot path.
        let fx = ((y - self.origin[0]) * self.inv_h)
            .max(0.0)
            .min((self.nx - 2) as f64);
        let fy = ((z - self.origin[1]) * self.inv_h)
            .max(0.0)
            .min((self.ny - 2) as f64);
        let (ix, iy) = (fx as usize, fy as usize);
        let (tx, ty) = ((fx - ix as f64) as f32, (fy - iy as f64) as f32);
        let i = iy * self.nx + ix;
        let v = &self.values;
        let a = v[i] + tx * (v[i + 1] - v[i]);
        let b = v[i + self.nx] + tx * (v[i + self.nx + 1] - v[i + self.nx]);
        a + ty * (b - a)
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.values.len() * 4
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{Section, Shape};

    #[test]
    fn field_is_close_to_exact() {
        for shape in [
            Shape::Rectangle {
                width: 4.2,
                height: 3.2,
            },
            Shape::SemicircularArch {
                width: 5.0,
                wall_height: 3.0,
            },
            Shape::ThreeCentredArch {
                width: 5.0,
                wall_height: 2.5,
                rise: 1.6,
                shoulder_radius: 0.9,
            },
        ] {
            let s = Section::new("s", shape.clone()).unwrap();
            let o = s.outline();
            let b = o.bbox();
            let f = DeltaField::new(
                o,
                [b[0] - 1.0, b[1] - 1.0],
                [b[2] + 1.0, b[3] + 1.0],
                0.0125,
            );
            let mut worst: f64 = 0.0;
            for i in 0..400 {
                for k in 0..400 {
                    let p = [
                        b[0] - 0.9 + (b[2] - b[0] + 1.8) * i as f64 / 399.0,
                        b[1] - 0.9 + (b[3] - b[1] + 1.8) * k as f64 / 399.0,
                    ];
                    let exact = o.deviation(p).delta;
                    // Where classification is decided: within 0.3 m of the outline.
                    if exact.abs() < 0.3 {
                        worst = worst.max((f.sample(p[0], p[1]) as f64 - exact).abs());
                    }
                }
            }
            assert!(worst < 0.0035, "{shape:?}: worst {worst}");
        }
    }
}

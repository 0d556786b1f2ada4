//! The block test's through rays never leave out a cell the clearing test would clear:
//! on random rooms of returns and random blocks of cells (in free space, on the walls,
//! bowed as on a curve, near the scanner and across the cube map's edges), every cell
//! whose slice the plain block test passes ([`RangeImage::points_near_rays`], what the
//! clearing tested before) and that [`RangeImage::rays_through`] sees through is in the
//! mask of [`RangeImage::points_seen_through`] and passed by [`ThroughRays::may_pass`].
//! So the map clears exactly the cells it cleared when every such cell was tested.

use cutmap_core::raster::{RangeImage, ThroughBound, ThroughRays};

/// Numbers in [0, 1) from a seed (xorshift).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut x = seed | 1;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A box room around the scanner (half-sizes `h`), seen in `rays` random directions,
/// with some clutter returns in front of the walls.
fn room(rnd: &mut impl FnMut() -> f64, bin_deg: f64, h: [f64; 3], rays: usize) -> RangeImage {
    let mut img = RangeImage::new(bin_deg);
    for n in 0..rays {
        let d = unit([rnd() - 0.5, rnd() - 0.5, rnd() - 0.5]);
        // The nearest wall along d.
        let t = (0..3)
            .map(|i| h[i] / d[i].abs().max(1e-12))
            .fold(f64::INFINITY, f64::min);
        let t = if n % 17 == 0 {
            t * (0.2 + 0.7 * rnd())
        } else {
            t
        };
        img.add([d[0] * t, d[1] * t, d[2] * t]);
    }
    img
}

#[test]
fn through_rays_leave_out_no_cell_the_test_clears() {
    let mut rnd = uniform(0x5eed_c1ea);
    let (mut tested, mut cleared, mut skipped) = (0u64, 0u64, 0u64);
    for round in 0..48 {
        let bin_deg = [0.5, 1.07, 2.0][round % 3];
        let cell = [0.05, 0.1][round / 3 % 2];
        let h = [2.0 + 8.0 * rnd(), 1.5 + 3.0 * rnd(), 1.5 + 2.5 * rnd()];
        let img = room(&mut rnd, bin_deg, h, 40_000);
        let (half_min, half_diag, noise) = (0.5 * cell, 0.5 * cell * 3f64.sqrt(), 0.01);
        let block_spread = 0.5 * (2.0 * cell * cell).sqrt();
        for _ in 0..1500 {
            // A block's chord: 16 slices along a random direction, somewhere in the
            // room (some on a wall), bowed by up to a few cm.
            let dir = unit([rnd() - 0.5, rnd() - 0.5, rnd() - 0.5]);
            let len = 15.0 * cell;
            let mut c = [
                (2.0 * rnd() - 1.0) * h[0],
                (2.0 * rnd() - 1.0) * h[1],
                (2.0 * rnd() - 1.0) * h[2],
            ];
            if rnd() < 0.5 {
                let i = (3.0 * rnd()) as usize % 3;
                c[i] = h[i].copysign(c[i]) * (1.0 + 0.02 * (rnd() - 0.5));
            }
            let a = [
                c[0] - 0.5 * len * dir[0],
                c[1] - 0.5 * len * dir[1],
                c[2] - 0.5 * len * dir[2],
            ];
            let b = [
                c[0] + 0.5 * len * dir[0],
                c[1] + 0.5 * len * dir[1],
                c[2] + 0.5 * len * dir[2],
            ];
            let e1 = unit(cross(dir, unit([rnd() - 0.5, rnd() - 0.5, rnd() - 0.5])));
            let e2 = cross(dir, e1);
            let bow = if rnd() < 0.3 { 0.03 * rnd() } else { 0.0 };
            let range = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() + len;
            let spread = block_spread + 1.5 * bow;
            let near_r = half_diag + spread;
            let near = img.points_near_rays(a, b, near_r, 16);
            let bound = ThroughBound::for_cells(half_min, half_diag, noise, spread, range);
            let mut rays = ThroughRays::default();
            let seen = img.points_seen_through(a, b, near_r, &bound, &mut rays, 16);
            assert_eq!(
                seen & !near,
                0,
                "the through mask lies within the near mask"
            );
            for i in 0..16u32 {
                if near & (1 << i) == 0 {
                    continue;
                }
                let f = i as f64 / 15.0;
                let arc = bow * (std::f64::consts::PI * f).sin();
                for (sj, sk) in [(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)] {
                    let v = [0, 1, 2].map(|q| {
                        a[q] + f * (b[q] - a[q]) + cell * (sj * e1[q] + sk * e2[q]) + arc * e1[q]
                    });
                    tested += 1;
                    let clears = img.rays_through(v, half_min, half_diag, noise) > 0;
                    let kept =
                        seen & (1 << i) != 0 && rays.may_pass(i, v, half_min, half_diag, noise);
                    if clears {
                        cleared += 1;
                        assert!(
                            kept,
                            "round {round}: cell {v:?} of slice {i} of {a:?}–{b:?} is seen \
                             through but was left out (seen {seen:#x})"
                        );
                    }
                    skipped += !kept as u64;
                }
            }
        }
    }
    // The test exercises both sides: cells seen through, and cells left untested.
    assert!(cleared > 1000, "{cleared} of {tested} cells seen through");
    assert!(
        skipped > tested / 20,
        "{skipped} of {tested} cells left untested"
    );
}

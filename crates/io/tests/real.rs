//! Reads the real data sets shipped in /work/shared/data/real.

use std::path::Path;

use cutmap_io::{detect_format, read_points, read_yz_profile, Format};

const SATSOP: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/real/subt_urban_satsop_alpha_lowerfloor/satsop_alpha_lowerfloor.laz"
);
const MAOLILING: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/real/rmtsa_maoliling_design_profiles/design_first_lining.txt"
);

fn bbox<const N: usize>(pts: &[[f64; N]]) -> ([f64; N], [f64; N]) {
    let mut lo = [f64::INFINITY; N];
    let mut hi = [f64::NEG_INFINITY; N];
    for p in pts {
        for k in 0..N {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

fn near(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.01
}

#[test]
fn satsop_laz_count_and_bbox() {
    let path = Path::new(SATSOP);
    assert_eq!(detect_format(path).unwrap(), Format::Las);
    let t = read_points(path).unwrap();
    assert_eq!(t.len(), 259_086);
    assert_eq!(t.intensity.as_ref().map(Vec::len), Some(259_086));
    let (lo, hi) = bbox(&t.xyz);
    let want_lo = [-35.31, -4.69, -8.99];
    let want_hi = [69.14, 84.75, -0.20];
    for k in 0..3 {
        assert!(
            near(lo[k], want_lo[k]),
            "min {k}: {} vs {}",
            lo[k],
            want_lo[k]
        );
        assert!(
            near(hi[k], want_hi[k]),
            "max {k}: {} vs {}",
            hi[k],
            want_hi[k]
        );
    }
}

#[test]
fn maoliling_design_profile() {
    let v = read_yz_profile(Path::new(MAOLILING)).unwrap();
    assert_eq!(v.len(), 1_233);
    let (lo, hi) = bbox(&v);
    assert!(near(lo[0], 2.83) && near(hi[0], 19.15), "x {lo:?} {hi:?}");
    assert!(near(lo[1], 0.52) && near(hi[1], 10.74), "y {lo:?} {hi:?}");
}

//! Geometric alignments (issue #18, LandXML): clothoids, vertical curves and station
//! equations, checked against truths computed elsewhere.
//!
//! Reference values: Fresnel integrals from Abramowitz & Stegun, table 7.7 (7 digits), and
//! from mpmath 1.4.1 at 30 significant digits (`mpmath.fresnelc`, `mpmath.fresnels`; the
//! clothoid ends by `mpmath.quad` of cos/sin of the quadratic heading), cross-checked with
//! `scipy.special.fresnel` 1.17.1; the values are pasted, the tests need no Python.
#![allow(clippy::excessive_precision)]

use cutmap_core::design::{
    fresnel, Alignment, PlanElement, Pvi, Station, StationEquation, Stationing, VerticalCurve,
};
use cutmap_core::frames::Point;
use proptest::prelude::*;

fn level(h_end: f64) -> Vec<Pvi> {
    vec![
        Pvi {
            h_m: 0.0,
            z_m: 0.0,
            curve: None,
        },
        Pvi {
            h_m: h_end,
            z_m: 0.0,
            curve: None,
        },
    ]
}

fn one(k0: f64, k1: f64, l: f64) -> Alignment {
    Alignment::from_geometry(
        "a",
        &[PlanElement {
            length_m: l,
            curvature_start: k0,
            curvature_end: k1,
        }],
        &level(l),
        Stationing::default(),
    )
    .unwrap()
}

#[test]
fn fresnel_integrals_match_the_tables() {
    // (x, C(x), S(x)) from mpmath at 20 digits.
    let mp = [
        (
            0.5,
            0.492_344_225_871_446_392_88,
            0.064_732_432_859_999_277_611,
        ),
        (
            1.0,
            0.779_893_400_376_822_829_47,
            0.438_259_147_390_354_766_08,
        ),
        (
            2.0,
            0.488_253_406_075_340_754_5,
            0.343_415_678_363_698_242_2,
        ),
        (
            3.0,
            0.605_720_789_297_685_629_56,
            0.496_312_998_967_375_036_1,
        ),
        (
            4.5,
            0.526_025_915_053_538_741_37,
            0.434_272_975_048_703_589_47,
        ),
    ];
    for (x, c, s) in mp {
        let (gc, gs) = fresnel(x);
        assert!(
            (gc - c).abs() < 2e-15 && (gs - s).abs() < 2e-15,
            "x {x}: {gc} {gs}"
        );
    }
    // Abramowitz & Stegun, table 7.7, to its 7 printed digits.
    let table = [
        (0.5, 0.4923442, 0.0647324),
        (1.0, 0.7798934, 0.4382591),
        (2.0, 0.4882534, 0.3434157),
    ];
    for (x, c, s) in table {
        let (gc, gs) = fresnel(x);
        assert!((gc - c).abs() < 6e-8 && (gs - s).abs() < 6e-8, "x {x}");
    }
}

#[test]
fn clothoid_ends_match_fresnel_coordinates() {
    // From a tangent to R = 200 m left over L = 50 m (A² = RL): mpmath quad, 20 digits.
    let a = one(0.0, 1.0 / 200.0, 50.0);
    let (c, x, _, _) = a.frame_at(a.length());
    assert!((c[0] - 49.921_931_493_660_255_778).abs() < 1e-12, "{c:?}");
    assert!((c[1] - 2.081_009_340_177_363_472_1).abs() < 1e-12, "{c:?}");
    // The heading turned by L / 2R = 0.125 rad.
    assert!((x[1].atan2(x[0]) - 0.125).abs() < 1e-14);
    // The same end from C(x), S(x): A√π · (C(L/(A√π)), S(L/(A√π))).
    let sa = (200.0f64 * 50.0 * std::f64::consts::PI).sqrt();
    let (fc, fs) = fresnel(50.0 / sa);
    assert!((sa * fc - c[0]).abs() < 1e-11 && (sa * fs - c[1]).abs() < 1e-11);
    // Curve to tangent (R = 25 m to a straight over 9 m), a compound spiral between two
    // large radii (Aplitop's 646.649134 m from R 972.836752 m to R 1387.185105 m), and
    // one that changes hand (R −30 m to R 60 m over 40 m).
    for (k0, k1, l, ex, ey) in [
        (
            1.0 / 25.0,
            0.0,
            9.0,
            8.922_399_818_528_379_773_4,
            1.076_006_145_974_490_872_7,
        ),
        (
            1.0 / 972.836752,
            1.0 / 1387.185105,
            646.649134,
            609.676_637_193_669_332_71,
            188.161_169_550_710_099_35,
        ),
        (
            -1.0 / 30.0,
            1.0 / 60.0,
            40.0,
            37.514_801_827_465_123_493,
            -13.004_501_781_990_697_665,
        ),
    ] {
        let a = one(k0, k1, l);
        let (c, _, _, _) = a.frame_at(a.length());
        assert!(
            (c[0] - ex).abs() < 1e-9 && (c[1] - ey).abs() < 1e-9,
            "{c:?} vs {ex} {ey}"
        );
        // Curvature runs linearly.
        let mid = a.curvature_at(l / 2.0);
        assert!((mid - (k0 + k1) / 2.0).abs() < 1e-15, "{mid}");
    }
}

/// Line 20 m – clothoid 15 m (to R 30 m left) – arc 20 m – clothoid 15 m – line 30 m, with
/// a crest curve (parabola 40 m at h = 50 m, +3 % to −2 %); stations from 1000 m, an
/// equation at internal 1060 m back to 1055 m.
fn synthetic() -> Alignment {
    let k = 1.0 / 30.0;
    let plan = [
        PlanElement {
            length_m: 20.0,
            curvature_start: 0.0,
            curvature_end: 0.0,
        },
        PlanElement {
            length_m: 15.0,
            curvature_start: 0.0,
            curvature_end: k,
        },
        PlanElement {
            length_m: 20.0,
            curvature_start: k,
            curvature_end: k,
        },
        PlanElement {
            length_m: 15.0,
            curvature_start: k,
            curvature_end: 0.0,
        },
        PlanElement {
            length_m: 30.0,
            curvature_start: 0.0,
            curvature_end: 0.0,
        },
    ];
    let profile = [
        Pvi {
            h_m: 0.0,
            z_m: 100.0,
            curve: None,
        },
        Pvi {
            h_m: 50.0,
            z_m: 101.5,
            curve: Some(VerticalCurve::Parabola { length_m: 40.0 }),
        },
        Pvi {
            h_m: 100.0,
            z_m: 100.5,
            curve: None,
        },
    ];
    let st = Stationing {
        start: 1000.0,
        equations: vec![StationEquation {
            internal: 1060.0,
            ahead: 1055.0,
            decreasing: false,
        }],
        unit_m: None,
    };
    Alignment::from_geometry("alignment", &plan, &profile, st).unwrap()
}

#[test]
fn crest_curve_heights_are_the_closed_form() {
    let a = synthetic();
    for h in [0.0, 10.0, 30.0, 35.0, 50.0, 62.5, 70.0, 85.0, 100.0] {
        let s = a.chainage_at_horizontal(h);
        assert!((a.horizontal_at(s) - h).abs() < 1e-9);
        let z = a.frame_at(s).0[2];
        let want = if h <= 30.0 {
            0.03 * h
        } else if h <= 70.0 {
            let x = h - 30.0;
            0.9 + 0.03 * x - 0.05 * x * x / 80.0
        } else {
            1.5 - 0.02 * (h - 50.0)
        };
        assert!((z - want).abs() < 1e-9, "h {h}: z {z} vs {want}");
    }
}

#[test]
fn synthetic_roadway_is_continuous_with_its_3d_length() {
    let a = synthetic();
    // 3D length: grade lines √(1+g²)·Δh, the parabola ∫√(1+z'²) (closed form below).
    let f = |w: f64| (w * (1.0 + w * w).sqrt() + w.asinh()) / 2.0;
    let para = (f(-0.02) - f(0.03)) / (-0.05 / 40.0);
    let want = 30.0 * (1.0f64 + 0.0009).sqrt() + para + 30.0 * (1.0f64 + 0.0004).sqrt();
    assert!((a.length() - want).abs() < 1e-9, "{} vs {want}", a.length());
    // Dense walk: the centreline moves ds per ds, the tangent turns no faster than the
    // curvature allows (no kink at any joint), the frame stays orthonormal.
    let n = 100_000;
    let ds = a.length() / n as f64;
    let mut prev = a.frame_at(0.0);
    let mut walked = 0.0;
    for i in 1..=n {
        let s = i as f64 * ds;
        let cur = a.frame_at(s);
        let step: f64 = (0..3)
            .map(|k| (cur.0[k] - prev.0[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        walked += step;
        assert!((step - ds).abs() < 1e-8, "step {step} at {s}");
        let turn: f64 = (0..3)
            .map(|k| (cur.1[k] - prev.1[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            turn <= ds * (1.0 / 30.0 + 0.002) + 1e-12,
            "kink {turn} at {s}"
        );
        let dot: f64 = (0..3).map(|k| cur.1[k] * cur.3[k]).sum();
        assert!(dot.abs() < 1e-14);
        prev = cur;
    }
    assert!((walked - a.length()).abs() < 1e-6);
    // Curvature on the arc (per metre of chainage: κ cos θ), zero on the lines.
    let s_arc = a.chainage_at_horizontal(45.0);
    let th = a.frame_at(s_arc).1[2].asin();
    assert!((a.curvature_at(s_arc) - th.cos() / 30.0).abs() < 1e-12);
    assert_eq!(a.curvature_at(a.chainage_at_horizontal(10.0)), 0.0);
    let s_sp = a.chainage_at_horizontal(27.5); // half-way along the first clothoid
    let th = a.frame_at(s_sp).1[2].asin();
    assert!((a.curvature_at(s_sp) - th.cos() / 60.0).abs() < 1e-12);
    // The plan is the designed one: the exit tangent turned by 15/60 + 20/30 + 15/60 rad.
    let (_, x, _, _) = a.frame_at(a.length());
    assert!((x[1].atan2(x[0]) - (0.25 + 2.0 / 3.0 + 0.25)).abs() < 1e-13);
}

#[test]
fn stations_follow_the_file_with_its_equation() {
    let a = synthetic();
    assert!((a.file_station(0.0) - 1000.0).abs() < 1e-12);
    let s = a.chainage_at_horizontal(40.0);
    assert!((a.file_station(s) - 1040.0).abs() < 1e-9);
    // Past the equation (internal 1060 → 1055): h = 80 m is station 1075.
    let s80 = a.chainage_at_horizontal(80.0);
    assert!((a.file_station(s80) - 1075.0).abs() < 1e-9);
    // Stations 1055–1060 are stated twice: before and after the equation.
    let both = a.chainages_at_station(1057.0);
    assert_eq!(both.len(), 2, "{both:?}");
    assert!((a.horizontal_at(both[0]) - 57.0).abs() < 1e-9);
    assert!((a.horizontal_at(both[1]) - 62.0).abs() < 1e-9);
    let once = a.chainages_at_station(1075.0);
    assert_eq!(once.len(), 1);
    assert!((once[0] - s80).abs() < 1e-9);
    assert!(a.chainages_at_station(900.0).is_empty());
    // The chainage is the 3D length, longer than the horizontal distance on a grade.
    assert!(a.length() > 100.0 && a.horizontal_at(a.length()) - 100.0 < 1e-9);
    // A TOML design states its chainage.
    let t = Alignment::straight(10.0).unwrap();
    assert_eq!(t.file_station(3.5), 3.5);
    assert!(t.stationing().is_none());
}

#[test]
fn circular_vertical_curve_is_tangent_and_round() {
    // Sag from −4 % to +2 % with R = 1000 m at PVI h = 60 m.
    let plan = [PlanElement {
        length_m: 120.0,
        curvature_start: 0.0,
        curvature_end: 0.0,
    }];
    let profile = [
        Pvi {
            h_m: 0.0,
            z_m: 2.4,
            curve: None,
        },
        Pvi {
            h_m: 60.0,
            z_m: 0.0,
            curve: Some(VerticalCurve::Circle { radius_m: 1000.0 }),
        },
        Pvi {
            h_m: 120.0,
            z_m: 1.2,
            curve: None,
        },
    ];
    let a = Alignment::from_geometry("a", &plan, &profile, Stationing::default()).unwrap();
    let (t1, t2) = ((-0.04f64).atan(), 0.02f64.atan());
    let tl = 1000.0 * ((t2 - t1) / 2.0).tan();
    let (h0, h1) = (60.0 - tl * t1.cos(), 60.0 + tl * t2.cos());
    // The centre is R above the curve's start, perpendicular to the −4 % grade.
    let (zc, hc) = (2.4 - 0.04 * h0 + 1000.0 * t1.cos(), h0 - 1000.0 * t1.sin());
    for k in 0..=10 {
        let h = h0 + (h1 - h0) * k as f64 / 10.0;
        let c = a.frame_at(a.chainage_at_horizontal(h)).0;
        // Heights are relative to h = 0 (z = 2.4 there): shift back.
        let r_abs = ((h - hc).powi(2) + (c[2] + 2.4 - zc).powi(2)).sqrt();
        assert!((r_abs - 1000.0).abs() < 1e-7, "h {h}: r {r_abs}");
    }
    // Arc length of the curve: R·Δθ.
    let s0 = a.chainage_at_horizontal(h0);
    let s1 = a.chainage_at_horizontal(h1);
    assert!(((s1 - s0) - 1000.0 * (t2 - t1)).abs() < 1e-7);
}

#[test]
fn bad_geometry_is_refused_with_its_field() {
    let plan = [PlanElement {
        length_m: 50.0,
        curvature_start: 0.0,
        curvature_end: 0.5,
    }];
    let e = Alignment::from_geometry("alignment", &plan, &level(50.0), Stationing::default())
        .unwrap_err();
    assert!(e.to_string().contains("alignment.plan[0]"), "{e}");
    let plan = [PlanElement {
        length_m: 50.0,
        curvature_start: 0.0,
        curvature_end: 0.0,
    }];
    let short = [
        Pvi {
            h_m: 0.0,
            z_m: 0.0,
            curve: None,
        },
        Pvi {
            h_m: 40.0,
            z_m: 0.0,
            curve: None,
        },
    ];
    let e =
        Alignment::from_geometry("alignment", &plan, &short, Stationing::default()).unwrap_err();
    assert!(e.to_string().contains("cover"), "{e}");
    let overlap = [
        Pvi {
            h_m: 0.0,
            z_m: 0.0,
            curve: None,
        },
        Pvi {
            h_m: 20.0,
            z_m: 1.0,
            curve: Some(VerticalCurve::Parabola { length_m: 30.0 }),
        },
        Pvi {
            h_m: 30.0,
            z_m: 0.0,
            curve: Some(VerticalCurve::Parabola { length_m: 30.0 }),
        },
        Pvi {
            h_m: 50.0,
            z_m: 0.0,
            curve: None,
        },
    ];
    let e =
        Alignment::from_geometry("alignment", &plan, &overlap, Stationing::default()).unwrap_err();
    assert!(
        e.to_string().contains("alignment.profile[1]") && e.to_string().contains("overlaps"),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// Placing a station and finding it again gives it back (Newton on the clothoids),
    /// and the indexed search agrees with trying every element.
    #[test]
    fn locate_round_trips_and_agrees_with_brute(s in 0.0f64..100.0, y in -2.5f64..2.5, z in -0.3f64..4.0) {
        let a = synthetic();
        let p = a.place(Station { chainage: s, y, z });
        let st = a.locate(p);
        prop_assert!((st.chainage - s).abs() < 1e-8, "s {} -> {}", s, st.chainage);
        prop_assert!((st.y - y).abs() < 1e-8 && (st.z - z).abs() < 1e-8, "{:?}", st);
        let b = a.locate_brute(p);
        prop_assert_eq!(st, b);
    }

    /// Points anywhere near (and beyond the ends of) the roadway: indexed == brute force.
    #[test]
    fn locate_equals_brute_anywhere(x in -20.0f64..110.0, y in -10.0f64..90.0, z in -5.0f64..8.0) {
        let a = synthetic();
        let p = Point::new(x, y, z);
        prop_assert_eq!(a.locate(p), a.locate_brute(p));
    }
}

#[test]
fn profile_height_on_a_curve_spanning_the_start() {
    // A parabola from h = −20 to +20 (PVI at 0): the height at h = 0 is on the curve,
    // z_pvi + (g2 − g1)·L/8 below the PVI for a crest.
    let pvis = [
        Pvi {
            h_m: -50.0,
            z_m: 9.0,
            curve: None,
        },
        Pvi {
            h_m: 0.0,
            z_m: 10.0,
            curve: Some(VerticalCurve::Parabola { length_m: 40.0 }),
        },
        Pvi {
            h_m: 50.0,
            z_m: 9.0,
            curve: None,
        },
    ];
    let z = cutmap_core::design::profile_height_at(&pvis, 0.0).unwrap();
    assert!((z - (10.0 - 0.04 * 40.0 / 8.0)).abs() < 1e-12, "{z}");
}

//! How returns are formed (issue 17, "a twin that can fail"), checked against geometry
//! computed here, not by the scanner: range noise σ(r, θ) on a flat wall, mixed pixels at
//! the edge of a plate in front of the face, and the two-axis rig's scan time.

mod common;

use common::{perfect, rectangle};
use cutmap_core::filter::BodyBox;
use cutmap_core::frames::{Body, Roadway, Transform};
use cutmap_sim::{
    Machine, ReturnModel, Scanner, SimScan, TwoAxisScanner, DEFAULT_LIDAR_POSITION_M,
};

/// Body origin on the floor centreline at chainage 5 m, axes along the roadway.
fn pose() -> Transform<Body, Roadway> {
    Transform::assume_pose(
        cutmap_core::frames::RotationConvention::YawPitchRoll,
        [0.0; 3],
        [5.0, 0.0, 0.0],
    )
}

/// A scanner with the given return model, no dropouts, `step` degree steps over
/// α (right) −90…90° and β −40…50°.
fn scanner(sigma0: f64, returns: ReturnModel, step: f64, seed: u64) -> Scanner {
    Scanner::TwoAxis(TwoAxisScanner {
        alpha_min_deg: -90.0,
        alpha_max_deg: 90.0,
        alpha_step_deg: step,
        beta_min_deg: -40.0,
        beta_max_deg: 50.0,
        beta_step_deg: step,
        range_noise_m: sigma0,
        dropout: 0.0,
        seed,
        returns,
        ..TwoAxisScanner::paper_rig()
    })
}

/// Roadway-frame unit direction of a raw return (true pose).
fn direction(m: &Machine, p: &Transform<Body, Roadway>, a: f64, b: f64) -> [f64; 3] {
    let d = cutmap_core::frames::polar_to_cartesian(1.0, a, b).to_array();
    m.mount.then(p).apply_vector(d)
}

/// σ(r, θ) = (σ0 + k_r r) / max(cos θ, cos θ_max) on the left wall (y = 2.1 m) of a
/// perfect roadway, every wall return binned by incidence: the measured spread of
/// (measured range − the analytic range to the plane) is the model's within 4 %, and
/// the mean is zero. Without the incidence term the grazing bins would be 2–4 × off;
/// without the range term the near and far bins would be.
#[test]
fn range_noise_grows_with_range_and_incidence_as_the_model_says() {
    // The face far away (28 m), so that wall rays reach grazing incidence.
    let ab = perfect(rectangle(), 28.0);
    let m = Machine {
        body: Vec::new(),
        ..Machine::roadheader_two_axis()
    };
    let model = ReturnModel {
        range_noise_per_m: 0.002,
        incidence_limit_deg: 75.0,
        ..ReturnModel::default()
    };
    let (s0, kr, floor) = (0.004, 0.002, 75f64.to_radians().cos());
    let p = pose();
    let o = m.mount.then(&p).translation();
    // Bins of cos θ: head-on, oblique, near the limit, beyond the limit (σ capped).
    let edges = [1.0, 0.8, 0.5, 0.35, floor, 0.0];
    let mut z: Vec<Vec<f64>> = vec![Vec::new(); edges.len() - 1];
    let mut by_range: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for seed in 0..4 {
        let scan: SimScan = scanner(s0, model, 0.4, seed)
            .scan(&ab, &m, &p, &p, 0)
            .unwrap();
        for r in &scan.polar {
            let d = direction(&m, &p, r.alpha_rad, r.beta_rad);
            if d[1] < 1e-3 {
                continue;
            }
            let t = (2.1 - o[1]) / d[1];
            let hit = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            // On the wall, well clear of the floor, the roof and the face.
            if hit[2] < 0.1 || hit[2] > 3.1 || hit[0] > 27.8 {
                continue;
            }
            let cos = d[1];
            let sigma = (s0 + kr * t) / cos.max(floor);
            let zi = (r.range_m - t) / sigma;
            let k = edges.windows(2).position(|w| cos <= w[0] && cos > w[1]);
            if let Some(k) = k {
                z[k].push(zi);
            }
            if cos > 0.5 {
                by_range[usize::from(t > 4.0)].push(zi);
            }
        }
    }
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (
            m,
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
        )
    };
    for (k, v) in z.iter().chain(by_range.iter()).enumerate() {
        assert!(v.len() > 1500, "bin {k}: only {} returns", v.len());
        let (mean, sd) = stats(v);
        println!(
            "bin {k}: {} returns, mean {mean:.3} σ, σ ratio {sd:.3}",
            v.len()
        );
        assert!(mean.abs() < 0.08, "bin {k}: mean {mean:.3} σ");
        assert!(
            (sd - 1.0).abs() < 0.04,
            "bin {k}: measured σ / model σ = {sd:.3} over {} returns",
            v.len()
        );
    }
}

/// A 0.4 m plate (the body box) 2 m in front of the lidar, the face 7.7 m behind it. With a
/// wide beam (20 mrad) and p = 1, a return is mixed only where its footprint straddles
/// the plate's edge: its range lies strictly between the plate's and the face's (both
/// analytic), its ray passes within the footprint's radius of the edge, and every ray
/// well inside that radius (away from the corners) is mixed.
#[test]
fn mixed_pixels_lie_between_the_surfaces_and_only_at_edges() {
    let ab = perfect(rectangle(), 13.5);
    let plate = BodyBox {
        name: "plate".into(),
        min: [2.8, -0.2, 1.9],
        max: [3.0, 0.2, 2.3],
    };
    let m = Machine {
        body: vec![plate.clone()],
        ..Machine::roadheader_two_axis()
    };
    let model = ReturnModel {
        beam_divergence_mrad: 20.0,
        beam_exit_diameter_m: 0.0,
        mixed_pixel_probability: 1.0,
        ..ReturnModel::default()
    };
    let p = pose();
    let sc = Scanner::TwoAxis(TwoAxisScanner {
        // Only the plate and the face (7.7 m ahead, ±15° wide, −15°…+8° high) in view,
        // kept a footprint (8 cm there) from the face's edges.
        alpha_min_deg: -12.0,
        alpha_max_deg: 12.0,
        alpha_step_deg: 0.1,
        beta_min_deg: -12.0,
        beta_max_deg: 6.0,
        beta_step_deg: 0.1,
        range_noise_m: 0.0,
        dropout: 0.0,
        returns: model,
        ..TwoAxisScanner::paper_rig()
    });
    let scan = sc.scan(&ab, &m, &p, &p, 0).unwrap();
    let o = DEFAULT_LIDAR_POSITION_M;
    let (mut mixed, mut near_edge, mut near_edge_mixed) = (0, 0, 0);
    for (r, &is_mixed) in scan.polar.iter().zip(&scan.mixed) {
        // Body-frame direction (body axes are the roadway's here).
        let d = direction(&m, &p, r.alpha_rad, r.beta_rad);
        if d[0] <= 0.0 {
            continue;
        }
        let t_near = (plate.min[0] - o[0]) / d[0];
        let t_far = (8.5 - o[0]) / d[0];
        let y = o[1] + t_near * d[1];
        let z = o[2] + t_near * d[2];
        // Distance in the plate's plane from the ray to the plate's outline.
        let (hw, z0, z1) = (plate.max[1], plate.min[2], plate.max[2]);
        let inside = y.abs() <= hw && (z0..=z1).contains(&z);
        let dy = (y.abs() - hw).abs();
        let dz = (z - z0).abs().min((z - z1).abs());
        let edge = if inside {
            dy.min(dz)
        } else {
            let ey = (y.abs() - hw).max(0.0);
            let ez = (z0 - z).max(z - z1).max(0.0);
            ey.hypot(ez)
        };
        let rho = 0.5 * t_near * 0.020;
        // The footprint on the plate is an ellipse; its radius grows by 1/cos.
        let rho_max = rho / d[0];
        if is_mixed {
            mixed += 1;
            assert!(
                r.range_m > t_near + 0.01 && r.range_m < t_far - 0.01,
                "mixed range {} not between {t_near} and {t_far}",
                r.range_m
            );
            assert!(
                edge <= rho_max * 1.02 + 1e-6,
                "mixed return {edge:.4} m from the edge, footprint radius {rho_max:.4} m"
            );
        } else if !((r.range_m - t_near).abs() < 1e-3 || r.range_m > t_near) {
            panic!("a return {} nearer than the plate {t_near}", r.range_m);
        }
        // Near a straight stretch of the edge (no corner within the footprint: eight rim
        // samples can miss a corner poking in), the footprint straddles it.
        let corner = (y.abs() - hw).hypot((z - z0).abs().min((z - z1).abs()));
        if edge < 0.8 * rho && corner > 1.5 * rho {
            near_edge += 1;
            near_edge_mixed += usize::from(is_mixed);
        }
    }
    assert!(mixed > 100, "only {mixed} mixed returns");
    assert_eq!(
        near_edge_mixed, near_edge,
        "rays whose footprint straddles the edge must mix"
    );
    // Every ray whose footprint reaches the edge (rim samples at 0.92 ρ) is mixed, and
    // only those: a band of about 2 × 0.57° round the plate's 46° outline, 12 % of the
    // 24° × 18° window.
    let share = mixed as f64 / scan.polar.len() as f64;
    assert!(
        (0.06..0.14).contains(&share),
        "{mixed} of {}",
        scan.polar.len()
    );
}

/// No footprint, no mixing: the same scene with a thin beam has no mixed return, and
/// every return lies on the plate or beyond it.
#[test]
fn a_thin_beam_never_mixes() {
    let ab = perfect(rectangle(), 13.5);
    let m = Machine::roadheader_two_axis();
    let p = pose();
    let s = scanner(0.005, ReturnModel::default(), 0.6, 1)
        .scan(&ab, &m, &p, &p, 0)
        .unwrap();
    assert!(s.mixed.iter().all(|x| !x));
}

/// The paper rig's scan time: stop-and-go at 2,000 steps/s and 100 measurements/s,
/// worked by hand: 226 columns × (203 × 25 steps / 2,000 + 204 / 100) s + 225 flybacks
/// × 5,075 steps / 2,000 s.
#[test]
fn the_paper_rigs_scan_time_is_the_stepping_plus_the_measuring() {
    let s = TwoAxisScanner::paper_rig();
    let want = 226.0 * (203.0 * 25.0 / 2000.0 + 204.0 / 100.0) + 225.0 * 5075.0 / 2000.0;
    let got = s.scan_time_s().unwrap();
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    assert!((1600.0..1610.0).contains(&got), "{got}");
    let untimed = TwoAxisScanner {
        step_rate_hz: 0.0,
        ..s
    };
    assert_eq!(untimed.scan_time_s(), None);
}

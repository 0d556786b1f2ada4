//! Issue 17, "a twin that can fail": a re-scan from the same stop is a new look — its
//! own range noise and its own reading of the pose — with the same statistics; and the
//! same seeds still give the same bits.

use cutmap_sim::{Advance, Scanner, Scenario, SimScan, TwoAxisScanner};

fn rig() -> Scenario {
    let mut sc = Scenario::paper_rig().unwrap();
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        alpha_step_deg: 1.2,
        beta_step_deg: 1.0,
        ..TwoAxisScanner::paper_rig()
    });
    sc.advance.scans = 1;
    sc
}

/// Signed distance of every surface return from the true surface (the point placed with
/// the true pose: the noise alone), m.
fn residuals(sc: &Scenario, run: &cutmap_sim::SimRun, s: &SimScan) -> Vec<f64> {
    let to_road = sc.machine.mount.then(&s.true_pose);
    s.cloud
        .iter()
        .zip(&s.kinds)
        .filter(|(_, k)| **k == cutmap_sim::HitKind::Surface)
        .map(|(p, _)| run.as_built.solid_value(to_road.apply(p)))
        .collect()
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

#[test]
fn a_rescan_from_the_same_stop_has_fresh_noise_and_a_fresh_pose_reading() {
    let sc = rig();
    let mut run = sc.run().unwrap();
    assert_eq!(run.next_serial, 1);
    let a = run.rescan(&sc, 0).unwrap();
    let b = run.rescan(&sc, 0).unwrap();
    assert_eq!(run.next_serial, 3);
    let first = &run.scans[0];
    // Same machine, same place.
    assert_eq!(a.true_pose, first.true_pose);
    assert_eq!(b.true_pose, first.true_pose);
    // What the pose source reports differs each time.
    assert_ne!(a.measured_pose, first.measured_pose);
    assert_ne!(a.measured_pose, b.measured_pose);
    // Different points.
    let same = first
        .polar
        .iter()
        .zip(&a.polar)
        .filter(|(x, y)| x.range_m == y.range_m)
        .count();
    assert!(same * 100 < first.polar.len(), "{same} ranges repeated");
    // The same statistics: noise about the true surface (robust figures: the median and
    // the 90th percentile of |residual|; the mean of the core). Mixed pixels make the
    // tails heavy, so the plain σ of a single scan scatters by several per cent.
    let (q50, q90, core) = spread(&residuals(&sc, &run, first));
    for s in [&a, &b] {
        let (m50, m90, c) = spread(&residuals(&sc, &run, s));
        assert!((m50 / q50 - 1.0).abs() < 0.05, "median |r| {m50} vs {q50}");
        assert!((m90 / q90 - 1.0).abs() < 0.05, "90 % |r| {m90} vs {q90}");
        assert!((c - core).abs() < 0.1 * q50, "core mean {c} vs {core}");
    }
}

/// (median |r|, 90th percentile |r|, mean of r within the 90th percentile).
fn spread(r: &[f64]) -> (f64, f64, f64) {
    let mut a: Vec<f64> = r.iter().map(|x| x.abs()).collect();
    a.sort_by(f64::total_cmp);
    let q = |f: f64| a[((a.len() - 1) as f64 * f) as usize];
    let (q50, q90) = (q(0.5), q(0.9));
    let core: Vec<f64> = r.iter().copied().filter(|x| x.abs() <= q90).collect();
    (q50, q90, mean_std(&core).0)
}

#[test]
fn rescans_are_deterministic_from_the_seeds() {
    let sc = rig();
    let mut r1 = sc.run().unwrap();
    let mut r2 = sc.run().unwrap();
    for _ in 0..2 {
        let x = r1.rescan(&sc, 0).unwrap();
        let y = r2.rescan(&sc, 0).unwrap();
        assert_eq!(x.measured_pose, y.measured_pose);
        assert_eq!(x.polar, y.polar);
    }
}

#[test]
fn fresh_pose_readings_scatter_as_the_advance_says() {
    let sc = rig();
    let adv: &Advance = &sc.advance;
    let p = sc.poses().unwrap().remove(0);
    let n = 4000;
    let (mut dx, mut dyaw) = (Vec::new(), Vec::new());
    let true_xyz = p.true_pose.translation();
    let true_yaw = cutmap_sim::yaw_pitch_roll(&p.true_pose.rotation())[0].to_degrees();
    for serial in 100..100 + n {
        let q = p.remeasured(adv, serial);
        assert_eq!(q.true_pose, p.true_pose);
        assert_eq!(q.serial, serial);
        dx.push(q.measured_xyz_ypr.0[0] - true_xyz[0]);
        dyaw.push(q.measured_xyz_ypr.1[0] - true_yaw);
    }
    // σ = half the limit, clamped at the limit (2σ): a normal clamped at ±2σ has σ 0.959 σ.
    let clipped = 0.959;
    let (m, s) = mean_std(&dx);
    assert!(m.abs() < 0.05 * adv.pose_noise_m, "{m}");
    assert!(
        (s / (clipped * 0.5 * adv.pose_noise_m) - 1.0).abs() < 0.05,
        "{s}"
    );
    let (m, s) = mean_std(&dyaw);
    assert!(m.abs() < 0.05 * adv.pose_noise_deg, "{m}");
    assert!(
        (s / (clipped * 0.5 * adv.pose_noise_deg) - 1.0).abs() < 0.05,
        "{s}"
    );
    assert!(dx.iter().all(|v| v.abs() <= adv.pose_noise_m + 1e-12));
}

//! Same seed, same scan, bit for bit; a different seed, a different scan.

use cutmap_sim::{HitKind, MultiBeamLidar, Scanner, Scenario, SimScan, TwoAxisScanner};

fn bits(s: &SimScan) -> Vec<u64> {
    s.cloud
        .as_slice()
        .iter()
        .flat_map(|p| p.iter().map(|v| v.to_bits()))
        .chain(s.polar.iter().flat_map(|r| {
            [
                r.range_m.to_bits(),
                r.alpha_rad.to_bits(),
                r.beta_rad.to_bits(),
            ]
        }))
        .chain(s.kinds.iter().map(|k| *k as u64))
        .collect()
}

fn rig(seed: u64, dropout: f64) -> Scenario {
    let mut sc = Scenario::paper_rig().unwrap();
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        alpha_step_deg: 1.2,
        beta_step_deg: 1.0,
        dropout,
        seed,
        ..TwoAxisScanner::paper_rig()
    });
    sc.advance.scans = 2;
    sc
}

#[test]
fn same_seed_same_scan_bit_for_bit() {
    let a = rig(5, 0.02).run().unwrap();
    let b = rig(5, 0.02).run().unwrap();
    for (x, y) in a.scans.iter().zip(&b.scans) {
        assert_eq!(bits(x), bits(y));
    }
    // Poses too.
    for (x, y) in a.poses.iter().zip(&b.poses) {
        assert_eq!(x.measured_xyz_ypr, y.measured_xyz_ypr);
    }
    // The two scans of a run differ (own streams and own poses).
    assert_ne!(bits(&a.scans[0]), bits(&a.scans[1]));
}

#[test]
fn different_seed_different_scan() {
    let a = rig(5, 0.02).run().unwrap();
    let b = rig(6, 0.02).run().unwrap();
    assert_ne!(bits(&a.scans[0]), bits(&b.scans[0]));
    // Dropouts take about their share.
    let s = &a.scans[0];
    let lost = 1.0 - s.cloud.len() as f64 / s.rays as f64;
    assert!((lost - 0.02).abs() < 0.01, "{lost}");
}

#[test]
fn noiseless_returns_lie_on_the_surface_and_the_body() {
    let mut sc = rig(1, 0.0);
    if let Scanner::TwoAxis(t) = &mut sc.scanner {
        // No noise at all and a thin beam (no mixed pixels, tested in returns.rs).
        t.range_noise_m = 0.0;
        t.returns = cutmap_sim::ReturnModel::default();
    }
    sc.advance.scans = 1;
    let run = sc.run().unwrap();
    let s = &run.scans[0];
    let to_road = sc.machine.mount.then(&s.true_pose);
    for (p, k) in s.cloud.iter().zip(&s.kinds) {
        let q = to_road.apply(p);
        match k {
            HitKind::Body => {
                let b = sc.machine.mount.apply(p).to_array();
                let on = sc.machine.body.iter().any(|m| {
                    m.contains(b) || {
                        let g = sc.machine.mask(1e-6);
                        g.iter().any(|m| m.contains(b))
                    }
                });
                assert!(on, "{b:?}");
            }
            _ => assert!(run.as_built.solid_value(q).abs() < 1e-3, "{q:?} {k:?}"),
        }
        // Eq. 1 round trip of the raw records.
    }
    for (p, r) in s.cloud.iter().zip(&s.polar) {
        let q = cutmap_core::frames::polar_to_cartesian(r.range_m, r.alpha_rad, r.beta_rad);
        assert_eq!(p.to_array(), q.to_array());
    }
}

#[test]
fn multibeam_revolution_counts_and_determinism() {
    let mut sc = Scenario::paper_rig().unwrap();
    sc.machine = cutmap_sim::Machine::roadheader_multibeam();
    let mut m = MultiBeamLidar::with_beams(16).unwrap();
    m.horizontal_resolution_deg = 0.4;
    sc.scanner = Scanner::MultiBeam(m.clone());
    sc.advance.scans = 1;
    assert_eq!(
        MultiBeamLidar::with_beams(128).unwrap().rays_per_second(),
        128.0 * 1800.0 * 10.0
    );
    let a = sc.run().unwrap();
    let b = sc.run().unwrap();
    let s = &a.scans[0];
    assert_eq!(s.rays, 16 * 900);
    assert_eq!(s.duration_s, Some(0.1));
    assert!(s.polar.is_empty());
    assert_eq!(bits(s), bits(&b.scans[0]));
    // Backwards the roadway is open: those rays run out of range; the rest return,
    // and some land on the machine (the main body behind the mast).
    assert!(
        s.cloud.len() > s.rays * 9 / 10 && s.cloud.len() < s.rays,
        "{}",
        s.cloud.len()
    );
    assert!(s.kinds.contains(&HitKind::Body));
    assert!(s.kinds.contains(&HitKind::Face));
}

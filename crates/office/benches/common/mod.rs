//! The messages the office benches send: machines' next scans, shaped as `cutmap live`
//! sends them (a summary and a section update of a 14 m window at 1 m sections each, the
//! sections' centrelines in the mine).

use cutmap_core::engine::{Extreme, SectionReport};
use cutmap_messages::{Body, Envelope, Origin, ScanSummary, SectionsUpdate};

/// `n` machines' next scan each: a summary and a section update per machine.
pub fn batch(machines: &[Origin], seq: &mut u64) -> Vec<Envelope> {
    let mut out = Vec::with_capacity(machines.len() * 2);
    for o in machines {
        *seq += 1;
        let s = *seq as f64;
        out.push(Envelope::new(
            o.clone(),
            2 * *seq - 1,
            1.8e9 + s,
            Body::Scan(ScanSummary {
                map_scan: Some(*seq),
                stamp_ns: (s * 1e8) as i64,
                outcome: "mapped".into(),
                points: 46_000,
                points_in_raster: 44_000,
                pose: Some([s * 0.1, 0.01, 0.0, 0.1, 0.2, 0.3]),
                chainage_m: Some(s * 0.1),
                face_chainage_m: Some(s * 0.1 + 3.0),
                latency_ms: 14.0,
                ..Default::default()
            }),
        ));
        let from = s * 0.1 - 2.0;
        out.push(Envelope::new(
            o.clone(),
            2 * *seq,
            1.8e9 + s,
            Body::Sections(SectionsUpdate {
                map_scan: *seq,
                from_m: from,
                to_m: from + 14.0,
                sections: (0..14)
                    .map(|i| SectionReport {
                        chainage_from_m: from + i as f64,
                        chainage_to_m: from + i as f64 + 1.0,
                        design_area_m2: 16.2,
                        as_built_area_m2: Some(16.25),
                        under_area_m2: 0.12,
                        over_area_m2: 0.17,
                        deviation_percent: Some(0.3),
                        max_over: Extreme {
                            deviation_m: 0.08,
                            chainage_m: from + i as f64,
                            y_m: 1.1,
                            z_m: 3.0,
                        },
                        max_under: Extreme {
                            deviation_m: 0.05,
                            chainage_m: from + i as f64,
                            y_m: -1.1,
                            z_m: 2.0,
                        },
                        cells_within: 9_000,
                        cells_out_of_tolerance: 400,
                        cells_under: 150,
                        cells_over: 250,
                        coverage: 0.93,
                        ..Default::default()
                    })
                    .collect(),
                // A straight roadway placed in the mine: each section's two ends (none with
                // CUTMAP_BENCH_NO_CENTRELINES set: a design not placed, for an A/B of
                // what the geometry costs).
                centrelines_mine: if std::env::var_os("CUTMAP_BENCH_NO_CENTRELINES").is_some() {
                    Vec::new()
                } else {
                    (0..14)
                        .map(|i| {
                            let a = 5000.0 + from + i as f64;
                            vec![[a, 2000.0, -300.0], [a + 1.0, 2000.0, -300.0]]
                        })
                        .collect()
                },
                ..Default::default()
            }),
        ));
    }
    out
}

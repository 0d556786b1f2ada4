//! The office's ingest rate into its SQLite store: `cargo bench -p cutmap-office --bench
//! ingest`. A batch is what the writer takes at once (it gathers up to 2,000 messages or
//! 20 ms): machines' scan summaries and section updates of a 14 m window at 1 m sections,
//! shaped as `cutmap live` sends them, into a database that grows as the bench runs.
//! The floor of the mine-scale issue: 1,000 summaries a second (100 machines at 10 scans
//! a second), each with its section update. `CUTMAP_BENCH_DB=postgres://ROLE:PW@HOST/DB`
//! measures a PostgreSQL server instead of an SQLite file.

use cutmap_core::engine::{Extreme, SectionReport};
use cutmap_messages::{Body, Envelope, Origin, ScanSummary, SectionsUpdate};
use cutmap_office::store::Store;
use divan::counter::ItemsCount;

fn main() {
    divan::main();
}

/// `n` machines' next scan each: a summary and a section update per machine.
fn batch(machines: &[Origin], seq: &mut u64) -> Vec<Envelope> {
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
                ..Default::default()
            }),
        ));
    }
    out
}

/// Summaries (each with its section update) stored per second, 100 machines a batch.
#[divan::bench(sample_count = 20, sample_size = 5)]
fn ingest_100_machines(b: divan::Bencher) {
    let dir = tempfile::tempdir().unwrap();
    // CUTMAP_BENCH_DB=postgres://… measures a server (migrated beforehand).
    let spec = std::env::var("CUTMAP_BENCH_DB")
        .unwrap_or_else(|_| dir.path().join("office.sqlite").display().to_string());
    let mut store = Store::open(&spec).unwrap();
    let machines: Vec<Origin> = (0..100)
        .map(|i| Origin::new("north", &format!("r{}", i % 20), &format!("m{i}")).unwrap())
        .collect();
    let mut seq = 0;
    b.counter(ItemsCount::new(machines.len()))
        .with_inputs(|| batch(&machines, &mut seq))
        .bench_local_values(|msgs| store.ingest(&msgs).unwrap());
}

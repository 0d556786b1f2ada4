//! The office's ingest rate into its SQLite store: `cargo bench -p cutmap-office --bench
//! ingest`. A batch is what the writer takes at once (it gathers up to 2,000 messages or
//! 20 ms): machines' scan summaries and section updates of a 14 m window at 1 m sections,
//! shaped as `cutmap live` sends them, into a database that grows as the bench runs.
//! The floor of the mine-scale issue: 1,000 summaries a second (100 machines at 10 scans
//! a second), each with its section update. `CUTMAP_BENCH_DB=postgres://ROLE:PW@HOST/DB`
//! measures a PostgreSQL server instead of an SQLite file.

mod common;

use common::batch;
use cutmap_messages::Origin;
use cutmap_office::store::Store;
use divan::counter::ItemsCount;

fn main() {
    divan::main();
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

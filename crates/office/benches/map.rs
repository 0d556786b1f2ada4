//! A roadway's unrolled map drawn from the database, the whole of `cutmap-office map`
//! after its start: `cargo bench -p cutmap-office --bench map`. A 1 km roadway at 5 cm
//! cells (20,000 slices × some 300 columns: 6 M columns) whose machine sent its surface
//! three times over (3,000 runs of 20 slices, 80 MB of rows); the map at a date between
//! the second and the third is read back (the newest row of each run at or before it),
//! put on the design's grid and drawn as the report's 1400 × 700 PNG; and the change
//! between the first and that date. SQLite (a file), and PostgreSQL where
//! `CUTMAP_BENCH_DB=postgres://…` names a database its role owns (migrated here). Median of 5.

use std::time::Instant;

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::engine::MapConfig;
use cutmap_core::raster::CellSize;
use cutmap_messages::{Body, Envelope, Origin, SurfaceRows, UNSEEN_MM};
use cutmap_office::map::{change, draw, map_at, Grid};
use cutmap_office::store::Store;

const LENGTH_M: f64 = 1000.0;
const CELL_M: f64 = 0.05;
const CHUNK: u32 = 20;

fn main() {
    let design = Design::new(
        Alignment::straight(LENGTH_M).unwrap(),
        Section::new(
            "5.0 × 3.6",
            Shape::Rectangle {
                width: 5.0,
                height: 3.6,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    let t0 = Instant::now();
    let grid = Grid::new(
        &design,
        CellSize::cube(CELL_M).unwrap(),
        MapConfig::default(),
        "1 km".into(),
    )
    .unwrap();
    let (slices, nu, bin_m) = grid.size();
    println!(
        "grid: {slices} slices × {nu} columns ({:.1} M), made in {:.0} ms",
        (slices as f64 * nu as f64) / 1e6,
        t0.elapsed().as_secs_f64() * 1e3
    );
    let dir = tempfile::tempdir().unwrap();
    let mut stores = vec![(
        "SQLite file".to_string(),
        dir.path().join("map.sqlite").display().to_string(),
    )];
    if let Ok(url) = std::env::var("CUTMAP_BENCH_DB") {
        Store::migrate(&url).unwrap();
        stores.push(("PostgreSQL".into(), url));
    }
    println!("| store | rows stored | read (the map at a date), ms | put on the grid, ms | drawn, ms | the whole map, ms | the change between two dates, ms |");
    println!("|---|---|---|---|---|---|---|");
    for (name, spec) in stores {
        let mut store = Store::open(&spec).unwrap();
        // A roadway of its own in a database that may hold others.
        let roadway = format!("km-{}", std::process::id());
        let o = Origin::new("bench", &roadway, "m1").unwrap();
        let key = ("bench", roadway.as_str());
        let mut seq = 0;
        for version in 0..3 {
            let mut batch = Vec::new();
            for first in (0..slices).step_by(CHUNK as usize) {
                seq += 1;
                let rows = rows(first, CHUNK.min(slices - first), nu, version);
                batch.push(Envelope::new(
                    o.clone(),
                    seq,
                    1.8e9 + version as f64 * 100.0 + first as f64 * 1e-4,
                    Body::Surface(SurfaceRows::new(seq, (CELL_M, nu, bin_m), first, &rows)),
                ));
                if batch.len() == 100 {
                    store.ingest(&batch).unwrap();
                    batch.clear();
                }
            }
            store.ingest(&batch).unwrap();
        }
        let at = 1.8e9 + 150.0;
        let mut runs = Vec::new();
        for k in 0..5 {
            let t = Instant::now();
            let rows = store.surface_at(key.0, key.1, at).unwrap();
            let read = t.elapsed().as_secs_f64();
            drop(rows);
            let t = Instant::now();
            let m = map_at(&mut store, &grid, key, at).unwrap();
            let whole_read = t.elapsed().as_secs_f64();
            let png = dir.path().join(format!("map{k}.png"));
            let t = Instant::now();
            draw(&grid, &m.columns, "1 km", None, &png).unwrap();
            let drawn = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let before = map_at(&mut store, &grid, key, 1.8e9 + 50.0).unwrap();
            let now = map_at(&mut store, &grid, key, at).unwrap();
            let d = change(&before, &now, 0.01);
            draw(&grid, &d, "change", Some(0.01), &png).unwrap();
            let changed = t.elapsed().as_secs_f64();
            assert_eq!(m.rows as u32, slices.div_ceil(CHUNK));
            runs.push((read, whole_read - read, drawn, whole_read + drawn, changed));
        }
        runs.sort_by(|a, b| a.3.total_cmp(&b.3));
        let r = runs[2];
        println!(
            "| {name} | {seq} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} |",
            r.0 * 1e3,
            r.1 * 1e3,
            r.2 * 1e3,
            r.3 * 1e3,
            r.4 * 1e3
        );
    }
}

/// A run's δ, mm: a few millimetres of noise, a 0.2 m hump on the left wall every 50 m
/// (grown by version), the floor unseen at the far end.
fn rows(first: u32, slices: u32, nu: u32, version: i32) -> Vec<i16> {
    let mut out = Vec::with_capacity((slices * nu) as usize);
    for i in first..first + slices {
        for u in 0..nu {
            let noise = ((i.wrapping_mul(2654435761) ^ u.wrapping_mul(40503)) % 9) as i16 - 4;
            let hump =
                (i % 1000 < 60 && (60..90).contains(&u)) as i16 * (-150 - 20 * version as i16);
            let unseen = i > 19_000 && u < 20;
            out.push(if unseen { UNSEEN_MM } else { noise + hump });
        }
    }
    out
}

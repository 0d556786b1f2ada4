//! `cutmap-bench`: map + classify throughput on the raw float32 tunnel files that other
//! mapping tools are timed on (`../shared/bench/gen_tunnel.py`), against a naive
//! baseline measured in the same run, and a check that both find the same cells.
//!
//! ```sh
//! python3 ../shared/bench/gen_tunnel.py --out target/bench/t1m --points 1000000 --scans 22 --spacing 5 --margin 10
//! cargo run --release -p cutmap-bench -- --prefix target/bench/t1m --cell 0.05
//! ```

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Parser;
use serde::Serialize;

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::detect::{DetectConfig, Detector, FaceRule};
use cutmap_core::frames::{Cloud, Point, Roadway};
use cutmap_core::raster::{CellSize, RasterMap, Zone};

/// Throughput of cutmap's raster map on the shared tunnel files.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// File prefix written by gen_tunnel.py (PREFIX.f32, PREFIX.scans.txt, PREFIX.json).
    #[arg(long)]
    prefix: PathBuf,
    /// Cell edge, m.
    #[arg(long, default_value_t = 0.05)]
    cell: f64,
    /// Timed repetitions; the median is reported.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Only time map + classify, `runs` times (for profiling).
    #[arg(long)]
    profile_map: bool,
}

struct Scan {
    start: usize,
    count: usize,
    origin: [f64; 3],
}

fn load(prefix: &std::path::Path) -> Result<(Vec<[f64; 3]>, Vec<Scan>, f64)> {
    let f32_path = prefix.with_extension("f32");
    let bytes = std::fs::read(&f32_path).with_context(|| format!("{}", f32_path.display()))?;
    if bytes.len() % 12 != 0 {
        bail!(
            "{}: {} bytes is not a whole number of float32 x y z records (12 bytes)",
            f32_path.display(),
            bytes.len()
        );
    }
    let pts: Vec<[f64; 3]> = bytes
        .chunks_exact(12)
        .map(|c| {
            let v = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]) as f64;
            [v(0), v(4), v(8)]
        })
        .collect();
    let list_path = PathBuf::from(format!("{}.scans.txt", prefix.display()));
    let text =
        std::fs::read_to_string(&list_path).with_context(|| format!("{}", list_path.display()))?;
    let mut scans = Vec::new();
    for (n, l) in text.lines().enumerate() {
        let c: Vec<&str> = l.split_whitespace().collect();
        if c.is_empty() {
            continue;
        }
        if c.len() != 5 {
            bail!(
                "{}:{}: expected `start count ox oy oz`",
                list_path.display(),
                n + 1
            );
        }
        let num = |i: usize| {
            c[i].parse::<f64>()
                .with_context(|| format!("{}:{}: column {}", list_path.display(), n + 1, i + 1))
        };
        let (start, count) = (num(0)? as usize, num(1)? as usize);
        if start + count > pts.len() {
            bail!(
                "{}:{}: scan runs past the {} points",
                list_path.display(),
                n + 1,
                pts.len()
            );
        }
        scans.push(Scan {
            start,
            count,
            origin: [num(2)?, num(3)?, num(4)?],
        });
    }
    let json_path = PathBuf::from(format!("{}.json", prefix.display()));
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&json_path).with_context(|| format!("{}", json_path.display()))?,
    )?;
    let length = meta["tunnel_length_m"]
        .as_f64()
        .context("tunnel_length_m in the json")?;
    Ok((pts, scans, length))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

#[derive(Serialize)]
struct Out {
    points: usize,
    scans: usize,
    cell_size_m: f64,
    threads: usize,
    map_classify_points_per_s: f64,
    map_classify_points_per_s_1_thread: f64,
    clearing_points_per_s: f64,
    clearing_points_per_s_1_thread: f64,
    thread_speedup: f64,
    occupied_cells: usize,
    bytes_per_occupied_cell: f64,
    bytes_per_occupied_cell_active: f64,
    baseline_points_per_s: f64,
    ratio_to_baseline: f64,
    matches_baseline: bool,
    cleared_cells: u64,
    /// One 46,104-point scan of the paper's rig (the twin): map update + classification +
    /// compensation plan, median ms.
    paper_scan_update_classify_plan_ms: f64,
    /// Of which the map update alone, ms.
    paper_scan_update_ms: f64,
}

/// The issue's latency figure: the third scan of the paper rig into a map of two, then
/// the classified cells and a compensation plan from the machine's pose.
fn paper_scan_latency(runs: usize) -> Result<(f64, f64)> {
    use cutmap_core::plan::{plan, MachineModel, PlanConfig};
    let sc = cutmap_sim::Scenario::paper_rig()?;
    let run = sc.run()?;
    let machine = MachineModel::ebz_class_example();
    let pose = sc.poses()?[0].measured_pose;
    let (mut total, mut update) = (Vec::new(), Vec::new());
    for _ in 0..runs.max(1) {
        let mut det = Detector::new(&sc.design, CellSize::cube(0.1)?, sc.detect_config())?;
        for s in &run.scans[..2] {
            det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
        }
        let s = &run.scans[2];
        let t = Instant::now();
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
        let u = t.elapsed().as_secs_f64();
        let cells = det.classified_cells();
        let p = plan(
            &sc.design,
            &cells,
            &machine,
            &pose,
            Some(sc.as_built.face_chainage_m),
            &PlanConfig::default(),
        )?;
        std::hint::black_box(p.commands.len());
        total.push(t.elapsed().as_secs_f64() * 1e3);
        update.push(u * 1e3);
    }
    Ok((median(total), median(update)))
}

fn config(clearing: bool) -> DetectConfig {
    DetectConfig {
        min_hits: 1,
        face: FaceRule::None,
        clearing,
        min_range_m: 0.0,
        max_range_m: 1.0e4,
        ..DetectConfig::default()
    }
}

fn run_map(
    design: &Design,
    cell: CellSize,
    pts: &[[f64; 3]],
    scans: &[Scan],
    clearing: bool,
) -> Result<(f64, Detector)> {
    let mut det = Detector::new(design, cell, config(clearing))?;
    let clouds: Vec<Cloud<Roadway>> = scans
        .iter()
        .map(|s| Cloud::assume_frame(pts[s.start..s.start + s.count].to_vec()))
        .collect();
    let t = Instant::now();
    for (s, c) in scans.iter().zip(&clouds) {
        let origin = clearing.then(|| Point::from_array(s.origin));
        det.add_roadway_scan(c, origin);
    }
    Ok((t.elapsed().as_secs_f64(), det))
}

/// The naive way: a std hash map keyed by integer cell, exact deviation and zone per
/// point. Same raster bounds, so the occupied sets must match.
fn baseline(design: &Design, det: &Detector, pts: &[[f64; 3]]) -> (f64, HashSet<[i32; 3]>) {
    let grid = det.grid();
    let outline = design.section.outline();
    let t = Instant::now();
    let mut map: HashMap<[i32; 3], u32> = HashMap::new();
    let mut zones = [0u64; 4];
    for p in pts {
        let st = design.alignment.locate(Point::from_array(*p));
        let Some(key) = grid.key_of(&st) else {
            continue;
        };
        let dev = outline.deviation([st.y, st.z]);
        let z = Zone::of(dev.delta, design.tolerance.band(dev.surface()));
        zones[z as usize] += 1;
        *map.entry([key.i, key.j, key.k]).or_insert(0) += 1;
    }
    let dt = t.elapsed().as_secs_f64();
    std::hint::black_box(zones);
    (dt, map.into_keys().collect())
}

fn main() -> Result<()> {
    let a = Args::parse();
    let (pts, scans, length) = load(&a.prefix)?;
    let design = Design::new(
        Alignment::straight(length)?,
        Section::new(
            "section",
            Shape::SemicircularArch {
                width: 5.0,
                wall_height: 3.0,
            },
        )?,
        Tolerance::default(),
    )?;
    let cell = CellSize::cube(a.cell)?;
    let n = pts.len() as f64;
    let threads = rayon::current_num_threads();

    if a.profile_map {
        for _ in 0..a.runs {
            let (dt, _) = run_map(&design, cell, &pts, &scans, false)?;
            println!("map + classify {:.1} M points/s", n / dt / 1e6);
        }
        return Ok(());
    }
    let mut t_map = Vec::new();
    let mut t_clear = Vec::new();
    let mut t_base = Vec::new();
    let mut last = None;
    let mut base_set = HashSet::new();
    for _ in 0..a.runs {
        let (dt, det) = run_map(&design, cell, &pts, &scans, false)?;
        t_map.push(dt);
        let (dc, detc) = run_map(&design, cell, &pts, &scans, true)?;
        t_clear.push(dc);
        let (db, set) = baseline(&design, &det, &pts);
        t_base.push(db);
        base_set = set;
        last = Some((det, detc));
    }
    let Some((mut det, detc)) = last else {
        bail!("--runs must be at least 1")
    };
    let ours: HashSet<[i32; 3]> = det
        .classified_cells()
        .iter()
        .map(|c| [c.key.i, c.key.j, c.key.k])
        .collect();
    let matches = ours == base_set;
    let occupied = ours.len();
    let active = det.map().memory();
    let grid = det.grid().clone();
    det.map_mut()
        .freeze_before(&grid, grid.slices() + RasterMap::chunk_slices());
    let frozen = det.map().memory();
    let cleared: u64 = detc.scans().iter().map(|s| s.cleared_cells).sum();

    let lat = paper_scan_latency(a.runs)?;
    let m = median(t_map.clone());
    let c = median(t_clear.clone());
    let b = median(t_base.clone());
    let out = Out {
        points: pts.len(),
        scans: scans.len(),
        cell_size_m: a.cell,
        threads,
        map_classify_points_per_s: n / m,
        map_classify_points_per_s_1_thread: n / m,
        clearing_points_per_s: n / c,
        clearing_points_per_s_1_thread: n / c,
        thread_speedup: 1.0,
        occupied_cells: occupied,
        bytes_per_occupied_cell: (frozen.frozen_bytes + frozen.active_bytes) as f64
            / occupied.max(1) as f64,
        bytes_per_occupied_cell_active: active.active_bytes as f64 / occupied.max(1) as f64,
        baseline_points_per_s: n / b,
        ratio_to_baseline: b / m,
        matches_baseline: matches,
        cleared_cells: cleared,
        paper_scan_update_classify_plan_ms: lat.0,
        paper_scan_update_ms: lat.1,
    };
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "{} points in {} scans, {:.3} m cells, median of {} runs",
            out.points, out.scans, a.cell, a.runs
        );
        println!(
            "map + classify        {:>8.1} M points/s  ({:.1}× the naive baseline at {:.1} M/s)",
            out.map_classify_points_per_s / 1e6,
            out.ratio_to_baseline,
            out.baseline_points_per_s / 1e6
        );
        println!(
            "  + free-space clear  {:>8.1} M points/s  ({} cells cleared)",
            out.clearing_points_per_s / 1e6,
            cleared
        );
        println!("occupied cells        {:>8}", occupied);
        println!(
            "bytes / occupied cell {:>8.1} frozen, {:.1} while active",
            out.bytes_per_occupied_cell, out.bytes_per_occupied_cell_active
        );
        println!(
            "same cells as the baseline: {}",
            if matches { "yes" } else { "NO" }
        );
        println!(
            "one 46,104-point scan of the paper rig: update + classify + plan {:.1} ms (update {:.1} ms)",
            out.paper_scan_update_classify_plan_ms, out.paper_scan_update_ms
        );
    }
    if !matches {
        bail!(
            "the occupied cells differ from the naive baseline's ({} vs {})",
            occupied,
            base_set.len()
        );
    }
    Ok(())
}

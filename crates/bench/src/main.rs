//! `cutmap-bench`: map + classify throughput on the raw float32 tunnel files that other
//! mapping tools are timed on (`../shared/bench/gen_tunnel.py`), against a naive
//! baseline measured in the same run, and a check that both find the same cells.
//!
//! ```sh
//! python3 ../shared/bench/gen_tunnel.py --out target/bench/t1m --points 1000000 --scans 22 --spacing 5 --margin 10
//! cargo run --release -p cutmap-bench -- --prefix target/bench/t1m --cell 0.05
//! cargo run --release -p cutmap-bench -- live --lidar paper     # the live loop (live.rs)
//! ```

#![forbid(unsafe_code)]

mod live;
mod opcua_watch;
mod page_watch;
mod whole;

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Parser;
use serde::Serialize;

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::{FaceRule, ScanFilter};
use cutmap_core::frames::{Cloud, Point, Roadway};
use cutmap_core::raster::{CellSize, Isa, RasterGrid, Zone};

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
    /// Threads of `--profile-map`.
    #[arg(long, default_value_t = 1)]
    profile_threads: usize,
    /// Vector instructions of the mapping loops: the CPU's best (auto), or at most
    /// the build's baseline (x86-64-v2), AVX2 or AVX-512.
    #[arg(long, value_enum, default_value_t = IsaArg::Auto)]
    isa: IsaArg,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum IsaArg {
    Auto,
    Baseline,
    Avx2,
    Avx512,
}

struct Scan {
    start: usize,
    count: usize,
    origin: [f64; 3],
}

/// A benchmark file: points, scans, tunnel length (m), the scanner's angular step (°).
struct Bench {
    pts: Vec<[f32; 3]>,
    scans: Vec<Scan>,
    length_m: f64,
    step_deg: f64,
}

fn load(prefix: &std::path::Path) -> Result<Bench> {
    let f32_path = prefix.with_extension("f32");
    let bytes = std::fs::read(&f32_path).with_context(|| format!("{}", f32_path.display()))?;
    if bytes.len() % 12 != 0 {
        bail!(
            "{}: {} bytes is not a whole number of float32 x y z records (12 bytes)",
            f32_path.display(),
            bytes.len()
        );
    }
    let pts: Vec<[f32; 3]> = bytes
        .chunks_exact(12)
        .map(|c| {
            let v = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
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
    // The scanner's angular step sets the range image's bins.
    let step = meta["step_deg"].as_f64().unwrap_or(0.25);
    Ok(Bench {
        pts,
        scans,
        length_m: length,
        step_deg: step,
    })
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
    /// Threads of the "all threads" figures.
    threads: usize,
    /// Vector instructions the mapping loops ran with.
    isa: Isa,
    /// Map + classify (frame transform, cell index, zone, hit count) of the whole file
    /// as one batch, one thread.
    map_classify_points_per_s: f64,
    map_classify_points_per_s_all_threads: f64,
    /// The same scan by scan (about 45 k points a call), one thread.
    map_classify_per_scan_points_per_s: f64,
    map_classify_per_scan_points_per_s_all_threads: f64,
    /// The same with free-space clearing before every scan's hits, one thread.
    clearing_points_per_s: f64,
    clearing_points_per_s_all_threads: f64,
    /// All threads over one thread, map + classify (whole file): the median of the
    /// runs' ratios, each run timing one thread and then all threads.
    thread_speedup: f64,
    /// The same, map + classify scan by scan.
    thread_speedup_per_scan: f64,
    /// The same, with clearing.
    thread_speedup_clearing: f64,
    occupied_cells: usize,
    /// Occupancy layer bytes (scores, chunk indexes) per occupied cell.
    bytes_per_occupied_cell: f64,
    /// The live map with clearing: occupancy and its kept range images, bytes.
    live_map_bytes_with_images: u64,
    /// The list of classified cells for the planner, whole map, ms (one thread).
    classified_cells_whole_map_ms: f64,
    /// The same for 20 m of chainage around the last scanner, ms.
    classified_cells_20m_ms: f64,
    /// Cells per class without the list, every cell of the map counted, ms.
    class_counts_ms: f64,
    /// The same kept per chunk (`RoadwayMap::counts`, what the live loop calls): after
    /// the last scan mapped once more, only the chunks it changed counted again, ms.
    class_counts_after_scan_ms: f64,
    baseline_points_per_s: f64,
    /// Map + classify one thread over the baseline.
    ratio_to_baseline: f64,
    matches_baseline: bool,
    cleared_cells: u64,
    /// The report path: scan by scan, then the whole report (everything `detect`
    /// computes), one thread.
    report_path_points_per_s: f64,
    report_path_with_clearing_points_per_s: f64,
    /// One 46,104-point scan of the paper's rig (the twin) into the live map: map update
    /// (with clearing) + classification + compensation plan, median ms.
    paper_scan_update_classify_plan_ms: f64,
    /// Of which the map update alone, ms.
    paper_scan_update_ms: f64,
    /// Setting up an empty map of the file's design (design raster, section table, δ
    /// field): what every `detect` pays once before its first point, median ms.
    map_setup_ms: f64,
    /// The whole `cutmap detect` process and the peers, same run (`whole.rs`).
    #[serde(flatten)]
    whole: whole::Figures,
}

/// The issue's latency figure: the third scan of the paper rig into a live map of two,
/// then the classified cells and a compensation plan from the machine's pose.
fn paper_scan_latency(runs: usize) -> Result<(f64, f64)> {
    use cutmap_core::plan::{plan, MachineModel, PlanConfig};
    let sc = cutmap_sim::Scenario::paper_rig()?;
    let run = sc.run()?;
    let machine = MachineModel::ebz_class_example();
    let pose = sc.poses()?[0].measured_pose;
    let cfg = sc.detect_config();
    let (mut total, mut update) = (Vec::new(), Vec::new());
    for _ in 0..runs.max(1) {
        let mut live = RoadwayMap::new(&sc.design, CellSize::cube(0.1)?, cfg.clone())?;
        for s in &run.scans[..2] {
            live.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
        }
        let s = &run.scans[2];
        let t = Instant::now();
        live.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
        let u = t.elapsed().as_secs_f64();
        let cells = live.classified_cells();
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

/// The engine's settings for the tunnel files: no face (open ends), every point
/// counts, no range limits, clearing as asked, and scans never kept out (a check that
/// rejects a scan is reported as an error, see [`run_scans`]).
fn map_config(clearing: bool, bin_deg: f64, threads: usize) -> MapConfig {
    MapConfig {
        min_hits: 1,
        threads,
        filter: ScanFilter {
            face: FaceRule::None,
            clearing,
            clear_bin_deg: bin_deg,
            min_range_m: 0.0,
            max_range_m: 1.0e4,
            ..ScanFilter::default()
        },
        ..MapConfig::default()
    }
}

/// The engine over the whole file as one scan (no scanner: no range limits, no
/// clearing); seconds and the map.
fn run_batch(
    design: &Design,
    cell: CellSize,
    all: &Cloud<Roadway>,
    cfg: MapConfig,
) -> Result<(f64, RoadwayMap)> {
    let mut map = RoadwayMap::new(design, cell, cfg)?;
    let t = Instant::now();
    map.add_roadway_scan(all, None);
    std::hint::black_box(map.counts());
    Ok((t.elapsed().as_secs_f64(), map))
}

/// The engine over every scan in turn, then the cells per class (`report`: the whole
/// report instead, everything `detect` computes); seconds, the map and the cells
/// cleared.
fn run_scans(
    design: &Design,
    cell: CellSize,
    clouds: &[Cloud<Roadway>],
    scans: &[Scan],
    cfg: MapConfig,
    report: bool,
) -> Result<(f64, RoadwayMap, u64)> {
    let clearing = cfg.filter.clearing;
    let mut map = RoadwayMap::new(design, cell, cfg)?;
    let mut cleared = 0;
    let t = Instant::now();
    for (s, c) in scans.iter().zip(clouds) {
        let origin = clearing.then(|| Point::<Roadway>::from_array(s.origin));
        let sum = map.add_roadway_scan(c, origin);
        if !sum.merged {
            bail!(
                "scan {} was kept out of the map: {:?}",
                sum.index,
                sum.faults
            );
        }
        cleared += sum.cleared_cells;
    }
    if report {
        std::hint::black_box(map.report());
    } else {
        std::hint::black_box(map.counts());
    }
    Ok((t.elapsed().as_secs_f64(), map, cleared))
}

/// The naive way: a std hash map keyed by integer cell, exact station, deviation and
/// zone per point. Same raster bounds, so the occupied sets must match.
fn baseline(design: &Design, grid: &RasterGrid, pts: &[[f32; 3]]) -> (f64, HashSet<[i32; 3]>) {
    let outline = design.section.outline();
    let t = Instant::now();
    let mut map: HashMap<[i32; 3], u32> = HashMap::new();
    let mut zones = [0u64; 4];
    for p in pts {
        let p = [p[0] as f64, p[1] as f64, p[2] as f64];
        let st = design.alignment.locate(Point::from_array(p));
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
    let argv: Vec<String> = std::env::args().collect();
    if argv.get(1).map(String::as_str) == Some("live") {
        return live::main(argv[2..].to_vec());
    }
    let a = Args::parse();
    Isa::limit(match a.isa {
        IsaArg::Auto | IsaArg::Avx512 => Isa::Avx512,
        IsaArg::Baseline => Isa::Baseline,
        IsaArg::Avx2 => Isa::Avx2,
    });
    let Bench {
        pts,
        scans,
        length_m: length,
        step_deg,
    } = load(&a.prefix)?;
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
    if a.runs == 0 {
        bail!("--runs must be at least 1");
    }

    let clouds: Vec<Cloud<Roadway>> = scans
        .iter()
        .map(|s| {
            Cloud::assume_frame(
                pts[s.start..s.start + s.count]
                    .iter()
                    .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
                    .collect(),
            )
        })
        .collect();
    let all = Cloud::<Roadway>::assume_frame(
        clouds
            .iter()
            .flat_map(|c| c.as_slice().iter().copied())
            .collect(),
    );
    if a.profile_map {
        for _ in 0..a.runs {
            // PROFILE_CLEARING=1: the clearing path instead (scan by scan);
            // PROFILE_SCANS=1: map + classify scan by scan; PROFILE_PAPER=1: the paper
            // rig's scan (update + classify + plan), 20 times.
            if std::env::var_os("PROFILE_PAPER").is_some() {
                let (total, update) = paper_scan_latency(20)?;
                println!("paper scan {total:.2} ms (update {update:.2} ms)");
                continue;
            }
            let dt = if std::env::var_os("PROFILE_CLEARING").is_some() {
                let cfg = map_config(true, step_deg, a.profile_threads);
                run_scans(&design, cell, &clouds, &scans, cfg, false)?.0
            } else if std::env::var_os("PROFILE_SCANS").is_some() {
                let cfg = map_config(false, step_deg, a.profile_threads);
                run_scans(&design, cell, &clouds, &scans, cfg, false)?.0
            } else {
                let cfg = map_config(false, step_deg, a.profile_threads);
                run_batch(&design, cell, &all, cfg)?.0
            };
            println!("{:.1} M points/s", n / dt / 1e6);
        }
        return Ok(());
    }
    let mut t = [const { Vec::new() }; 9];
    let mut last = None;
    let mut base_set = HashSet::new();
    let mut cleared = 0;
    for _ in 0..a.runs {
        let (d0, live) = run_batch(&design, cell, &all, map_config(false, step_deg, 1))?;
        let (d1, live_par) = run_batch(&design, cell, &all, map_config(false, step_deg, threads))?;
        let (d6, live_scans, _) = run_scans(
            &design,
            cell,
            &clouds,
            &scans,
            map_config(false, step_deg, 1),
            false,
        )?;
        let (d7, _, _) = run_scans(
            &design,
            cell,
            &clouds,
            &scans,
            map_config(false, step_deg, threads),
            false,
        )?;
        let (d2, _, c1) = run_scans(
            &design,
            cell,
            &clouds,
            &scans,
            map_config(true, step_deg, 1),
            false,
        )?;
        let (d3, _, c2) = run_scans(
            &design,
            cell,
            &clouds,
            &scans,
            map_config(true, step_deg, threads),
            false,
        )?;
        if c1 != c2 {
            bail!("clearing on {threads} threads freed {c2} cells, on one {c1}");
        }
        cleared = c1;
        let (db, set) = baseline(&design, live.grid(), &pts);
        let d4 = run_scans(
            &design,
            cell,
            &clouds,
            &scans,
            map_config(false, step_deg, 1),
            true,
        )?
        .0;
        let d5 = run_scans(
            &design,
            cell,
            &clouds,
            &scans,
            map_config(true, step_deg, 1),
            true,
        )?
        .0;
        for (v, d) in t.iter_mut().zip([d0, d1, d2, d3, db, d4, d5, d6, d7]) {
            v.push(d);
        }
        base_set = set;
        last = Some((live, live_par, live_scans));
    }
    let Some((live, live_par, live_scans)) = last else {
        bail!("--runs must be at least 1")
    };
    let collect = |l: &RoadwayMap| {
        let mut set = HashSet::new();
        l.occupancy()
            .for_each_occupied(0, l.grid().slices(), |i, j, k, _| {
                let key = l.occupancy().key(i, j, k);
                set.insert([key.i, key.j, key.k]);
            });
        set
    };
    let ours = collect(&live);
    // Cell classification for the planner, timed apart from the per-point zones.
    let time_ms = |f: &dyn Fn() -> usize| {
        let t = Instant::now();
        std::hint::black_box(f());
        t.elapsed().as_secs_f64() * 1e3
    };
    let s_last = scans.last().map_or(0.0, |s| s.origin[0]);
    let classify_all = median(
        (0..a.runs)
            .map(|_| time_ms(&|| live.classified_cells().len()))
            .collect(),
    );
    let classify_win = median(
        (0..a.runs)
            .map(|_| {
                time_ms(&|| {
                    live.classified_cells_between(s_last - 10.0, s_last + 10.0)
                        .len()
                })
            })
            .collect(),
    );
    let counts_ms = median(
        (0..a.runs)
            .map(|_| time_ms(&|| live.counts_anew().under as usize))
            .collect(),
    );
    let counts_after_scan_ms = {
        let mut again = live_scans.clone();
        std::hint::black_box(again.counts());
        if let (Some(s), Some(c)) = (scans.last(), clouds.last()) {
            let sum = again.add_roadway_scan(c, Some(Point::<Roadway>::from_array(s.origin)));
            if !sum.merged {
                bail!("the last scan mapped again was kept out: {:?}", sum.faults);
            }
        }
        let ms = time_ms(&|| again.counts().under as usize);
        if again.counts() != again.counts_anew() {
            bail!("the counts kept per chunk differ from a count of every cell");
        }
        ms
    };
    let (_, live_clear, _) = run_scans(
        &design,
        cell,
        &clouds,
        &scans,
        map_config(true, step_deg, 1),
        false,
    )?;
    let matches = ours == base_set && collect(&live_par) == ours && collect(&live_scans) == ours;
    let occupied = ours.len();
    let bytes = live.occupancy().bytes();

    let lat = paper_scan_latency(a.runs)?;
    let setup_ms = median(
        (0..a.runs.max(1))
            .map(|_| {
                let t = Instant::now();
                let m = RoadwayMap::new(&design, cell, map_config(false, step_deg, 1));
                std::hint::black_box(m.is_ok());
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    let sides = whole::Sides::find();
    sides.say_missing();
    let whole = whole::measure(
        &sides,
        &a.prefix,
        all.as_slice(),
        length,
        a.cell,
        a.runs,
        &mut || {
            let d0 = run_batch(&design, cell, &all, map_config(false, step_deg, 1))?.0;
            let cfg = map_config(true, step_deg, 1);
            let d2 = run_scans(&design, cell, &clouds, &scans, cfg, false)?.0;
            Ok((n / d0, n / d2))
        },
    )?;
    let m: Vec<f64> = t.iter().map(|v| median(v.clone())).collect();
    // Speed-ups from the runs in pairs: one thread, then all threads straight after,
    // so that a slow spell of this shared machine falls on both sides of a ratio.
    let paired =
        |one: usize, all: usize| median(t[one].iter().zip(&t[all]).map(|(a, b)| a / b).collect());
    let out = Out {
        points: pts.len(),
        scans: scans.len(),
        isa: Isa::current(),
        cell_size_m: a.cell,
        threads,
        map_classify_points_per_s: n / m[0],
        map_classify_points_per_s_all_threads: n / m[1],
        clearing_points_per_s: n / m[2],
        clearing_points_per_s_all_threads: n / m[3],
        map_classify_per_scan_points_per_s: n / m[7],
        map_classify_per_scan_points_per_s_all_threads: n / m[8],
        thread_speedup: paired(0, 1),
        thread_speedup_per_scan: paired(7, 8),
        thread_speedup_clearing: paired(2, 3),
        occupied_cells: occupied,
        bytes_per_occupied_cell: bytes as f64 / occupied.max(1) as f64,
        live_map_bytes_with_images: live_clear.bytes(),
        classified_cells_whole_map_ms: classify_all,
        classified_cells_20m_ms: classify_win,
        class_counts_ms: counts_ms,
        class_counts_after_scan_ms: counts_after_scan_ms,
        baseline_points_per_s: n / m[4],
        ratio_to_baseline: m[4] / m[0],
        matches_baseline: matches,
        cleared_cells: cleared,
        report_path_points_per_s: n / m[5],
        report_path_with_clearing_points_per_s: n / m[6],
        paper_scan_update_classify_plan_ms: lat.0,
        paper_scan_update_ms: lat.1,
        map_setup_ms: setup_ms,
        whole,
    };
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "{} points in {} scans, {:.3} m cells, median of {} runs, {:?} instructions; 1 thread | {} threads (×: median of the runs' ratios)",
            out.points, out.scans, a.cell, a.runs, out.isa, threads
        );
        println!(
            "map + classify        {:>8.1} | {:>6.1} M points/s ({:.2}×)  {:.1}× the naive baseline at {:.2} M/s",
            out.map_classify_points_per_s / 1e6,
            out.map_classify_points_per_s_all_threads / 1e6,
            out.thread_speedup,
            out.ratio_to_baseline,
            out.baseline_points_per_s / 1e6
        );
        println!(
            "  scan by scan        {:>8.1} | {:>6.1} M points/s ({:.2}×)",
            out.map_classify_per_scan_points_per_s / 1e6,
            out.map_classify_per_scan_points_per_s_all_threads / 1e6,
            out.thread_speedup_per_scan,
        );
        println!(
            "  + free-space clear  {:>8.1} | {:>6.1} M points/s ({:.2}×)  {} cells cleared",
            out.clearing_points_per_s / 1e6,
            out.clearing_points_per_s_all_threads / 1e6,
            out.thread_speedup_clearing,
            cleared
        );
        println!("occupied cells        {:>8}", occupied);
        println!(
            "bytes / occupied cell {:>8.2}  (live map with clearing, its range images too: {:.1} MB)",
            out.bytes_per_occupied_cell,
            out.live_map_bytes_with_images as f64 / 1e6
        );
        println!(
            "cells classified for the planner: whole map {:.1} ms, 20 m around the scanner {:.2} ms; counts per class {:.1} ms, after a scan (kept per chunk) {:.2} ms",
            out.classified_cells_whole_map_ms, out.classified_cells_20m_ms, out.class_counts_ms, out.class_counts_after_scan_ms
        );
        println!(
            "same cells as the baseline (1 and {threads} threads, one batch and scan by scan): {}",
            if matches { "yes" } else { "NO" }
        );
        println!(
            "report path (the whole report after the scans): {:.1} M points/s, {:.1} with clearing",
            out.report_path_points_per_s / 1e6,
            out.report_path_with_clearing_points_per_s / 1e6
        );
        println!(
            "one 46,104-point scan of the paper rig: update + classify + plan {:.2} ms (update {:.2} ms)",
            out.paper_scan_update_classify_plan_ms, out.paper_scan_update_ms
        );
        println!(
            "setting up the map (design raster, δ field): {:.1} ms",
            out.map_setup_ms
        );
        let w = &out.whole;
        let fig = |v: Option<f64>, k: f64, d: usize| {
            v.map_or_else(|| "—".to_string(), |v| format!("{:.d$}", v / k))
        };
        println!(
            "whole `cutmap detect --no-pictures` process: {} s, {} M points/s",
            fig(w.detect_cli_s, 1.0, 3),
            fig(w.detect_cli_points_per_s, 1e6, 2)
        );
        println!(
            "peers, same rounds: Bonxai setValue native {} M/s (-O3 {}), insertPointCloud {} M/s; CloudCompare -C2M_DIST {} s",
            fig(w.bonxai_set_value_native_points_per_s, 1e6, 1),
            fig(w.bonxai_set_value_points_per_s, 1e6, 1),
            fig(w.bonxai_insert_point_cloud_points_per_s, 1e6, 2),
            fig(w.cloudcompare_c2m_s, 1.0, 2)
        );
        println!(
            "ratios (paired by round): map + classify {} M/s = {}× setValue native; with clearing {} M/s = {}× insertPointCloud; CloudCompare's process / ours {}×",
            fig(w.map_classify_points_per_s, 1e6, 1),
            fig(w.ratio_map_classify_to_bonxai_set_value_native, 1.0, 2),
            fig(w.clearing_points_per_s, 1e6, 2),
            fig(w.ratio_clearing_to_bonxai_insert, 1.0, 2),
            fig(w.ratio_detect_cli_to_cloudcompare, 1.0, 2)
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

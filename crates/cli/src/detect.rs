//! `cutmap detect`: scans in, classified raster and reports out.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use cutmap_core::classes::ClassRule;
use cutmap_core::engine::{Report, RoadwayMap, ScanFault};
use cutmap_core::filter::FaceRule;
use cutmap_core::frames::{Body, Cloud, Lidar, Mine, Roadway, Transform};
use cutmap_core::raster::CellSize;
use cutmap_io::config::{
    entry_pose, load_design, load_machine, load_scan_list_with, DesignConfig, MachineConfig,
};
use cutmap_io::manifest::RunId;
use cutmap_io::mapfile::{self, MapIdentity, MapMeta, ScanRecord};
use cutmap_io::outdir::OutDir;

use cutmap_render::section::PointSample;

use crate::args::{DetectArgs, RuleArg, ScanFrame};
use crate::outputs;
use crate::report::Pictures;

/// Builds the detector from the design file and the flags that override it.
pub fn detector_from_args(a: &DetectArgs, cfg: &DesignConfig) -> Result<RoadwayMap> {
    let mut detect = cfg.detect.clone();
    let mut cell = cfg.cell;
    if let Some(e) = a.cell {
        cell = CellSize::cube(e).context("--cell")?;
    }
    if let Some(n) = a.min_hits {
        detect.min_hits = n;
    }
    if let Some(f) = &a.face {
        detect.filter.face = match f.as_str() {
            "auto" => FaceRule::Auto,
            "none" => FaceRule::None,
            s => FaceRule::Given(s.parse().with_context(|| {
                format!("--face {s}: expected auto, none, or a chainage in metres")
            })?),
        };
    }
    if let Some(v) = a.face_setback {
        detect.filter.face_setback_m = v;
    }
    if let Some(v) = a.section_step {
        detect.section_step_m = v;
    }
    if let Some(r) = a.rule {
        detect.rule = match r {
            RuleArg::Points => ClassRule::Points,
            RuleArg::Centre => ClassRule::Centre,
        };
    }
    if let Some(v) = a.margin {
        detect.margin_m = v;
        crate::prepare::check_margin(&cfg.design, v)?;
    }
    if let Some(v) = a.min_range {
        detect.filter.min_range_m = v;
    }
    if a.no_scan_checks {
        detect.faults.reject = false;
    }
    if let Some(v) = a.max_range {
        detect.filter.max_range_m = v;
    }
    RoadwayMap::new(&cfg.design, cell, detect).context("invalid detection settings")
}

fn progress(n: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(n as u64);
    pb.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// What `detect` built: the map, and the machine and its last pose if scans came with one.
pub struct Mapped {
    /// The map.
    pub detector: RoadwayMap,
    /// The machine file, if given.
    pub machine: Option<MachineConfig>,
    /// The machine's pose at the last scan of the scan list.
    pub last_pose: Option<Transform<Body, Roadway>>,
    /// A sample of the scanned points for the cross-section pictures (none with
    /// --no-pictures).
    pub points: Option<PointSample>,
}

/// Runs `cutmap detect`.
pub fn run(a: &DetectArgs) -> Result<Report> {
    let od = outputs::begin(&a.out)?;
    let m = build(a, &od)?;
    let report = m.detector.report();
    let pics = Pictures {
        enabled: !a.no_pictures,
        points: m.points.as_ref(),
        caption: "",
    };
    let run_id = outputs::detect_run_id(od.path(), a)?;
    write_outputs(od.path(), &m.detector, &report, &pics, &run_id)?;
    outputs::commit(od, &run_id, "detect")?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_summary(&report);
        println!("wrote {}", a.out.display());
    }
    Ok(report)
}

/// Loads the design and every scan into a detector. After each scan the map so far is
/// saved to `map.cutmap` in the run's staging folder `od` (published as `--out` at the
/// end); with `--resume` the run starts from a saved map and skips the scans already in
/// it. Inputs inside `--out` are refused.
pub fn build(a: &DetectArgs, od: &OutDir) -> Result<Mapped> {
    outputs::refuse_inputs_inside(od, a)?;
    let what = format!("reading and checking the design {}", a.design.display());
    let cfg = crate::prepare::announced(&what, || load_design(&a.design))?;
    let mut last_pose = None;
    let mut machine_cfg = None;
    let mut det = crate::prepare::announced("building the raster's section table", || {
        detector_from_args(a, &cfg)
    })?;
    let mut points = (!a.no_pictures)
        .then(|| PointSample::new(det.grid().cell().along, crate::report::POINTS_PER_SLICE));
    if a.scans.is_empty() && a.scan_list.is_none() && a.resume.is_none() {
        bail!("no scans: give scan files, or --scan-list LIST with --machine MACHINE.toml");
    }
    let mine_to_roadway = match (a.frame, &cfg.placement) {
        (ScanFrame::Mine, None) => bail!(
            "--frame mine needs a [placement] section in {} (origin_m, azimuth_deg)",
            a.design.display()
        ),
        (ScanFrame::Mine, Some(p)) => Some(*p),
        (ScanFrame::Roadway, _) => None,
    };
    // The machine file's settings go into the detector before any scan is mapped (and
    // into the map's identity).
    let mut listed = None;
    if let Some(list) = &a.scan_list {
        let machine_path = a
            .machine
            .as_ref()
            .context("--scan-list needs --machine MACHINE.toml (lidar mounting and navigation)")?;
        let machine = load_machine(machine_path)?;
        let entries = load_scan_list_with(list, a.allow_outside)?;
        for e in &entries {
            od.refuse_inside(&e.file, "a scan")
                .with_context(|| format!("{}:{}", list.display(), e.line))?;
        }
        let cfg2 = machine.map_config(det.config(), a.min_range.is_some(), a.max_range.is_some());
        if &cfg2 != det.config() {
            if !a.scans.is_empty() {
                bail!("give either positional scans or --scan-list, not both");
            }
            det = RoadwayMap::new(det.design(), det.grid().cell(), cfg2)
                .context("machine file settings")?;
        }
        listed = Some((list, machine, entries));
    }
    let total = a.scans.len() + listed.as_ref().map_or(0, |l| l.2.len());
    let resume = a
        .resume
        .as_ref()
        .map(|d| outputs::resume_map(od, d))
        .transpose()?;
    let mut saver = MapSaver::new(a, &det, od.path(), resume)?;
    saver.resume(&mut det, total)?;
    let pb = progress(a.scans.len(), "scans");
    for path in &a.scans {
        pb.set_message(path.display().to_string());
        // The format first: a device or an unknown file must not be hashed (or read).
        cutmap_io::detect_format(path)?;
        let fresh = saver.begin(path, None)?;
        if !fresh && points.is_none() {
            pb.inc(1);
            pb.println(format!("{}: already in the map", path.display()));
            continue;
        }
        // Read in chunks: a survey file larger than memory never has to be loaded
        // whole (with --no-scan-checks and a face rule other than auto the points go
        // straight into the map).
        let bar = ProgressBar::new(
            cutmap_io::point_count_hint(path)
                .ok()
                .flatten()
                .unwrap_or(0),
        );
        bar.set_style(
            ProgressStyle::with_template("  {msg} [{bar:30}] {pos}/{len} points")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(path.display().to_string());
        let mut pending = det.begin_roadway_scan(None);
        let read = cutmap_io::read_points_chunked_with_progress(
            path,
            1 << 20,
            &mut |chunk| {
                let c = match &mine_to_roadway {
                    Some(t) => t.apply_cloud(&Cloud::<Mine>::assume_frame(chunk.xyz)),
                    None => Cloud::<Roadway>::assume_frame(chunk.xyz),
                };
                if let Some(p) = points.as_mut() {
                    p.add_roadway(det.design(), c.as_slice());
                }
                if fresh {
                    det.add_points(&mut pending, &c);
                }
                Ok(())
            },
            &|n| bar.set_position(n),
        )?;
        bar.finish_and_clear();
        if read == 0 {
            bail!("{}: no points: expected at least one point", path.display());
        }
        pb.inc(1);
        if !fresh {
            pb.println(format!("{}: already in the map", path.display()));
            continue;
        }
        let s = det.finish_scan(pending);
        saver.save(&det)?;
        pb.println(format!(
            "{}: {} points, {} in the raster",
            path.display(),
            s.points,
            s.points_in_raster
        ));
        warn_scan(&pb, path, &s);
    }
    pb.finish_and_clear();
    if let Some((list, machine, entries)) = listed {
        let pb = progress(entries.len(), "scans");
        for e in &entries {
            pb.set_message(e.file.display().to_string());
            let pose_rec = [
                e.position_m[0],
                e.position_m[1],
                e.position_m[2],
                e.angles_deg[0],
                e.angles_deg[1],
                e.angles_deg[2],
            ];
            cutmap_io::detect_format(&e.file)
                .with_context(|| format!("{}:{}", list.display(), e.line))?;
            let fresh = saver
                .begin(&e.file, Some(pose_rec))
                .with_context(|| format!("{}:{}", list.display(), e.line))?;
            if !fresh && points.is_none() {
                pb.inc(1);
                pb.println(format!("{}: already in the map", e.file.display()));
                continue;
            }
            let table = cutmap_io::read_points(&e.file)
                .with_context(|| format!("{}:{}", list.display(), e.line))?;
            let pose = entry_pose(e, machine.pose_rotation);
            let cloud = Cloud::<Lidar>::assume_frame(table.xyz);
            if let Some(p) = points.as_mut() {
                p.add_lidar(
                    det.design(),
                    &cloud,
                    &machine.mount,
                    &pose,
                    &det.config().filter,
                );
            }
            pb.inc(1);
            if !fresh {
                pb.println(format!("{}: already in the map", e.file.display()));
                continue;
            }
            let s = det.add_lidar_scan(&cloud, &machine.mount, &pose);
            saver.save(&det)?;
            pb.println(format!(
                "{}: {} points, {} in the raster",
                e.file.display(),
                s.points,
                s.points_in_raster
            ));
            warn_scan(&pb, &e.file, &s);
        }
        pb.finish_and_clear();
        last_pose = entries.last().map(|e| entry_pose(e, machine.pose_rotation));
        machine_cfg = Some(machine);
    } else if let Some(p) = &a.machine {
        machine_cfg = Some(load_machine(p)?);
    }
    saver.finish(&det)?;
    Ok(Mapped {
        detector: det,
        machine: machine_cfg,
        last_pose,
        points,
    })
}

/// Says on stderr what is wrong with a scan: the faults that kept it out of the map, and
/// the warnings of one that was taken (most of it outside the raster or far from the
/// design, whatever its frame). The report lists both per scan.
fn warn_scan(pb: &ProgressBar, file: &Path, s: &cutmap_core::engine::ScanSummary) {
    for (what, list) in [("kept out of the map", &s.faults), ("warning", &s.warnings)] {
        for f in list {
            let text = match f {
                ScanFault::WrongRoadway { near_design_fraction, expected_at_least } => format!(
                    "{:.0} % of its points within the design band, expected at least {:.0} % (another roadway, or the wrong --frame?)",
                    100.0 * near_design_fraction,
                    100.0 * expected_at_least
                ),
                ScanFault::OutsideRaster { outside_fraction } => format!(
                    "{:.0} % of its points outside the raster (the wrong --frame, or another place?)",
                    100.0 * outside_fraction
                ),
                ScanFault::PoseJump { median_residual_m, limit_m } => format!(
                    "its surface lies {median_residual_m:.3} m from the map's (limit {limit_m} m): a pose jump"
                ),
                ScanFault::PartialScan { points, expected } => {
                    format!("{points} points, expected about {expected}: a partial scan")
                }
                ScanFault::Dust { near_fraction, range_m } => format!(
                    "{:.1} % of its returns within {range_m} m of the scanner: dust",
                    100.0 * near_fraction
                ),
            };
            pb.suspend(|| eprintln!("cutmap: {}: {what}: {text}", file.display()));
        }
    }
}

/// The map file of a run (`--out/map.cutmap`): saved after each scan, loaded by
/// `--resume`, matched scan by scan against the run's scans.
struct MapSaver {
    /// Where this run saves its map.
    path: PathBuf,
    /// Design file, as named (for messages).
    design_file: PathBuf,
    meta: MapMeta,
    /// Scans of the resumed map, in order.
    done: Vec<ScanRecord>,
    /// Scans of this run seen so far (done or mapped).
    seen: usize,
    /// The record of the scan being mapped.
    pending: Option<ScanRecord>,
    /// The map file `--resume` continues.
    resume: Option<PathBuf>,
    /// Scans in the map last saved.
    saved: usize,
}

impl MapSaver {
    fn new(
        a: &DetectArgs,
        det: &RoadwayMap,
        dir: &Path,
        resume: Option<PathBuf>,
    ) -> Result<MapSaver> {
        let design_bytes = std::fs::read(&a.design)
            .with_context(|| format!("cannot read {}", a.design.display()))?;
        let machine_hash = match (&a.scan_list, &a.machine) {
            (Some(_), Some(m)) => Some(mapfile::file_fingerprint(m)?.1),
            _ => None,
        };
        let frame = match a.frame {
            ScanFrame::Roadway => "roadway",
            ScanFrame::Mine => "mine",
        };
        let settings = mapfile::run_settings(det, frame, machine_hash);
        Ok(MapSaver {
            path: dir.join(mapfile::MAP_FILE_NAME),
            design_file: a.design.clone(),
            meta: MapMeta {
                identity: MapIdentity::new(&design_bytes, settings),
                scans: Vec::new(),
            },
            done: Vec::new(),
            seen: 0,
            pending: None,
            resume,
            saved: 0,
        })
    }

    /// With `--resume`, replaces `det` by the saved map (checked against this run's design
    /// and settings). `total`: the scans of this run.
    fn resume(&mut self, det: &mut RoadwayMap, total: usize) -> Result<()> {
        let Some(dir) = self.resume.clone() else {
            return Ok(());
        };
        let dir = &dir;
        let (loaded, meta) = mapfile::load_map(
            dir,
            det.design(),
            &self.design_file,
            det.grid().cell(),
            det.config(),
            &self.meta.identity,
        )?;
        // No scans at all: use the map as it was saved (plan --map).
        if meta.scans.len() > total && total > 0 {
            bail!(
                "{}: the map holds {} scans, this run gives only {total}; resume with the \
                 same scans (and more), in the same order",
                dir.display(),
                meta.scans.len()
            );
        }
        eprintln!(
            "resuming from {}: {} of {total} scans already in the map",
            dir.display(),
            meta.scans.len()
        );
        *det = loaded;
        if total == 0 {
            // The map as saved is this run's map (written again into the run's folder).
            self.meta.scans = meta.scans.clone();
        }
        self.done = meta.scans;
        Ok(())
    }

    /// The next scan of the run: `Ok(false)` if the resumed map already holds it (same
    /// path, size, content and pose), `Ok(true)` if it is to be mapped; an error if the
    /// run's scans diverge from the map's.
    fn begin(&mut self, file: &Path, pose: Option<[f64; 6]>) -> Result<bool> {
        let (size, hash) = mapfile::file_fingerprint(file)?;
        let path = std::fs::canonicalize(file)
            .unwrap_or_else(|_| file.to_path_buf())
            .display()
            .to_string();
        let rec = ScanRecord {
            path,
            size,
            hash,
            pose,
        };
        let n = self.seen;
        self.seen += 1;
        if let Some(d) = self.done.get(n) {
            if *d != rec {
                let what = if d.path != rec.path {
                    format!("file {} in the map, {} now", d.path, rec.path)
                } else if d.size != rec.size || d.hash != rec.hash {
                    format!(
                        "{} was {} bytes (hash {:016x}) when mapped, is {} bytes (hash {:016x}) now",
                        rec.path, d.size, d.hash, rec.size, rec.hash
                    )
                } else {
                    format!("pose {:?} in the map, {:?} now", d.pose, rec.pose)
                };
                bail!(
                    "cannot resume: scan {} of this run differs from scan {} of the map: {what}; \
                     resume with the same scans in the same order, or start a new map without --resume",
                    n + 1,
                    n + 1
                );
            }
            self.meta.scans.push(rec);
            return Ok(false);
        }
        self.pending = Some(rec);
        Ok(true)
    }

    /// The scan begun last is in `det`: saves the map with it.
    fn save(&mut self, det: &RoadwayMap) -> Result<()> {
        if let Some(r) = self.pending.take() {
            self.meta.scans.push(r);
        }
        mapfile::save_map(&self.path, det, &self.meta)
            .with_context(|| format!("cannot save the map {}", self.path.display()))?;
        self.saved = self.meta.scans.len();
        Ok(())
    }

    /// All scans are in: saves the map if the last save does not hold them all (a resumed
    /// run with no new scan).
    fn finish(&mut self, det: &RoadwayMap) -> Result<()> {
        if self.meta.scans.len() != self.saved {
            self.save(det)?;
        }
        Ok(())
    }
}

/// Writes report.json, sections.csv and cells.ply into `out`, and the pictures that
/// `pics` asks for (section_<chainage>.png, unrolled.png, view3d.png).
pub fn write_outputs(
    out: &Path,
    det: &RoadwayMap,
    report: &Report,
    pics: &Pictures<'_>,
    run_id: &RunId,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    cutmap_io::report::write_report_json(&out.join("report.json"), report, run_id)?;
    cutmap_io::report::write_sections_csv_stations(
        &out.join("sections.csv"),
        report,
        run_id,
        Some(&det.design().alignment),
    )?;
    cutmap_io::report::write_classified_cells_ply(&out.join("cells.ply"), &det.classified_cells())?;
    crate::report::write_detect_pictures(out, det, report, pics)?;
    Ok(())
}

/// Prints the headline numbers.
pub fn print_summary(r: &Report) {
    println!("points in            {:>12}", r.points_in);
    println!(
        "removed              non-finite {}, range {}, body {}, outside raster {}, isolated {}",
        r.removed.non_finite,
        r.removed.out_of_range,
        r.removed.body_mask,
        r.removed.outside_raster,
        r.removed.isolated
    );
    println!("points mapped        {:>12}", r.points_mapped);
    println!(
        "occupied cells       {:>12}   ({:.3} m cells)",
        r.occupied_cells, r.cell_size_m.along
    );
    println!("data reduction       {:>11.1} %", 100.0 * r.data_reduction);
    println!(
        "cells                under {}, over {}, within {}, not yet excavated {}  (rule: {:?}; {} disagree with the other rule)",
        r.cells.under, r.cells.over, r.cells.within, r.cells.not_excavated, r.rule, r.rule_disagreements
    );
    println!(
        "volume               under {:.3} m³ ({:.3} m³/m), over {:.3} m³ ({:.3} m³/m) over {:.1} m evaluated",
        r.volume_m3.under, r.volume_m3.under_per_m, r.volume_m3.over, r.volume_m3.over_per_m, r.evaluated_length_m
    );
    if let Some(f) = r.face_chainage_m {
        println!("working face         {f:.2} m");
    }
    for s in r.scans.iter().filter(|s| !s.faults.is_empty()) {
        println!(
            "scan {} {}: {:?}",
            s.index + 1,
            if s.merged {
                "suspect (kept)"
            } else {
                "REJECTED, kept out of the map"
            },
            s.faults
        );
    }
}

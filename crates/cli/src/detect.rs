//! `cutmap detect`: scans in, classified raster and reports out.

use std::path::Path;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use cutmap_core::classes::{ClassRule, ClassifiedCell};
use cutmap_core::design::Design;
use cutmap_core::engine::{Report, RoadwayMap, ScanFault, ScanSummary};
use cutmap_core::filter::{FaceRule, ScanFilter};
use cutmap_core::frames::{Body, Cloud, Lidar, Roadway, Transform};
use cutmap_core::raster::CellSize;
use cutmap_io::config::{load_design, DesignConfig, MachineConfig};
use cutmap_io::manifest::RunId;
use cutmap_io::outdir::OutDir;
use cutmap_pipeline::{build_map, Job, MapSettings, Observer, ScanList, Scans};

use cutmap_render::section::PointSample;

use crate::args::{DetectArgs, RuleArg, ScanFrame};
use crate::outputs;
use crate::report::Pictures;

/// The map settings the flags override.
pub fn settings_from_args(a: &DetectArgs, cfg: &DesignConfig) -> Result<MapSettings> {
    let mut s = MapSettings::default();
    if let Some(e) = a.cell {
        s.cell = Some(CellSize::cube(e).context("--cell")?);
    }
    s.min_hits = a.min_hits;
    if let Some(f) = &a.face {
        s.face = Some(match f.as_str() {
            "auto" => FaceRule::Auto,
            "none" => FaceRule::None,
            s => FaceRule::Given(s.parse().with_context(|| {
                format!("--face {s}: expected auto, none, or a chainage in metres")
            })?),
        });
    }
    s.face_setback_m = a.face_setback;
    s.section_step_m = a.section_step;
    s.rule = a.rule.map(|r| match r {
        RuleArg::Points => ClassRule::Points,
        RuleArg::Centre => ClassRule::Centre,
    });
    if let Some(v) = a.margin {
        s.margin_m = Some(v);
        crate::prepare::check_margin(&cfg.design, v)?;
    }
    s.min_range_m = a.min_range;
    s.no_scan_checks = a.no_scan_checks;
    s.max_range_m = a.max_range;
    Ok(s)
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
    let (report, cells) = m.detector.report_and_cells();
    let pics = Pictures {
        enabled: !a.no_pictures,
        points: m.points.as_ref(),
        caption: "",
        range_m: None,
    };
    let run_id = outputs::detect_run_id(od.path(), a)?;
    write_outputs(od.path(), &m.detector, &report, &cells, &pics, &run_id)?;
    outputs::commit(od, &run_id, "detect")?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_summary(&report);
        outln!("wrote {}", a.out.display());
    }
    Ok(report)
}

/// Loads the design and every scan into a map through the pipeline
/// (`cutmap_pipeline::run`). After each scan the map so far is saved to `map.cutmap` in
/// the run's staging folder `od` (published as `--out` at the end); with `--resume` the
/// run starts from a saved map and skips the scans already in it. Inputs inside `--out`
/// are refused.
pub fn build(a: &DetectArgs, od: &OutDir) -> Result<Mapped> {
    build_into(a, od, od.path())
}

/// [`build`], the map saved in `save_dir` (a folder inside the staging folder).
pub fn build_into(a: &DetectArgs, od: &OutDir, save_dir: &Path) -> Result<Mapped> {
    outputs::refuse_inputs_inside(od, a)?;
    let what = format!("reading and checking the design {}", a.design.display());
    let cfg = crate::prepare::announced(&what, || load_design(&a.design))?;
    let settings = settings_from_args(a, &cfg)?;
    let map = crate::prepare::announced("building the raster's section table", || {
        build_map(&cfg, &settings, None)
    })?;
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
    let list = match &a.scan_list {
        Some(list) => {
            let machine = a.machine.as_ref().context(
                "--scan-list needs --machine MACHINE.toml (lidar mounting and navigation)",
            )?;
            Some(ScanList::load(list, machine, a.allow_outside, od)?)
        }
        None => None,
    };
    let resume = a
        .resume
        .as_ref()
        .map(|d| outputs::resume_map(od, d))
        .transpose()?;
    let job = Job {
        design_file: a.design.clone(),
        settings,
        scans: Scans {
            files: a.scans.clone(),
            mine_to_roadway,
            list,
        },
        machine_file: a.machine.clone(),
        save_dir: save_dir.to_path_buf(),
        resume,
    };
    let mut shown = Shown {
        points: (!a.no_pictures)
            .then(|| PointSample::new(map.grid().cell().along, crate::report::POINTS_PER_SLICE)),
        scans: None,
        points_bar: None,
    };
    let m = cutmap_pipeline::run(job, map, &mut shown)?;
    Ok(Mapped {
        detector: m.map,
        machine: m.machine,
        last_pose: m.last_pose,
        points: shown.points,
    })
}

/// What the user sees of a run: a bar of scans, a bar of points per file, a line per
/// scan and its faults and warnings on stderr; and the sample of points for the
/// pictures.
struct Shown {
    points: Option<PointSample>,
    scans: Option<ProgressBar>,
    points_bar: Option<ProgressBar>,
}

impl Shown {
    fn println(&self, line: String) {
        match &self.scans {
            Some(pb) => pb.println(line),
            None => outln!("{line}"),
        }
    }
}

impl Observer for Shown {
    fn wants_points(&self) -> bool {
        self.points.is_some()
    }

    fn group_begins(&mut self, n: usize) {
        self.scans = Some(progress(n, "scans"));
    }

    fn group_ends(&mut self) {
        if let Some(pb) = self.scans.take() {
            pb.finish_and_clear();
        }
    }

    fn scan_begins(&mut self, file: &Path, points_hint: u64) {
        if let Some(pb) = &self.scans {
            pb.set_message(file.display().to_string());
        }
        let bar = ProgressBar::new(points_hint);
        bar.set_style(
            ProgressStyle::with_template("  {msg} [{bar:30}] {pos}/{len} points")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(file.display().to_string());
        self.points_bar = Some(bar);
    }

    fn points_read(&mut self, n: u64) {
        if let Some(b) = &self.points_bar {
            b.set_position(n);
        }
    }

    fn scan_read(&mut self, _file: &Path) {
        if let Some(b) = self.points_bar.take() {
            b.finish_and_clear();
        }
        if let Some(pb) = &self.scans {
            pb.inc(1);
        }
    }

    fn roadway_points(&mut self, design: &Design, points: &[[f64; 3]]) {
        if let Some(p) = self.points.as_mut() {
            p.add_roadway(design, points);
        }
    }

    fn lidar_points(
        &mut self,
        design: &Design,
        cloud: &Cloud<Lidar>,
        mount: &Transform<Lidar, Body>,
        pose: &Transform<Body, Roadway>,
        filter: &ScanFilter,
    ) {
        if let Some(p) = self.points.as_mut() {
            p.add_lidar(design, cloud, mount, pose, filter);
        }
    }

    fn already_in_map(&mut self, file: &Path) {
        self.println(format!("{}: already in the map", file.display()));
    }

    fn mapped(&mut self, file: &Path, s: &ScanSummary) {
        self.println(format!(
            "{}: {} points, {} in the raster",
            file.display(),
            s.points,
            s.points_in_raster
        ));
        let pb = self.scans.clone().unwrap_or_else(ProgressBar::hidden);
        warn_scan(&pb, file, s);
    }
}

/// Says on stderr what is wrong with a scan: the faults that kept it out of the map, and
/// the warnings of one that was taken (most of it outside the raster or far from the
/// design, whatever its frame). The report lists both per scan.
fn warn_scan(pb: &ProgressBar, file: &Path, s: &ScanSummary) {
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

/// Writes report.json, sections.csv and cells.ply into `out`, and the pictures that
/// `pics` asks for (section_<chainage>.png, unrolled.png, view3d.png).
pub fn write_outputs(
    out: &Path,
    det: &RoadwayMap,
    report: &Report,
    cells: &[ClassifiedCell],
    pics: &Pictures<'_>,
    run_id: &RunId,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    cutmap_io::report::write_report_json(&out.join("report.json"), report, run_id)?;
    cutmap_io::report::write_sections_csv(&out.join("sections.csv"), report, run_id)?;
    cutmap_io::report::write_classified_cells_ply(&out.join("cells.ply"), cells)?;
    crate::report::write_detect_pictures(out, det, report, cells, pics)?;
    Ok(())
}

/// Prints the headline numbers.
pub fn print_summary(r: &Report) {
    outln!("points in            {:>12}", r.points_in);
    outln!(
        "removed              non-finite {}, range {}, body {}, body's shadow {}, outside raster {}, isolated {}",
        r.removed.non_finite,
        r.removed.out_of_range,
        r.removed.body_mask,
        r.removed.body_shadow,
        r.removed.outside_raster,
        r.removed.isolated
    );
    outln!("points mapped        {:>12}", r.points_mapped);
    outln!(
        "occupied cells       {:>12}   ({:.3} m cells)",
        r.occupied_cells,
        r.cell_size_m.along
    );
    outln!("data reduction       {:>11.1} %", 100.0 * r.data_reduction);
    outln!(
        "cells                under {}, over {}, within {}, not yet excavated {}  (rule: {:?}; {} disagree with the other rule)",
        r.cells.under, r.cells.over, r.cells.within, r.cells.not_excavated, r.rule, r.rule_disagreements
    );
    outln!(
        "volume               under {:.3} m³ ({:.3} m³/m), over {:.3} m³ ({:.3} m³/m) over {:.1} m evaluated",
        r.volume_m3.under, r.volume_m3.under_per_m, r.volume_m3.over, r.volume_m3.over_per_m, r.evaluated_length_m
    );
    if let Some(f) = r.face_chainage_m {
        outln!("working face         {f:.2} m");
    }
    for s in r.scans.iter().filter(|s| !s.faults.is_empty()) {
        outln!(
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

//! `cutmap detect`: scans in, classified raster and reports out.

use std::path::Path;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use cutmap_core::detect::{ClassRule, Detector, FaceRule, Report};
use cutmap_core::frames::{Body, Cloud, Lidar, Mine, Roadway, Transform};
use cutmap_core::raster::CellSize;
use cutmap_io::config::{
    entry_pose, load_design, load_machine, load_scan_list, DesignConfig, MachineConfig,
};

use cutmap_render::section::PointSample;

use crate::args::{DetectArgs, RuleArg, ScanFrame};
use crate::report::Pictures;

/// Builds the detector from the design file and the flags that override it.
pub fn detector_from_args(a: &DetectArgs, cfg: &DesignConfig) -> Result<Detector> {
    let mut detect = cfg.detect.clone();
    let mut cell = cfg.cell;
    if let Some(e) = a.cell {
        cell = CellSize::cube(e).context("--cell")?;
    }
    if let Some(n) = a.min_hits {
        detect.min_hits = n;
    }
    if let Some(f) = &a.face {
        detect.face = match f.as_str() {
            "auto" => FaceRule::Auto,
            "none" => FaceRule::None,
            s => FaceRule::Given(s.parse().with_context(|| {
                format!("--face {s}: expected auto, none, or a chainage in metres")
            })?),
        };
    }
    if let Some(v) = a.face_setback {
        detect.face_setback_m = v;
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
    }
    if let Some(v) = a.min_range {
        detect.min_range_m = v;
    }
    if let Some(v) = a.max_range {
        detect.max_range_m = v;
    }
    Detector::new(&cfg.design, cell, detect).context("invalid detection settings")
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
    /// The detector holding the map.
    pub detector: Detector,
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
    let m = build(a)?;
    let report = m.detector.report();
    let pics = Pictures {
        enabled: !a.no_pictures,
        points: m.points.as_ref(),
        caption: "",
    };
    write_outputs(&a.out, &m.detector, &report, &pics)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_summary(&report);
        println!("wrote {}", a.out.display());
    }
    Ok(report)
}

/// Loads the design and every scan into a detector.
pub fn build(a: &DetectArgs) -> Result<Mapped> {
    let cfg = load_design(&a.design)?;
    let mut last_pose = None;
    let mut machine_cfg = None;
    let mut det = detector_from_args(a, &cfg)?;
    let mut points = (!a.no_pictures)
        .then(|| PointSample::new(det.grid().cell().along, crate::report::POINTS_PER_SLICE));
    if a.scans.is_empty() && a.scan_list.is_none() {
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
    let total = a.scans.len();
    let pb = progress(total, "scans");
    for path in &a.scans {
        pb.set_message(path.display().to_string());
        let table = cutmap_io::read_points(path)?;
        let s = match &mine_to_roadway {
            Some(t) => {
                let c = t.apply_cloud(&Cloud::<Mine>::assume_frame(table.xyz));
                if let Some(p) = points.as_mut() {
                    p.add_roadway(det.design(), c.as_slice());
                }
                det.add_roadway_scan(&c, None)
            }
            None => {
                let c = Cloud::<Roadway>::assume_frame(table.xyz);
                if let Some(p) = points.as_mut() {
                    p.add_roadway(det.design(), c.as_slice());
                }
                det.add_roadway_scan(&c, None)
            }
        };
        pb.inc(1);
        pb.println(format!(
            "{}: {} points, {} in the raster",
            path.display(),
            s.points,
            s.points_in_raster
        ));
    }
    pb.finish_and_clear();
    if let Some(list) = &a.scan_list {
        let machine_path = a
            .machine
            .as_ref()
            .context("--scan-list needs --machine MACHINE.toml (lidar mounting and navigation)")?;
        let machine = load_machine(machine_path)?;
        let entries = load_scan_list(list)?;
        let mut cfg2 = det.config().clone();
        if let Some(v) = machine.range_m.0 {
            if a.min_range.is_none() {
                cfg2.min_range_m = v;
            }
        }
        if let Some(v) = machine.range_m.1 {
            if a.max_range.is_none() {
                cfg2.max_range_m = v;
            }
        }
        cfg2.body_mask = machine.body_mask.clone();
        if &cfg2 != det.config() {
            det = Detector::new(det.design(), det.grid().cell(), cfg2)
                .context("machine file settings")?;
            // Positional scans, if any, were already in: re-run is cheaper than merging.
            if !a.scans.is_empty() {
                bail!("give either positional scans or --scan-list, not both");
            }
        }
        let pb = progress(entries.len(), "scans");
        for e in &entries {
            pb.set_message(e.file.display().to_string());
            let table = cutmap_io::read_points(&e.file)
                .with_context(|| format!("{}:{}", list.display(), e.line))?;
            let pose = entry_pose(e, machine.pose_rotation);
            let cloud = Cloud::<Lidar>::assume_frame(table.xyz);
            if let Some(p) = points.as_mut() {
                p.add_lidar(det.design(), &cloud, &machine.mount, &pose, det.config());
            }
            let s = det.add_lidar_scan(&cloud, &machine.mount, &pose);
            pb.inc(1);
            pb.println(format!(
                "{}: {} points, {} in the raster",
                e.file.display(),
                s.points,
                s.points_in_raster
            ));
        }
        pb.finish_and_clear();
        last_pose = entries.last().map(|e| entry_pose(e, machine.pose_rotation));
        machine_cfg = Some(machine);
    } else if let Some(p) = &a.machine {
        machine_cfg = Some(load_machine(p)?);
    }
    Ok(Mapped {
        detector: det,
        machine: machine_cfg,
        last_pose,
        points,
    })
}

/// Writes report.json, sections.csv and cells.ply into `out`, and the pictures that
/// `pics` asks for (section_<chainage>.png, unrolled.png, view3d.png).
pub fn write_outputs(
    out: &Path,
    det: &Detector,
    report: &Report,
    pics: &Pictures<'_>,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    cutmap_io::report::write_report_json(&out.join("report.json"), report)?;
    cutmap_io::report::write_sections_csv(&out.join("sections.csv"), report)?;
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
            if s.merged { "suspect (kept)" } else { "REJECTED, kept out of the map" },
            s.faults
        );
    }
}

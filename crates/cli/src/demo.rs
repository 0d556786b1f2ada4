//! `cutmap demo`: the paper's experiment (SPEC §6) in the digital twin.
//!
//! Three scans from three advances are superposed in the 10 cm raster (and, for
//! comparison, a 5 cm one); the under-excavated cells are planned into commands from the
//! stations `plan --stations auto` would choose (its code), the twin cuts along them with
//! the machine's *true* pose (the plan only knew the measured one), and the roadway is
//! scanned again from the same stops into the same global map, where free-space clearing
//! empties the cells whose rock is gone. Rounds repeat until the map shows no
//! under-excavation or no station can reach what is left (`cutmap_sim::closed_loop`).
//!
//! The figures come on four bases, each named in the print and in `summary.json`
//! (`demo_summary.rs`, docs/demo.md): the paper's (each raw scan alone, `paper_basis.rs`),
//! the superposed, filtered map's, the plans' (measured frame) and the twin's truth
//! (`cutmap_sim::truth`).

use std::time::Instant;

use anyhow::{Context, Result};

use cutmap_core::engine::RoadwayMap;
use cutmap_core::plan::{MachineModel, PlanConfig};
use cutmap_core::raster::CellSize;
use cutmap_sim::closed_loop::close_loop;
use cutmap_sim::{Scenario, SimScan};

use cutmap_io::manifest::RunIdHasher;

use crate::args::DemoArgs;
use crate::demo_summary::{
    paper, CellsRow, Compensation, PaperBasis, ScanRow, Stage, Summary, Superposed,
    COMPENSATION_BASIS, SUPERPOSED_BASIS,
};
use crate::detect::write_outputs;
use crate::paper_basis::{count_scan, raster_spec, PaperScan, PAPER_BASIS};
use crate::plan::write_stations_plan;
use crate::report::Pictures;
use cutmap_render::commands::TimeMark;
use cutmap_render::section::PointSample;
use cutmap_render::unrolled::colour_range;

/// The first scan's points as the paper basis counted them, in the output folder.
pub const PAPER_SCAN_FILE: &str = "paper_basis_scan1.ply";

fn map(scenario: &Scenario, scans: &[SimScan], cell: f64) -> Result<RoadwayMap> {
    let mut det = RoadwayMap::new(
        &scenario.design,
        CellSize::cube(cell)?,
        scenario.detect_config(),
    )?;
    for s in scans {
        det.add_lidar_scan(&s.cloud, &scenario.machine.mount, &s.measured_pose);
    }
    Ok(det)
}

/// Every scan on the paper's basis (see `paper_basis.rs`); the first scan's points, as
/// counted, go to [`PAPER_SCAN_FILE`] in `out` for the independent count of CI.
fn paper_scans(
    scenario: &Scenario,
    scans: &[SimScan],
    out: &std::path::Path,
) -> Result<Vec<PaperScan>> {
    let mut rows = Vec::with_capacity(scans.len());
    for (k, s) in scans.iter().enumerate() {
        let to_roadway = scenario.machine.mount.then(&s.measured_pose);
        let cloud = to_roadway.apply_cloud(&s.cloud);
        if k == 0 {
            cutmap_io::write_points_ply(&out.join(PAPER_SCAN_FILE), cloud.as_slice())?;
        }
        rows.push(count_scan(&scenario.design, k, &cloud)?);
    }
    Ok(rows)
}

/// Runs `cutmap demo`.
pub fn run(a: &DemoArgs) -> Result<()> {
    let t0 = Instant::now();
    let scenario = Scenario::paper_rig().context("built-in scenario")?;
    let machine = MachineModel::ebz_class_example();
    let mut run = scenario.run()?;
    // Everything goes into the run's staging folder, published as --out at the end.
    let od = crate::outputs::begin(&a.out)?;
    let out = od.path();
    let mut id = RunIdHasher::new("demo");
    id.part("max_rounds", &(a.max_rounds as u64).to_le_bytes());
    id.part("pictures", &[u8::from(!a.no_pictures)]);
    let run_id = id.finish();

    let det10 = map(&scenario, &run.scans, 0.10)?;
    let det5 = map(&scenario, &run.scans, 0.05)?;
    let (r10, cells10) = det10.report_and_cells();
    let (r5, cells5) = det5.report_and_cells();
    // Scanned points for the cross-section pictures, as the detector sees them.
    let sample = |scans: &[SimScan]| -> Option<PointSample> {
        (!a.no_pictures).then(|| {
            let cfg = scenario.detect_config();
            let mut p = PointSample::new(0.10, crate::report::POINTS_PER_SLICE);
            for s in scans {
                p.add_lidar(
                    &scenario.design,
                    &s.cloud,
                    &scenario.machine.mount,
                    &s.measured_pose,
                    &cfg.filter,
                );
            }
            p
        })
    };
    let before_points = sample(&run.scans);
    let mut after_points = before_points.clone();
    // The map before, kept to be drawn after the loop on the after map's colour scale.
    let before_map = det10.clone();
    write_outputs(
        &out.join("before_5cm"),
        &det5,
        &r5,
        &cells5,
        &Pictures::off(),
        &run_id,
    )?;

    outln!("cutmap demo — the paper's experiment in the digital twin (SPEC §6)");
    outln!(
        "roadway: {:?}, face at {:.1} m; scanner: two-axis, 0.02° steps",
        scenario.design.section.shape(),
        scenario.as_built.face_chainage_m
    );
    outln!();
    let scans: Vec<ScanRow> = run
        .scans
        .iter()
        .zip(&run.poses)
        .map(|(s, p)| ScanRow {
            index: p.index,
            chainage_m: p.chainage_m,
            points: s.cloud.len() as u64,
            scan_time_s: s.duration_s,
        })
        .collect();
    let total: u64 = scans.iter().map(|s| s.points).sum();
    let paper_rows = paper_scans(&scenario, &run.scans, out)?;
    crate::demo_summary::print_paper_basis(&scans, &paper_rows);
    crate::demo_summary::print_superposed(total, &r10, &r5);

    // Compensation rounds: plan, cut with the true pose, re-scan into the same global
    // map (free-space clearing empties what was cut), until nothing is left. The twin's
    // true surface before, to measure what the cutting really did.
    let truth_before = run.as_built.clone();
    let mut current = det10;
    let res = close_loop(
        &scenario,
        &mut run,
        &mut current,
        &machine,
        &PlanConfig::default(),
        a.max_rounds,
    )
    .context("compensation loop")?;
    crate::demo_summary::print_rounds(&res.rounds);
    if let Some(p) = &res.last_plan {
        write_stations_plan(&out.join("last_round"), p, &run_id)?;
    }
    let all_commands = res.commands;
    let trams = res.trams;
    let rounds = res.rounds;
    let time: f64 = rounds.iter().map(|r| r.time_s).sum();
    let rescan_time: Option<f64> = rounds
        .iter()
        .map(|r| r.scan_time_s)
        .try_fold(0.0, |a, t| t.map(|t| a + t));
    let min_clearance = rounds
        .iter()
        .map(|r| r.min_clearance_m)
        .fold(f64::INFINITY, f64::min);
    if !a.no_pictures {
        // Fresh looks from the stops (own noise and pose readings), as the loop's.
        let rescans: Vec<SimScan> = (0..run.poses.len())
            .map(|k| run.rescan(&scenario, k))
            .collect::<Result<_, _>>()?;
        after_points = sample(&rescans);
    }
    let (after, after_cells) = current.report_and_cells();
    // Before and after on one colour scale: the wider of the two maps' own.
    let design = &scenario.design;
    let range =
        colour_range(design, &before_map.columns()).max(colour_range(design, &current.columns()));
    let pics_before = Pictures {
        enabled: !a.no_pictures,
        points: before_points.as_ref(),
        caption: "before compensation",
        range_m: Some(range),
    };
    write_outputs(
        &out.join("before"),
        &before_map,
        &r10,
        &cells10,
        &pics_before,
        &run_id,
    )?;
    let pics_after = Pictures {
        enabled: !a.no_pictures,
        points: after_points.as_ref(),
        caption: "after compensation",
        range_m: Some(range),
    };
    write_outputs(
        &out.join("after"),
        &current,
        &after,
        &after_cells,
        &pics_after,
        &run_id,
    )?;
    cutmap_io::report::write_json(&out.join("commands.json"), &all_commands)?;
    outln!();
    outln!(
        "map before compensation (superposed, 10 cm): under {}, over {} cells",
        r10.cells.under,
        r10.cells.over
    );
    outln!(
        "map after compensation  (superposed, 10 cm): under {}, over {} cells  ({} commands, {:.0} s of plans)",
        after.cells.under,
        after.cells.over,
        all_commands.len(),
        time
    );
    if let Some(t) = rescan_time {
        outln!(
            "loop time: {:.0} s of plans + {:.0} s of re-scans = {:.0} s ({:.1} h)",
            time,
            t,
            time + t,
            (time + t) / 3600.0
        );
    }
    let truth = cutmap_sim::truth::compare(&truth_before, &run.as_built)?;
    crate::demo_summary::print_truth(&truth);
    let refused = rounds.iter().map(|r| r.refused).sum();
    let summary = Summary {
        scans,
        paper: paper(),
        paper_basis: PaperBasis {
            basis: PAPER_BASIS,
            raster: raster_spec(&scenario.design)?,
            scan_file: PAPER_SCAN_FILE.into(),
            scans: paper_rows,
        },
        superposed: Superposed {
            basis: SUPERPOSED_BASIS,
            points_total: total,
            cells_10cm: CellsRow::of(&r10),
            cells_5cm: CellsRow::of(&r5),
            before: Stage::of(&r10),
            after: Stage::of(&after),
        },
        compensation: Compensation {
            basis: COMPENSATION_BASIS,
            commands: all_commands.len(),
            commands_refused: refused,
            rounds,
            cutting_time_s: time,
            rescan_time_s: rescan_time,
            loop_time_s: time + rescan_time.unwrap_or(0.0),
            min_clearance_m: if min_clearance.is_finite() {
                min_clearance
            } else {
                0.0
            },
        },
        truth,
    };
    cutmap_io::report::write_json_with_run_id(&out.join("summary.json"), &run_id, &summary)?;
    if !a.no_pictures {
        let marks: Vec<TimeMark> = trams
            .iter()
            .map(|t| TimeMark {
                start_s: t.start_s,
                end_s: t.end_s,
                label: format!("round {}: tram → {:.2} m", t.round, t.to_chainage_m),
            })
            .collect();
        crate::report::write_commands_picture(
            out,
            &all_commands,
            &marks,
            "all compensation rounds",
        )?;
        let name = od
            .out()
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        crate::report_folder::write_html(out, &name, &od.manifest(&run_id, "demo")?)?;
    }
    crate::outputs::commit(od, &run_id, "demo")?;
    if !a.no_pictures {
        outln!("report: {}", a.out.join("report.html").display());
    }
    outln!(
        "wrote {} ({:.1} s)",
        a.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

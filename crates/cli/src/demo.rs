//! `cutmap demo`: the paper's experiment (SPEC §6) in the digital twin.
//!
//! Three scans from three advances are superposed in the 10 cm raster (and, for
//! comparison, a 5 cm one); the under-excavated cells are planned into commands from the
//! best machine position, the twin cuts along them with the machine's *true* pose (the
//! plan only knew the measured one), and the roadway is scanned again from the same
//! stations. Rounds repeat until a re-scan shows no under-excavation or no position can
//! reach what is left. The re-scan map is built afresh from the re-scans.

use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;

use cutmap_core::detect::{CellClass, ClassCounts, Detector, Report};
use cutmap_core::kinematics::{forward, JointState};
use cutmap_core::plan::{check_command_safety, plan, Command, MachineModel, PlanConfig};
use cutmap_core::raster::CellSize;
use cutmap_sim::{Advance, AsBuilt, PoseSample, Scenario, SimScan};

use crate::args::DemoArgs;
use crate::detect::write_outputs;
use crate::plan::write_plan;

/// The paper's figures (SPEC §6).
const PAPER_POINTS_PER_SCAN: u64 = 46_104;
const PAPER_CELLS_10CM: u64 = 7_040;
const PAPER_REDUCTION: f64 = 0.847;

#[derive(Serialize)]
struct ScanRow {
    index: usize,
    chainage_m: f64,
    points: u64,
}

#[derive(Serialize)]
struct CellsRow {
    cell_m: f64,
    occupied: u64,
    points_mapped: u64,
    data_reduction: f64,
    cells: ClassCounts,
}

#[derive(Serialize)]
struct Stage {
    cells: ClassCounts,
    volume_m3_under: f64,
    volume_m3_over: f64,
}

#[derive(Serialize)]
struct RoundRow {
    round: usize,
    machine_chainage_m: f64,
    commands: usize,
    unreachable: usize,
    time_s: f64,
    under_before: u64,
    under_after: u64,
}

#[derive(Serialize)]
struct Summary {
    scans: Vec<ScanRow>,
    points_total: u64,
    paper: serde_json::Value,
    cells_10cm: CellsRow,
    cells_5cm: CellsRow,
    before: Stage,
    after: Stage,
    commands: usize,
    rounds: Vec<RoundRow>,
    cutting_time_s: f64,
    min_clearance_m: f64,
}

fn map(scenario: &Scenario, scans: &[SimScan], cell: f64) -> Result<Detector> {
    let mut det = Detector::new(
        &scenario.design,
        CellSize::cube(cell)?,
        scenario.detect_config(),
    )?;
    for s in scans {
        det.add_lidar_scan(&s.cloud, &scenario.machine.mount, &s.measured_pose);
    }
    Ok(det)
}

fn cells_row(r: &Report) -> CellsRow {
    CellsRow {
        cell_m: r.cell_size_m.along,
        occupied: r.occupied_cells,
        points_mapped: r.points_mapped,
        data_reduction: r.data_reduction,
        cells: r.cells,
    }
}

fn stage(r: &Report) -> Stage {
    Stage {
        cells: r.cells,
        volume_m3_under: r.volume_m3.under,
        volume_m3_over: r.volume_m3.over,
    }
}

/// Runs the commands on the twin: the head ball sweeps every move, interpolated in joint
/// space as the controller drives it, placed with the machine's true pose.
fn cut(
    as_built: &mut AsBuilt,
    machine: &MachineModel,
    pose: &PoseSample,
    commands: &[Command],
) -> Result<()> {
    let g = &machine.geometry;
    let head = |q: &JointState| {
        pose.true_pose
            .apply(cutmap_core::frames::Point::from_array(forward(g, q)))
    };
    let mut prev: Option<JointState> = None;
    for c in commands {
        let q = JointState::new(c.theta1_rad, c.theta2_rad, c.d_m);
        match prev {
            None => {
                as_built.cut_ball(head(&q), g.head_radius)?;
            }
            Some(p) => {
                let reach = g.a2 + g.a34 + machine.limits.d.1;
                let travel = reach * ((q.theta1 - p.theta1).abs() + (q.theta2 - p.theta2).abs())
                    + (q.d - p.d).abs();
                let n = (travel / 0.02).ceil().max(1.0) as usize;
                let mut last = head(&p);
                for k in 1..=n {
                    let t = k as f64 / n as f64;
                    let qi = JointState::new(
                        p.theta1 + t * (q.theta1 - p.theta1),
                        p.theta2 + t * (q.theta2 - p.theta2),
                        p.d + t * (q.d - p.d),
                    );
                    let next = head(&qi);
                    as_built.cut_sweep(last, next, g.head_radius)?;
                    last = next;
                }
            }
        }
        prev = Some(q);
    }
    Ok(())
}

/// Runs `cutmap demo`.
pub fn run(a: &DemoArgs) -> Result<()> {
    let t0 = Instant::now();
    let scenario = Scenario::paper_rig().context("built-in scenario")?;
    let machine = MachineModel::ebz_class_example();
    let mut run = scenario.run()?;
    let out = &a.out;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;

    let det10 = map(&scenario, &run.scans, 0.10)?;
    let det5 = map(&scenario, &run.scans, 0.05)?;
    let r10 = det10.report();
    let r5 = det5.report();
    write_outputs(&out.join("before"), &det10, &r10)?;
    write_outputs(&out.join("before_5cm"), &det5, &r5)?;

    println!("cutmap demo — the paper's experiment in the digital twin (SPEC §6)");
    println!(
        "roadway: {:?}, face at {:.1} m; scanner: two-axis, 0.02° steps",
        scenario.design.section.shape(),
        scenario.as_built.face_chainage_m
    );
    println!();
    println!("{:<28}{:>12}{:>12}", "", "cutmap", "paper");
    let scans: Vec<ScanRow> = run
        .scans
        .iter()
        .zip(&run.poses)
        .map(|(s, p)| ScanRow {
            index: p.index,
            chainage_m: p.chainage_m,
            points: s.cloud.len() as u64,
        })
        .collect();
    for s in &scans {
        println!(
            "{:<28}{:>12}{:>12}",
            format!("scan {} points (at {:.1} m)", s.index + 1, s.chainage_m),
            s.points,
            PAPER_POINTS_PER_SCAN
        );
    }
    let total: u64 = scans.iter().map(|s| s.points).sum();
    println!("{:<28}{:>12}", "points total", total);
    for (r, paper) in [(&r10, Some(PAPER_CELLS_10CM)), (&r5, None)] {
        let cm = (r.cell_size_m.along * 100.0).round();
        println!(
            "{:<28}{:>12}{:>12}",
            format!("points mapped ({cm} cm)"),
            r.points_mapped,
            ""
        );
        println!(
            "{:<28}{:>12}{:>12}",
            format!("occupied cells ({cm} cm)"),
            r.occupied_cells,
            paper.map(|p| p.to_string()).unwrap_or_default()
        );
        println!(
            "{:<28}{:>11.1}%{:>12}",
            format!("data reduction ({cm} cm)"),
            100.0 * r.data_reduction,
            if paper.is_some() {
                format!("{:.1}%", 100.0 * PAPER_REDUCTION)
            } else {
                String::new()
            }
        );
        println!(
            "{:<28}under {}, over {}, within {}, face {}",
            format!("cells ({cm} cm)"),
            r.cells.under,
            r.cells.over,
            r.cells.within,
            r.cells.not_excavated
        );
    }
    println!(
        "removed by filters (10 cm): body {}, range {}, outside raster {}, isolated {}",
        r10.removed.body_mask,
        r10.removed.out_of_range,
        r10.removed.outside_raster,
        r10.removed.isolated
    );

    // Compensation rounds.
    let face = scenario.as_built.face_chainage_m;
    let candidates = Advance {
        start_chainage_m: 2.0,
        step_m: 0.5,
        scans: ((face - 4.5 - 2.0) / 0.5).floor().max(1.0) as usize,
        ..scenario.advance.clone()
    }
    .poses(&scenario.design)?;
    let config = PlanConfig::default();
    let mut all_commands: Vec<Command> = Vec::new();
    let mut rounds = Vec::new();
    let mut current = det10;
    let mut min_clearance = f64::INFINITY;
    let mut time = 0.0;
    for round in 0..a.max_rounds {
        let cells = current.classified_cells();
        let under_before = cells.iter().filter(|c| c.class == CellClass::Under).count() as u64;
        if under_before == 0 {
            break;
        }
        let mut best: Option<(usize, cutmap_core::plan::Plan)> = None;
        for (k, pose) in candidates.iter().enumerate() {
            let p = plan(
                &scenario.design,
                &cells,
                &machine,
                &pose.measured_pose,
                Some(face),
                &config,
            )?;
            if best
                .as_ref()
                .is_none_or(|(_, b)| p.commands.len() > b.commands.len())
            {
                best = Some((k, p));
            }
        }
        let Some((k, p)) = best else { break };
        if p.commands.is_empty() {
            println!(
                "round {}: no machine position reaches the {} under-excavated cells left",
                round + 1,
                under_before
            );
            break;
        }
        let pose = &candidates[k];
        let checks = check_command_safety(
            &scenario.design,
            &machine,
            &pose.measured_pose,
            &p.commands,
            Some(face),
        )
        .context("independent safety re-check")?;
        min_clearance = min_clearance.min(checks.min_clearance_m);
        cut(&mut run.as_built, &machine, pose, &p.commands)?;
        write_plan(&out.join(format!("round{}", round + 1)), &p)?;
        let rescans: Vec<SimScan> = run
            .poses
            .iter()
            .map(|s| scenario.scan(&run.as_built, s))
            .collect::<Result<_, _>>()?;
        current = map(&scenario, &rescans, 0.10)?;
        let under_after = current
            .classified_cells()
            .iter()
            .filter(|c| c.class == CellClass::Under)
            .count() as u64;
        println!(
            "round {}: machine at {:.1} m, {} commands ({} unreachable from there), {:.0} s of cutting; under-excavated cells {} → {}",
            round + 1,
            pose.chainage_m,
            p.commands.len(),
            p.unreachable.len(),
            p.total_time_s,
            under_before,
            under_after
        );
        rounds.push(RoundRow {
            round: round + 1,
            machine_chainage_m: pose.chainage_m,
            commands: p.commands.len(),
            unreachable: p.unreachable.len(),
            time_s: p.total_time_s,
            under_before,
            under_after,
        });
        for mut c in p.commands {
            c.time_s += time;
            c.index = all_commands.len();
            all_commands.push(c);
        }
        time += p.total_time_s;
    }
    let after = current.report();
    write_outputs(&out.join("after"), &current, &after)?;
    cutmap_io::report::write_json(&out.join("commands.json"), &all_commands)?;
    println!();
    println!(
        "before compensation (10 cm): under {}, over {}",
        r10.cells.under, r10.cells.over
    );
    println!(
        "after compensation  (10 cm): under {}, over {}  ({} commands, {:.0} s of cutting)",
        after.cells.under,
        after.cells.over,
        all_commands.len(),
        time
    );
    let summary = Summary {
        scans,
        points_total: total,
        paper: serde_json::json!({
            "points_per_scan": PAPER_POINTS_PER_SCAN,
            "cells_10cm": PAPER_CELLS_10CM,
            "data_reduction": PAPER_REDUCTION,
        }),
        cells_10cm: cells_row(&r10),
        cells_5cm: cells_row(&r5),
        before: stage(&r10),
        after: stage(&after),
        commands: all_commands.len(),
        rounds,
        cutting_time_s: time,
        min_clearance_m: if min_clearance.is_finite() {
            min_clearance
        } else {
            0.0
        },
    };
    cutmap_io::report::write_json(&out.join("summary.json"), &summary)?;
    println!(
        "wrote {} ({:.1} s)",
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

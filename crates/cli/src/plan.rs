//! `cutmap plan`: under-excavated cells in, safe cutting commands out.

use anyhow::{bail, Context, Result};

use cutmap_core::frames::{Body, Roadway, RotationConvention, Transform};
use cutmap_core::kinematics::{CylinderStrokes, JointState};
use cutmap_core::plan::{
    check_command_safety_from, check_stations_safety, choose_stations, plan, plan_stations,
    Command, MachineModel, Plan, PlanConfig, PlanTargets, SafetyChecks, StationConfig,
    StationsPlan,
};
use cutmap_render::commands::TimeMark;

use cutmap_io::manifest::RunId;

use crate::args::PlanArgs;
use crate::detect::{build, print_summary, write_outputs};

/// The boom's state from --boom-joints or --boom-strokes, if given: strokes through the
/// cylinders' geometry to joints (the planner checks the state against the limits).
fn boom_state(a: &PlanArgs, machine: &MachineModel) -> Result<Option<JointState>> {
    let numbers = |flag: &str, s: &str, n: usize, what: &str| -> Result<Vec<f64>> {
        let v: Vec<f64> = s
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .ok()
            .filter(|v: &Vec<f64>| v.len() == n && v.iter().all(|x| x.is_finite()))
            .with_context(|| format!("{flag} {s:?}: expected {n} finite numbers, {what}"))?;
        Ok(v)
    };
    if let Some(s) = &a.boom_joints {
        let v = numbers("--boom-joints", s, 3, "theta1_deg,theta2_deg,d_m")?;
        return Ok(Some(JointState::new(
            v[0].to_radians(),
            v[1].to_radians(),
            v[2],
        )));
    }
    if let Some(s) = &a.boom_strokes {
        let v = numbers(
            "--boom-strokes",
            s,
            4,
            "slew_left_m,slew_right_m,lift_m,telescopic_m",
        )?;
        let strokes = CylinderStrokes {
            slew_left: v[0],
            slew_right: v[1],
            lift: v[2],
            telescopic: v[3],
        };
        let q = machine.cylinders.joints(&strokes).map_err(|e| {
            anyhow::anyhow!("--boom-strokes {s:?}: no state of this boom has these strokes: {e}")
        })?;
        return Ok(Some(q));
    }
    Ok(None)
}

/// Parses `x,y,z,yaw,pitch,roll` (m, degrees) into a pose.
pub fn parse_pose(s: &str, convention: RotationConvention) -> Result<Transform<Body, Roadway>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!("--pose {s}: expected six numbers x_m,y_m,z_m,yaw_deg,pitch_deg,roll_deg")
        })?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        bail!("--pose {s}: expected six finite numbers x_m,y_m,z_m,yaw_deg,pitch_deg,roll_deg");
    }
    Ok(Transform::assume_pose(
        convention,
        [v[3].to_radians(), v[4].to_radians(), v[5].to_radians()],
        [v[0], v[1], v[2]],
    ))
}

/// Runs `cutmap plan`.
pub fn run(a: &PlanArgs) -> Result<()> {
    let mut detect_args = a.detect.clone();
    if let Some(map) = &a.map {
        if detect_args.resume.is_some() {
            bail!("give --map or --resume, not both");
        }
        if !map.exists() {
            bail!(
                "--map {}: no such file or folder: expected a map saved by `cutmap detect` \
                 (its --out folder, or the map.cutmap in it)",
                map.display()
            );
        }
        detect_args.resume = Some(map.clone());
    }
    let od = crate::outputs::begin(&a.detect.out)?;
    let m = build(&detect_args, &od)?;
    let machine_cfg = m
        .machine
        .as_ref()
        .context("plan needs --machine MACHINE.toml with [boom] and [cylinders]")?;
    machine_cfg.kinematics.as_ref().with_context(|| {
        format!(
            "{}: no [boom] section: the plan needs the cutting boom's geometry and cylinders",
            a.detect
                .machine
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        )
    })?;
    let machine: MachineModel = machine_cfg
        .machine_model()
        .context("the machine file has no boom")?;
    let (report, cells) = m.detector.report_and_cells();
    let start = boom_state(a, &machine)?;
    let config = PlanConfig {
        safety_margin_m: a.safety_margin,
        pose_uncertainty: machine_cfg
            .pose_uncertainty
            .unwrap_or_else(cutmap_core::plan::PoseUncertainty::typical),
        start,
        ..PlanConfig::default()
    };
    if machine_cfg.pose_uncertainty.is_none() {
        outln!("note: the machine file states no pose uncertainty ([navigation] position_sigma_m, angle_sigma_deg): planning for σ 1 cm / 0.15° at 3 σ");
    }
    let given_pose = match &a.pose {
        Some(s) => Some(parse_pose(s, machine_cfg.pose_rotation)?),
        None => m.last_pose,
    };
    let design = m.detector.design();
    let face = report.face_chainage_m;
    let outcome = if a.stations.is_some() {
        machine_cfg.require_tram_speed("--stations auto times the tramming between stations")?;
        let targets = PlanTargets::new(design, &cells, &machine, face, &config)?;
        let st = StationConfig {
            lateral_offsets_m: machine_cfg
                .lateral_offsets_m
                .clone()
                .unwrap_or_else(|| vec![0.0]),
            ..StationConfig::default()
        };
        let choice = choose_stations(&targets, &st, given_pose.as_ref())?;
        let sp = plan_stations(&targets, &choice, given_pose.as_ref())?;
        let total = check_stations_safety(
            &sp,
            design,
            &machine,
            face,
            &config.pose_uncertainty,
        )
        .map_err(|(station, chainage, e)| {
            anyhow::anyhow!(
                "the independent safety re-check rejected station {station} (chainage {chainage:.2} m): no commands written: {e}"
            )
        })?;
        Outcome::Stations(Box::new(sp), total)
    } else {
        let Some(pose) = given_pose else {
            bail!("no machine pose: give --pose x,y,z,yaw,pitch,roll, a --scan-list, or --stations auto");
        };
        let p = plan(design, &cells, &machine, &pose, face, &config)?;
        let checks = check_command_safety_from(
            design,
            &machine,
            &pose,
            start,
            &p.commands,
            face,
            &config.pose_uncertainty,
        )
        .context("the independent safety re-check rejected the plan: no commands written")?;
        Outcome::One(Box::new(p), checks)
    };
    let out = od.path();
    let run_id = crate::outputs::plan_run_id(out, a)?;
    let pics = crate::report::Pictures {
        enabled: !a.detect.no_pictures,
        points: m.points.as_ref(),
        caption: "",
        range_m: None,
    };
    write_outputs(out, &m.detector, &report, &cells, &pics, &run_id)?;
    print_summary(&report);
    let (checks, commands, trams) = match &outcome {
        Outcome::One(p, c) => {
            print_plan(p);
            (c, p.commands.clone(), Vec::new())
        }
        Outcome::Stations(sp, c) => {
            print_stations(sp);
            (c, all_commands(sp), tram_marks(sp))
        }
    };
    outln!(
        "safety re-check      {} setpoints, {} interpolated states, min clearance {:.3} m",
        checks.setpoints_checked,
        checks.interpolated_checked,
        checks.min_clearance_m
    );
    if a.dry_run {
        outln!("dry run: no command files written");
    } else {
        match &outcome {
            Outcome::One(p, _) => write_plan(out, p, &run_id)?,
            Outcome::Stations(sp, _) => write_stations_plan(out, sp, &run_id)?,
        }
        if !a.detect.no_pictures {
            crate::report::write_commands_picture(out, &commands, &trams, "")?;
        }
    }
    crate::outputs::commit(od, &run_id, "plan")?;
    if !a.dry_run {
        outln!("wrote {}", a.detect.out.display());
    }
    Ok(())
}

/// A plan from one pose, or over chosen stations, with its re-check.
enum Outcome {
    One(Box<Plan>, SafetyChecks),
    Stations(Box<StationsPlan>, SafetyChecks),
}

/// Every command of every station (the boom's move to its travel state before the first
/// tram first), times and indices running on over the stations.
fn all_commands(sp: &StationsPlan) -> Vec<Command> {
    let mut out: Vec<Command> = sp
        .leave
        .iter()
        .flat_map(|l| l.retract.commands.iter().copied())
        .collect();
    for run in &sp.stations {
        for c in &run.plan.commands {
            let mut c = *c;
            c.time_s += run.start_s;
            c.index = out.len();
            out.push(c);
        }
    }
    out
}

/// The tramming of `sp` for the command plot: from leaving a station to arriving at the
/// next, numbered as [`print_stations`] numbers them.
pub fn tram_marks(sp: &StationsPlan) -> Vec<TimeMark> {
    sp.trams
        .iter()
        .map(|t| TimeMark {
            start_s: t.arrive_s - t.time_s,
            end_s: t.arrive_s,
            label: format!("tram {:.2} m → station {}", t.distance_m, t.to_station),
        })
        .collect()
}

/// Prints the stations, each station's plan, and the summary line.
pub fn print_stations(sp: &StationsPlan) {
    let ch = &sp.choice;
    if let Some((a, b)) = ch.candidate_range_m {
        outln!(
            "stations             {} candidates at chainage {a:.2}–{b:.2} m for {} targets",
            ch.candidates,
            ch.targets
        );
    }
    if let Some(l) = &sp.leave {
        outln!(
            "  boom to travel state at chainage {:.2} m: {} commands, {:.1} s",
            l.chainage_m,
            l.retract.commands.len(),
            l.retract.time_s
        );
    }
    for (k, run) in sp.stations.iter().enumerate() {
        let tram = sp
            .trams
            .iter()
            .find(|t| t.to_station == k)
            .map(|t| {
                let retract = t.retract_time_s.map_or(String::new(), |r| {
                    format!(" after the boom's move to its travel state in {r:.1} s")
                });
                format!(", tram {:.2} m in {:.1} s{retract}", t.distance_m, t.time_s)
            })
            .unwrap_or_default();
        outln!(
            "  station {k}: chainage {:.2} m, {:+.2} m left, {} targets, {} commands, from {:.1} s{tram}",
            run.spot.chainage_m,
            run.spot.left_m,
            run.spot.targets.len(),
            run.plan.commands.len(),
            run.start_s
        );
        print_plan(&run.plan);
    }
    print_first(&ch.unreached, |u| {
        format!(
            "no station reaches: region {} at chainage {:.2} m (y {:.2}, z {:.2}): {} (from chainage {:.2} m)",
            u.region, u.chainage_m, u.y_m, u.z_m, u.reason, u.from_chainage_m
        )
    });
    outln!(
        "stations plan        {}; {:.1} s in all (retracts to the travel state {:.1} s)",
        sp.summary,
        sp.total_time_s,
        sp.retract_time_s
    );
}

/// Prints the plan's headline numbers.
pub fn print_plan(p: &Plan) {
    outln!(
        "plan                 {} regions, {} commands, {} unreachable targets, {:.1} s",
        p.regions.len(),
        p.commands.len(),
        p.unreachable.len(),
        p.total_time_s
    );
    if let Some(t) = p.start_move_time_s {
        outln!("first move           from the boom's state now to the first command: {t:.1} s, checked");
    }
    let u = &p.uncertainty;
    outln!(
        "pose allowance       k = {} σ (σ {:.3} m, {:.3}°): up to {:.3} m at the head; {} targets cut short of the outline, {} too uncertain to cut",
        u.pose.k_sigma,
        u.pose.position_sigma_m,
        u.pose.angle_sigma_rad.to_degrees(),
        u.max_head_m,
        u.targets_pulled_back,
        u.targets_too_uncertain
    );
    if let Some(msg) = &p.uncertainty.nothing_safe {
        outln!("  {msg}");
    }
    print_first(&p.unreachable, |u| {
        format!(
            "unreachable: region {} at chainage {:.2} m (y {:.2}, z {:.2}): {}; {}",
            u.region, u.target_chainage_m, u.target_y_m, u.target_z_m, u.reason, u.move_machine
        )
    });
}

/// Prints the first five of `items`, indented, and how many more plan.json holds.
fn print_first<T>(items: &[T], line: impl Fn(&T) -> String) {
    for u in items.iter().take(5) {
        outln!("  {}", line(u));
    }
    if items.len() > 5 {
        outln!("  … and {} more (plan.json)", items.len() - 5);
    }
}

/// Writes commands.csv (the run id in its last column), commands.json and plan.json (the
/// run id as its first key).
pub fn write_plan(out: &std::path::Path, p: &Plan, run_id: &RunId) -> Result<()> {
    std::fs::create_dir_all(out)?;
    cutmap_io::report::write_json(&out.join("commands.json"), &p.commands)?;
    cutmap_io::report::write_json_with_run_id(&out.join("plan.json"), run_id, p)?;
    let mut s = format!("index,{COLUMNS},run_id\n");
    for c in &p.commands {
        s.push_str(&format!("{},{},{run_id}\n", c.index, row(c, c.time_s)));
    }
    cutmap_io::report::write_atomic(&out.join("commands.csv"), s.as_bytes())?;
    Ok(())
}

/// The command columns after `index`, before `run_id`.
const COLUMNS: &str = "time_s,kind,region,pass,theta1_deg,theta2_deg,d_m,slew_left_m,slew_right_m,lift_m,telescopic_m,head_x_m,head_y_m,head_z_m,target_x_m,target_y_m,target_z_m,target_chainage_m,target_section_y_m,target_section_z_m";

/// One command's [`COLUMNS`], at time `time_s`.
fn row(c: &Command, time_s: f64) -> String {
    format!(
        "{:.3},{:?},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3}",
        time_s,
        c.kind,
        c.region,
        c.pass,
        c.theta1_deg,
        c.theta2_deg,
        c.d_m,
        c.strokes.slew_left,
        c.strokes.slew_right,
        c.strokes.lift,
        c.strokes.telescopic,
        c.head_roadway[0],
        c.head_roadway[1],
        c.head_roadway[2],
        c.target_roadway[0],
        c.target_roadway[1],
        c.target_roadway[2],
        c.target_chainage_m,
        c.target_y_m,
        c.target_z_m,
    )
}

/// One command of a station, as commands.json lists it.
#[derive(serde::Serialize)]
struct StationCommand<'a> {
    station: usize,
    station_chainage_m: f64,
    station_left_m: f64,
    #[serde(flatten)]
    command: &'a Command,
}

/// Writes the station plan: commands.csv with every command of every station — each
/// station's last ones, before a tram, the boom's move to its travel state (kind
/// `Retract`; before the first tram, at the machine's present chainage, listed as
/// station 0) — and the tramming moves between them (kind `Tram`: the time is the
/// arrival, the joints and strokes the boom's state held while tramming, the region,
/// pass, head and target fields empty), columns `station,station_chainage_m,index,` then
/// those of [`write_plan`]; commands.json (every command with its station) and plan.json
/// (the stations, each station's plan, the trams, the retracts and the targets no station
/// reaches).
pub fn write_stations_plan(out: &std::path::Path, sp: &StationsPlan, run_id: &RunId) -> Result<()> {
    std::fs::create_dir_all(out)?;
    let all = all_commands(sp);
    let mut listed = Vec::with_capacity(all.len());
    let mut s = format!("station,station_chainage_m,index,{COLUMNS},run_id\n");
    let mut index = 0;
    let mut k = 0;
    let mut held: Option<Command> = None;
    if let Some(l) = &sp.leave {
        for _ in &l.retract.commands {
            let c = &all[k];
            k += 1;
            s.push_str(&format!(
                "0,{:.3},{index},{},{run_id}\n",
                l.chainage_m,
                row(c, c.time_s)
            ));
            index += 1;
            listed.push(StationCommand {
                station: 0,
                station_chainage_m: l.chainage_m,
                station_left_m: l.left_m,
                command: c,
            });
            held = Some(*c);
        }
    }
    for run in &sp.stations {
        if let Some(t) = sp.trams.iter().find(|t| t.to_station == run.station) {
            let joints = held.map_or(",,,,,,".to_string(), |c| {
                format!(
                    "{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
                    c.theta1_deg,
                    c.theta2_deg,
                    c.d_m,
                    c.strokes.slew_left,
                    c.strokes.slew_right,
                    c.strokes.lift,
                    c.strokes.telescopic
                )
            });
            s.push_str(&format!(
                "{},{:.3},{index},{:.3},Tram,,,{joints},,,,,,,,,,{run_id}\n",
                run.station, run.spot.chainage_m, t.arrive_s
            ));
            index += 1;
        }
        for _ in &run.plan.commands {
            let c = &all[k];
            k += 1;
            s.push_str(&format!(
                "{},{:.3},{index},{},{run_id}\n",
                run.station,
                run.spot.chainage_m,
                row(c, c.time_s)
            ));
            index += 1;
            listed.push(StationCommand {
                station: run.station,
                station_chainage_m: run.spot.chainage_m,
                station_left_m: run.spot.left_m,
                command: c,
            });
            held = Some(*c);
        }
    }
    cutmap_io::report::write_json(&out.join("commands.json"), &listed)?;
    cutmap_io::report::write_json_with_run_id(&out.join("plan.json"), run_id, sp)?;
    cutmap_io::report::write_atomic(&out.join("commands.csv"), s.as_bytes())?;
    Ok(())
}

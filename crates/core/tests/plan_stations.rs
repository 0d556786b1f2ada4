//! Station planning (issue 17): the stations chosen for targets spread further than one
//! station reaches cover every target (by the planner's own reach check) and no smaller
//! set of candidates on the 0.25 m grid does (brute force over all subsets); a patch one
//! station reaches gets exactly one station; every station's commands pass the
//! independent safety check from that station's pose.

use cutmap_core::classes::ClassifiedCell;
use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::frames::{Body, Roadway, RotationConvention, Transform};
use cutmap_core::plan::{
    check_command_safety_with, check_stations_safety, choose_stations, plan_stations, MachineModel,
    PlanConfig, PlanTargets, StationConfig,
};

mod common;
use common::{under_cell as cell_at, E};

fn design() -> Design {
    Design::new(
        Alignment::straight(40.0).unwrap(),
        Section::new(
            "section",
            Shape::Rectangle {
                width: 4.0,
                height: 3.5,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

/// Rock 0.15 m proud of the left wall (y = 2.0 m), 1.4–1.7 m up, over chainage
/// `from`..`to`. One station of the example machine reaches about 0.6 m of it along
/// the roadway (the telescope's 0.55 m and the slew), so 2 m need four stations.
fn wall_hump(design: &Design, from: f64, to: f64) -> Vec<ClassifiedCell> {
    let mut cells = Vec::new();
    let n = ((to - from) / E).round() as usize;
    for i in 0..n {
        for k in 0..3 {
            cells.push(cell_at(
                design,
                from + E * (i as f64 + 0.5),
                1.85,
                1.45 + E * k as f64,
            ));
        }
    }
    cells
}

/// The body on the centre line of the straight roadway at chainage `s`, heading along it
/// (built here from the roadway's definition, not by the code under test).
fn body_at(s: f64) -> Transform<Body, Roadway> {
    Transform::assume_pose(RotationConvention::YawPitchRoll, [0.0; 3], [s, 0.0, 0.0])
}

#[test]
fn a_long_hump_needs_several_stations_and_no_fewer_would_do() {
    let design = design();
    let machine = MachineModel::ebz_class_example();
    let cells = wall_hump(&design, 6.0, 8.0);
    // 24 candidates at 0.25 m from chainage 0: all that reach any of it (those beyond
    // 2 m reach nothing), few enough for a brute force over every subset of up to 3.
    let config = PlanConfig::default();
    let targets = PlanTargets::new(&design, &cells, &machine, None, &config).unwrap();
    let n = targets.len();
    assert!(n > 10, "{n} targets");
    let (a, b) = (0.0, 23.0 * 0.25);
    let st = StationConfig {
        chainage_range_m: Some((a, b)),
        ..StationConfig::default()
    };
    let choice = choose_stations(&targets, &st, None).unwrap();
    assert_eq!(choice.candidates, 24);
    // The truth, by brute force: which grid station reaches which target, by the
    // planner's reach function from poses built here.
    let grid: Vec<f64> = (0..24).map(|k| a + 0.25 * k as f64).collect();
    let reach: Vec<Vec<bool>> = grid
        .iter()
        .map(|&s| {
            (0..n)
                .map(|t| targets.reach(t, &body_at(s)).is_ok())
                .collect()
        })
        .collect();
    let reachable: Vec<bool> = (0..n).map(|t| reach.iter().any(|r| r[t])).collect();
    assert!(
        reachable.iter().all(|&b| b),
        "every target is reachable from the grid"
    );
    assert!(choice.unreached.is_empty());
    let k = choice.stations.len();
    assert!((2..=4).contains(&k), "{k} stations");
    assert!(choice.proven_fewest);
    // Every target is reached from the chosen stations, each from the station it is
    // assigned to, and each exactly once.
    let mut seen = vec![0; n];
    for spot in &choice.stations {
        let g = ((spot.chainage_m - a) / 0.25).round();
        assert!(
            (spot.chainage_m - (a + 0.25 * g)).abs() < 1e-9,
            "on the grid"
        );
        assert_eq!(spot.left_m, 0.0);
        for &t in &spot.targets {
            assert!(targets.reach(t, &body_at(spot.chainage_m)).is_ok());
            seen[t] += 1;
        }
    }
    assert!(seen.iter().all(|&c| c == 1), "{seen:?}");
    // Ordered along the roadway, in one direction.
    assert!(choice
        .stations
        .windows(2)
        .all(|w| w[0].chainage_m < w[1].chainage_m));
    // No subset of fewer stations reaches everything.
    let m = grid.len();
    let covers = |set: &[usize]| (0..n).all(|t| set.iter().any(|&c| reach[c][t]));
    for size in 1..k {
        let mut idx: Vec<usize> = (0..size).collect();
        loop {
            assert!(!covers(&idx), "{size} stations {idx:?} would do, chose {k}");
            // Next combination.
            let mut i = size;
            while i > 0 && idx[i - 1] == m - size + i - 1 {
                i -= 1;
            }
            if i == 0 {
                break;
            }
            idx[i - 1] += 1;
            for j in i..size {
                idx[j] = idx[j - 1] + 1;
            }
        }
    }
    // The plans: every command safe from its own station's pose, every target cut,
    // the trams timed at the crawler speed.
    let sp = plan_stations(&targets, &choice, None).unwrap();
    assert_eq!(sp.stations.len(), k);
    assert_eq!(sp.trams.len(), k - 1);
    for (run, tram) in sp.stations.iter().skip(1).zip(&sp.trams) {
        let prev = &sp.stations[run.station - 1];
        let d = run.spot.chainage_m - prev.spot.chainage_m;
        assert!((tram.time_s - d / 0.1).abs() < 1e-9, "{tram:?}");
    }
    for run in &sp.stations {
        assert!(
            run.plan.unreachable.is_empty(),
            "{:?}",
            run.plan.unreachable
        );
        assert!(!run.plan.commands.is_empty());
        check_command_safety_with(
            &design,
            &machine,
            &body_at(run.spot.chainage_m),
            &run.plan.commands,
            None,
            &config.pose_uncertainty,
        )
        .unwrap();
    }
    let cut: usize = sp
        .stations
        .iter()
        .flat_map(|r| &r.plan.regions)
        .map(|r| r.reachable)
        .sum();
    assert_eq!(cut, n);
    assert!(
        sp.summary.starts_with(&format!("{k} stations, ")),
        "{}",
        sp.summary
    );
    assert!(
        sp.summary.contains(&format!("needs {k} stations because")),
        "{}",
        sp.summary
    );
}

#[test]
fn a_patch_one_station_reaches_gets_one_station() {
    let design = design();
    let machine = MachineModel::ebz_class_example();
    let cells = wall_hump(&design, 6.0, 6.3);
    let config = PlanConfig::default();
    let targets = PlanTargets::new(&design, &cells, &machine, None, &config).unwrap();
    let choice = choose_stations(&targets, &StationConfig::default(), None).unwrap();
    assert_eq!(choice.stations.len(), 1, "{:?}", choice.stations);
    assert!(choice.unreached.is_empty());
    let spot = &choice.stations[0];
    assert_eq!(spot.targets.len(), targets.len());
    for t in 0..targets.len() {
        assert!(targets.reach(t, &body_at(spot.chainage_m)).is_ok());
    }
    let sp = plan_stations(&targets, &choice, None).unwrap();
    assert!(sp.trams.is_empty());
    assert!(
        sp.summary.contains("one station, like the paper"),
        "{}",
        sp.summary
    );
    check_command_safety_with(
        &design,
        &machine,
        &body_at(spot.chainage_m),
        &sp.stations[0].plan.commands,
        None,
        &config.pose_uncertainty,
    )
    .unwrap();
}

/// A straight 5 m, a 12 m left curve of radius 8 m, a straight: rectangular 4.2 × 3.2 m.
fn tight_curve() -> Design {
    let spec = |length_m: f64, radius_m: Option<f64>| cutmap_core::design::ElementSpec {
        length_m,
        radius_m,
        gradient: 0.0,
        azimuth: None,
    };
    Design::new(
        Alignment::new(
            "alignment",
            &[spec(5.0, None), spec(12.0, Some(8.0)), spec(10.0, None)],
        )
        .unwrap(),
        Section::new(
            "section",
            Shape::Rectangle {
                width: 4.2,
                height: 3.2,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

/// The body at chainage `s` of `design`, heading along its tangent (from the design's
/// frame, not the planner's station code).
fn body_on(design: &Design, s: f64) -> Transform<Body, Roadway> {
    let (c, x, y, z) = design.alignment.frame_at(s);
    let m = nalgebra::Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
    Transform::assume_matrix(m, c)
}

/// How far the head ball of `q` reaches beyond the design outline from `pose`, m
/// (forward kinematics, then the design's own deviation).
fn ball_reach(
    design: &Design,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    q: &cutmap_core::kinematics::JointState,
) -> f64 {
    let h = cutmap_core::kinematics::forward(&machine.geometry, q);
    let p = pose.apply(cutmap_core::frames::Point::<Body>::from_array(h));
    design.deviation(p).1.delta + machine.head_radius()
}

/// Two stations 1 m apart at `s0`, no targets: a tram follows the first.
fn two_stations(s0: f64) -> cutmap_core::plan::StationChoice {
    let spot = |s: f64| cutmap_core::plan::StationSpot {
        chainage_m: s,
        left_m: 0.0,
        targets: Vec::new(),
    };
    cutmap_core::plan::StationChoice {
        stations: vec![spot(s0), spot(s0 + 1.0)],
        unreached: Vec::new(),
        targets: 0,
        candidates: 2,
        candidate_range_m: Some((s0, s0 + 1.0)),
        best_single: None,
        why_more: None,
        proven_fewest: true,
    }
}

/// Issue 17, the boom's move to its travel state before a tram: on a tight left curve
/// the travel state (straight ahead) puts the head ball past the outer wall, so from a
/// setpoint slewed left, well inside the roadway, the retract would sweep the head
/// beyond outline + t_pos — the planner refuses it, says why, emits no retract and no
/// tram, and plans no station after. On a straight roadway the same setpoint retracts:
/// the last command is the travel state, timed from the cylinder speeds by hand, and the
/// tram follows. (The truth of "beyond" and "inside" is the design's deviation at the
/// head, by forward kinematics here.)
#[test]
fn a_retract_that_would_sweep_the_head_past_the_outline_is_refused_and_no_tram_follows() {
    use cutmap_core::kinematics::JointState;
    use cutmap_core::plan::CommandKind;
    let machine = MachineModel::ebz_class_example();
    let t_pos = 0.1;
    let travel = JointState::new(0.0, 0.0, machine.limits.d.0 + 0.005);
    let (curve, straight) = (tight_curve(), design());
    let s0 = 6.0;
    let (on_curve, on_straight) = (body_on(&curve, s0), body_on(&straight, s0));
    assert!(
        ball_reach(&curve, &machine, &on_curve, &travel) > t_pos + 0.1,
        "the travel state reaches past the outer wall"
    );
    assert!(ball_reach(&straight, &machine, &on_straight, &travel) < 0.0);
    // The setpoint: level, telescope half out, slewed left as far as its ball stays
    // 5 cm inside the outline on both roadways.
    let q = (0..=70)
        .rev()
        .map(|k| JointState::new((0.5 * k as f64).to_radians(), 0.0, 0.3))
        .find(|q| {
            ball_reach(&curve, &machine, &on_curve, q) <= -0.05
                && ball_reach(&straight, &machine, &on_straight, q) <= -0.05
        })
        .unwrap();
    assert!(q.theta1 > 10f64.to_radians(), "{q:?}");
    let config = PlanConfig {
        start: Some(q),
        ..PlanConfig::default()
    };

    // The curve: refused, nothing emitted, no tram.
    let targets = PlanTargets::new(&curve, &[], &machine, None, &config).unwrap();
    let why = targets.retract(&on_curve, q, 0, 0.0, 0).unwrap_err();
    assert!(why.contains("beyond the design outline"), "{why}");
    let sp = plan_stations(&targets, &two_stations(s0), None).unwrap();
    let stopped = sp.stopped.as_deref().unwrap_or_default();
    assert!(stopped.contains("travel state"), "{sp:?}");
    assert!(sp.summary.contains("stopped"), "{}", sp.summary);
    assert_eq!(sp.stations.len(), 1, "no station after the refusal");
    assert!(sp.trams.is_empty(), "{:?}", sp.trams);
    assert!(sp
        .stations
        .iter()
        .flat_map(|r| &r.plan.commands)
        .all(|c| c.kind != CommandKind::Retract));

    // The straight: the retract is planned, ends in the travel state, and is timed as the
    // cylinder speeds give; the tram comes after it.
    let targets = PlanTargets::new(&straight, &[], &machine, None, &config).unwrap();
    let sp = plan_stations(&targets, &two_stations(s0), None).unwrap();
    assert!(sp.stopped.is_none(), "{:?}", sp.stopped);
    assert_eq!(sp.stations.len(), 2);
    let cmds = &sp.stations[0].plan.commands;
    assert!(!cmds.is_empty() && cmds.iter().all(|c| c.kind == CommandKind::Retract));
    let last = cmds.last().unwrap();
    assert!((last.theta1_rad - travel.theta1).abs() < 1e-9, "{last:?}");
    assert!((last.theta2_rad - travel.theta2).abs() < 1e-9, "{last:?}");
    assert!((last.d_m - travel.d).abs() < 1e-9, "{last:?}");
    let cyl = &machine.cylinders;
    let speeds = [
        cyl.slew.left.speed,
        cyl.slew.right.speed,
        cyl.lift.speed,
        cyl.telescopic.speed,
    ];
    let s = cyl.strokes(&q).unwrap();
    let mut prev = [s.slew_left, s.slew_right, s.lift, s.telescopic];
    let mut t = 0.0;
    for c in cmds {
        let now = [
            c.strokes.slew_left,
            c.strokes.slew_right,
            c.strokes.lift,
            c.strokes.telescopic,
        ];
        t += (0..4)
            .map(|k| (now[k] - prev[k]).abs() / speeds[k])
            .fold(0.0, f64::max);
        assert!((c.time_s - t).abs() < 1e-9, "{} s, by hand {t} s", c.time_s);
        prev = now;
    }
    assert!(t > 1.0, "slewing back takes time: {t} s");
    assert_eq!(sp.stations[0].retract_time_s, Some(t));
    assert_eq!(sp.retract_time_s, t);
    assert_eq!(sp.trams.len(), 1);
    assert_eq!(sp.trams[0].retract_time_s, Some(t));
    // Tram 1 m at 0.1 m/s after the retract.
    assert!(
        (sp.trams[0].arrive_s - (t + 10.0)).abs() < 1e-9,
        "{:?}",
        sp.trams
    );
    assert_eq!(sp.stations[1].start, Some(travel));
    check_stations_safety(&sp, &straight, &machine, None, &config.pose_uncertainty).unwrap();
}

//! The closed loop of issue 4 on several seeds: plan → cut → re-scan into the same map
//! (free-space clearing), on issue 17's twin (fresh noise and pose error per re-scan,
//! mixed pixels, dropouts), tested against the twin's truth: our cutting never takes rock
//! beyond outline + t_pos, adds no over-excavated cell, removes the true
//! under-excavation including the floor defect, and ends with an empty map.

use cutmap_core::classes::{CellClass, ClassCounts};
use cutmap_core::engine::RoadwayMap;
use cutmap_core::plan::{MachineModel, PlanConfig};
use cutmap_core::raster::CellSize;
use cutmap_sim::closed_loop::{close_loop, LoopResult};
use cutmap_sim::truth::{stage, TruthStage};
use cutmap_sim::{Scanner, Scenario, SimRun, TwoAxisScanner};

/// One seed's loop: the scenario, the run after it, the map, the rounds, the field
/// before the first cut, and the map's and the truth's figures before.
struct Loop {
    sc: Scenario,
    run: SimRun,
    det: RoadwayMap,
    res: LoopResult,
    before_field: Vec<f64>,
    before: ClassCounts,
    truth_before: TruthStage,
}

fn run_loop(seed: u64, rounds: usize) -> Loop {
    let mut sc = Scenario::paper_rig().unwrap();
    sc.advance.seed = seed;
    // A coarser scan than the paper's keeps the test quick; 10 cm cells as the paper.
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        alpha_step_deg: 0.8,
        beta_step_deg: 0.8,
        seed,
        ..TwoAxisScanner::paper_rig()
    });
    let mut run = sc.run().unwrap();
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for s in &run.scans {
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
    }
    let before = det.report().cells;
    assert!(before.under > 50, "seed {seed}: {before:?}");
    let (ni, nj) = run.as_built.grid_shape();
    let before_field: Vec<f64> = (0..ni)
        .flat_map(|i| (0..nj).map(move |j| (i, j)))
        .map(|(i, j)| run.as_built.node_delta(i, j))
        .collect();
    let truth_before = stage(&run.as_built);
    let machine = MachineModel::ebz_class_example();
    let res = close_loop(
        &sc,
        &mut run,
        &mut det,
        &machine,
        &PlanConfig::default(),
        rounds,
    )
    .unwrap();
    Loop {
        sc,
        run,
        det,
        res,
        before_field,
        before,
        truth_before,
    }
}

#[test]
fn closed_loop_never_cuts_beyond_the_limit_and_removes_most_under_excavation() {
    for seed in [1u64, 7, 42] {
        let Loop {
            sc,
            run,
            det,
            res,
            before_field,
            before,
            truth_before,
        } = run_loop(seed, 8);
        let after = det.report();
        let truth = stage(&run.as_built);
        eprintln!(
            "seed {seed}: {} rounds, map under {} -> {}; truth under {:.3} -> {:.3} m², floor {:.3} -> {:.3} m²",
            res.rounds.len(),
            before.under,
            after.cells.under,
            truth_before.under_area_m2,
            truth.under_area_m2,
            truth_before.floor_under_area_m2,
            truth.floor_under_area_m2
        );
        // The truth: our cutting never took rock beyond outline + t_pos that was not gone
        // already (the twin's surface, node by node).
        let t_pos = sc
            .design
            .tolerance
            .over_m
            .min(sc.design.tolerance.floor_over_m);
        let (ni, nj) = run.as_built.grid_shape();
        let mut k = 0;
        for i in 0..ni {
            for j in 0..nj {
                let d = run.as_built.node_delta(i, j);
                assert!(
                    d <= before_field[k].max(t_pos) + 1e-9,
                    "seed {seed}: node ({i}, {j}) cut to δ = {d} (was {})",
                    before_field[k]
                );
                k += 1;
            }
        }
        // Most of the true under-excavation is gone, and some of the floor defect (seeds
        // 1, 7, 42 after 8 rounds: 0.26, 0.76 and 0.37 of 2.72 m² left; floor 0.00,
        // 0.24 and 0.25 of 0.59 m²).
        assert!(
            truth.under_area_m2 < 0.5 * truth_before.under_area_m2,
            "seed {seed}: {:.3} of {:.3} m² left",
            truth.under_area_m2,
            truth_before.under_area_m2
        );
        assert!(truth_before.floor_under_area_m2 > 0.2, "{truth_before:?}");
        assert!(
            truth.floor_under_area_m2 < 0.75 * truth_before.floor_under_area_m2,
            "seed {seed}: floor {:.3} of {:.3} m² left",
            truth.floor_under_area_m2,
            truth_before.floor_under_area_m2
        );
        // And the map: over-excavated cells are the pocket's (more of it seen by the
        // re-scans, whose single hits reach min_hits), not new ones where we cut.
        let outline = sc.design.section.outline();
        let grow = 0.1 * 3f64.sqrt() / 2.0 + 0.02;
        for c in det.classified_cells() {
            if c.class == CellClass::Over {
                let u = outline.deviation([c.centre.y, c.centre.z]).u;
                assert!(
                    sc.as_built
                        .pockets
                        .iter()
                        .any(|p| p.footprint().grown(grow).contains(
                            c.centre.chainage,
                            u,
                            outline.length()
                        )),
                    "seed {seed}: over cell at s {:.2} u {u:.2} is on no pocket (over {} → {})",
                    c.centre.chainage,
                    before.over,
                    after.cells.over
                );
            }
        }
        assert!(res.rounds.iter().all(|r| r.min_clearance_m >= 0.0));
        assert!(
            res.rounds.iter().map(|r| r.cleared_cells).sum::<u64>() > 0,
            "the re-scans must clear cells"
        );
        // Every round's re-scans took the rig's time (three stops, 27 min each at the
        // paper rig's rates; a quarter of the rays here).
        assert!(res
            .rounds
            .iter()
            .all(|r| r.scan_time_s.is_some_and(|t| t > 0.0)));
    }
}

/// The loop ends with no under-excavated cell in the map, and the true under-excavation
/// it leaves is where no scan saw the surface. Without the body's shadow in the mask
/// (`ScanFilter::body_shadow`) it does not (seed 1: 73 under cells left after 8
/// rounds): mixed returns off the machine's edges hang in cells no later scan sees
/// through, and the loop chases them round after round.
#[test]
fn closed_loop_ends_with_no_under_excavation() {
    let l = run_loop(1, 8);
    let after = l.det.report();
    let truth = stage(&l.run.as_built);
    assert_eq!(after.cells.under, 0, "rounds {:?}", l.res.rounds);
    let (seen, unseen) =
        cutmap_sim::truth::under_area_seen(&l.run.as_built, &l.det.classified_cells(), 0.1);
    // Where the map held the surface, less than half a 10 cm cell of true
    // under-excavation is left (a sliver the cells cannot resolve) …
    assert!(
        seen < 0.005,
        "seen {seen} m², unseen {unseen} m²: {truth:?}"
    );
    // … and the rest is where no scan saw the floor (beside the apron and the turntable,
    // in their shadow): a few 10 cm cells' worth.
    assert!(
        truth.under_area_m2 < 0.03,
        "seen {seen} m², unseen {unseen} m²: {truth:?}"
    );
}

/// Issue 17: the loop places the machine with the station planner `plan --stations auto`
/// uses — round 1's stations are the ones `choose_stations` gives for the round's map
/// from the boom's travel state — cuts every target some station reaches, and before
/// every tram (between stations, and from where the machine stood when a round moves
/// it) moves the boom to its travel state: those commands are present, end in the
/// travel state (θ1 = 0, θ2 = 0, d = d_min + the 5 mm joint margin, written down here),
/// keep every stroke within its limits, and are timed as the cylinder speeds give:
/// each move takes the longest of |Δstroke| / speed over the four cylinders, after the
/// dwell when it leaves a cut.
#[test]
fn the_loop_cuts_from_the_chosen_stations_and_retracts_the_boom_before_every_tram() {
    use cutmap_core::kinematics::JointState;
    use cutmap_core::plan::{choose_stations, CommandKind, PlanTargets, StationConfig};

    let mut sc = Scenario::paper_rig().unwrap();
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        alpha_step_deg: 0.8,
        beta_step_deg: 0.8,
        seed: 1,
        ..TwoAxisScanner::paper_rig()
    });
    let mut run = sc.run().unwrap();
    let mut det =
        RoadwayMap::new(&sc.design, CellSize::cube(0.1).unwrap(), sc.detect_config()).unwrap();
    for s in &run.scans {
        det.add_lidar_scan(&s.cloud, &sc.machine.mount, &s.measured_pose);
    }
    let machine = MachineModel::ebz_class_example();
    let config = PlanConfig::default();
    let travel = JointState::new(0.0, 0.0, machine.limits.d.0 + 0.005);
    // Round 1 asked directly: the same cells, the boom in its travel state, no pose.
    let cells = det.classified_cells();
    let face = Some(sc.as_built.face_chainage_m);
    let cfg = PlanConfig {
        start: Some(travel),
        ..config
    };
    let targets = PlanTargets::new(&sc.design, &cells, &machine, face, &cfg).unwrap();
    let choice = choose_stations(&targets, &StationConfig::default(), None).unwrap();
    assert!(!choice.stations.is_empty());

    let res = close_loop(&sc, &mut run, &mut det, &machine, &config, 4).unwrap();
    let r1 = &res.rounds[0];
    let spots = |v: Vec<(f64, f64, usize)>| v;
    assert_eq!(
        spots(
            r1.stations
                .iter()
                .map(|s| (s.chainage_m, s.left_m, s.targets))
                .collect()
        ),
        spots(
            choice
                .stations
                .iter()
                .map(|s| (s.chainage_m, s.left_m, s.targets.len()))
                .collect()
        ),
        "round 1 cuts from the stations choose_stations gives"
    );
    // Every target some station reaches is given to a station and commanded.
    let reachable = targets.len() - choice.unreached.len();
    assert_eq!(
        r1.stations.iter().map(|s| s.targets).sum::<usize>(),
        reachable
    );
    assert_eq!(r1.unreachable, choice.unreached.len(), "{r1:?}");
    assert!(
        res.rounds.iter().all(|r| r.refused == 0),
        "{:?}",
        res.rounds
    );

    // The retracts, command by command, in the loop's order of execution.
    let speeds = [
        machine.cylinders.slew.left.speed,
        machine.cylinders.slew.right.speed,
        machine.cylinders.lift.speed,
        machine.cylinders.telescopic.speed,
    ];
    let strokes = |c: &cutmap_core::plan::Command| {
        [
            c.strokes.slew_left,
            c.strokes.slew_right,
            c.strokes.lift,
            c.strokes.telescopic,
        ]
    };
    let limits = [
        machine.cylinders.slew.left.stroke,
        machine.cylinders.slew.right.stroke,
        machine.cylinders.lift.stroke,
        machine.cylinders.telescopic.stroke,
    ];
    let check_retract = |cmds: &[cutmap_core::plan::Command],
                         before: Option<&cutmap_core::plan::Command>| {
        assert!(!cmds.is_empty());
        for (i, c) in cmds.iter().enumerate() {
            assert_eq!(c.kind, CommandKind::Retract, "{c:?}");
            for (s, (lo, hi)) in strokes(c).iter().zip(limits) {
                assert!(*s >= lo && *s <= hi, "stroke {s} outside {lo}..{hi}: {c:?}");
            }
            let prev = if i == 0 { before } else { Some(&cmds[i - 1]) };
            if let Some(p) = prev {
                let dwell = if p.kind == CommandKind::Cut {
                    config.dwell_s
                } else {
                    0.0
                };
                let by_hand = (0..4)
                    .map(|k| (strokes(c)[k] - strokes(p)[k]).abs() / speeds[k])
                    .fold(0.0, f64::max);
                assert!(
                    (c.time_s - p.time_s - dwell - by_hand).abs() < 1e-6,
                    "retract timed {} s after {:?}, by hand {} s",
                    c.time_s - p.time_s,
                    p.kind,
                    dwell + by_hand
                );
            }
        }
        let last = cmds.last().unwrap();
        for (got, want) in [
            (last.theta1_rad, travel.theta1),
            (last.theta2_rad, travel.theta2),
            (last.d_m, travel.d),
        ] {
            assert!((got - want).abs() < 1e-9, "ends at {last:?}");
        }
    };
    let (mut at, mut trams, mut retracts) = (0, 0, 0);
    for r in &res.rounds {
        let round = &res.commands[at..at + r.commands];
        let mut k = 0;
        if r.leave_time_s.is_some() && r.leave_commands > 0 {
            check_retract(
                &round[..r.leave_commands],
                at.checked_sub(1).map(|i| &res.commands[i]),
            );
            retracts += 1;
        }
        k += r.leave_commands;
        for (i, s) in r.stations.iter().enumerate() {
            let cmds = &round[k..k + s.commands];
            if i + 1 < r.stations.len() {
                // A tram follows: the station's last commands take the boom to its
                // travel state.
                trams += 1;
                assert!(s.retract_time_s.is_some(), "{s:?}");
                let n = s.retract_commands;
                assert!(n > 0, "no retract before the tram from {s:?}");
                check_retract(&cmds[s.commands - n..], cmds[..s.commands - n].last());
                retracts += 1;
            }
            k += s.commands;
        }
        if r.stations.first().is_some_and(|s| s.tram_time_s.is_some()) && r.round > 1 {
            trams += 1;
            assert!(
                r.leave_time_s.is_some(),
                "round {} trams without the boom's move to its travel state",
                r.round
            );
        }
        at += r.commands;
    }
    assert_eq!(at, res.commands.len());
    assert!(
        trams > 0 && retracts > 0,
        "the case must tram: {:?}",
        res.rounds
    );
}

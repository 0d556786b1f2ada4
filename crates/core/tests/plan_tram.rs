//! Issue 17: the boom checked while the machine trams (`plan::check_tram_safety`),
//! against a hand calculation. On a straight that runs into a tight left arc (R = 8 m),
//! the boom in its travel state holds the head on the tangent line while the body is
//! still on the straight and the roadway curves away: a point of the tangent x metres
//! past the arc's start lies √(x² + R²) − R to the right of the centre line. The tram must fail where the head ball first reaches the
//! right wall's outline + t_pos, less the check's half step of margin: at body chainage
//! s* = s_c + x* − X_h, where √(x*² + R²) − R + r = W/2 + t_pos − margin.

use cutmap_core::design::{Alignment, Design, ElementSpec, Section, Shape, Tolerance};
use cutmap_core::kinematics::{forward, JointMargin};
use cutmap_core::plan::{
    check_tram_safety, station_pose, MachineModel, PoseUncertainty, SafetyViolation, TramLeg,
};

const R: f64 = 8.0;
const ARC_START: f64 = 10.0;
const WIDTH: f64 = 4.2;

fn design() -> Design {
    let e = |length_m, radius_m| ElementSpec {
        length_m,
        radius_m,
        gradient: 0.0,
        azimuth: None,
    };
    Design::new(
        Alignment::new("alignment", &[e(ARC_START, None), e(20.0, Some(R))]).unwrap(),
        Section::new(
            "section",
            Shape::Rectangle {
                width: WIDTH,
                height: 3.2,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

#[test]
fn a_tram_on_the_straight_passes_and_one_towards_the_curve_fails_where_the_head_meets_the_wall() {
    let d = design();
    let machine = MachineModel::ebz_class_example();
    let q = machine.travel_state(JointMargin::ZERO);
    let head = forward(&machine.geometry, &q);
    assert!(head[1].abs() < 1e-12, "straight ahead");
    let r = machine.geometry.head_radius;
    let exact = PoseUncertainty::EXACT;
    // On the straight, the head staying short of the arc: safe all along.
    let from = station_pose(&d, 0.5, 0.0);
    let to_s = ARC_START - head[0] - 0.5;
    let leg = |to_station, to_chainage_m| TramLeg {
        from: &from,
        to_station,
        to_chainage_m,
        to_left_m: 0.0,
        boom: q,
    };
    let ok = check_tram_safety(&d, &machine, &leg(1, to_s), None, &exact).unwrap();
    // A sample at most every 5 mm of head travel.
    assert!(
        ok.interpolated_checked as f64 >= (to_s - 0.5) / 0.005,
        "{ok:?}"
    );
    // The head on the centre line: its nearest surface is the floor, the roof or a wall.
    let nearest = head[2].min(3.2 - head[2]).min(WIDTH / 2.0);
    assert!(
        (nearest + d.tolerance.over_m - r - ok.min_clearance_m).abs() < 1e-6,
        "the head centred: clearance {} m",
        ok.min_clearance_m
    );
    let allowed = WIDTH / 2.0 + d.tolerance.over_m;
    // Towards the curve: where the head ball reaches the right wall's limit.
    let to_s = ARC_START - head[0] + 12.0;
    let err = check_tram_safety(&d, &machine, &leg(2, to_s), None, &exact).unwrap_err();
    let SafetyViolation::Tram {
        to_station,
        chainage_m,
        ..
    } = err
    else {
        panic!("{err}");
    };
    assert_eq!(to_station, 2);
    // The check keeps half a step (2.5 mm) plus up to half a sample's head step (2.5 mm).
    let x_at = |margin: f64| {
        let lateral = allowed - r - margin;
        ((lateral + R).powi(2) - R * R).sqrt()
    };
    let (earliest, latest) = (
        ARC_START + x_at(0.005) - head[0],
        ARC_START + x_at(0.0025) - head[0],
    );
    assert!(
        chainage_m >= earliest - 0.01 && chainage_m <= latest + 0.01,
        "fails at {chainage_m:.3} m; by hand between {earliest:.3} and {latest:.3} m ({err})"
    );
    // A tram from no place, or longer than is checked, is refused, not passed.
    let nowhere = station_pose(&d, f64::NAN, 0.0);
    let leg = TramLeg {
        from: &nowhere,
        to_station: 3,
        to_chainage_m: 5.0,
        to_left_m: 0.0,
        boom: q,
    };
    let e = check_tram_safety(&d, &machine, &leg, None, &exact).unwrap_err();
    assert!(e.to_string().contains("is not a place"), "{e}");
    let leg = TramLeg {
        to_chainage_m: 1.0e4,
        ..leg
    };
    let far = TramLeg { from: &from, ..leg };
    let e = check_tram_safety(&d, &machine, &far, None, &exact).unwrap_err();
    assert!(e.to_string().contains("more than is checked"), "{e}");
}

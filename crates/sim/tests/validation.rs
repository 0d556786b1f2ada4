//! Bad parameters are errors that name their field, never panics.

mod common;

use common::rectangle;
use cutmap_core::frames::Point;
use cutmap_sim::{
    Advance, AsBuilt, AsBuiltSpec, Hump, Machine, MultiBeamLidar, Scanner, Scenario, SimError,
    TwoAxisScanner,
};

#[test]
fn two_axis_steps_must_be_multiples_of_the_stepper_step() {
    let ok = TwoAxisScanner::paper_rig();
    assert!(ok.validate().is_ok());
    assert_eq!(ok.alpha_count(), 226);
    assert_eq!(ok.beta_count(), 204);
    assert_eq!(ok.rays(), 46_104);
    for (step, field) in [
        (0.03, "scanner.alpha_step_deg"),
        (0.0, "scanner.alpha_step_deg"),
        (-0.6, "scanner.alpha_step_deg"),
        (0.01, "scanner.alpha_step_deg"),
    ] {
        let s = TwoAxisScanner {
            alpha_step_deg: step,
            ..ok.clone()
        };
        let e = s.validate().unwrap_err();
        assert!(matches!(e, SimError::NotAStepMultiple { .. }), "{e}");
        assert!(e.to_string().starts_with(field), "{e}");
    }
    let s = TwoAxisScanner {
        beta_step_deg: 0.55,
        ..ok.clone()
    };
    assert!(s
        .validate()
        .unwrap_err()
        .to_string()
        .contains("scanner.beta_step_deg"));
    let s = TwoAxisScanner {
        alpha_min_deg: -67.51,
        ..ok.clone()
    };
    assert!(s
        .validate()
        .unwrap_err()
        .to_string()
        .contains("scanner.alpha_min_deg"));
    // Whole multiples with float noise are fine: 0.06 = 3 × 0.02.
    let s = TwoAxisScanner {
        alpha_step_deg: 0.1 - 0.04,
        ..ok.clone()
    };
    assert!(s.validate().is_ok());
    let s = TwoAxisScanner { dropout: 1.5, ..ok };
    assert!(s
        .validate()
        .unwrap_err()
        .to_string()
        .contains("scanner.dropout"));
}

#[test]
fn other_parameters_are_checked() {
    assert!(MultiBeamLidar::with_beams(20)
        .unwrap_err()
        .to_string()
        .contains("scanner.beams"));
    let mut spec = AsBuiltSpec::perfect(0.0, 12.0, 16.0);
    spec.humps.push(Hump {
        chainage_m: 8.0,
        u_m: 3.7,
        length_m: 0.4,
        width_m: 1.0,
        height_m: 0.25,
        ramp_m: 0.3,
    });
    let e = AsBuilt::new(rectangle(), &spec).unwrap_err();
    assert!(e.to_string().starts_with("as_built.humps[0].ramp_m"), "{e}");
    spec.humps[0].ramp_m = 0.1;
    spec.resolution_m = f64::NAN;
    assert!(AsBuilt::new(rectangle(), &spec)
        .unwrap_err()
        .to_string()
        .contains("as_built.resolution_m"));
    spec.resolution_m = 0.02;
    let mut ab = AsBuilt::new(rectangle(), &spec).unwrap();
    let e = ab.advance_face(11.0).unwrap_err();
    assert!(matches!(e, SimError::FaceBackwards { .. }), "{e}");
    ab.advance_face(12.5).unwrap();
    assert_eq!(ab.face_chainage(), 12.5);
    assert!(ab.cut_ball(Point::new(5.0, 0.0, 1.0), -1.0).is_err());
    assert!(ab.cut_ball(Point::new(f64::NAN, 0.0, 1.0), 0.4).is_err());
    let adv = Advance {
        scans: 0,
        ..Advance::paper_rig()
    };
    assert!(adv
        .validate()
        .unwrap_err()
        .to_string()
        .contains("advance.scans"));
}

#[test]
fn lidar_inside_the_body_or_rock_is_a_placement_error() {
    let mut sc = Scenario::paper_rig().unwrap();
    sc.machine.mount = Machine::two_axis_mount([0.0, 0.0, 1.0]);
    let e = sc.run().unwrap_err();
    assert!(matches!(e, SimError::Placement { .. }), "{e}");
    let mut sc = Scenario::paper_rig().unwrap();
    sc.machine.mount = Machine::two_axis_mount([0.8, 0.0, 3.5]);
    sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
        alpha_step_deg: 5.0,
        beta_step_deg: 5.0,
        ..TwoAxisScanner::paper_rig()
    });
    let e = sc.run().unwrap_err();
    assert!(e.to_string().contains("inside rock"), "{e}");
}

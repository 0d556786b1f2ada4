//! `RotationConvention::angles` inverts `RotationConvention::matrix` (property test), so a
//! pose that arrives as a quaternion can be recorded as the machine file's angles.

use cutmap_core::frames::RotationConvention;
use proptest::prelude::*;

fn close(a: &nalgebra::Matrix3<f64>, b: &nalgebra::Matrix3<f64>) -> f64 {
    (a - b).abs().max()
}

proptest! {
    #[test]
    fn angles_invert_the_matrix(
        a in -3.1f64..3.1,
        b in -1.55f64..1.55,
        c in -3.1f64..3.1,
    ) {
        for conv in [RotationConvention::PaperXyz, RotationConvention::YawPitchRoll] {
            let m = conv.matrix([a, b, c]);
            let back = conv.angles(&m);
            // The same angles (away from the poles) and the same matrix.
            prop_assert!((back[0] - a).abs() < 1e-9, "{conv:?} {back:?} vs {a} {b} {c}");
            prop_assert!((back[1] - b).abs() < 1e-9);
            prop_assert!((back[2] - c).abs() < 1e-9);
            prop_assert!(close(&conv.matrix(back), &m) < 1e-12);
        }
    }

    #[test]
    fn at_the_pole_the_matrix_is_kept(a in -3.1f64..3.1, c in -3.1f64..3.1, up in any::<bool>()) {
        let b = if up { std::f64::consts::FRAC_PI_2 } else { -std::f64::consts::FRAC_PI_2 };
        for conv in [RotationConvention::PaperXyz, RotationConvention::YawPitchRoll] {
            let m = conv.matrix([a, b, c]);
            let back = conv.angles(&m);
            prop_assert!(close(&conv.matrix(back), &m) < 1e-7, "{conv:?} {back:?}");
        }
    }
}

#[test]
fn a_known_rotation() {
    // Yaw 90°: X → Y.
    let m = RotationConvention::YawPitchRoll.matrix([90f64.to_radians(), 0.0, 0.0]);
    let v = m * nalgebra::Vector3::new(1.0, 0.0, 0.0);
    assert!((v - nalgebra::Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
    let back = RotationConvention::YawPitchRoll.angles(&m);
    assert!((back[0].to_degrees() - 90.0).abs() < 1e-12);
}

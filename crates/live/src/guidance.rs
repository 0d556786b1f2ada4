//! Machine guidance: where the machine's body stands against the design alignment — its
//! chainage, its lateral offset from the centreline and how its axes turn from the
//! section frame there — and what the operator steers to correct it (the paper's
//! azimuth, pitch and roll compensation; the feed is the chainage to the face).

use serde::Serialize;

use cutmap_core::design::Alignment;
use cutmap_core::frames::{Body, Point, Roadway, Transform};

/// The body against the design at one pose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Guidance {
    /// Chainage of the body origin, m.
    pub chainage_m: f64,
    /// Its offset from the centreline in the section plane, left +, m.
    pub lateral_offset_m: f64,
    /// Its height above the floor centreline, m.
    pub height_m: f64,
    /// The body's forward axis turned from the alignment's tangent, left +, degrees.
    pub heading_error_deg: f64,
    /// … tilted from the design grade, nose up +, degrees.
    pub pitch_error_deg: f64,
    /// The body rolled about its forward axis against the section's up, left side up +,
    /// degrees.
    pub roll_deg: f64,
    /// Distance ahead to the working face from the body origin, m.
    pub to_face_m: Option<f64>,
    /// What to do, in words (0.5° and 5 cm dead bands).
    pub correction: String,
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Guidance of the body at `pose` on `alignment`, with the working face at `face`.
pub fn guidance(
    alignment: &Alignment,
    pose: &Transform<Body, Roadway>,
    face: Option<f64>,
) -> Guidance {
    let at = alignment.locate(pose.apply(Point::new(0.0, 0.0, 0.0)));
    let (_, tx, ty, tz) = alignment.frame_at(at.chainage);
    let fwd = pose.apply_vector([1.0, 0.0, 0.0]);
    let left = pose.apply_vector([0.0, 1.0, 0.0]);
    let up = pose.apply_vector([0.0, 0.0, 1.0]);
    let heading = dot(fwd, ty).atan2(dot(fwd, tx)).to_degrees();
    let pitch = dot(fwd, tz).clamp(-1.0, 1.0).asin().to_degrees();
    let roll = dot(left, tz).atan2(dot(up, tz)).to_degrees();
    // (value, dead band, what it is, unit scale, unit, the way to go when positive, negative)
    let checks = [
        (at.y, 0.05, "move", 100.0, " cm", "right", "left"),
        (heading, 0.5, "turn", 1.0, "°", "right", "left"),
        (pitch, 0.5, "pitch", 1.0, "°", "down", "up"),
        (roll, 0.5, "roll", 1.0, "°", "right side up", "left side up"),
    ];
    let todo: Vec<String> = checks
        .iter()
        .filter(|c| c.0.abs() > c.1)
        .map(|&(v, _, what, scale, unit, pos, neg)| {
            let digits = if unit == " cm" { 0 } else { 1 };
            format!(
                "{what} {:.*}{unit} {}",
                digits,
                v.abs() * scale,
                if v > 0.0 { pos } else { neg }
            )
        })
        .collect();
    Guidance {
        chainage_m: at.chainage,
        lateral_offset_m: at.y,
        height_m: at.z,
        heading_error_deg: heading,
        pitch_error_deg: pitch,
        roll_deg: roll,
        to_face_m: face.map(|f| f - at.chainage),
        correction: if todo.is_empty() {
            "on line".into()
        } else {
            todo.join(", ")
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cutmap_core::frames::RotationConvention;

    /// R = Rz(yaw)·Ry(pitch)·Rx(roll): pitch + is nose down, roll + is left side up.
    fn pose(
        pos: [f64; 3],
        yaw_deg: f64,
        pitch_deg: f64,
        roll_deg: f64,
    ) -> Transform<Body, Roadway> {
        Transform::assume_pose(
            RotationConvention::YawPitchRoll,
            [
                yaw_deg.to_radians(),
                pitch_deg.to_radians(),
                roll_deg.to_radians(),
            ],
            pos,
        )
    }

    #[test]
    fn offsets_and_angles_on_a_straight_match_the_pose() {
        let a = Alignment::straight(50.0).unwrap();
        let g = guidance(&a, &pose([10.0, 0.3, 0.2], 2.0, 0.0, 0.0), Some(12.5));
        assert!((g.chainage_m - 10.0).abs() < 1e-9, "{g:?}");
        assert!((g.lateral_offset_m - 0.3).abs() < 1e-9);
        assert!((g.height_m - 0.2).abs() < 1e-9);
        assert!((g.heading_error_deg - 2.0).abs() < 1e-9, "{g:?}");
        assert!(g.pitch_error_deg.abs() < 1e-9 && g.roll_deg.abs() < 1e-9);
        assert_eq!(g.to_face_m, Some(2.5));
        assert_eq!(g.correction, "move 30 cm right, turn 2.0° right");
        let on = guidance(&a, &pose([5.0, 0.01, 0.0], 0.1, 0.0, 0.0), None);
        assert_eq!(on.correction, "on line");
        let tilted = guidance(&a, &pose([5.0, 0.0, 0.0], 0.0, -1.5, 3.0), None);
        assert!((tilted.pitch_error_deg - 1.5).abs() < 1e-9, "{tilted:?}");
        assert!((tilted.roll_deg - 3.0).abs() < 1e-9, "{tilted:?}");
        assert_eq!(
            tilted.correction,
            "pitch 1.5° down, roll 3.0° right side up"
        );
    }
}

//! The roadheader in the scene: where the lidar is mounted (extrinsics R1, T1) and the
//! boxes of its body, which the scanners see (so masking gets tested). The boom and the
//! head are where the boom's kinematics put them (issue 17: they were boxes at X 3.4–4.2
//! m while the boom's own geometry put the head at 5.8–6.1 m).

use cutmap_core::filter::BodyBox;
use cutmap_core::frames::{Body, Lidar, Point, RotationConvention, Transform};
use cutmap_core::kinematics::{forward, JointState};
use cutmap_core::plan::MachineModel;

use crate::error::{Result, SimError};

/// The machine: lidar mounting and body.
#[derive(Clone, Debug, PartialEq)]
pub struct Machine {
    /// Lidar extrinsics: lidar frame → body frame (SPEC eq. 2).
    pub mount: Transform<Lidar, Body>,
    /// The machine body as boxes of the body frame (X forward, Y left, Z up, origin at
    /// the bottom centre, m).
    pub body: Vec<BodyBox>,
}

/// Boxes the boom arm is drawn with in [`Machine::body_with_boom`].
pub const BOOM_BOXES: usize = 4;

/// Where the default lidar sits in the body frame: on a mast on top of the machine, 2.1 m
/// above the floor, 0.8 m ahead of the body origin, on the centreline.
pub const DEFAULT_LIDAR_POSITION_M: [f64; 3] = [0.8, 0.0, 2.1];

impl Machine {
    /// A roadheader-ish body ([`Machine::default_body`]) with a two-axis scanner mounted
    /// at [`DEFAULT_LIDAR_POSITION_M`] looking forward ([`Machine::two_axis_mount`]).
    pub fn roadheader_two_axis() -> Machine {
        Machine {
            mount: Machine::two_axis_mount(DEFAULT_LIDAR_POSITION_M),
            body: Machine::default_body(),
        }
    }

    /// The same body with a multi-beam lidar (x forward, z up) at
    /// [`DEFAULT_LIDAR_POSITION_M`] ([`Machine::x_forward_mount`]).
    pub fn roadheader_multibeam() -> Machine {
        Machine {
            mount: Machine::x_forward_mount(DEFAULT_LIDAR_POSITION_M),
            body: Machine::default_body(),
        }
    }

    /// Mount for a two-axis scanner (SPEC eq. 1) with y_L forward (body X), z_L up
    /// (body Z) and so x_L to the right (body −Y): positive α turns right. Yaw −90° in the
    /// yaw-pitch-roll convention, lidar centre at `position_m` (body frame, m).
    pub fn two_axis_mount(position_m: [f64; 3]) -> Transform<Lidar, Body> {
        Transform::assume_pose(
            RotationConvention::YawPitchRoll,
            [-std::f64::consts::FRAC_PI_2, 0.0, 0.0],
            position_m,
        )
    }

    /// Mount for a lidar whose own axes are x forward, y left, z up (a spinning
    /// multi-beam unit): no rotation, centre at `position_m` (body frame, m).
    pub fn x_forward_mount(position_m: [f64; 3]) -> Transform<Lidar, Body> {
        Transform::assume_pose(RotationConvention::YawPitchRoll, [0.0; 3], position_m)
    }

    /// The example EBZ-class roadheader's body ([`MachineModel::ebz_class_example`]) with
    /// the boom held at [`Machine::PARKED`] while scanning: see [`Machine::body_with_boom`].
    pub fn default_body() -> Vec<BodyBox> {
        Machine::body_with_boom(&MachineModel::ebz_class_example(), &Machine::PARKED)
    }

    /// Where the boom is held while the machine scans: straight ahead, level, retracted
    /// (the head centre 6.05 m ahead of the body origin and 1.5 m up on the example).
    pub const PARKED: JointState = JointState {
        theta1: 0.0,
        theta2: 0.0,
        d: 0.0,
    };

    /// A roadheader's body, body frame, m, consistent with `machine`'s boom at joint state
    /// `q`: the main body (crawlers, frame, operator deck) behind the lidar, the front
    /// frame under the turntable, the loading apron on the floor ahead of it, the
    /// turntable round the slewing axis (a0 + a1), the boom arm from the lifting pivot to
    /// the head as [`BOOM_BOXES`] boxes (each the bounding box of its stretch of the arm,
    /// radius [`MachineModel::boom_radius_m`]) and the cutting head's ball as its bounding
    /// box. The fixed parts' sizes are estimates for an EBZ-160 class machine (2.6 m
    /// wide crawlers, 3.2 m wide apron).
    pub fn body_with_boom(machine: &MachineModel, q: &JointState) -> Vec<BodyBox> {
        let b = |name: &str, min: [f64; 3], max: [f64; 3]| BodyBox {
            name: name.into(),
            min,
            max,
        };
        let g = &machine.geometry;
        let axis_x = g.a0 + g.a1;
        let pivot = g.boom_pivot(q.theta1);
        let head = forward(g, q);
        let r = g.head_radius;
        let rb = machine.boom_radius_m;
        let front = axis_x - 0.6;
        let mut out = vec![
            b("main_body", [-6.0, -1.3, 0.0], [0.6, 1.3, 1.6]),
            b("front_frame", [0.6, -1.0, 0.0], [front, 1.0, 1.0]),
            b("apron", [front, -1.6, 0.0], [axis_x + 1.2, 1.6, 0.35]),
            b(
                "turntable",
                [front, -0.6, 0.35],
                [axis_x + 0.6, 0.6, pivot[2] - rb],
            ),
        ];
        for k in 0..BOOM_BOXES {
            let (f0, f1) = (
                k as f64 / BOOM_BOXES as f64,
                (k + 1) as f64 / BOOM_BOXES as f64,
            );
            let p = |f: f64| [0, 1, 2].map(|i| pivot[i] + f * (head[i] - pivot[i]));
            let (a, c) = (p(f0), p(f1));
            out.push(b(
                &format!("cutting_boom_{k}"),
                [0, 1, 2].map(|i| a[i].min(c[i]) - rb),
                [0, 1, 2].map(|i| a[i].max(c[i]) + rb),
            ));
        }
        out.push(b("cutting_head", head.map(|v| v - r), head.map(|v| v + r)));
        out
    }

    /// The body boxes grown by `margin_m` on every side: the mask to give the detector
    /// (range noise scatters body returns a little off the boxes).
    pub fn mask(&self, margin_m: f64) -> Vec<BodyBox> {
        self.body
            .iter()
            .map(|b| BodyBox {
                name: b.name.clone(),
                min: [
                    b.min[0] - margin_m,
                    b.min[1] - margin_m,
                    b.min[2] - margin_m,
                ],
                max: [
                    b.max[0] + margin_m,
                    b.max[1] + margin_m,
                    b.max[2] + margin_m,
                ],
            })
            .collect()
    }

    /// The lidar centre in the body frame.
    pub fn lidar_origin(&self) -> Point<Body> {
        Point::from_array(self.mount.translation())
    }

    /// Checks the boxes are ordered and finite, and the lidar is outside all of them.
    pub fn validate(&self) -> Result<()> {
        for (i, b) in self.body.iter().enumerate() {
            for a in 0..3 {
                if !(b.min[a].is_finite() && b.max[a].is_finite() && b.min[a] <= b.max[a]) {
                    return Err(SimError::InvalidValue {
                        field: format!("machine.body[{i}].max_m[{a}]"),
                        value: b.max[a],
                        expected: format!("must be finite and >= min_m[{a}] = {}", b.min[a]),
                    });
                }
            }
        }
        let o = self.mount.translation();
        if !o.iter().all(|v| v.is_finite()) {
            return Err(SimError::Placement {
                field: "machine.mount".into(),
                message: "the lidar position must be finite".into(),
            });
        }
        if let Some(b) = self.body.iter().find(|b| b.contains(o)) {
            return Err(SimError::Placement {
                field: "machine.mount".into(),
                message: format!(
                    "the lidar centre ({:.3}, {:.3}, {:.3}) m lies inside body box `{}`",
                    o[0], o[1], o[2], b.name
                ),
            });
        }
        Ok(())
    }

    /// Distance along a body-frame ray (origin `o`, unit direction `d`) to the nearest
    /// body box, if one is hit within `max_m` (slab test).
    pub fn cast_body(&self, o: [f64; 3], d: [f64; 3], max_m: f64) -> Option<f64> {
        self.cast_body_hit(o, d, max_m).map(|h| h.0)
    }

    /// [`Machine::cast_body`] with the outward normal (body frame) of the box face hit.
    pub fn cast_body_hit(&self, o: [f64; 3], d: [f64; 3], max_m: f64) -> Option<(f64, [f64; 3])> {
        let mut best: Option<(f64, [f64; 3])> = None;
        for b in &self.body {
            let (mut t0, mut t1) = (0.0f64, max_m);
            let mut normal = [0.0; 3];
            let mut hit = true;
            for a in 0..3 {
                if d[a].abs() < 1e-300 {
                    if o[a] < b.min[a] || o[a] > b.max[a] {
                        hit = false;
                        break;
                    }
                } else {
                    let inv = 1.0 / d[a];
                    let (mut ta, mut tb) = ((b.min[a] - o[a]) * inv, (b.max[a] - o[a]) * inv);
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                    }
                    if ta > t0 {
                        t0 = ta;
                        normal = [0.0; 3];
                        normal[a] = -d[a].signum();
                    }
                    t1 = t1.min(tb);
                    if t0 > t1 {
                        hit = false;
                        break;
                    }
                }
            }
            if hit && best.is_none_or(|x| t0 < x.0) {
                best = Some((t0, normal));
            }
        }
        best
    }
}

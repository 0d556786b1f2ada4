//! The machine model the planner works with: boom geometry, joint limits, cylinders,
//! the boom arm's thickness and the crawler speed.

use crate::frames::{Body, Roadway, Transform};
use crate::kinematics::{
    ebz_class_example, BoomGeometry, Cylinders, JointLimits, JointMargin, JointState,
    KinematicsConfig, KinematicsError,
};

/// Everything the planner needs to know about the roadheader's cutting boom.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachineModel {
    /// Boom dimensions and head ball radius, metres (body frame).
    pub geometry: BoomGeometry,
    /// Joint ranges (θ1, θ2 in rad, d in m).
    pub limits: JointLimits,
    /// The slewing pair, the lifting and the telescopic cylinder (strokes in m, speeds
    /// in m/s).
    pub cylinders: Cylinders,
    /// Radius of the boom arm, a cylinder from the lifting pivot to the head centre, m
    /// (0 < radius ≤ head radius). The plan checks it against the outline like the ball.
    pub boom_radius_m: f64,
    /// Crawler speed for tramming between stations, m/s; `None`: tramming cannot be
    /// timed.
    pub tram_speed_m_per_s: Option<f64>,
}

impl MachineModel {
    /// Bundles a machine from its parts. Without a stated boom radius the arm is taken as
    /// thick as the head (the safe side); no crawler speed.
    pub fn new(geometry: BoomGeometry, limits: JointLimits, cylinders: Cylinders) -> MachineModel {
        MachineModel {
            geometry,
            limits,
            cylinders,
            boom_radius_m: geometry.head_radius,
            tram_speed_m_per_s: None,
        }
    }

    /// The example EBZ-class boom of [`cutmap_kinematics::ebz_class_example`] (head ball
    /// radius 0.4 m), with a 0.3 m boom arm radius and a 0.1 m/s (6 m/min) crawler
    /// speed (both estimates, as in `examples/machines/ebz_class.toml`).
    pub fn ebz_class_example() -> MachineModel {
        MachineModel {
            boom_radius_m: 0.3,
            tram_speed_m_per_s: Some(0.1),
            ..ebz_class_example().into()
        }
    }

    /// Builds and validates a machine from the `[boom]` / `[cylinders]` part of a
    /// machine file (degrees in the file, radians in the model).
    pub fn from_config(config: KinematicsConfig) -> Result<MachineModel, KinematicsError> {
        let radius = config.boom.body_radius_m;
        let mut m: MachineModel = config.into_model()?.into();
        if let Some(r) = radius {
            m.boom_radius_m = r;
        }
        Ok(m)
    }

    /// Checks geometry, limits and cylinders, that the cylinders can follow every joint
    /// limit, the boom radius and the crawler speed.
    pub fn validate(&self) -> Result<(), KinematicsError> {
        self.geometry.validate()?;
        self.limits.validate(&self.geometry)?;
        self.cylinders.validate()?;
        self.cylinders.covers(&self.limits)?;
        let b = self.boom_radius_m;
        if !(b.is_finite() && b > 0.0 && b <= self.geometry.head_radius) {
            return Err(KinematicsError::InvalidValue {
                field: "boom_radius_m".into(),
                value: b,
                requirement: format!(
                    "must be > 0 m and at most the head radius {} m",
                    self.geometry.head_radius
                ),
            });
        }
        if let Some(v) = self.tram_speed_m_per_s {
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return Err(KinematicsError::InvalidValue {
                    field: "tram_speed_m_per_s".into(),
                    value: v,
                    requirement: "must be > 0 and at most 10 m/s".into(),
                });
            }
        }
        Ok(())
    }

    /// Head ball radius r, m.
    pub fn head_radius(&self) -> f64 {
        self.geometry.head_radius
    }

    /// The boom's travel state, the state it trams in: slewed straight ahead (θ1 = 0),
    /// level (θ2 = 0, or the nearest lift `margin` inside its range), telescope in (d at
    /// its lower limit plus `margin`). It is also the centre position the planner's
    /// retreats pass through.
    pub fn travel_state(&self, margin: JointMargin) -> JointState {
        let (t_lo, t_hi) = self.limits.theta2;
        JointState::new(
            0.0,
            0.0f64.clamp(t_lo + margin.theta2, t_hi - margin.theta2),
            self.limits.d.0 + margin.d,
        )
    }

    /// Time to tram from `from` to `to` (straight-line distance of the body origins at
    /// the crawler speed), s; `None` without a crawler speed.
    pub fn tram_time_s(
        &self,
        from: &Transform<Body, Roadway>,
        to: &Transform<Body, Roadway>,
    ) -> Option<f64> {
        let (a, b) = (from.translation(), to.translation());
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        self.tram_speed_m_per_s.map(|v| d / v)
    }
}

impl From<(BoomGeometry, JointLimits, Cylinders)> for MachineModel {
    fn from((geometry, limits, cylinders): (BoomGeometry, JointLimits, Cylinders)) -> Self {
        MachineModel::new(geometry, limits, cylinders)
    }
}

//! The machine model the planner works with: boom geometry, joint limits, cylinders.

use crate::kinematics::{
    ebz_class_example, BoomGeometry, Cylinders, JointLimits, KinematicsConfig, KinematicsError,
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
}

impl MachineModel {
    /// Bundles a machine from its parts.
    pub fn new(geometry: BoomGeometry, limits: JointLimits, cylinders: Cylinders) -> MachineModel {
        MachineModel {
            geometry,
            limits,
            cylinders,
        }
    }

    /// The example EBZ-class boom of [`cutmap_kinematics::ebz_class_example`] (head ball
    /// radius 0.4 m).
    pub fn ebz_class_example() -> MachineModel {
        ebz_class_example().into()
    }

    /// Builds and validates a machine from the `[boom]` / `[cylinders]` part of a
    /// machine file (degrees in the file, radians in the model).
    pub fn from_config(config: KinematicsConfig) -> Result<MachineModel, KinematicsError> {
        Ok(config.into_model()?.into())
    }

    /// Checks geometry, limits and cylinders, and that the cylinders can follow every
    /// joint limit.
    pub fn validate(&self) -> Result<(), KinematicsError> {
        self.geometry.validate()?;
        self.limits.validate(&self.geometry)?;
        self.cylinders.validate()?;
        self.cylinders.covers(&self.limits)
    }

    /// Head ball radius r, m.
    pub fn head_radius(&self) -> f64 {
        self.geometry.head_radius
    }
}

impl From<(BoomGeometry, JointLimits, Cylinders)> for MachineModel {
    fn from((geometry, limits, cylinders): (BoomGeometry, JointLimits, Cylinders)) -> Self {
        MachineModel::new(geometry, limits, cylinders)
    }
}

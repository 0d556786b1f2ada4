//! The machine's advance: poses along the alignment, and what a positioning system
//! would report for them.

use cutmap_core::design::Design;
use cutmap_core::frames::{Body, Roadway, RotationConvention, Transform};
use nalgebra::Matrix3;

use crate::error::{positive, within, Result};
use crate::rng::SplitMix64;

/// A sequence of machine stops, one scan each.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Advance {
    /// Chainage of the body origin at the first stop, m.
    pub start_chainage_m: f64,
    /// Advance between stops, m.
    pub step_m: f64,
    /// Number of stops (scans).
    pub scans: usize,
    /// Positioning error limit per axis, m: each of x, y, z is off by a normal error of
    /// standard deviation half this, clipped at ± this.
    pub pose_noise_m: f64,
    /// Attitude error limit per angle (yaw, pitch, roll), degrees, drawn likewise.
    pub pose_noise_deg: f64,
    /// Seed of the pose errors.
    pub seed: u64,
}

/// One stop of the machine, with one reading of the positioning system.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseSample {
    /// Stop number, from 0.
    pub index: usize,
    /// Serial number of the reading (and of the scan taken with it) within the run: it
    /// selects the random streams of the pose error and of the scan's noise. The run's
    /// first scans have serial = stop number; every re-scan and every cut gets a fresh
    /// serial ([`PoseSample::remeasured`]), so a second look from the same stop has its
    /// own noise and its own pose error (issue 17).
    pub serial: u64,
    /// Chainage of the body origin, m.
    pub chainage_m: f64,
    /// Where the machine really is: body origin on the floor centreline, axes along the
    /// section frame (tangent, left, up).
    pub true_pose: Transform<Body, Roadway>,
    /// What the positioning system reports, as a transform.
    pub measured_pose: Transform<Body, Roadway>,
    /// What the positioning system reports, raw: position (m, roadway frame) and
    /// (yaw, pitch, roll) in degrees, [`RotationConvention::YawPitchRoll`].
    pub measured_xyz_ypr: ([f64; 3], [f64; 3]),
}

/// (yaw, pitch, roll), radians, of a rotation `Rz(yaw)·Ry(pitch)·Rx(roll)`.
pub fn yaw_pitch_roll(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    [yaw, pitch, roll]
}

impl Advance {
    /// The paper's three advances: stops at 5, 6 and 7 m, ±2 cm and ±0.3°.
    pub fn paper_rig() -> Advance {
        Advance {
            start_chainage_m: 5.0,
            step_m: 1.0,
            scans: 3,
            pose_noise_m: 0.02,
            pose_noise_deg: 0.3,
            seed: 12,
        }
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<()> {
        within(
            "advance.start_chainage_m",
            self.start_chainage_m,
            -1.0e5,
            1.0e5,
            "m",
        )?;
        within("advance.step_m", self.step_m, -1.0e3, 1.0e3, "m")?;
        positive("advance.scans", self.scans as f64, 1.0e5, "scans")?;
        within("advance.pose_noise_m", self.pose_noise_m, 0.0, 10.0, "m")?;
        within(
            "advance.pose_noise_deg",
            self.pose_noise_deg,
            0.0,
            45.0,
            "°",
        )?;
        Ok(())
    }

    /// The stops along the design's alignment, true and measured (stop k read with
    /// serial k).
    pub fn poses(&self, design: &Design) -> Result<Vec<PoseSample>> {
        self.validate()?;
        Ok((0..self.scans)
            .map(|k| {
                let s = self.start_chainage_m + k as f64 * self.step_m;
                let (c, x, y, z) = design.alignment.frame_at(s);
                let m = Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
                let true_pose = Transform::<Body, Roadway>::assume_matrix(m, c);
                let (measured_pose, measured_xyz_ypr) = self.measure(&true_pose, k as u64);
                PoseSample {
                    index: k,
                    serial: k as u64,
                    chainage_m: s,
                    true_pose,
                    measured_pose,
                    measured_xyz_ypr,
                }
            })
            .collect())
    }

    /// What the positioning system reports for `true_pose` in its reading `serial`: each
    /// coordinate and each of (yaw, pitch, roll) off by its own normal error (σ = half
    /// the limit, clipped at the limit), drawn from the stream (seed, serial). Returns the
    /// transform and the raw (position m, angles degrees).
    pub fn measure(
        &self,
        true_pose: &Transform<Body, Roadway>,
        serial: u64,
    ) -> (Transform<Body, Roadway>, ([f64; 3], [f64; 3])) {
        let clip = |r: &mut SplitMix64, limit: f64| (0.5 * limit * r.normal()).clamp(-limit, limit);
        let ypr = yaw_pitch_roll(&true_pose.rotation());
        let mut r = SplitMix64::stream(self.seed, 0x504f_5345, serial);
        let mut xyz = true_pose.translation();
        for v in &mut xyz {
            *v += clip(&mut r, self.pose_noise_m);
        }
        let mut ypr_m = ypr;
        for a in &mut ypr_m {
            *a += clip(&mut r, self.pose_noise_deg.to_radians());
        }
        let measured = Transform::assume_pose(RotationConvention::YawPitchRoll, ypr_m, xyz);
        (measured, (xyz, ypr_m.map(f64::to_degrees)))
    }
}

impl PoseSample {
    /// The same stop (the machine has not moved: same true pose) read again by the
    /// positioning system as reading `serial` of `advance`: a fresh measured pose.
    pub fn remeasured(&self, advance: &Advance, serial: u64) -> PoseSample {
        let (measured_pose, measured_xyz_ypr) = advance.measure(&self.true_pose, serial);
        PoseSample {
            serial,
            measured_pose,
            measured_xyz_ypr,
            ..self.clone()
        }
    }
}

//! Scanners that ray-cast the as-built roadway: the paper's two-axis rotating platform
//! with a laser range finder, and a spinning multi-beam lidar.
//!
//! Rays start at the lidar centre placed by the machine's *true* pose and the mount; the
//! first of the rock and the machine body is hit. Range noise (normal), dropouts, and the
//! range limits apply per ray, each ray drawing from its own random stream (seed, scan,
//! ray), so the result is the same in any thread order: same seed, same scan, bit for bit.

use cutmap_core::frames::{polar_to_cartesian, Body, Cloud, Lidar, Point, Roadway, Transform};
use rayon::prelude::*;

use crate::asbuilt::{AsBuilt, HitKind};
use crate::error::{positive, within, Result, SimError};
use crate::machine::Machine;
use crate::rng::SplitMix64;

/// The paper platform's minimum stepper step, degrees (1.8° motor, 1/90 worm gear,
/// micro-stepping): every angle is a whole number of these.
pub const MIN_STEP_DEG: f64 = 0.02;

/// The paper's two-axis rotating platform with a laser range finder (SPEC §6). Angles
/// per SPEC eq. 1: α horizontal, β vertical, y_L along α = β = 0. The scan runs column by
/// column: for each α (from `alpha_min_deg` up) β sweeps from `beta_min_deg` up.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TwoAxisScanner {
    /// First horizontal angle α, degrees (a multiple of 0.02°).
    pub alpha_min_deg: f64,
    /// Last horizontal angle α, degrees (inclusive when on the step grid).
    pub alpha_max_deg: f64,
    /// Horizontal step, degrees (a positive multiple of 0.02°).
    pub alpha_step_deg: f64,
    /// First vertical angle β, degrees (a multiple of 0.02°).
    pub beta_min_deg: f64,
    /// Last vertical angle β, degrees.
    pub beta_max_deg: f64,
    /// Vertical step, degrees (a positive multiple of 0.02°).
    pub beta_step_deg: f64,
    /// Standard deviation of the range noise, m.
    pub range_noise_m: f64,
    /// Longest range measured, m (farther: no return).
    pub max_range_m: f64,
    /// Shortest range measured, m (nearer: no return).
    pub min_range_m: f64,
    /// Probability that a ray gives no return.
    pub dropout: f64,
    /// Seed of the noise and dropouts.
    pub seed: u64,
}

impl TwoAxisScanner {
    /// The paper rig's scan: α from −67.5° to +67.5° in 0.6° steps (226 columns), β from
    /// −50° to +51.5° in 0.5° steps (204 rows): 226 × 204 = 46,104 rays, the paper's
    /// points per scan; in a closed roadway with no dropouts every ray returns. Range
    /// noise 5 mm (1σ), 0.3–80 m.
    pub fn paper_rig() -> TwoAxisScanner {
        TwoAxisScanner {
            alpha_min_deg: -67.5,
            alpha_max_deg: 67.5,
            alpha_step_deg: 0.6,
            beta_min_deg: -50.0,
            beta_max_deg: 51.5,
            beta_step_deg: 0.5,
            range_noise_m: 0.005,
            max_range_m: 80.0,
            min_range_m: 0.3,
            dropout: 0.0,
            seed: 46_104,
        }
    }

    /// Checks every setting; steps and start angles must be whole multiples of 0.02°.
    pub fn validate(&self) -> Result<()> {
        let f = |n: &str| format!("scanner.{n}");
        within(&f("alpha_min_deg"), self.alpha_min_deg, -180.0, 180.0, "°")?;
        within(
            &f("alpha_max_deg"),
            self.alpha_max_deg,
            self.alpha_min_deg,
            180.0,
            "° (>= alpha_min_deg)",
        )?;
        within(&f("beta_min_deg"), self.beta_min_deg, -90.0, 90.0, "°")?;
        within(
            &f("beta_max_deg"),
            self.beta_max_deg,
            self.beta_min_deg,
            90.0,
            "° (>= beta_min_deg)",
        )?;
        step_multiple(&f("alpha_step_deg"), self.alpha_step_deg, true)?;
        step_multiple(&f("beta_step_deg"), self.beta_step_deg, true)?;
        step_multiple(&f("alpha_min_deg"), self.alpha_min_deg, false)?;
        step_multiple(&f("beta_min_deg"), self.beta_min_deg, false)?;
        check_ranges(
            "scanner",
            self.range_noise_m,
            self.min_range_m,
            self.max_range_m,
            self.dropout,
        )?;
        if self.alpha_count() * self.beta_count() > 50_000_000 {
            return Err(SimError::InvalidValue {
                field: f("alpha_step_deg"),
                value: self.alpha_step_deg,
                expected: "too many rays (over 50 million per scan)".into(),
            });
        }
        Ok(())
    }

    /// Number of α columns.
    pub fn alpha_count(&self) -> usize {
        count(self.alpha_min_deg, self.alpha_max_deg, self.alpha_step_deg)
    }
    /// Number of β rows.
    pub fn beta_count(&self) -> usize {
        count(self.beta_min_deg, self.beta_max_deg, self.beta_step_deg)
    }
    /// Rays per scan (α columns × β rows).
    pub fn rays(&self) -> usize {
        self.alpha_count() * self.beta_count()
    }
    /// The α and β angles, radians, each computed from its whole stepper count.
    pub fn angles_rad(&self) -> (Vec<f64>, Vec<f64>) {
        let grid = |min: f64, step: f64, n: usize| -> Vec<f64> {
            let k0 = (min / MIN_STEP_DEG).round() as i64;
            let dk = (step / MIN_STEP_DEG).round() as i64;
            (0..n as i64)
                .map(|i| ((k0 + i * dk) as f64 * MIN_STEP_DEG).to_radians())
                .collect()
        };
        (
            grid(self.alpha_min_deg, self.alpha_step_deg, self.alpha_count()),
            grid(self.beta_min_deg, self.beta_step_deg, self.beta_count()),
        )
    }
}

fn count(min: f64, max: f64, step: f64) -> usize {
    if step.is_nan() || step <= 0.0 || max.is_nan() || min.is_nan() || max < min {
        return 0;
    }
    ((max - min) / step + 1e-9).floor() as usize + 1
}

fn step_multiple(field: &str, v: f64, positive_step: bool) -> Result<()> {
    let k = v / MIN_STEP_DEG;
    let ok = v.is_finite()
        && (k - k.round()).abs() < 1e-6 * k.abs().max(1.0)
        && (!positive_step || k.round() >= 1.0);
    if ok {
        Ok(())
    } else {
        Err(SimError::NotAStepMultiple {
            field: field.into(),
            value_deg: v,
            min_step_deg: MIN_STEP_DEG,
        })
    }
}

fn check_ranges(p: &str, noise: f64, min: f64, max: f64, dropout: f64) -> Result<()> {
    within(&format!("{p}.range_noise_m"), noise, 0.0, 1.0, "m")?;
    within(&format!("{p}.min_range_m"), min, 0.0, 1.0e3, "m")?;
    within(
        &format!("{p}.max_range_m"),
        max,
        min + 1e-3,
        1.0e4,
        "m (> min_range_m)",
    )?;
    within(&format!("{p}.dropout"), dropout, 0.0, 1.0, "(probability)")?;
    Ok(())
}

/// A spinning multi-beam lidar. Its own frame: x forward, y left, z up; beam elevations
/// evenly spread over `vertical_fov_deg`, azimuth φ from +x towards +y in steps of
/// `horizontal_resolution_deg` over one full turn. One scan is one revolution
/// (1 / `rate_hz` s), ordered by firing: azimuth by azimuth, all beams bottom-up.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MultiBeamLidar {
    /// Number of beams: 16, 32, 64 or 128.
    pub beams: u32,
    /// Lowest and highest beam elevation, degrees.
    pub vertical_fov_deg: (f64, f64),
    /// Azimuth step, degrees.
    pub horizontal_resolution_deg: f64,
    /// Revolutions per second, Hz.
    pub rate_hz: f64,
    /// Standard deviation of the range noise, m.
    pub range_noise_m: f64,
    /// Longest range measured, m.
    pub max_range_m: f64,
    /// Shortest range measured, m.
    pub min_range_m: f64,
    /// Probability that a ray gives no return.
    pub dropout: f64,
    /// Seed of the noise and dropouts.
    pub seed: u64,
}

impl MultiBeamLidar {
    /// A typical unit with `beams` beams at 10 Hz and 0.2° azimuth steps (1,800 per
    /// turn): 16 beams over ±15°, 32 over −25°…+15°, 64 and 128 over ±22.5°; 2 cm range
    /// noise, 0.5–100 m.
    pub fn with_beams(beams: u32) -> Result<MultiBeamLidar> {
        let fov = match beams {
            16 => (-15.0, 15.0),
            32 => (-25.0, 15.0),
            64 | 128 => (-22.5, 22.5),
            _ => {
                return Err(SimError::InvalidValue {
                    field: "scanner.beams".into(),
                    value: beams as f64,
                    expected: "must be 16, 32, 64 or 128".into(),
                })
            }
        };
        Ok(MultiBeamLidar {
            beams,
            vertical_fov_deg: fov,
            horizontal_resolution_deg: 0.2,
            rate_hz: 10.0,
            range_noise_m: 0.02,
            max_range_m: 100.0,
            min_range_m: 0.5,
            dropout: 0.0,
            seed: beams as u64,
        })
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<()> {
        if ![16, 32, 64, 128].contains(&self.beams) {
            return Err(SimError::InvalidValue {
                field: "scanner.beams".into(),
                value: self.beams as f64,
                expected: "must be 16, 32, 64 or 128".into(),
            });
        }
        within(
            "scanner.vertical_fov_deg[0]",
            self.vertical_fov_deg.0,
            -90.0,
            90.0,
            "°",
        )?;
        within(
            "scanner.vertical_fov_deg[1]",
            self.vertical_fov_deg.1,
            self.vertical_fov_deg.0,
            90.0,
            "° (>= the lowest beam)",
        )?;
        within(
            "scanner.horizontal_resolution_deg",
            self.horizontal_resolution_deg,
            0.01,
            45.0,
            "°",
        )?;
        positive("scanner.rate_hz", self.rate_hz, 100.0, "Hz")?;
        check_ranges(
            "scanner",
            self.range_noise_m,
            self.min_range_m,
            self.max_range_m,
            self.dropout,
        )
    }
    /// Azimuth columns per revolution.
    pub fn columns(&self) -> usize {
        (360.0 / self.horizontal_resolution_deg).round().max(1.0) as usize
    }
    /// Beam elevations, degrees, bottom-up.
    pub fn elevations_deg(&self) -> Vec<f64> {
        let (a, b) = self.vertical_fov_deg;
        let n = self.beams.max(1) as usize;
        (0..n)
            .map(|k| {
                if n == 1 {
                    a
                } else {
                    a + (b - a) * k as f64 / (n - 1) as f64
                }
            })
            .collect()
    }
    /// Rays per revolution.
    pub fn rays(&self) -> usize {
        self.columns() * self.beams as usize
    }
    /// Rays per second at the rate.
    pub fn rays_per_second(&self) -> f64 {
        self.rays() as f64 * self.rate_hz
    }
}

/// The rays of one scan and how they are measured.
struct RaySet {
    /// Unit directions, lidar frame.
    dirs: Vec<[f64; 3]>,
    /// (α, β) of each ray for a two-axis scanner.
    polar_angles: Option<Vec<(f64, f64)>>,
    noise: f64,
    range: (f64, f64),
    dropout: f64,
    seed: u64,
    duration: Option<f64>,
}

/// A scanner of the rig.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Scanner {
    /// The paper's two-axis rotating platform.
    TwoAxis(TwoAxisScanner),
    /// A spinning multi-beam lidar.
    MultiBeam(MultiBeamLidar),
}

/// One raw two-axis measurement (SPEC eq. 1 inputs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolarReturn {
    /// Measured range d, m.
    pub range_m: f64,
    /// Horizontal angle α, rad.
    pub alpha_rad: f64,
    /// Vertical angle β, rad.
    pub beta_rad: f64,
}

/// A simulated scan.
#[derive(Clone, Debug)]
pub struct SimScan {
    /// The returns, lidar frame, m.
    pub cloud: Cloud<Lidar>,
    /// What each point hit (ground truth), in cloud order.
    pub kinds: Vec<HitKind>,
    /// For a two-axis scanner the raw (d, α, β) of each point, in cloud order; empty for
    /// a multi-beam lidar.
    pub polar: Vec<PolarReturn>,
    /// Rays cast (returns + dropouts + no-returns).
    pub rays: usize,
    /// The machine's true pose during the scan.
    pub true_pose: Transform<Body, Roadway>,
    /// The pose the positioning system reported (what the detector should be given).
    pub measured_pose: Transform<Body, Roadway>,
    /// The lidar centre in the roadway frame (true).
    pub scanner_origin_roadway: Point<Roadway>,
    /// Duration of the scan, s (a multi-beam revolution; `None` for the two-axis
    /// platform, whose stepping speed is not modelled).
    pub duration_s: Option<f64>,
}

impl Scanner {
    /// Checks the scanner's settings.
    pub fn validate(&self) -> Result<()> {
        match self {
            Scanner::TwoAxis(s) => s.validate(),
            Scanner::MultiBeam(s) => s.validate(),
        }
    }

    /// Rays per scan.
    pub fn rays(&self) -> usize {
        match self {
            Scanner::TwoAxis(s) => s.rays(),
            Scanner::MultiBeam(s) => s.rays(),
        }
    }

    /// Scans `as_built` with the machine at `true_pose`; `scan_index` selects the random
    /// stream (scan k of a run). `measured_pose` is only recorded in the result.
    pub fn scan(
        &self,
        as_built: &AsBuilt,
        machine: &Machine,
        true_pose: &Transform<Body, Roadway>,
        measured_pose: &Transform<Body, Roadway>,
        scan_index: u64,
    ) -> Result<SimScan> {
        self.validate()?;
        machine.validate()?;
        let to_roadway = machine.mount.then(true_pose);
        let origin = to_roadway.apply(Point::<Lidar>::new(0.0, 0.0, 0.0));
        if !as_built.is_free(origin) {
            return Err(SimError::Placement {
                field: "machine.mount".into(),
                message: format!("the lidar centre {origin:?} is inside rock"),
            });
        }
        let RaySet {
            dirs,
            polar_angles,
            noise,
            range,
            dropout,
            seed,
            duration,
        } = match self {
            Scanner::TwoAxis(s) => {
                let (al, be) = s.angles_rad();
                let mut dirs = Vec::with_capacity(al.len() * be.len());
                let mut ang = Vec::with_capacity(al.len() * be.len());
                for &a in &al {
                    for &b in &be {
                        dirs.push(polar_to_cartesian(1.0, a, b).to_array());
                        ang.push((a, b));
                    }
                }
                RaySet {
                    dirs,
                    polar_angles: Some(ang),
                    noise: s.range_noise_m,
                    range: (s.min_range_m, s.max_range_m),
                    dropout: s.dropout,
                    seed: s.seed,
                    duration: None,
                }
            }
            Scanner::MultiBeam(m) => {
                let el: Vec<(f64, f64)> = m
                    .elevations_deg()
                    .iter()
                    .map(|e| e.to_radians().sin_cos())
                    .collect();
                let n = m.columns();
                let mut dirs = Vec::with_capacity(n * el.len());
                for c in 0..n {
                    let (sp, cp) = (c as f64 * 360.0 / n as f64).to_radians().sin_cos();
                    for &(se, ce) in &el {
                        dirs.push([ce * cp, ce * sp, se]);
                    }
                }
                RaySet {
                    dirs,
                    polar_angles: None,
                    noise: m.range_noise_m,
                    range: (m.min_range_m, m.max_range_m),
                    dropout: m.dropout,
                    seed: m.seed,
                    duration: Some(1.0 / m.rate_hz),
                }
            }
        };
        let o_body = machine.mount.translation();
        let results: Vec<Option<(f64, HitKind)>> = dirs
            .par_iter()
            .enumerate()
            .map(|(i, d_l)| {
                let mut rng = SplitMix64::stream(seed, scan_index, i as u64);
                let drop = rng.next_f64() < dropout;
                let noise_v = rng.normal() * noise;
                let d_body = machine.mount.apply_vector(*d_l);
                let body_t = machine.cast_body(o_body, d_body, range.1);
                let d_road = to_roadway.apply_vector(*d_l);
                let rock_t = as_built.cast_ray(origin, d_road, body_t.unwrap_or(range.1));
                let hit = match (rock_t, body_t) {
                    (Some(h), Some(b)) if b < h.range_m => Some((b, HitKind::Body)),
                    (Some(h), _) => Some((h.range_m, h.kind)),
                    (None, Some(b)) => Some((b, HitKind::Body)),
                    (None, None) => None,
                };
                let (t, kind) = hit?;
                if drop {
                    return None;
                }
                let r = t + noise_v;
                (r >= range.0 && r <= range.1).then_some((r, kind))
            })
            .collect();
        let mut xyz = Vec::with_capacity(results.len());
        let mut kinds = Vec::with_capacity(results.len());
        let mut polar = Vec::new();
        for (i, res) in results.iter().enumerate() {
            let Some((r, kind)) = *res else { continue };
            match &polar_angles {
                Some(ang) => {
                    let (a, b) = ang[i];
                    xyz.push(polar_to_cartesian(r, a, b).to_array());
                    polar.push(PolarReturn {
                        range_m: r,
                        alpha_rad: a,
                        beta_rad: b,
                    });
                }
                None => {
                    let d = dirs[i];
                    xyz.push([r * d[0], r * d[1], r * d[2]]);
                }
            }
            kinds.push(kind);
        }
        Ok(SimScan {
            cloud: Cloud::assume_frame(xyz),
            kinds,
            polar,
            rays: dirs.len(),
            true_pose: *true_pose,
            measured_pose: *measured_pose,
            scanner_origin_roadway: origin,
            duration_s: duration,
        })
    }
}

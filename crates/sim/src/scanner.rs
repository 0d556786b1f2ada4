//! Scanners that ray-cast the as-built roadway: the paper's two-axis rotating platform
//! with a laser range finder, and a spinning multi-beam lidar.
//!
//! Rays start at the lidar centre placed by the machine's *true* pose and the mount; the
//! first of the rock and the machine body is hit. How a return is formed ([`ReturnModel`],
//! issue 17): range noise whose σ grows with range and with the angle of incidence,
//! dropouts, mixed pixels where the beam's footprint straddles a depth step (the edge of
//! the machine against the wall), and the range limits. Each ray draws from its own
//! random stream (seed, scan serial, ray), so the result is the same in any thread
//! order: same seed, same scan serial, same scan, bit for bit; a re-scan takes a new
//! serial and so new noise.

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
    /// How returns are formed beyond σ0 = `range_noise_m` (absent: the old model, a thin
    /// beam with constant noise).
    #[serde(default)]
    pub returns: ReturnModel,
    /// Stepper rate of both axes, full steps per second (one step = [`MIN_STEP_DEG`] at
    /// the output); 0 = the scan's time is not modelled.
    #[serde(default)]
    pub step_rate_hz: f64,
    /// Range measurements per second of the range finder; 0 = not modelled.
    #[serde(default)]
    pub measure_rate_hz: f64,
}

/// How a return is formed from the rays' geometry, shared by the scanners. All zeros (the
/// default) is a thin beam with constant noise σ0.
///
/// **Noise.** The range error is normal with
/// σ(r, θ) = (σ0 + k_r·r) / max(cos θ, cos θ_max), r the range, θ the angle between the
/// ray and the surface normal at the hit, σ0 the scanner's `range_noise_m`. The growth
/// with range stands for the weaker echo far away (datasheets state an accuracy that
/// grows with range, e.g. Hokuyo UTM-30LX ±30 mm to 10 m, ±50 mm to 30 m); the 1/cos θ
/// for the footprint's elongation on a slanted surface, which spreads the echo in time
/// (Soudarissanane et al., 2011, *ISPRS J. Photogramm.* 66(4), "Scanning geometry:
/// influencing factor on the quality of terrestrial laser scanning points", measured
/// noise growing with 1/cos θ). Beyond θ_max the echo is taken to be as at θ_max: the
/// bound keeps σ finite at grazing rays (θ_max = 0: no incidence term).
///
/// **Mixed pixels.** The beam has a footprint of diameter `beam_exit_diameter_m` +
/// r·`beam_divergence_mrad`/1000. Where the footprint straddles a depth step — its
/// samples' ranges fall into groups more than [`MIXED_STEP_M`] apart — the range finder
/// sees both
/// echoes within its range resolution and, with probability `mixed_pixel_probability`,
/// returns their mix: the mean of the footprint's samples weighted by 1/r² (an echo's
/// power falls with the square of its range), a point hanging between the two surfaces.
/// Otherwise it returns the centre's range. The footprint is sampled (centre and 8 rays
/// on its rim, so a straight edge within 0.92 of its radius is always seen; a corner
/// poking less far in may be missed) only for rays with a grid neighbour within the
/// footprint's reach beyond a step from them: an edge inside a footprint always has a
/// ray on its other side there, so the cost stays with the few rays at edges.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ReturnModel {
    /// k_r: growth of the noise's σ with range, m per m of range.
    pub range_noise_per_m: f64,
    /// θ_max: incidence angle beyond which σ stops growing, degrees (0: no incidence term;
    /// below 90).
    pub incidence_limit_deg: f64,
    /// Full-angle beam divergence, mrad (0 with a 0 exit diameter: a thin beam, no mixed
    /// pixels).
    pub beam_divergence_mrad: f64,
    /// Beam diameter at the exit aperture, m.
    pub beam_exit_diameter_m: f64,
    /// Probability that a footprint straddling a depth step returns the mixed range.
    pub mixed_pixel_probability: f64,
}

/// Depth step (spread of a footprint's sample ranges) beyond which a return can be mixed,
/// m: about the range resolution of a phase or pulse range finder, closer echoes merge
/// into one surface point whatever the model.
pub const MIXED_STEP_M: f64 = 0.05;

/// Samples on the footprint's rim (besides its centre).
const RIM_SAMPLES: usize = 8;

impl ReturnModel {
    /// The paper rig's range finder. The paper does not name it, so these are estimates
    /// typical of an industrial laser distance sensor of its class (visible-red,
    /// phase/ToF, 0.05–80 m; datasheets quote about ±1–3 mm repeatability at 10 m and
    /// 0.3–0.6 mrad divergence): σ0 = 5 mm (the scanner's `range_noise_m`), k_r = 0.5 mm
    /// per m (σ 9 mm at 8 m), θ_max = 75° (σ at most 3.9 × at grazing rays), divergence
    /// 0.5 mrad with a 3 mm exit beam (a 6.5 mm footprint at 7 m), mixed returns with
    /// probability 0.5 when the footprint straddles a step.
    pub fn paper_rig() -> ReturnModel {
        ReturnModel {
            range_noise_per_m: 0.0005,
            incidence_limit_deg: 75.0,
            beam_divergence_mrad: 0.5,
            beam_exit_diameter_m: 0.003,
            mixed_pixel_probability: 0.5,
        }
    }

    /// A spinning multi-beam unit: 3 mrad divergence (the larger, horizontal figure of
    /// the Velodyne VLS-128 user manual, Table F-1: 3.0 mrad horizontal, 1.5 mrad
    /// vertical), a 10 mm exit beam (estimate), θ_max 75°, no growth with range beyond
    /// the stated ±2 cm class accuracy (estimate), mixed returns with probability 0.5
    /// (estimate; strongest-return mode).
    pub fn multibeam() -> ReturnModel {
        ReturnModel {
            range_noise_per_m: 0.0,
            incidence_limit_deg: 75.0,
            beam_divergence_mrad: 3.0,
            beam_exit_diameter_m: 0.01,
            mixed_pixel_probability: 0.5,
        }
    }

    /// Checks every setting (`p` names the scanner in errors).
    pub fn validate(&self, p: &str) -> Result<()> {
        within(
            &format!("{p}.returns.range_noise_per_m"),
            self.range_noise_per_m,
            0.0,
            0.1,
            "m per m",
        )?;
        within(
            &format!("{p}.returns.incidence_limit_deg"),
            self.incidence_limit_deg,
            0.0,
            89.0,
            "°",
        )?;
        within(
            &format!("{p}.returns.beam_divergence_mrad"),
            self.beam_divergence_mrad,
            0.0,
            50.0,
            "mrad",
        )?;
        within(
            &format!("{p}.returns.beam_exit_diameter_m"),
            self.beam_exit_diameter_m,
            0.0,
            0.1,
            "m",
        )?;
        within(
            &format!("{p}.returns.mixed_pixel_probability"),
            self.mixed_pixel_probability,
            0.0,
            1.0,
            "(probability)",
        )?;
        Ok(())
    }

    /// σ of the range noise at range `r_m` and cos θ `cos_incidence`, given σ0, m.
    pub fn sigma(&self, sigma0_m: f64, r_m: f64, cos_incidence: f64) -> f64 {
        let floor = self.incidence_limit_deg.to_radians().cos();
        (sigma0_m + self.range_noise_per_m * r_m) / cos_incidence.abs().max(floor)
    }

    /// Angular radius of the footprint at range `r_m`, rad.
    fn footprint_half_angle(&self, r_m: f64) -> f64 {
        0.5e-3 * self.beam_divergence_mrad + 0.5 * self.beam_exit_diameter_m / r_m.max(1e-3)
    }

    /// True if the footprint is wide enough and mixing can happen.
    fn mixes(&self) -> bool {
        self.mixed_pixel_probability > 0.0
            && (self.beam_divergence_mrad > 0.0 || self.beam_exit_diameter_m > 0.0)
    }
}

impl TwoAxisScanner {
    /// The paper rig's scan: α from −67.5° to +67.5° in 0.6° steps (226 columns), β from
    /// −50° to +51.5° in 0.5° steps (204 rows): 226 × 204 = 46,104 rays, the paper's
    /// points per scan. Range noise σ0 5 mm, 0.3–80 m, [`ReturnModel::paper_rig`], and
    /// 0.3 % dropouts (an estimate: dark, wet or dusty spots of a coal roadway that give
    /// no echo), so a scan returns about 45,960 points.
    ///
    /// Timing (estimates; the paper gives no scan time): stop-and-go, the stepper at
    /// 2,000 full steps/s (40°/s at the output through the 1:90 worm gear: a 1.8° hybrid
    /// stepper well below its pull-out rate) and the range finder at 100 measurements/s
    /// (an industrial laser distance sensor's fast mode) — see
    /// [`TwoAxisScanner::scan_time_s`]: 1,605 s (27 min) per scan.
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
            dropout: 0.003,
            seed: 46_104,
            returns: ReturnModel::paper_rig(),
            step_rate_hz: 2000.0,
            measure_rate_hz: 100.0,
        }
    }

    /// Time of one scan, s, if both rates are set. Stop-and-go in the scan's order: in
    /// every column β steps row by row, stopping for one measurement at each row; between
    /// columns α steps one column while β flies back to its first row (the longer of the
    /// two), both at `step_rate_hz`. Acceleration ramps are not modelled (a lower bound).
    /// Paper rig: 226 × [203 × 25 steps / 2,000 Hz + 204 / 100 Hz] + 225 × 5,075 steps /
    /// 2,000 Hz = 226 × 4.578 s + 571 s = 1,605 s.
    pub fn scan_time_s(&self) -> Option<f64> {
        if self.step_rate_hz <= 0.0 || self.measure_rate_hz <= 0.0 {
            return None;
        }
        let steps = |deg: f64| (deg / MIN_STEP_DEG).round();
        let (na, nb) = (self.alpha_count() as f64, self.beta_count() as f64);
        if na < 1.0 || nb < 1.0 {
            return Some(0.0);
        }
        let column =
            (nb - 1.0) * steps(self.beta_step_deg) / self.step_rate_hz + nb / self.measure_rate_hz;
        let flyback = steps(self.beta_step_deg * (nb - 1.0));
        let between = steps(self.alpha_step_deg).max(flyback) / self.step_rate_hz;
        Some(na * column + (na - 1.0) * between)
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
        self.returns.validate("scanner")?;
        within(&f("step_rate_hz"), self.step_rate_hz, 0.0, 1.0e6, "steps/s")?;
        within(
            &f("measure_rate_hz"),
            self.measure_rate_hz,
            0.0,
            1.0e7,
            "Hz",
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
    /// How returns are formed beyond σ0 = `range_noise_m` (absent: the old model).
    #[serde(default)]
    pub returns: ReturnModel,
}

impl MultiBeamLidar {
    /// A typical unit with `beams` beams at 10 Hz and 0.2° azimuth steps (1,800 per
    /// turn): 16 beams over ±15°, 32 over −25°…+15°, 64 and 128 over ±22.5°; 2 cm range
    /// noise, 0.5–100 m, [`ReturnModel::multibeam`], no dropouts.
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
            returns: ReturnModel::multibeam(),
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
        )?;
        self.returns.validate("scanner")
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
    /// Shape of the scan grid: (outer, inner), ray i at (i / inner, i % inner).
    grid: (usize, usize),
    /// Angle between each ray and its nearest grid neighbour, rad.
    step_rad: Vec<f64>,
    noise: f64,
    returns: ReturnModel,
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
    /// What each point hit (ground truth), in cloud order; a mixed return has its
    /// footprint centre's kind.
    pub kinds: Vec<HitKind>,
    /// True for a mixed return (between two surfaces, [`ReturnModel`]), in cloud order.
    pub mixed: Vec<bool>,
    /// The true range along the ray to what its centre hit, m, in cloud order (for tests
    /// of the noise: measured − true).
    pub true_range_m: Vec<f64>,
    /// cos of the angle of incidence at the centre's hit, in cloud order.
    pub cos_incidence: Vec<f64>,
    /// The scan's serial within its run (selects its random streams).
    pub serial: u64,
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
    /// Duration of the scan, s (a multi-beam revolution; the two-axis platform's
    /// [`TwoAxisScanner::scan_time_s`], `None` if its rates are not set).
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

    /// σ0, the range noise at zero range and normal incidence, m.
    pub fn range_noise_m(&self) -> f64 {
        match self {
            Scanner::TwoAxis(s) => s.range_noise_m,
            Scanner::MultiBeam(s) => s.range_noise_m,
        }
    }

    /// Scans `as_built` with the machine at `true_pose`; `serial` (the scan's serial
    /// number in its run) selects the random streams. `measured_pose` is only recorded in
    /// the result.
    pub fn scan(
        &self,
        as_built: &AsBuilt,
        machine: &Machine,
        true_pose: &Transform<Body, Roadway>,
        measured_pose: &Transform<Body, Roadway>,
        serial: u64,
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
        let rays = self.ray_set();
        let caster = Caster {
            as_built,
            machine,
            to_roadway: &to_roadway,
            origin: origin.to_array(),
            max_range: rays.range.1,
        };
        // The footprints' centres first, then the footprints of rays at depth steps.
        let centres: Vec<Option<Hit>> = rays
            .dirs
            .par_iter()
            .map(|d| caster.cast(*d, [0.0; 3]))
            .collect();
        let m = rays.returns;
        // A ray is at a depth step if a ray of the grid within its footprint's reach (a
        // square of grid neighbours covering the footprint plus one grid step, so that
        // corners count too) lies beyond a step from it.
        let at_step = |i: usize| -> bool {
            let Some(c) = &centres[i] else { return false };
            let (no, ni) = rays.grid;
            let (a, b) = (i / ni, i % ni);
            let foot = m.footprint_half_angle(c.range);
            let reach = ((foot / rays.step_rad[i]).ceil() as usize + 1).min(32);
            let beyond = |j: usize| match &centres[j] {
                Some(y) => (c.range - y.range).abs() > MIXED_STEP_M,
                None => true,
            };
            (a.saturating_sub(reach)..(a + reach + 1).min(no)).any(|aa| {
                (b.saturating_sub(reach)..(b + reach + 1).min(ni)).any(|bb| beyond(aa * ni + bb))
            })
        };
        let results: Vec<Option<Return>> = (0..rays.dirs.len())
            .into_par_iter()
            .map(|i| {
                let mut rng = SplitMix64::stream(rays.seed, serial, i as u64);
                let drop = rng.next_f64() < rays.dropout;
                let z = rng.normal();
                let mix_draw = rng.next_f64();
                let c = centres[i]?;
                if drop {
                    return None;
                }
                let mut range = c.range;
                let mut mixed = false;
                if m.mixes() && mix_draw < m.mixed_pixel_probability && at_step(i) {
                    if let Some(r) = caster.footprint_mix(rays.dirs[i], &c, &m) {
                        range = r;
                        mixed = true;
                    }
                }
                let r = range + z * m.sigma(rays.noise, range, c.cos_incidence);
                (r >= rays.range.0 && r <= rays.range.1).then_some(Return {
                    range: r,
                    hit: c,
                    mixed,
                })
            })
            .collect();
        let n = results.iter().flatten().count();
        let mut xyz = Vec::with_capacity(n);
        let mut kinds = Vec::with_capacity(n);
        let mut mixed = Vec::with_capacity(n);
        let mut true_range_m = Vec::with_capacity(n);
        let mut cos_incidence = Vec::with_capacity(n);
        let mut polar = Vec::new();
        for (i, res) in results.iter().enumerate() {
            let Some(ret) = res else { continue };
            let r = ret.range;
            match &rays.polar_angles {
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
                    let d = rays.dirs[i];
                    xyz.push([r * d[0], r * d[1], r * d[2]]);
                }
            }
            kinds.push(ret.hit.kind);
            mixed.push(ret.mixed);
            true_range_m.push(ret.hit.range);
            cos_incidence.push(ret.hit.cos_incidence);
        }
        Ok(SimScan {
            cloud: Cloud::assume_frame(xyz),
            kinds,
            mixed,
            true_range_m,
            cos_incidence,
            serial,
            polar,
            rays: rays.dirs.len(),
            true_pose: *true_pose,
            measured_pose: *measured_pose,
            scanner_origin_roadway: origin,
            duration_s: rays.duration,
        })
    }

    /// The scan's rays and how they are measured.
    fn ray_set(&self) -> RaySet {
        match self {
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
                let (da, db) = (s.alpha_step_deg.to_radians(), s.beta_step_deg.to_radians());
                let step_rad = ang.iter().map(|&(_, b)| (da * b.cos()).min(db)).collect();
                RaySet {
                    dirs,
                    polar_angles: Some(ang),
                    grid: (al.len(), be.len()),
                    step_rad,
                    noise: s.range_noise_m,
                    returns: s.returns,
                    range: (s.min_range_m, s.max_range_m),
                    dropout: s.dropout,
                    seed: s.seed,
                    duration: s.scan_time_s(),
                }
            }
            Scanner::MultiBeam(m) => {
                let el: Vec<(f64, f64)> = m
                    .elevations_deg()
                    .iter()
                    .map(|e| e.to_radians().sin_cos())
                    .collect();
                let n = m.columns();
                let (lo, hi) = m.vertical_fov_deg;
                let dv = if m.beams > 1 {
                    ((hi - lo) / (m.beams - 1) as f64).to_radians()
                } else {
                    std::f64::consts::PI
                };
                let dh = (360.0 / n as f64).to_radians();
                let mut dirs = Vec::with_capacity(n * el.len());
                let mut step_rad = Vec::with_capacity(n * el.len());
                for c in 0..n {
                    let (sp, cp) = (c as f64 * 360.0 / n as f64).to_radians().sin_cos();
                    for &(se, ce) in &el {
                        dirs.push([ce * cp, ce * sp, se]);
                        step_rad.push((dh * ce).min(dv).max(1e-6));
                    }
                }
                RaySet {
                    dirs,
                    polar_angles: None,
                    grid: (n, el.len()),
                    step_rad,
                    noise: m.range_noise_m,
                    returns: m.returns,
                    range: (m.min_range_m, m.max_range_m),
                    dropout: m.dropout,
                    seed: m.seed,
                    duration: Some(1.0 / m.rate_hz),
                }
            }
        }
    }
}

/// What a ray (or a footprint sample) hit first.
#[derive(Clone, Copy, Debug)]
struct Hit {
    /// Distance along the ray, m.
    range: f64,
    kind: HitKind,
    /// |cos| of the angle between the ray and the surface normal there.
    cos_incidence: f64,
}

/// One return of a scan.
#[derive(Clone, Copy, Debug)]
struct Return {
    /// Measured range, m.
    range: f64,
    /// What the footprint's centre hit.
    hit: Hit,
    mixed: bool,
}

/// Casts rays of one scan against the rock and the machine body.
struct Caster<'a> {
    as_built: &'a AsBuilt,
    machine: &'a Machine,
    to_roadway: &'a Transform<Lidar, Roadway>,
    /// The lidar centre, roadway frame.
    origin: [f64; 3],
    max_range: f64,
}

impl Caster<'_> {
    /// The first hit of the ray along lidar-frame direction `d_l` (unit) from the lidar
    /// centre offset by `offset_l` (lidar frame, m).
    fn cast(&self, d_l: [f64; 3], offset_l: [f64; 3]) -> Option<Hit> {
        let mount = &self.machine.mount;
        let o_l = Point::<Lidar>::from_array(offset_l);
        let o_body = mount.apply(o_l).to_array();
        let d_body = mount.apply_vector(d_l);
        let body = self.machine.cast_body_hit(o_body, d_body, self.max_range);
        let o_road = if offset_l == [0.0; 3] {
            self.origin
        } else {
            self.to_roadway.apply(o_l).to_array()
        };
        let d_road = self.to_roadway.apply_vector(d_l);
        let limit = body.map_or(self.max_range, |b| b.0);
        let rock = self
            .as_built
            .cast_ray(Point::from_array(o_road), d_road, limit);
        match (rock, body) {
            (Some(h), Some((b, _))) if b < h.range_m => Some(body_hit(b, d_body, body)),
            (Some(h), _) => {
                let n = self.as_built.surface_normal(h.point);
                Some(Hit {
                    range: h.range_m,
                    kind: h.kind,
                    cos_incidence: dot(n, d_road).abs(),
                })
            }
            (None, Some((b, _))) => Some(body_hit(b, d_body, body)),
            (None, None) => None,
        }
    }

    /// The mixed range of the footprint of the ray along `d_l` whose centre hit `c`: the
    /// 1/r²-weighted mean of the centre and its rim samples, if their ranges fall into
    /// groups more than [`MIXED_STEP_M`] apart (a footprint on one surface, even a
    /// slanted one, is no mixed pixel).
    fn footprint_mix(&self, d_l: [f64; 3], c: &Hit, m: &ReturnModel) -> Option<f64> {
        let (e1, e2) = perpendiculars(d_l);
        let half_exit = 0.5 * m.beam_exit_diameter_m;
        let half_div = 0.5e-3 * m.beam_divergence_mrad;
        let mut ranges = Vec::with_capacity(RIM_SAMPLES + 1);
        ranges.push(c.range);
        for k in 0..RIM_SAMPLES {
            let (sn, cs) = (std::f64::consts::TAU * k as f64 / RIM_SAMPLES as f64).sin_cos();
            let u = [0, 1, 2].map(|a| cs * e1[a] + sn * e2[a]);
            let dir = unit([0, 1, 2].map(|a| d_l[a] + half_div * u[a]));
            let off = u.map(|v| half_exit * v);
            if let Some(h) = self.cast(dir, off) {
                ranges.push(h.range);
            }
        }
        ranges.sort_by(f64::total_cmp);
        let split = ranges.windows(2).any(|w| w[1] - w[0] > MIXED_STEP_M);
        let (sum_w, sum_wr) = ranges.iter().fold((0.0, 0.0), |(w, wr), &r| {
            let wi = 1.0 / (r * r).max(1e-6);
            (w + wi, wr + wi * r)
        });
        split.then_some(sum_wr / sum_w)
    }
}

fn body_hit(range: f64, d_body: [f64; 3], body: Option<(f64, [f64; 3])>) -> Hit {
    let n = body.map_or([0.0, 0.0, 1.0], |b| b.1);
    Hit {
        range,
        kind: HitKind::Body,
        cos_incidence: dot(n, d_body).abs(),
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = dot(v, v).sqrt();
    v.map(|x| x / n)
}

/// Two unit vectors perpendicular to unit `d` and to each other.
fn perpendiculars(d: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let a = if d[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let e1 = unit([
        a[1] * d[2] - a[2] * d[1],
        a[2] * d[0] - a[0] * d[2],
        a[0] * d[1] - a[1] * d[0],
    ]);
    let e2 = [
        d[1] * e1[2] - d[2] * e1[1],
        d[2] * e1[0] - d[0] * e1[2],
        d[0] * e1[1] - d[1] * e1[0],
    ];
    (e1, e2)
}

//! A whole rig: design, as-built roadway, machine, scanner and advance, and the
//! paper's experiment as a built-in default.

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::engine::MapConfig;
use cutmap_core::filter::{FaceRule, ScanFilter, CLEAR_BIN_DEG};

use crate::advance::{Advance, PoseSample};
use crate::asbuilt::{AsBuilt, AsBuiltSpec, Hump, Pocket, Roughness};
use crate::error::Result;
use crate::machine::Machine;
use crate::scanner::{Scanner, SimScan, TwoAxisScanner};

/// The least margin by which [`Scenario::detect_config`] grows the body boxes for the
/// mask, m ([`Scenario::mask_margin_m`]).
pub const MASK_MARGIN_M: f64 = 0.03;

/// Everything needed to simulate a run of scans.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The roadway design.
    pub design: Design,
    /// What was actually cut.
    pub as_built: AsBuiltSpec,
    /// The roadheader: lidar mounting and body.
    pub machine: Machine,
    /// The scanner.
    pub scanner: Scanner,
    /// The stops, one scan each.
    pub advance: Advance,
}

/// The result of [`Scenario::run`].
#[derive(Clone, Debug)]
pub struct SimRun {
    /// The as-built roadway scanned.
    pub as_built: AsBuilt,
    /// The stops.
    pub poses: Vec<PoseSample>,
    /// One scan per stop.
    pub scans: Vec<SimScan>,
    /// The next unused reading serial ([`PoseSample::serial`]): every later scan and
    /// every pose reading of the run takes one, so none repeats another's noise.
    pub next_serial: u64,
}

impl SimRun {
    /// A fresh reading of `pose` (same true pose, fresh measured pose) with the run's
    /// next serial.
    pub fn remeasure(&mut self, advance: &Advance, pose: &PoseSample) -> PoseSample {
        let p = pose.remeasured(advance, self.next_serial);
        self.next_serial += 1;
        p
    }

    /// Scans `self.as_built` again from stop `stop` (the machine back at the same true
    /// pose): fresh range noise, dropouts and mixed pixels, and a fresh measured pose.
    pub fn rescan(&mut self, scenario: &Scenario, stop: usize) -> Result<SimScan> {
        let Some(p) = self.poses.get(stop).cloned() else {
            return Err(crate::SimError::InvalidValue {
                field: "rescan.stop".into(),
                value: stop as f64,
                expected: format!("a stop of the run (0..{})", self.poses.len()),
            });
        };
        let p = self.remeasure(&scenario.advance, &p);
        scenario.scan(&self.as_built, &p)
    }
}

impl Scenario {
    /// The paper's experiment (SPEC §6), the default of `cutmap demo`:
    ///
    /// * a straight, level roadway 30 m long, rectangular 4.2 m × 3.2 m, ±10 cm;
    /// * the face at 13.5 m (3 cm concave), the field over 0–16 m at 2 cm: from the last
    ///   stop the example boom, parked straight ahead, keeps its head 5 cm short of it
    ///   (the head reaches 6.45 m ahead of the body origin);
    /// * four under-excavated humps within the boom's reach — left wall (s 9.0 m,
    ///   25 cm), roof (s 10.0 m, 20 cm), right wall (s 8.6 m, 18 cm) and left floor
    ///   by the wall (s 10.2 m, 20 cm) — one over-break pocket in the roof (s 8.2 m, 20 cm), and
    ///   ±1.5 cm roughness;
    /// * the default roadheader body with the two-axis scanner 2.1 m above the floor;
    /// * [`TwoAxisScanner::paper_rig`]: 226 × 204 = 46,104 rays per scan, 0.3 % dropouts,
    ///   noise growing with range and incidence, mixed pixels at edges, 27 min a scan;
    /// * three stops at 5, 6, 7 m with ±2 cm / ±0.3° positioning error.
    pub fn paper_rig() -> Result<Scenario> {
        let design = Design::new(
            Alignment::straight(30.0)?,
            Section::new(
                "section",
                Shape::Rectangle {
                    width: 4.2,
                    height: 3.2,
                },
            )?,
            Tolerance::default(),
        )?;
        // Outline length coordinates of the 4.2 × 3.2 rectangle: left floor 0–2.1, left
        // wall 2.1–5.3, roof 5.3–9.5 (left to right), right wall 9.5–12.7, right floor
        // 12.7–14.8.
        let as_built = AsBuiltSpec {
            s_min_m: 0.0,
            s_max_m: 16.0,
            resolution_m: 0.02,
            face_chainage_m: 13.5,
            face_concavity_m: 0.03,
            humps: vec![
                Hump {
                    chainage_m: 9.0,
                    u_m: 3.9,
                    length_m: 1.2,
                    width_m: 1.0,
                    height_m: 0.25,
                    ramp_m: 0.2,
                },
                Hump {
                    chainage_m: 10.0,
                    u_m: 7.0,
                    length_m: 1.0,
                    width_m: 1.2,
                    height_m: 0.20,
                    ramp_m: 0.2,
                },
                Hump {
                    chainage_m: 8.6,
                    u_m: 11.0,
                    length_m: 0.9,
                    width_m: 0.9,
                    height_m: 0.18,
                    ramp_m: 0.2,
                },
                // The floor defect (issue 17): rock left on the left floor, y 1.1–1.9 m,
                // s 9.6–10.8 m, beside the apron's shadow where the scans see the floor
                // (the boom and the head hide its middle), and where the head reaches the
                // floor (slewed 25° left, lowered) from a station near 4.4 m.
                Hump {
                    chainage_m: 10.2,
                    u_m: 1.5,
                    length_m: 1.2,
                    width_m: 0.8,
                    height_m: 0.20,
                    ramp_m: 0.2,
                },
            ],
            pockets: vec![Pocket {
                chainage_m: 8.2,
                u_m: 8.6,
                length_m: 0.8,
                width_m: 0.8,
                height_m: 0.20,
                ramp_m: 0.2,
            }],
            roughness: Some(Roughness {
                amplitude_m: 0.015,
                wavelength_m: 0.8,
                seed: 7040,
            }),
        };
        Ok(Scenario {
            design,
            as_built,
            machine: Machine::roadheader_two_axis(),
            scanner: Scanner::TwoAxis(TwoAxisScanner::paper_rig()),
            advance: Advance::paper_rig(),
        })
    }

    /// Builds the as-built roadway.
    pub fn build_as_built(&self) -> Result<AsBuilt> {
        AsBuilt::new(self.design.clone(), &self.as_built)
    }

    /// The stops.
    pub fn poses(&self) -> Result<Vec<PoseSample>> {
        self.advance.poses(&self.design)
    }

    /// Scans `as_built` from one stop; the reading's serial selects the scan's random
    /// streams (so the same `pose` gives the same scan: use [`SimRun::rescan`] for a
    /// second look).
    pub fn scan(&self, as_built: &AsBuilt, pose: &PoseSample) -> Result<SimScan> {
        self.scanner.scan(
            as_built,
            &self.machine,
            &pose.true_pose,
            &pose.measured_pose,
            pose.serial,
        )
    }

    /// Builds the as-built roadway and scans it from every stop.
    pub fn run(&self) -> Result<SimRun> {
        let as_built = self.build_as_built()?;
        let poses = self.poses()?;
        let scans = poses
            .iter()
            .map(|p| self.scan(&as_built, p))
            .collect::<Result<Vec<_>>>()?;
        let next_serial = poses.iter().map(|p| p.serial + 1).max().unwrap_or(0);
        Ok(SimRun {
            as_built,
            poses,
            scans,
            next_serial,
        })
    }

    /// How much [`Scenario::detect_config`] grows the machine's body boxes for the mask:
    /// five times the scanner's σ0, at least [`MASK_MARGIN_M`]. The margin only has to
    /// hold the returns off the body's near side, whose range error puts them in front
    /// of the body by about σ0 (σ·cos θ); those behind it are in its shadow, which the
    /// mask drops too. A wider margin widens the shadow and hides rock beside the body
    /// (`docs/filters.md`).
    pub fn mask_margin_m(&self) -> f64 {
        (5.0 * self.scanner.range_noise_m()).max(MASK_MARGIN_M)
    }

    /// The clearing's range-image bin for this scenario's scanner: its finest angular
    /// step, degrees (a finer bin only leaves bins empty, and costs memory the clearing
    /// reads at random: 20 MB at the default 0.25°, 5 MB at the paper rig's 0.5°).
    pub fn clear_bin_deg(&self) -> f64 {
        let bin = match &self.scanner {
            Scanner::TwoAxis(s) => s.alpha_step_deg.min(s.beta_step_deg),
            Scanner::MultiBeam(l) => l.horizontal_resolution_deg,
        };
        bin.clamp(CLEAR_BIN_DEG.0, CLEAR_BIN_DEG.1)
    }

    /// Detection settings that fit the scenario: default, but the face given (the
    /// as-built face chainage), the machine's body boxes grown by
    /// [`Scenario::mask_margin_m`] as
    /// the mask, and the clearing's range-image bin set to the scanner's finest angular
    /// step (a finer bin only leaves bins empty).
    pub fn detect_config(&self) -> MapConfig {
        MapConfig {
            filter: ScanFilter {
                face: FaceRule::Given(self.as_built.face_chainage_m),
                body_mask: self.machine.mask(self.mask_margin_m()),
                clear_bin_deg: self.clear_bin_deg(),
                ..ScanFilter::default()
            },
            ..MapConfig::default()
        }
    }
}

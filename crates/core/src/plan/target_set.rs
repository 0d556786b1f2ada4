//! The plan's targets, which do not depend on where the machine stands, and what one
//! target needs from one machine pose.
//!
//! [`PlanTargets::new`] validates the inputs and lays the target lattice over every
//! region of under-excavated cells (`targets.rs`), with the number of passes each region
//! needs. [`PlanTargets::reach`] is the planner's own per-target check for one pose: the
//! target's setpoint for every pass (pulled back from the outline as far as the pose
//! uncertainty demands, clipped at the working face) solved with the boom's inverse
//! kinematics and passed through the setpoint safety test (joints, strokes, head ball,
//! boom arm, face). [`plan`](super::plan) cuts exactly the setpoints this check returns,
//! and the station choice (`stations.rs`) asks it which stations reach which targets, so
//! the two can never disagree.

use crate::classes::{CellClass, ClassifiedCell};
use crate::design::{Design, Station};
use crate::frames::{Body, Point, Roadway, Transform};
use crate::kinematics::JointState;

use super::machine::MachineModel;
use super::reach;
use super::safety::{setpoint_ok, Failure, Margins, SafetyModel};
use super::targets::{self, RegionTargets};
use super::{bad, start_state, uncertainty_advice, NodeInfo, PlanConfig, PlanError, Setpoint};

/// One region's targets and how many passes it is cut in.
#[derive(Clone, Debug)]
pub(crate) struct RegionPlan {
    pub targets: RegionTargets,
    pub passes: usize,
}

/// One target of the plan, where it is (independent of the machine's pose).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TargetPoint {
    /// Index among all the plan's targets (what [`PlanTargets::reach`] takes).
    pub id: usize,
    /// Region id (as in [`super::RegionSummary::id`]).
    pub region: usize,
    /// Chainage of the target on the outline, m.
    pub chainage_m: f64,
    /// Section y of the target (left of the centreline), m.
    pub y_m: f64,
    /// Section z of the target (above the floor centreline), m.
    pub z_m: f64,
}

/// Why one target cannot be cut from one pose.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Miss {
    /// The pose uncertainty leaves no safe cut that clears it.
    TooUncertain {
        head: [f64; 3],
        reason: String,
        advice: String,
        lever_m: f64,
    },
    /// A pass fails the limits or a safety test.
    Fails {
        pass: usize,
        head: [f64; 3],
        /// Words other than `why`'s own (the face's); `None`: `why.describe()`, made
        /// only when someone reads it (station search tries thousands that fail).
        note: Option<String>,
        why: Failure,
    },
}

/// What a target needs from one pose: its setpoints, or why it cannot be cut.
pub(crate) struct NodeOutcome {
    pub info: NodeInfo,
    /// Setpoints of every pass it needs (inside-out), and whether the final pass stops
    /// short of the outline for the pose uncertainty.
    pub result: Result<(Vec<Setpoint>, bool), Miss>,
}

/// The plan's inputs, validated, and its targets (see the module doc).
#[derive(Clone, Debug)]
pub struct PlanTargets<'a> {
    pub(crate) design: &'a Design,
    pub(crate) machine: &'a MachineModel,
    pub(crate) config: PlanConfig,
    pub(crate) face_chainage_m: Option<f64>,
    pub(crate) model: SafetyModel<'a>,
    pub(crate) margins: Margins,
    pub(crate) start: Option<JointState>,
    pub(crate) regions: Vec<RegionPlan>,
    /// Index of each region's first target among all targets.
    pub(crate) offsets: Vec<usize>,
    pub(crate) spacing_m: f64,
    pub(crate) cover_depth_m: f64,
    pub(crate) pass_depth_m: f64,
}

impl<'a> PlanTargets<'a> {
    /// Validates the machine and the settings and lays the targets over the
    /// under-excavated cells among `cells` (any class may be passed). With
    /// `face_chainage_m`, no ball may reach beyond the working face plus its band.
    pub fn new(
        design: &'a Design,
        cells: &[ClassifiedCell],
        machine: &'a MachineModel,
        face_chainage_m: Option<f64>,
        config: &PlanConfig,
    ) -> Result<PlanTargets<'a>, PlanError> {
        machine
            .validate()
            .map_err(|source| PlanError::InvalidMachine { source })?;
        let r = machine.head_radius();
        config.validate(design, r)?;
        if let Some(f) = face_chainage_m {
            if !f.is_finite() {
                return Err(bad("face_chainage_m", f, "must be finite m"));
            }
        }
        let under: Vec<&ClassifiedCell> = cells
            .iter()
            .filter(|c| c.class == CellClass::Under)
            .collect();
        let tol = design.tolerance;
        let t_neg = tol.under_m.min(tol.floor_under_m);
        let pass_depth = config.pass_depth_m.unwrap_or(0.5 * r);
        let margins = Margins {
            ball_m: config.safety_margin_m,
            joints: config.joint_margin,
            stroke_m: config.stroke_margin_m,
            step_m: config.interpolation_step_m,
            pose: config.pose_uncertainty,
        };
        let start = start_state(machine, config)?;
        let cell = match under.first() {
            None => None,
            Some(c) => Some(
                targets::cell_size_of(c).ok_or_else(|| PlanError::InvalidCells {
                    message: format!(
                        "cell {:?}: its centre does not match its key on any raster",
                        c.key
                    ),
                })?,
            ),
        };
        if let Some(cs) = cell {
            for c in &under {
                let ok = targets::cell_size_of(c).is_some_and(|o| {
                    (o.along - cs.along).abs() < 1e-6
                        && (o.across - cs.across).abs() < 1e-6
                        && (o.up - cs.up).abs() < 1e-6
                });
                if !ok {
                    return Err(PlanError::InvalidCells {
                        message: format!(
                            "cell {:?} is not on the same raster as {:?}",
                            c.key, under[0].key
                        ),
                    });
                }
            }
        }
        let half_diag = cell.map_or(0.0, |c| 0.5 * c.across.hypot(c.up));
        let cover = config
            .cover_depth_m
            .unwrap_or_else(|| (t_neg - half_diag).max(0.25 * t_neg).max(0.005))
            .min(0.9 * r);
        let disk = (2.0 * r * cover - cover * cover).sqrt();
        let spacing = (std::f64::consts::SQRT_2 * disk).min(r);
        let mut regions = Vec::new();
        if let Some(cell) = cell {
            for comp in targets::regions(&under) {
                let rt = targets::region_targets(design, &under, &comp, cell, spacing);
                let passes = if rt.max_depth > pass_depth {
                    ((rt.max_depth / pass_depth - 1e-9).ceil() as usize).clamp(1, 64)
                } else {
                    1
                };
                regions.push(RegionPlan {
                    targets: rt,
                    passes,
                });
            }
        }
        let mut offsets = Vec::with_capacity(regions.len());
        let mut n = 0;
        for rp in &regions {
            offsets.push(n);
            n += rp.targets.nodes.len();
        }
        Ok(PlanTargets {
            design,
            machine,
            config: *config,
            face_chainage_m,
            model: SafetyModel::new(design, r, face_chainage_m),
            margins,
            start,
            regions,
            offsets,
            spacing_m: spacing,
            cover_depth_m: cover,
            pass_depth_m: pass_depth,
        })
    }

    /// Number of targets over all regions.
    pub fn len(&self) -> usize {
        self.offsets.last().map_or(0, |&o| {
            o + self.regions.last().map_or(0, |r| r.targets.nodes.len())
        })
    }

    /// True when there is nothing to cut.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The design the targets lie on.
    pub fn design(&self) -> &'a Design {
        self.design
    }

    /// The machine the targets are checked for.
    pub fn machine(&self) -> &'a MachineModel {
        self.machine
    }

    /// The settings the targets were laid out with.
    pub fn config(&self) -> &PlanConfig {
        &self.config
    }

    /// The working face's chainage the plan respects, m.
    pub fn face_chainage_m(&self) -> Option<f64> {
        self.face_chainage_m
    }

    /// Every target, in id order (region by region).
    pub fn points(&self) -> Vec<TargetPoint> {
        let mut out = Vec::with_capacity(self.len());
        for (rid, rp) in self.regions.iter().enumerate() {
            for n in &rp.targets.nodes {
                out.push(TargetPoint {
                    id: out.len(),
                    region: rid,
                    chainage_m: n.chainage,
                    y_m: n.foot[0],
                    z_m: n.foot[1],
                });
            }
        }
        out
    }

    /// The planner's check of target `id` from `pose`: `Ok` with the number of passes if
    /// every pass the target needs has a setpoint within the joint and stroke limits
    /// (with their margins) that passes the ball, boom and face tests; otherwise why not
    /// (the limit or test that stops it). Moves between setpoints are checked when the
    /// plan sequences them. An `id` out of range is an error too.
    pub fn reach(&self, id: usize, pose: &Transform<Body, Roadway>) -> Result<usize, String> {
        let (rid, ni) = self
            .locate(id)
            .ok_or_else(|| format!("no target {id}: the plan has {}", self.len()))?;
        match self.node(rid, ni, pose).result {
            Ok((sps, _)) => Ok(sps.iter().map(|s| s.pass).max().unwrap_or(0)),
            Err(Miss::TooUncertain { reason, .. }) => Err(reason),
            Err(Miss::Fails {
                pass, note, why, ..
            }) => Err(format!(
                "pass {pass}: {}",
                note.unwrap_or_else(|| why.describe())
            )),
        }
    }

    /// (region, node) of a target id.
    pub(crate) fn locate(&self, id: usize) -> Option<(usize, usize)> {
        let rid = self.offsets.partition_point(|&o| o <= id).checked_sub(1)?;
        let ni = id - self.offsets[rid];
        (ni < self.regions[rid].targets.nodes.len()).then_some((rid, ni))
    }

    /// What node `ni` of region `rid` needs from `pose` (the body in the roadway).
    pub(crate) fn node(
        &self,
        rid: usize,
        ni: usize,
        pose: &Transform<Body, Roadway>,
    ) -> NodeOutcome {
        let design = self.design;
        let machine = self.machine;
        let config = &self.config;
        let margins = &self.margins;
        let model = &self.model;
        let tol = design.tolerance;
        let unc = config.pose_uncertainty;
        let r = machine.head_radius();
        let pass_depth = self.pass_depth_m;
        let passes = self.regions[rid].passes;
        let node = &self.regions[rid].targets.nodes[ni];
        let (c, inward) = targets::touching_centre(design, node.u, r);
        let mut chainage = node.chainage;
        // The pose allowance k·σ at the touching head (its lever arm from the body
        // origin); 1 mm more covers the lever's change as passes move the head.
        let touch = design
            .alignment
            .place(Station {
                chainage,
                y: c[0],
                z: c[1],
            })
            .to_array();
        let touch_body = pose.inverse().apply(Point::<Roadway>::from_array(touch));
        let lever = touch_body
            .to_array()
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        let u_node = unc.at_lever(lever)
            + if unc.k_sigma * unc.angle_sigma_rad > 0.0 {
                1e-3
            } else {
                0.0
            };
        let mut face_note = None;
        if let Some(f) = self.face_chainage_m {
            let limit = f + tol.over_m - config.safety_margin_m - u_node - r - 1e-6;
            if chainage > limit {
                if chainage - limit > r {
                    face_note = Some(format!(
                        "the head ball cannot reach it without cutting beyond the working face at chainage {f:.3} m"
                    ));
                } else {
                    chainage = limit;
                }
            }
        }
        let station = Station {
            chainage,
            y: node.foot[0],
            z: node.foot[1],
        };
        let info = NodeInfo {
            target: design.alignment.place(station).to_array(),
            station,
            iu: node.iu,
            is: node.is,
        };
        // Pull the final pass back from the outline when the band less the margin cannot
        // hold the pose allowance; if the crown would then stay deeper than the under
        // band, no safe cut clears the target: report it, do not cut.
        let band = model.ball(touch).allowed_m;
        // Out of the boom's reach, the limits are what to report (and the lever arm means
        // nothing).
        let in_reach = reach::solve(machine, pose, touch, margins).is_ok();
        let pullback = if in_reach {
            (config.safety_margin_m + u_node - band).max(0.0)
        } else {
            0.0
        };
        let surface_under = tol
            .band(
                design
                    .deviation(Point::<Roadway>::from_array(touch))
                    .1
                    .surface(),
            )
            .under_m;
        if pullback >= surface_under {
            let needed = band - config.safety_margin_m + surface_under;
            let reason = format!(
                "the pose uncertainty puts the head up to {u_node:.3} m (k = {} σ, lever arm {lever:.2} m) from where it is commanded: a cut that stays safe (band {band:.3} m less the {:.3} m margin) would stop {pullback:.3} m inside the outline, deeper than the {surface_under:.3} m under band, and not clear it; needs k·σ at the head below {needed:.3} m",
                unc.k_sigma, config.safety_margin_m
            );
            return NodeOutcome {
                info,
                result: Err(Miss::TooUncertain {
                    head: touch,
                    reason,
                    advice: uncertainty_advice(&unc, needed, lever),
                    lever_m: lever,
                }),
            };
        }
        let mut mine = Vec::new();
        for k in 1..=passes {
            let offset = (passes - k) as f64 * pass_depth + pullback;
            if k < passes && node.depth <= offset {
                continue;
            }
            let yz = [c[0] - offset * inward[0], c[1] - offset * inward[1]];
            let head = design
                .alignment
                .place(Station {
                    chainage,
                    y: yz[0],
                    z: yz[1],
                })
                .to_array();
            if let Some(note) = &face_note {
                return NodeOutcome {
                    info,
                    result: Err(Miss::Fails {
                        pass: k,
                        head,
                        note: Some(note.clone()),
                        why: Failure::Face(model.ball(head)),
                    }),
                };
            }
            let res = reach::solve(machine, pose, head, margins)
                .map_err(Failure::Limits)
                .and_then(|q| {
                    setpoint_ok(model, machine, pose, &q, margins).map(|(s, b)| (q, s, b))
                });
            match res {
                Ok((q, strokes, ball)) => mine.push(Setpoint {
                    node: ni,
                    pass: k,
                    offset,
                    q,
                    strokes,
                    ball,
                    head,
                }),
                Err(e) => {
                    return NodeOutcome {
                        info,
                        result: Err(Miss::Fails {
                            pass: k,
                            head,
                            note: None,
                            why: e,
                        }),
                    }
                }
            }
        }
        NodeOutcome {
            info,
            result: Ok((mine, pullback > 0.0)),
        }
    }

    /// What to tell the operator about a target that fails `why` at `head` from `pose`.
    pub(crate) fn advice(
        &self,
        why: &Failure,
        head: [f64; 3],
        pose: &Transform<Body, Roadway>,
    ) -> reach::MoveAdvice {
        let none = |text: &str| reach::MoveAdvice {
            text: text.into(),
            forward_m: None,
            left_m: None,
        };
        match why {
            Failure::Limits(_) => {
                reach::advise(self.design, self.machine, pose, head, &self.margins)
            }
            Failure::Face(_) => {
                none("none: moving the machine does not help; cut it after the face has advanced")
            }
            Failure::Boom(..) => none(
                "none: the boom arm would reach past the outline on the way to this head position",
            ),
            Failure::Outline(_) => {
                none("none: no head position touching the outline here passes the ball test")
            }
        }
    }
}

//! The live process behind the controller's OPC UA interface (`--opcua ADDR`): the PLC's
//! strokes through the machine's kinematics, its calls into the plan's [`Release`], and
//! the state as the information model's values (docs/opcua.md) — the same `state.json`
//! the page shows, mapped name by name, nothing computed again.

use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use cutmap_core::kinematics::{forward, CylinderStrokes};
use cutmap_core::plan::{CommandKind, MachineModel};
use cutmap_opcua::{Boom, Handler, Outputs, Value};

use cutmap_core::frames::{Body, Roadway, RotationConvention, Transform};
use cutmap_io::ros2::{MsgType, Stamp};

use crate::intake::{Intake, Received};
use crate::release::Release;
use crate::state::{LiveState, Outcome, Phase};

/// How far apart (rad) the θ1 of the two slewing cylinders' sensors may be: displacement
/// sensors read to a millimetre or so, which is about 0.1° on the example machine; 1°
/// tells a failed sensor from noise.
pub const SLEW_SENSOR_AGREEMENT_RAD: f64 = 0.0175;
/// Strokes older than this are not the boom's state for a plan's first move.
pub const STROKES_FRESH: Duration = Duration::from_secs(2);

/// The live side of the controller.
pub struct ControllerLink {
    release: Arc<Release>,
    model: Option<MachineModel>,
    boom: Mutex<Option<(CylinderStrokes, Instant)>>,
    /// The machine file's navigation angle convention (for the PLC's pose).
    rotation: RotationConvention,
    /// Where the PLC's poses go: the intake (recorded, then matched to scans) and the
    /// configured pose topic; unset until the intake runs, or without a pose topic.
    poses: OnceLock<(Arc<Intake>, String)>,
}

impl ControllerLink {
    /// For the machine `model` (None: the machine file has no boom; strokes are refused).
    pub fn new(
        release: Arc<Release>,
        model: Option<MachineModel>,
        rotation: RotationConvention,
    ) -> ControllerLink {
        ControllerLink {
            release,
            model,
            boom: Mutex::new(None),
            rotation,
            poses: OnceLock::new(),
        }
    }

    /// The PLC's poses go to `intake` as PoseStamped messages on `topic` (the configured
    /// pose topic): recorded and matched to scans by stamp like a driver's.
    pub fn take_poses_into(&self, intake: Arc<Intake>, topic: String) {
        let _ = self.poses.set((intake, topic));
    }

    /// The boom's strokes as the controller last wrote them, if fresh.
    pub fn fresh_strokes(&self) -> Option<CylinderStrokes> {
        let g = self.boom.lock().unwrap_or_else(|e| e.into_inner());
        g.filter(|(_, at)| at.elapsed() <= STROKES_FRESH)
            .map(|(s, _)| s)
    }

    /// How old the last strokes are, ms.
    pub fn strokes_age_ms(&self) -> Option<f64> {
        let g = self.boom.lock().unwrap_or_else(|e| e.into_inner());
        g.map(|(_, at)| at.elapsed().as_secs_f64() * 1e3)
    }

    /// The boom's state for the strokes (m) — the machine's cylinder models and forward
    /// kinematics; refused outside a cylinder's stroke or when the two slewing sensors
    /// disagree.
    pub fn boom_of(&self, s: [f64; 4]) -> Result<(Boom, CylinderStrokes), String> {
        let Some(m) = &self.model else {
            return Err(
                "the machine file has no [boom] and [cylinders]: strokes mean nothing".into(),
            );
        };
        let names = ["slew_left", "slew_right", "lift", "telescopic"];
        for (n, x) in names.iter().zip(s) {
            if !x.is_finite() {
                return Err(format!(
                    "{n} stroke {x}: expected a finite number of metres"
                ));
            }
        }
        let st = CylinderStrokes {
            slew_left: s[0],
            slew_right: s[1],
            lift: s[2],
            telescopic: s[3],
        };
        let c = &m.cylinders;
        c.check_strokes(&st, 0.0).map_err(|e| e.to_string())?;
        let theta1 = c
            .slew
            .angle_for_strokes(st.slew_left, st.slew_right, SLEW_SENSOR_AGREEMENT_RAD)
            .map_err(|e| format!("the slewing sensors disagree: {e}"))?;
        let theta2 = c
            .lift
            .angle_for_stroke(st.lift)
            .map_err(|e| e.to_string())?;
        let q = cutmap_core::kinematics::JointState::new(theta1, theta2, st.telescopic);
        let head = forward(&m.geometry, &q);
        Ok((
            Boom {
                theta1_deg: theta1.to_degrees(),
                theta2_deg: theta2.to_degrees(),
                extension_m: st.telescopic,
                head_m: head,
            },
            st,
        ))
    }
}

impl Handler for ControllerLink {
    fn strokes(&self, _user: &str, s: [f64; 4]) -> Result<Boom, String> {
        let (boom, st) = self.boom_of(s)?;
        *self.boom.lock().unwrap_or_else(|e| e.into_inner()) = Some((st, Instant::now()));
        Ok(boom)
    }

    fn pose(&self, _user: &str, p: [f64; 6], stamp_ns: i64) -> Result<(), String> {
        let Some((intake, topic)) = self.poses.get() else {
            return Err(
                "the live configuration takes no poses from a topic (ros.pose_topic, PoseStamped): the controller's pose has nowhere to go".into(),
            );
        };
        if let Some(x) = p.iter().find(|x| !x.is_finite()) {
            return Err(format!("pose value {x}: expected finite numbers"));
        }
        let t = Transform::<Body, Roadway>::assume_pose(
            self.rotation,
            [p[3], p[4], p[5]].map(f64::to_radians),
            [p[0], p[1], p[2]],
        );
        let payload = cutmap_sim::ros2::pose_message(Stamp::from_ns(stamp_ns), &t);
        intake.receive(Received {
            topic: topic.clone(),
            ty: MsgType::PoseStamped,
            log_time_ns: (crate::state::unix_now() * 1e9) as u64,
            payload,
        });
        Ok(())
    }

    fn request_plan(&self, user: &str) -> Result<String, String> {
        self.release.request_plan(user)
    }

    fn approve(&self, user: &str, plan_id: u64) -> Result<String, String> {
        self.release.approve(user, plan_id)
    }

    fn acknowledge(&self, user: &str, plan_id: u64, index: u32) -> Result<String, String> {
        self.release.acknowledge(user, plan_id, index)
    }

    fn abort(&self, user: &str) -> Result<String, String> {
        self.release.abort(user)
    }

    fn heartbeat(&self, lost: Option<String>) {
        self.release.controller(lost);
    }
}

/// The state as the model's values (docs/opcua.md). `released`: the plan id the release
/// holds released now (the state's phase can be a turn behind it).
pub fn outputs(state: &LiveState, released: Option<u64>, strokes_age_ms: Option<f64>) -> Outputs {
    let mut o = Outputs::new();
    let nan = f64::NAN;
    if let Some(e) = &state.last_scan {
        o.set("Detection", "Scan", Value::UInt64(e.map_scan.unwrap_or(0)))
            .set(
                "Detection",
                "ScanMapped",
                Value::Bool(e.outcome == Outcome::Mapped),
            )
            .set("Detection", "ScanReasons", Value::Str(e.reasons.join("; ")))
            .set("Detection", "LatencyMs", Value::Double(e.latency_ms));
    }
    o.set(
        "Detection",
        "FaceChainage_m",
        Value::Double(state.face_chainage_m.unwrap_or(nan)),
    );
    if let Some(w) = &state.window {
        o.set("Detection", "WindowFrom_m", Value::Double(w.from_m))
            .set("Detection", "WindowTo_m", Value::Double(w.to_m))
            .set("Detection", "UnderCells", Value::UInt64(w.cells.under))
            .set("Detection", "OverCells", Value::UInt64(w.cells.over))
            .set("Detection", "WithinCells", Value::UInt64(w.cells.within))
            .set(
                "Detection",
                "UnderVolume_m3",
                Value::Double(w.volume_m3.under),
            )
            .set(
                "Detection",
                "OverVolume_m3",
                Value::Double(w.volume_m3.over),
            );
        let col = |f: &dyn Fn(&cutmap_core::engine::SectionReport) -> f64| {
            Value::Doubles(w.sections.iter().map(f).collect())
        };
        o.set("Sections", "From_m", col(&|s| s.chainage_from_m))
            .set("Sections", "To_m", col(&|s| s.chainage_to_m))
            .set("Sections", "UnderArea_m2", col(&|s| s.under_area_m2))
            .set("Sections", "OverArea_m2", col(&|s| s.over_area_m2))
            .set("Sections", "MaxUnder_m", col(&|s| s.max_under.deviation_m))
            .set("Sections", "MaxOver_m", col(&|s| s.max_over.deviation_m))
            .set("Sections", "Coverage", col(&|s| s.coverage));
    }
    if let Some(g) = &state.guidance {
        o.set("Guidance", "Chainage_m", Value::Double(g.chainage_m))
            .set(
                "Guidance",
                "LateralOffset_m",
                Value::Double(g.lateral_offset_m),
            )
            .set("Guidance", "Height_m", Value::Double(g.height_m))
            .set(
                "Guidance",
                "HeadingError_deg",
                Value::Double(g.heading_error_deg),
            )
            .set(
                "Guidance",
                "PitchError_deg",
                Value::Double(g.pitch_error_deg),
            )
            .set("Guidance", "Roll_deg", Value::Double(g.roll_deg))
            .set(
                "Guidance",
                "ToFace_m",
                Value::Double(g.to_face_m.unwrap_or(nan)),
            )
            .set("Guidance", "Correction", Value::Str(g.correction.clone()));
    }
    if let Some(age) = strokes_age_ms {
        o.set("Boom", "StrokesAgeMs", Value::Double(age));
    }
    let plan = state.plan.as_ref();
    o.set(
        "Plan",
        "PlanId",
        Value::UInt64(plan.map_or(0, |p| p.plan_id)),
    )
    .set(
        "Plan",
        "Phase",
        Value::Str(plan.map_or("", |p| p.phase.word()).into()),
    )
    .set(
        "Plan",
        "Note",
        Value::Str(
            plan.and_then(|p| p.phase_note.clone().or_else(|| p.refused.clone()))
                .unwrap_or_default(),
        ),
    )
    .set(
        "Plan",
        "Setpoints",
        Value::UInt32(plan.map_or(0, |p| p.setpoints.len() as u32)),
    )
    .set(
        "Plan",
        "Acknowledged",
        Value::UInt32(plan.map_or(0, |p| p.acknowledged as u32)),
    )
    .set(
        "Plan",
        "TotalTime_s",
        Value::Double(plan.map_or(nan, |p| p.total_time_s)),
    );
    // Setpoints only of the plan released now, in the state and in the release alike.
    let rel = plan.filter(|p| {
        matches!(p.phase, Phase::Approved | Phase::Sent) && released == Some(p.plan_id)
    });
    let sp = rel.map_or(&[][..], |p| &p.setpoints[..]);
    let col =
        |f: &dyn Fn(&crate::state::Setpoint) -> f64| Value::Doubles(sp.iter().map(f).collect());
    o.set(
        "Released",
        "PlanId",
        Value::UInt64(rel.map_or(0, |p| p.plan_id)),
    )
    .set("Released", "Theta1_deg", col(&|s| s.theta1_deg))
    .set("Released", "Theta2_deg", col(&|s| s.theta2_deg))
    .set("Released", "Extension_m", col(&|s| s.d_m))
    .set("Released", "SlewLeft_m", col(&|s| s.strokes.slew_left))
    .set("Released", "SlewRight_m", col(&|s| s.strokes.slew_right))
    .set("Released", "Lift_m", col(&|s| s.strokes.lift))
    .set("Released", "Telescopic_m", col(&|s| s.strokes.telescopic))
    .set(
        "Released",
        "Cut",
        Value::Bools(sp.iter().map(|s| s.kind == CommandKind::Cut).collect()),
    )
    .set("Released", "Time_s", col(&|s| s.time_s))
    .set(
        "Released",
        "Station",
        Value::UInt32s(sp.iter().map(|s| s.station as u32).collect()),
    )
    .set(
        "Released",
        "StationChainage_m",
        col(&|s| s.station_chainage_m),
    )
    .set("Released", "StationLeft_m", col(&|s| s.station_left_m));
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use cutmap_core::kinematics::{ebz_class_example, JointState};

    fn link() -> ControllerLink {
        let (g, l, c) = ebz_class_example();
        let d = tempfile::tempdir().unwrap();
        ControllerLink::new(
            Arc::new(Release::new(d.path().join("r.jsonl"))),
            Some(MachineModel::new(g, l, c)),
            RotationConvention::YawPitchRoll,
        )
    }

    #[test]
    fn strokes_give_the_joints_and_head_they_were_made_from() {
        let (g, _, c) = ebz_class_example();
        let q = JointState::new(20f64.to_radians(), 10f64.to_radians(), 0.3);
        let s = c.strokes(&q).unwrap();
        let (b, _) = link()
            .boom_of([s.slew_left, s.slew_right, s.lift, s.telescopic])
            .unwrap();
        assert!((b.theta1_deg - 20.0).abs() < 1e-9 && (b.theta2_deg - 10.0).abs() < 1e-9);
        let h = forward(&g, &q);
        assert!((0..3).all(|i| (b.head_m[i] - h[i]).abs() < 1e-9));
        // The slewing sensors may disagree by less than a degree, not more.
        let (l2, _) = c.slew.strokes_for_angle(20.5f64.to_radians());
        assert!(link()
            .boom_of([l2, s.slew_right, s.lift, s.telescopic])
            .is_ok());
        let (l3, _) = c.slew.strokes_for_angle(22f64.to_radians());
        let e = link()
            .boom_of([l3, s.slew_right, s.lift, s.telescopic])
            .unwrap_err();
        assert!(e.contains("disagree"), "{e}");
    }

    #[test]
    fn strokes_out_of_range_or_not_numbers_are_refused_and_not_kept() {
        let l = link();
        for bad in [
            [f64::NAN, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, f64::INFINITY],
            [0.0, 0.0, 0.0, 5.0],
            [0.0, 0.0, -3.0, 0.0],
        ] {
            assert!(l.strokes("plc", bad).is_err(), "{bad:?}");
        }
        assert!(
            l.fresh_strokes().is_none(),
            "a refused write leaves no boom state"
        );
        l.strokes("plc", [0.0; 4]).unwrap();
        assert_eq!(l.fresh_strokes(), Some(CylinderStrokes::default()));
        let none = ControllerLink::new(l.release.clone(), None, RotationConvention::YawPitchRoll);
        assert!(none
            .pose("plc", [0.0; 6], 0)
            .unwrap_err()
            .contains("pose_topic"));
        assert!(none
            .strokes("plc", [0.0; 4])
            .unwrap_err()
            .contains("[boom]"));
    }
}

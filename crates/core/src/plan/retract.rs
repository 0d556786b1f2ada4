//! The boom's move back to its travel state before the machine trams (issue 17).
//!
//! Before the machine leaves a station the boom goes from where it stopped to
//! [`MachineModel::travel_state`] (straight ahead, level, telescope in). The move is
//! planned like every move between setpoints (`connect` in `mod.rs`: direct, or telescope
//! in first, or via the boom's centre), so every state on the way passes the ball, boom,
//! face, joint and stroke tests with the plan's margins and the pose uncertainty; its
//! setpoints are commands of kind [`CommandKind::Retract`] — the last one the travel
//! state — timed from the cylinder speeds like every move. If no way is safe, or the
//! travel state itself is not (on a tight curve the head straight ahead can reach the
//! outer wall; a face close ahead), the retract is refused with the reason: nothing is
//! emitted, and the machine must not tram from there.

use crate::frames::{Body, Point, Roadway, Transform};
use crate::kinematics::{CylinderStrokes, JointState};

use super::machine::MachineModel;
use super::safety::{self, move_ok, setpoint_ok};
use super::target_set::PlanTargets;
use super::{connect, Command, CommandKind, SafetyChecks};

/// The boom's move to its travel state at one pose.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Retract {
    /// The setpoints, kind [`CommandKind::Retract`], the last one the travel state;
    /// empty when the boom is in the travel state already.
    pub commands: Vec<Command>,
    /// Time of the move, s (the cylinder speeds; no dwell).
    pub time_s: f64,
    /// What the planning checks covered on the way.
    pub checks: SafetyChecks,
}

/// Whether two joint states are the same (to a micro-radian / micrometre).
fn same(a: &JointState, b: &JointState) -> bool {
    (a.theta1 - b.theta1).abs() + (a.theta2 - b.theta2).abs() + (a.d - b.d).abs() <= 1e-6
}

impl PlanTargets<'_> {
    /// The boom's travel state with the plan's joint margins.
    pub fn travel_state(&self) -> JointState {
        self.machine.travel_state(self.margins.joints)
    }

    /// Plans the boom's move from `from` to its travel state for the machine at `pose`
    /// (module doc): the commands are numbered from `index0`, their times run on from
    /// `t0_s` (s), and they carry `region` (the last region cut). `Err`: why no safe move
    /// exists.
    pub fn retract(
        &self,
        pose: &Transform<Body, Roadway>,
        from: JointState,
        index0: usize,
        t0_s: f64,
        region: usize,
    ) -> Result<Retract, String> {
        let (machine, model, m) = (self.machine, &self.model, &self.margins);
        let goal = self.travel_state();
        let mut checks = SafetyChecks::default();
        if same(&from, &goal) {
            return Ok(Retract {
                commands: Vec::new(),
                time_s: 0.0,
                checks,
            });
        }
        let (goal_strokes, goal_ball) = setpoint_ok(model, machine, pose, &goal, m)
            .map_err(|f| format!("the travel state itself is not safe here: {}", f.describe()))?;
        let Some(vias) = connect(model, machine, pose, &from, &goal, m, &mut checks) else {
            let direct = match move_ok(
                model,
                machine,
                pose,
                &from,
                &goal,
                m,
                &mut SafetyChecks::default(),
            ) {
                Err((f, e)) => format!("{} at {:.0} % of the direct move", e.describe(), 100.0 * f),
                Ok(()) => "a retreat point fails".into(),
            };
            return Err(format!(
                "no safe move to the travel state (direct, telescope-in or via the boom's centre position): {direct}"
            ));
        };
        let head = safety::head_roadway(machine, pose, &goal);
        let mut commands = Vec::with_capacity(vias.len() + 1);
        let mut time = t0_s;
        let mut prev = from;
        let steps = vias
            .into_iter()
            .chain(std::iter::once((goal, goal_strokes, goal_ball)));
        for (q, strokes, ball) in steps {
            time += machine.cylinders.move_time(&prev, &q);
            checks.record(&ball, false);
            commands.push(retract_command(
                index0 + commands.len(),
                time,
                region,
                q,
                strokes,
                machine,
                pose,
                head,
                self,
            ));
            prev = q;
        }
        Ok(Retract {
            commands,
            time_s: time - t0_s,
            checks,
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn retract_command(
    index: usize,
    time_s: f64,
    region: usize,
    q: JointState,
    strokes: CylinderStrokes,
    machine: &MachineModel,
    pose: &Transform<Body, Roadway>,
    goal_head: [f64; 3],
    targets: &PlanTargets<'_>,
) -> Command {
    let st = targets
        .design
        .alignment
        .locate(Point::<Roadway>::from_array(goal_head));
    Command {
        index,
        time_s,
        kind: CommandKind::Retract,
        region,
        pass: 0,
        offset_m: 0.0,
        theta1_rad: q.theta1,
        theta2_rad: q.theta2,
        d_m: q.d,
        theta1_deg: q.theta1.to_degrees(),
        theta2_deg: q.theta2.to_degrees(),
        strokes,
        head_roadway: safety::head_roadway(machine, pose, &q),
        target_roadway: goal_head,
        target_chainage_m: st.chainage,
        target_y_m: st.y,
        target_z_m: st.z,
    }
}

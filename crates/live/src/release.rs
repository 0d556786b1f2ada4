//! A plan's release to the controller: made (planned) → approved by an operator (released)
//! → sent (the controller acknowledged its first setpoint) → done (every setpoint
//! acknowledged); or withdrawn.
//!
//! Nothing leaves cutmap for the machine unless an operator approved that very plan (by
//! its id) while it was the newest plan, no newer one was being made and — with the OPC
//! UA interface on — the controller's heartbeat was alive. A scan that changes what the
//! plan was made of (the worker submits a new plan) withdraws it, as do an operator's
//! abort and a lost heartbeat; a withdrawn plan is never approved again — the new plan
//! is. The controller takes setpoints one at a time, in order, by acknowledging each
//! ([`Release::acknowledge`]): a withdrawn plan's next setpoint is refused, so a
//! controller that follows the handshake never moves to a setpoint of a withdrawn plan.
//! Approvals do not survive the process: after a restart every plan is new.
//!
//! The worker owns the state; the page and the controller interface call in from their
//! threads, and the worker copies the phase into the state at its next turn
//! ([`Release::apply`]), woken by `on_change`. Every change is a line of
//! `releases.jsonl` (who, what, when).

use std::io::Write;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use crate::state::{unix_now, Phase, PlanState};

/// How far (m, along and across) the machine may stand from a setpoint's station for
/// the controller to take it: the stations plan's own pose tolerance.
pub const STATION_TOLERANCE_M: f64 = crate::planner::STATION_POSE_M;

/// The release log's name in `--state DIR`.
pub const RELEASES_FILE: &str = "releases.jsonl";

#[derive(Clone, Debug)]
struct Current {
    plan_id: u64,
    phase: Phase,
    note: Option<String>,
    commands: usize,
    /// Setpoints the controller acknowledged.
    acknowledged: usize,
    /// Where the body must stand for each setpoint: chainage, lateral offset (m).
    spots: Vec<[f64; 2]>,
}

#[derive(Default)]
struct Inner {
    current: Option<Current>,
    /// A newer plan is being made.
    pending: Option<u64>,
    changed: bool,
    /// Why the controller is not there (OPC UA on, heartbeat missing); `None` without
    /// a controller interface or with a live heartbeat.
    controller_lost: Option<String>,
    /// A plan was asked for (RequestPlan).
    requested: bool,
    /// Where the last mapped scan put the machine: chainage, lateral offset (m).
    machine_at: Option<[f64; 2]>,
    /// Why the worker cannot make a plan now (no planner, no scan in the map); `None`:
    /// it can.
    cannot_plan: Option<String>,
}

type Notify = Box<dyn Fn() + Send + Sync>;

/// The release of the newest plan.
pub struct Release {
    inner: Mutex<Inner>,
    log: Mutex<Option<std::fs::File>>,
    log_path: PathBuf,
    notify: OnceLock<Notify>,
}

#[derive(serde::Serialize)]
struct Line<'a> {
    plan_id: u64,
    phase: Phase,
    by: &'a str,
    note: Option<&'a str>,
    unix_s: f64,
}

impl Release {
    /// Logging to `log_path` (`releases.jsonl`, appended).
    pub fn new(log_path: PathBuf) -> Release {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| tracing::warn!("cannot open {}: {e}", log_path.display()))
            .ok();
        Release {
            inner: Mutex::new(Inner::default()),
            log: Mutex::new(log),
            log_path,
            notify: OnceLock::new(),
        }
    }

    /// Called after each change from another thread (the worker's wake-up). Set once.
    pub fn on_change(&self, f: impl Fn() + Send + Sync + 'static) {
        let _ = self.notify.set(Box::new(f));
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn record(&self, c: &Current, by: &str) {
        let line = Line {
            plan_id: c.plan_id,
            phase: c.phase,
            by,
            note: c.note.as_deref(),
            unix_s: unix_now(),
        };
        let mut text = serde_json::to_vec(&line).unwrap_or_default();
        text.push(b'\n');
        if let Some(f) = self.log.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
            if let Err(e) = f.write_all(&text) {
                tracing::warn!("cannot append to {}: {e}", self.log_path.display());
            }
        }
    }

    /// The worker is making plan `plan_id` after map scan `scan`: the newest plan no
    /// longer shows the map, and is withdrawn if it was waiting or approved.
    pub fn newer_plan_coming(&self, plan_id: u64, scan: u64) {
        let mut g = self.lock();
        g.pending = Some(plan_id);
        let Some(c) = g.current.as_mut() else { return };
        if matches!(c.phase, Phase::Planned | Phase::Approved | Phase::Sent) {
            let was = c.phase;
            c.phase = Phase::Withdrawn;
            c.note = Some(format!(
                "withdrawn: map scan {scan} changed what it was made of (plan {plan_id} is being made)"
            ));
            let c = c.clone();
            g.changed = true;
            drop(g);
            if matches!(was, Phase::Approved | Phase::Sent) {
                tracing::warn!(target: "cutmap::live", "approved plan {} withdrawn: map scan {scan} changed it", c.plan_id);
            }
            self.record(&c, "cutmap");
        }
    }

    /// The planning thread made `p`; it becomes the newest plan, waiting for approval (or
    /// refused). Its phase is set in `p`.
    pub fn plan_made(&self, p: &mut PlanState) {
        let mut g = self.lock();
        if g.pending.is_some_and(|n| n <= p.plan_id) {
            g.pending = None;
        }
        let c = Current {
            plan_id: p.plan_id,
            phase: if p.refused.is_some() {
                Phase::Refused
            } else {
                Phase::Planned
            },
            note: None,
            commands: p.commands,
            acknowledged: 0,
            spots: p
                .setpoints
                .iter()
                .map(|s| [s.station_chainage_m, s.station_left_m])
                .collect(),
        };
        p.phase = c.phase;
        p.phase_note = None;
        p.acknowledged = 0;
        g.current = Some(c.clone());
        drop(g);
        self.record(&c, "cutmap");
    }

    /// Releases plan `plan_id` (operator `user`).
    pub fn approve(&self, user: &str, plan_id: u64) -> Result<String, String> {
        let mut g = self.lock();
        let c = newest(&mut g, plan_id, ": approve it when it is shown", "")?;
        match c.phase {
            Phase::Planned if c.commands > 0 => {}
            Phase::Planned => return Err(format!("plan {plan_id} has no setpoint")),
            Phase::Approved | Phase::Sent | Phase::Done => {
                return Err(format!("plan {plan_id} is approved already"))
            }
            Phase::Withdrawn => return Err(format!("plan {plan_id} was withdrawn")),
            Phase::Refused => {
                return Err(format!(
                    "plan {plan_id} was refused: there is nothing to approve"
                ))
            }
        }
        c.phase = Phase::Approved;
        c.note = Some(format!("approved by {user}"));
        let c = c.clone();
        g.changed = true;
        drop(g);
        tracing::info!(target: "cutmap::live", "plan {plan_id} approved by {user:?}");
        self.record(&c, user);
        self.wake();
        Ok(format!("plan {plan_id} approved"))
    }

    /// Withdraws the newest plan (operator `user`).
    pub fn abort(&self, user: &str) -> Result<String, String> {
        let mut g = self.lock();
        let Some(c) = g.current.as_mut() else {
            return Err("there is no plan".into());
        };
        if !matches!(c.phase, Phase::Planned | Phase::Approved | Phase::Sent) {
            return Err(format!(
                "plan {} is not waiting, approved or sent",
                c.plan_id
            ));
        }
        c.phase = Phase::Withdrawn;
        c.note = Some(format!("aborted by {user}"));
        let c = c.clone();
        g.changed = true;
        drop(g);
        tracing::warn!(target: "cutmap::live", "plan {} aborted by {user:?}", c.plan_id);
        self.record(&c, user);
        self.wake();
        Ok(format!("plan {} withdrawn", c.plan_id))
    }

    fn wake(&self) {
        if let Some(f) = self.notify.get() {
            f();
        }
    }

    /// Copies the phase into the state's plan (the worker); whether anything changed since
    /// the last call.
    pub fn apply(&self, plan: Option<&mut PlanState>) -> bool {
        let mut g = self.lock();
        let changed = std::mem::take(&mut g.changed);
        if let (Some(p), Some(c)) = (plan, g.current.as_ref()) {
            if p.plan_id == c.plan_id {
                p.phase = c.phase;
                p.phase_note = c.note.clone();
                p.acknowledged = c.acknowledged;
            }
        }
        changed
    }

    /// The plan released to the controller (approved or sent), if any: its id.
    pub fn released(&self) -> Option<u64> {
        let g = self.lock();
        g.current
            .as_ref()
            .filter(|c| {
                matches!(c.phase, Phase::Approved | Phase::Sent)
                    && g.pending.is_none()
                    && g.controller_lost.is_none()
            })
            .map(|c| c.plan_id)
    }

    /// The controller takes setpoint `index` of plan `plan_id` (controller user `user`):
    /// only the released newest plan's next setpoint, in order from 0.
    pub fn acknowledge(&self, user: &str, plan_id: u64, index: u32) -> Result<String, String> {
        let mut g = self.lock();
        let at = g.machine_at;
        let c = newest(&mut g, plan_id, ": stop", ": stop")?;
        if !matches!(c.phase, Phase::Approved | Phase::Sent) {
            return Err(format!(
                "plan {plan_id} is not released (it is {}): stop",
                c.phase.word()
            ));
        }
        if index as usize != c.acknowledged {
            return Err(format!(
                "setpoint {index} is not the next one of plan {plan_id}: that is {} of {}",
                c.acknowledged, c.commands
            ));
        }
        // A setpoint is cut from its station: only while the machine stands there.
        let Some(spot) = c.spots.get(index as usize).copied() else {
            return Err(format!("plan {plan_id} has no setpoint {index}"));
        };
        let here = at.is_some_and(|m| {
            (m[0] - spot[0]).abs() <= STATION_TOLERANCE_M
                && (m[1] - spot[1]).abs() <= STATION_TOLERANCE_M
        });
        if !here {
            let seen = at.map_or("not seen yet".to_string(), |m| {
                format!("last seen at chainage {:.2} m, {:.2} m left", m[0], m[1])
            });
            return Err(format!(
                "setpoint {index} of plan {plan_id} is cut with the machine at chainage {:.2} m, {:.2} m left; the machine is {seen}: tram there and scan first",
                spot[0], spot[1]
            ));
        }
        c.acknowledged += 1;
        let was = c.phase;
        c.phase = if c.acknowledged >= c.commands {
            Phase::Done
        } else {
            Phase::Sent
        };
        c.note = Some(format!(
            "setpoint {index} of {} taken by the controller ({user})",
            c.commands
        ));
        let c = c.clone();
        g.changed = true;
        drop(g);
        if c.phase != was || c.phase == Phase::Done {
            tracing::info!(target: "cutmap::live", "plan {plan_id} {} ({user:?})", c.phase.word());
        }
        self.record(&c, user);
        self.wake();
        Ok(format!(
            "setpoint {index} of plan {plan_id} is yours ({} of {} taken)",
            c.acknowledged, c.commands
        ))
    }

    /// With the OPC UA interface: the heartbeat was lost (`Some(why)`: a released plan is
    /// withdrawn, none is released until it is back) or is back (`None`).
    pub fn controller(&self, lost: Option<String>) {
        let mut g = self.lock();
        g.controller_lost = lost.clone();
        let Some(why) = lost else { return };
        let Some(c) = g.current.as_mut() else { return };
        if matches!(c.phase, Phase::Approved | Phase::Sent) {
            c.phase = Phase::Withdrawn;
            c.note = Some(format!("withdrawn: {why}"));
            let c = c.clone();
            g.changed = true;
            drop(g);
            tracing::warn!(target: "cutmap::live", "released plan {} withdrawn: {why}", c.plan_id);
            self.record(&c, "cutmap");
            self.wake();
        }
    }

    /// Where the last mapped scan put the machine (chainage, lateral offset, m).
    pub fn machine_at(&self, chainage_m: f64, left_m: f64) {
        self.lock().machine_at = Some([chainage_m, left_m]);
    }

    /// Whether the worker can make a plan now (`Err`: why not).
    pub fn set_can_plan(&self, can: Result<(), String>) {
        self.lock().cannot_plan = can.err();
    }

    /// A new plan from the current map (RequestPlan, by `user`); the worker makes it.
    pub fn request_plan(&self, user: &str) -> Result<String, String> {
        let mut g = self.lock();
        if let Some(why) = &g.cannot_plan {
            return Err(format!("no plan can be made: {why}"));
        }
        g.requested = true;
        drop(g);
        tracing::info!(target: "cutmap::live", "a new plan requested by {user:?}");
        self.wake();
        Ok("a new plan is being made from the current map".into())
    }

    /// Whether a plan was requested since the last call (the worker).
    pub fn take_request(&self) -> bool {
        std::mem::take(&mut self.lock().requested)
    }
}

/// The newest plan if it is `plan_id` and may be acted on: the controller is there and no
/// newer plan is being made. `pending_hint` and `stale_hint` end the two refusals.
fn newest<'a>(
    g: &'a mut Inner,
    plan_id: u64,
    pending_hint: &str,
    stale_hint: &str,
) -> Result<&'a mut Current, String> {
    if let Some(why) = &g.controller_lost {
        return Err(format!("nothing is released while {why}"));
    }
    if let Some(n) = g.pending {
        return Err(format!(
            "plan {n} is being made from a newer scan{pending_hint}"
        ));
    }
    let Some(c) = g.current.as_mut() else {
        return Err("there is no plan".into());
    };
    if c.plan_id != plan_id {
        return Err(format!(
            "plan {plan_id} is not the newest plan (that is plan {}){stale_hint}",
            c.plan_id
        ));
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plan of `commands` setpoints, all cut standing at chainage 10 m on the centre line.
    fn planned(id: u64, commands: usize) -> PlanState {
        let mut p = PlanState::new(id);
        p.commands = commands;
        p.setpoints = (0..commands)
            .map(|index| crate::state::Setpoint {
                index,
                station: 0,
                station_chainage_m: 10.0,
                station_left_m: 0.0,
                kind: cutmap_core::plan::CommandKind::Cut,
                theta1_deg: 0.0,
                theta2_deg: 0.0,
                d_m: 0.0,
                strokes: Default::default(),
                time_s: 0.0,
                target_chainage_m: 12.0,
                target_y_m: 2.0,
                target_z_m: 1.0,
            })
            .collect();
        p
    }

    #[test]
    fn the_controller_takes_setpoints_in_order_and_a_lost_heartbeat_withdraws_the_plan() {
        let d = tempfile::tempdir().unwrap();
        let r = Release::new(d.path().join(RELEASES_FILE));
        // With the OPC UA interface on, nothing is released before the first heartbeat.
        r.controller(Some("no heartbeat from the controller yet".into()));
        let mut p = planned(1, 3);
        r.plan_made(&mut p);
        assert!(r.approve("ana", 1).unwrap_err().contains("heartbeat"));
        assert!(r
            .acknowledge("plc", 1, 0)
            .unwrap_err()
            .contains("heartbeat"));
        r.controller(None);
        assert!(r
            .acknowledge("plc", 1, 0)
            .unwrap_err()
            .contains("not released"));
        r.approve("ana", 1).unwrap();
        assert_eq!(r.released(), Some(1));
        // The machine must stand at the setpoint's station.
        assert!(r
            .acknowledge("plc", 1, 0)
            .unwrap_err()
            .contains("not seen yet"));
        r.machine_at(10.6, 0.0);
        assert!(r
            .acknowledge("plc", 1, 0)
            .unwrap_err()
            .contains("tram there"));
        r.machine_at(10.1, -0.2);
        assert!(r
            .acknowledge("plc", 2, 0)
            .unwrap_err()
            .contains("not the newest"));
        assert!(r
            .acknowledge("plc", 1, 1)
            .unwrap_err()
            .contains("not the next"));
        r.acknowledge("plc", 1, 0).unwrap();
        r.apply(Some(&mut p));
        assert_eq!((p.phase, p.acknowledged), (Phase::Sent, 1));
        assert_eq!(r.released(), Some(1), "a sent plan stays released");
        r.acknowledge("plc", 1, 1).unwrap();
        r.acknowledge("plc", 1, 2).unwrap();
        r.apply(Some(&mut p));
        assert_eq!((p.phase, p.acknowledged), (Phase::Done, 3));
        assert!(r
            .acknowledge("plc", 1, 3)
            .unwrap_err()
            .contains("not released"));
        assert_eq!(r.released(), None);
        // A done plan is not withdrawn by the next scan; a sent one is.
        r.newer_plan_coming(2, 2);
        r.apply(Some(&mut p));
        assert_eq!(p.phase, Phase::Done);
        let mut p2 = planned(2, 2);
        r.plan_made(&mut p2);
        r.approve("ana", 2).unwrap();
        r.acknowledge("plc", 2, 0).unwrap();
        r.controller(Some(
            "the controller's heartbeat has not changed for 2.1 s".into(),
        ));
        r.apply(Some(&mut p2));
        assert_eq!(p2.phase, Phase::Withdrawn);
        assert!(p2.phase_note.as_deref().unwrap().contains("heartbeat"));
        assert!(r.acknowledge("plc", 2, 1).is_err());
        r.controller(None);
        assert!(r
            .acknowledge("plc", 2, 1)
            .unwrap_err()
            .contains("not released"));
        assert!(r.approve("ana", 2).unwrap_err().contains("withdrawn"));
        // A plan requested: refused until the worker can plan, then taken once.
        r.set_can_plan(Err("no scan is in the map yet".into()));
        assert!(r.request_plan("plc").unwrap_err().contains("no scan"));
        r.set_can_plan(Ok(()));
        r.request_plan("plc").unwrap();
        assert!(r.take_request());
        assert!(!r.take_request());
    }

    #[test]
    fn only_the_newest_waiting_plan_is_approved_and_a_new_scan_withdraws_it() {
        let d = tempfile::tempdir().unwrap();
        let r = Release::new(d.path().join(RELEASES_FILE));
        assert!(r.approve("ana", 1).is_err(), "no plan");
        r.newer_plan_coming(1, 1);
        let mut p1 = planned(1, 4);
        r.plan_made(&mut p1);
        assert_eq!(p1.phase, Phase::Planned);
        assert!(r.approve("ana", 2).unwrap_err().contains("not the newest"));
        assert_eq!(r.released(), None);
        r.approve("ana", 1).unwrap();
        assert!(r.approve("ana", 1).unwrap_err().contains("already"));
        assert_eq!(r.released(), Some(1));
        assert!(r.apply(Some(&mut p1)));
        assert_eq!(p1.phase, Phase::Approved);
        assert!(!r.apply(Some(&mut p1)), "nothing new");
        // A newer scan: withdrawn, and nothing is approved while plan 2 is made.
        r.newer_plan_coming(2, 2);
        assert_eq!(r.released(), None);
        r.apply(Some(&mut p1));
        assert_eq!(p1.phase, Phase::Withdrawn);
        assert!(r.approve("ana", 1).unwrap_err().contains("being made"));
        let mut p2 = planned(2, 0);
        r.plan_made(&mut p2);
        assert!(r.approve("ana", 2).unwrap_err().contains("no setpoint"));
        let mut p3 = PlanState::refused(3, "unsafe");
        r.plan_made(&mut p3);
        assert_eq!(p3.phase, Phase::Refused);
        assert!(r.approve("ana", 3).unwrap_err().contains("refused"));
        let mut p4 = planned(4, 2);
        r.plan_made(&mut p4);
        r.approve("bob", 4).unwrap();
        r.abort("bob").unwrap();
        assert_eq!(r.released(), None);
        assert!(r.approve("bob", 4).unwrap_err().contains("withdrawn"));
        let log = std::fs::read_to_string(d.path().join(RELEASES_FILE)).unwrap();
        let phases: Vec<String> = log
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["phase"]
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        assert_eq!(
            phases,
            [
                "planned",
                "approved",
                "withdrawn",
                "planned",
                "refused",
                "planned",
                "approved",
                "withdrawn"
            ]
        );
    }
}

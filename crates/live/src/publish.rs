//! Publishing to the mine over the live Zenoh session (docs/messages.md): the live state
//! turned into the message set's bodies, every outbox message put under its key, and the
//! machine's history answered from the outbox to a subscriber catching up
//! (`…/history?since=N`: every message after N still there, at most 2,000 an answer;
//! `…/history?last`: the newest one).
//!
//! A put that finds no route (the office down, the link cut) is dropped: the outbox has
//! the message, and the office asks for it (`…/history?since=N`) when it sees the gap or
//! comes back.

use std::path::PathBuf;
use std::sync::{mpsc, Mutex};

use anyhow::{anyhow, Result};
use zenoh::Wait;

use cutmap_core::design::Alignment;
use cutmap_core::frames::{Mine, Roadway, Transform};
use cutmap_messages::{Origin, PlanEvent, PlanSetpoint, ScanSummary, SectionsUpdate};

use crate::outbox::{history, Head, Outbox};
use crate::state::{Outcome, PlanState, ScanEvent, Window};

/// A scan's event as the message set's summary.
pub fn scan_summary(e: &ScanEvent, face_chainage_m: Option<f64>) -> ScanSummary {
    ScanSummary {
        map_scan: e.map_scan,
        stamp_ns: e.stamp_ns,
        outcome: match e.outcome {
            Outcome::Mapped => "mapped",
            Outcome::Rejected => "rejected",
            Outcome::Refused => "refused",
        }
        .into(),
        reasons: e.reasons.clone(),
        points: e.points,
        points_in_raster: e.points_in_raster,
        pose: e.pose,
        chainage_m: e.chainage_m,
        face_chainage_m,
        latency_ms: e.latency_ms,
        recovered: e.recovered,
    }
}

/// Where the design puts the roadway in the mine (its `[placement]`, or a LandXML
/// alignment's own): the sections' centrelines go out in the mine frame.
pub struct InTheMine<'a> {
    /// The design's centreline.
    pub alignment: &'a Alignment,
    /// Roadway frame → mine frame.
    pub to_mine: Transform<Roadway, Mine>,
}

/// Chord error of a section's centreline, m.
const CENTRELINE_TOLERANCE_M: f64 = 0.001;

/// The window after scan `map_scan`; with the sections' centrelines in the mine where
/// the design places the roadway there.
pub fn sections(map_scan: u64, w: &Window, mine: Option<&InTheMine>) -> SectionsUpdate {
    let mm = |v: f64| (v * 1000.0).round() / 1000.0;
    let centrelines_mine = mine.map_or_else(Vec::new, |m| {
        w.sections
            .iter()
            .map(|r| {
                m.alignment
                    .centreline(r.chainage_from_m, r.chainage_to_m, CENTRELINE_TOLERANCE_M)
                    .into_iter()
                    .map(|p| m.to_mine.apply(p).to_array().map(mm))
                    .collect()
            })
            .collect()
    });
    SectionsUpdate {
        map_scan,
        from_m: w.from_m,
        to_m: w.to_m,
        cells: w.cells,
        volume_m3: w.volume_m3,
        sections: w.sections.clone(),
        centrelines_mine,
    }
}

/// A plan as the message set's event. The setpoints go with the approval only (the record
/// of what was released to the controller): a plan is re-made after most scans, and its
/// setpoints are some 50 kB.
pub fn plan_event(p: &PlanState) -> PlanEvent {
    let with_setpoints = p.phase == crate::state::Phase::Approved;
    PlanEvent {
        plan_id: p.plan_id,
        current_at_scan: p.current_at_scan,
        phase: p.phase.word().into(),
        phase_note: p.phase_note.clone(),
        refused: p.refused.clone(),
        regions: p.regions,
        unreachable: p.unreachable,
        total_time_s: p.total_time_s,
        min_clearance_m: p.min_clearance_m,
        acknowledged: p.acknowledged,
        commands: p.setpoints.len(),
        setpoints: p
            .setpoints
            .iter()
            .filter(|_| with_setpoints)
            .map(|s| PlanSetpoint {
                index: s.index,
                station: s.station,
                station_chainage_m: s.station_chainage_m,
                station_left_m: s.station_left_m,
                kind: serde_json::to_value(s.kind)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default(),
                theta1_deg: s.theta1_deg,
                theta2_deg: s.theta2_deg,
                d_m: s.d_m,
                strokes_m: [
                    s.strokes.slew_left,
                    s.strokes.slew_right,
                    s.strokes.lift,
                    s.strokes.telescopic,
                ],
                time_s: s.time_s,
                target_chainage_m: s.target_chainage_m,
                target_y_m: s.target_y_m,
                target_z_m: s.target_z_m,
            })
            .collect(),
    }
}

/// The history queryable; dropping it undeclares it and stops its thread.
pub struct Publishing {
    _queryable: zenoh::query::Queryable<()>,
}

/// Puts every outbox message on `session` from now on, and answers the machine's history
/// from the state folder `dir`.
pub fn attach(session: &zenoh::Session, outbox: &mut Outbox, dir: PathBuf) -> Result<Publishing> {
    let s = session.clone();
    outbox.add_sink(Box::new(move |key, bytes| {
        if let Err(e) = s.put(key, bytes.to_vec()).wait() {
            tracing::warn!(target: "cutmap::publish", "cannot put {key}: {e}");
        }
    }));
    let origin = outbox.origin().clone();
    let head = outbox.head();
    // Queries are answered on a thread of their own: reading the outbox must not hold up
    // Zenoh's threads.
    let (tx, rx) = mpsc::sync_channel::<zenoh::query::Query>(16);
    let key = origin.history_key();
    let queryable = session
        .declare_queryable(&key)
        .callback(move |q| {
            if tx.try_send(q).is_err() {
                tracing::warn!(target: "cutmap::publish", "history queries are queued 16 deep: one dropped (the asker asks again)");
            }
        })
        .wait()
        .map_err(|e| anyhow!("cannot declare the history queryable {key}: {e}"))?;
    tracing::info!(target: "cutmap::publish", "publishing as {origin} under {}/*, history at {key}", origin.key_base());
    std::thread::Builder::new()
        .name("history".into())
        .spawn(move || {
            for q in rx {
                answer(&q, &origin, &dir, &head);
            }
        })?;
    Ok(Publishing {
        _queryable: queryable,
    })
}

fn answer(q: &zenoh::query::Query, origin: &Origin, dir: &std::path::Path, head: &Mutex<Head>) {
    let (last_seq, last_line) = match head.lock() {
        Ok(h) => (h.seq, h.line.clone()),
        Err(_) => return,
    };
    // `?last`: only the newest message (a subscriber learning which machines there are).
    if q.parameters().contains_key("last") {
        if last_seq > 0 {
            let _ = q.reply(origin.history_key(), last_line).wait();
        }
        return;
    }
    let since = match q.parameters().get("since").map(str::parse::<u64>) {
        None => 0,
        Some(Ok(n)) => n,
        Some(Err(_)) => {
            let _ = q
                .reply_err(format!(
                    "since={:?}: expected a message number",
                    q.parameters().get("since").unwrap_or_default()
                ))
                .wait();
            return;
        }
    };
    if since >= last_seq {
        // Nothing newer: answered without reading the outbox.
        return;
    }
    match history(dir, since) {
        Ok(msgs) => {
            for e in msgs {
                // Under the history key (a reply must match the query's key); the
                // envelope says its kind.
                if let Err(err) = q.reply(origin.history_key(), e.encode()).wait() {
                    tracing::warn!(target: "cutmap::publish", "cannot answer a history query of {origin}: {err}");
                    return;
                }
            }
        }
        Err(err) => {
            tracing::error!(target: "cutmap::publish", "cannot read the outbox for a history query: {err:#}");
            let _ = q.reply_err(format!("{err:#}")).wait();
        }
    }
}

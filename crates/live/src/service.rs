//! The live map: one [`RoadwayMap`] (the engine every command uses) kept across scans,
//! each scan decoded, matched to its pose, checked and merged by the engine, the region
//! around the machine reported and the re-cut re-planned; the state written after every
//! scan and the map snapshotted atomically every N scans or seconds.
//!
//! Crash safety is the recording plus the snapshot: every message is in the recording
//! before it is mapped (see `intake.rs`), and every snapshot lists the recording position
//! of each scan in it. At start, [`LiveMap::open`] loads the snapshot and
//! [`LiveMap::recover`] maps every scan the recording holds after it — so a `kill -9` at
//! any moment, mid-snapshot included, loses no scan that was received.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use cutmap_core::engine::RoadwayMap;
use cutmap_core::frames::{Body, Cloud, Lidar, Roadway, Transform};
use cutmap_core::plan::PlanConfig;
use cutmap_io::config::{load_design, load_machine, DesignConfig, MachineConfig};
use cutmap_io::mapfile::{self, MapMeta, ScanRecord};
use cutmap_io::ros2::{decode_point_cloud2, LogPosition, PointCloud2};
use cutmap_pipeline::{store, MapSettings};

use crate::config::{LiveConfig, PoseSource};
use crate::controller_link::ControllerLink;
use crate::intake::ScanMsg;
use crate::outbox::Outbox;
use crate::planner::{PlanContext, PlanJob, PlanKey, Planner};
use crate::poses::PoseMatch;
use crate::release::Release;
use crate::state::{self, Counters, LiveState, Outcome, Phase, PlanState, ScanEvent, Window};
use crate::surface_out::SurfaceOut;
use cutmap_messages::Body as MsgBody;
use cutmap_page::Board;

/// A scan decoded, before its pose is known.
pub struct Decoded {
    msg: ScanMsg,
    cloud: PointCloud2,
}

impl Decoded {
    /// The header stamp, ns.
    pub fn stamp_ns(&self) -> i64 {
        self.cloud.stamp.as_ns()
    }
}

/// The last plan handed to the planning thread.
struct LastPlan {
    /// What it is made from.
    key: PlanKey,
    /// The scan it is of.
    plan_id: u64,
    /// The last scan whose inputs were the same.
    current_at: u64,
}

/// The files of a state folder.
pub struct StatePaths {
    /// `--state DIR`.
    pub dir: PathBuf,
}

impl StatePaths {
    /// The map snapshot.
    pub fn map(&self) -> PathBuf {
        self.dir.join(mapfile::MAP_FILE_NAME)
    }
    /// The recording's folder.
    pub fn log_dir(&self) -> PathBuf {
        self.dir.join("log")
    }
    /// The current plan's commands.
    pub fn plan(&self) -> PathBuf {
        self.dir.join("plan.json")
    }
}

/// The recording's file prefix.
pub const LOG_PREFIX: &str = "live";

/// The live map and everything kept with it.
pub struct LiveMap {
    design: DesignConfig,
    machine: MachineConfig,
    planner: Option<Planner>,
    /// The last plan submitted.
    last_plan: Option<LastPlan>,
    cfg: LiveConfig,
    map: RoadwayMap,
    meta: MapMeta,
    paths: StatePaths,
    state: LiveState,
    events: File,
    last_stamp: Option<i64>,
    /// The last plan id given, this process or an earlier one on the folder.
    last_plan_id: u64,
    /// The stamp of the last scan in the map's records (the snapshot's, once saved).
    record_stamp: Option<i64>,
    /// Which recording file holds which poses (the retention keeps what recovery needs).
    pose_files: Arc<crate::retention::PoseFiles>,
    since_snapshot: u32,
    last_snapshot: Instant,
    seq: u64,
    /// The newest plan's release (approval by an operator).
    release: Arc<Release>,
    /// The operator's page, if it is on.
    board: Option<Arc<Board>>,
    /// The controller's OPC UA interface, and the live side of it.
    controller: Option<(Arc<cutmap_opcua::Controller>, Arc<ControllerLink>)>,
    /// The last window's inputs (chainage, pose and its record), for a requested plan.
    last_window: Option<(f64, Transform<Body, Roadway>, [f64; 6])>,
    /// What the machine tells the mine (`[publish]`).
    outbox: Option<Outbox>,
    /// What the mine was last sent of the unrolled map (with `[publish]`).
    surface_out: Option<SurfaceOut>,
    /// The plan as last published: (id, phase, acknowledged).
    plan_published: Option<(u64, Phase, usize)>,
    /// The cells queries handed over by the `…/cells` queryable (with `[publish]`).
    cells_desk: Option<crate::cells_out::CellsDesk>,
}

impl LiveMap {
    /// Loads the design and the machine, builds the map as `cutmap detect --scan-list`
    /// would (the same settings, so the same cells), and loads the snapshot of `state_dir`
    /// if there is one (it must have been made with the same design and settings).
    pub fn open(
        design_path: &Path,
        machine_path: &Path,
        state_dir: &Path,
        cfg: LiveConfig,
        source: String,
    ) -> Result<LiveMap> {
        let design = load_design(design_path)?;
        let machine = load_machine(machine_path)?;
        let model = machine.machine_model();
        let mut map = cutmap_pipeline::build_map(&design, &MapSettings::default(), Some(&machine))?;
        // The one engine, on one thread: the live loop's latency is measured on one core.
        map.set_threads(1);
        std::fs::create_dir_all(state_dir)
            .with_context(|| format!("cannot create the state folder {}", state_dir.display()))?;
        let paths = StatePaths {
            dir: state_dir.to_path_buf(),
        };
        let identity = store::identity(design_path, &map, "roadway", Some(machine_path))?;
        let mut meta = MapMeta {
            identity: identity.clone(),
            scans: Vec::new(),
        };
        if paths.map().exists() {
            let (loaded, m) = mapfile::load_map(
                &paths.map(),
                &design.design,
                design_path,
                design.cell,
                map.config(),
                &identity,
            )
            .with_context(|| {
                format!(
                    "{}: the state folder's map cannot continue with this design and machine; \
                     give another --state folder",
                    state_dir.display()
                )
            })?;
            map = loaded;
            map.set_threads(1);
            meta = m;
        }
        let events = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(state_dir.join(state::EVENTS_FILE))
            .with_context(|| {
                format!(
                    "cannot open {}",
                    state_dir.join(state::EVENTS_FILE).display()
                )
            })?;
        let state = LiveState {
            format: state::STATE_FORMAT,
            source,
            pid: std::process::id(),
            updated_unix_s: state::unix_now(),
            counters: Counters::default(),
            map_scans: meta.scans.len(),
            map_cells: map.counts(),
            face_chainage_m: map.face_chainage_m(),
            last_scan: None,
            window: None,
            plan: None,
            plan_pending: None,
            snapshot_scans: meta.scans.len(),
            guidance: None,
            last_faults: Vec::new(),
            peak_rss_kib: 0,
            rss_kib: 0,
            publish_ms: 0.0,
            outbox_ms: 0.0,
        };
        let planner = match (model, cfg.plan.enabled) {
            (Some(model), true) => Some(
                Planner::start(PlanContext {
                    design: design.design.clone(),
                    model,
                    lateral_offsets_m: machine
                        .lateral_offsets_m
                        .clone()
                        .unwrap_or_else(|| vec![0.0]),
                    config: PlanConfig {
                        pose_uncertainty: machine
                            .pose_uncertainty
                            .unwrap_or_else(cutmap_core::plan::PoseUncertainty::typical),
                        ..PlanConfig::default()
                    },
                    plan_file: paths.plan(),
                    plans_file: state_dir.join(crate::planner::PLANS_FILE),
                })
                .context("cannot start the planning thread")?,
            ),
            _ => None,
        };
        let outbox = match &cfg.publish {
            Some(p) => Some(Outbox::open(state_dir, p)?),
            None => None,
        };
        let release = Arc::new(Release::new(state_dir.join(crate::release::RELEASES_FILE)));
        release.set_can_plan(if planner.is_some() {
            Err("no scan is in the map yet".into())
        } else if !cfg.plan.enabled {
            Err("planning is off ([plan] enabled = false)".into())
        } else {
            Err("the machine file has no [boom]: nothing to plan".into())
        });
        Ok(LiveMap {
            design,
            machine,
            planner,
            last_plan: None,
            cfg,
            map,
            meta,
            paths,
            state,
            events,
            last_stamp: None,
            record_stamp: None,
            last_plan_id: crate::planner::last_plan_id(&state_dir.join(crate::planner::PLANS_FILE)),
            pose_files: Arc::default(),
            since_snapshot: 0,
            last_snapshot: Instant::now(),
            seq: 0,
            release,
            board: None,
            controller: None,
            last_window: None,
            outbox,
            plan_published: None,
            cells_desk: None,
            surface_out: None,
        })
    }

    /// The map.
    pub fn map(&self) -> &RoadwayMap {
        &self.map
    }

    /// The map's scan records (recording positions, payload hashes, poses).
    pub fn meta(&self) -> &MapMeta {
        &self.meta
    }

    /// The latest state.
    pub fn state(&self) -> &LiveState {
        &self.state
    }

    /// The counters, for the receiving side to fill in.
    pub fn counters_mut(&mut self) -> &mut Counters {
        &mut self.state.counters
    }

    /// The state folder.
    pub fn paths(&self) -> &StatePaths {
        &self.paths
    }

    /// The recording position of the last scan in the map (recovery starts after it).
    pub fn last_mapped_position(&self) -> Option<LogPosition> {
        self.meta.scans.last().and_then(|r| parse_position(&r.path))
    }

    /// The next scan's stamp must come after `stamp_ns` (recovery: the snapshot's last
    /// scan's).
    pub fn follow_stamp(&mut self, stamp_ns: i64) {
        self.last_stamp = Some(stamp_ns);
        self.record_stamp = Some(stamp_ns);
    }

    /// Which recording file holds which poses: the intake and the recovery note them.
    pub fn pose_files(&self) -> Arc<crate::retention::PoseFiles> {
        self.pose_files.clone()
    }

    /// Decodes a scan; a scan that cannot be decoded is refused (event written).
    pub fn decode(&mut self, msg: ScanMsg, recovered: bool) -> Option<Decoded> {
        match decode_point_cloud2(&msg.payload, self.cfg.state.max_points_per_scan) {
            Ok(cloud) => Some(Decoded { msg, cloud }),
            Err(e) => {
                let reason = format!("{}: PointCloud2 {e}", self.cfg.ros.cloud_topic);
                self.refuse(&msg, 0, 0, reason, recovered);
                None
            }
        }
    }

    /// Maps a decoded scan with the pose `pose_at` gives for its stamp; writes the event
    /// and the state. Returns the event.
    pub fn map_scan(
        &mut self,
        d: Decoded,
        pose_at: &dyn Fn(i64) -> PoseMatch,
        recovered: bool,
    ) -> ScanEvent {
        let stamp = d.stamp_ns();
        let points = d.cloud.xyz.len() as u64;
        if let Some(prev) = self.last_stamp.replace(stamp) {
            if stamp <= prev {
                let reason = format!(
                    "{}: stamp {:.3} s is not after the previous scan's {:.3} s: the clock jumped back",
                    self.cfg.ros.cloud_topic,
                    stamp as f64 * 1e-9,
                    prev as f64 * 1e-9
                );
                return self.refuse(&d.msg, stamp, points, reason, recovered);
            }
        }
        if points == 0 {
            let reason = format!(
                "{}: no finite point ({} NaN)",
                self.cfg.ros.cloud_topic, d.cloud.nan_points
            );
            return self.refuse(&d.msg, stamp, points, reason, recovered);
        }
        let (pose, gap) = match self.pose_for(stamp, pose_at) {
            Ok(p) => p,
            Err(reason) => return self.refuse(&d.msg, stamp, points, reason, recovered),
        };
        let t0 = Instant::now();
        let cloud = Cloud::<Lidar>::assume_frame(d.cloud.xyz);
        let s = self
            .map
            .add_lidar_scan(&cloud, &self.machine.mount, &pose.0);
        self.record_stamp = Some(stamp);
        self.meta.scans.push(ScanRecord {
            path: format_position(&d.msg.log),
            size: d.msg.payload.len() as u64,
            hash: mapfile::content_hash(&d.msg.payload),
            pose: Some(pose.1),
        });
        let map_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let chainage = self
            .design
            .design
            .alignment
            .locate(pose.0.apply(cutmap_core::frames::Point::new(0.0, 0.0, 0.0)))
            .chainage;
        // A scan the checks kept out (a wrong pose, say) re-plans nothing.
        self.update_window(chainage, &pose.0, pose.1, d.msg.at, s.merged);
        let report_ms = t1.elapsed().as_secs_f64() * 1e3;
        let (outcome, reasons) = if s.merged {
            self.state.counters.scans_mapped += 1;
            (Outcome::Mapped, Vec::new())
        } else {
            self.state.counters.scans_rejected += 1;
            (
                Outcome::Rejected,
                s.faults.iter().map(|f| format!("{f:?}")).collect(),
            )
        };
        self.state.last_faults = s.faults.clone();
        // Every scan the engine saw (merged or rejected) is in the snapshot's records:
        // a run of rejected scans must not grow what recovery replays.
        self.since_snapshot += 1;
        self.seq += 1;
        let e = ScanEvent {
            seq: self.seq,
            map_scan: Some(self.meta.scans.len() as u64),
            log: d.msg.log.clone(),
            stamp_ns: stamp,
            outcome,
            reasons,
            points,
            points_in_raster: s.points_in_raster,
            pose_gap_ms: Some(gap as f64 * 1e-6),
            pose: Some(pose.1),
            chainage_m: Some(chainage),
            latency_ms: 0.0,
            map_ms,
            report_ms,
            skipped_so_far: self.state.counters.scans_skipped,
            recovered,
            done_unix_s: 0.0,
        };
        self.finish_event(e, d.msg.at)
    }

    /// The pose of a scan: the body in the roadway frame, and its record (position and
    /// the machine file's angles, degrees) — the transform is built from the record, as
    /// `cutmap detect --scan-list` builds it from a scan list's line.
    #[allow(clippy::type_complexity)]
    fn pose_for(
        &self,
        stamp: i64,
        pose_at: &dyn Fn(i64) -> PoseMatch,
    ) -> Result<((Transform<Body, Roadway>, [f64; 6]), i64), String> {
        let conv = self.machine.pose_rotation;
        let (pos, angles_deg, gap) = match &self.cfg.ros.pose {
            PoseSource::Fixed {
                position_m,
                angles_deg,
            } => (*position_m, *angles_deg, 0),
            PoseSource::List(list) => list.at(stamp, self.cfg.ros.max_pose_gap_ns)?,
            PoseSource::Topic { topic, .. } => match pose_at(stamp) {
                PoseMatch::Found(p, gap) => {
                    let r = p.orientation.to_rotation_matrix().into_inner();
                    (p.position_m, conv.angles(&r).map(f64::to_degrees), gap)
                }
                PoseMatch::Wait => return Err(format!("{topic}: no pose at the scan's stamp yet")),
                PoseMatch::Missing(why) => return Err(format!("{topic}: {why}")),
            },
        };
        let rec = [
            pos[0],
            pos[1],
            pos[2],
            angles_deg[0],
            angles_deg[1],
            angles_deg[2],
        ];
        let t = Transform::assume_pose(conv, angles_deg.map(f64::to_radians), pos);
        Ok(((t, rec), gap))
    }

    fn update_window(
        &mut self,
        chainage: f64,
        pose: &Transform<Body, Roadway>,
        pose_rec: [f64; 6],
        received: Instant,
        replan: bool,
    ) {
        let (from, to) = (
            chainage - self.cfg.plan.behind_m,
            chainage + self.cfg.plan.ahead_m,
        );
        // The window's cells, listed once for the report and the plan.
        let cells = self.map.classified_cells_between(from, to);
        let (r, columns, (i0, i1)) = self.map.report_and_columns_of_window(&cells, from, to);
        self.state.window = Some(Window {
            from_m: from,
            to_m: to,
            cells: r.cells,
            volume_m3: r.volume_m3,
            sections: r.sections,
        });
        self.state.map_cells = self.map.counts();
        self.state.face_chainage_m = self.map.face_chainage_m();
        self.state.map_scans = self.meta.scans.len();
        let g = crate::guidance::guidance(
            &self.design.design.alignment,
            pose,
            self.state.face_chainage_m,
        );
        if replan {
            // A mapped scan: where the machine stands for the controller's setpoints.
            self.release.machine_at(g.chainage_m, g.lateral_offset_m);
        }
        self.state.guidance = Some(g);
        if let Some(b) = &self.board {
            b.publish_columns(
                i0,
                i1,
                columns.iter().map(|c| (c.i as u32, c.u_bin, c.delta)),
            );
        }
        if !self.cfg.plan.enabled || !replan {
            return;
        }
        self.last_window = Some((chainage, *pose, pose_rec));
        if self.planner.is_some() {
            self.release.set_can_plan(Ok(()));
        }
        // The scan's number in the map (it is in the map's records by now), unless an
        // earlier process on this folder gave that number already (recovery maps the
        // scans the run skipped, so numbers after the snapshot can shift).
        let scan_no = self.meta.scans.len() as u64;
        let plan_id = scan_no.max(self.last_plan_id + 1);
        let Some(planner) = &self.planner else {
            self.last_plan_id = plan_id;
            let mut refused =
                PlanState::refused(plan_id, "the machine file has no [boom]: nothing to plan");
            refused.current_at_scan = scan_no;
            self.state.plan = Some(refused);
            return;
        };
        let under = crate::planner::under_cells(cells);
        let face = self.map.face_chainage_m();
        let start = self
            .controller
            .as_ref()
            .and_then(|(_, link)| link.fresh_strokes());
        let key = PlanKey::new(&under, face, pose_rec, planner.stations()).with_boom(start);
        if let Some(last) = self.last_plan.as_mut().filter(|l| l.key.same_plan(&key)) {
            // The plan made (or being made) for these inputs stands.
            last.current_at = scan_no;
            if let Some(p) = self
                .state
                .plan
                .as_mut()
                .filter(|p| p.plan_id == last.plan_id)
            {
                p.current_at_scan = scan_no;
            }
            return;
        }
        self.last_plan_id = plan_id;
        self.last_plan = Some(LastPlan {
            key,
            plan_id,
            current_at: scan_no,
        });
        self.state.plan_pending = Some(plan_id);
        self.release.newer_plan_coming(plan_id, scan_no);
        self.release.apply(self.state.plan.as_mut());
        planner.submit(PlanJob {
            plan_id,
            scan: scan_no,
            under,
            face,
            pose: *pose,
            pose_rec,
            received,
            start,
        });
    }

    /// Takes a plan the planning thread finished into the state (and writes it). Returns
    /// whether there was one.
    pub fn collect_plan(&mut self) -> bool {
        let Some(done) = self.planner.as_ref().and_then(|p| p.take_done()) else {
            return false;
        };
        self.merge_plan(done);
        self.flush_state();
        true
    }

    /// Makes the plan still waiting and takes it in (at stop).
    pub fn finish_plans(&mut self) {
        if let Some(done) = self.planner.as_mut().and_then(|p| p.finish()) {
            self.merge_plan(done);
        }
    }

    fn merge_plan(&mut self, mut p: PlanState) {
        if self
            .state
            .plan
            .as_ref()
            .is_some_and(|old| old.plan_id > p.plan_id)
        {
            return;
        }
        if let Some(last) = self.last_plan.as_ref().filter(|l| l.plan_id == p.plan_id) {
            p.current_at_scan = last.current_at;
        }
        if self.state.plan_pending.is_some_and(|n| n <= p.plan_id) {
            self.state.plan_pending = None;
        }
        self.release.plan_made(&mut p);
        self.state.plan = Some(p);
    }

    /// Takes an approval or abort (from the page) into the state (and writes it). Returns
    /// whether there was one.
    pub fn collect_release(&mut self) -> bool {
        if !self.release.apply(self.state.plan.as_mut()) {
            return false;
        }
        self.flush_state();
        true
    }

    /// The live side of the controller interface (to start the OPC UA server with).
    pub fn controller_link(&self) -> Arc<ControllerLink> {
        Arc::new(ControllerLink::new(
            self.release.clone(),
            self.machine.machine_model(),
            self.machine.pose_rotation,
        ))
    }

    /// Starts publishing to the controller's OPC UA interface.
    pub fn attach_controller(
        &mut self,
        controller: Arc<cutmap_opcua::Controller>,
        link: Arc<ControllerLink>,
    ) {
        self.controller = Some((controller, link));
        self.flush_state();
    }

    /// Makes a new plan from the last window now (RequestPlan), if one was asked for.
    /// Returns whether one was.
    pub fn collect_plan_request(&mut self) -> bool {
        if !self.release.take_request() {
            return false;
        }
        let Some((chainage, pose, rec)) = self.last_window else {
            tracing::warn!(target: "cutmap::live", "a plan was requested, but no scan is in the map yet");
            return false;
        };
        // Forget the last plan's inputs: the same map gives a new plan (a new id).
        self.last_plan = None;
        self.update_window(chainage, &pose, rec, Instant::now(), true);
        self.flush_state();
        true
    }

    /// The newest plan's release, for the page and the controller.
    pub fn release(&self) -> Arc<Release> {
        self.release.clone()
    }

    /// Starts publishing to the operator's page: the whole unrolled map now, the window
    /// after every scan, the state whenever it is written.
    pub fn attach_board(&mut self) -> Arc<Board> {
        let board = Arc::new(Board::new(crate::page_link::geometry(
            &self.map,
            &self.design.name,
        )));
        self.board = Some(board.clone());
        self.publish_whole_map(false);
        self.flush_state();
        board
    }

    /// Sends the page every column of the map (at start and at each snapshot: a scan can
    /// change columns outside the window it re-reports; only changed slices go out), and
    /// at a snapshot the mine the chunks of it that changed (`surface_out.rs`).
    fn publish_whole_map(&mut self, to_mine: bool) {
        let to_mine = to_mine && self.outbox.is_some();
        if self.board.is_none() && !to_mine {
            return;
        }
        let cols = self.map.columns();
        if let Some(b) = &self.board {
            b.publish_columns(
                0,
                self.map.grid().slices(),
                cols.iter().map(|c| (c.i as u32, c.u_bin, c.delta)),
            );
        }
        if let (true, Some(o)) = (to_mine, self.outbox.as_mut()) {
            let t0 = Instant::now();
            let out = self.surface_out.get_or_insert_with(|| {
                SurfaceOut::new(self.map.grid(), self.meta.identity.design_hash)
            });
            for rows in out.changed(self.meta.scans.len() as u64, &cols) {
                o.push(MsgBody::Surface(rows));
            }
            self.state.outbox_ms += t0.elapsed().as_secs_f64() * 1e3;
        }
    }

    /// Sends the mine the chunks of the map that changed since they were last sent: at
    /// exit, while the transports are still attached (the last snapshot comes after them).
    pub fn publish_surface(&mut self) {
        self.publish_whole_map(true);
    }

    /// Answers the cells queries from now on (between scans, [`LiveMap::answer_cells`]).
    pub fn attach_cells(&mut self, desk: crate::cells_out::CellsDesk) {
        self.cells_desk = Some(desk);
    }

    /// Answers every cells query waiting: the chunks of its range, from the map as it is.
    pub fn answer_cells(&mut self) {
        let (Some(desk), Some(o)) = (&self.cells_desk, &self.outbox) else {
            return;
        };
        let to_mine = self.design.placement.as_ref().map(|t| t.inverse());
        for r in desk.waiting() {
            let t0 = Instant::now();
            let chunks = crate::cells_out::chunks(
                &self.map,
                (
                    o.origin(),
                    self.meta.scans.len() as u64,
                    self.meta.identity.design_hash,
                ),
                to_mine.as_ref(),
                r.from_m,
                r.to_m,
            );
            tracing::info!(
                target: "cutmap::publish",
                "cells of {:?}..{:?} m asked: {} chunks, {} cells in {:.1} ms",
                r.from_m,
                r.to_m,
                chunks.len(),
                chunks.iter().map(|c| c.cells()).sum::<usize>(),
                t0.elapsed().as_secs_f64() * 1e3
            );
            let _ = r.reply.try_send(chunks);
        }
    }

    /// The outbox (with `[publish]`), to attach the transport to.
    pub fn outbox_mut(&mut self) -> Option<&mut Outbox> {
        self.outbox.as_mut()
    }

    /// Publishes the plan if it changed since it was last published (made, approved,
    /// sent, acknowledged further, withdrawn); a plan that stands for a later scan is not
    /// published again.
    fn publish_plan(&mut self) {
        let (Some(o), Some(p)) = (self.outbox.as_mut(), self.state.plan.as_ref()) else {
            return;
        };
        let now = (p.plan_id, p.phase, p.acknowledged);
        if self.plan_published == Some(now) {
            return;
        }
        self.plan_published = Some(now);
        let t0 = Instant::now();
        o.push(MsgBody::Plan(crate::publish::plan_event(p)));
        self.state.outbox_ms += t0.elapsed().as_secs_f64() * 1e3;
    }

    /// Writes `state.json` (by rename) and publishes it to the page.
    fn write_state(&mut self) {
        self.publish_plan();
        let text = match serde_json::to_string(&self.state) {
            Ok(t) => t,
            Err(err) => {
                tracing::error!("cannot encode {}: {err}", state::STATE_FILE);
                return;
            }
        };
        if let Err(err) = state::write_state(&self.paths.dir, &text) {
            tracing::error!("cannot write {}: {err}", state::STATE_FILE);
        }
        let t0 = Instant::now();
        if let Some(b) = &self.board {
            b.publish_state(text);
        }
        if let Some((c, link)) = &self.controller {
            c.publish(&crate::controller_link::outputs(
                &self.state,
                self.release.released(),
                link.strokes_age_ms(),
            ));
        }
        self.state.publish_ms = t0.elapsed().as_secs_f64() * 1e3;
    }

    /// The planning thread, to be woken by (the worker's mailbox).
    pub fn planner(&self) -> Option<&Planner> {
        self.planner.as_ref()
    }

    fn refuse(
        &mut self,
        msg: &ScanMsg,
        stamp: i64,
        points: u64,
        reason: String,
        recovered: bool,
    ) -> ScanEvent {
        tracing::warn!(target: "cutmap::live", "scan {} refused: {reason}", format_position(&msg.log));
        self.state.counters.scans_refused += 1;
        self.seq += 1;
        let e = ScanEvent {
            seq: self.seq,
            map_scan: None,
            log: msg.log.clone(),
            stamp_ns: stamp,
            outcome: Outcome::Refused,
            reasons: vec![reason],
            points,
            points_in_raster: 0,
            pose_gap_ms: None,
            pose: None,
            chainage_m: None,
            latency_ms: 0.0,
            map_ms: 0.0,
            report_ms: 0.0,
            skipped_so_far: self.state.counters.scans_skipped,
            recovered,
            done_unix_s: 0.0,
        };
        self.finish_event(e, msg.at)
    }

    fn finish_event(&mut self, mut e: ScanEvent, at: Instant) -> ScanEvent {
        // Received → state written (the write itself, a rename, is left out).
        e.latency_ms = at.elapsed().as_secs_f64() * 1e3;
        e.done_unix_s = state::unix_now();
        if let Err(err) = state::append_event(&mut self.events, &e) {
            tracing::error!("cannot append to {}: {err}", state::EVENTS_FILE);
        }
        let t0 = Instant::now();
        if let Some(o) = self.outbox.as_mut() {
            o.push(MsgBody::Scan(crate::publish::scan_summary(
                &e,
                self.state.face_chainage_m,
            )));
            if let (Some(n), Some(w)) = (e.map_scan, &self.state.window) {
                let mine = self
                    .design
                    .placement
                    .as_ref()
                    .map(|t| crate::publish::InTheMine {
                        alignment: &self.design.design.alignment,
                        to_mine: t.inverse(),
                    });
                o.push(MsgBody::Sections(crate::publish::sections(
                    n,
                    w,
                    mine.as_ref(),
                )));
            }
        }
        self.state.outbox_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.state.last_scan = Some(e.clone());
        self.state.updated_unix_s = state::unix_now();
        (self.state.peak_rss_kib, self.state.rss_kib) = state::memory_kib();
        self.write_state();
        tracing::info!(
            target: "cutmap::live",
            "scan {} {:?}: {} points, {} in the raster, pose gap {}, latency {:.1} ms (map {:.1}, report {:.1}){}",
            e.seq,
            e.outcome,
            e.points,
            e.points_in_raster,
            e.pose_gap_ms.map_or("-".into(), |g| format!("{g:.1} ms")),
            e.latency_ms,
            e.map_ms,
            e.report_ms,
            if e.reasons.is_empty() { String::new() } else { format!(": {}", e.reasons.join("; ")) }
        );
        e
    }

    /// Snapshots the map if `snapshot_every_scans` scans or `snapshot_every` have passed
    /// since the last one (and a scan is new). `sync` runs first: the recording is on
    /// disk before a snapshot that names its positions.
    pub fn maybe_snapshot(&mut self, sync: &mut dyn FnMut() -> Result<()>) -> Result<bool> {
        let due = self.since_snapshot >= self.cfg.state.snapshot_every_scans
            || (self.since_snapshot > 0
                && self.last_snapshot.elapsed() >= self.cfg.state.snapshot_every);
        if due {
            sync()?;
            self.snapshot()?;
        }
        Ok(due)
    }

    /// Snapshots the map now (atomically: temporary file, fsync, rename).
    pub fn snapshot(&mut self) -> Result<()> {
        if let Some(o) = &self.outbox {
            // The outbox is not the map: a failed sync is logged, the snapshot goes on.
            if let Err(e) = o.sync() {
                tracing::error!(target: "cutmap::live", "{}", cutmap_io::error_text(e.as_ref()));
            }
        }
        mapfile::save_map(&self.paths.map(), &self.map, &self.meta)
            .with_context(|| format!("cannot save the snapshot {}", self.paths.map().display()))?;
        self.since_snapshot = 0;
        self.last_snapshot = Instant::now();
        self.state.snapshot_scans = self.meta.scans.len();
        tracing::info!(target: "cutmap::live", "snapshot: {} scans in {}", self.meta.scans.len(), self.paths.map().display());
        self.publish_whole_map(true);
        // Only now may recording files recovery no longer needs go (`retention.rs`).
        let last = self.last_mapped_position().and_then(|p| p.file_number());
        if let (Some(n), Some(stamp)) = (last, self.record_stamp) {
            let from = crate::retention::keep_from(
                n,
                stamp,
                self.cfg.ros.max_pose_gap_ns,
                &self.pose_files,
            );
            crate::retention::prune(
                &self.paths.log_dir(),
                LOG_PREFIX,
                self.cfg.state.log_keep_bytes,
                from,
                &self.pose_files,
            );
        }
        Ok(())
    }

    /// Writes `state.json` now (at stop: the final counters).
    pub fn flush_state(&mut self) {
        self.state.updated_unix_s = state::unix_now();
        (self.state.peak_rss_kib, self.state.rss_kib) = state::memory_kib();
        self.write_state();
    }

    /// How long a scan waits for its pose.
    pub fn pose_wait(&self) -> Duration {
        self.cfg.ros.pose_wait
    }

    /// The pose gap limit, ns.
    pub fn max_pose_gap_ns(&self) -> i64 {
        self.cfg.ros.max_pose_gap_ns
    }

    /// The settings.
    pub fn config(&self) -> &LiveConfig {
        &self.cfg
    }
}

/// A recording position as the map's scan record names it: `log/<file>#<index>`.
pub fn format_position(p: &LogPosition) -> String {
    format!("log/{}#{}", p.file, p.index)
}

/// The inverse of [`format_position`].
pub fn parse_position(s: &str) -> Option<LogPosition> {
    let rest = s.strip_prefix("log/")?;
    let (file, index) = rest.rsplit_once('#')?;
    Some(LogPosition {
        file: file.to_string(),
        index: index.parse().ok()?,
    })
}

/// Refuses a state folder that another live process holds: an exclusive lock on
/// `live.lock` (the kernel releases it when the process dies, whatever way; the pid in
/// the file is for the message only).
pub fn lock_state(dir: &Path) -> Result<StateLock> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let p = dir.join("live.lock");
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&p)
        .with_context(|| format!("cannot open {}", p.display()))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let holder = std::fs::read_to_string(&p).unwrap_or_default();
            bail!(
                "{}: another cutmap live (pid {}) holds this state folder; stop it or give another --state",
                dir.display(),
                holder.trim()
            );
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("cannot lock {}", p.display()))
        }
    }
    use std::io::{Seek, Write};
    f.set_len(0)
        .and_then(|_| f.rewind())
        .and_then(|_| write!(f, "{}", std::process::id()))
        .with_context(|| format!("cannot write {}", p.display()))?;
    Ok(StateLock { _file: f })
}

/// Holds the state folder's lock until the process ends.
pub struct StateLock {
    _file: File,
}

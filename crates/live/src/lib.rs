//! # cutmap-live
//!
//! The on-machine process (`cutmap live`): one map of the roadway kept across scans, fed
//! scan by scan from a ROS 2 lidar over Zenoh (or a recording, or the twin), every scan
//! checked, merged with free-space clearing by the engine every command uses, the region
//! around the machine re-reported and the re-cut re-planned; every message recorded to
//! MCAP before it is mapped, the map snapshotted atomically, so a crash loses nothing.
//!
//! Followed as data, a scan goes: a source (`zenoh_source`, `replay`, `twin`) →
//! [`intake::Intake`] (record, route) → the one-scan [`mailbox::Mailbox`] → the worker in
//! [`run::run`] → [`service::LiveMap`] (decode, pose from [`poses`], engine, window report,
//! state) → `state.json`, `events.jsonl`, `map.cutmap`; the window's under-excavated cells
//! → the [`planner`]'s thread (re-plan, safety re-check) → `plan.json`, `plans.jsonl`, and
//! back into the state. At start [`recover::recover`] maps what the recording holds beyond
//! the snapshot.
//!
//! The operator's page (`--http`, [`page_link`]) and the controller's OPC UA interface
//! (`--opcua`, [`controller_link`]) show that same state; their approvals, the
//! controller's acknowledgements and its heartbeat go through the plan's
//! [`release::Release`].
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod cells_out;
pub mod config;
pub mod controller_link;
pub mod guidance;
pub mod intake;
pub mod mailbox;
pub mod mqtt;
pub mod outbox;
pub mod page_link;
pub mod planner;
pub mod pose_list;
pub mod poses;
pub mod publish;
pub mod recover;
pub mod release;
pub mod replay;
pub mod retention;
pub mod run;
pub mod service;
pub mod state;
pub mod surface_out;
pub mod twin;
pub mod zenoh_source;

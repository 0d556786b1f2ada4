//! # cutmap-office
//!
//! One place for every machine of a site (`cutmap office`): a subscription to the message
//! set the machines publish (docs/messages.md) — over Zenoh, or from the mine's MQTT
//! broker ([`mqtt`]) — each message stored once in one database however often it is
//! delivered, and what a link cut or an office restart missed fetched again: over Zenoh
//! from the machine's own outbox, over MQTT from the office's session on the broker.
//! Followed as data: a machine's outbox → its Zenoh put (or MQTT publish) →
//! [`ingest::run`]'s subscription (or its catch-up query) → the writer's batch →
//! [`store::Store::ingest`] → `messages`, `scans`, `sections`, `plans`, `surface` →
//! [`store::Store::section_at`] (`cutmap-office section`) and [`map::map_at`], drawn on
//! the design's grid (`cutmap-office map`: a date, or the change between two; the same on
//! the office's [`page`]). On request ([`cells::ask`], `cutmap-office cells`) the 3D cells
//! of a chainage range, asked of the machines and kept as point sets per chunk.
//!
//! The embedded SQLite store is the default for one machine or a laptop; docs/scale.md says
//! what a site of many machines needs beyond it.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod cells;
pub mod ingest;
pub mod map;
pub mod mqtt;
pub mod page;
pub mod share;
pub mod store;
pub mod zenoh_guard;
mod zenoh_intake;

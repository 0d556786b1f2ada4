//! # cutmap-core
//!
//! The heart of cutmap: lidar points of a freshly cut coal-mine roadway are carried
//! through the frame chain (lidar → machine body → roadway, [`frames`]), mapped into a 3D
//! raster of the *designed* roadway ([`design`], [`raster`]) whose cells already know
//! their functional zone; the one map engine ([`engine`]) keeps every cell's occupancy
//! and points, classifies it as under-excavated, over-excavated or within tolerance
//! ([`classes`]) and measures the as-built surface; [`plan`] turns the rock left into
//! cutting commands; [`compare`] measures how the as-built surface changed between two
//! maps.
//!
//! This crate does no I/O: file formats live in `cutmap-io`, pictures in
//! `cutmap-render`, the command line in `cutmap`.
//!
//! ```
//! use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
//! use cutmap_core::engine::{MapConfig, RoadwayMap};
//! use cutmap_core::frames::{Cloud, Roadway};
//! use cutmap_core::raster::CellSize;
//!
//! let design = Design::new(
//!     Alignment::straight(10.0)?,
//!     Section::new("section", Shape::Rectangle { width: 4.0, height: 3.0 })?,
//!     Tolerance::default(),
//! )?;
//! let mut det = RoadwayMap::new(&design, CellSize::cube(0.1)?, MapConfig::default())?;
//! // A patch of rock 0.3 m inside the left wall: under-excavation.
//! let mut pts = Vec::new();
//! for i in 0..20 { for k in 0..20 { pts.push([4.0 + 0.01 * i as f64, 1.7, 1.0 + 0.01 * k as f64]); } }
//! det.add_roadway_scan(&Cloud::<Roadway>::assume_frame(pts), None);
//! let report = det.report();
//! assert!(report.cells.under > 0);
//! # Ok::<(), cutmap_core::CoreError>(())
//! ```
// Unsafe code only where the CPU's vector level is chosen at run time (`raster::isa`)
// and in the AVX-512 split of the parallel mapping (`raster::occupancy::parallel`); each
// of those is allowed by name, everything else is refused.
#![deny(unsafe_code)]
#![deny(missing_docs)]
// No panics reachable from input: library code returns errors (issue 8).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod classes;
pub mod compare;
pub mod design;
pub mod engine;
mod error;
pub mod filter;
pub mod fit;
pub mod frames;
pub mod plan;
pub mod raster;

pub use cutmap_kinematics as kinematics;
pub use error::{short_num, CoreError, Result};

//! # cutmap-sim
//!
//! A digital twin of the paper's rig (SPEC §6): an as-built roadway that deviates from
//! the design ([`AsBuilt`]: roughness, under-excavated humps, over-break pockets, a
//! working face; cut by a ball), scanners that ray-cast it ([`TwoAxisScanner`], the
//! paper's two-axis platform; [`MultiBeamLidar`], a spinning unit), a roadheader whose
//! body is in the scene ([`Machine`]), and the machine's advance with positioning noise
//! ([`Advance`]). Everything is deterministic from its seeds.
//!
//! ```
//! use cutmap_sim::{Scanner, Scenario, TwoAxisScanner};
//! let mut sc = Scenario::paper_rig()?;
//! // A coarse scan for the example: 2° steps.
//! sc.scanner = Scanner::TwoAxis(TwoAxisScanner {
//!     alpha_step_deg: 2.0,
//!     beta_step_deg: 2.0,
//!     ..TwoAxisScanner::paper_rig()
//! });
//! sc.advance.scans = 1;
//! let run = sc.run()?;
//! assert!(run.scans[0].cloud.len() > 2000);
//! # Ok::<(), cutmap_sim::SimError>(())
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// No panics reachable from input: library code returns errors (issue 8).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod advance;
mod asbuilt;
pub mod closed_loop;
mod error;
pub mod files;
mod machine;
mod rng;
pub mod ros2;
mod scanner;
mod scenario;
pub mod truth;

pub use advance::{yaw_pitch_roll, Advance, PoseSample};
pub use asbuilt::{
    AsBuilt, AsBuiltSpec, CutStats, Footprint, HitKind, Hump, Pocket, RockHit, Roughness,
};
pub use error::{Result, SimError};
pub use machine::{Machine, BOOM_BOXES, DEFAULT_LIDAR_POSITION_M};
pub use scanner::{
    MultiBeamLidar, PolarReturn, ReturnModel, Scanner, SimScan, TwoAxisScanner, MIN_STEP_DEG,
    MIXED_STEP_M,
};
pub use scenario::{Scenario, SimRun, MASK_MARGIN_M};

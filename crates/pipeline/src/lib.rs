//! The scan pipeline every command drives: **scan source → frames → the one map engine →
//! the saved map**.
//!
//! - [`settings`]: the map's settings (design file, the command's overrides, the machine
//!   file) and the one function that builds the map from them;
//! - [`source`]: which scans, in which frame;
//! - [`store`]: the saved map (`map.cutmap`), its identity, saving after each scan and
//!   continuing a saved map;
//! - [`run`]: a run over files (`detect`, `plan`), telling an [`Observer`] what it does.
//!
//! `cutmap live` builds its map with [`build_map`] and names it with [`store::identity`],
//! so a live map and a `detect --scan-list` map of the same scans are the same map; its
//! scans come from messages, not files, so it drives the engine itself.
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! use std::path::PathBuf;
//! use cutmap_pipeline::{build_map, run, Job, MapSettings, Observer, Scans};
//!
//! struct Quiet;
//! impl Observer for Quiet {}
//!
//! let design_file = PathBuf::from("examples/designs/rectangle.toml");
//! let design = cutmap_io::config::load_design(&design_file)?;
//! let settings = MapSettings::default();
//! let map = build_map(&design, &settings, None)?;
//! let scans = Scans { files: vec![PathBuf::from("scan.ply")], mine_to_roadway: None, list: None };
//! let job = Job { design_file, settings, scans, machine_file: None,
//!                 save_dir: PathBuf::from("out"), resume: None };
//! let mapped = run(job, map, &mut Quiet)?;
//! println!("{:?}", mapped.map.report().cells);
//! # Ok(()) }
//! ```

#![forbid(unsafe_code)]

pub mod run;
pub mod settings;
pub mod source;
pub mod store;

pub use run::{run, Job, Mapped, Observer};
pub use settings::{build_map, MapSettings};
pub use source::{ScanList, Scans};

//! # cutmap-messages
//!
//! What a machine running `cutmap live` tells the rest of the mine, in one versioned,
//! documented message set (docs/messages.md), and the keys the messages travel under:
//!
//! - [`Origin`]: which site, roadway and machine a message is from — the key's parts;
//! - [`Body`]: a scan's summary, the section results of the chainage it changed, a plan
//!   or a change of its release (approved, sent, done, withdrawn), the as-built surface
//!   of slices that changed (the unrolled map, mm);
//! - [`CellsChunk`]: on request, the occupied cells of a chainage range by class (a
//!   queryable's answer, not an outbox message);
//! - [`Envelope`]: a body with its origin, its number in the machine's outbox (`seq`, from
//!   1, never reused on a state folder) and its time: `seq` is what makes an ingest
//!   idempotent — a message delivered twice is the same (origin, seq).
//!
//! ```
//! use cutmap_messages::{Body, Envelope, Origin, ScanSummary};
//! let o = Origin::new("north", "r12", "ebz-7").unwrap();
//! let e = Envelope::new(o.clone(), 1, 1.7e9, Body::Scan(ScanSummary::default()));
//! let (key, bytes) = (e.key(), e.encode());
//! assert_eq!(key, "cutmap/v1/north/r12/ebz-7/scan");
//! assert_eq!(Envelope::decode(&key, &bytes).unwrap(), e);
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod body;
mod cells;
mod envelope;
mod origin;
mod surface;

pub use body::{
    Body, PlanEvent, PlanSetpoint, ScanSummary, SectionsUpdate, MAX_CENTRELINE_POINTS, MAX_COORD_M,
};
pub use cells::{
    parse_range as parse_cells_range, CellsChunk, CELL_FRAMES, MAX_CELLS_RANGE_M, MAX_CHUNK_CELLS,
};
pub use envelope::{DecodeError, Envelope, MAX_SEQ};
pub use origin::{Origin, OriginError, KEY_PREFIX, VERSION};
pub use surface::{SurfaceRows, MAX_SURFACE_COLUMNS, UNSEEN_MM};

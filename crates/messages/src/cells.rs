//! The cells of a chainage range, on request: a machine's queryable
//! `cutmap/v1/<site>/<roadway>/<machine>/cells?from=A;to=B` answers with the occupied
//! cells of its live map whose slice lies in `[A, B)`, one reply per chunk of about a metre
//! (the `surface` runs' chunks), each a [`CellsChunk`]: the cells' centres by class, in the
//! mine frame where the design places the roadway there, else in the roadway frame.
//!
//! Not an outbox message: it has no seq and is not sent unasked (a metre of roadway at
//! 10 cm cells is some 4,000 cells, 120 kB) — the office asks for what a surveyor wants to
//! see in 3D and keeps each chunk as point sets (`cutmap-office cells`, docs/scale.md).
//! JSON arrays of mm, as the rest of the message set: any client reads them as they are.

use serde::{Deserialize, Serialize};

use crate::body::{in_the_mine, MAX_COORD_M};
use crate::envelope::MAX_SEQ;
use crate::origin::{Origin, VERSION};

/// A query asks for at most this much chainage (a longer one is refused, naming it).
pub const MAX_CELLS_RANGE_M: f64 = 100.0;

/// A chunk holds at most this many cells (a metre at 2 cm cells of a 30 m outline, three
/// layers deep, is some 225,000).
pub const MAX_CHUNK_CELLS: usize = 1 << 20;

/// A chunk is at most this many slices (about a metre at the finest cells).
pub const MAX_CHUNK_SLICES: u32 = 1_000;

/// Cell edges a chunk may state, m.
const MIN_CELL_M: f64 = 0.001;
const MAX_CELL_M: f64 = 10.0;

/// Times a chunk may state, s since 1970 (±3,000 years).
const MAX_TIME_S: f64 = 1.0e11;

/// The frames a chunk's points may be in.
pub const CELL_FRAMES: [&str; 2] = ["mine", "roadway"];

/// The occupied cells of one chunk of slices, by class (centres, m, rounded to the mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellsChunk {
    /// [`VERSION`].
    pub v: u32,
    /// The machine.
    #[serde(flatten)]
    pub origin: Origin,
    /// The map's scans when it answered (`map_scan` of the scan summaries): the map's
    /// state the cells are of.
    pub map_scan: u64,
    /// When it answered, s since 1970 (the machine's clock).
    pub time_unix_s: f64,
    /// `mine` (the design's placement) or `roadway` (a design not placed in the mine).
    pub frame: String,
    /// Cell edges: along the chainage, across, up, m.
    pub cell_m: [f64; 3],
    /// The first slice of the chunk.
    pub first_slice: u32,
    /// Slices in the chunk.
    pub slices: u32,
    /// The chunk's chainage range, m.
    pub from_m: f64,
    /// The chunk's chainage range, m.
    pub to_m: f64,
    /// Cells of residual rock beyond the tolerance (under-excavated).
    pub under: Vec<[f64; 3]>,
    /// Cells cut beyond the tolerance (over-excavated).
    pub over: Vec<[f64; 3]>,
    /// Cells within the tolerance band.
    pub within: Vec<[f64; 3]>,
    /// Cells at or beyond the working face (not yet excavated).
    pub not_excavated: Vec<[f64; 3]>,
    /// The design file the machine maps with (16 hex digits of its XXH3-64).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design_xxh3: Option<String>,
}

impl CellsChunk {
    /// The classes and their cells, in a fixed order (`under`, `over`, `within`,
    /// `not_excavated`).
    pub fn classes(&self) -> [(&'static str, &[[f64; 3]]); 4] {
        [
            ("under", &self.under),
            ("over", &self.over),
            ("within", &self.within),
            ("not_excavated", &self.not_excavated),
        ]
    }

    /// Cells in the chunk.
    pub fn cells(&self) -> usize {
        self.classes().iter().map(|c| c.1.len()).sum()
    }

    /// The key a chunk of `origin` comes under.
    pub fn key_of(origin: &Origin) -> String {
        origin.key("cells")
    }

    /// One line of JSON.
    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).unwrap_or_else(|e| unreachable!("a chunk encodes: {e}"))
    }

    /// Reads a chunk that came under `key`: the version, the origin (the key's), the frame,
    /// the sizes and the numbers checked; an error names what is wrong.
    pub fn decode(key: &str, bytes: &[u8]) -> Result<CellsChunk, String> {
        // A chunk of the most cells at 30 bytes a cell, and its fields.
        if bytes.len() > MAX_CHUNK_CELLS * 40 {
            return Err(format!(
                "key {key}: {} bytes: more than a chunk may have",
                bytes.len()
            ));
        }
        let c: CellsChunk = serde_json::from_slice(bytes)
            .map_err(|e| format!("key {key}: line {}, column {}: {e}", e.line(), e.column()))?;
        let bad = |m: String| Err(format!("key {key}: {m}"));
        if c.v != VERSION {
            return bad(format!("message set version {}, expected {VERSION}", c.v));
        }
        c.origin.validate().map_err(|e| format!("key {key}: {e}"))?;
        if Self::key_of(&c.origin) != key {
            return bad(format!(
                "the chunk is from {}, whose cells come under {}",
                c.origin,
                Self::key_of(&c.origin)
            ));
        }
        if !CELL_FRAMES.contains(&c.frame.as_str()) {
            return bad(format!("frame {:?}: expected mine or roadway", c.frame));
        }
        if c.map_scan > MAX_SEQ {
            return bad(format!(
                "map_scan {}: expected at most {MAX_SEQ}",
                c.map_scan
            ));
        }
        if !(c.time_unix_s.is_finite() && c.time_unix_s.abs() <= MAX_TIME_S) {
            return bad(format!(
                "time_unix_s {:?}: expected a time in s since 1970",
                c.time_unix_s
            ));
        }
        if !c
            .cell_m
            .iter()
            .all(|e| (MIN_CELL_M..=MAX_CELL_M).contains(e))
        {
            return bad(format!(
                "cell_m {:?}: expected cell edges of {MIN_CELL_M} to {MAX_CELL_M} m",
                c.cell_m
            ));
        }
        // The chunk's chainage is its slices': first_slice × the slice length, on.
        let (from, to) = (
            c.first_slice as f64 * c.cell_m[0],
            (c.first_slice as f64 + c.slices as f64) * c.cell_m[0],
        );
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + b.abs());
        if c.slices == 0
            || c.slices > MAX_CHUNK_SLICES
            || !same(c.from_m, from)
            || !same(c.to_m, to)
        {
            return bad(format!(
                "slices {}..+{} of {} m, chainage {:?}..{:?}: expected 1 to {MAX_CHUNK_SLICES} slices whose chainage is {from:?}..{to:?}",
                c.first_slice, c.slices, c.cell_m[0], c.from_m, c.to_m
            ));
        }
        if c.cells() > MAX_CHUNK_CELLS {
            return bad(format!("{} cells: more than {MAX_CHUNK_CELLS}", c.cells()));
        }
        for (class, pts) in c.classes() {
            if let Some(p) = pts.iter().find(|p| p.iter().any(|v| !in_the_mine(*v))) {
                return bad(format!(
                    "{class}: point {p:?}: expected coordinates within ±{MAX_COORD_M:e} m"
                ));
            }
        }
        Ok(c)
    }
}

/// The chainage range a query asks for: its `from` and `to` parameters (m, `from < to`,
/// at most [`MAX_CELLS_RANGE_M`] apart); an error names the parameter.
pub fn parse_range(from: Option<&str>, to: Option<&str>) -> Result<(f64, f64), String> {
    let num = |name: &str, v: Option<&str>| -> Result<f64, String> {
        let v = v.ok_or_else(|| format!("{name}: missing: expected ?from=A;to=B (m)"))?;
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{name}={v:?}: expected a chainage in m"))
    };
    let (a, b) = (num("from", from)?, num("to", to)?);
    if !(a < b && b - a <= MAX_CELLS_RANGE_M) {
        return Err(format!(
            "from={a:?}, to={b:?}: expected from < to, at most {MAX_CELLS_RANGE_M} m apart"
        ));
    }
    Ok((a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk() -> CellsChunk {
        CellsChunk {
            v: VERSION,
            origin: Origin::new("north", "r12", "ebz-7").unwrap(),
            map_scan: 7,
            time_unix_s: 1.7e9,
            frame: "mine".into(),
            cell_m: [0.1, 0.1, 0.1],
            first_slice: 50,
            slices: 10,
            from_m: 5.0,
            to_m: 6.0,
            under: vec![[5000.05, 2000.125, -299.95]],
            over: vec![],
            within: vec![[5000.15, 2000.125, -299.95], [5000.25, 2002.0, -300.0]],
            not_excavated: vec![],
            design_xxh3: Some("00112233aabbccdd".into()),
        }
    }

    #[test]
    fn a_chunk_round_trips_and_bad_ones_are_named() {
        let c = chunk();
        let key = CellsChunk::key_of(&c.origin);
        assert_eq!(key, "cutmap/v1/north/r12/ebz-7/cells");
        assert_eq!(CellsChunk::decode(&key, &c.encode()).unwrap(), c);
        assert_eq!(c.cells(), 3);
        let e = CellsChunk::decode("cutmap/v1/north/r12/ebz-8/cells", &c.encode()).unwrap_err();
        assert!(
            e.contains("come under cutmap/v1/north/r12/ebz-7/cells"),
            "{e}"
        );
        let mut f = c.clone();
        f.frame = "lidar".into();
        assert!(CellsChunk::decode(&key, &f.encode())
            .unwrap_err()
            .contains("frame \"lidar\""));
        let mut s = c.clone();
        s.slices = 0;
        assert!(CellsChunk::decode(&key, &s.encode())
            .unwrap_err()
            .contains("0 slices"));
        let text = String::from_utf8(c.encode())
            .unwrap()
            .replacen("\"v\":1", "\"v\":2", 1);
        assert!(CellsChunk::decode(&key, text.as_bytes())
            .unwrap_err()
            .contains("version 2"));
        assert!(CellsChunk::decode(&key, b"{\"v\":1")
            .unwrap_err()
            .contains("line 1"));
    }

    #[test]
    fn a_range_is_two_chainages_not_too_far_apart() {
        assert_eq!(parse_range(Some("5"), Some("8.5")), Ok((5.0, 8.5)));
        assert!(parse_range(None, Some("8"))
            .unwrap_err()
            .starts_with("from: missing"));
        assert!(parse_range(Some("5"), Some("x"))
            .unwrap_err()
            .starts_with("to=\"x\""));
        assert!(parse_range(Some("8"), Some("5")).is_err());
        assert!(parse_range(Some("0"), Some("100.5")).is_err());
        assert!(parse_range(Some("NaN"), Some("5")).is_err());
    }
}

//! The crash-safe map file of a heading (`map.cutmap`): a snapshot of a [`RoadwayMap`],
//! saved after each scan so that an interrupted run can be resumed.
//!
//! # Format (version 2)
//!
//! Version 1 (cutmap 0.1) held the old detector's per-cell statistics; such a file is
//! refused with "written by an older cutmap (format 1); re-run detect", and nothing is
//! overwritten.
//!
//! All integers little-endian, floats IEEE 754 little-endian.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `CUTMAPv1` |
//! | 8 | 4 | format version, `u32` (= [`VERSION`]) |
//! | 12 | 8 | payload length *N*, `u64` |
//! | 20 | *N* | payload (below) |
//! | 20 + *N* | 4 | CRC-32 (IEEE 802.3, as zlib's `crc32`; the `crc32fast` crate) of bytes `0 .. 20 + N`, `u32` |
//!
//! Payload, in order:
//! - identity: design hash `u64`, settings hash `u64`, settings text (`u32` length + UTF-8;
//!   the canonical JSON the settings hash is taken of, kept to say *which* setting differs);
//! - scans done: count `u32`, then per scan: path (`u32` length + UTF-8), size `u64`,
//!   content hash `u64` ([`content_hash`]), pose flag `u8` (0 or 1) and, if 1, the pose as
//!   six `f64` (x, y, z m; three angles, degrees, in the machine file's order);
//! - scan summaries: the map's per-scan summaries as JSON (`u32` length + UTF-8;
//!   serde's form of `Vec<ScanSummary>`; serde_json writes every float as the shortest
//!   text that reads back to the same bits);
//! - cells: count `u64`, then per occupied cell ([`CELL_BYTES`] = 13 bytes): slice `u32`,
//!   table index `u32`, occupancy score `u8` (1…15), the cell's points `u32`
//!   ([`cutmap_core::raster::CellPoints`]: count, band bits, Σ(δ − δ_centre)).
//!
//! Reading checks, in order: the magic, the version, that the file holds the announced
//! payload and checksum (and nothing after), the checksum, then the payload's structure,
//! then — in [`load_map`] — that the map was made with this design and these settings.
//! Every error names the file, the byte offset and what was expected; a map that fails
//! any check is never used.

use std::io::Read;
use std::path::{Path, PathBuf};

use cutmap_core::design::Design;
use cutmap_core::engine::{MapConfig, RoadwayMap, ScanSummary};
use cutmap_core::raster::{CellPoints, CellSize, OCC_SCORE_MAX};

use crate::IoError;

/// The file's first eight bytes.
pub const MAGIC: &[u8; 8] = b"CUTMAPv1";
/// The format version this crate writes and reads.
pub const VERSION: u32 = 2;
/// Bytes of the header: magic, version, payload length.
pub const HEADER_BYTES: u64 = 20;
/// Bytes of the checksum trailer.
pub const TRAILER_BYTES: u64 = 4;
/// Bytes of one cell record in the payload.
pub const CELL_BYTES: u64 = 13;
/// The map file's name in an output folder.
pub const MAP_FILE_NAME: &str = "map.cutmap";

/// What a map must match to be resumed: the design file and the detection settings.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MapIdentity {
    /// [`content_hash`] of the design file's bytes.
    pub design_hash: u64,
    /// [`content_hash`] of `settings`.
    pub settings_hash: u64,
    /// Canonical text of everything besides the design that decides the map (the
    /// detection settings, cell size, scan frame, machine file hash…), as JSON.
    pub settings: String,
}

impl MapIdentity {
    /// The identity of a design file's bytes and a settings text.
    pub fn new(design_bytes: &[u8], settings: String) -> MapIdentity {
        MapIdentity {
            design_hash: content_hash(design_bytes),
            settings_hash: content_hash(settings.as_bytes()),
            settings,
        }
    }
}

/// The settings text of a map's identity: cell size, map settings, the frame its scans
/// come in (`roadway`, `mine`) and the machine file's [`content_hash`] (for scans in the
/// lidar frame). One definition for every command that saves a map (`detect`, `live`).
pub fn run_settings(det: &RoadwayMap, frame: &str, machine_hash: Option<u64>) -> String {
    serde_json::json!({
        "cell_m": det.grid().cell(),
        "detect": det.config(),
        "frame": frame,
        "machine_file_hash": machine_hash.map(|h| format!("{h:016x}")),
    })
    .to_string()
}

/// One scan file already in the map.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanRecord {
    /// The file, as the run named it (absolute where it could be resolved).
    pub path: String,
    /// File size, bytes.
    pub size: u64,
    /// [`content_hash`] of the file's bytes.
    pub hash: u64,
    /// The machine's pose for a scan-list scan: x, y, z (m) and three angles (degrees, in
    /// the machine file's order); `None` for scans given in the roadway or mine frame.
    pub pose: Option<[f64; 6]>,
}

/// What a map file holds besides the map: its identity and the scans done, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct MapMeta {
    /// The design and settings it was made with.
    pub identity: MapIdentity,
    /// The scans added so far, in the order they were added.
    pub scans: Vec<ScanRecord>,
}

/// One occupied cell as saved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SavedCell {
    /// Slice (along the chainage).
    pub slice: u32,
    /// Index in the section table.
    pub t: u32,
    /// Its occupancy score (1…15).
    pub score: u8,
    /// Its points.
    pub points: CellPoints,
}

/// A map file's content after its integrity checks, before it is matched to a run.
#[derive(Clone, Debug, PartialEq)]
pub struct MapSnapshot {
    /// Identity and scans done.
    pub meta: MapMeta,
    /// The map's scan summaries.
    pub summaries: Vec<ScanSummary>,
    /// Every occupied cell, in (slice, table index) order.
    pub cells: Vec<SavedCell>,
}

/// Errors reading a map file. Every message names the file and, for its content, the
/// byte offset and what was expected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapFileError {
    /// There is no map file where one was asked for.
    #[error("no map file at {path}: nothing to resume (run without --resume to start a new map)")]
    NotFound {
        /// File concerned.
        path: PathBuf,
    },
    /// The operating system failed to read the file.
    #[error("i/o error on map file {path}: {source}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file does not start with [`MAGIC`].
    #[error("{path}: not a cutmap map file: at byte offset 0 expected magic \"CUTMAPv1\", found {found}")]
    BadMagic {
        /// File concerned.
        path: PathBuf,
        /// The first bytes found, escaped.
        found: String,
    },
    /// The file was written by an older cutmap, in a format this build no longer reads.
    #[error("{path}: written by an older cutmap (format {found} at byte offset 8, this build reads {expected}); re-run detect without --resume to make a new map")]
    OlderVersion {
        /// File concerned.
        path: PathBuf,
        /// Version this build reads.
        expected: u32,
        /// Version found.
        found: u32,
    },
    /// The format version is not one this build reads.
    #[error(
        "{path}: unsupported map file version at byte offset 8: expected {expected}, found {found}"
    )]
    UnsupportedVersion {
        /// File concerned.
        path: PathBuf,
        /// Version this build reads.
        expected: u32,
        /// Version found.
        found: u32,
    },
    /// The file ends before the header, payload or checksum does.
    #[error(
        "{path}: truncated map file at byte offset {offset}: expected {expected}, found {found}"
    )]
    Truncated {
        /// File concerned.
        path: PathBuf,
        /// Byte offset where data is missing.
        offset: u64,
        /// What should have been there.
        expected: String,
        /// What was there instead.
        found: String,
    },
    /// The checksum trailer does not match the content: the file is corrupted.
    #[error(
        "{path}: map file corrupted: checksum at byte offset {offset}: expected crc32 \
         {computed:#010x} of bytes 0..{offset}, found {stored:#010x}"
    )]
    Checksum {
        /// File concerned.
        path: PathBuf,
        /// Byte offset of the checksum trailer.
        offset: u64,
        /// The checksum stored in the file.
        stored: u32,
        /// The checksum of the content as read.
        computed: u32,
    },
    /// The content passed the checksum but does not parse (or holds trailing bytes).
    #[error(
        "{path}: malformed map file at byte offset {offset}: expected {expected}, found {found}"
    )]
    Malformed {
        /// File concerned.
        path: PathBuf,
        /// Byte offset of the bad field.
        offset: u64,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// The map was made from another design file.
    #[error(
        "{path}: map was made with another design file: expected design hash \
         {expected:016x} (of {design}), found {found:016x}; resume with the design it was \
         made with, or start a new map without --resume"
    )]
    DesignMismatch {
        /// File concerned.
        path: PathBuf,
        /// The design file of this run, as named.
        design: String,
        /// Hash of this run's design file.
        expected: u64,
        /// Hash stored in the map.
        found: u64,
    },
    /// The map was made with other detection settings.
    #[error(
        "{path}: map was made with other detection settings: {difference}; resume with the \
         settings it was made with, or start a new map without --resume"
    )]
    SettingsMismatch {
        /// File concerned.
        path: PathBuf,
        /// The first setting that differs, with the map's and this run's value.
        difference: String,
    },
    /// A saved cell lies outside this design's raster, or the detector cannot be rebuilt.
    #[error("{path}: map does not fit this design's raster: {detail}")]
    Rebuild {
        /// File concerned.
        path: PathBuf,
        /// What does not fit.
        detail: String,
    },
}

// ---------------------------------------------------------------------------------------
// Hashes.

/// CRC-32 of `bytes` (IEEE 802.3; the same value as zlib's `crc32`).
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// A 64-bit content hash of a byte stream: XXH3-64 (seed 0), a specified, stable hash
/// (the same value on every platform and version; the `xxhash-rust` crate). Not
/// cryptographic — it tells files apart, it does not resist forgery.
#[derive(Clone)]
pub struct ContentHasher(xxhash_rust::xxh3::Xxh3);

impl std::fmt::Debug for ContentHasher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ContentHasher(xxh3-64)")
    }
}

impl Default for ContentHasher {
    fn default() -> Self {
        ContentHasher(xxhash_rust::xxh3::Xxh3::new())
    }
}

impl ContentHasher {
    /// A fresh hasher.
    pub fn new() -> ContentHasher {
        ContentHasher::default()
    }
    /// Feeds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }
    /// The hash of everything fed.
    pub fn finish(&self) -> u64 {
        self.0.digest()
    }
}

/// The [`ContentHasher`] hash of `bytes`.
pub fn content_hash(bytes: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes)
}

/// Size and [`content_hash`] of a file, read in 1 MiB blocks.
pub fn file_fingerprint(path: &Path) -> Result<(u64, u64), IoError> {
    let mut f = std::fs::File::open(path).map_err(|e| IoError::io(path, e))?;
    let mut h = ContentHasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut size = 0u64;
    loop {
        let n = match f.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(IoError::io(path, e)),
        };
        h.update(&buf[..n]);
        size += n as u64;
    }
    Ok((size, h.finish()))
}

// ---------------------------------------------------------------------------------------
// Writing.

fn put_u8(out: &mut Vec<u8>, v: u8) {
    out.push(v);
}
fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_u64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_str(out: &mut Vec<u8>, s: &str) {
    put_u32(out, s.len() as u32);
    out.extend_from_slice(s.as_bytes());
}

/// The cells of a map as saved.
pub fn saved_cells(map: &RoadwayMap) -> Vec<SavedCell> {
    map.cells_raw()
        .into_iter()
        .map(|(slice, t, score, points)| SavedCell {
            slice,
            t,
            score,
            points,
        })
        .collect()
}

/// The map file's bytes for a map and its meta.
pub fn encode_map(det: &RoadwayMap, meta: &MapMeta) -> Vec<u8> {
    let cells = saved_cells(det);
    let mut p = Vec::with_capacity(256 + cells.len() * CELL_BYTES as usize);
    put_u64(&mut p, meta.identity.design_hash);
    put_u64(&mut p, meta.identity.settings_hash);
    put_str(&mut p, &meta.identity.settings);
    put_u32(&mut p, meta.scans.len() as u32);
    for s in &meta.scans {
        put_str(&mut p, &s.path);
        put_u64(&mut p, s.size);
        put_u64(&mut p, s.hash);
        match s.pose {
            Some(pose) => {
                put_u8(&mut p, 1);
                for v in pose {
                    put_f64(&mut p, v);
                }
            }
            None => put_u8(&mut p, 0),
        }
    }
    put_str(&mut p, &summaries_json(det.scans()));
    put_u64(&mut p, cells.len() as u64);
    for c in &cells {
        put_u32(&mut p, c.slice);
        put_u32(&mut p, c.t);
        put_u8(&mut p, c.score);
        put_u32(&mut p, c.points.to_bits());
    }
    let mut out = Vec::with_capacity(p.len() + (HEADER_BYTES + TRAILER_BYTES) as usize);
    out.extend_from_slice(MAGIC);
    put_u32(&mut out, VERSION);
    put_u64(&mut out, p.len() as u64);
    out.extend_from_slice(&p);
    let crc = crc32(&out);
    put_u32(&mut out, crc);
    out
}

/// Saves a map with its meta to `path`, atomically (temporary file in the same
/// folder, fsync, rename, fsync of the folder: see [`crate::report::write_atomic`]).
pub fn save_map(path: &Path, det: &RoadwayMap, meta: &MapMeta) -> Result<(), IoError> {
    crate::report::write_atomic(path, &encode_map(det, meta))
}

/// Scan summaries as JSON. serde_json writes a float as the shortest text that reads back
/// to the same bits, and with its `float_roundtrip` feature reads it back exactly, so
/// the summaries come back bit for bit (tested).
fn summaries_json(scans: &[ScanSummary]) -> String {
    serde_json::to_string(scans).unwrap_or_default()
}

fn parse_summaries(text: &str) -> Result<Vec<ScanSummary>, String> {
    serde_json::from_str(text).map_err(|e| e.to_string())
}

// ---------------------------------------------------------------------------------------
// Reading.

struct Cursor<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    /// Offset of `bytes[0]` in the file.
    base: u64,
}

impl<'a> Cursor<'a> {
    fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], MapFileError> {
        let left = self.bytes.len() - self.pos;
        if n > left {
            return Err(MapFileError::Malformed {
                path: self.path.to_path_buf(),
                offset: self.offset(),
                expected: format!("{what} ({n} bytes) within the payload"),
                found: format!("{left} bytes left in the payload"),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u8(&mut self, what: &str) -> Result<u8, MapFileError> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32, MapFileError> {
        let mut b = [0; 4];
        b.copy_from_slice(self.take(4, what)?);
        Ok(u32::from_le_bytes(b))
    }
    fn u64(&mut self, what: &str) -> Result<u64, MapFileError> {
        let mut b = [0; 8];
        b.copy_from_slice(self.take(8, what)?);
        Ok(u64::from_le_bytes(b))
    }
    fn f64(&mut self, what: &str) -> Result<f64, MapFileError> {
        Ok(f64::from_bits(self.u64(what)?))
    }

    fn malformed(
        &self,
        at: u64,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> MapFileError {
        MapFileError::Malformed {
            path: self.path.to_path_buf(),
            offset: at,
            expected: expected.into(),
            found: found.into(),
        }
    }

    fn string(&mut self, what: &str) -> Result<String, MapFileError> {
        let at = self.offset();
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?;
        String::from_utf8(b.to_vec())
            .map_err(|_| self.malformed(at, format!("{what} as UTF-8"), "invalid UTF-8"))
    }

    /// A count of records of at least `min_bytes` each, checked against what is left.
    fn count(
        &mut self,
        n: u64,
        min_bytes: u64,
        what: &str,
        at: u64,
    ) -> Result<usize, MapFileError> {
        let left = (self.bytes.len() - self.pos) as u64;
        if n.saturating_mul(min_bytes) > left {
            return Err(self.malformed(
                at,
                format!(
                    "{what} count that fits the payload ({} at most)",
                    left / min_bytes.max(1)
                ),
                n.to_string(),
            ));
        }
        Ok(n as usize)
    }
}

fn escaped(b: &[u8]) -> String {
    let s: String = b
        .iter()
        .flat_map(|c| std::ascii::escape_default(*c))
        .map(char::from)
        .collect();
    format!("\"{s}\"")
}

/// Checks a map file's bytes (header, length, checksum) and parses them. `path` only
/// names the file in errors.
pub fn decode_map(path: &Path, bytes: &[u8]) -> Result<MapSnapshot, MapFileError> {
    let len = bytes.len() as u64;
    let pb = || path.to_path_buf();
    let n = bytes.len().min(8);
    if bytes[..n] != MAGIC[..n] {
        return Err(MapFileError::BadMagic {
            path: pb(),
            found: escaped(&bytes[..n]),
        });
    }
    if len < HEADER_BYTES {
        let (offset, expected) = if len < 8 {
            (len, "the 8-byte magic \"CUTMAPv1\"")
        } else if len < 12 {
            (8, "the format version (u32)")
        } else {
            (12, "the payload length (u64)")
        };
        return Err(MapFileError::Truncated {
            path: pb(),
            offset,
            expected: expected.to_string(),
            found: format!("end of file ({len} bytes in all)"),
        });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap_or([0; 4]));
    if (1..VERSION).contains(&version) {
        return Err(MapFileError::OlderVersion {
            path: pb(),
            expected: VERSION,
            found: version,
        });
    }
    if version != VERSION {
        return Err(MapFileError::UnsupportedVersion {
            path: pb(),
            expected: VERSION,
            found: version,
        });
    }
    let payload_len = u64::from_le_bytes(bytes[12..20].try_into().unwrap_or([0; 8]));
    let end = HEADER_BYTES.saturating_add(payload_len);
    let total = end.saturating_add(TRAILER_BYTES);
    if len < total {
        let (offset, expected) = if len < end {
            (
                len,
                format!(
                    "{payload_len} payload bytes from offset {HEADER_BYTES} and a 4-byte checksum"
                ),
            )
        } else {
            (len, format!("the 4-byte checksum at offset {end}"))
        };
        return Err(MapFileError::Truncated {
            path: pb(),
            offset,
            expected,
            found: format!(
                "end of file ({len} bytes in all, {total} announced: the file was cut short, \
                 or its payload length at byte offset 12 is corrupted)"
            ),
        });
    }
    if len > total {
        return Err(MapFileError::Malformed {
            path: pb(),
            offset: total,
            expected: format!("end of file after the checksum ({total} bytes in all)"),
            found: format!("{} more bytes", len - total),
        });
    }
    let end = end as usize;
    let stored = u32::from_le_bytes(bytes[end..end + 4].try_into().unwrap_or([0; 4]));
    let computed = crc32(&bytes[..end]);
    if stored != computed {
        return Err(MapFileError::Checksum {
            path: pb(),
            offset: end as u64,
            stored,
            computed,
        });
    }
    let mut c = Cursor {
        path,
        bytes: &bytes[HEADER_BYTES as usize..end],
        pos: 0,
        base: HEADER_BYTES,
    };
    let design_hash = c.u64("design hash")?;
    let settings_hash = c.u64("settings hash")?;
    let settings = c.string("settings text")?;
    let at = c.offset();
    let n = c.u32("number of scans done")? as u64;
    let n = c.count(n, 4 + 8 + 8 + 1, "scans-done", at)?;
    let mut scans = Vec::with_capacity(n);
    for _ in 0..n {
        let path_s = c.string("scan path")?;
        let size = c.u64("scan size")?;
        let hash = c.u64("scan hash")?;
        let at = c.offset();
        let pose = match c.u8("pose flag")? {
            0 => None,
            1 => {
                let mut p = [0.0; 6];
                for v in &mut p {
                    *v = c.f64("pose value")?;
                }
                Some(p)
            }
            f => return Err(c.malformed(at, "pose flag 0 or 1", f.to_string())),
        };
        scans.push(ScanRecord {
            path: path_s,
            size,
            hash,
            pose,
        });
    }
    let at = c.offset();
    let text = c.string("scan summaries (JSON)")?;
    let summaries = parse_summaries(&text).map_err(|e| {
        c.malformed(
            at,
            "scan summaries as JSON",
            format!("{e} (this build's scan summary schema differs?)"),
        )
    })?;
    let at = c.offset();
    let n = c.u64("number of cells")?;
    let n = c.count(n, CELL_BYTES, "cell", at)?;
    let mut cells = Vec::with_capacity(n);
    let mut last: Option<(u32, u32)> = None;
    for _ in 0..n {
        let at = c.offset();
        let slice = c.u32("cell slice")?;
        let t = c.u32("cell table index")?;
        if last.is_some_and(|l| l >= (slice, t)) {
            return Err(c.malformed(
                at,
                "cells in increasing (slice, table index) order",
                format!("({slice}, {t}) after {:?}", last.unwrap_or_default()),
            ));
        }
        last = Some((slice, t));
        let score = c.u8("cell score")?;
        if score == 0 || score > OCC_SCORE_MAX {
            return Err(c.malformed(
                at + 8,
                format!("an occupancy score 1…{OCC_SCORE_MAX}"),
                score.to_string(),
            ));
        }
        let bits = c.u32("cell points")?;
        let Some(points) = CellPoints::from_bits(bits) else {
            return Err(c.malformed(
                at + 9,
                "a cell's points whose sum its count can hold",
                format!("{bits:#010x}"),
            ));
        };
        cells.push(SavedCell {
            slice,
            t,
            score,
            points,
        });
    }
    if c.pos != c.bytes.len() {
        return Err(c.malformed(
            c.offset(),
            format!("end of the payload at offset {end}"),
            format!("{} more bytes", c.bytes.len() - c.pos),
        ));
    }
    Ok(MapSnapshot {
        meta: MapMeta {
            identity: MapIdentity {
                design_hash,
                settings_hash,
                settings,
            },
            scans,
        },
        summaries,
        cells,
    })
}

/// Reads and checks a map file (header, length, checksum, structure) without matching it
/// to a run.
pub fn read_map(path: &Path) -> Result<MapSnapshot, MapFileError> {
    let bytes = std::fs::read(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            MapFileError::NotFound {
                path: path.to_path_buf(),
            }
        } else {
            MapFileError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    })?;
    decode_map(path, &bytes)
}

/// The first difference between two settings texts (JSON objects compared key by key;
/// plain text otherwise), as `key: map has A, this run has B`.
pub fn settings_difference(map: &str, run: &str) -> String {
    fn walk(prefix: &str, a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
        use serde_json::Value;
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                keys.into_iter().find_map(|k| {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(&p, u, v),
                        (u, v) => Some(format!(
                            "{p}: map has {}, this run has {}",
                            u.map_or("nothing".into(), |u| u.to_string()),
                            v.map_or("nothing".into(), |v| v.to_string())
                        )),
                    }
                })
            }
            _ if a == b => None,
            _ => Some(format!(
                "{}: map has {a}, this run has {b}",
                if prefix.is_empty() {
                    "settings"
                } else {
                    prefix
                }
            )),
        }
    }
    match (
        serde_json::from_str::<serde_json::Value>(map),
        serde_json::from_str::<serde_json::Value>(run),
    ) {
        (Ok(a), Ok(b)) => {
            walk("", &a, &b).unwrap_or_else(|| "the settings texts differ in form only".to_string())
        }
        _ => format!("map has settings {map:?}, this run has {run:?}"),
    }
}

/// Loads a map file for a run with `design` (the design file's content, parsed), `cell`
/// and `config`, whose identity is `expected`: checks the file (see [`read_map`]), that
/// it was made with the same design file and settings, and that every cell lies in this
/// design's raster; then rebuilds the map with its cells and scan summaries.
pub fn load_map(
    path: &Path,
    design: &Design,
    design_file: &Path,
    cell: CellSize,
    config: &MapConfig,
    expected: &MapIdentity,
) -> Result<(RoadwayMap, MapMeta), MapFileError> {
    let snap = read_map(path)?;
    let id = &snap.meta.identity;
    if id.design_hash != expected.design_hash {
        return Err(MapFileError::DesignMismatch {
            path: path.to_path_buf(),
            design: design_file.display().to_string(),
            expected: expected.design_hash,
            found: id.design_hash,
        });
    }
    if id.settings_hash != expected.settings_hash || id.settings != expected.settings {
        return Err(MapFileError::SettingsMismatch {
            path: path.to_path_buf(),
            difference: settings_difference(&id.settings, &expected.settings),
        });
    }
    let rebuild = |detail: String| MapFileError::Rebuild {
        path: path.to_path_buf(),
        detail,
    };
    let raw: Vec<(u32, u32, u8, CellPoints)> = snap
        .cells
        .iter()
        .map(|c| (c.slice, c.t, c.score, c.points))
        .collect();
    let det = RoadwayMap::from_parts(design, cell, config.clone(), &raw, snap.summaries)
        .map_err(|(n, e)| rebuild(format!("cell {n}: {e}")))?;
    Ok((det, snap.meta))
}

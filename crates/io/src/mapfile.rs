//! The crash-safe map file of a heading (`map.cutmap`): a snapshot of a [`Detector`]'s
//! global map, saved after each scan so that an interrupted run can be resumed.
//!
//! # Format (version 1)
//!
//! All integers little-endian, floats IEEE 754 little-endian.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `CUTMAPv1` |
//! | 8 | 4 | format version, `u32` (= [`VERSION`]) |
//! | 12 | 8 | payload length *N*, `u64` |
//! | 20 | *N* | payload (below) |
//! | 20 + *N* | 4 | CRC-32 (IEEE 802.3, as zlib's `crc32`) of bytes `0 .. 20 + N`, `u32` |
//!
//! Payload, in order:
//! - identity: design hash `u64`, settings hash `u64`, settings text (`u32` length + UTF-8;
//!   the canonical JSON the settings hash is taken of, kept to say *which* setting differs);
//! - scans done: count `u32`, then per scan: path (`u32` length + UTF-8), size `u64`,
//!   content hash `u64` ([`content_hash`]), pose flag `u8` (0 or 1) and, if 1, the pose as
//!   six `f64` (x, y, z m; three angles, degrees, in the machine file's order);
//! - scan summaries: the detector's per-scan summaries as JSON (`u32` length + UTF-8;
//!   serde's form of `Vec<ScanSummary>`, every floating-point number written as
//!   `{"f64_bits": "<16 hex digits>"}` so that it comes back bit for bit);
//! - cells: count `u64`, then per occupied cell ([`CELL_BYTES`] = 29 bytes): slice `u32`,
//!   table index `u32`, hits `u32`, excavated hits `u32`, δ min `f32`, δ max `f32`, δ sum
//!   `f32` (m), free-space clearing score `u8`.
//!
//! Reading checks, in order: the magic, the version, that the file holds the announced
//! payload and checksum (and nothing after), the checksum, then the payload's structure,
//! then — in [`load_map`] — that the map was made with this design and these settings.
//! Every error names the file, the byte offset and what was expected; a map that fails
//! any check is never used.

use std::io::Read;
use std::path::{Path, PathBuf};

use cutmap_core::design::Design;
use cutmap_core::detect::{DetectConfig, Detector, ScanSummary};
use cutmap_core::raster::{CellSize, CellStats, RasterMap};

use crate::IoError;

/// The file's first eight bytes.
pub const MAGIC: &[u8; 8] = b"CUTMAPv1";
/// The format version this crate writes and reads.
pub const VERSION: u32 = 1;
/// Bytes of the header: magic, version, payload length.
pub const HEADER_BYTES: u64 = 20;
/// Bytes of the checksum trailer.
pub const TRAILER_BYTES: u64 = 4;
/// Bytes of one cell record in the payload.
pub const CELL_BYTES: u64 = 29;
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
    /// The cell's statistics.
    pub stats: CellStats,
    /// Its free-space clearing score.
    pub score: u8,
}

/// A map file's content after its integrity checks, before it is matched to a run.
#[derive(Clone, Debug, PartialEq)]
pub struct MapSnapshot {
    /// Identity and scans done.
    pub meta: MapMeta,
    /// The detector's scan summaries.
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

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320) table.
const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-32 of `bytes` (IEEE 802.3; the same value as zlib's `crc32`).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c = CRC_TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

const P1: u64 = 0x9E37_79B1_85EB_CA87;
const P2: u64 = 0xC2B2_AE3D_27D4_EB4F;
const P3: u64 = 0x1656_67B1_9E37_79F9;

/// A 64-bit content hash of a byte stream (four multiply-rotate lanes over 32-byte
/// stripes, then an avalanche): fast (GB/s) and stable across versions and platforms.
/// Not cryptographic — it tells files apart, it does not resist forgery.
#[derive(Clone, Debug)]
pub struct ContentHasher {
    lanes: [u64; 4],
    buf: [u8; 32],
    buffered: usize,
    len: u64,
}

impl Default for ContentHasher {
    fn default() -> Self {
        ContentHasher {
            lanes: [P1 ^ 1, P2 ^ 2, P3 ^ 3, P1 ^ P2],
            buf: [0; 32],
            buffered: 0,
            len: 0,
        }
    }
}

#[inline]
fn lane(acc: u64, w: u64) -> u64 {
    (acc ^ w.wrapping_mul(P2)).rotate_left(31).wrapping_mul(P1)
}

#[inline]
fn fmix(mut h: u64) -> u64 {
    h ^= h >> 33;
    h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
    h ^= h >> 33;
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^ (h >> 33)
}

impl ContentHasher {
    /// A fresh hasher.
    pub fn new() -> ContentHasher {
        ContentHasher::default()
    }

    fn stripe(&mut self, s: &[u8]) {
        for (l, w) in self.lanes.iter_mut().zip(s.chunks_exact(8)) {
            let mut b = [0u8; 8];
            b.copy_from_slice(w);
            *l = lane(*l, u64::from_le_bytes(b));
        }
    }

    /// Feeds bytes.
    pub fn update(&mut self, mut bytes: &[u8]) {
        self.len += bytes.len() as u64;
        if self.buffered > 0 {
            let n = (32 - self.buffered).min(bytes.len());
            self.buf[self.buffered..self.buffered + n].copy_from_slice(&bytes[..n]);
            self.buffered += n;
            bytes = &bytes[n..];
            if self.buffered < 32 {
                return;
            }
            let b = self.buf;
            self.stripe(&b);
            self.buffered = 0;
        }
        let mut it = bytes.chunks_exact(32);
        for s in &mut it {
            self.stripe(s);
        }
        let rest = it.remainder();
        self.buf[..rest.len()].copy_from_slice(rest);
        self.buffered = rest.len();
    }

    /// The hash of everything fed.
    pub fn finish(&self) -> u64 {
        let mut h = self.len.wrapping_mul(P3);
        for (n, l) in self.lanes.iter().enumerate() {
            h = (h ^ fmix(*l).rotate_left(n as u32 * 16)).wrapping_mul(P1);
        }
        // The tail, padded with its length so "ab" + zeros differs from "ab".
        for (n, &b) in self.buf[..self.buffered].iter().enumerate() {
            h = (h ^ ((b as u64) << ((n % 8) * 8)))
                .rotate_left(11)
                .wrapping_mul(P2);
        }
        fmix(h ^ self.buffered as u64)
    }
}

/// The [`ContentHasher`] hash of `bytes`.
pub fn content_hash(bytes: &[u8]) -> u64 {
    let mut h = ContentHasher::new();
    h.update(bytes);
    h.finish()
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
fn put_f32(out: &mut Vec<u8>, v: f32) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_str(out: &mut Vec<u8>, s: &str) {
    put_u32(out, s.len() as u32);
    out.extend_from_slice(s.as_bytes());
}

/// The cells of a detector's map as saved, with their clearing scores.
pub fn saved_cells(det: &Detector) -> Vec<SavedCell> {
    let map = det.map();
    det.occupied_raw()
        .into_iter()
        .map(|(slice, t, stats)| SavedCell {
            slice,
            t,
            stats,
            score: map
                .score(slice, t)
                .unwrap_or_else(|| stats.hits.min(RasterMap::score_max() as u32) as u8),
        })
        .collect()
}

/// The map file's bytes for a detector and its meta.
pub fn encode_map(det: &Detector, meta: &MapMeta) -> Vec<u8> {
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
        put_u32(&mut p, c.stats.hits);
        put_u32(&mut p, c.stats.excavated_hits);
        put_f32(&mut p, c.stats.delta_min);
        put_f32(&mut p, c.stats.delta_max);
        put_f32(&mut p, c.stats.delta_sum);
        put_u8(&mut p, c.score);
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

/// Saves a detector's map with its meta to `path`, atomically (temporary file in the same
/// folder, fsync, rename, fsync of the folder: see [`crate::report::write_atomic`]).
pub fn save_map(path: &Path, det: &Detector, meta: &MapMeta) -> Result<(), IoError> {
    crate::report::write_atomic(path, &encode_map(det, meta))
}

/// Key of the wrapper that carries a float's bits through JSON.
const F64_BITS: &str = "f64_bits";

fn floats_to_bits(v: &mut serde_json::Value) {
    use serde_json::Value;
    match v {
        Value::Number(n) if n.is_f64() => {
            let bits = n.as_f64().unwrap_or(0.0).to_bits();
            let mut m = serde_json::Map::new();
            m.insert(F64_BITS.into(), Value::String(format!("{bits:016x}")));
            *v = Value::Object(m);
        }
        Value::Array(a) => a.iter_mut().for_each(floats_to_bits),
        Value::Object(m) => m.values_mut().for_each(floats_to_bits),
        _ => {}
    }
}

fn bits_to_floats(v: &mut serde_json::Value) -> Result<(), String> {
    use serde_json::Value;
    match v {
        Value::Object(m) if m.len() == 1 && m.contains_key(F64_BITS) => {
            let s = m[F64_BITS].as_str().unwrap_or("");
            let bits = u64::from_str_radix(s, 16)
                .map_err(|_| format!("{F64_BITS} {s:?} is not 16 hex digits"))?;
            let n = serde_json::Number::from_f64(f64::from_bits(bits))
                .ok_or_else(|| format!("{F64_BITS} {s:?} is not a finite number"))?;
            *v = Value::Number(n);
        }
        Value::Array(a) => a.iter_mut().try_for_each(bits_to_floats)?,
        Value::Object(m) => m.values_mut().try_for_each(bits_to_floats)?,
        _ => {}
    }
    Ok(())
}

/// Scan summaries as JSON with every float as its bits (see the module docs).
fn summaries_json(scans: &[ScanSummary]) -> String {
    let mut v = serde_json::to_value(scans).unwrap_or_default();
    floats_to_bits(&mut v);
    v.to_string()
}

fn parse_summaries(text: &str) -> Result<Vec<ScanSummary>, String> {
    let mut v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    bits_to_floats(&mut v)?;
    serde_json::from_value(v).map_err(|e| e.to_string())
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
    fn f32(&mut self, what: &str) -> Result<f32, MapFileError> {
        Ok(f32::from_bits(self.u32(what)?))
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

    fn finite_f32(&mut self, what: &str) -> Result<f32, MapFileError> {
        let at = self.offset();
        let v = self.f32(what)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.malformed(at, format!("finite {what}"), v.to_string()))
        }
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
        let hits = c.u32("cell hits")?;
        let excavated_hits = c.u32("cell excavated hits")?;
        let delta_min = c.finite_f32("cell delta_min")?;
        let delta_max = c.finite_f32("cell delta_max")?;
        let delta_sum = c.finite_f32("cell delta_sum")?;
        let score = c.u8("cell score")?;
        if hits == 0 {
            return Err(c.malformed(at + 8, "a cell with at least one hit", "0 hits"));
        }
        if score == 0 || score > RasterMap::score_max() {
            return Err(c.malformed(
                at + CELL_BYTES - 1,
                format!("a clearing score 1…{}", RasterMap::score_max()),
                score.to_string(),
            ));
        }
        cells.push(SavedCell {
            slice,
            t,
            stats: CellStats {
                hits,
                excavated_hits,
                delta_min,
                delta_max,
                delta_sum,
            },
            score,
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
/// design's raster; then rebuilds the detector with its cells, clearing scores and scan
/// summaries.
pub fn load_map(
    path: &Path,
    design: &Design,
    design_file: &Path,
    cell: CellSize,
    config: &DetectConfig,
    expected: &MapIdentity,
) -> Result<(Detector, MapMeta), MapFileError> {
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
    let fresh = Detector::new(design, cell, config.clone()).map_err(|e| rebuild(e.to_string()))?;
    let grid = fresh.grid();
    let (slices, cells_per_slice) = (grid.slices(), grid.j_range().1 * grid.k_range().1);
    if let Some(c) = snap
        .cells
        .iter()
        .find(|c| c.slice >= slices || c.t >= cells_per_slice)
    {
        return Err(rebuild(format!(
            "cell (slice {}, table index {}) outside the raster of {slices} slices × \
             {cells_per_slice} cells",
            c.slice, c.t
        )));
    }
    let raw: Vec<(u32, u32, CellStats)> =
        snap.cells.iter().map(|c| (c.slice, c.t, c.stats)).collect();
    let mut det = Detector::from_parts(design, cell, config.clone(), &raw, snap.summaries)
        .map_err(|e| rebuild(e.to_string()))?;
    let map = det.map_mut();
    for c in &snap.cells {
        map.set_score(c.slice, c.t, c.score);
    }
    Ok((det, snap.meta))
}

//! Point-cloud file formats for cutmap.
//!
//! Readers return a plain [`PointTable`] (coordinates in metres, in whatever frame the file
//! uses — this crate does not know frames; the caller tags them). Writers take plain arrays.
//!
//! Supported formats:
//! - PLY (ascii, binary little- and big-endian), hand-written streaming parser: [`read_ply`],
//!   [`write_points_ply`], [`write_cells_ply`];
//! - XYZ / CSV / TXT text columns: [`read_xyz`], and two-column section profiles:
//!   [`read_yz_profile`];
//! - LAS / LAZ through the `las` crate: [`read_las`], [`write_las`].
//!
//! All errors are [`IoError`]; no input can make these functions panic.

#![deny(missing_docs)]

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

pub mod config;
mod lasio;
mod ply;
pub mod report;
mod text;

pub use lasio::{read_las, write_las};
pub use ply::{read_ply, write_cells_ply, write_points_ply};
pub use text::{read_xyz, read_yz_profile};

/// Raw points as read from a file, frame unknown to this crate (the caller tags it).
///
/// All coordinates are finite and in metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointTable {
    /// Point coordinates `[x, y, z]`, metres, in the file's own frame.
    pub xyz: Vec<[f64; 3]>,
    /// Per-point intensity (unitless, as stored in the file: e.g. LAS `u16` 0…65535 converted
    /// to `f32`), one per entry of `xyz`, if the file carries it.
    pub intensity: Option<Vec<f32>>,
}

impl PointTable {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// `true` if the table holds no point.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }
}

/// A point-cloud file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Stanford PLY (ascii, binary little-endian or binary big-endian).
    Ply,
    /// Delimited text columns: `.xyz`, `.txt`, `.csv`, `.pts`, `.asc`.
    Xyz,
    /// ASPRS LAS, and its compressed form LAZ.
    Las,
}

/// One classified raster cell for output (see [`write_cells_ply`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CellRecord {
    /// Cell centre x, metres.
    pub x: f64,
    /// Cell centre y, metres.
    pub y: f64,
    /// Cell surface z, metres.
    pub z: f64,
    /// Chainage (distance along the alignment), metres.
    pub chainage: f64,
    /// Class: 0 within tolerance, 1 under-excavated, 2 over-excavated, 3 not yet excavated;
    /// other values are written as they are (and coloured white).
    pub class: u8,
    /// Representative deviation from design, metres (positive = over-excavation).
    pub delta: f32,
    /// Smallest deviation from design among the cell's hits, metres.
    pub delta_min: f32,
    /// Largest deviation from design among the cell's hits, metres.
    pub delta_max: f32,
    /// Number of measured points that fell in the cell (count).
    pub hits: u32,
}

/// Errors of this crate. Every message names the file, and where it applies, the byte offset
/// or line, and what was expected versus found.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The operating system failed to open, read or write the file.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is empty or holds zero points.
    #[error("no points in {path}: expected at least one point, found none")]
    Empty {
        /// File concerned.
        path: PathBuf,
    },
    /// The format could not be recognised from content, extension or text sniffing.
    #[error(
        "unknown point-cloud format of {path}: expected \"ply\" or \"LASF\" magic, a known \
         extension (ply, las, laz, xyz, txt, csv, pts, asc) or numeric text columns, found {found}"
    )]
    UnknownFormat {
        /// File concerned.
        path: PathBuf,
        /// Short description of what the file starts with.
        found: String,
    },
    /// Malformed PLY header.
    #[error("{path}: ply header line {line}: expected {expected}, found {found:?}")]
    PlyHeader {
        /// File concerned.
        path: PathBuf,
        /// 1-based header line number.
        line: usize,
        /// What the parser expected.
        expected: String,
        /// The text found.
        found: String,
    },
    /// A required PLY property (or element) is missing.
    #[error(
        "{path}: ply element {element:?} has no scalar property {property:?}; expected x, y and z"
    )]
    MissingProperty {
        /// File concerned.
        path: PathBuf,
        /// Element name (normally `vertex`).
        element: String,
        /// Missing property name.
        property: String,
    },
    /// Binary data ended early (or a count claims more data than the file holds).
    #[error("{path}: truncated data at byte offset {offset}: expected {expected}, found {found}")]
    Truncated {
        /// File concerned.
        path: PathBuf,
        /// Byte offset (from the start of the file) where data is missing.
        offset: u64,
        /// What should have been there.
        expected: String,
        /// What was there instead.
        found: String,
    },
    /// Bad value in the data section of an ascii PLY file.
    #[error("{path}: ply data line {line}: expected {expected}, found {found:?}")]
    PlyAscii {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number in the file (header lines included).
        line: usize,
        /// What the parser expected.
        expected: String,
        /// The text found (or `end of file`).
        found: String,
    },
    /// A coordinate is NaN or infinite (read or about to be written).
    #[error("{path}: vertex {vertex} has non-finite {axis} = {value}; expected a finite coordinate in metres")]
    NonFinite {
        /// File concerned.
        path: PathBuf,
        /// 0-based vertex (point) index.
        vertex: u64,
        /// Axis name: `x`, `y` or `z`.
        axis: char,
        /// The value found.
        value: f64,
    },
    /// A LAS/LAZ size field claims more data than the file holds.
    #[error(
        "{path}: las header field at byte offset {offset}: expected {expected}, found {found}"
    )]
    LasHeader {
        /// File concerned.
        path: PathBuf,
        /// Byte offset of the record or field.
        offset: u64,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// The LAZ decoder failed on corrupt compressed data.
    #[error(
        "{path}: las/laz decoder failed: expected well-formed compressed points, found {found}"
    )]
    LasDecode {
        /// File concerned.
        path: PathBuf,
        /// The decoder's message.
        found: String,
    },
    /// A point is too far from the LAS offset to be stored as i32 at 0.001 m.
    #[error(
        "{path}: vertex {vertex} has {axis} = {value} m, more than 2147483.647 m from the las \
         offset {offset} m; expected all points within that extent at scale 0.001 m"
    )]
    LasRange {
        /// File concerned.
        path: PathBuf,
        /// 0-based vertex (point) index.
        vertex: u64,
        /// Axis name: `x`, `y` or `z`.
        axis: char,
        /// The coordinate, metres.
        value: f64,
        /// The offset used for that axis, metres.
        offset: f64,
    },
    /// Bad field in a text (XYZ/CSV/TXT) file.
    #[error("{path}: line {line}, column {column}: expected {expected}, found {found:?}")]
    TextField {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column number.
        column: usize,
        /// What was expected (e.g. `a finite number`).
        expected: String,
        /// The text found.
        found: String,
    },
    /// A text line has fewer columns than needed.
    #[error("{path}: line {line}: expected at least {expected} columns, found {found}")]
    TextColumns {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Number of columns needed.
        expected: usize,
        /// Number of columns found.
        found: usize,
    },
    /// Error reported by the `las` crate while reading or writing LAS/LAZ.
    #[error("{path}: las/laz error: {source}")]
    Las {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: las::Error,
    },
}

impl IoError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        IoError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn empty(path: &Path) -> Self {
        IoError::Empty {
            path: path.to_path_buf(),
        }
    }
}

/// Checks that all three coordinates are finite; `vertex` is the 0-based index for the error.
pub(crate) fn check_finite(path: &Path, vertex: u64, p: &[f64; 3]) -> Result<(), IoError> {
    for (axis, &value) in ['x', 'y', 'z'].into_iter().zip(p.iter()) {
        if !value.is_finite() {
            return Err(IoError::NonFinite {
                path: path.to_path_buf(),
                vertex,
                axis,
                value,
            });
        }
    }
    Ok(())
}

/// Number of bytes sniffed by [`detect_format`].
const SNIFF_LEN: u64 = 4096;

/// Detects the format of a point-cloud file.
///
/// Order: content magic bytes (`ply` + newline → [`Format::Ply`], `LASF` → [`Format::Las`]),
/// then the file extension (`ply`; `las`, `laz`; `xyz`, `txt`, `csv`, `pts`, `asc`, `tsv`),
/// then text sniffing (a line of at least three numeric columns → [`Format::Xyz`]).
///
/// Errors: [`IoError::Io`] if the file cannot be read, [`IoError::Empty`] for a zero-byte file,
/// [`IoError::UnknownFormat`] otherwise.
pub fn detect_format(path: &Path) -> Result<Format, IoError> {
    let file = File::open(path).map_err(|e| IoError::io(path, e))?;
    let mut head = Vec::with_capacity(SNIFF_LEN as usize);
    file.take(SNIFF_LEN)
        .read_to_end(&mut head)
        .map_err(|e| IoError::io(path, e))?;
    if head.is_empty() {
        return Err(IoError::empty(path));
    }
    if head.starts_with(b"ply\n") || head.starts_with(b"ply\r\n") {
        return Ok(Format::Ply);
    }
    if head.starts_with(b"LASF") {
        return Ok(Format::Las);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("ply") => return Ok(Format::Ply),
        Some("las" | "laz") => return Ok(Format::Las),
        Some("xyz" | "txt" | "csv" | "pts" | "asc" | "tsv") => return Ok(Format::Xyz),
        _ => {}
    }
    if text::looks_like_xyz(&head, head.len() as u64 == SNIFF_LEN) {
        return Ok(Format::Xyz);
    }
    let shown: String = String::from_utf8_lossy(&head[..head.len().min(16)])
        .chars()
        .map(|c| if c.is_control() { '.' } else { c })
        .collect();
    Err(IoError::UnknownFormat {
        path: path.to_path_buf(),
        found: format!("{shown:?}"),
    })
}

/// Reads a point-cloud file of any supported format, dispatching on [`detect_format`].
///
/// Coordinates are returned as stored (metres, file frame).
pub fn read_points(path: &Path) -> Result<PointTable, IoError> {
    match detect_format(path)? {
        Format::Ply => read_ply(path),
        Format::Xyz => read_xyz(path),
        Format::Las => read_las(path),
    }
}

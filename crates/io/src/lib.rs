//! Point-cloud file formats for cutmap.
//!
//! Readers return a plain [`PointTable`] (coordinates in metres, in whatever frame the file
//! uses — this crate does not know frames; the caller tags them). Writers take plain arrays.
//!
//! Supported formats (see [`Format`]; [`read_points`] dispatches on the content):
//! - PLY (ascii, binary little- and big-endian), hand-written streaming parser: [`read_ply`],
//!   [`write_points_ply`], [`write_cells_ply`], [`write_classified_points_ply`];
//! - PCD (ascii, binary, binary_compressed/LZF), hand-written streaming parser: [`read_pcd`],
//!   [`write_classified_points_pcd`];
//! - XYZ / CSV / TXT text columns: [`read_xyz`], and two-column section profiles:
//!   [`read_yz_profile`];
//! - section profiles drawn in DXF (the one closed outline on a layer, through the `dxf`
//!   crate): [`read_dxf_profile`], [`read_dxf_profile_from_bytes`];
//! - raw polar records `range_m alpha_deg beta_deg` of a two-axis scanner: [`read_polar`];
//! - LAS / LAZ through the `las` crate: [`read_las`], [`write_las`], [`write_classified_las`];
//! - E57 through the `e57` crate: [`read_e57`];
//! - ROS 2 bags in MCAP holding `sensor_msgs/msg/PointCloud2`: [`read_mcap`],
//!   [`read_mcap_scans`]; ROS 2 messages (CDR), rmw_zenoh keys and MCAP logs for
//!   `cutmap live`: [`ros2`].
//!
//! Besides points: LandXML 1.2 alignments (a survey office's design geometry) through
//! `roxmltree`: [`landxml`], with its own error ([`landxml::LandXmlError`]) naming the
//! file, the element and its line; the design file reads them (`[alignment] file`).
//!
//! Large files are streamed with [`read_points_chunked`] (bounded memory for PLY, PCD
//! ascii/binary, XYZ, polar and LAS/LAZ). Fuzzing and in-memory use go through
//! [`read_points_from_bytes`].
//!
//! The point readers' errors are [`IoError`]; no input can make these functions panic, and no reader
//! allocates what a header merely claims before the file shows it holds that much.

#![forbid(unsafe_code)]
#![deny(missing_docs)]
// No panics reachable from input: library code returns errors (issue 8).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use std::io::Read;
use std::path::{Path, PathBuf};

mod change_csv;
pub mod config;
mod dxf_profile;
mod e57io;
mod error_text;
mod guard;
pub mod landxml;
mod lasio;
pub mod manifest;
pub mod mapfile;
mod mcapio;
pub mod outdir;
mod output_error;
mod pcd;
mod ply;
mod polar;
pub mod report;
pub mod ros2;
mod sink;
mod text;

pub use change_csv::{write_change_sections_csv, write_changes_csv};
pub use dxf_profile::{
    read_dxf_profile, read_dxf_profile_from_bytes, DxfProfile, DxfRequest, DxfUnit, UnitSource,
    MAX_DXF_BYTES,
};
pub use e57io::read_e57;
pub use error_text::error_text;
pub use guard::{check_regular, memory_limit, num, set_memory_limit, DEFAULT_MEMORY_LIMIT};
pub use lasio::{read_las, write_classified_las, write_las, LAS_CLASS_BASE};
pub use mcapio::{read_mcap, read_mcap_scans, McapScan};
pub use output_error::OutputError;
pub use pcd::{read_pcd, write_classified_points_pcd};
pub use ply::{read_ply, write_cells_ply, write_classified_points_ply, write_points_ply};
pub use polar::{polar_to_cartesian, read_polar};
pub use text::{read_xyz, read_yz_profile};

pub(crate) use sink::Sink;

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
    /// PCL's PCD (ascii, binary, binary_compressed).
    Pcd,
    /// ASTM E57.
    E57,
    /// Raw polar records of a two-axis scanner: text with a `# cutmap polar:` header line
    /// naming the columns `range_m alpha_deg beta_deg` (see [`read_polar`]).
    Polar,
    /// MCAP (ROS 2 bag) holding `sensor_msgs/msg/PointCloud2` messages.
    Mcap,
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
    /// Mean deviation from design of the cell's points, metres (positive =
    /// over-excavation).
    pub delta: f32,
    /// Deviation from design of the cell's centre, metres.
    pub delta_centre: f32,
    /// Number of measured points counted in the cell (at most 127; more are not counted).
    pub hits: u32,
    /// The cell's occupancy score (1…15: +2 a point, −1 a ray through it).
    pub score: u8,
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
    /// The path names a device, FIFO, socket or directory, not a regular file.
    #[error("{path}: expected a regular file, found {found}")]
    NotRegular {
        /// File concerned.
        path: PathBuf,
        /// What the path is (`a character device`, `a FIFO (named pipe)`…).
        found: &'static str,
    },
    /// The file is larger than its kind of input may be.
    #[error(
        "{path}: expected a file of at most {limit} bytes (the limit for this kind of input, \
         or --memory-limit), found {size} bytes"
    )]
    TooLarge {
        /// File concerned.
        path: PathBuf,
        /// Size found, bytes.
        size: u64,
        /// Largest size accepted, bytes.
        limit: u64,
    },
    /// A size stated by the file would need more memory than the budget allows
    /// (`--memory-limit`).
    #[error(
        "{path}: {at}: expected {what} within the memory limit of {limit} bytes \
         (--memory-limit), found a stated size of {bytes} bytes"
    )]
    OverBudget {
        /// File concerned.
        path: PathBuf,
        /// Where the size is stated (`byte offset N`, `chunk record at byte offset N`…).
        at: String,
        /// What the size is of.
        what: String,
        /// Bytes the file asks for.
        bytes: u64,
        /// The memory limit, bytes.
        limit: u64,
    },
    /// A DXF section profile could not be read or holds no single closed outline.
    #[error("{path}: {at}: expected {expected}, found {found}")]
    Dxf {
        /// File concerned.
        path: PathBuf,
        /// Where: `line N` or `byte offset N` for a parse fault, the entity (`ARC #2F`),
        /// the layer (`layer "SECTION"`) or `header $INSUNITS`.
        at: String,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// The file is empty or holds zero points.
    #[error("no points in {path}: expected at least one point, found none")]
    Empty {
        /// File concerned.
        path: PathBuf,
    },
    /// The format could not be recognised from content, extension or text sniffing.
    #[error(
        "unknown point-cloud format of {path}: expected \"ply\", \"LASF\", \"# .PCD\", \
         \"ASTM-E57\", MCAP or \"# cutmap polar:\" magic, a known extension (ply, pcd, las, \
         laz, e57, mcap, polar, xyz, txt, csv, pts, asc) or numeric text columns, found {found}"
    )]
    UnknownFormat {
        /// File concerned.
        path: PathBuf,
        /// Short description of what the file starts with.
        found: String,
    },
    /// Malformed PLY header.
    #[error("{path}: ply header line {line}: expected {expected}, found {}", guard::header_line(.found, guard::PLY_KEYWORDS))]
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
    #[error("{path}: ply data line {line}: expected {expected}, found {:?}", guard::shown(.found))]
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
    #[error("{path}: line {line}, column {column}: expected {expected}, found {}", guard::token(.found))]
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
    /// Malformed content of a PCD, E57, MCAP/PointCloud2 or polar file (header or data).
    #[error("{path}: {format} {at}: expected {expected}, found {}", guard::shown_n(.found, 200))]
    Malformed {
        /// File concerned.
        path: PathBuf,
        /// Format name (`pcd`, `e57`, `mcap`, `polar`…).
        format: &'static str,
        /// Where: `line N`, `byte offset N`, `message N byte offset M`…
        at: String,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// Per-point arrays given to a writer differ in length.
    #[error("{path}: {what} has {found} entries; expected {expected} (one per point)")]
    LengthMismatch {
        /// File concerned.
        path: PathBuf,
        /// Which array (`class`, `delta`).
        what: &'static str,
        /// Number of points.
        expected: usize,
        /// Length given.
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

    pub(crate) fn malformed(
        path: &Path,
        format: &'static str,
        at: impl Into<String>,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Self {
        IoError::Malformed {
            path: path.to_path_buf(),
            format,
            at: at.into(),
            expected: expected.into(),
            found: found.into(),
        }
    }
}

/// Checks that per-point arrays match the number of points (writers).
pub(crate) fn check_len(
    path: &Path,
    what: &'static str,
    expected: usize,
    found: usize,
) -> Result<(), IoError> {
    if expected == found {
        Ok(())
    } else {
        Err(IoError::LengthMismatch {
            path: path.to_path_buf(),
            what,
            expected,
            found,
        })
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

/// MCAP magic bytes.
pub(crate) const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// `true` if a text head starts (after blank lines) with a PCD header.
fn looks_like_pcd(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(&head[..head.len().min(512)]);
    for line in text.lines() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        if t.starts_with("# .PCD") {
            return true;
        }
        if t.starts_with('#') {
            continue;
        }
        return t.starts_with("VERSION") || t.starts_with("FIELDS");
    }
    false
}

/// Detects a format from the first bytes of a file and, failing that, its extension.
/// `None`: not recognised (caller then sniffs text columns).
fn detect_head(head: &[u8], ext: Option<&str>) -> Option<Format> {
    if head.starts_with(b"ply\n") || head.starts_with(b"ply\r\n") {
        return Some(Format::Ply);
    }
    if head.starts_with(b"LASF") {
        return Some(Format::Las);
    }
    if head.starts_with(b"ASTM-E57") {
        return Some(Format::E57);
    }
    if head.starts_with(MCAP_MAGIC) {
        return Some(Format::Mcap);
    }
    if polar::looks_like_polar(head) {
        return Some(Format::Polar);
    }
    if looks_like_pcd(head) {
        return Some(Format::Pcd);
    }
    match ext.map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("ply") => Some(Format::Ply),
        Some("las" | "laz") => Some(Format::Las),
        Some("pcd") => Some(Format::Pcd),
        Some("e57") => Some(Format::E57),
        Some("mcap") => Some(Format::Mcap),
        Some("polar") => Some(Format::Polar),
        Some("xyz" | "txt" | "csv" | "pts" | "asc" | "tsv") => Some(Format::Xyz),
        _ => None,
    }
}

/// The unknown-format error. It describes the head (binary or text, how much was looked
/// at) and never quotes it: a scan list may name any file, and its bytes must not reach a
/// terminal or a log.
fn unknown(path: &Path, head: &[u8]) -> IoError {
    let odd = head
        .iter()
        .filter(|&&b| b == 0 || (b < 0x20 && !matches!(b, b'\t' | b'\n' | b'\r')))
        .count();
    let found = if odd * 20 > head.len() || head.contains(&0) {
        format!(
            "binary data with no known magic in its first {} bytes",
            head.len()
        )
    } else {
        format!(
            "text with no line of three numeric columns in its first {} bytes",
            head.len()
        )
    };
    IoError::UnknownFormat {
        path: path.to_path_buf(),
        found,
    }
}

/// Detects the format of a point-cloud file.
///
/// Order: content magic bytes (`ply` + newline → [`Format::Ply`], `LASF` → [`Format::Las`],
/// `ASTM-E57` → [`Format::E57`], `\x89MCAP0\r\n` → [`Format::Mcap`], a `# cutmap polar:`
/// first line → [`Format::Polar`], `# .PCD` or a first `VERSION`/`FIELDS` line →
/// [`Format::Pcd`]), then the file extension (`ply`; `pcd`; `las`, `laz`; `e57`; `mcap`;
/// `polar`; `xyz`, `txt`, `csv`, `pts`, `asc`, `tsv`), then text sniffing (a line of at least
/// three numeric columns → [`Format::Xyz`]).
///
/// Errors: [`IoError::NotRegular`] for a device, FIFO, socket or directory (never read),
/// [`IoError::Io`] if the file cannot be read, [`IoError::Empty`] for a zero-byte file,
/// [`IoError::UnknownFormat`] otherwise.
pub fn detect_format(path: &Path) -> Result<Format, IoError> {
    let (file, _) = guard::open(path)?;
    let mut head = Vec::with_capacity(SNIFF_LEN as usize);
    file.take(SNIFF_LEN)
        .read_to_end(&mut head)
        .map_err(|e| IoError::io(path, e))?;
    if head.is_empty() {
        return Err(IoError::empty(path));
    }
    let ext = path.extension().and_then(|e| e.to_str());
    if let Some(f) = detect_head(&head, ext) {
        return Ok(f);
    }
    if text::looks_like_xyz(&head, head.len() as u64 == SNIFF_LEN) {
        return Ok(Format::Xyz);
    }
    Err(unknown(path, &head))
}

/// Detects the format of in-memory file contents (magic bytes, then text sniffing).
///
/// Errors: [`IoError::Empty`] for no bytes, [`IoError::UnknownFormat`] otherwise; the path in
/// errors is `<bytes>`.
pub fn detect_format_bytes(bytes: &[u8]) -> Result<Format, IoError> {
    let name = Path::new(BYTES_NAME);
    if bytes.is_empty() {
        return Err(IoError::empty(name));
    }
    let head = &bytes[..bytes.len().min(SNIFF_LEN as usize)];
    if let Some(f) = detect_head(head, None) {
        return Ok(f);
    }
    if text::looks_like_xyz(head, head.len() < bytes.len()) {
        return Ok(Format::Xyz);
    }
    Err(unknown(name, head))
}

/// The name that errors from [`read_points_from_bytes`] give as the path.
pub const BYTES_NAME: &str = "<bytes>";

/// Reads a point-cloud file of any supported format, dispatching on [`detect_format`].
///
/// Coordinates are returned as stored (metres, file frame); polar records are converted to
/// Cartesian in the lidar frame (SPEC eq. 1); an MCAP bag gives all its PointCloud2 scans
/// concatenated (use [`read_mcap_scans`] to keep them apart).
pub fn read_points(path: &Path) -> Result<PointTable, IoError> {
    sink::collect(path, |sink| read_into(path, detect_format(path)?, sink))
}

/// Streams a point-cloud file of any supported format in chunks of at most `chunk_points`
/// points (`0` is taken as 1), calling `f` with each chunk in file order. Returns the number
/// of points read.
///
/// Memory stays bounded by the chunk (plus a fixed read buffer) for PLY (ascii and binary),
/// PCD ascii and binary, XYZ/CSV text, polar text and LAS/LAZ. PCD binary_compressed is
/// decompressed whole (its layout is column-major); E57 and MCAP files are read whole, then
/// chunked (an MCAP chunk never spans two messages, so with a large `chunk_points` each
/// chunk is one scan). An error from `f` stops the read and is returned.
///
/// Errors: as [`read_points`]; [`IoError::Empty`] if the file holds no point.
pub fn read_points_chunked(
    path: &Path,
    chunk_points: usize,
    f: &mut dyn FnMut(PointTable) -> Result<(), IoError>,
) -> Result<u64, IoError> {
    read_points_chunked_with_progress(path, chunk_points, f, &|_| {})
}

/// [`read_points_chunked`] with a progress callback, called after each chunk with the number
/// of points read so far (e.g. to draw an `indicatif` bar; [`point_count_hint`] gives the
/// bar's length).
pub fn read_points_chunked_with_progress(
    path: &Path,
    chunk_points: usize,
    f: &mut dyn FnMut(PointTable) -> Result<(), IoError>,
    progress: &dyn Fn(u64),
) -> Result<u64, IoError> {
    let format = detect_format(path)?;
    let mut sink = Sink::new(chunk_points, f, progress);
    read_into(path, format, &mut sink)?;
    let n = sink.finish()?;
    if n == 0 {
        return Err(IoError::empty(path));
    }
    Ok(n)
}

/// The number of points a file's header announces (PLY vertex count, PCD `POINTS`, LAS point
/// count), if its format has one; `None` for text, E57 and MCAP. Only a hint for progress
/// bars: a lying header is caught when the points are read.
///
/// Reads the header fields only (a LAS header's count is read from its bytes, not through
/// a decoder, which would load the LAZ chunk table first), and allocates nothing a header
/// sizes.
pub fn point_count_hint(path: &Path) -> Result<Option<u64>, IoError> {
    Ok(match detect_format(path)? {
        Format::Ply => ply::count_hint(path),
        Format::Pcd => pcd::count_hint(path),
        Format::Las => lasio::count_hint(path)?,
        _ => None,
    })
}

fn read_into(path: &Path, format: Format, sink: &mut Sink) -> Result<(), IoError> {
    match format {
        Format::Ply => ply::read_ply_file(path, sink),
        Format::Xyz => text::read_xyz_file(path, sink),
        Format::Las => lasio::read_las_file(path, sink),
        Format::Pcd => pcd::read_pcd_file(path, sink),
        Format::E57 => e57io::read_e57_file(path, sink),
        Format::Polar => polar::read_polar_file(path, sink),
        Format::Mcap => mcapio::read_mcap_file(path, sink),
    }
}

/// Reads in-memory file contents, in the format `format_hint` or, if `None`, the one
/// [`detect_format_bytes`] finds. Same rules and errors as [`read_points`]; errors name the
/// path `<bytes>` ([`BYTES_NAME`]). Used by the fuzz targets.
pub fn read_points_from_bytes(
    bytes: &[u8],
    format_hint: Option<Format>,
) -> Result<PointTable, IoError> {
    let name = Path::new(BYTES_NAME);
    let format = match format_hint {
        Some(f) => f,
        None => detect_format_bytes(bytes)?,
    };
    sink::collect(name, |sink| match format {
        Format::Ply => {
            ply::read_ply_stream(name, std::io::Cursor::new(bytes), bytes.len() as u64, sink)
        }
        Format::Xyz => text::read_xyz_stream(name, std::io::Cursor::new(bytes), sink),
        Format::Polar => polar::read_polar_stream(name, std::io::Cursor::new(bytes), sink),
        Format::Pcd => {
            pcd::read_pcd_stream(name, std::io::Cursor::new(bytes), bytes.len() as u64, sink)
        }
        Format::Las => lasio::read_las_stream(
            name,
            std::io::Cursor::new(bytes.to_vec()),
            bytes.len() as u64,
            sink,
        ),
        Format::E57 => e57io::read_e57_stream(name, std::io::Cursor::new(bytes), sink),
        Format::Mcap => mcapio::read_mcap_bytes(name, bytes, sink),
    })
}

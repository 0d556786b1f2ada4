//! LAS / LAZ through the `las` crate.

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use las::point::{Classification, Format as PointFormat};
use las::{Builder, Point, PointDataBuilder, Reader, Transform, Vector, Vlr, Writer};

use crate::{check_finite, check_len, sink, IoError, PointTable, Sink};

/// Bytes of point records decoded per call to the `las` reader (bounds memory whatever the
/// header claims).
const CHUNK_BYTES: u64 = 8 * 1024 * 1024;
/// Coordinate resolution written to LAS files, metres.
const LAS_SCALE: f64 = 0.001;

fn las_err(path: &Path, source: las::Error) -> IoError {
    IoError::Las {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads a LAS or LAZ file (any version / point format the `las` crate supports).
///
/// Scale and offset from the header are applied, so coordinates are in the file's units
/// (metres expected). Intensity (`u16`) is returned as `f32`.
///
/// Errors: [`IoError::Io`] if the file cannot be opened, [`IoError::Las`] for a malformed or
/// truncated file, [`IoError::LasHeader`] (byte offset) for sizes larger than the file,
/// [`IoError::LasDecode`] if the LAZ decoder gives up on corrupt data, [`IoError::NonFinite`] (point index) if scale/offset yield NaN/∞,
/// [`IoError::Empty`] for zero points.
pub fn read_las(path: &Path) -> Result<PointTable, IoError> {
    sink::collect(path, |s| read_las_file(path, s))
}

pub(crate) fn read_las_file(path: &Path, sink: &mut Sink) -> Result<(), IoError> {
    let (file, file_len) = crate::guard::open(path)?;
    read_las_stream(path, file, file_len, sink)
}

/// The point count a LAS/LAZ header states, read from the header's bytes (legacy count, or
/// the LAS 1.4 64-bit count when the legacy one is 0), after the same precheck as a read:
/// nothing here decodes, so no size the file states is allocated.
pub(crate) fn count_hint(path: &Path) -> Result<Option<u64>, IoError> {
    let (mut file, file_len) = crate::guard::open(path)?;
    let Some(h) = read_at::<227>(&mut file, 0).map_err(|e| IoError::io(path, e))? else {
        return Ok(None);
    };
    if &h[..4] != b"LASF" {
        return Ok(None);
    }
    let wide = read_at::<8>(&mut file, 247).map_err(|e| IoError::io(path, e))?;
    precheck(path, &mut file, file_len)?;
    Ok(Some(header_points(&h, wide)))
}

/// The point count of a LAS header: the legacy u32 at byte 107, or for LAS 1.4 headers
/// with a legacy count of 0, the u64 at byte 247 (`wide`; the `las` crate reads it whatever
/// the stated header size).
fn header_points(h: &[u8; 227], wide: Option<[u8; 8]>) -> u64 {
    let legacy = u64::from(u32::from_le_bytes([h[107], h[108], h[109], h[110]]));
    match wide {
        Some(w) if legacy == 0 && h[25] >= 4 => u64::from_le_bytes(w),
        _ => legacy,
    }
}

/// What the `las`/`laz` crates' error says was found, without the wrapper text they add
/// (`IoError: failed to fill whole buffer`): an early end of data is said as such.
fn las_found(e: &las::Error, file_len: u64) -> String {
    let s = e.to_string();
    let eof = matches!(e, las::Error::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof)
        || s.contains("failed to fill whole buffer");
    if eof {
        format!("data ending early (the file is {file_len} bytes)")
    } else {
        s.trim_start_matches("IoError: ").to_string()
    }
}

/// Reads LAS/LAZ from any seekable source of `file_len` bytes into `sink`, point chunk by
/// point chunk.
pub(crate) fn read_las_stream<R: Read + Seek + Send + Sync + 'static>(
    path: &Path,
    mut file: R,
    file_len: u64,
    sink: &mut Sink,
) -> Result<(), IoError> {
    if file_len == 0 {
        return Err(IoError::empty(path));
    }
    precheck(path, &mut file, file_len)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| IoError::io(path, e))?;
    // The LAZ decoder asserts on some corrupt streams (found by the corruption proptest); turn
    // such a panic into an error. This relies on `panic = "unwind"` (the default profile).
    match catch_unwind(AssertUnwindSafe(|| decode(path, file, file_len, sink))) {
        Ok(r) => r,
        Err(panic) => {
            let found = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a decoder panic".to_string());
            Err(IoError::LasDecode {
                path: path.to_path_buf(),
                found,
            })
        }
    }
}

fn decode<R: Read + Seek + Send + Sync + 'static>(
    path: &Path,
    file: R,
    file_len: u64,
    sink: &mut Sink,
) -> Result<(), IoError> {
    let mut reader = Reader::new(BufReader::new(file)).map_err(|e| {
        IoError::malformed(
            path,
            "las",
            "header and variable length records (from byte offset 0)",
            "a well-formed las/laz header",
            las_found(&e, file_len),
        )
    })?;
    let header = reader.header();
    let claimed = header.number_of_points();
    let format = *header.point_format();
    let record_len = u64::from(format.len()).max(1);
    // The header may lie: never reserve more than the file could hold.
    let cap = if format.is_compressed {
        claimed.min(file_len)
    } else {
        claimed.min(file_len / record_len)
    };
    sink.begin(true, cap)?;
    let mut pd = PointDataBuilder::new().for_header(header).build();
    let chunk = (CHUNK_BYTES / record_len).max(1);
    loop {
        let done = sink.count();
        let n = reader.fill_points(chunk, &mut pd).map_err(|e| {
            IoError::malformed(
                path,
                "las",
                format!("point {done} of {claimed}"),
                format!(
                    "{} point records",
                    if format.is_compressed {
                        "compressed"
                    } else {
                        "raw"
                    }
                ),
                las_found(&e, file_len),
            )
        })?;
        if n == 0 {
            break;
        }
        for (((x, y), z), i) in pd.x().zip(pd.y()).zip(pd.z()).zip(pd.intensity()) {
            sink.push(path, [x, y, z], Some(f32::from(i)))?;
        }
    }
    Ok(())
}

fn read_at<const N: usize>(
    file: &mut (impl Read + Seek),
    offset: u64,
) -> std::io::Result<Option<[u8; N]>> {
    let mut b = [0u8; N];
    file.seek(SeekFrom::Start(offset))?;
    let mut got = 0;
    while got < N {
        match file.read(&mut b[got..]) {
            Ok(0) => return Ok(None),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(Some(b))
}

/// Checks the sizes that the `las`/`laz` crates use to allocate memory (EVLR lengths, the LAZ
/// chunk count) against the file size, because an allocation failure aborts the process
/// instead of returning an error. Anything else is left to the `las` crate.
fn precheck<R: Read + Seek>(path: &Path, file: &mut R, file_len: u64) -> Result<(), IoError> {
    let bad = |offset: u64, expected: String, found: String| IoError::LasHeader {
        path: path.to_path_buf(),
        offset,
        expected,
        found,
    };
    let io = |e| IoError::io(path, e);
    let Some(h) = read_at::<227>(file, 0).map_err(io)? else {
        return Err(IoError::Truncated {
            path: path.to_path_buf(),
            offset: file_len,
            expected: "a las header of at least 227 bytes".to_string(),
            found: "end of file".to_string(),
        });
    };
    if &h[..4] != b"LASF" {
        return Ok(());
    }
    let u16_at = |o: usize| u16::from_le_bytes([h[o], h[o + 1]]);
    let u32_at = |o: usize| u32::from_le_bytes([h[o], h[o + 1], h[o + 2], h[o + 3]]);
    let f64_at = |o: usize| {
        f64::from_le_bytes([
            h[o],
            h[o + 1],
            h[o + 2],
            h[o + 3],
            h[o + 4],
            h[o + 5],
            h[o + 6],
            h[o + 7],
        ])
    };
    let minor = h[25];
    let header_size = u64::from(u16_at(94));
    let point_offset = u64::from(u32_at(96));
    let compressed = h[104] & 0xC0 != 0;
    let record_len = u64::from(u16_at(105));
    if !(227..=file_len).contains(&header_size) {
        return Err(bad(
            94,
            format!("a header size of 227 to {file_len} bytes (the file size)"),
            format!("{header_size}"),
        ));
    }
    if !(header_size..=file_len).contains(&point_offset) {
        return Err(bad(
            96,
            format!("an offset to point data of {header_size} (the header size) to {file_len} (the file size)"),
            format!("{point_offset}"),
        ));
    }
    // A scale of 0 puts every point on the offset; a NaN or infinite one, or offset, makes
    // every coordinate non-finite.
    for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
        let at = 131 + 8 * k;
        let scale = f64_at(at);
        if !(scale.is_finite() && scale != 0.0) {
            return Err(bad(
                at as u64,
                format!("a finite, non-zero {axis} scale factor"),
                crate::num(scale),
            ));
        }
        let at = 155 + 8 * k;
        let offset = f64_at(at);
        if !offset.is_finite() {
            return Err(bad(
                at as u64,
                format!("a finite {axis} offset"),
                crate::num(offset),
            ));
        }
    }
    if !compressed {
        let wide = read_at::<8>(file, 247).map_err(io)?;
        let points = header_points(&h, wide);
        let need = points.saturating_mul(record_len);
        let have = file_len - point_offset;
        if need > have {
            return Err(IoError::Truncated {
                path: path.to_path_buf(),
                offset: file_len,
                expected: format!(
                    "{points} point records of {record_len} bytes ({need} bytes) from byte \
                     offset {point_offset} (the header's point count)"
                ),
                found: format!("{have} bytes to the end of the file"),
            });
        }
    }

    // The las crate reads a 1.4 header's extended fields whatever its stated size.
    if minor >= 4 {
        if let Some(e) = read_at::<12>(file, 235).map_err(io)? {
            let mut pos = u64::from_le_bytes([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]]);
            let count = u32::from_le_bytes([e[8], e[9], e[10], e[11]]);
            for k in 0..count {
                let Some(len) = read_at::<8>(file, pos.saturating_add(20)).map_err(io)? else {
                    return Err(bad(
                        pos,
                        format!("extended vlr {k} of {count}"),
                        "end of file".to_string(),
                    ));
                };
                let len = u64::from_le_bytes(len);
                let end = pos.saturating_add(60).saturating_add(len);
                if end > file_len {
                    return Err(bad(
                        pos,
                        format!(
                            "extended vlr {k} of at most {} bytes",
                            file_len - pos.min(file_len)
                        ),
                        format!("a record length of {len} bytes"),
                    ));
                }
                pos = end;
            }
        }
    }

    if compressed {
        let Some(o) = read_at::<8>(file, point_offset).map_err(io)? else {
            return Ok(());
        };
        let mut table = i64::from_le_bytes(o);
        if table <= point_offset as i64 {
            // Not updated by the writer: LAZ then stores it in the last 8 bytes.
            let Some(o) = read_at::<8>(file, file_len.saturating_sub(8)).map_err(io)? else {
                return Ok(());
            };
            table = i64::from_le_bytes(o);
        }
        if table > point_offset as i64 && table as u64 > file_len.saturating_sub(8) {
            return Err(IoError::Truncated {
                path: path.to_path_buf(),
                offset: file_len,
                expected: format!(
                    "the laz chunk table at byte offset {table} (stated at byte offset \
                     {point_offset})"
                ),
                found: format!("a file of {file_len} bytes"),
            });
        }
        if table > point_offset as i64 {
            let table = table as u64;
            if let Some(c) = read_at::<4>(file, table.saturating_add(4)).map_err(io)? {
                // Every chunk holds at least one point, stored raw (a whole record) at the
                // chunk's start, between the point data's start and the table; the laz
                // crate allocates 16 bytes per chunk before reading the table.
                let chunks = u64::from(u32::from_le_bytes(c));
                let room = table.saturating_sub(point_offset.saturating_add(8));
                let most = room / record_len.max(1);
                if chunks > most {
                    return Err(bad(
                        table + 4,
                        format!(
                            "a laz chunk count of at most {most} (chunks of at least one \
                             {record_len}-byte point in the {room} bytes before the chunk table)"
                        ),
                        format!("{chunks}"),
                    ));
                }
                crate::guard::check_budget(
                    path,
                    format!("byte offset {}", table + 4),
                    "the laz chunk table",
                    chunks.saturating_mul(16),
                )?;
            }
        }
        let limit = if table > point_offset as i64 && (table as u64) <= file_len {
            table as u64
        } else {
            file_len
        };
        let vlrs = u32_at(100);
        let at = vlr_start(minor, header_size);
        if let Some((first, layers)) = laszip_layers(file, at, vlrs).map_err(io)? {
            precheck_layered(path, file, file_len, first, layers, point_offset, limit)?;
        }
    }
    Ok(())
}

/// Where the `las` crate reads the first VLR: after the version's own header (227, 235 or
/// 375 bytes), or after the stated header size where that is larger (the rest is padding)
/// — not at a smaller stated size (found by fuzzing: a 1.4 header stating 374 bytes hid
/// its laszip VLR from the checks below while the crate found and used it).
fn vlr_start(minor: u8, header_size: u64) -> u64 {
    let own = match minor {
        0..=2 => 227,
        3 => 235,
        _ => 375,
    };
    header_size.max(own)
}

/// Reads the laszip VLR: for the layered compressor (point formats 6–10), the raw first-point
/// size and the number of layers per chunk, from its item list (the `laz` crate goes by these
/// items, not by the header's point format); `None` for other compressors or no VLR.
fn laszip_layers<R: Read + Seek>(
    file: &mut R,
    header_size: u64,
    vlrs: u32,
) -> std::io::Result<Option<(usize, usize)>> {
    let mut pos = header_size;
    for _ in 0..vlrs.min(1024) {
        let Some(v) = read_at::<54>(file, pos)? else {
            return Ok(None);
        };
        let len = u64::from(u16::from_le_bytes([v[20], v[21]]));
        let record_id = u16::from_le_bytes([v[18], v[19]]);
        if v[2..16] == *b"laszip encoded" && record_id == 22204 {
            let Some(d) = read_at::<34>(file, pos + 54)? else {
                return Ok(None);
            };
            if u16::from_le_bytes([d[0], d[1]]) != 3 {
                return Ok(None); // not the layered-chunked compressor
            }
            let items = u16::from_le_bytes([d[32], d[33]]);
            let (mut first, mut layers) = (0usize, 0usize);
            for k in 0..u64::from(items) {
                let Some(it) = read_at::<6>(file, pos + 54 + 34 + 6 * k)? else {
                    return Ok(None);
                };
                let size = usize::from(u16::from_le_bytes([it[2], it[3]]));
                first += size;
                layers += match u16::from_le_bytes([it[0], it[1]]) {
                    10 => 9,
                    11 | 13 => 1,
                    12 => 2,
                    14 => size,
                    _ => return Ok(None),
                };
            }
            return Ok(Some((first, layers)));
        }
        pos += 54 + len;
    }
    Ok(None)
}

/// For the layered LAZ of point formats 6–10, walks the chunks (first point, point count,
/// one `u32` size per layer, then the layers) and checks that no layer size runs past the
/// end of the file: the `laz` crate allocates each claimed layer size before reading it
/// (found by fuzzing: an 883-byte file asked for 1.7 GB).
fn precheck_layered<R: Read + Seek>(
    path: &Path,
    file: &mut R,
    file_len: u64,
    record_len: usize,
    layers: usize,
    point_offset: u64,
    limit: u64,
) -> Result<(), IoError> {
    let mut sizes = vec![0u8; 4 * layers];
    let mut pos = point_offset.saturating_add(8);
    let mut chunk = 0u64;
    while pos < limit {
        let at = pos.saturating_add(record_len as u64 + 4);
        file.seek(SeekFrom::Start(at))
            .map_err(|e| IoError::io(path, e))?;
        let mut got = 0;
        while got < sizes.len() {
            match file.read(&mut sizes[got..]) {
                Ok(0) => return Ok(()), // short: the laz crate reports it
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(IoError::io(path, e)),
            }
        }
        let total: u64 = sizes
            .chunks_exact(4)
            .map(|b| u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
            .sum();
        let data = at + sizes.len() as u64;
        if data.saturating_add(total) > file_len {
            return Err(IoError::LasHeader {
                path: path.to_path_buf(),
                offset: at,
                expected: format!(
                    "laz chunk {chunk} layer sizes within the {} bytes left in the file",
                    file_len.saturating_sub(data)
                ),
                found: format!("{total} bytes of layers"),
            });
        }
        pos = data + total;
        chunk += 1;
    }
    Ok(())
}

/// Writes points as LAS 1.2, point format 0, or LAZ if the extension is `laz`
/// (case-insensitive).
///
/// Coordinates (metres) are stored with scale 0.001 m and an offset equal to the floor of the
/// minimum corner (so any extent up to ~2,000 km fits). An empty slice writes a valid file with
/// zero points and offset 0.
///
/// Errors: [`IoError::NonFinite`] for NaN/∞ input and [`IoError::LasRange`] for points more
/// than 2,147,483.647 m from the offset (nothing is written then), [`IoError::Las`] if writing
/// fails.
pub fn write_las(path: &Path, xyz: &[[f64; 3]]) -> Result<(), IoError> {
    let mut builder = Builder::from((1, 2));
    builder.point_format = PointFormat::new(0).map_err(|e| las_err(path, e))?;
    write_points(path, xyz, builder, |_, p| {
        Ok(Point {
            x: p[0],
            y: p[1],
            z: p[2],
            ..Default::default()
        })
    })
}

/// Shared LAS/LAZ writing: validates, sets scale/offset, writes `make(i, p)` per point.
fn write_points(
    path: &Path,
    xyz: &[[f64; 3]],
    mut builder: Builder,
    make: impl Fn(usize, &[f64; 3]) -> las::Result<Point>,
) -> Result<(), IoError> {
    let mut min = [f64::INFINITY; 3];
    for (i, p) in xyz.iter().enumerate() {
        check_finite(path, i as u64, p)?;
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
        }
    }
    let offset = |k: usize| {
        if xyz.is_empty() {
            0.0
        } else {
            min[k].floor()
        }
    };
    builder.generating_software = "cutmap-io".to_string();
    builder.transforms = Vector {
        x: Transform {
            scale: LAS_SCALE,
            offset: offset(0),
        },
        y: Transform {
            scale: LAS_SCALE,
            offset: offset(1),
        },
        z: Transform {
            scale: LAS_SCALE,
            offset: offset(2),
        },
    };
    // Pre-validate so the `las` writer cannot fail on our data: its `Drop` panics when the final
    // close fails (e.g. a coordinate that does not fit in i32 at 0.001 m).
    if u32::try_from(xyz.len()).is_err() {
        return Err(las_err(
            path,
            las::Error::Io(std::io::Error::other(format!(
                "las 1.2 holds at most {} points, found {}",
                u32::MAX,
                xyz.len()
            ))),
        ));
    }
    let offsets = [offset(0), offset(1), offset(2)];
    for (i, p) in xyz.iter().enumerate() {
        for (k, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            let n = ((p[k] - offsets[k]) / LAS_SCALE).round();
            if n > f64::from(i32::MAX) || n < f64::from(i32::MIN) {
                return Err(IoError::LasRange {
                    path: path.to_path_buf(),
                    vertex: i as u64,
                    axis,
                    value: p[k],
                    offset: offsets[k],
                });
            }
        }
    }
    let header = builder.into_header().map_err(|e| las_err(path, e))?;
    // `from_path` picks LAZ compression from a `.laz` extension.
    let mut writer = Writer::from_path(path, header).map_err(|e| las_err(path, e))?;
    let mut result = Ok(());
    for (i, p) in xyz.iter().enumerate() {
        result = make(i, p).and_then(|pt| writer.write_point(pt));
        if result.is_err() {
            break;
        }
    }
    let result = result.and_then(|()| writer.close());
    if let Err(e) = result {
        // Retry the close once; if it still fails, leak the writer rather than let its `Drop`
        // panic (only reachable on an I/O failure such as a full disk).
        if writer.close().is_err() {
            std::mem::forget(writer);
        }
        return Err(las_err(path, e));
    }
    Ok(())
}

/// ASPRS classification code of cutmap class 0 (within tolerance) in LAS files written by
/// [`write_classified_las`]: codes 64–255 are "user definable" in LAS 1.4, so cutmap's
/// classes never collide with the standard ground/vegetation/building codes.
///
/// Mapping: class 0 within → 64, 1 under → 65, 2 over → 66, 3 not yet excavated → 67; any
/// other class → 1 (ASPRS "unclassified").
pub const LAS_CLASS_BASE: u8 = 64;

/// ASPRS code for a cutmap class (see [`LAS_CLASS_BASE`]).
fn las_class(class: u8) -> u8 {
    if class <= 3 {
        LAS_CLASS_BASE + class
    } else {
        1
    }
}

/// The LAS 1.4 "extra bytes" VLR (LASF_Spec, record 4) describing one float32 field `delta`.
fn delta_extra_bytes_vlr() -> Vlr {
    let mut d = vec![0u8; 192];
    d[2] = 9; // data type 9 = float (4 bytes)
    d[3] = 0; // options: no no_data/min/max/scale/offset
    d[4..9].copy_from_slice(b"delta");
    let desc = b"signed deviation from design, m";
    d[160..160 + desc.len()].copy_from_slice(desc);
    Vlr {
        user_id: "LASF_Spec".to_string(),
        record_id: 4,
        description: "cutmap extra bytes".to_string(),
        data: d,
    }
}

/// Writes classified points as LAS 1.4, point format 6 (LAZ if the extension is `laz`), with
/// the class as ASPRS classification (user-definable codes: within 64, under 65, over 66, not
/// yet excavated 67, other classes 1 = unclassified; see [`LAS_CLASS_BASE`]) and δ (metres)
/// as a float32 extra-bytes field named `delta` (described by an extra-bytes VLR, so PDAL,
/// laspy and CloudCompare show it by name).
///
/// Coordinates: scale 0.001 m, offset = floor of the minimum corner, as [`write_las`].
///
/// Errors: [`IoError::LengthMismatch`] if `class`/`delta` are not one per point,
/// [`IoError::NonFinite`], [`IoError::LasRange`] (nothing written then), [`IoError::Las`].
pub fn write_classified_las(
    path: &Path,
    xyz: &[[f64; 3]],
    class: &[u8],
    delta: &[f32],
) -> Result<(), IoError> {
    check_len(path, "class", xyz.len(), class.len())?;
    check_len(path, "delta", xyz.len(), delta.len())?;
    let mut format = PointFormat::new(6).map_err(|e| las_err(path, e))?;
    format.extra_bytes = 4;
    let mut builder = Builder::from((1, 4));
    builder.point_format = format;
    builder.vlrs.push(delta_extra_bytes_vlr());
    write_points(path, xyz, builder, |i, p| {
        Ok(Point {
            x: p[0],
            y: p[1],
            z: p[2],
            return_number: 1,
            number_of_returns: 1,
            classification: Classification::new(las_class(class[i]))?,
            gps_time: Some(0.0),
            extra_bytes: delta[i].to_le_bytes().to_vec(),
            ..Default::default()
        })
    })
}

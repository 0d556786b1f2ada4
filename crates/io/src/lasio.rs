//! LAS / LAZ through the `las` crate.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use las::point::Format as PointFormat;
use las::{Builder, Point, PointDataBuilder, Reader, Transform, Vector, Writer};

use crate::{check_finite, IoError, PointTable};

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
    let mut file = File::open(path).map_err(|e| IoError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| IoError::io(path, e))?.len();
    if file_len == 0 {
        return Err(IoError::empty(path));
    }
    precheck(path, &mut file, file_len)?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| IoError::io(path, e))?;
    // The LAZ decoder asserts on some corrupt streams (found by the corruption proptest); turn
    // such a panic into an error. This relies on `panic = "unwind"` (the default profile).
    match catch_unwind(AssertUnwindSafe(|| decode(path, file, file_len))) {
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

fn decode(path: &Path, file: File, file_len: u64) -> Result<PointTable, IoError> {
    let mut reader = Reader::new(BufReader::new(file)).map_err(|e| las_err(path, e))?;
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
    let cap = usize::try_from(cap).unwrap_or(0);
    let mut xyz = Vec::with_capacity(cap);
    let mut intensity = Vec::with_capacity(cap);
    let mut pd = PointDataBuilder::new().for_header(header).build();
    let chunk = (CHUNK_BYTES / record_len).max(1);
    loop {
        let n = reader
            .fill_points(chunk, &mut pd)
            .map_err(|e| las_err(path, e))?;
        if n == 0 {
            break;
        }
        for ((x, y), z) in pd.x().zip(pd.y()).zip(pd.z()) {
            let p = [x, y, z];
            check_finite(path, xyz.len() as u64, &p)?;
            xyz.push(p);
        }
        intensity.extend(pd.intensity().map(f32::from));
    }
    if xyz.is_empty() {
        return Err(IoError::empty(path));
    }
    Ok(PointTable {
        xyz,
        intensity: Some(intensity),
    })
}

fn read_at<const N: usize>(file: &mut File, offset: u64) -> std::io::Result<Option<[u8; N]>> {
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
fn precheck(path: &Path, file: &mut File, file_len: u64) -> Result<(), IoError> {
    let bad = |offset: u64, expected: String, found: String| IoError::LasHeader {
        path: path.to_path_buf(),
        offset,
        expected,
        found,
    };
    let io = |e| IoError::io(path, e);
    let Some(h) = read_at::<227>(file, 0).map_err(io)? else {
        return Ok(()); // too short: the las crate reports it
    };
    if &h[..4] != b"LASF" {
        return Ok(());
    }
    let u16_at = |o: usize| u16::from_le_bytes([h[o], h[o + 1]]);
    let u32_at = |o: usize| u32::from_le_bytes([h[o], h[o + 1], h[o + 2], h[o + 3]]);
    let minor = h[25];
    let header_size = u64::from(u16_at(94));
    let point_offset = u64::from(u32_at(96));
    let compressed = h[104] & 0xC0 != 0;

    if minor >= 4 && header_size >= 375 {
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
        if table > point_offset as i64 {
            let table = table as u64;
            if let Some(c) = read_at::<4>(file, table.saturating_add(4)).map_err(io)? {
                let chunks = u64::from(u32::from_le_bytes(c));
                if chunks > file_len {
                    return Err(bad(
                        table + 4,
                        format!("a laz chunk count of at most {file_len} (the file size)"),
                        format!("{chunks}"),
                    ));
                }
            }
        }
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
    let mut builder = Builder::from((1, 2));
    builder.point_format = PointFormat::new(0).map_err(|e| las_err(path, e))?;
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
    for p in xyz {
        result = writer.write_point(Point {
            x: p[0],
            y: p[1],
            z: p[2],
            ..Default::default()
        });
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

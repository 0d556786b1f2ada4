//! `sensor_msgs/msg/PointCloud2`: decoding any layout a driver sends (x, y, z of any
//! PointField datatype, extra fields, padded points and rows, big- or little-endian point
//! data, organised clouds with NaN "no return" points) and encoding the plain layout cutmap
//! publishes (height 1, float32 x, y, z and optionally intensity).
//!
//! The message (after `std_msgs/Header header`):
//! `uint32 height, uint32 width, PointField[] fields, bool is_bigendian, uint32 point_step,
//! uint32 row_step, uint8[] data, bool is_dense`, each PointField being
//! `string name, uint32 offset, uint8 datatype, uint32 count`.
//!
//! [`CloudLayout`] is the parsed message with its point data borrowed; it checks that every
//! point the header announces lies inside the data before anything is allocated for it, so
//! the MCAP reader streams points from it without a copy.

use super::cdr::{CdrReader, CdrWriter, DecodeError};
use super::header::{read_header, write_header, Stamp};

/// A decoded sensor_msgs/msg/PointCloud2: finite points only.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud2 {
    /// The header's stamp (acquisition time of the scan).
    pub stamp: Stamp,
    /// The header's frame id: the frame the points are in.
    pub frame_id: String,
    /// Rows (1 for an unorganised cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Points whose x, y and z are finite, in row-major order, metres, in frame_id.
    pub xyz: Vec<[f64; 3]>,
    /// The `intensity` field when present (any datatype, as f32), one per xyz entry.
    pub intensity: Option<Vec<f32>>,
    /// Points skipped because a coordinate is NaN (no return in an organised cloud).
    pub nan_points: u64,
    /// Points skipped because a coordinate is ±inf.
    pub infinite_points: u64,
}

/// One PointField the decoder uses: where it sits in a point, and its datatype.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Field {
    offset: usize,
    datatype: u8,
}

impl Field {
    /// Bytes of one element: INT8/UINT8 1, INT16/UINT16 2, INT32/UINT32/FLOAT32 4, FLOAT64 8.
    fn size(self) -> usize {
        match self.datatype {
            1 | 2 => 1,
            3 | 4 => 2,
            5..=7 => 4,
            _ => 8,
        }
    }

    /// The field's value in one point record (`rec` is checked to hold it at parse time).
    fn value(self, rec: &[u8], big: bool) -> f64 {
        let mut a = [0u8; 8];
        let n = self.size();
        if let Some(b) = rec.get(self.offset..self.offset + n) {
            a[..n].copy_from_slice(b);
        } else {
            return f64::NAN;
        }
        if big {
            a[..n].reverse();
        }
        match self.datatype {
            1 => f64::from(a[0] as i8),
            2 => f64::from(a[0]),
            3 => f64::from(i16::from_le_bytes([a[0], a[1]])),
            4 => f64::from(u16::from_le_bytes([a[0], a[1]])),
            5 => f64::from(i32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            6 => f64::from(u32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            7 => f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            _ => f64::from_le_bytes(a),
        }
    }
}

/// A parsed PointCloud2 whose point data is borrowed from the message. Every point of
/// `height` × `width` is checked to lie inside `data`.
#[derive(Debug, Clone)]
pub(crate) struct CloudLayout<'a> {
    pub(crate) stamp: Stamp,
    pub(crate) frame_id: String,
    pub(crate) height: u32,
    pub(crate) width: u32,
    big: bool,
    point_step: usize,
    row_step: usize,
    data: &'a [u8],
    xyz: [Field; 3],
    intensity: Option<Field>,
}

/// Bytes of a PointField at least: name (length + NUL), offset, datatype, count.
const MIN_FIELD_BYTES: usize = 4 + 1 + 4 + 1 + 4;

impl<'a> CloudLayout<'a> {
    /// Parses a CDR-encoded PointCloud2; see [`decode_point_cloud2`] for what is accepted.
    pub(crate) fn parse(bytes: &'a [u8], max_points: u64) -> Result<Self, DecodeError> {
        let mut r = CdrReader::new(bytes)?;
        let (stamp, frame_id) = read_header(&mut r)?;
        let height = r.u32("height")?;
        let at_width = r.offset();
        let width = r.u32("width")?;
        let points = u64::from(height) * u64::from(width);
        if points > max_points {
            return Err(DecodeError::new(
                at_width,
                "width",
                format!("height × width of at most {max_points} points (the limit given)"),
                format!("{height} × {width} = {points} points"),
            ));
        }
        let nfields = r.seq_len("fields", MIN_FIELD_BYTES)?;
        let mut xyz = [None; 3];
        let mut intensity = None;
        for i in 0..nfields {
            let name = r.string(&format!("fields[{i}].name"))?;
            let offset = r.u32(&format!("fields[{i}].offset"))? as usize;
            let at = r.offset();
            let datatype = r.u8(&format!("fields[{i}].datatype"))?;
            let count = r.u32(&format!("fields[{i}].count"))?;
            if !(1..=8).contains(&datatype) {
                return Err(DecodeError::new(
                    at,
                    format!("fields[{i}].datatype"),
                    format!("a PointField datatype 1..8 (INT8..FLOAT64) for {name:?}"),
                    datatype.to_string(),
                ));
            }
            let f = Some(Field { offset, datatype });
            match name.as_str() {
                "x" if count >= 1 => xyz[0] = f,
                "y" if count >= 1 => xyz[1] = f,
                "z" if count >= 1 => xyz[2] = f,
                "intensity" if count >= 1 => intensity = f,
                _ => {}
            }
        }
        let big = r.u8("is_bigendian")? != 0;
        let at_step = r.offset();
        let point_step = r.u32("point_step")? as usize;
        let at_row = r.offset();
        let row_step = r.u32("row_step")? as usize;
        let at_data = r.offset();
        let data = r.bytes("data")?;
        let [Some(x), Some(y), Some(z)] = xyz else {
            let missing: Vec<&str> = ["x", "y", "z"]
                .iter()
                .zip(xyz.iter())
                .filter(|(_, f)| f.is_none())
                .map(|(n, _)| *n)
                .collect();
            return Err(DecodeError::new(
                at_step,
                "fields",
                "fields x, y and z with count >= 1",
                format!("none for {}", missing.join(", ")),
            ));
        };
        let cloud = CloudLayout {
            stamp,
            frame_id,
            height,
            width,
            big,
            point_step,
            row_step,
            data,
            xyz: [x, y, z],
            intensity,
        };
        for f in cloud.xyz.iter().chain(cloud.intensity.iter()) {
            if f.offset.saturating_add(f.size()) > point_step {
                return Err(DecodeError::new(
                    at_step,
                    "point_step",
                    format!(
                        "a point_step holding the field at offset {} of {} bytes",
                        f.offset,
                        f.size()
                    ),
                    format!("point_step {point_step}"),
                ));
            }
        }
        if points > 0 {
            let (h, w) = (height as usize, width as usize);
            let row = w.saturating_mul(point_step);
            if h > 1 && row_step < row {
                return Err(DecodeError::new(
                    at_row,
                    "row_step",
                    format!("a row_step of at least width × point_step = {row} bytes"),
                    format!("row_step {row_step}"),
                ));
            }
            let need = (h - 1)
                .checked_mul(row_step)
                .and_then(|r| r.checked_add(row));
            if need.is_none_or(|need| need > data.len()) {
                return Err(DecodeError::new(
                    at_data,
                    "data",
                    format!(
                        "{h} rows of {w} points (row_step {row_step}, point_step \
                         {point_step}): {} bytes",
                        need.map_or("more than 2^64".to_string(), |n| n.to_string())
                    ),
                    format!("{} data bytes", data.len()),
                ));
            }
        }
        Ok(cloud)
    }

    /// Whether the cloud has an `intensity` field.
    pub(crate) fn has_intensity(&self) -> bool {
        self.intensity.is_some()
    }

    /// Number of points the header announces (height × width).
    pub(crate) fn points(&self) -> u64 {
        u64::from(self.height) * u64::from(self.width)
    }

    /// Calls `f` with every point in row-major order, as stored: NaN and ±inf included.
    pub(crate) fn try_for_each<E>(
        &self,
        mut f: impl FnMut([f64; 3], Option<f32>) -> Result<(), E>,
    ) -> Result<(), E> {
        for r in 0..self.height as usize {
            for c in 0..self.width as usize {
                let o = r * self.row_step + c * self.point_step;
                let rec = &self.data[o..o + self.point_step];
                let p = self.xyz.map(|fl| fl.value(rec, self.big));
                let i = self.intensity.map(|fl| fl.value(rec, self.big) as f32);
                f(p, i)?;
            }
        }
        Ok(())
    }
}

/// Decodes a CDR-encoded PointCloud2 (with its 4-byte encapsulation header). x, y, z:
/// any PointField datatype 1..8 (int8…float64), count >= 1; extra fields ignored; padded
/// points (point_step > fields) and padded rows (row_step > width*point_step); big or
/// little endian point data (is_bigendian) independent of the CDR endianness; height>1
/// organised. `max_points` bounds what a header may make us allocate (error if width*height
/// exceeds it or exceeds what the data length holds).
///
/// Points with a NaN coordinate are counted in `nan_points`, others with an infinite one in
/// `infinite_points`; neither is returned.
pub fn decode_point_cloud2(bytes: &[u8], max_points: u64) -> Result<PointCloud2, DecodeError> {
    let c = CloudLayout::parse(bytes, max_points)?;
    let reserve = c.points().min(1 << 22) as usize;
    let mut xyz = Vec::with_capacity(reserve);
    let mut intensity = c.has_intensity().then(|| Vec::with_capacity(reserve));
    let (mut nan_points, mut infinite_points) = (0u64, 0u64);
    c.try_for_each(|p, i| {
        if p.iter().any(|v| v.is_nan()) {
            nan_points += 1;
        } else if p.iter().any(|v| v.is_infinite()) {
            infinite_points += 1;
        } else {
            xyz.push(p);
            if let (Some(out), Some(i)) = (intensity.as_mut(), i) {
                out.push(i);
            }
        }
        Ok::<(), DecodeError>(())
    })?;
    Ok(PointCloud2 {
        stamp: c.stamp,
        frame_id: c.frame_id,
        height: c.height,
        width: c.width,
        xyz,
        intensity,
        nan_points,
        infinite_points,
    })
}

/// PointField datatype FLOAT32.
const FLOAT32: u8 = 7;

/// Encodes an unorganised (height 1) little-endian cloud, fields x,y,z float32
/// (point_step 12, or 16 with an intensity float32 field), XCDR1 little endian.
///
/// `is_dense` is true when every coordinate is finite. With an `intensity` shorter than
/// `xyz` the missing values are written as NaN; extra values are ignored.
pub fn encode_point_cloud2(
    stamp: Stamp,
    frame_id: &str,
    xyz: &[[f32; 3]],
    intensity: Option<&[f32]>,
) -> Vec<u8> {
    let point_step: usize = if intensity.is_some() { 16 } else { 12 };
    let n = xyz.len();
    let mut w = CdrWriter::with_capacity(128 + frame_id.len() + n * point_step);
    write_header(&mut w, stamp, frame_id);
    w.u32(1);
    w.seq_len(n);
    let names: &[&str] = if intensity.is_some() {
        &["x", "y", "z", "intensity"]
    } else {
        &["x", "y", "z"]
    };
    w.seq_len(names.len());
    for (k, name) in names.iter().enumerate() {
        w.string(name);
        w.u32(4 * k as u32);
        w.u8(FLOAT32);
        w.u32(1);
    }
    w.bool(false);
    w.u32(point_step as u32);
    let row_step = n * point_step;
    w.u32(u32::try_from(row_step).unwrap_or(u32::MAX));
    w.seq_len(row_step);
    for (k, p) in xyz.iter().enumerate() {
        for v in p {
            w.raw(&v.to_le_bytes());
        }
        if let Some(i) = intensity {
            let v = i.get(k).copied().unwrap_or(f32::NAN);
            w.raw(&v.to_le_bytes());
        }
    }
    w.bool(xyz.iter().all(|p| p.iter().all(|v| v.is_finite())));
    w.finish()
}

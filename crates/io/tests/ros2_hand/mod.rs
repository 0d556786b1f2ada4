//! A tiny CDR encoder written for the tests from the OMG CDR rules and the ROS 2 .msg files,
//! independent of `cutmap_io::ros2::CdrWriter`: any byte order, XCDR1 (align to 8) or
//! plain XCDR2 (align to 4), alignment counted from the end of the encapsulation header.
#![allow(dead_code)]

/// Encapsulation `00 00`: CDR big endian.
pub const CDR_BE: [u8; 2] = [0, 0];
/// Encapsulation `00 01`: CDR little endian.
pub const CDR_LE: [u8; 2] = [0, 1];
/// Encapsulation `00 06`: plain CDR2 big endian.
pub const CDR2_BE: [u8; 2] = [0, 6];
/// Encapsulation `00 07`: plain CDR2 little endian.
pub const CDR2_LE: [u8; 2] = [0, 7];

pub struct Hand {
    pub b: Vec<u8>,
    big: bool,
    max_align: usize,
}

impl Hand {
    pub fn new(encapsulation: [u8; 2]) -> Self {
        let big = encapsulation[1].is_multiple_of(2);
        let max_align = if encapsulation[1] >= 6 { 4 } else { 8 };
        Hand {
            b: vec![encapsulation[0], encapsulation[1], 0, 0],
            big,
            max_align,
        }
    }

    fn pad_to(&mut self, size: usize) {
        let a = size.min(self.max_align);
        while !(self.b.len() - 4).is_multiple_of(a) {
            self.b.push(0);
        }
    }

    fn put(&mut self, mut le_bytes: Vec<u8>) {
        self.pad_to(le_bytes.len());
        if self.big {
            le_bytes.reverse();
        }
        self.b.extend(le_bytes);
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.b.push(v);
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.put(v.to_le_bytes().to_vec());
        self
    }
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.put(v.to_le_bytes().to_vec());
        self
    }
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.put(v.to_le_bytes().to_vec());
        self
    }
    /// A CDR string: length with the NUL, bytes, NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.b.extend_from_slice(s.as_bytes());
        self.b.push(0);
        self
    }
    /// A uint8[] sequence.
    pub fn bytes(&mut self, d: &[u8]) -> &mut Self {
        self.u32(d.len() as u32);
        self.b.extend_from_slice(d);
        self
    }
    /// std_msgs/Header.
    pub fn header(&mut self, sec: i32, nanosec: u32, frame: &str) -> &mut Self {
        self.i32(sec).u32(nanosec).string(frame)
    }
}

/// One sensor_msgs/PointField: name, offset, datatype (1 int8 … 8 float64), count.
#[derive(Clone)]
pub struct PF(pub &'static str, pub u32, pub u8, pub u32);

/// Writes `v` as PointField datatype `dt` at `at` in `rec`, big endian if `big`.
pub fn put_value(rec: &mut [u8], at: usize, dt: u8, v: f64, big: bool) {
    let mut b: Vec<u8> = match dt {
        1 => vec![v as i8 as u8],
        2 => vec![v as u8],
        3 => (v as i16).to_le_bytes().to_vec(),
        4 => (v as u16).to_le_bytes().to_vec(),
        5 => (v as i32).to_le_bytes().to_vec(),
        6 => (v as u32).to_le_bytes().to_vec(),
        7 => (v as f32).to_le_bytes().to_vec(),
        8 => v.to_le_bytes().to_vec(),
        _ => panic!("datatype {dt}"),
    };
    if big {
        b.reverse();
    }
    rec[at..at + b.len()].copy_from_slice(&b);
}

/// A whole sensor_msgs/PointCloud2 message.
#[allow(clippy::too_many_arguments)]
pub fn pointcloud2(
    enc: [u8; 2],
    stamp: (i32, u32),
    frame: &str,
    height: u32,
    width: u32,
    fields: &[PF],
    is_bigendian: bool,
    point_step: u32,
    row_step: u32,
    data: &[u8],
) -> Vec<u8> {
    let mut h = Hand::new(enc);
    h.header(stamp.0, stamp.1, frame).u32(height).u32(width);
    h.u32(fields.len() as u32);
    for f in fields {
        h.string(f.0).u32(f.1).u8(f.2).u32(f.3);
    }
    h.u8(u8::from(is_bigendian))
        .u32(point_step)
        .u32(row_step)
        .bytes(data)
        .u8(1);
    h.b
}

/// Point data of `rows` × `cols` points: each point's `values[k]` written as `fields[k]`,
/// `point_step` bytes a point, `row_step` bytes a row (padding zero).
pub fn point_data(
    points: &[Vec<f64>],
    cols: usize,
    fields: &[PF],
    point_step: usize,
    row_step: usize,
    big: bool,
) -> Vec<u8> {
    let rows = points.len().div_ceil(cols.max(1));
    let mut d = vec![0u8; rows * row_step];
    for (i, p) in points.iter().enumerate() {
        let o = (i / cols) * row_step + (i % cols) * point_step;
        for (f, v) in fields.iter().zip(p) {
            put_value(&mut d[o..o + point_step], f.1 as usize, f.2, *v, big);
        }
    }
    d
}

//! Writers of test files in formats cutmap-io reads, made with third-party writers (e57,
//! mcap) or by hand (PCD, PointCloud2 CDR).
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

/// A small deterministic cloud.
pub fn cloud(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            [t * 0.25 - 3.0, (t * 0.37).sin() * 2.0, 1.5 - t * 0.125]
        })
        .collect()
}

/// Writes an E57 file with one Cartesian point cloud (double x/y/z, integer intensity) using
/// the `e57` crate's writer.
pub fn write_e57(path: &Path, pts: &[[f64; 3]], intensity: &[i64]) {
    use e57::{E57Writer, Record, RecordDataType, RecordName, RecordValue};
    let mut w = E57Writer::from_file(path, "cutmap-test-file").unwrap();
    let proto = vec![
        Record {
            name: RecordName::CartesianX,
            data_type: RecordDataType::Double {
                min: None,
                max: None,
            },
        },
        Record {
            name: RecordName::CartesianY,
            data_type: RecordDataType::Double {
                min: None,
                max: None,
            },
        },
        Record {
            name: RecordName::CartesianZ,
            data_type: RecordDataType::Double {
                min: None,
                max: None,
            },
        },
        Record {
            name: RecordName::Intensity,
            data_type: RecordDataType::Integer { min: 0, max: 65535 },
        },
    ];
    let mut pc = w.add_pointcloud("cutmap-test-cloud", proto).unwrap();
    for (p, &i) in pts.iter().zip(intensity) {
        pc.add_point(vec![
            RecordValue::Double(p[0]),
            RecordValue::Double(p[1]),
            RecordValue::Double(p[2]),
            RecordValue::Integer(i),
        ])
        .unwrap();
    }
    pc.finalize().unwrap();
    w.finalize().unwrap();
}

/// CDR serializer (little-endian, XCDR1), alignment relative to the encapsulation header.
pub struct Cdr(pub Vec<u8>);

impl Cdr {
    pub fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend(v.to_le_bytes());
    }
    pub fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend(s.as_bytes());
        self.0.push(0);
    }
}

/// A `sensor_msgs/msg/PointCloud2` in CDR: float32 x, y, z, intensity (16-byte points),
/// height 1.
pub fn pointcloud2(frame: &str, pts: &[[f32; 3]], intensity: &[f32]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.u32(1_700_000_000); // stamp.sec
    c.u32(5); // stamp.nanosec
    c.string(frame);
    c.u32(1); // height
    c.u32(pts.len() as u32); // width
    c.u32(4);
    for (k, name) in ["x", "y", "z", "intensity"].iter().enumerate() {
        c.string(name);
        c.u32(4 * k as u32);
        c.u8(7); // FLOAT32
        c.u32(1);
    }
    c.u8(0); // is_bigendian
    c.u32(16); // point_step
    c.u32(16 * pts.len() as u32); // row_step
    c.u32(16 * pts.len() as u32);
    for (p, i) in pts.iter().zip(intensity) {
        for v in [p[0], p[1], p[2], *i] {
            c.0.extend(v.to_le_bytes());
        }
    }
    c.u8(1); // is_dense
    c.0
}

/// Writes an MCAP bag (zstd chunks, the mcap crate's default) with one PointCloud2 message per
/// scan on `/points`, plus one message on an unrelated schema that readers must skip.
pub fn write_mcap(path: &Path, scans: &[Vec<u8>]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(f).unwrap();
    let schema = w
        .add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"# PointCloud2")
        .unwrap();
    let ch = w
        .add_channel(schema, "/points", "cdr", &BTreeMap::new())
        .unwrap();
    let other = w
        .add_schema("std_msgs/msg/String", "ros2msg", b"string data")
        .unwrap();
    let och = w
        .add_channel(other, "/chatter", "cdr", &BTreeMap::new())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: och,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        },
        &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0],
    )
    .unwrap();
    for (k, data) in scans.iter().enumerate() {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: 1000 + k as u64,
                publish_time: 1000 + k as u64,
            },
            data,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

/// A PCD header for float x y z intensity.
pub fn pcd_header(n: usize, data: &str) -> String {
    format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\n\
         SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\n\
         VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    )
}

/// Row-major float x y z intensity records.
pub fn pcd_records(pts: &[[f32; 4]]) -> Vec<u8> {
    pts.iter()
        .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

/// A binary_compressed PCD body: sizes + LZF of the column-major data.
pub fn pcd_compressed_body(pts: &[[f32; 4]]) -> Vec<u8> {
    let mut soa = Vec::new();
    for k in 0..4 {
        for p in pts {
            soa.extend(p[k].to_le_bytes());
        }
    }
    let comp = lzf::compress(&soa).unwrap_or_else(|_| lzf_literal(&soa));
    let mut b = Vec::new();
    b.extend((comp.len() as u32).to_le_bytes());
    b.extend((soa.len() as u32).to_le_bytes());
    b.extend(comp);
    b
}

/// LZF stream of literal runs only (valid, uncompressed).
pub fn lzf_literal(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    for run in data.chunks(32) {
        out.push(run.len() as u8 - 1);
        out.extend(run);
    }
    out
}

//! Chunked (streamed) reads give the same points as whole reads, with bounded chunks.

mod common;

use std::cell::Cell;

use common::gen::{pcd_header, pcd_records};
use common::{file, tmp};
use cutmap_io::{
    point_count_hint, read_points, read_points_chunked, read_points_chunked_with_progress,
    write_las, write_points_ply, IoError, PointTable,
};

fn big(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            [t * 1e-3, (t * 7.0e-4).sin() * 3.0, 100.0 - t * 2e-6]
        })
        .collect()
}

/// Reads `path` in chunks of `chunk`; checks each chunk's length and capacity.
fn chunked(path: &std::path::Path, chunk: usize) -> (Vec<[f64; 3]>, usize) {
    let mut all = Vec::new();
    let mut chunks = 0;
    let n = read_points_chunked(path, chunk, &mut |t: PointTable| {
        assert!(
            t.len() <= chunk && t.xyz.capacity() <= chunk,
            "chunk of {}",
            t.len()
        );
        if let Some(i) = &t.intensity {
            assert_eq!(i.len(), t.len());
        }
        chunks += 1;
        all.extend_from_slice(&t.xyz);
        Ok(())
    })
    .unwrap();
    assert_eq!(n as usize, all.len());
    (all, chunks)
}

#[test]
fn two_million_point_binary_ply_in_100k_chunks() {
    let pts = big(2_000_000);
    let p = tmp("big.ply");
    write_points_ply(&p, &pts).unwrap();
    drop(pts);
    assert_eq!(point_count_hint(&p).unwrap(), Some(2_000_000));
    let whole = read_points(&p).unwrap();
    let progress = Cell::new(0u64);
    let calls = Cell::new(0u32);
    let mut all = Vec::with_capacity(whole.len());
    let mut peak = 0;
    let n = read_points_chunked_with_progress(
        &p,
        100_000,
        &mut |t| {
            peak = peak.max(t.xyz.capacity());
            all.extend_from_slice(&t.xyz);
            Ok(())
        },
        &|so_far| {
            assert!(so_far > progress.get());
            progress.set(so_far);
            calls.set(calls.get() + 1);
        },
    )
    .unwrap();
    assert_eq!(n, 2_000_000);
    assert_eq!(progress.get(), 2_000_000);
    assert_eq!(calls.get(), 20);
    assert!(peak <= 100_000, "peak chunk capacity {peak}");
    assert!(all == whole.xyz);
}

#[test]
fn every_streamed_format_matches_its_whole_read() {
    let pts = big(25_000);
    // PLY binary, PLY ascii, XYZ, PCD ascii and binary, LAS, LAZ.
    let mut files = Vec::new();
    let p = tmp("s.ply");
    write_points_ply(&p, &pts).unwrap();
    files.push(p);
    let mut a = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\n\
         property double z\nend_header\n",
        pts.len()
    );
    let mut x = String::new();
    let mut pa = pcd_header(pts.len(), "ascii");
    let mut rec = Vec::new();
    for q in &pts {
        a.push_str(&format!("{} {} {}\n", q[0], q[1], q[2]));
        x.push_str(&format!("{} {} {}\n", q[0], q[1], q[2]));
        let f = [q[0] as f32, q[1] as f32, q[2] as f32, 1.0];
        pa.push_str(&format!("{} {} {} {}\n", f[0], f[1], f[2], f[3]));
        rec.push(f);
    }
    files.push(file("s_ascii.ply", a.as_bytes()));
    files.push(file("s.xyz", x.as_bytes()));
    files.push(file("s_ascii.pcd", pa.as_bytes()));
    let mut pb = pcd_header(pts.len(), "binary").into_bytes();
    pb.extend(pcd_records(&rec));
    files.push(file("s_bin.pcd", &pb));
    for ext in ["las", "laz"] {
        let p = tmp(&format!("s.{ext}"));
        write_las(&p, &pts).unwrap();
        files.push(p);
    }
    for p in &files {
        let whole = read_points(p).unwrap();
        let (all, chunks) = chunked(p, 4_000);
        assert_eq!(all, whole.xyz, "{}", p.display());
        assert_eq!(chunks, 7, "{}", p.display());
    }
}

#[test]
fn callback_error_stops_the_read_and_is_returned() {
    let p = tmp("stop.ply");
    write_points_ply(&p, &big(1000)).unwrap();
    let mut seen = 0;
    let e = read_points_chunked(&p, 100, &mut |t| {
        seen += t.len();
        if seen >= 300 {
            return Err(IoError::Empty {
                path: "stop-here".into(),
            });
        }
        Ok(())
    })
    .unwrap_err();
    assert!(e.to_string().contains("stop-here"));
    assert_eq!(seen, 300);
}

#[test]
fn chunked_read_of_bad_file_errors_after_delivering_good_chunks() {
    // Truncated binary PLY: the header's count is checked against the file size up front.
    let p = tmp("trunc.ply");
    write_points_ply(&p, &big(1000)).unwrap();
    let b = std::fs::read(&p).unwrap();
    let q = file("trunc2.ply", &b[..b.len() - 100]);
    let e = read_points_chunked(&q, 100, &mut |_| Ok(())).unwrap_err();
    assert!(matches!(e, IoError::Truncated { .. }), "{e}");
    // XYZ with a bad line late in the file: earlier chunks were delivered.
    let mut s = String::new();
    for i in 0..500 {
        s.push_str(&format!("{i} 0 0\n"));
    }
    s.push_str("1 2 x\n");
    let q = file("late.xyz", s.as_bytes());
    let mut got = 0;
    let e = read_points_chunked(&q, 100, &mut |t| {
        got += t.len();
        Ok(())
    })
    .unwrap_err();
    assert_eq!(got, 500);
    assert!(e.to_string().contains("line 501"), "{e}");
}

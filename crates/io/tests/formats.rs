//! PCD, polar, E57 and MCAP readers; classified writers; format detection.

mod common;

use std::path::Path;

use common::gen::{
    cloud, lzf_literal, pcd_compressed_body, pcd_header, pcd_records, pointcloud2, write_e57,
    write_mcap,
};
use common::{file, tmp};
use cutmap_io::{
    detect_format, detect_format_bytes, polar_to_cartesian, read_e57, read_las, read_mcap,
    read_mcap_scans, read_pcd, read_ply, read_points, read_points_from_bytes, read_polar,
    write_classified_las, write_classified_points_pcd, write_classified_points_ply, Format,
    IoError, LAS_CLASS_BASE,
};

const ROOM: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/real/pcl_room_scans/room_scan1.pcd"
);

fn bbox(pts: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

fn pts4() -> Vec<[f32; 4]> {
    (0..50)
        .map(|i| {
            let t = i as f32;
            [t * 0.5, -t, 2.0 + t * 0.25, 100.0 + t]
        })
        .collect()
}

fn as_xyz(p: &[[f32; 4]]) -> Vec<[f64; 3]> {
    p.iter()
        .map(|q| [f64::from(q[0]), f64::from(q[1]), f64::from(q[2])])
        .collect()
}

// ---------- PCD ----------

#[test]
fn pcd_real_room_scan_binary_compressed() {
    let path = Path::new(ROOM);
    assert_eq!(detect_format(path).unwrap(), Format::Pcd);
    let t = read_points(path).unwrap();
    assert_eq!(t.len(), 112_586);
    let (lo, hi) = bbox(&t.xyz);
    let want = ([-13.800, -6.493, -1.352], [15.447, 7.980, 1.709]);
    for k in 0..3 {
        assert!((lo[k] - want.0[k]).abs() < 0.001, "min {k}: {}", lo[k]);
        assert!((hi[k] - want.1[k]).abs() < 0.001, "max {k}: {}", hi[k]);
    }
    // Chunked read gives the same points.
    let mut all = Vec::new();
    let n = cutmap_io::read_points_chunked(path, 10_000, &mut |c| {
        assert!(c.len() <= 10_000);
        all.extend(c.xyz);
        Ok(())
    })
    .unwrap();
    assert_eq!(n, 112_586);
    assert_eq!(all, t.xyz);
}

#[test]
fn pcd_ascii_binary_compressed_agree() {
    let p = pts4();
    let mut ascii = pcd_header(p.len(), "ascii");
    for q in &p {
        ascii.push_str(&format!("{} {} {} {}\n", q[0], q[1], q[2], q[3]));
    }
    let mut bin = pcd_header(p.len(), "binary").into_bytes();
    bin.extend(pcd_records(&p));
    let mut comp = pcd_header(p.len(), "binary_compressed").into_bytes();
    comp.extend(pcd_compressed_body(&p));
    let want = as_xyz(&p);
    for (name, bytes) in [
        ("a.pcd", ascii.into_bytes()),
        ("b.pcd", bin),
        ("c.pcd", comp),
    ] {
        let path = file(name, &bytes);
        let t = read_pcd(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(t.xyz, want, "{name}");
        assert_eq!(t.intensity.as_ref().unwrap()[3], 103.0, "{name}");
        // Magic, not extension.
        let other = file(&format!("{name}.dat"), &bytes);
        assert_eq!(detect_format(&other).unwrap(), Format::Pcd);
        assert_eq!(read_points_from_bytes(&bytes, None).unwrap().xyz, want);
    }
}

#[test]
fn pcd_literal_only_lzf_and_mixed_types_and_counts() {
    // Double x, int16 y, uint8 z with a COUNT 3 normal field before them.
    let hdr = "VERSION .7\nFIELDS normal x y z\nSIZE 4 8 2 1\nTYPE F F I U\nCOUNT 3 1 1 1\n\
               WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary_compressed\n";
    let rows: [(f64, i16, u8); 2] = [(1.5, -7, 200), (-2.25, 300, 0)];
    let mut soa = Vec::new();
    for _ in 0..2 {
        soa.extend([0u8; 12]);
    }
    for r in &rows {
        soa.extend(r.0.to_le_bytes());
    }
    for r in &rows {
        soa.extend(r.1.to_le_bytes());
    }
    for r in &rows {
        soa.push(r.2);
    }
    let comp = lzf_literal(&soa);
    let mut b = hdr.as_bytes().to_vec();
    b.extend((comp.len() as u32).to_le_bytes());
    b.extend((soa.len() as u32).to_le_bytes());
    b.extend(comp);
    let t = read_pcd(&file("mixed.pcd", &b)).unwrap();
    assert_eq!(t.xyz, vec![[1.5, -7.0, 200.0], [-2.25, 300.0, 0.0]]);
    assert_eq!(t.intensity, None);
}

#[test]
fn pcd_nan_points_are_skipped_inf_is_an_error() {
    let mut s = pcd_header(3, "ascii");
    s.push_str("1 2 3 4\nnan nan nan 0\n5 6 7 8\n");
    let t = read_pcd(&file("nan.pcd", s.as_bytes())).unwrap();
    assert_eq!(t.xyz, vec![[1.0, 2.0, 3.0], [5.0, 6.0, 7.0]]);
    let mut s = pcd_header(2, "ascii");
    s.push_str("1 2 3 4\n1 inf 3 0\n");
    let e = read_pcd(&file("inf.pcd", s.as_bytes())).unwrap_err();
    assert!(matches!(e, IoError::NonFinite { axis: 'y', .. }), "{e}");
}

#[test]
fn pcd_bad_inputs_name_file_and_place() {
    let p = pts4();
    // Lying POINTS (binary): error before allocating, with byte offset.
    let mut b = pcd_header(1_000_000_000, "binary").into_bytes();
    b.extend(pcd_records(&p));
    let e = read_pcd(&file("lying.pcd", &b)).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, IoError::Truncated { .. }), "{msg}");
    assert!(
        msg.contains("lying.pcd") && msg.contains("byte offset"),
        "{msg}"
    );
    // Truncated compressed data.
    let mut b = pcd_header(p.len(), "binary_compressed").into_bytes();
    let body = pcd_compressed_body(&p);
    b.extend(&body[..body.len() - 5]);
    let e = read_pcd(&file("trunc_c.pcd", &b)).unwrap_err();
    assert!(matches!(e, IoError::Truncated { .. }), "{e}");
    // Absurd uncompressed size.
    let mut b = pcd_header(p.len(), "binary_compressed").into_bytes();
    b.extend(10u32.to_le_bytes());
    b.extend(u32::MAX.to_le_bytes());
    b.extend([0u8; 10]);
    let e = read_pcd(&file("absurd.pcd", &b)).unwrap_err();
    assert!(matches!(e, IoError::Malformed { .. }), "{e}");
    // Corrupt LZF.
    let mut b = pcd_header(2, "binary_compressed").into_bytes();
    b.extend(3u32.to_le_bytes());
    b.extend(32u32.to_le_bytes());
    b.extend([0xff, 0xff, 0xff]);
    let e = read_pcd(&file("corrupt.pcd", &b)).unwrap_err();
    assert!(e.to_string().contains("LZF"), "{e}");
    // Unknown type, bad size, missing z, short ascii line, ascii ends early.
    for (name, text, want) in [
        (
            "type.pcd",
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nPOINTS 1\nDATA ascii\n1 2 3\n",
            "header line 3",
        ),
        (
            "size.pcd",
            "FIELDS x y z\nSIZE 4 4 3\nPOINTS 1\nDATA ascii\n1 2 3\n",
            "header line 2",
        ),
        (
            "noz.pcd",
            "FIELDS x y\nPOINTS 1\nDATA ascii\n1 2\n",
            "fields x, y and z",
        ),
        (
            "short.pcd",
            "FIELDS x y z\nPOINTS 2\nDATA ascii\n1 2 3\n4 5\n",
            "line 5",
        ),
        (
            "early.pcd",
            "FIELDS x y z\nPOINTS 3\nDATA ascii\n1 2 3\n",
            "end of file after 1 points",
        ),
        (
            "word.pcd",
            "FIELDS x y z\nPOINTS 1\nDATA ascii\n1 two 3\n",
            "line 4, column 2",
        ),
        ("nodata.pcd", "FIELDS x y z\nPOINTS 1\n", "DATA"),
        (
            "zero.pcd",
            "FIELDS x y z\nPOINTS 0\nDATA ascii\n",
            "no points",
        ),
    ] {
        let e = read_pcd(&file(name, text.as_bytes())).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(name) && msg.contains(want), "{name}: {msg}");
    }
}

// ---------- polar ----------

#[test]
fn polar_records_follow_spec_eq1() {
    let text = "# cutmap polar: range_m alpha_deg beta_deg intensity\n\
                # a comment\n\
                10 0 0 5\n\
                10 90 0 6\n\
                2 0 90 7\n\
                4 30 -45 8\n";
    let p = file("scan.txt", text.as_bytes());
    assert_eq!(detect_format(&p).unwrap(), Format::Polar);
    let t = read_points(&p).unwrap();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let want = [
        [0.0, 10.0, 0.0],
        [10.0, 0.0, 0.0],
        [0.0, 0.0, 2.0],
        [4.0 * s * 0.5, 4.0 * s * 3f64.sqrt() / 2.0, -4.0 * s],
    ];
    for (a, b) in t.xyz.iter().zip(want) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} vs {b:?}");
        }
    }
    assert_eq!(t.intensity, Some(vec![5.0, 6.0, 7.0, 8.0]));
    let q = polar_to_cartesian(4.0, 30f64.to_radians(), (-45f64).to_radians());
    assert_eq!(q, t.xyz[3]);
    // Column order from the header, commas, radians.
    let text = "# cutmap polar: beta_rad,alpha_rad,range_m\n0,0,3\n";
    let t = read_polar(&file("scan2.polar", text.as_bytes())).unwrap();
    assert_eq!(t.xyz, vec![[0.0, 3.0, 0.0]]);
}

#[test]
fn polar_bad_inputs() {
    for (name, text, want) in [
        (
            "neg.polar",
            "# cutmap polar: range_m alpha_deg beta_deg\n-1 0 0\n",
            "line 2, column 1",
        ),
        (
            "nan.polar",
            "# cutmap polar: range_m alpha_deg beta_deg\n1 nan 0\n",
            "line 2, column 2",
        ),
        (
            "short.polar",
            "# cutmap polar: range_m alpha_deg beta_deg\n1 0\n",
            "line 2",
        ),
        (
            "hdr.polar",
            "# cutmap polar: range alpha beta\n1 0 0\n",
            "line 1",
        ),
        ("nohdr.polar", "1 0 0\n", "line 1"),
        (
            "empty.polar",
            "# cutmap polar: range_m alpha_deg beta_deg\n",
            "no points",
        ),
    ] {
        let e = read_polar(&file(name, text.as_bytes())).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(name) && msg.contains(want), "{name}: {msg}");
    }
}

// ---------- E57 ----------

#[test]
fn e57_written_by_the_e57_crate_reads_back() {
    let pts = cloud(500);
    let inten: Vec<i64> = (0..500).map(|i| i * 7).collect();
    let p = tmp("cloud.e57");
    write_e57(&p, &pts, &inten);
    assert_eq!(detect_format(&p).unwrap(), Format::E57);
    let t = read_e57(&p).unwrap();
    assert_eq!(t.xyz, pts);
    let i = t.intensity.unwrap();
    assert_eq!(i.len(), 500);
    assert_eq!(i[3], 21.0);
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(read_points_from_bytes(&bytes, None).unwrap().xyz, pts);
    // Truncated and corrupted copies are errors naming the file, never panics.
    for (k, cut) in [bytes.len() / 2, 100, 48].into_iter().enumerate() {
        let q = file(&format!("cut{k}.e57"), &bytes[..cut]);
        let e = read_e57(&q).unwrap_err();
        assert!(e.to_string().contains(&format!("cut{k}.e57")), "{e}");
    }
    let mut bad = bytes.clone();
    let mid = bad.len() / 3;
    bad[mid] ^= 0x5a;
    assert!(read_e57(&file("flip.e57", &bad)).is_err());
}

// ---------- MCAP ----------

#[test]
fn mcap_pointcloud2_scans_read_back() {
    let s1: Vec<[f32; 3]> = vec![[1.0, 2.0, 3.0], [f32::NAN, 0.0, 0.0], [4.0, 5.0, 6.5]];
    let s2: Vec<[f32; 3]> = vec![[-1.0, -2.0, -3.0]];
    let scans = vec![
        pointcloud2("lidar", &s1, &[10.0, 0.0, 30.0]),
        pointcloud2("lidar", &s2, &[40.0]),
    ];
    let p = tmp("bag.mcap");
    write_mcap(&p, &scans);
    assert_eq!(detect_format(&p).unwrap(), Format::Mcap);
    let v = read_mcap_scans(&p).unwrap();
    assert_eq!(v.len(), 2);
    assert_eq!(v[0].topic, "/points");
    assert_eq!(v[0].frame_id, "lidar");
    assert_eq!(v[0].log_time_ns, 1000);
    assert_eq!(v[0].points.xyz, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.5]]);
    assert_eq!(v[0].points.intensity, Some(vec![10.0, 30.0]));
    assert_eq!(v[1].points.xyz, vec![[-1.0, -2.0, -3.0]]);
    let all = read_mcap(&p).unwrap();
    assert_eq!(all.len(), 3);
    // Chunks never span two messages.
    let mut sizes = Vec::new();
    cutmap_io::read_points_chunked(&p, 1000, &mut |c| {
        sizes.push(c.len());
        Ok(())
    })
    .unwrap();
    assert_eq!(sizes, vec![2, 1]);
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(read_points_from_bytes(&bytes, None).unwrap().xyz, all.xyz);
}

#[test]
fn mcap_bad_pointcloud2_is_an_error_naming_message_and_offset() {
    // Data shorter than width × point_step claims.
    let mut m = pointcloud2("lidar", &[[1.0, 2.0, 3.0]], &[1.0]);
    // width is at a fixed place: after enc(4) stamp(8) frame string(4+6 → pad to 20) height(4)
    let w_at = 4 + 8 + 4 + 6 + 2 + 4;
    m[w_at..w_at + 4].copy_from_slice(&1_000_000u32.to_le_bytes());
    let p = tmp("lying.mcap");
    write_mcap(&p, &[m]);
    let e = read_mcap(&p).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("lying.mcap") && msg.contains("message 1") && msg.contains("CDR byte offset"),
        "{msg}"
    );
    // Truncated message.
    let m = pointcloud2("lidar", &[[1.0, 2.0, 3.0]], &[1.0]);
    let p = tmp("short.mcap");
    write_mcap(&p, &[m[..40].to_vec()]);
    assert!(read_mcap(&p)
        .unwrap_err()
        .to_string()
        .contains("CDR byte offset"));
    // Truncated file.
    let m = pointcloud2("lidar", &[[1.0, 2.0, 3.0]], &[1.0]);
    let p = tmp("full.mcap");
    write_mcap(&p, &[m]);
    let b = std::fs::read(&p).unwrap();
    for cut in [8, 20, b.len() / 2, b.len() - 10] {
        let q = file("cut.mcap", &b[..cut]);
        assert!(read_mcap(&q).is_err(), "cut {cut}");
    }
    // A bag with no PointCloud2 at all.
    let p = tmp("none.mcap");
    write_mcap(&p, &[]);
    assert!(matches!(read_mcap(&p).unwrap_err(), IoError::Empty { .. }));
}

// ---------- writers ----------

fn classified() -> (Vec<[f64; 3]>, Vec<u8>, Vec<f32>) {
    let xyz = vec![
        [500_000.125, 4_100_000.5, 12.25],
        [500_001.0, 4_100_001.0, -3.5],
        [499_999.5, 4_099_999.75, 0.0],
        [500_002.0, 4_100_002.0, 1.0],
        [500_003.0, 4_100_003.0, 2.0],
    ];
    (xyz, vec![0, 1, 2, 3, 9], vec![0.01, -0.2, 0.3, 0.0, -1.5])
}

#[test]
fn classified_ply_pcd_las_write_and_read_back() {
    let (xyz, class, delta) = classified();
    let p = tmp("cls.ply");
    write_classified_points_ply(&p, &xyz, &class, &delta).unwrap();
    assert_eq!(read_ply(&p).unwrap().xyz, xyz);
    let b = std::fs::read(&p).unwrap();
    let hdr_end = b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(b.len() - hdr_end, 32 * xyz.len());
    assert_eq!(b[hdr_end + 24], 0);
    assert_eq!(b[hdr_end + 32 + 24], 1);

    let p = tmp("cls.pcd");
    write_classified_points_pcd(&p, &xyz, &class, &delta).unwrap();
    assert_eq!(read_pcd(&p).unwrap().xyz, xyz);

    for ext in ["las", "laz"] {
        let p = tmp(&format!("cls.{ext}"));
        write_classified_las(&p, &xyz, &class, &delta).unwrap();
        let t = read_las(&p).unwrap();
        for (a, b) in t.xyz.iter().zip(&xyz) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= 0.0005 + 1e-9);
            }
        }
        let mut r = las::Reader::from_path(&p).unwrap();
        assert_eq!(r.header().version(), las::Version::new(1, 4));
        let pd = r.read_all().unwrap();
        let pts: Vec<las::Point> = pd.points().map(Result::unwrap).collect();
        let codes: Vec<u8> = pts.iter().map(|q| u8::from(q.classification)).collect();
        assert_eq!(codes, vec![LAS_CLASS_BASE, 65, 66, 67, 1]);
        let d: Vec<f32> = pts
            .iter()
            .map(|q| f32::from_le_bytes(q.extra_bytes[..4].try_into().unwrap()))
            .collect();
        assert_eq!(d, delta);
    }
}

#[test]
fn classified_writers_check_lengths_and_finiteness() {
    let (xyz, class, delta) = classified();
    let p = tmp("len.ply");
    let e = write_classified_points_ply(&p, &xyz, &class[..2], &delta).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::LengthMismatch {
                what: "class",
                expected: 5,
                found: 2,
                ..
            }
        ),
        "{e}"
    );
    let e = write_classified_points_pcd(&p, &xyz, &class, &delta[..1]).unwrap_err();
    assert!(
        matches!(e, IoError::LengthMismatch { what: "delta", .. }),
        "{e}"
    );
    let e = write_classified_las(&p, &xyz, &class, &[]).unwrap_err();
    assert!(matches!(e, IoError::LengthMismatch { .. }), "{e}");
    let mut bad = xyz.clone();
    bad[2][1] = f64::NAN;
    assert!(matches!(
        write_classified_points_pcd(&p, &bad, &class, &delta).unwrap_err(),
        IoError::NonFinite { vertex: 2, .. }
    ));
}

// ---------- detection ----------

#[test]
fn detection_by_magic_for_every_format() {
    assert_eq!(
        detect_format_bytes(b"ply\nformat ascii 1.0\n").unwrap(),
        Format::Ply
    );
    assert_eq!(detect_format_bytes(b"LASF\0\0").unwrap(), Format::Las);
    assert_eq!(detect_format_bytes(b"ASTM-E57\0\0").unwrap(), Format::E57);
    assert_eq!(detect_format_bytes(b"\x89MCAP0\r\n").unwrap(), Format::Mcap);
    assert_eq!(detect_format_bytes(b"# .PCD v.7\n").unwrap(), Format::Pcd);
    assert_eq!(
        detect_format_bytes(b"VERSION .7\nFIELDS x y z\n").unwrap(),
        Format::Pcd
    );
    assert_eq!(
        detect_format_bytes(b"# cutmap polar: range_m alpha_deg beta_deg\n1 2 3\n").unwrap(),
        Format::Polar
    );
    assert_eq!(detect_format_bytes(b"1 2 3\n4 5 6\n").unwrap(), Format::Xyz);
    assert!(matches!(
        detect_format_bytes(b"").unwrap_err(),
        IoError::Empty { .. }
    ));
    assert!(matches!(
        detect_format_bytes(b"\x00\x01garbage").unwrap_err(),
        IoError::UnknownFormat { .. }
    ));
    // Extensions when content says nothing.
    let p = file("x.e57", b"nothing");
    assert_eq!(detect_format(&p).unwrap(), Format::E57);
}

#[test]
fn from_bytes_never_panics_on_empty_or_tiny_inputs() {
    let fmts = [
        Format::Ply,
        Format::Xyz,
        Format::Las,
        Format::Pcd,
        Format::E57,
        Format::Polar,
        Format::Mcap,
    ];
    for f in fmts {
        for b in [
            &b""[..],
            b"\0",
            b"ply\n",
            b"LASF",
            b"ASTM-E57",
            b"\x89MCAP0\r\n",
        ] {
            assert!(read_points_from_bytes(b, Some(f)).is_err(), "{f:?} {b:?}");
        }
    }
}

/// Writes the fuzz seed corpus into `CUTMAP_FUZZ_SEEDS=<fuzz/corpus dir>`:
/// `CUTMAP_FUZZ_SEEDS=$PWD/fuzz/corpus cargo test -p cutmap-io --test formats
/// write_fuzz_seeds -- --ignored`.
#[test]
#[ignore = "a generator of the fuzz seed corpus, not a check: run with CUTMAP_FUZZ_SEEDS=<dir> and --ignored"]
fn write_fuzz_seeds() {
    let dir = std::env::var("CUTMAP_FUZZ_SEEDS")
        .expect("set CUTMAP_FUZZ_SEEDS to the fuzz/corpus folder to write the seeds into");
    let dir = Path::new(&dir);
    let put = |target: &str, name: &str, bytes: &[u8]| {
        let d = dir.join(target);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), bytes).unwrap();
        let a = dir.join("auto");
        std::fs::create_dir_all(&a).unwrap();
        std::fs::write(a.join(format!("{target}_{name}")), bytes).unwrap();
    };
    let data = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data"));
    for f in [
        "ascii_face.ply",
        "binary_le_extra.ply",
        "binary_be_double.ply",
    ] {
        put("ply", f, &std::fs::read(data.join(f)).unwrap());
    }
    let (xyz, class, delta) = classified();
    let p = tmp("seed_cls.ply");
    write_classified_points_ply(&p, &xyz[..2], &class[..2], &delta[..2]).unwrap();
    put("ply", "classified.ply", &std::fs::read(&p).unwrap());

    let p4 = &pts4()[..3];
    let mut ascii = pcd_header(p4.len(), "ascii");
    for q in p4 {
        ascii.push_str(&format!("{} {} {} {}\n", q[0], q[1], q[2], q[3]));
    }
    put("pcd", "ascii.pcd", ascii.as_bytes());
    let mut bin = pcd_header(p4.len(), "binary").into_bytes();
    bin.extend(pcd_records(p4));
    put("pcd", "binary.pcd", &bin);
    let mut comp = pcd_header(p4.len(), "binary_compressed").into_bytes();
    comp.extend(pcd_compressed_body(p4));
    put("pcd", "compressed.pcd", &comp);
    let p = tmp("seed_cls.pcd");
    write_classified_points_pcd(&p, &xyz[..2], &class[..2], &delta[..2]).unwrap();
    put("pcd", "classified.pcd", &std::fs::read(&p).unwrap());

    put("xyz", "plain.xyz", b"1 2 3\n4 5 6 7\n");
    put(
        "xyz",
        "header.csv",
        b"# c\nX,Y,Z,Intensity\n1.5,2,3,4\n5,6,7,8\n",
    );
    put("xyz", "semi.txt", b"1,5;2;3\n4;5;6\n");
    put(
        "polar",
        "scan.polar",
        b"# cutmap polar: range_m alpha_deg beta_deg intensity\n10 0 0 5\n4 30 -45 8\n",
    );
    put(
        "polar",
        "csv.polar",
        b"# cutmap polar: beta_rad,alpha_rad,range_m\n0,0,3\n",
    );

    for ext in ["las", "laz"] {
        let p = tmp(&format!("seed.{ext}"));
        cutmap_io::write_las(&p, &xyz[..3]).unwrap();
        put("las", &format!("plain.{ext}"), &std::fs::read(&p).unwrap());
        let p = tmp(&format!("seed_cls.{ext}"));
        write_classified_las(&p, &xyz[..3], &class[..3], &delta[..3]).unwrap();
        put(
            "las",
            &format!("classified14.{ext}"),
            &std::fs::read(&p).unwrap(),
        );
    }
    let p = tmp("seed.e57");
    write_e57(&p, &cloud(3), &[1, 2, 3]);
    put("e57", "small.e57", &std::fs::read(&p).unwrap());
    let p = tmp("seed.mcap");
    write_mcap(
        &p,
        &[pointcloud2(
            "lidar",
            &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
            &[1.0, 2.0],
        )],
    );
    put("mcap", "small.mcap", &std::fs::read(&p).unwrap());
}

/// Fuzz findings (mcap and auto targets): MCAP chunks claiming 2^48 and 1.8 GB uncompressed
/// bytes; the mcap crate allocated the claim before decompressing. Now errors naming the
/// chunk and the byte offset.
#[test]
fn fuzz_regression_mcap_chunk_claims_huge_uncompressed_size() {
    // Second round: schema/channel strings claiming 1.9 GB and 3.5 GB, which the mcap
    // crate's `parse_record` allocated; records are now parsed by hand.
    for name in [
        "mcap_chunk_size_huge.mcap",
        "auto_oom.bin",
        "mcap_record_string_huge.mcap",
        "auto_oom2.bin",
    ] {
        let p = common::data(&format!("fuzz/{name}"));
        let e = read_points(&p).unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(e, IoError::Malformed { format: "mcap", .. }) && msg.contains(name),
            "{name}: {msg}"
        );
        eprintln!("{msg}");
    }
}

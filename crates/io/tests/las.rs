//! LAS / LAZ writer + reader tests.

mod common;

use common::{file, tmp};
use cutmap_io::{detect_format, read_las, read_points, write_las, Format, IoError};

fn sample() -> Vec<[f64; 3]> {
    (0..1000)
        .map(|i| {
            let t = f64::from(i);
            [
                500_000.0 + t * 0.123,
                4_100_000.0 - t * 0.071,
                -12.5 + (t * 0.37).sin(),
            ]
        })
        .collect()
}

fn assert_close(a: &[[f64; 3]], b: &[[f64; 3]], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(b) {
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() <= tol, "{p:?} vs {q:?}");
        }
    }
}

#[test]
fn las_round_trip_millimetre() {
    let pts = sample();
    let p = tmp("rt.las");
    write_las(&p, &pts).unwrap();
    assert_eq!(detect_format(&p).unwrap(), Format::Las);
    let t = read_las(&p).unwrap();
    assert_close(&t.xyz, &pts, 0.0005 + 1e-9);
    assert_eq!(t.intensity.as_ref().map(Vec::len), Some(pts.len()));
    assert_eq!(read_points(&p).unwrap().xyz, t.xyz);

    // Header: LAS 1.2, scale 0.001, offset = floor(min corner).
    let b = std::fs::read(&p).unwrap();
    assert_eq!(&b[..4], b"LASF");
    assert_eq!((b[24], b[25]), (1, 2));
    let f = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    assert_eq!([f(131), f(139), f(147)], [0.001; 3]);
    assert_eq!([f(155), f(163), f(171)], [500_000.0, 4_099_929.0, -14.0]);
}

#[test]
fn laz_round_trip_by_extension() {
    let pts = sample();
    let p = tmp("rt.laz");
    write_las(&p, &pts).unwrap();
    let las = tmp("rt_cmp.las");
    write_las(&las, &pts).unwrap();
    let (zl, ll) = (
        std::fs::metadata(&p).unwrap().len(),
        std::fs::metadata(&las).unwrap().len(),
    );
    assert!(zl < ll, "laz {zl} should be smaller than las {ll}");
    let t = read_points(&p).unwrap();
    assert_close(&t.xyz, &pts, 0.0005 + 1e-9);
}

#[test]
fn write_las_rejects_non_finite() {
    let p = tmp("nan.las");
    let e = write_las(&p, &[[0.0; 3], [f64::INFINITY, 0.0, 0.0]]).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::NonFinite {
                vertex: 1,
                axis: 'x',
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn empty_and_zero_point_las() {
    let p = tmp("zero.las");
    write_las(&p, &[]).unwrap();
    assert!(matches!(read_las(&p), Err(IoError::Empty { .. })));
    let p = file("empty.las", b"");
    assert!(matches!(read_las(&p), Err(IoError::Empty { .. })));
}

#[test]
fn truncated_and_lying_las() {
    let pts = sample();
    let p = tmp("src.las");
    write_las(&p, &pts).unwrap();
    let b = std::fs::read(&p).unwrap();
    // Truncated point data: found before decoding, with the file's end as the offset and
    // the header's claim as the expectation (issue 19: once `failed to fill whole buffer`
    // twice, with no offset).
    let short = b.len() - 100;
    let e = read_las(&file("trunc.las", &b[..short])).unwrap_err();
    match &e {
        IoError::Truncated {
            offset, expected, ..
        } => {
            assert_eq!(*offset, short as u64, "{e}");
            assert!(
                expected.contains(&format!("{} point records", pts.len())),
                "{e}"
            );
        }
        other => panic!("expected Truncated, got {other:?}"),
    }
    let m = e.to_string();
    assert!(m.contains("trunc.las"), "{m}");
    assert!(!m.contains("fill whole buffer"), "{m}");
    // Header claims 4e9 points (legacy count at byte 107).
    let mut lie = b.clone();
    lie[107..111].copy_from_slice(&4_000_000_000u32.to_le_bytes());
    let e = read_las(&file("liar.las", &lie)).unwrap_err();
    assert!(e.to_string().contains("4000000000 point records"), "{e}");
    // Garbage after the magic: a header shorter than any las header.
    let mut g = b"LASF".to_vec();
    g.extend([0xAB; 50]);
    let e = read_points(&file("garbage.las", &g)).unwrap_err();
    assert!(matches!(e, IoError::Truncated { offset: 54, .. }), "{e}");
    // The same bytes padded to a full header: the header size field is checked.
    g.extend([0xAB; 300]);
    let e = read_points(&file("garbage2.las", &g)).unwrap_err();
    assert!(matches!(e, IoError::LasHeader { offset: 94, .. }), "{e}");
}

#[test]
fn write_las_rejects_extent_beyond_i32_millimetres() {
    let p = tmp("far.las");
    let e = write_las(&p, &[[0.0; 3], [1e7, 0.0, 0.0]]).unwrap_err();
    assert!(
        matches!(
            e,
            IoError::LasRange {
                vertex: 1,
                axis: 'x',
                ..
            }
        ),
        "{e}"
    );
    // Large absolute coordinates are fine: the offset absorbs them.
    write_las(&p, &[[6e6, 5e6, 1e3], [6e6 + 1000.0, 5e6, 1e3]]).unwrap();
    assert_eq!(read_las(&p).unwrap().len(), 2);
}

mod corrupt {
    use super::*;
    use proptest::prelude::*;

    fn source(laz: bool) -> Vec<u8> {
        let p = tmp(if laz {
            "corrupt_src.laz"
        } else {
            "corrupt_src.las"
        });
        write_las(&p, &sample()[..200]).unwrap();
        std::fs::read(&p).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Arbitrary corruption of a valid LAS/LAZ never panics.
        #[test]
        fn prop_corrupted_las_never_panics(
            flips in prop::collection::vec((prop_oneof![0usize..400, 0usize..5000], any::<u8>()), 1..6),
            cut in 0usize..6000,
            laz in any::<bool>(),
        ) {
            let mut b = source(laz);
            for (at, v) in flips {
                if let Some(x) = b.get_mut(at) { *x = v; }
            }
            b.truncate(cut);
            let p = tmp(if laz { "corrupt.laz" } else { "corrupt.las" });
            std::fs::write(&p, &b).unwrap();
            let _ = read_points(&p);
        }
    }
}

#[test]
fn las_1_4_point_format_6_scale_and_offset_are_honoured() {
    // Written with the las crate directly: scale 0.01 / 0.02 / 0.005, odd offsets.
    let p = tmp("v14.las");
    let mut b = las::Builder::from((1, 4));
    b.point_format = las::point::Format::new(6).unwrap();
    b.transforms = las::Vector {
        x: las::Transform {
            scale: 0.01,
            offset: 1000.5,
        },
        y: las::Transform {
            scale: 0.02,
            offset: -250.0,
        },
        z: las::Transform {
            scale: 0.005,
            offset: 12.0,
        },
    };
    let header = b.into_header().unwrap();
    let pts = [
        [1000.5, -250.0, 12.0],
        [1012.37, -240.02, 11.995],
        [990.0, -300.5, 20.0],
    ];
    {
        let mut w = las::Writer::from_path(&p, header).unwrap();
        for q in pts {
            w.write_point(las::Point {
                x: q[0],
                y: q[1],
                z: q[2],
                intensity: 7,
                gps_time: Some(1.0),
                return_number: 1,
                number_of_returns: 1,
                ..Default::default()
            })
            .unwrap();
        }
        w.close().unwrap();
    }
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!((bytes[24], bytes[25]), (1, 4));
    // Raw integer of point 2's x: (1012.37 - 1000.5) / 0.01 = 1187.
    let t = read_las(&p).unwrap();
    assert_close(&t.xyz, &pts, 1e-9);
    assert_eq!(t.intensity, Some(vec![7.0; 3]));
}

/// Fuzz finding (las target): an 883-byte LAZ 1.4 (point format 6) whose chunk claims a
/// 1.7 GB layer; the laz crate allocated the claimed size before reading. Now a header error.
#[test]
fn fuzz_regression_laz_layer_size_larger_than_file() {
    // The second one also changes the header's record length: the layers are counted from
    // the laszip VLR's items, as the laz crate does.
    // The third states a 374-byte 1.4 header: the VLRs are read after 375 bytes, as the las
    // crate reads them.
    for name in [
        "las_layer_size_oom.laz",
        "las_layer_size_oom2.laz",
        "las_layer_size_oom3.laz",
    ] {
        let p = common::data(&format!("fuzz/{name}"));
        let e = read_las(&p).unwrap_err();
        assert!(matches!(e, IoError::LasHeader { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains(name) && msg.contains("layer"), "{msg}");
    }
}

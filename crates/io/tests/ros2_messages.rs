//! ROS 2 message decoding and encoding against bytes built by hand from the .msg files
//! (`ros2_hand`, an encoder independent of the crate's): PointCloud2 of every layout a
//! driver may send, PoseStamped and Odometry, and round trips of the encoders.

mod ros2_hand;

use cutmap_io::ros2::{
    decode_odometry, decode_point_cloud2, decode_pose_stamped, encode_odometry,
    encode_point_cloud2, encode_pose_stamped, PoseMsg, Stamp,
};
use proptest::prelude::*;
use ros2_hand::{point_data, pointcloud2, Hand, CDR2_BE, CDR2_LE, CDR_BE, CDR_LE, PF};

const F32: u8 = 7;
const F64: u8 = 8;

fn xyz_fields(dt: u8) -> Vec<PF> {
    let s = if dt == F64 { 8 } else { 4 };
    vec![PF("x", 0, dt, 1), PF("y", s, dt, 1), PF("z", 2 * s, dt, 1)]
}

/// Points exactly representable in f32.
fn sample(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            vec![t * 0.25 - 3.0, 100.5 + t, -2.0 - t * 0.125]
        })
        .collect()
}

#[test]
fn float32_and_float64_xyz_decode_to_the_values_written() {
    for (dt, step) in [(F32, 12u32), (F64, 24)] {
        let pts = sample(7);
        let f = xyz_fields(dt);
        let d = point_data(&pts, 7, &f, step as usize, 7 * step as usize, false);
        let m = pointcloud2(
            CDR_LE,
            (12, 34),
            "lidar",
            1,
            7,
            &f,
            false,
            step,
            7 * step,
            &d,
        );
        let c = decode_point_cloud2(&m, 1000).unwrap();
        assert_eq!(
            c.stamp,
            Stamp {
                sec: 12,
                nanosec: 34
            }
        );
        assert_eq!(c.frame_id, "lidar");
        assert_eq!((c.height, c.width), (1, 7));
        let want: Vec<[f64; 3]> = pts.iter().map(|p| [p[0], p[1], p[2]]).collect();
        assert_eq!(c.xyz, want, "datatype {dt}");
        assert_eq!(c.intensity, None);
        assert_eq!((c.nan_points, c.infinite_points), (0, 0));
    }
}

#[test]
fn float64_values_keep_their_full_precision() {
    let f = xyz_fields(F64);
    let pts = vec![vec![500_000.123_456_789, 4_100_000.987_654_321, 0.1]];
    let d = point_data(&pts, 1, &f, 24, 24, false);
    let m = pointcloud2(CDR_LE, (0, 0), "utm", 1, 1, &f, false, 24, 24, &d);
    let c = decode_point_cloud2(&m, 10).unwrap();
    assert_eq!(
        c.xyz,
        vec![[500_000.123_456_789, 4_100_000.987_654_321, 0.1]]
    );
}

#[test]
fn integer_coordinates_of_every_datatype_decode() {
    for dt in 1..=6u8 {
        let s = [0, 1, 1, 2, 2, 4, 4][dt as usize] as u32;
        let f = vec![PF("x", 0, dt, 1), PF("y", s, dt, 1), PF("z", 2 * s, dt, 1)];
        let pts = vec![vec![1.0, 2.0, 3.0], vec![100.0, 0.0, 7.0]];
        let step = 3 * s;
        let d = point_data(&pts, 2, &f, step as usize, 2 * step as usize, false);
        let m = pointcloud2(CDR_LE, (0, 0), "f", 1, 2, &f, false, step, 2 * step, &d);
        let c = decode_point_cloud2(&m, 10).unwrap();
        assert_eq!(
            c.xyz,
            vec![[1.0, 2.0, 3.0], [100.0, 0.0, 7.0]],
            "datatype {dt}"
        );
    }
    // Signed types keep their sign.
    for dt in [1u8, 3, 5] {
        let s = [0, 1, 1, 2, 2, 4, 4][dt as usize] as u32;
        let f = vec![PF("x", 0, dt, 1), PF("y", s, dt, 1), PF("z", 2 * s, dt, 1)];
        let d = point_data(
            &[vec![-5.0, -1.0, 0.0]],
            1,
            &f,
            3 * s as usize,
            3 * s as usize,
            false,
        );
        let m = pointcloud2(CDR_LE, (0, 0), "f", 1, 1, &f, false, 3 * s, 3 * s, &d);
        assert_eq!(
            decode_point_cloud2(&m, 10).unwrap().xyz,
            vec![[-5.0, -1.0, 0.0]]
        );
    }
}

#[test]
fn a_uint16_intensity_and_extra_fields_with_padded_points_and_rows() {
    // Ouster-like: x y z float32, padding, intensity uint16 at 16, ring uint16 at 18,
    // t uint32 at 20, point_step 32; rows padded by 8 bytes.
    let f = vec![
        PF("x", 0, F32, 1),
        PF("y", 4, F32, 1),
        PF("z", 8, F32, 1),
        PF("intensity", 16, 4, 1),
        PF("ring", 18, 4, 1),
        PF("t", 20, 6, 1),
    ];
    let (h, w) = (2u32, 3u32);
    let (step, row) = (32u32, 3 * 32 + 8);
    let pts: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            let t = i as f64;
            vec![t, t + 0.5, -t, 1000.0 + t, 7.0, 123_456.0]
        })
        .collect();
    let d = point_data(&pts, w as usize, &f, step as usize, row as usize, false);
    let m = pointcloud2(CDR_LE, (1, 2), "os", h, w, &f, false, step, row, &d);
    let c = decode_point_cloud2(&m, 100).unwrap();
    let want: Vec<[f64; 3]> = pts.iter().map(|p| [p[0], p[1], p[2]]).collect();
    assert_eq!(c.xyz, want);
    assert_eq!(
        c.intensity,
        Some((0..6).map(|i| 1000.0 + i as f32).collect::<Vec<_>>())
    );
}

#[test]
fn big_endian_point_data_and_big_endian_cdr_are_independent() {
    let f = xyz_fields(F32);
    let pts = sample(4);
    let want: Vec<[f64; 3]> = pts.iter().map(|p| [p[0], p[1], p[2]]).collect();
    for enc in [CDR_LE, CDR_BE, CDR2_LE, CDR2_BE] {
        for big_data in [false, true] {
            let d = point_data(&pts, 4, &f, 12, 48, big_data);
            let m = pointcloud2(enc, (-3, 999_999_999), "b", 1, 4, &f, big_data, 12, 48, &d);
            let c = decode_point_cloud2(&m, 10).unwrap();
            assert_eq!(c.xyz, want, "encapsulation {enc:?}, big data {big_data}");
            assert_eq!(
                c.stamp,
                Stamp {
                    sec: -3,
                    nanosec: 999_999_999
                }
            );
        }
    }
}

#[test]
fn an_organised_cloud_skips_and_counts_nan_and_infinite_points() {
    // 4 columns × 3 rows, row-major; NaN at (0,1), (2,3) and (1,0) (only z); +inf at (2,0).
    let f = xyz_fields(F32);
    let mut pts = Vec::new();
    let mut want = Vec::new();
    for r in 0..3 {
        for c in 0..4 {
            let p = [c as f64, r as f64, (10 * r + c) as f64];
            let v = match (r, c) {
                (0, 1) | (2, 3) => vec![f64::NAN, f64::NAN, f64::NAN],
                (1, 0) => vec![p[0], p[1], f64::NAN],
                (2, 0) => vec![f64::INFINITY, p[1], p[2]],
                _ => {
                    want.push(p);
                    p.to_vec()
                }
            };
            pts.push(v);
        }
    }
    let d = point_data(&pts, 4, &f, 12, 48, false);
    let m = pointcloud2(CDR_LE, (0, 0), "org", 3, 4, &f, false, 12, 48, &d);
    let c = decode_point_cloud2(&m, 100).unwrap();
    assert_eq!((c.height, c.width), (3, 4));
    assert_eq!(c.xyz, want);
    assert_eq!(c.nan_points, 3);
    assert_eq!(c.infinite_points, 1);
    assert_eq!(c.xyz.len() as u64 + c.nan_points + c.infinite_points, 12);
}

#[test]
fn every_prefix_of_a_message_is_an_error_with_an_offset_inside_it() {
    let f = vec![
        PF("x", 0, F32, 1),
        PF("y", 4, F32, 1),
        PF("z", 8, F32, 1),
        PF("intensity", 12, F32, 1),
    ];
    let pts: Vec<Vec<f64>> = (0..3).map(|i| vec![i as f64, 1.0, 2.0, 3.0]).collect();
    let d = point_data(&pts, 3, &f, 16, 48, false);
    let m = pointcloud2(CDR_LE, (5, 6), "frame_x", 1, 3, &f, false, 16, 48, &d);
    assert!(decode_point_cloud2(&m, 10).is_ok());
    // The last byte is is_dense, which the decoder does not need.
    for cut in 0..m.len() - 1 {
        let e = decode_point_cloud2(&m[..cut], 10).unwrap_err();
        assert!(e.offset <= cut, "cut {cut}: {e}");
        assert!(e.to_string().starts_with("CDR byte offset "), "{e}");
    }
}

#[test]
fn a_header_claiming_more_points_than_the_data_or_the_limit_is_refused() {
    let f = xyz_fields(F32);
    let d = point_data(&sample(4), 4, &f, 12, 48, false);
    // 4 points of data, the header says 5 (and then 2 rows of 4).
    for (h, w) in [(1u32, 5u32), (2, 4), (1, u32::MAX)] {
        let m = pointcloud2(CDR_LE, (0, 0), "f", h, w, &f, false, 12, 48, &d);
        let e = decode_point_cloud2(&m, u64::MAX).unwrap_err();
        assert_eq!(e.field, "data", "{h}x{w}: {e}");
        assert!(e.found.contains("48 data bytes"), "{e}");
    }
    // Rows that would overlap (row_step < width × point_step) are refused too.
    let m = pointcloud2(
        CDR_LE,
        (0, 0),
        "f",
        u32::MAX,
        u32::MAX,
        &f,
        false,
        12,
        48,
        &d,
    );
    assert_eq!(
        decode_point_cloud2(&m, u64::MAX).unwrap_err().field,
        "row_step"
    );
    let m = pointcloud2(CDR_LE, (0, 0), "f", 1, 4, &f, false, 12, 48, &d);
    let e = decode_point_cloud2(&m, 3).unwrap_err();
    assert_eq!(e.field, "width");
    assert!(e.expected.contains("at most 3 points"), "{e}");
    // A field outside point_step, a missing z, an unknown datatype.
    let m = pointcloud2(CDR_LE, (0, 0), "f", 1, 4, &f, false, 10, 40, &d);
    assert_eq!(decode_point_cloud2(&m, 10).unwrap_err().field, "point_step");
    let m = pointcloud2(CDR_LE, (0, 0), "f", 1, 4, &f[..2], false, 12, 48, &d);
    let e = decode_point_cloud2(&m, 10).unwrap_err();
    assert!(e.found.contains("none for z"), "{e}");
    let bad = vec![PF("x", 0, 9, 1), PF("y", 4, F32, 1), PF("z", 8, F32, 1)];
    let m = pointcloud2(CDR_LE, (0, 0), "f", 1, 4, &bad, false, 12, 48, &d);
    let e = decode_point_cloud2(&m, 10).unwrap_err();
    assert_eq!(
        (e.field.as_str(), e.found.as_str()),
        ("fields[0].datatype", "9")
    );
    // A fields count no message could hold.
    let mut m = Hand::new(CDR_LE);
    m.header(0, 0, "f").u32(1).u32(1).u32(1 << 30);
    let e = decode_point_cloud2(&m.b, 10).unwrap_err();
    assert_eq!(e.field, "fields");
}

#[test]
fn the_encoder_writes_the_bytes_the_msg_definition_gives() {
    let xyz = [[1.0f32, 2.0, 3.0], [-4.5, 5.25, 6.0]];
    let inten = [10.0f32, 20.0];
    let stamp = Stamp {
        sec: 1_700_000_000,
        nanosec: 5,
    };
    for with_i in [false, true] {
        let mut f = xyz_fields(F32);
        if with_i {
            f.push(PF("intensity", 12, F32, 1));
        }
        let step = if with_i { 16 } else { 12 };
        let pts: Vec<Vec<f64>> = xyz
            .iter()
            .zip(inten)
            .map(|(p, i)| vec![p[0] as f64, p[1] as f64, p[2] as f64, i as f64])
            .collect();
        let d = point_data(&pts, 2, &f, step, 2 * step, false);
        let want = pointcloud2(
            CDR_LE,
            (stamp.sec, stamp.nanosec),
            "base",
            1,
            2,
            &f,
            false,
            step as u32,
            2 * step as u32,
            &d,
        );
        let got = encode_point_cloud2(stamp, "base", &xyz, with_i.then_some(&inten[..]));
        assert_eq!(got, want, "intensity {with_i}");
    }
}

fn pose(frame: &str, child: &str, cov: Option<[f64; 36]>) -> PoseMsg {
    PoseMsg {
        stamp: Stamp {
            sec: 42,
            nanosec: 7,
        },
        frame_id: frame.into(),
        child_frame_id: child.into(),
        position_m: [1.5, -2.25, 300.125],
        orientation_xyzw: [0.0, 0.0, 0.6, 0.8],
        covariance: cov,
    }
}

fn hand_pose_stamped(enc: [u8; 2], p: &PoseMsg) -> Vec<u8> {
    let mut h = Hand::new(enc);
    h.header(p.stamp.sec, p.stamp.nanosec, &p.frame_id);
    for v in p.position_m.iter().chain(&p.orientation_xyzw) {
        h.f64(*v);
    }
    h.b
}

fn hand_odometry(enc: [u8; 2], p: &PoseMsg, twist: [f64; 6]) -> Vec<u8> {
    let mut h = Hand::new(enc);
    h.header(p.stamp.sec, p.stamp.nanosec, &p.frame_id)
        .string(&p.child_frame_id);
    for v in p.position_m.iter().chain(&p.orientation_xyzw) {
        h.f64(*v);
    }
    for v in p.covariance.unwrap_or([0.0; 36]) {
        h.f64(v);
    }
    for v in twist {
        h.f64(v);
    }
    for k in 0..36 {
        h.f64(-(k as f64));
    }
    h.b
}

#[test]
fn pose_stamped_from_hand_built_bytes_in_every_encapsulation() {
    // Frames of 1..8 characters move the doubles across every alignment.
    for frame in ["m", "ma", "map", "odom", "world", "map_utm", "site_utm"] {
        let p = pose(frame, "", None);
        for enc in [CDR_LE, CDR_BE, CDR2_LE, CDR2_BE] {
            let b = hand_pose_stamped(enc, &p);
            assert_eq!(decode_pose_stamped(&b).unwrap(), p, "{frame} {enc:?}");
        }
    }
}

#[test]
fn odometry_from_hand_built_bytes_in_every_encapsulation() {
    let cov: [f64; 36] = std::array::from_fn(|k| k as f64 * 0.5);
    for (frame, child) in [("odom", "base_link"), ("map", "b"), ("", "")] {
        let p = pose(frame, child, Some(cov));
        for enc in [CDR_LE, CDR_BE, CDR2_LE, CDR2_BE] {
            let b = hand_odometry(enc, &p, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
            assert_eq!(decode_odometry(&b).unwrap(), p, "{frame} {enc:?}");
        }
    }
}

#[test]
fn every_prefix_of_a_pose_message_is_an_error() {
    let p = pose("odom", "base_link", Some([0.25; 36]));
    let b = hand_odometry(CDR_LE, &p, [0.0; 6]);
    for cut in 0..b.len() {
        let e = decode_odometry(&b[..cut]).unwrap_err();
        assert!(e.offset <= cut, "cut {cut}: {e}");
    }
    let b = hand_pose_stamped(CDR_BE, &p);
    for cut in 0..b.len() {
        let e = decode_pose_stamped(&b[..cut]).unwrap_err();
        assert!(e.offset <= cut, "cut {cut}: {e}");
    }
    // A frame id that is not UTF-8.
    let mut h = Hand::new(CDR_LE);
    h.i32(0).u32(0).u32(3);
    h.b.extend_from_slice(&[0xff, 0xfe, 0]);
    let e = decode_pose_stamped(&h.b).unwrap_err();
    assert_eq!(e.field, "header.frame_id");
}

#[test]
fn pose_encoders_write_the_hand_built_bytes() {
    let cov: [f64; 36] = std::array::from_fn(|k| 1.0 / (k as f64 + 1.0));
    let p = pose("odom", "base_link", Some(cov));
    assert_eq!(encode_pose_stamped(&p), hand_pose_stamped(CDR_LE, &p));
    let mut want = hand_odometry(CDR_LE, &p, [0.0; 6]);
    // The encoder's twist covariance is zero (the hand one counts down).
    let n = want.len();
    want[n - 36 * 8..].fill(0);
    assert_eq!(encode_odometry(&p), want);
}

fn arb_pose() -> impl Strategy<Value = PoseMsg> {
    (
        any::<i32>(),
        0u32..1_000_000_000,
        "[a-z_/]{0,12}",
        "[a-z_]{0,12}",
        prop::array::uniform3(-1e7f64..1e7),
        prop::array::uniform4(-1.0f64..1.0),
        prop::option::of(prop::array::uniform32(-1e3f64..1e3)),
    )
        .prop_map(|(sec, nanosec, frame, child, p, q, c)| PoseMsg {
            stamp: Stamp { sec, nanosec },
            frame_id: frame,
            child_frame_id: child,
            position_m: p,
            orientation_xyzw: q,
            covariance: c.map(|c| std::array::from_fn(|k| c[k % 32] + k as f64)),
        })
}

proptest! {
    #[test]
    fn pose_stamped_round_trips(p in arb_pose()) {
        let want = PoseMsg { child_frame_id: String::new(), covariance: None, ..p.clone() };
        prop_assert_eq!(decode_pose_stamped(&encode_pose_stamped(&p)).unwrap(), want);
    }

    #[test]
    fn odometry_round_trips(p in arb_pose()) {
        let want = PoseMsg { covariance: Some(p.covariance.unwrap_or([0.0; 36])), ..p.clone() };
        prop_assert_eq!(decode_odometry(&encode_odometry(&p)).unwrap(), want);
    }

    #[test]
    fn point_clouds_round_trip(
        sec in any::<i32>(),
        frame in "[a-z_]{0,10}",
        xyz in prop::collection::vec(prop::array::uniform3(-1e5f32..1e5), 0..50),
        with_i in any::<bool>(),
    ) {
        let inten: Vec<f32> = (0..xyz.len()).map(|k| k as f32 * 1.5).collect();
        let b = encode_point_cloud2(Stamp { sec, nanosec: 1 }, &frame, &xyz, with_i.then_some(&inten[..]));
        let c = decode_point_cloud2(&b, 1000).unwrap();
        prop_assert_eq!(c.stamp, Stamp { sec, nanosec: 1 });
        prop_assert_eq!(c.frame_id, frame);
        prop_assert_eq!((c.height, c.width), (1, xyz.len() as u32));
        let want: Vec<[f64; 3]> = xyz.iter().map(|p| p.map(f64::from)).collect();
        prop_assert_eq!(c.xyz, want);
        prop_assert_eq!(c.intensity, with_i.then_some(inten));
    }
}

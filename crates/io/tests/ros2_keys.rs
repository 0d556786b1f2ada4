//! rmw_zenoh key expressions, type names and hashes, and the schema texts of the MCAP log.

use cutmap_io::ros2::{
    check_type_hash, data_key, parse_data_key, subscription_key, MsgType, TYPE_HASH_NOT_SUPPORTED,
};

#[test]
fn data_keys_round_trip_with_topics_of_several_segments() {
    for ty in MsgType::ALL {
        for topic in [
            "/points",
            "/lidar/points",
            "/robot1/sensors/front/lidar/points",
        ] {
            for domain in [0u32, 42, 232] {
                let k = data_key(domain, topic, ty);
                assert_eq!(
                    k,
                    format!(
                        "{domain}/{}/{}/{}",
                        &topic[1..],
                        ty.dds_name(),
                        ty.type_hash()
                    )
                );
                let p = parse_data_key(&k).unwrap();
                assert_eq!(p.domain, domain);
                assert_eq!(p.topic, topic);
                assert_eq!(p.type_name, ty.dds_name());
                assert_eq!(p.type_hash, ty.type_hash());
                assert_eq!(p.msg_type(), Some(ty));
            }
        }
    }
    // A topic given without its leading '/' gives the same key.
    assert_eq!(
        data_key(0, "a/b", MsgType::Odometry),
        data_key(0, "/a/b", MsgType::Odometry)
    );
}

#[test]
fn a_key_captured_from_rmw_zenoh_parses() {
    // As published by a Jazzy TurtleBot3 on rmw_zenoh (domain 0, topic /odom).
    let k = "0/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";
    let p = parse_data_key(k).unwrap();
    assert_eq!((p.domain, p.topic.as_str()), (0, "/odom"));
    assert_eq!(p.msg_type(), Some(MsgType::Odometry));
    assert!(check_type_hash(MsgType::Odometry, &p.type_hash).is_ok());
}

#[test]
fn subscription_keys_accept_any_hash() {
    assert_eq!(
        subscription_key(3, "/lidar/points", MsgType::PointCloud2),
        "3/lidar/points/sensor_msgs::msg::dds_::PointCloud2_/*"
    );
}

#[test]
fn malformed_keys_are_refused_with_a_reason() {
    for (k, why) in [
        (
            "0/points/sensor_msgs::msg::dds_::PointCloud2_",
            "3 segment(s)",
        ),
        ("zero/a/T/H", "domain \"zero\""),
        ("0//a/T/H", "empty segment 2"),
        ("0/a/T/", "empty segment 4"),
        ("-1/a/T/H", "not a number"),
    ] {
        let e = parse_data_key(k).unwrap_err();
        assert!(e.contains(why) && e.contains(k), "{k}: {e}");
    }
}

#[test]
fn type_hashes_accept_rihs01_and_humble_and_refuse_others() {
    for ty in MsgType::ALL {
        let h = ty.type_hash();
        assert!(h.starts_with("RIHS01_") && h.len() == 7 + 64, "{h}");
        assert!(h[7..]
            .bytes()
            .all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase()));
        assert_eq!(check_type_hash(ty, h), Ok(()));
        assert_eq!(check_type_hash(ty, TYPE_HASH_NOT_SUPPORTED), Ok(()));
        for other in MsgType::ALL.into_iter().filter(|o| *o != ty) {
            let e = check_type_hash(ty, other.type_hash()).unwrap_err();
            assert!(e.contains(h) && e.contains(other.type_hash()), "{e}");
        }
        let e = check_type_hash(ty, "RIHS01_00").unwrap_err();
        assert!(e.contains(ty.ros_name()), "{e}");
    }
    assert_eq!(
        MsgType::PointCloud2.type_hash(),
        "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"
    );
}

#[test]
fn names_map_both_ways() {
    for ty in MsgType::ALL {
        assert_eq!(MsgType::from_ros_name(ty.ros_name()), Some(ty));
        assert_eq!(MsgType::from_dds_name(ty.dds_name()), Some(ty));
        let short = ty.ros_name().replace("/msg/", "/");
        assert_eq!(MsgType::from_ros_name(&short), Some(ty));
        let (pkg, name) = ty.ros_name().split_once("/msg/").unwrap();
        assert_eq!(ty.dds_name(), format!("{pkg}::msg::dds_::{name}_"));
    }
    assert_eq!(MsgType::from_ros_name("sensor_msgs/msg/Image"), None);
    assert_eq!(MsgType::from_dds_name("sensor_msgs/msg/PointCloud2"), None);
}

/// The primitive types of the ROS 2 interface definition language.
const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

#[test]
fn schema_texts_define_every_type_they_use_once() {
    let sep = format!("\n{}\nMSG: ", "=".repeat(80));
    for ty in MsgType::ALL {
        let text = ty.schema_text();
        let mut sections: Vec<(String, &str)> = Vec::new();
        let mut parts = text.split(sep.as_str());
        let top = parts.next().unwrap();
        sections.push((ty.ros_name().replace("/msg/", "/"), top));
        for p in parts {
            let (name, body) = p.split_once('\n').unwrap();
            sections.push((name.to_string(), body));
        }
        let defined: Vec<&str> = sections.iter().map(|(n, _)| n.as_str()).collect();
        for (i, n) in defined.iter().enumerate() {
            assert!(!defined[i + 1..].contains(n), "{ty:?}: {n} defined twice");
        }
        let mut used = Vec::new();
        for (name, body) in &sections {
            for line in body.lines() {
                let line = line.split('#').next().unwrap().trim();
                if line.is_empty() || line.contains('=') {
                    continue; // comment or constant
                }
                let t = line.split_whitespace().next().unwrap();
                let base = t.split('[').next().unwrap();
                if PRIMITIVES.contains(&base) {
                    continue;
                }
                assert!(base.contains('/'), "{ty:?} {name}: unqualified type {base}");
                assert!(
                    defined.contains(&base),
                    "{ty:?}: {base} used in {name}, not defined"
                );
                used.push(base.to_string());
            }
        }
        for d in &defined[1..] {
            assert!(
                used.iter().any(|u| u == d),
                "{ty:?}: {d} defined, never used"
            );
        }
    }
    assert!(MsgType::PointCloud2
        .schema_text()
        .contains("\nuint8[] data\n"));
    assert!(MsgType::Odometry
        .schema_text()
        .contains("MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance\n"));
}

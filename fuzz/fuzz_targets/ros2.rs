//! Fuzzes the ROS 2 message decoders (PointCloud2, PoseStamped, Odometry): any bytes must
//! give a message or a `DecodeError`, never a panic or an allocation a header merely claims.
#![no_main]

use cutmap_io::ros2::{decode_odometry, decode_point_cloud2, decode_pose_stamped};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    cutmap_io_fuzz::init();
    if let Ok(c) = decode_point_cloud2(data, 1 << 20) {
        // Every point the header announces is accounted for.
        let n = c.xyz.len() as u64 + c.nan_points + c.infinite_points;
        assert_eq!(n, u64::from(c.height) * u64::from(c.width));
    }
    let _ = decode_pose_stamped(data);
    let _ = decode_odometry(data);
});

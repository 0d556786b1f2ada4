#!/usr/bin/env python3
"""An independent ROS 2 publisher for cutmap live's tests: no ROS install and none of
cutmap's code. It encodes sensor_msgs/msg/PointCloud2 and geometry_msgs/msg/PoseStamped
by hand from the ROS 2 message definitions (XCDR1, as rmw_zenoh's Fast-CDR writes them)
and puts them on the keys rmw_zenoh uses, with the Python `eclipse-zenoh` package.

Message definitions (ROS 2 Jazzy):
  builtin_interfaces/Time: int32 sec, uint32 nanosec
  std_msgs/Header: Time stamp, string frame_id
  sensor_msgs/PointField: string name, uint32 offset, uint8 datatype, uint32 count
  sensor_msgs/PointCloud2: Header header, uint32 height, uint32 width, PointField[] fields,
      bool is_bigendian, uint32 point_step, uint32 row_step, uint8[] data, bool is_dense
  geometry_msgs/PoseStamped: Header header, Pose pose
  geometry_msgs/Pose: Point position (float64 x y z), Quaternion orientation (float64 x y z w)
CDR: every primitive aligned to its size counted from the end of the 4-byte
encapsulation header (00 01 = little endian, 00 00 = big endian); strings are a uint32
length counting the terminating NUL, the bytes, the NUL; sequences a uint32 count.

Usage: ros2_publisher.py JOB.json   (the job is written by crates/live/tests/zenoh_python.rs)
"""
import json
import math
import os
import struct
import sys
import time

import zenoh

POINTCLOUD2 = "sensor_msgs::msg::dds_::PointCloud2_"
POSE_STAMPED = "geometry_msgs::msg::dds_::PoseStamped_"
# ROS 2 Jazzy type hashes (REP 2011 RIHS01), as `ros2 topic info -v` prints them.
PC2_HASH = "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"
POSE_HASH = "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"

FLOAT32, FLOAT64, UINT16 = 7, 8, 4


class Cdr:
    """A CDR writer: `big` selects the encapsulation and the byte order."""

    def __init__(self, big=False):
        self.big = big
        self.e = ">" if big else "<"
        self.b = bytearray(b"\x00\x00\x00\x00" if big else b"\x00\x01\x00\x00")

    def align(self, n):
        pos = len(self.b) - 4
        self.b += b"\x00" * ((n - pos % n) % n)

    def u8(self, v):
        self.b += struct.pack("B", v)

    def u32(self, v):
        self.align(4)
        self.b += struct.pack(self.e + "I", v)

    def i32(self, v):
        self.align(4)
        self.b += struct.pack(self.e + "i", v)

    def f64(self, v):
        self.align(8)
        self.b += struct.pack(self.e + "d", v)

    def string(self, s):
        raw = s.encode() + b"\x00"
        self.u32(len(raw))
        self.b += raw

    def header(self, stamp_ns, frame_id):
        self.i32(stamp_ns // 1_000_000_000)
        self.u32(stamp_ns % 1_000_000_000)
        self.string(frame_id)


def pose_stamped(stamp_ns, position, quat_xyzw):
    c = Cdr()
    c.header(stamp_ns, "roadway")
    for v in list(position) + list(quat_xyzw):
        c.f64(v)
    return bytes(c.b)


def point_cloud2(stamp_ns, points, variant):
    """points: list of (x, y, z) floats, or None for a point with no return (NaN)."""
    big = variant == "big_endian"
    e = ">" if big else "<"
    fields = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32)]
    step, fmt = 12, "fff"
    if variant == "f64":
        fields = [("x", 0, FLOAT64), ("y", 8, FLOAT64), ("z", 16, FLOAT64)]
        step, fmt = 24, "ddd"
    elif variant == "intensity_padded":
        # x y z float32, 4 bytes of padding, intensity uint16, 2 bytes of padding.
        fields = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32), ("intensity", 16, UINT16)]
        step = 20
    height = 1
    width = len(points)
    row_pad = 0
    if variant in ("padded_rows", "organised_nan"):
        height = 8
        width = math.ceil(len(points) / height)
        points = points + [None] * (height * width - len(points))
        row_pad = 7 if variant == "padded_rows" else 0
    row_step = width * step + row_pad
    data = bytearray()
    nan = float("nan")
    for r in range(height):
        for col in range(width):
            p = points[r * width + col]
            xyz = (nan, nan, nan) if p is None else p
            if variant == "intensity_padded":
                rec = struct.pack(e + "fff", *xyz) + b"\x00" * 4 + struct.pack(e + "H", 1000 + col % 7) + b"\x00" * 2
            else:
                rec = struct.pack(e + fmt, *xyz)
            data += rec
        data += b"\xab" * row_pad
    c = Cdr(big)
    c.header(stamp_ns, "lidar")
    c.u32(height)
    c.u32(width)
    c.u32(len(fields))
    for name, off, dt in fields:
        c.string(name)
        c.u32(off)
        c.u8(dt)
        c.u32(1)
    c.u8(1 if big else 0)
    c.u32(step)
    c.u32(row_step)
    c.u32(len(data))
    c.b += data
    c.u8(0)  # is_dense: false (NaN points may be present)
    return bytes(c.b)


def read_points(path, nan_every):
    raw = open(path, "rb").read()
    n = len(raw) // 24
    pts = [struct.unpack_from("<ddd", raw, 24 * i) for i in range(n)]
    if nan_every:
        out = []
        for i, p in enumerate(pts):
            out.append(p)
            if i % nan_every == 0:
                out.append(None)
        return out
    return pts


def events(path):
    try:
        with open(path) as f:
            return sum(1 for _ in f)
    except FileNotFoundError:
        return 0


def main():
    job = json.load(open(sys.argv[1]))
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps([job["endpoint"]]))
    conf.insert_json5("listen/endpoints", json.dumps([]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    d = job["domain"]
    cloud_key = f"{d}/{job['cloud_topic'].lstrip('/')}/{POINTCLOUD2}/{PC2_HASH}"
    pose_key = f"{d}/{job['pose_topic'].lstrip('/')}/{POSE_STAMPED}/{POSE_HASH}"
    bad_key = f"{d}/{job['cloud_topic'].lstrip('/')}/{POINTCLOUD2}/RIHS01_{'0' * 64}"
    time.sleep(1.0)  # the session reaches cutmap's subscriber
    handled = 0
    for s in job["scans"]:
        v = s["variant"]
        pts = read_points(s["points"], 5 if v == "organised_nan" else 0)
        stamp = s["stamp_ns"]
        session.put(pose_key, pose_stamped(stamp, s["position_m"], s["quaternion_xyzw"]))
        msg = point_cloud2(stamp, pts, v)
        if v == "cut_short":
            msg = msg[: len(msg) // 2]
        key = bad_key if v == "wrong_hash" else cloud_key
        session.put(key, msg)
        print(f"published {v}: {len(msg)} bytes on {key}", flush=True)
        if v == "wrong_hash":
            continue  # refused at cutmap's door: no event
        handled += 1
        deadline = time.time() + job["wait_s"]
        while events(job["events"]) < handled:
            if time.time() > deadline:
                print(f"cutmap live did not handle scan {handled} within {job['wait_s']} s", file=sys.stderr)
                sys.exit(2)
            time.sleep(0.05)
    session.close()


if __name__ == "__main__":
    main()

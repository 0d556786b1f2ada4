#!/usr/bin/env python3
"""Reads MCAP files with readers nobody here wrote (PyPI `mcap` and `mcap-ros2-support`),
decodes every message with the schema the file carries, and prints one JSON line per file:
its message count, and per topic the count and a checksum of decoded values (the sum of the
PointCloud2 widths, of the PoseStamped and of the Odometry position x).

Usage: mcap_check.py FILE.mcap [FILE.mcap ...]
Needs: pip install mcap mcap-ros2-support. Exits non-zero if a file cannot be read or a
message cannot be decoded.
"""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def check(path):
    topics = {}
    total = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            t = topics.setdefault(
                channel.topic, {"schema": schema.name, "messages": 0, "sum": 0.0}
            )
            t["messages"] += 1
            total += 1
            if schema.name == "sensor_msgs/msg/PointCloud2":
                t["sum"] += decoded.width
            elif schema.name == "geometry_msgs/msg/PoseStamped":
                t["sum"] += decoded.pose.position.x
            elif schema.name == "nav_msgs/msg/Odometry":
                t["sum"] += decoded.pose.pose.position.x
    return {"file": path, "messages": total, "topics": topics}


def main():
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    for path in sys.argv[1:]:
        print(json.dumps(check(path), sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())

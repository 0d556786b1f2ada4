#!/usr/bin/env bash
# Independent validation of cutmap-io's files: Python readers and writers that no one here
# wrote (plyfile, laspy + lazrs, pypcd4; mcap + mcap-ros2-support for the ROS 2 logs, through
# .ci/mcap_check.py) read what cutmap-io writes and write what it reads. Installs its own
# Python packages from PyPI.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== io validation (plyfile, laspy, lazrs, pypcd4, mcap, mcap-ros2-support)"
python3 -m pip install -q --disable-pip-version-check plyfile laspy lazrs numpy pypcd4 \
    mcap mcap-ros2-support
cargo test --workspace --test python_validate -- --ignored --nocapture
cargo test --workspace --test ros2_log python -- --ignored --nocapture

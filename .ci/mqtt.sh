#!/usr/bin/env bash
# What a machine publishes to MQTT, through Debian's Mosquitto (started by each test itself
# on a loopback port, with a password file and an ACL) and Python's paho-mqtt from PyPI;
# and two offices sharing a site's ingest from that broker (crates/office/tests/mqtt.rs).
# Usage: .ci/mqtt.sh
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v mosquitto >/dev/null 2>&1 && ! [ -x /usr/sbin/mosquitto ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mosquitto >/dev/null
fi
export PATH="$PATH:/usr/sbin"
# --workspace: the same features as the test step, so nothing is built again.
cargo test --workspace --test mqtt -- --ignored

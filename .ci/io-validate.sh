#!/usr/bin/env bash
# Independent validation of cutmap-io's point-cloud files: Python readers and writers that no
# one here wrote (plyfile, laspy + lazrs, pypcd4) read what cutmap-io writes and write what it
# reads. Installs its own Python packages from PyPI.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== io validation (plyfile, laspy, lazrs, pypcd4)"
python3 -m pip install -q --disable-pip-version-check plyfile laspy lazrs numpy pypcd4
cargo test --workspace --test python_validate -- --ignored --nocapture

#!/usr/bin/env bash
# Runs every fuzz target of fuzz/ for a short time on the committed corpus (FUZZ_SECONDS
# each, default 20; 11 targets, so about 4 minutes of fuzzing after the build). New inputs
# go to a scratch corpus under target/, never into fuzz/corpus. A crash, a panic that
# escapes cutmap-io, an allocation over 2 GB or a leak fails the step (libFuzzer exits
# non-zero and leaves the input in fuzz/artifacts/).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${FUZZ_SECONDS:-20}"
# cargo-fuzz needs nightly flags (-Zsanitizer): the stable toolchain accepts them with
# RUSTC_BOOTSTRAP=1.
export RUSTC_BOOTSTRAP=1
if ! cargo fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi
# target → corpus folder (cli_paths takes the mixed corpus: its first byte picks the
# extension, the rest is the file).
targets="ply:ply pcd:pcd xyz:xyz polar:polar las:las e57:e57 mcap:mcap ros2:ros2 dxf:dxf auto:auto cli_paths:auto"
(cd fuzz && cargo fuzz build -O)
start=$SECONDS
for pair in $targets; do
    t="${pair%%:*}"
    c="${pair##*:}"
    work="target/fuzz-corpus/$t"
    mkdir -p "$work"
    echo "== fuzz $t (${seconds} s, corpus fuzz/corpus/$c)"
    log="target/fuzz-$t.log"
    if ! (cd fuzz && cargo fuzz run -O "$t" "../$work" "corpus/$c" -- \
        -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1) \
        >"$log" 2>&1; then
        tail -n 40 "$log"
        echo "fuzz target $t failed (input in fuzz/artifacts/$t/)"
        exit 1
    fi
    grep -E "^stat::(number_of_executed_units|peak_rss_mb)" "$log" || true
done
echo "== fuzzing took $((SECONDS - start)) s for $(echo $targets | wc -w) targets"

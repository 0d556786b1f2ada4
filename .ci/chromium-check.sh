#!/usr/bin/env bash
# Loads an HTML report in headless Chromium and fails on any console message (the report
# has no scripts, so any console message is an error: a blocked resource, a bad URI …).
# Installs Debian's chromium if it is missing.
# Usage: .ci/chromium-check.sh path/to/report.html
set -euo pipefail
html="${1:?usage: chromium-check.sh REPORT.html}"
html="$(cd "$(dirname "$html")" && pwd)/$(basename "$html")"
if ! command -v chromium >/dev/null 2>&1; then
    echo "chromium-check: installing chromium"
    apt-get update -qq && apt-get install -y -qq chromium >/dev/null
fi
profile="$(mktemp -d)"
log="$(mktemp)"
dom="$(mktemp)"
trap 'rm -rf "$profile" "$log" "$dom"' EXIT
timeout 120 chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --enable-logging=stderr --v=0 \
    --dump-dom "file://$html" >"$dom" 2>"$log" || {
    echo "chromium-check: chromium failed"; cat "$log"; exit 1; }
if grep -E "CONSOLE|Uncaught|Not allowed to load" "$log"; then
    echo "chromium-check: console errors in $html"
    exit 1
fi
if ! grep -q "</html>" "$dom"; then
    echo "chromium-check: no DOM dumped"; cat "$log"; exit 1
fi
imgs_in=$(grep -o "<img " "$html" | wc -l)
imgs_dom=$(grep -o "<img " "$dom" | wc -l)
if [ "$imgs_in" != "$imgs_dom" ]; then
    echo "chromium-check: $imgs_in images in the file, $imgs_dom in the DOM"; exit 1
fi
echo "chromium-check: $html loaded, $imgs_dom images, no console errors"

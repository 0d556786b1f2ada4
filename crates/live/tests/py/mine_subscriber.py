#!/usr/bin/env python3
"""An independent reader of cutmap's message set (docs/messages.md) for cutmap live's
tests: none of cutmap's code, only the Python `eclipse-zenoh` package and `json`. It
subscribes to a site's keys, waits for the machine's last scan, then asks the machine's
history queryable (since=0, since=3, last, and a malformed since) and its cells queryable
(a chainage range, and one the wrong way round), and writes everything it received, as
text, to the job's output file.

Usage: mine_subscriber.py JOB.json   (written by crates/live/tests/publish_python.rs)
"""
import json
import sys
import time

import zenoh


def main():
    job = json.load(open(sys.argv[1]))
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("connect/endpoints", json.dumps([job["endpoint"]]))
    conf.insert_json5("listen/endpoints", json.dumps([]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    live = []

    def on_sample(sample):
        live.append({"key": str(sample.key_expr), "text": sample.payload.to_bytes().decode("utf-8")})

    sub = session.declare_subscriber(job["subscribe"], on_sample)

    def last_scan_seen():
        for m in list(live):
            msg = json.loads(m["text"])
            if msg["kind"] == "scan" and msg["body"]["map_scan"] == job["scans"]:
                return True
        return False

    deadline = time.time() + job["timeout_s"]
    while not last_scan_seen():
        if time.time() > deadline:
            sys.exit("the machine's last scan message did not come")
        time.sleep(0.1)
    # The window and plan after it.
    time.sleep(2.0)

    def ask(selector):
        out = []
        for r in session.get(selector, consolidation=zenoh.ConsolidationMode.NONE, timeout=10.0):
            if r.ok is not None:
                out.append({"key": str(r.ok.key_expr), "text": r.ok.payload.to_bytes().decode("utf-8")})
            else:
                out.append({"error": r.err.payload.to_bytes().decode("utf-8")})
        return out

    h = job["history"]
    result = {
        "live": live,
        "since0": ask(h + "?since=0"),
        "since3": ask(h + "?since=3"),
        "last": ask(h + "?last"),
        "bad": ask(h + "?since=abc"),
        # The cells of 6-8 m on request, and a range the wrong way round.
        "cells": ask(job["cells"] + "?from=6;to=8"),
        "cells_bad": ask(job["cells"] + "?from=7;to=5"),
        "cells_twice": ask(job["cells"] + "?from=6;to=8;from=1"),
    }
    sub.undeclare()
    session.close()
    with open(job["out"], "w") as f:
        json.dump(result, f)


main()

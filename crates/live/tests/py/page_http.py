#!/usr/bin/env python3
"""The operator's page through Python's own HTTP client (http.client and socket, no
cutmap code): what it must refuse, bad input, and a password guesser while the twin's
scans arrive.

Usage: page_http.py BASE_URL STATE_DIR OPERATOR:PASSWORD VIEWER:PASSWORD
Prints a JSON summary on success; exits 1 with the reason on the first failure.
"""
import http.client
import json
import socket
import sys
import time
import urllib.parse

base, state_dir, op, viewer = sys.argv[1:5]
u = urllib.parse.urlsplit(base)
HOST, PORT = u.hostname, u.port


def fail(msg):
    print("page_http: FAIL: " + msg, file=sys.stderr)
    sys.exit(1)


def req(method, path, body=None, cookie=None, headers=None, source=None):
    c = http.client.HTTPConnection(HOST, PORT, timeout=30,
                                   source_address=(source, 0) if source else None)
    h = dict(headers or {})
    if cookie:
        h["Cookie"] = cookie
    if body is not None and not isinstance(body, bytes):
        body = json.dumps(body).encode()
        h.setdefault("Content-Type", "application/json")
    c.request(method, path, body=body, headers=h)
    r = c.getresponse()
    data = r.read()
    out = (r.status, {k.lower(): v for k, v in r.getheaders()}, data)
    c.close()
    return out


def expect(status, got, what):
    if got[0] != status:
        fail(f"{what}: status {got[0]}, expected {status}: {got[2][:300]!r}")
    return got


def login(user, password):
    r = req("POST", "/api/login", {"user": user, "password": password})
    if r[0] != 200:
        fail(f"login {user}: status {r[0]}: {r[2][:200]!r}")
    cookie = r[1]["set-cookie"].split(";")[0]
    attrs = r[1]["set-cookie"]
    if "HttpOnly" not in attrs or "SameSite=Strict" not in attrs:
        fail(f"session cookie lacks HttpOnly/SameSite: {attrs}")
    return cookie, json.loads(r[2])


def handled():
    """Scans the live process has handled (mapped, rejected or refused)."""
    with open(f"{state_dir}/state.json") as f:
        c = json.load(f)["counters"]
    return c["scans_mapped"] + c["scans_rejected"] + c["scans_refused"]


def raw(data, read=True):
    s = socket.create_connection((HOST, PORT), timeout=10)
    try:
        s.sendall(data)
        if not read:
            return b""
        out = b""
        while True:
            try:
                b = s.recv(65536)
            except (ConnectionResetError, socket.timeout):
                break
            if not b:
                break
            out += b
            if b"\r\n\r\n" in out:
                break
        return out
    finally:
        s.close()


summary = {}

# Anonymous: the page itself, nothing else.
r = expect(200, req("GET", "/"), "GET /")
csp = r[1].get("content-security-policy", "")
if "default-src 'none'" not in csp or "connect-src 'self'" not in csp:
    fail(f"GET /: content-security-policy {csp!r}")
if json.loads(expect(200, req("GET", "/api/me"), "anonymous /api/me")[2])["user"] is not None:
    fail("anonymous /api/me names a user")
for m, p in [("GET", "/api/state"), ("GET", "/api/events"), ("GET", "/api/map"),
             ("GET", "/api/geometry")]:
    expect(401, req(m, p), f"anonymous {m} {p}")
expect(401, req("POST", "/api/plan/approve", {"plan_id": 1}), "anonymous approve")
expect(401, req("POST", "/api/plan/abort"), "anonymous abort")
expect(401, req("GET", "/api/state", cookie="cutmap_session=" + "0" * 64), "made-up session")
r = expect(421, req("GET", "/", headers={"Host": f"rebound.example:{PORT}"}), "another Host")
if b"not this page" not in r[2]:
    fail(f"another Host: {r[2]!r}")

# Wrong passwords and unknown users.
opu, opp = op.split(":", 1)
viu, vip = viewer.split(":", 1)
r = expect(401, req("POST", "/api/login", {"user": opu, "password": opp + "x"}), "wrong password")
if b"wrong user or password" not in r[2]:
    fail(f"wrong password: {r[2]!r}")
expect(401, req("POST", "/api/login", {"user": "nobody", "password": "x"}), "unknown user")

# A viewer sees and may not command.
vc, vme = login(viu, vip)
if vme["role"] != "viewer":
    fail(f"viewer's role {vme}")
s = json.loads(expect(200, req("GET", "/api/state", cookie=vc), "viewer state")[2])
if s.get("format") != 5:
    fail(f"state format {s.get('format')}")
g = json.loads(expect(200, req("GET", "/api/geometry", cookie=vc), "viewer geometry")[2])
m = expect(200, req("GET", "/api/map?since=0", cookie=vc), "viewer map")[2]
ver, nu, rows = [int.from_bytes(m[i:i + 4], "little") for i in (0, 4, 8)]
if nu != g["u_bins"] or len(m) != 12 + rows * (4 + 2 * nu) or rows == 0:
    fail(f"map: u_bins {nu} rows {rows} bytes {len(m)} (geometry u_bins {g['u_bins']})")
again = expect(200, req("GET", f"/api/map?since={ver}", cookie=vc), "map since")[2]
summary["map_rows"] = rows
summary["map_bytes_unchanged_since"] = len(again)
csrf = {"X-Cutmap-Csrf": vme["csrf"]}
r = expect(403, req("POST", "/api/plan/approve", {"plan_id": 1}, vc, csrf), "viewer approve")
if b"viewer" not in r[2]:
    fail(f"viewer approve: {r[2]!r}")
expect(403, req("POST", "/api/plan/abort", None, vc, csrf), "viewer abort")

# An operator, without the CSRF header, and for a plan that is not the newest.
oc, ome = login(opu, opp)
expect(403, req("POST", "/api/plan/approve", {"plan_id": 1}, oc), "approve without csrf")
r = expect(409, req("POST", "/api/plan/approve", {"plan_id": 999999}, oc,
                    {"X-Cutmap-Csrf": ome["csrf"]}), "approve of another plan")
summary["approve_other_plan"] = json.loads(r[2])["error"]

# Logging out needs the session's CSRF token (another site cannot log the operator out).
tc, tme = login(viu, vip)
expect(403, req("POST", "/api/logout", cookie=tc), "logout without csrf")
expect(200, req("GET", "/api/state", cookie=tc), "session after a refused logout")
expect(204, req("POST", "/api/logout", cookie=tc, headers={"X-Cutmap-Csrf": tme["csrf"]}), "logout")
expect(401, req("GET", "/api/state", cookie=tc), "session after logout")

# An event stream ends with its session.
ec, eme = login(viu, vip)
sc = http.client.HTTPConnection(HOST, PORT, timeout=20)
sc.request("GET", "/api/events", headers={"Cookie": ec})
er = sc.getresponse()
if er.status != 200 or "text/event-stream" not in (er.getheader("Content-Type") or ""):
    fail(f"events: {er.status} {er.getheader('Content-Type')}")
expect(204, req("POST", "/api/logout", cookie=ec, headers={"X-Cutmap-Csrf": eme["csrf"]}),
       "logout of a streaming session")
t0 = time.time()
try:
    er.read()
except socket.timeout:
    fail("the event stream of a logged-out session stayed open")
summary["stream_ended_after_logout_s"] = round(time.time() - t0, 1)
sc.close()

# Bad input: each refused with a reason, the process answers on.
bad = {}
r = req("POST", "/api/login", b"not json", headers={"Content-Type": "application/json"})
bad["not_json"] = r[0]
r2 = req("POST", "/api/login", {"user": "a", "password": "b", "extra": 1})
bad["unknown_field"] = r2[0]
r3 = req("POST", "/api/login", b"x" * (64 * 1024), headers={"Content-Type": "application/json"})
bad["oversized"] = r3[0]
r4 = req("GET", "/api/map?since=abc", cookie=oc)
bad["bad_query"] = r4[0]
r5 = req("POST", "/api/plan/approve", {"plan_id": -3}, oc, {"X-Cutmap-Csrf": ome["csrf"]})
bad["negative_plan_id"] = r5[0]
for k, v in bad.items():
    if not 400 <= v < 500:
        fail(f"bad input {k}: status {v}")
if bad["oversized"] != 413:
    fail(f"oversized body: {bad['oversized']}, expected 413")
g1 = raw(b"\x16\x03\x01\x02\x00garbage that is not http\r\n\r\n")
g2 = raw(b"GET /" + b"A" * 300000 + b" HTTP/1.1\r\nHost: x\r\n\r\n")
g3 = raw(b"GET / HTTP/1.1\r\nHost: x\r\nContent-Length: nope\r\n\r\n")
bad["garbage"] = g1[:12].decode(errors="replace")
bad["huge_request_line"] = g2[:12].decode(errors="replace")
bad["bad_content_length"] = g3[:12].decode(errors="replace")
for k in ("garbage", "bad_content_length"):
    if not bad[k].startswith("HTTP/1.1 4"):
        fail(f"{k}: answered {bad[k]!r}")
if bad["huge_request_line"] and not bad["huge_request_line"].startswith("HTTP/1.1 4"):
    fail(f"huge request line: answered {bad['huge_request_line']!r}")
expect(200, req("GET", "/api/state", cookie=oc), "state after bad input")
summary["bad_input"] = bad
with open(f"{state_dir}/releases.jsonl") as f:
    if any(json.loads(line)["phase"] == "approved" for line in f if line.strip()):
        fail("a refused request approved a plan")

# A password guesser: hundreds of wrong passwords, while the scans go on.
before = handled()
t0 = time.time()
codes = {}
for i in range(300):
    r = req("POST", "/api/login", {"user": opu, "password": f"guess{i}"})
    codes[r[0]] = codes.get(r[0], 0) + 1
    if r[0] == 429 and "retry-after" not in r[1]:
        fail("429 without Retry-After")
    if r[0] == 200:
        fail(f"guess {i} logged in")
took = time.time() - t0
# Wait for at least two more scans to be mapped while the guesser is throttled.
deadline = time.time() + 60
while time.time() < deadline and handled() < before + 2:
    for _ in range(20):
        req("POST", "/api/login", {"user": opu, "password": "more"})
    time.sleep(0.2)
after = handled()
if after < before + 2:
    fail(f"scans handled {before} → {after} during the guessing: the scan processing stalled")
if codes.get(401, 0) > 12:
    fail(f"{codes.get(401)} passwords were checked of 300: the guesser is not slowed ({codes})")
if codes.get(429, 0) < 280:
    fail(f"only {codes.get(429, 0)} of 300 guesses refused unchecked: {codes}")
# The operator's own session still works.
expect(200, req("GET", "/api/state", cookie=oc), "operator's session after the guessing")

# The operator approves the newest plan; the next scan that changes it withdraws it.
oh = {"X-Cutmap-Csrf": ome["csrf"]}
deadline = time.time() + 60
pid = None
while time.time() < deadline and pid is None:
    cur = json.loads(req("GET", "/api/state", cookie=oc)[2])
    p = cur.get("plan")
    if p and p["phase"] == "planned" and cur.get("plan_pending") is None and p["commands"] > 0:
        r = req("POST", "/api/plan/approve", {"plan_id": p["plan_id"]}, oc, oh)
        if r[0] == 200:
            pid = p["plan_id"]
            continue
        if r[0] != 409:
            fail(f"approve: {r}")
    time.sleep(0.05)
if pid is None:
    fail("no plan could be approved")
r = expect(409, req("POST", "/api/plan/approve", {"plan_id": pid}, oc, oh), "approve twice")
summary["approved_plan"] = pid


def releases():
    with open(f"{state_dir}/releases.jsonl") as f:
        return [json.loads(line) for line in f if line.strip()]


deadline = time.time() + 60
while time.time() < deadline:
    w = [x for x in releases() if x["plan_id"] == pid and x["phase"] == "withdrawn"]
    if w:
        summary["withdrawn"] = w[0]["note"]
        break
    time.sleep(0.1)
else:
    fail(f"approved plan {pid} was not withdrawn by the scans after it: {releases()}")
r = expect(409, req("POST", "/api/plan/approve", {"plan_id": pid}, oc, oh), "approve a withdrawn plan")
summary["approve_withdrawn"] = json.loads(r[2])["error"]
summary["guesses"] = {"statuses": codes, "seconds": round(took, 2),
                      "scans_handled_before": before, "scans_handled_after": after}
# Guesses sent all at once, from another address: still only the free ones are checked.
import threading
burst = {}
lock = threading.Lock()


def guess(i):
    try:
        k = req("POST", "/api/login", {"user": viu, "password": f"burst{i}"},
                source="127.0.0.2")[0]
    except (OSError, http.client.HTTPException):
        k = "closed (connection cap)"
    with lock:
        burst[k] = burst.get(k, 0) + 1


ts = [threading.Thread(target=guess, args=(i,)) for i in range(100)]
for t in ts:
    t.start()
for t in ts:
    t.join()
summary["parallel_guesses"] = burst
if burst.get(401, 0) > 5 or burst.get(200, 0):
    fail(f"100 guesses at once: {burst}: more than the 5 free ones were checked")

# A flood of connections that never finish their request: the page keeps a bounded
# number open, closes the rest at once, and times the held ones out.
held = []
for _ in range(150):
    s = socket.create_connection((HOST, PORT), timeout=5)
    s.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n")
    held.append(s)
time.sleep(1.0)
closed = 0
for s in held:
    s.settimeout(0.05)
    try:
        if s.recv(1) == b"":
            closed += 1
    except (socket.timeout, BlockingIOError):
        pass
    except ConnectionResetError:
        closed += 1
summary["flood"] = {"opened": 150, "closed_at_once": closed}
if closed < 150 - 64:
    fail(f"of 150 held connections only {closed} were closed: no connection cap")
deadline = time.time() + 30
while time.time() < deadline:
    try:
        if req("GET", "/api/me")[0] == 200:
            break
    except OSError:
        pass
    time.sleep(0.5)
else:
    fail("the page did not answer again after the held connections")
summary["flood"]["answered_again_after_s"] = round(30 - (deadline - time.time()), 1)
for s in held:
    s.close()
print(json.dumps(summary))

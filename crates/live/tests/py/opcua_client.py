"""The controller's side of `cutmap live --opcua`, played by the Python `asyncua` package
(a client no one here wrote). Asserts as it goes; prints a JSON summary for the Rust test.

usage: opcua_client.py URL PKI_DIR MACHINE_TOML WORK_DIR OPERATOR:PW VIEWER:PW HEARTBEAT_TIMEOUT_S
       opcua_client.py URL - - - - - -        (anonymous read-only access)
"""

import asyncio
import json
import math
import os
import shutil
import socket
import sys
import time
import tomllib

from asyncua import Client, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256
from cryptography.x509.oid import ExtendedKeyUsageOID

URL, PKI, MACHINE, WORK, OPERATOR, VIEWER, HB_TIMEOUT = sys.argv[1:8]
HB_TIMEOUT = float(HB_TIMEOUT) if HB_TIMEOUT != "-" else 0.0
APP_URI = "urn:cutmap:test:plc"
NS_URI = "urn:cutmap:live"
summary = {}


def log(*a):
    print(*a, file=sys.stderr, flush=True)


async def make_cert():
    from pathlib import Path
    key, cert = Path(WORK) / "plc-key.pem", Path(WORK) / "plc-cert.der"
    await setup_self_signed_certificate(
        key, cert, APP_URI, socket.gethostname(), [ExtendedKeyUsageOID.CLIENT_AUTH],
        {"countryName": "DE", "organizationName": "cutmap tests", "commonName": "plc"},
    )
    return str(key), str(cert)


async def client(user=None, mode=ua.MessageSecurityMode.SignAndEncrypt, secure=True):
    c = Client(URL, timeout=10)
    c.application_uri = APP_URI
    if secure:
        await c.set_security(SecurityPolicyBasic256Sha256, CERT, KEY, mode=mode)
    if user:
        name, pw = user.split(":", 1)
        c.set_user(name)
        c.set_password(pw)
    return c


async def refused(coro, *codes):
    """The awaitable fails with one of the named status codes (or any Bad one)."""
    try:
        await coro
    except ua.UaStatusCodeError as e:
        name = type(e).__name__
        assert not codes or name in codes, f"expected {codes}, got {name}: {e}"
        return name
    except ua.UaError as e:
        # No endpoint of that kind: the client refuses before it asks.
        assert not codes, f"expected {codes}, got {type(e).__name__}: {e}"
        return f"{type(e).__name__}: {e}"
    except (ConnectionError, OSError, asyncio.TimeoutError, TimeoutError) as e:
        assert not codes, f"expected {codes}, got {type(e).__name__}: {e}"
        return type(e).__name__
    raise AssertionError(f"expected a refusal {codes}, it succeeded")


def slew_stroke(c, theta):
    h, r, phi = c["h1_m"], c["r1_m"], math.radians(c["phi1_deg"])
    length = lambda a: math.sqrt(h * h + r * r - 2 * h * r * math.cos(a))
    return length(phi + theta) - length(phi)


def lift_stroke(c, theta):
    h, r, phi = c["h2_m"], c["r2_m"], math.radians(c["phi2_deg"])
    length = lambda a: math.sqrt(h * h + r * r - 2 * h * r * math.cos(a))
    return length(phi + theta) - length(phi)


def head(b, t1, t2, d):
    # SPEC §5: L = a34 + d; x = a0 + a1 + cos θ1 (a2 + L cos θ2); y = sin θ1 (…); z = b123 + L sin θ2.
    L = b["a34_m"] + d
    reach = b["a2_m"] + L * math.cos(t2)
    return [b["a0_m"] + b["a1_m"] + math.cos(t1) * reach, math.sin(t1) * reach, b["b123_m"] + L * math.sin(t2)]


async def main():
    global KEY, CERT
    KEY, CERT = await make_cert()
    machine = tomllib.load(open(MACHINE, "rb"))
    boom, cyl = machine["boom"], machine["cylinders"]

    # 1. An unknown client certificate is refused and put aside; trusted once moved.
    before = set(os.listdir(os.path.join(PKI, "rejected")))
    summary["untrusted"] = await refused((await client(OPERATOR)).connect())
    rejected = [f for f in os.listdir(os.path.join(PKI, "rejected")) if f not in before]
    assert rejected, "the unknown certificate is not in rejected/"
    for f in rejected:
        shutil.move(os.path.join(PKI, "rejected", f), os.path.join(PKI, "trusted", f))
    log("client certificate trusted:", rejected)

    # 2. Anonymous (off by default), a wrong password, and no security at all: refused.
    summary["anonymous"] = await refused((await client(None)).connect())
    name = OPERATOR.split(":")[0]
    summary["wrong_password"] = await refused((await client(f"{name}:not-the-password")).connect())
    summary["no_security"] = await refused((await client(OPERATOR, secure=False)).connect())

    # 3. A viewer reads, and may neither write nor call.
    v = await client(VIEWER, mode=ua.MessageSecurityMode.Sign)
    await v.connect()
    ns = await v.get_namespace_index(NS_URI)
    node = lambda c, s: c.get_node(ua.NodeId(s, ns))
    scan = await node(v, "Cutmap.Detection.Scan").read_value()
    assert scan >= 1, scan
    summary["viewer_write"] = await refused(
        node(v, "Cutmap.Controller.Heartbeat").write_value(ua.DataValue(ua.Variant(1, ua.VariantType.UInt32))),
        "BadUserAccessDenied", "BadNotWritable")
    root = node(v, "Cutmap")
    summary["viewer_call"] = await refused(root.call_method(ua.QualifiedName("RequestPlan", ns)),
                                           "BadUserAccessDenied")
    await v.disconnect()

    # 4. The operator (the PLC): browse the model.
    c = await client(OPERATOR)
    await c.connect()
    objects = c.nodes.objects
    cutmap = await objects.get_child([f"{ns}:Cutmap"])
    children = sorted([(await n.read_browse_name()).Name for n in await cutmap.get_children()])
    for want in ["Boom", "Controller", "Detection", "Faults", "Guidance", "Plan", "Released", "Sections",
                 "RequestPlan", "ApprovePlan", "AcknowledgeSetpoint", "Abort"]:
        assert want in children, (want, children)
    det = await cutmap.get_child([f"{ns}:Detection"])
    det_names = sorted([(await n.read_browse_name()).Name for n in await det.get_children()])
    assert "UnderCells" in det_names and "UnderVolume_m3" in det_names, det_names
    summary["browsed"] = children

    # 5. The state after the twin's scans (the same as state.json: the Rust test compares).
    rd = lambda s: node(c, s).read_value()
    summary["scan"] = await rd("Cutmap.Detection.Scan")
    summary["under_cells"] = await rd("Cutmap.Detection.UnderCells")
    summary["under_volume_m3"] = await rd("Cutmap.Detection.UnderVolume_m3")
    summary["sections"] = len(await rd("Cutmap.Sections.UnderArea_m2"))
    plan_id = await rd("Cutmap.Plan.PlanId")
    summary["first_plan"] = plan_id
    assert plan_id >= 1, plan_id
    assert await rd("Cutmap.Plan.Phase") == "planned", await rd("Cutmap.Plan.Phase")
    # An unapproved plan is never released.
    assert await rd("Cutmap.Released.PlanId") == 0
    assert await rd("Cutmap.Released.Theta1_deg") in ([], None)
    summary["guidance_chainage_m"] = await rd("Cutmap.Guidance.Chainage_m")

    # 6. No heartbeat yet: nothing is approved.
    assert await rd("Cutmap.Faults.HeartbeatLost") is True
    summary["approve_without_heartbeat"] = await refused(
        cutmap.call_method(ua.QualifiedName("ApprovePlan", ns), ua.Variant(plan_id, ua.VariantType.UInt64)),
        "BadInvalidState")
    assert "heartbeat" in await rd("Cutmap.Faults.LastRefusal")

    beating = {"on": True, "n": 0}

    async def heartbeat():
        hb = node(c, "Cutmap.Controller.Heartbeat")
        while True:
            if beating["on"]:
                beating["n"] += 1
                # When the last beat was sent: the server cannot have taken it earlier.
                beating["last"] = time.time()
                await hb.write_value(ua.DataValue(ua.Variant(beating["n"], ua.VariantType.UInt32)))
            await asyncio.sleep(min(0.3, HB_TIMEOUT / 4))

    hb_task = asyncio.create_task(heartbeat())
    await asyncio.sleep(1.0)
    assert await rd("Cutmap.Faults.HeartbeatLost") is False

    # 7. Strokes → θ1, θ2, d and the head position, against the SPEC's formulas by hand.
    strokes = node(c, "Cutmap.Controller.Strokes_m")
    write = lambda s: strokes.write_value(ua.DataValue(ua.Variant(list(s), ua.VariantType.Double)))
    await write([0.0, 0.0, 0.0, 0.0])
    h0 = await rd("Cutmap.Boom.HeadPosition_m")
    want0 = [boom["a0_m"] + boom["a1_m"] + boom["a2_m"] + boom["a34_m"], 0.0, boom["b123_m"]]
    assert all(abs(a - b) < 1e-9 for a, b in zip(h0, want0)), (h0, want0)
    t1, t2, d = math.radians(12.0), math.radians(18.0), 0.25
    s = [slew_stroke(cyl["slew"], t1), slew_stroke(cyl["slew"], -t1), lift_stroke(cyl["lift"], t2), d]
    await write(s)
    got = await rd("Cutmap.Boom.HeadPosition_m")
    want = head(boom, t1, t2, d)
    err = max(abs(a - b) for a, b in zip(got, want))
    assert err < 1e-6, (got, want)
    assert abs(await rd("Cutmap.Boom.Theta1_deg") - 12.0) < 1e-6
    assert abs(await rd("Cutmap.Boom.Theta2_deg") - 18.0) < 1e-6
    summary["head_m"] = got
    summary["head_hand_m"] = want
    summary["head_error_m"] = err

    # 8. Bad strokes: refused with a reason; nothing changes.
    summary["out_of_range"] = await refused(write([s[0], s[1], s[2], 5.0]), "BadOutOfRange")
    why = await rd("Cutmap.Faults.LastRefusal")
    assert "telescopic" in why, why
    summary["out_of_range_reason"] = why
    summary["three_strokes"] = await refused(write([0.0, 0.0, 0.0]), "BadOutOfRange")
    summary["disagreeing_slew"] = await refused(write([s[0], s[0], s[2], d]), "BadOutOfRange")
    summary["nan_stroke"] = await refused(write([float("nan"), 0.0, 0.0, 0.0]), "BadOutOfRange")
    summary["string_strokes"] = await refused(
        strokes.write_value(ua.DataValue(ua.Variant("garbage", ua.VariantType.String))),
        "BadTypeMismatch")
    # A reading the PLC marks bad, and a matrix instead of four strokes.
    bad = ua.DataValue(ua.Variant(list(s), ua.VariantType.Double),
                       StatusCode=ua.StatusCode(ua.StatusCodes.BadSensorFailure))
    summary["bad_status"] = await refused(strokes.write_value(bad), "BadOutOfRange")
    matrix = ua.Variant([[0.0, 0.0], [0.0, 0.0]], ua.VariantType.Double, Dimensions=[2, 2])
    summary["matrix"] = await refused(strokes.write_value(ua.DataValue(matrix)), "BadTypeMismatch", "BadOutOfRange")
    assert await rd("Cutmap.Boom.Valid") is False, "a refused write leaves the boom state invalid"
    assert max(abs(a - b) for a, b in zip(await rd("Cutmap.Controller.Strokes_m"), s)) < 1e-12
    assert max(abs(a - b) for a, b in zip(await rd("Cutmap.Boom.HeadPosition_m"), want)) < 1e-9
    assert await rd("Cutmap.Plan.PlanId") == plan_id, "a refused write changed the plan"
    await write(s)
    assert await rd("Cutmap.Boom.Valid") is True
    summary["output_write"] = await refused(
        node(c, "Cutmap.Detection.UnderCells").write_value(ua.DataValue(ua.Variant(0, ua.VariantType.UInt64))),
        "BadNotWritable", "BadUserAccessDenied")

    # 8b. The PLC's pose: into the recording and the pose buffer, as a driver's would be.
    pose = node(c, "Cutmap.Controller.Pose")
    wpose = lambda p: pose.write_value(ua.DataValue(ua.Variant(list(p), ua.VariantType.Double)))
    for k in range(3):
        await wpose([7.0 + 0.01 * k, 0.01, 0.0, 0.0, 0.0, 0.0])
    summary["poses_written"] = 3
    summary["pose_nan"] = await refused(wpose([float("nan")] + [0.0] * 5), "BadOutOfRange")
    summary["pose_short"] = await refused(wpose([1.0, 2.0, 3.0]), "BadOutOfRange")

    # 9. Garbage on the socket: the server drops it and keeps serving.
    host, port = URL.split("//")[1].rstrip("/").rsplit(":", 1)

    def junk_at_the_socket(junk):
        with socket.create_connection((host, int(port)), timeout=5) as sk:
            try:
                sk.sendall(junk)
                sk.settimeout(3)
                return sk.recv(1024)
            except OSError:
                return b""

    for junk in [os.urandom(4096), b"HELF" + b"\xff" * 60, b"GET / HTTP/1.1\r\n\r\n"]:
        # On a thread: the heartbeat goes on meanwhile.
        await asyncio.to_thread(junk_at_the_socket, junk)
    assert await rd("Cutmap.Detection.Scan") == summary["scan"]

    # 10. Subscribe to the plan's phase (what a PLC's HMI would do).
    phases = []

    class Handler:
        def datachange_notification(self, n, val, data):
            phases.append(val)

    sub = await c.create_subscription(100, Handler())
    await sub.subscribe_data_change(node(c, "Cutmap.Plan.Phase"))
    # And an HMI sampling once a second: a change held for its sample must still come
    # (async-opcua 0.19 alone lost one that came within the interval of the one before).
    slow_phases = []

    class SlowHandler:
        def datachange_notification(self, n, val, data):
            slow_phases.append(val)

    slow = await c.create_subscription(100, SlowHandler())
    await slow.subscribe_data_change(node(c, "Cutmap.Plan.Phase"), sampling_interval=1000)

    # 11. RequestPlan → a new plan from the current map and these strokes.
    msg = await cutmap.call_method(ua.QualifiedName("RequestPlan", ns))
    log("RequestPlan:", msg)
    deadline = time.time() + 60
    while await rd("Cutmap.Plan.PlanId") == plan_id and time.time() < deadline:
        await asyncio.sleep(0.2)
    new_id = await rd("Cutmap.Plan.PlanId")
    assert new_id > plan_id, (new_id, plan_id)
    while await rd("Cutmap.Plan.Phase") != "planned" and time.time() < deadline:
        await asyncio.sleep(0.2)
    n_set = await rd("Cutmap.Plan.Setpoints")
    summary["requested_plan"] = new_id
    summary["requested_phase"] = await rd("Cutmap.Plan.Phase")
    summary["requested_setpoints"] = n_set
    assert summary["requested_phase"] == "planned", (summary["requested_phase"], await rd("Cutmap.Plan.Note"))
    assert n_set > 1, n_set
    # The old plan cannot be approved any more.
    summary["approve_old"] = await refused(
        cutmap.call_method(ua.QualifiedName("ApprovePlan", ns), ua.Variant(plan_id, ua.VariantType.UInt64)),
        "BadInvalidState")

    # 12. Approve → released; acknowledge in order only.
    await cutmap.call_method(ua.QualifiedName("ApprovePlan", ns), ua.Variant(new_id, ua.VariantType.UInt64))
    deadline = time.time() + 10
    while await rd("Cutmap.Released.PlanId") != new_id and time.time() < deadline:
        await asyncio.sleep(0.1)
    assert await rd("Cutmap.Released.PlanId") == new_id
    th1 = await rd("Cutmap.Released.Theta1_deg")
    tel = await rd("Cutmap.Released.Telescopic_m")
    assert len(th1) == n_set and len(tel) == n_set, (len(th1), n_set)
    lim = cyl["telescopic"]["stroke_m"]
    assert all(lim[0] <= x <= lim[1] for x in tel), "a released stroke beyond the cylinder"
    ack = lambda k: cutmap.call_method(ua.QualifiedName("AcknowledgeSetpoint", ns),
                                      ua.Variant(new_id, ua.VariantType.UInt64), ua.Variant(k, ua.VariantType.UInt32))
    summary["ack_out_of_order"] = await refused(ack(1), "BadInvalidState")
    # A setpoint is taken only with the machine at its station (the last scan's pose).
    st_ch = await rd("Cutmap.Released.StationChainage_m")
    st_left = await rd("Cutmap.Released.StationLeft_m")
    at_ch = await rd("Cutmap.Guidance.Chainage_m")
    at_left = await rd("Cutmap.Guidance.LateralOffset_m")
    assert len(st_ch) == n_set and len(await rd("Cutmap.Released.Station")) == n_set
    summary["stations"] = sorted(set(await rd("Cutmap.Released.Station")))
    # What the controller was released, to check against the machine's published record.
    summary["released"] = {"theta1_deg": th1, "telescopic_m": tel, "station_chainage_m": st_ch}
    summary["station0"] = [st_ch[0], st_left[0]]
    summary["machine_at"] = [at_ch, at_left]
    here = abs(st_ch[0] - at_ch) <= 0.25 and abs(st_left[0] - at_left) <= 0.25
    summary["gated"] = not here
    if here:
        await ack(0)
        await ack(1)
        deadline = time.time() + 5
        # The state follows the release at the worker's next turn.
        while (await rd("Cutmap.Plan.Phase"), await rd("Cutmap.Plan.Acknowledged")) != ("sent", 2) \
                and time.time() < deadline:
            await asyncio.sleep(0.1)
        summary["after_ack"] = await rd("Cutmap.Plan.Phase")
        summary["acknowledged"] = await rd("Cutmap.Plan.Acknowledged")
        assert summary["after_ack"] == "sent" and summary["acknowledged"] == 2, summary
    else:
        summary["ack_elsewhere"] = await refused(ack(0), "BadInvalidState")
        why = await rd("Cutmap.Faults.LastRefusal")
        assert "tram there" in why, why
        summary["ack_elsewhere_reason"] = why

    # 13. The heartbeat stops: the released plan is withdrawn, nothing more is taken.
    beating["on"] = False
    t_stop = time.time()
    deadline = t_stop + HB_TIMEOUT + 10
    while await rd("Cutmap.Plan.Phase") != "withdrawn" and time.time() < deadline:
        await asyncio.sleep(0.1)
    summary["withdrawn_after_s"] = time.time() - t_stop
    summary["withdrawn_after_last_beat_s"] = time.time() - beating["last"]
    assert await rd("Cutmap.Plan.Phase") == "withdrawn"
    assert await rd("Cutmap.Faults.HeartbeatLost") is True
    assert "heartbeat" in await rd("Cutmap.Plan.Note")
    assert await rd("Cutmap.Released.PlanId") == 0
    assert await rd("Cutmap.Released.Theta1_deg") in ([], None)
    summary["ack_after_loss"] = await refused(ack(2 if here else 0), "BadInvalidState")
    # Back: the withdrawn plan stays withdrawn.
    beating["on"] = True
    await asyncio.sleep(1.0)
    assert await rd("Cutmap.Faults.HeartbeatLost") is False
    summary["approve_withdrawn"] = await refused(
        cutmap.call_method(ua.QualifiedName("ApprovePlan", ns), ua.Variant(new_id, ua.VariantType.UInt64)),
        "BadInvalidState")
    summary["refusals"] = await rd("Cutmap.Faults.Refusals")
    await asyncio.sleep(0.3)
    summary["phases_seen"] = phases
    assert ("sent" in phases or not here) and "withdrawn" in phases, phases
    # The slow one: the phases in order (some coalesced), ending with the current one.
    deadline = time.time() + 5
    while slow_phases[-1:] != ["withdrawn"] and time.time() < deadline:
        await asyncio.sleep(0.1)
    summary["slow_phases_seen"] = slow_phases
    assert slow_phases[-1:] == ["withdrawn"], slow_phases
    assert "sent" in slow_phases or not here, slow_phases
    hb_task.cancel()
    await c.disconnect()

    # 14. A password guesser: after the free failures the name waits, unchecked — even
    # the right password is refused meanwhile.
    vname = VIEWER.split(":")[0]
    t0 = time.time()
    codes = [await refused((await client(f"{vname}:guess-{i}")).connect()) for i in range(22)]
    summary["guesses_s"] = time.time() - t0
    summary["guess_codes"] = sorted(set(codes))
    summary["right_password_while_throttled"] = await refused((await client(VIEWER)).connect())
    print(json.dumps(summary))


async def anonymous():
    """--opcua-anonymous read: anonymous sessions read, also without security; nothing else."""
    c = Client(URL, timeout=10)
    await c.connect()
    ns = await c.get_namespace_index(NS_URI)
    scan = await c.get_node(ua.NodeId("Cutmap.Detection.Scan", ns)).read_value()
    out = {"scan": scan}
    out["write"] = await refused(
        c.get_node(ua.NodeId("Cutmap.Controller.Heartbeat", ns)).write_value(
            ua.DataValue(ua.Variant(7, ua.VariantType.UInt32))), "BadUserAccessDenied", "BadNotWritable")
    out["call"] = await refused(c.get_node(ua.NodeId("Cutmap", ns)).call_method(
        ua.QualifiedName("Abort", ns)), "BadUserAccessDenied")
    await c.disconnect()
    print(json.dumps(out))


asyncio.run(anonymous() if PKI == "-" else main())

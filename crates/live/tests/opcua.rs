//! The controller's OPC UA interface of a running `cutmap live --twin --opcua`, through a
//! client no one here wrote: the Python `asyncua` package (`py/opcua_client.py`).

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::*;

/// The client (CRATES.md: asyncua 2.1 as the OPC UA client).
const PY_ASYNCUA: &str = "asyncua==2.1.0";

/// `cutmap-live --twin` (3 scans) with the OPC UA server; its URL, state folder, and the
/// process, once the twin's scans are mapped and the first plan is made.
fn twin_with_opcua(dir: &Path, extra: &[&OsStr]) -> (LiveProc, String, PathBuf) {
    let config = live_toml(
        dir,
        free_port(),
        1000,
        "\n[publish]\nsite = \"north\"\nroadway = \"r1\"\nmachine = \"m1\"\n",
    );
    let users = users_file(dir);
    let state = dir.join("state");
    let addr = format!("127.0.0.1:{}", free_port());
    let mut args: Vec<&OsStr> = vec![
        OsStr::new("--twin"),
        OsStr::new("--twin-scans"),
        OsStr::new("3"),
        OsStr::new("--twin-period"),
        OsStr::new("1"),
        OsStr::new("--state"),
        state.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
        OsStr::new("--opcua"),
        OsStr::new(&addr),
        OsStr::new("--users"),
        users.as_os_str(),
        OsStr::new("--heartbeat-timeout"),
        OsStr::new("2"),
    ];
    args.extend_from_slice(extra);
    let mut live = LiveProc::start(&args);
    live.wait_for("OPC UA server at", 1, Duration::from_secs(120));
    live.wait_for("Mapped", 3, Duration::from_secs(300));
    live.wait_for("plan 3:", 1, Duration::from_secs(300));
    (live, format!("opc.tcp://{addr}/"), state)
}

fn client(args: &[&OsStr], site: &Path, py: &str) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/opcua_client.py");
    let out = Command::new(py)
        .arg(&script)
        .args(args)
        .env("PYTHONPATH", site)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
    let (so, se) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    eprintln!("{se}");
    assert!(
        out.status.success(),
        "the OPC UA client failed:\n{se}\n{so}"
    );
    serde_json::from_str(so.trim()).unwrap_or_else(|e| panic!("{e}: {so}"))
}

#[test]
fn a_plc_reads_the_state_writes_strokes_and_takes_only_an_approved_plan_while_its_heartbeat_beats()
{
    // The twin's machine trams between stations: its plans start at a station the
    // machine is not at, so the controller may take no setpoint of them.
    let dir = scratch("opcua");
    let s = plc_session(&dir, &[]);
    assert_eq!(s["gated"], true, "{s:#}");
    assert_eq!(s["ack_elsewhere"], "BadInvalidState");
    assert!(s["stations"].as_array().unwrap().len() > 1);
    // The twin stopping where its plan's first station is (chainage 4.75 m, the station
    // planner's choice for this map): the controller
    // takes that station's setpoints one by one.
    let dir2 = scratch("opcua-here");
    let s = plc_session(&dir2, &[OsStr::new("--twin-from"), OsStr::new("2.75")]);
    assert_eq!(s["gated"], false, "{s:#}");
    assert!(s["stations"].as_array().unwrap().len() > 1, "{s:#}");
    assert_eq!(s["after_ack"], "sent");
    assert_eq!(s["acknowledged"], 2);
}

/// One controller session against a fresh twin (`extra` flags): the client's summary,
/// checked against the state folder.
fn plc_session(dir: &Path, extra: &[&OsStr]) -> serde_json::Value {
    let (py, site) = python_with(PY_ASYNCUA, "asyncua", "py-opcua");
    let (mut live, url, state) = twin_with_opcua(dir, extra);
    let work = dir.join("client");
    std::fs::create_dir_all(&work).unwrap();
    let pki = state.join("opcua");
    assert!(
        pki.join("own/cert.der").is_file() && pki.join("private/private.pem").is_file(),
        "the server's certificate is made on first start in --state/opcua"
    );
    let machine = state.join("twin-machine.toml");
    let s = client(
        &[
            OsStr::new(&url),
            pki.as_os_str(),
            machine.as_os_str(),
            work.as_os_str(),
            OsStr::new(OPERATOR),
            OsStr::new(VIEWER),
            OsStr::new("2"),
        ],
        &site,
        &py,
    );
    eprintln!("{s:#}");
    // What the client read is the state the process wrote (read before the client's
    // RequestPlan changed it: the window's figures stay, only the plan moves on).
    let st = common::state(&state);
    let w = &st["window"];
    // The PLC's three poses were received (and recorded) with the twin's three.
    assert_eq!(
        st["counters"]["poses_received"],
        3 + 3,
        "{}",
        st["counters"]
    );
    assert_eq!(s["scan"], st["last_scan"]["map_scan"]);
    assert_eq!(s["under_cells"], w["cells"]["under"]);
    assert_eq!(s["under_volume_m3"], w["volume_m3"]["under"]);
    assert_eq!(
        s["sections"].as_u64().unwrap() as usize,
        w["sections"].as_array().unwrap().len()
    );
    assert!(
        s["under_cells"].as_u64().unwrap() > 0,
        "the twin leaves rock to re-cut"
    );
    // The head from the strokes, against the hand computation.
    assert!(s["head_error_m"].as_f64().unwrap() < 1e-6);
    // Refusals: each with the status the standard names.
    for (k, want) in [
        ("untrusted", "BadCertificateUntrusted"),
        ("wrong_password", "BadUserAccessDenied"),
        ("viewer_write", "BadUserAccessDenied"),
        ("viewer_call", "BadUserAccessDenied"),
        ("approve_without_heartbeat", "BadInvalidState"),
        ("out_of_range", "BadOutOfRange"),
        ("string_strokes", "BadTypeMismatch"),
        ("ack_out_of_order", "BadInvalidState"),
        ("disagreeing_slew", "BadOutOfRange"),
        ("nan_stroke", "BadOutOfRange"),
        ("bad_status", "BadOutOfRange"),
        ("pose_nan", "BadOutOfRange"),
        ("pose_short", "BadOutOfRange"),
        ("ack_after_loss", "BadInvalidState"),
        ("approve_withdrawn", "BadInvalidState"),
    ] {
        assert_eq!(s[k], want, "{k}");
    }
    assert!(
        s["anonymous"].as_str().unwrap().starts_with("Bad"),
        "{}",
        s["anonymous"]
    );
    assert!(s["no_security"]
        .as_str()
        .unwrap()
        .contains("No matching endpoints"));
    // The heartbeat withdrew the released plan within the timeout and a tick or two of
    // the last beat sent (not of the client's decision to stop: a beat may have gone out
    // up to one beat period before it).
    let after = s["withdrawn_after_last_beat_s"].as_f64().unwrap();
    assert!(
        (1.9..6.0).contains(&after),
        "withdrawn {after} s after the last beat"
    );
    // The guesser was slowed: at the end even the right password waited, unchecked.
    assert_eq!(s["right_password_while_throttled"], "BadUserAccessDenied");
    live.wait_for("wrong user name or password", 20, Duration::from_secs(10));
    live.wait_for("too many wrong passwords", 1, Duration::from_secs(10));
    // The release log names who did what.
    let rel = std::fs::read_to_string(state.join("releases.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = rel
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let plan = s["requested_plan"].as_u64().unwrap();
    let of = |ph: &str| {
        lines
            .iter()
            .filter(|l| l["plan_id"] == plan && l["phase"] == ph)
            .collect::<Vec<_>>()
    };
    assert_eq!(of("approved")[0]["by"], "ana");
    let taken = if s["gated"] == true { 0 } else { 2 };
    assert_eq!(of("sent").len(), taken, "setpoints taken: {rel}");
    assert!(of("withdrawn")[0]["note"]
        .as_str()
        .unwrap()
        .contains("heartbeat"));
    // The machine's published record of the approval (docs/messages.md) carries exactly
    // the setpoints the controller read over OPC UA.
    let outbox: Vec<serde_json::Value> = std::fs::read_to_string(state.join("outbox.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let events: Vec<&serde_json::Value> = outbox
        .iter()
        .filter(|m| {
            m["kind"] == "plan" && m["body"]["plan_id"] == plan && m["body"]["phase"] == "approved"
        })
        .collect();
    assert_eq!(events.len(), 1, "the approved plan's events: {events:?}");
    let sp = events[0]["body"]["setpoints"].as_array().unwrap();
    let released = &s["released"];
    assert_eq!(sp.len() as u64, s["requested_setpoints"].as_u64().unwrap());
    assert_eq!(events[0]["body"]["commands"], s["requested_setpoints"]);
    for (i, p) in sp.iter().enumerate() {
        assert_eq!(p["index"], i, "{p}");
        assert_eq!(p["theta1_deg"], released["theta1_deg"][i], "setpoint {i}");
        assert_eq!(
            p["strokes_m"][3], released["telescopic_m"][i],
            "setpoint {i}"
        );
        assert_eq!(
            p["station_chainage_m"], released["station_chainage_m"][i],
            "setpoint {i}"
        );
    }
    // The other phases go without setpoints (a plan is re-made after most scans).
    assert!(outbox
        .iter()
        .filter(|m| m["kind"] == "plan" && m["body"]["phase"] != "approved")
        .all(|m| m["body"]["setpoints"]
            .as_array()
            .is_none_or(|a| a.is_empty())));
    // Nothing was ever released but the approved plan.
    assert!(lines
        .iter()
        .filter(|l| l["phase"] == "sent")
        .all(|l| l["plan_id"] == plan));
    stop(&mut live);
    assert!(
        !live.log.iter().any(|l| l.contains("not published")),
        "every output is in the model"
    );
    // The process kept its certificate for the next start; its key is private.
    assert!(pki.join("own/cert.der").is_file());
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(pki.join("private/private.pem"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(
        mode & 0o077,
        0,
        "the server's key is readable by others: {mode:o}"
    );
    s
}

#[test]
fn anonymous_sessions_read_without_security_and_nothing_else_when_allowed() {
    let dir = scratch("opcua-anonymous");
    let (py, site) = python_with(PY_ASYNCUA, "asyncua", "py-opcua");
    let (mut live, url, _) =
        twin_with_opcua(&dir, &[OsStr::new("--opcua-anonymous"), OsStr::new("read")]);
    let dash = OsStr::new("-");
    let s = client(
        &[OsStr::new(&url), dash, dash, dash, dash, dash, dash],
        &site,
        &py,
    );
    assert_eq!(s["scan"], 3);
    assert!(s["write"].as_str().unwrap().starts_with("Bad"), "{s}");
    assert_eq!(s["call"], "BadUserAccessDenied");
    stop(&mut live);
}

#[test]
fn a_bad_opcua_command_line_is_refused_with_its_reason() {
    let dir = scratch("opcua-args");
    let users = users_file(&dir);
    let state = dir.join("s");
    for (args, want) in [
        (vec!["--opcua", "127.0.0.1:1"], "--users"),
        (
            vec![
                "--opcua",
                "127.0.0.1:1",
                "--users",
                users.to_str().unwrap(),
                "--heartbeat-timeout",
                "0",
            ],
            "--heartbeat-timeout 0",
        ),
        (
            vec![
                "--opcua",
                "127.0.0.1:1",
                "--users",
                users.to_str().unwrap(),
                "--opcua-anonymous",
                "write",
            ],
            "--opcua-anonymous write",
        ),
        (
            vec!["--users", users.to_str().unwrap(), "--twin"],
            "--users is for",
        ),
    ] {
        let mut a = args.clone();
        a.extend(["--twin", "--state", state.to_str().unwrap()]);
        a.dedup();
        let out = Command::new(LIVE).args(&a).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{a:?} ran");
        assert!(err.contains(want), "{a:?}: {err}");
    }
}

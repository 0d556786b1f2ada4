//! The operator's page of a running `cutmap live --twin --http`, through clients no one
//! here wrote: Python's own HTTP client (what it must refuse, bad input, a password
//! guesser while the scans go on) and headless Chromium (log in, watch, click, approve).

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

const OPERATOR: &str = "ana:op-pass-1";
const VIEWER: &str = "vic:view-pass-2";

/// A users file with the two test users, hashed by `cutmap-live --hash-password`.
fn users_file(dir: &Path) -> PathBuf {
    let hash = |pw: &str| {
        let mut c = Command::new(LIVE)
            .arg("--hash-password")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        use std::io::Write;
        writeln!(c.stdin.take().unwrap(), "{pw}").unwrap();
        let out = c.wait_with_output().unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap().trim().to_string()
    };
    let mut text = String::from("session_hours = 1\n");
    for (who, role) in [(OPERATOR, "operator"), (VIEWER, "viewer")] {
        let (name, pw) = who.split_once(':').unwrap();
        let h = hash(pw);
        assert!(h.starts_with("$argon2id$"), "{h}");
        text.push_str(&format!(
            "\n[[user]]\nname = \"{name}\"\nrole = \"{role}\"\npassword = \"{h}\"\n"
        ));
    }
    let p = dir.join("users.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// `cutmap-live --twin` with the page on a free port; its URL.
fn twin_with_page(dir: &Path, scans: usize, period: f64) -> (LiveProc, String, PathBuf) {
    let config = live_toml(dir, free_port(), 1000, "");
    let users = users_file(dir);
    let state = dir.join("state");
    let http = format!("127.0.0.1:{}", free_port());
    let (scans_s, period_s) = (scans.to_string(), period.to_string());
    let mut live = LiveProc::start(&[
        OsStr::new("--twin"),
        OsStr::new("--twin-scans"),
        OsStr::new(&scans_s),
        OsStr::new("--twin-period"),
        OsStr::new(&period_s),
        OsStr::new("--state"),
        state.as_os_str(),
        OsStr::new("--config"),
        config.as_os_str(),
        OsStr::new("--http"),
        OsStr::new(&http),
        OsStr::new("--users"),
        users.as_os_str(),
    ]);
    live.wait_for("operator's page on", 1, Duration::from_secs(120));
    live.wait_for("Mapped", 1, Duration::from_secs(300));
    (live, format!("http://{http}"), state)
}

fn python(args: &[&OsStr], site: Option<&Path>) -> serde_json::Value {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let mut c = Command::new(&py);
    c.args(args);
    if let Some(s) = site {
        c.env("PYTHONPATH", s);
    }
    let out = c
        .output()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
    let (so, se) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{args:?} failed:\n{se}\n{so}");
    eprintln!("{se}");
    serde_json::from_str(so.trim()).unwrap_or_else(|e| panic!("{e}: {so}"))
}

fn stop(live: &mut LiveProc) {
    let _ = Command::new("kill")
        .args(["-TERM", &live.child.id().to_string()])
        .status();
    assert!(live.finish(Duration::from_secs(120)).success());
}

#[test]
fn the_page_refuses_what_it_must_and_a_password_guesser_does_not_stall_the_scans() {
    let dir = scratch("page-http");
    let (mut live, url, state) = twin_with_page(&dir, 8, 2.0);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/page_http.py");
    let s = python(
        &[
            script.as_os_str(),
            OsStr::new(&url),
            state.as_os_str(),
            OsStr::new(OPERATOR),
            OsStr::new(VIEWER),
        ],
        None,
    );
    eprintln!("{s:#}");
    assert_eq!(
        s["map_bytes_unchanged_since"], 12,
        "nothing changed: the header only"
    );
    // Every scan handled (each logs its latency) with the page on.
    live.wait_for("latency", 8, Duration::from_secs(120));
    stop(&mut live);
    let refusals = live
        .log
        .iter()
        .filter(|l| l.contains("login") && l.contains("refused"))
        .count();
    assert!(refusals >= 300, "the guesses are logged: {refusals} lines");
    assert!(
        live.log
            .iter()
            .any(|l| l.contains("approving a plan by \"vic\" refused: role viewer")),
        "the viewer's attempt is logged"
    );
    // One approval, the operator's, withdrawn by the next scan that changed the plan.
    let id = s["approved_plan"].as_u64().unwrap();
    let releases: Vec<serde_json::Value> = std::fs::read_to_string(state.join("releases.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let of_it: Vec<(&str, &str)> = releases
        .iter()
        .filter(|r| r["plan_id"] == id)
        .map(|r| (r["phase"].as_str().unwrap(), r["by"].as_str().unwrap()))
        .collect();
    assert_eq!(
        of_it,
        [
            ("planned", "cutmap"),
            ("approved", "ana"),
            ("withdrawn", "cutmap")
        ],
        "{releases:#?}"
    );
    assert_eq!(
        releases.iter().filter(|r| r["phase"] == "approved").count(),
        1,
        "no refused request approved a plan"
    );
    assert!(s["withdrawn"]
        .as_str()
        .unwrap()
        .contains("changed what it was made of"));
    let st = common::state(&state);
    assert_eq!(st["counters"]["scans_received"], 8, "{st:#}");
}

#[test]
#[ignore = "needs Debian's chromium and chromium-driver: .ci/run installs them and runs this with --ignored"]
fn the_page_in_headless_chromium_shows_the_scans_and_lets_only_an_operator_approve() {
    assert!(
        Path::new("/usr/bin/chromedriver").is_file() && Path::new("/usr/bin/chromium").is_file(),
        "apt-get install chromium chromium-driver"
    );
    let (_, site) = python_with("selenium==4.27.1", "selenium", "py-page");
    let dir = scratch("page-browser");
    let scans = 8;
    let (mut live, url, state) = twin_with_page(&dir, scans, 1.5);
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("../page-screenshot.png");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/page_browser.py");
    let s = python(
        &[
            script.as_os_str(),
            OsStr::new(&url),
            OsStr::new(&scans.to_string()),
            OsStr::new(OPERATOR),
            OsStr::new(VIEWER),
            shot.as_os_str(),
        ],
        Some(&site),
    );
    eprintln!("{s:#}\nscreenshot: {}", shot.display());
    assert!(shot.is_file());
    stop(&mut live);
    let releases = std::fs::read_to_string(state.join("releases.jsonl")).unwrap();
    let approved: Vec<serde_json::Value> = releases
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["phase"] == "approved")
        .collect();
    assert_eq!(approved.len(), 1, "{releases}");
    assert_eq!(approved[0]["by"], "ana");
    let st = common::state(&state);
    assert_eq!(st["plan"]["phase"], "approved", "{st:#}");
    assert_eq!(
        format!("#{}", st["plan"]["plan_id"]),
        s["approved"]["plan"].as_str().unwrap()
    );
}

//! The operator's page of a running `cutmap live --twin --http`, through clients no one
//! here wrote: Python's own HTTP client (what it must refuse, bad input, a password
//! guesser while the scans go on) and headless Chromium (log in, watch, click, approve).

mod common;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

/// `cutmap-live --twin` with the page on a free port; its URL.
fn twin_with_page(dir: &Path, scans: usize, period: f64) -> (LiveProc, String, PathBuf) {
    twin_with_page_and(dir, scans, period, &[])
}

/// … with `extra` flags.
fn twin_with_page_and(
    dir: &Path,
    scans: usize,
    period: f64,
    extra: &[&OsStr],
) -> (LiveProc, String, PathBuf) {
    let config = live_toml(dir, free_port(), 1000, "");
    let users = users_file(dir);
    let state = dir.join("state");
    let http = format!("127.0.0.1:{}", free_port());
    let (scans_s, period_s) = (scans.to_string(), period.to_string());
    let mut args = vec![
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
    ];
    args.extend_from_slice(extra);
    let mut live = LiveProc::start(&args);
    live.wait_for("operator's page on", 1, Duration::from_secs(120));
    live.wait_for("Mapped", 1, Duration::from_secs(300));
    let scheme = if extra.is_empty() { "http" } else { "https" };
    (live, format!("{scheme}://{http}"), state)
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

/// A self-signed certificate for 127.0.0.1 and localhost, by the openssl program.
fn self_signed(dir: &Path) -> (PathBuf, PathBuf) {
    let (cert, key) = (dir.join("page-cert.pem"), dir.join("page-key.pem"));
    let st = Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
        ])
        .args(["-nodes", "-days", "2", "-subj", "/CN=localhost"])
        .args([
            "-addext",
            "subjectAltName=IP:127.0.0.1,DNS:localhost",
            "-keyout",
        ])
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .stderr(Stdio::null())
        .status()
        .expect("the openssl program (Debian's openssl)");
    assert!(st.success(), "openssl req failed");
    (cert, key)
}

#[test]
fn with_a_certificate_the_page_speaks_https_only_and_its_cookie_is_secure() {
    let dir = scratch("page-tls");
    let (cert, key) = self_signed(&dir);
    let (mut live, url, _) = twin_with_page_and(
        &dir,
        2,
        1.0,
        &[
            OsStr::new("--tls-cert"),
            cert.as_os_str(),
            OsStr::new("--tls-key"),
            key.as_os_str(),
        ],
    );
    assert!(url.starts_with("https://"));
    // Python's ssl module, trusting only this certificate.
    let (user, pw) = OPERATOR.split_once(':').unwrap();
    let script = format!(
        r#"
import http.client, json, ssl, sys, urllib.parse
u = urllib.parse.urlsplit("{url}")
ctx = ssl.create_default_context(cafile="{cert}")
c = http.client.HTTPSConnection(u.hostname, u.port, context=ctx, timeout=30)
c.request("POST", "/api/login", body=json.dumps({{"user": "{user}", "password": "{pw}"}}),
          headers={{"Content-Type": "application/json"}})
r = c.getresponse(); r.read()
cookie = r.getheader("Set-Cookie")
out = {{"login": r.status, "secure": "; Secure" in cookie, "tls": c.sock.version()}}
c.request("GET", "/api/state", headers={{"Cookie": cookie.split(";")[0]}})
r = c.getresponse(); out["state"] = r.status; out["format"] = json.loads(r.read())["format"]
p = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
try:
    p.request("GET", "/api/me"); p.getresponse().read(); out["plain_http"] = "answered"
except Exception as e:
    out["plain_http"] = "refused: " + type(e).__name__
print(json.dumps(out))
"#,
        cert = cert.display()
    );
    let s = python(&[OsStr::new("-c"), OsStr::new(&script)], None);
    eprintln!("{s:#}");
    assert_eq!(s["login"], 200);
    assert_eq!(s["secure"], true, "the session cookie over TLS is Secure");
    assert_eq!(s["state"], 200);
    assert_eq!(s["format"], 5);
    assert!(s["tls"].as_str().unwrap().starts_with("TLSv1."), "{s}");
    assert!(
        s["plain_http"].as_str().unwrap().starts_with("refused"),
        "{s}"
    );
    stop(&mut live);

    // A file that is not a certificate: refused at start, naming it.
    let users = dir.join("users.toml");
    let out = Command::new(LIVE)
        .args(["--twin", "--state"])
        .arg(dir.join("state2"))
        .args(["--http", "127.0.0.1:0", "--users"])
        .arg(&users)
        .arg("--tls-cert")
        .arg(&users)
        .arg("--tls-key")
        .arg(&key)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("--tls-cert") && err.contains("users.toml") && err.contains("CERTIFICATE"),
        "{err}"
    );
}

//! What the live tests share: scratch folders, a free loopback port, the programs, the
//! Python with `eclipse-zenoh`, the twin's scans, and map comparison.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub const LIVE: &str = env!("CARGO_BIN_EXE_cutmap-live");

/// The Python package the independent publisher uses (CRATES.md: checked against
/// zenoh 1.10 here).
pub const PY_ZENOH: &str = "eclipse-zenoh==1.10.2";

pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A TCP port on loopback nothing listens on now.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// A live.toml listening on `port`, snapshotting after every `snapshot_every` scans.
pub fn live_toml(dir: &Path, port: u16, snapshot_every: u32, extra: &str) -> PathBuf {
    let p = dir.join("live.toml");
    std::fs::write(
        &p,
        format!(
            "[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\n[ros]\ncloud_topic = \"/lidar/points\"\npose_topic = \"/machine/pose\"\n\n[state]\nsnapshot_every_scans = {snapshot_every}\n{extra}"
        ),
    )
    .unwrap();
    p
}

/// The `cutmap` program (built by `cargo test --workspace`; built here if this crate's
/// tests run alone).
pub fn cutmap_exe() -> PathBuf {
    let dir = Path::new(LIVE).parent().unwrap();
    let exe = dir.join("cutmap");
    if !exe.is_file() {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let st = Command::new(cargo)
            .args(["build", "-p", "cutmap"])
            .status()
            .expect("cargo build -p cutmap");
        assert!(st.success(), "cannot build the cutmap program");
    }
    assert!(exe.is_file(), "{} missing", exe.display());
    exe
}

/// A Python that imports `zenoh`: the system one with the package installed into
/// `target/py-live` from PyPI on first use. Fails (never skips) when it cannot be had.
pub fn python_with_zenoh() -> (String, PathBuf) {
    python_with(PY_ZENOH, "zenoh", "py-live")
}

/// A Python that imports `module`, with `package` from PyPI in `target/<site>`
/// ([`cutmap_testkit::python_with`]).
pub fn python_with(package: &str, module: &str, site: &str) -> (String, PathBuf) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("..")
        .join(site);
    cutmap_testkit::python_with(package, module, &dir)
}

/// `--design D --machine M --state S --config C` and `extra`.
pub fn live_args<'a>(
    design: &'a Path,
    machine: &'a Path,
    state: &'a Path,
    config: &'a Path,
    extra: &[&'a std::ffi::OsStr],
) -> Vec<&'a std::ffi::OsStr> {
    let mut v: Vec<&std::ffi::OsStr> = vec![
        "--design".as_ref(),
        design.as_os_str(),
        "--machine".as_ref(),
        machine.as_os_str(),
        "--state".as_ref(),
        state.as_os_str(),
        "--config".as_ref(),
        config.as_os_str(),
    ];
    v.extend_from_slice(extra);
    v
}

/// Runs `cutmap-live --replay rec` into `state` with the pace flags `pace` (`--fast`,
/// `--speed N`) to the end; fails if it fails.
pub fn replay_into(
    design: &Path,
    machine: &Path,
    config: &Path,
    rec: &Path,
    state: &Path,
    pace: &[&str],
) {
    let mut extra: Vec<&std::ffi::OsStr> = vec!["--replay".as_ref(), rec.as_os_str()];
    extra.extend(pace.iter().map(|p| std::ffi::OsStr::new(*p)));
    let mut r = LiveProc::start(&live_args(design, machine, state, config, &extra));
    assert!(
        r.finish(Duration::from_secs(600)).success(),
        "cutmap-live --replay {} failed",
        rec.display()
    );
}

/// A running `cutmap-live` whose stderr is watched.
pub struct LiveProc {
    pub child: Child,
    lines: mpsc::Receiver<String>,
    pub log: Vec<String>,
}

impl LiveProc {
    pub fn start(args: &[&std::ffi::OsStr]) -> LiveProc {
        let mut child = Command::new(LIVE)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("cutmap-live");
        let err = child.stderr.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        LiveProc {
            child,
            lines: rx,
            log: Vec::new(),
        }
    }

    /// Waits until a stderr line contains `what` (`n` times in all).
    pub fn wait_for(&mut self, what: &str, n: usize, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while self.log.iter().filter(|l| l.contains(what)).count() < n {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    eprintln!("live: {l}");
                    self.log.push(l);
                }
                Err(_) => {
                    let _ = self.child.kill();
                    panic!(
                        "cutmap-live did not say {what:?} {n} times in {timeout:?}; it said:\n{}",
                        self.log.join("\n")
                    );
                }
            }
        }
    }

    /// Waits for the process to end; its exit status.
    pub fn finish(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            while let Ok(l) = self.lines.try_recv() {
                eprintln!("live: {l}");
                self.log.push(l);
            }
            if let Some(s) = self.child.try_wait().unwrap() {
                std::thread::sleep(Duration::from_millis(50));
                while let Ok(l) = self.lines.try_recv() {
                    eprintln!("live: {l}");
                    self.log.push(l);
                }
                return s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!(
                    "cutmap-live did not stop within {timeout:?}; it said:\n{}",
                    self.log.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// Stops a running process with SIGTERM (as systemd would) and expects a clean exit.
pub fn stop(live: &mut LiveProc) {
    let _ = Command::new("kill")
        .args(["-TERM", &live.child.id().to_string()])
        .status();
    assert!(live.finish(Duration::from_secs(120)).success());
}

/// A failed test must not leave its process behind.
impl Drop for LiveProc {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The page's and the OPC UA server's test users: an operator and a viewer.
pub const OPERATOR: &str = "ana:op-pass-1";
pub const VIEWER: &str = "vic:view-pass-2";

/// A users file with the two test users, hashed by `cutmap-live --hash-password`.
pub fn users_file(dir: &Path) -> PathBuf {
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

/// The cells and scan summaries of two map files are the same, to the bit.
pub fn assert_same_map(a: &Path, b: &Path) {
    let x = cutmap_io::mapfile::read_map(a).unwrap_or_else(|e| panic!("{e}"));
    let y = cutmap_io::mapfile::read_map(b).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        x.cells.len(),
        y.cells.len(),
        "cells in {} and {}",
        a.display(),
        b.display()
    );
    assert!(
        x.cells == y.cells,
        "the cells of {} and {} differ",
        a.display(),
        b.display()
    );
    assert_eq!(x.summaries, y.summaries, "scan summaries differ");
}

/// The events of a state folder.
pub fn events(state: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(state.join("events.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The state file of a state folder.
pub fn state(state: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(state.join("state.json")).unwrap()).unwrap()
}

/// `cutmap detect --scan-list` of `scan_list` into `out` (its map is `out/map.cutmap`).
pub fn detect_scan_list(design: &Path, machine: &Path, scan_list: &Path, out: &Path) {
    let d = Command::new(cutmap_exe())
        .args(["detect", "--no-pictures", "--design"])
        .arg(design)
        .arg("--machine")
        .arg(machine)
        .arg("--scan-list")
        .arg(scan_list)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        d.status.success(),
        "detect: {}",
        String::from_utf8_lossy(&d.stderr)
    );
}

/// `cutmap-live --recover-only` on a state folder; it must succeed.
pub fn recover_only(design: &Path, machine: &Path, state: &Path, config: &Path) {
    let mut r = LiveProc::start(&live_args(
        design,
        machine,
        state,
        config,
        &["--recover-only".as_ref()],
    ));
    assert!(
        r.finish(Duration::from_secs(300)).success(),
        "recovery failed"
    );
}

/// `cutmap simulate --out OUT --mcap MCAP`: the twin's scans as files and as a recording.
pub fn simulate_mcap(out: &Path, mcap: &Path) {
    let o = Command::new(cutmap_exe())
        .args(["simulate", "--out"])
        .arg(out)
        .arg("--mcap")
        .arg(mcap)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "simulate: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A replay of `rec` at its recorded pace into `state`, running.
pub fn start_replay(
    design: &Path,
    machine: &Path,
    state: &Path,
    config: &Path,
    rec: &Path,
) -> LiveProc {
    LiveProc::start(&live_args(
        design,
        machine,
        state,
        config,
        &["--replay".as_ref(), rec.as_os_str()],
    ))
}

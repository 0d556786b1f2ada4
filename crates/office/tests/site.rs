//! A site of three machines: three `cutmap-live --twin` processes on three roadways publish
//! over a real Zenoh session to one `cutmap-office`, which is killed (SIGKILL) in the middle
//! and started again. Afterwards the database holds every message each machine's outbox
//! holds, once, and a section asked for by roadway and chainage is, field by field, the one
//! in that machine's own `state.json`. A forged message (an unknown roadway, garbage) is
//! refused and logged.

mod pg;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cutmap_messages::{Body, Envelope, Origin, ScanSummary};
use cutmap_office::store::{unix_now, Store};
use zenoh::Wait;

const SITE: &str = "north";
const SCANS: usize = 6;

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// A program of the workspace beside `cutmap-office` (built by `cargo test --workspace`;
/// built here if this crate's tests run alone).
fn program(name: &str, package: &str) -> PathBuf {
    let office = PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office"));
    let exe = office.parent().unwrap().join(name);
    if !exe.is_file() {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let st = Command::new(cargo)
            .args(["build", "-p", package])
            .status()
            .expect("cargo build");
        assert!(st.success(), "cannot build {name}");
    }
    exe
}

/// A child killed when the test ends, its stderr in a file.
struct Proc {
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn start(exe: &Path, args: &[String], log: PathBuf) -> Proc {
        let child = Command::new(exe)
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", exe.display()));
        Proc { child, log }
    }
    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    fn term(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(60);
        while self.child.try_wait().unwrap().is_none() {
            assert!(
                Instant::now() < deadline,
                "{} did not stop:\n{}",
                self.log.display(),
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Machine {
    origin: Origin,
    state: PathBuf,
    port: u16,
}

fn outbox_lines(m: &Machine) -> Vec<Envelope> {
    let text = std::fs::read_to_string(m.state.join("outbox.jsonl")).unwrap_or_default();
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let kind = v["kind"].as_str().unwrap().to_string();
            Envelope::decode(&m.origin.key(&kind), l.as_bytes()).unwrap()
        })
        .collect()
}

fn office(dir: &Path, db: &str, machines: &[Machine], n: usize) -> Proc {
    let connect: Vec<String> = machines
        .iter()
        .map(|m| format!("tcp/127.0.0.1:{}", m.port))
        .collect();
    Proc::start(
        &PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office")),
        &[
            "serve".into(),
            "--db".into(),
            db.to_string(),
            "--site".into(),
            SITE.into(),
            "--roadways".into(),
            "r0,r1,r2".into(),
            "--connect".into(),
            connect.join(","),
            "--sweep-s".into(),
            "0.5".into(),
        ],
        dir.join(format!("office{n}.log")),
    )
}

#[test]
fn three_machines_one_office_killed_midway_nothing_lost_nothing_doubled() {
    let dir = scratch("site");
    let db = dir.join("office.sqlite").display().to_string();
    site(&dir, &db);
}

#[test]
#[ignore = "needs a PostgreSQL server: .ci/run starts one (.ci/postgres.sh) and runs this with --ignored"]
fn three_machines_into_postgresql_as_the_office_role() {
    let dir = scratch("site-pg");
    let roles = pg::fresh();
    cutmap_office::store::Store::migrate(&roles.owner).unwrap();
    pg::grant(&roles);
    site(&dir, &roles.writer);
}

fn site(dir: &Path, db: &str) {
    let dir = dir.to_path_buf();
    let live_exe = program("cutmap-live", "cutmap-live");
    let machines: Vec<Machine> = (0..3)
        .map(|i| Machine {
            origin: Origin::new(SITE, &format!("r{i}"), &format!("m{i}")).unwrap(),
            state: dir.join(format!("m{i}")),
            port: free_port(),
        })
        .collect();
    let mut office_proc = office(&dir, db, &machines, 1);
    let mut lives: Vec<Proc> = machines
        .iter()
        .enumerate()
        .map(|(i, m)| {
            std::fs::create_dir_all(&m.state).unwrap();
            let cfg = dir.join(format!("live{i}.toml"));
            std::fs::write(
                &cfg,
                format!(
                    "[zenoh]\nlisten = [\"tcp/127.0.0.1:{}\"]\n\n[ros]\ndomain = {i}\n\n[publish]\nsite = \"{SITE}\"\nroadway = \"{}\"\nmachine = \"{}\"\n",
                    m.port, m.origin.roadway, m.origin.machine
                ),
            )
            .unwrap();
            Proc::start(
                &live_exe,
                &[
                    "--twin".into(),
                    "--twin-scans".into(),
                    SCANS.to_string(),
                    "--twin-from".into(),
                    format!("{:.1}", 5.0 + 0.4 * i as f64),
                    "--twin-period".into(),
                    "1.5".into(),
                    "--state".into(),
                    m.state.display().to_string(),
                    "--config".into(),
                    cfg.display().to_string(),
                    "--exit-when-idle".into(),
                    "600".into(),
                ],
                dir.join(format!("live{i}.log")),
            )
        })
        .collect();

    // Mid-ingest: some messages stored, the machines still mapping: kill -9 the office,
    // keep it away for a while (what the machines put meanwhile goes nowhere), restart it.
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let stored: u64 = Store::open(db)
            .and_then(|mut s| s.machines())
            .map(|m| m.values().map(|v| v.0).sum())
            .unwrap_or(0);
        if stored >= 6 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the office stored nothing:\n{}",
            office_proc.log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    office_proc.child.kill().unwrap();
    office_proc.child.wait().unwrap();
    let killed_at = unix_now();
    std::thread::sleep(Duration::from_secs(4));
    let restarted_at = unix_now();
    let mut office_proc = office(&dir, db, &machines, 2);

    // A forged message for a roadway the office does not keep, and one that is no message.
    let s = zenoh::open({
        let mut c = zenoh::Config::default();
        c.insert_json5(
            "connect/endpoints",
            &format!("[\"tcp/127.0.0.1:{}\"]", machines[0].port),
        )
        .unwrap();
        c.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        c
    })
    .wait()
    .unwrap();
    let forged = Envelope::new(
        Origin::new(SITE, "r9", "m9").unwrap(),
        1,
        unix_now(),
        Body::Scan(ScanSummary::default()),
    );

    // Every machine maps all its scans; the office holds every message of every outbox.
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        s.put(forged.key(), forged.encode()).wait().unwrap();
        s.put("cutmap/v1/north/r0/m0/scan", b"{\"v\":1,\"seq\":".to_vec())
            .wait()
            .unwrap();
        let done = machines.iter().all(|m| {
            let events = std::fs::read_to_string(m.state.join("events.jsonl")).unwrap_or_default();
            events.lines().count() >= SCANS
        });
        let all_in = done
            && machines.iter().all(|m| {
                let want = outbox_lines(m).len() as u64;
                Store::open(db)
                    .and_then(|mut s| s.seqs(&m.origin))
                    .is_ok_and(|seqs| seqs.len() as u64 == want)
            });
        if all_in {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "not every message reached the office:\n{}\n{}",
            office_proc.log(),
            lives.iter().map(Proc::log).collect::<Vec<_>>().join("\n")
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    std::thread::sleep(Duration::from_secs(1));
    office_proc.term();
    for l in &mut lives {
        l.term();
    }
    drop(s);

    let mut store = Store::open(db).unwrap();
    let log = format!(
        "{}\n{}",
        std::fs::read_to_string(dir.join("office1.log")).unwrap(),
        office_proc.log()
    );
    for m in &machines {
        let outbox = outbox_lines(m);
        let events = std::fs::read_to_string(m.state.join("events.jsonl")).unwrap();
        // Nothing lost, nothing doubled: the seqs are 1..=N, once each.
        let seqs = store.seqs(&m.origin).unwrap();
        assert_eq!(
            seqs,
            (1..=outbox.len() as u64).collect::<Vec<_>>(),
            "{}",
            m.origin
        );
        // One scan row per event line, one section row per section sent.
        assert_eq!(
            store.rows("scans", &m.origin).unwrap(),
            events.lines().count() as u64
        );
        let sent: usize = outbox
            .iter()
            .map(|e| match &e.body {
                Body::Sections(u) => u.sections.len(),
                _ => 0,
            })
            .sum();
        assert_eq!(store.rows("sections", &m.origin).unwrap(), sent as u64);
        let plans = outbox
            .iter()
            .filter(|e| matches!(e.body, Body::Plan(_)))
            .count();
        assert_eq!(store.rows("plans", &m.origin).unwrap(), plans as u64);
        // The machine's own last report, section by section, is what the office answers.
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(m.state.join("state.json")).unwrap())
                .unwrap();
        let sections = state["window"]["sections"].as_array().unwrap();
        assert!(
            sections.len() >= 3,
            "{}: {} sections",
            m.origin,
            sections.len()
        );
        for want in sections {
            let mid = 0.5
                * (want["chainage_from_m"].as_f64().unwrap()
                    + want["chainage_to_m"].as_f64().unwrap());
            let got = store
                .section_at(SITE, &m.origin.roadway, mid, unix_now())
                .unwrap()
                .unwrap_or_else(|| panic!("{}: no section at {mid}", m.origin));
            assert_eq!(got.origin, m.origin);
            assert_eq!(
                &serde_json::to_value(&got.section).unwrap(),
                want,
                "{} at {mid}",
                m.origin
            );
        }
        // And before the machine's first message, the roadway had no section.
        let first = outbox[0].time_unix_s;
        let mid = 0.5
            * (sections[0]["chainage_from_m"].as_f64().unwrap()
                + sections[0]["chainage_to_m"].as_f64().unwrap());
        assert!(store
            .section_at(SITE, &m.origin.roadway, mid, first - 1.0)
            .unwrap()
            .is_none());
    }
    // The forged ones: refused, logged, not stored.
    assert!(store.machines().unwrap().keys().all(|o| o.roadway != "r9"));
    assert!(
        log.contains("roadway \"r9\" is not one of this office's"),
        "{log}"
    );
    assert!(
        log.contains("refused: key cutmap/v1/north/r0/m0/scan: byte"),
        "{log}"
    );
    // The restarted office caught up what the machines sent while it was down: messages
    // made between the kill and the restart, stored after it.
    let caught_up = store
        .count_made_stored_after((killed_at, restarted_at), restarted_at)
        .unwrap();
    assert!(
        caught_up > 0,
        "no message of the office's down time was caught up"
    );
    let last = office_proc.log();
    assert!(
        !last.contains("no longer in the machine's outbox"),
        "{last}"
    );
    assert!(last.contains(", lost 0"), "{last}");
}

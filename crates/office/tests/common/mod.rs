//! What the site tests share: three `cutmap-live --twin` machines on three roadways, the
//! office as a child process, and the check that the database holds every message of
//! every machine's outbox once, with a section asked for by roadway and chainage equal,
//! field by field, to the one in that machine's own `state.json`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cutmap_messages::{Body, Envelope, Origin};
use cutmap_office::store::{unix_now, Store};

pub mod relay;

pub const SITE: &str = "north";
pub const SCANS: usize = 6;

pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// A program of the workspace beside `cutmap-office` (built by `cargo test --workspace`;
/// built here if this crate's tests run alone).
pub fn program(name: &str, package: &str) -> PathBuf {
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
pub struct Proc {
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    pub fn start(exe: &Path, args: &[String], log: PathBuf) -> Proc {
        let child = Command::new(exe)
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", exe.display()));
        Proc { child, log }
    }
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    pub fn term(&mut self) {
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
    /// kill -9, and wait for it.
    pub fn kill(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub struct Machine {
    pub origin: Origin,
    pub state: PathBuf,
    pub port: u16,
}

pub fn outbox_lines(m: &Machine) -> Vec<Envelope> {
    let text = std::fs::read_to_string(m.state.join("outbox.jsonl")).unwrap_or_default();
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let kind = v["kind"].as_str().unwrap().to_string();
            Envelope::decode(&m.origin.key(&kind), l.as_bytes()).unwrap()
        })
        .collect()
}

/// The three machines (roadways r0..r2, each its own ROS domain and Zenoh port).
pub fn machines(dir: &Path) -> Vec<Machine> {
    (0..3)
        .map(|i| Machine {
            origin: Origin::new(SITE, &format!("r{i}"), &format!("m{i}")).unwrap(),
            state: dir.join(format!("m{i}")),
            port: free_port(),
        })
        .collect()
}

/// Where machine i's roadway lies in the mine (its twin design's `[placement]`): the
/// opening point and the azimuth of its axis, degrees. The roadways are some 100 m apart.
pub fn placement(i: usize) -> ([f64; 3], f64) {
    let i = i as f64;
    (
        [5000.0 + 100.0 * i, 2000.0 + 50.0 * i, -300.0 - i],
        30.0 + 20.0 * i,
    )
}

/// The mine-frame point of chainage `c` on machine i's floor centreline: the twin's
/// roadway is straight and level, so its opening point plus `c` along the azimuth.
pub fn mine_point(i: usize, c: f64) -> [f64; 3] {
    let (o, az) = placement(i);
    let a = az.to_radians();
    [o[0] + c * a.cos(), o[1] + c * a.sin(), o[2]]
}

/// Starts the machines' twin runs of `SCANS` scans 1.5 s apart; `more(i)` is appended to
/// machine i's live.toml (after its `[publish]` table).
pub fn start_machines(
    dir: &Path,
    machines: &[Machine],
    more: impl Fn(usize) -> String,
) -> Vec<Proc> {
    start_machines_paced(dir, machines, (SCANS, 1.5), |_| String::new(), more)
}

/// As `start_machines`, `pace.0` scans `pace.1` seconds apart; `zenoh(i)` is appended
/// to machine i's `[zenoh]` table.
pub fn start_machines_paced(
    dir: &Path,
    machines: &[Machine],
    pace: (usize, f64),
    zenoh: impl Fn(usize) -> String,
    more: impl Fn(usize) -> String,
) -> Vec<Proc> {
    let live_exe = program("cutmap-live", "cutmap-live");
    machines
        .iter()
        .enumerate()
        .map(|(i, m)| {
            std::fs::create_dir_all(&m.state).unwrap();
            let cfg = dir.join(format!("live{i}.toml"));
            std::fs::write(
                &cfg,
                format!(
                    "[state]\nsnapshot_every_scans = 1\n\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{}\"]\n{}\n\n[ros]\ndomain = {i}\n\n[publish]\nsite = \"{SITE}\"\nroadway = \"{}\"\nmachine = \"{}\"\n{}",
                    m.port,
                    zenoh(i),
                    m.origin.roadway,
                    m.origin.machine,
                    more(i)
                ),
            )
            .unwrap();
            Proc::start(
                &live_exe,
                &[
                    "--twin".into(),
                    "--twin-scans".into(),
                    pace.0.to_string(),
                    "--twin-from".into(),
                    format!("{:.1}", 5.0 + 0.4 * i as f64),
                    "--twin-period".into(),
                    pace.1.to_string(),
                    "--twin-placement".into(),
                    {
                        let (o, az) = placement(i);
                        format!("{},{},{},{az}", o[0], o[1], o[2])
                    },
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
        .collect()
}

/// Messages stored, all machines.
pub fn stored(db: &str) -> u64 {
    Store::open(db)
        .and_then(|mut s| s.machines())
        .map(|m| m.values().map(|v| v.0).sum())
        .unwrap_or(0)
}

/// Waits until every machine has mapped all its scans and the database holds as many of
/// its messages as its outbox, for 3 s on end (a machine's last plan is announced after
/// its last scan's line); `each` runs once per look (to forge messages meanwhile).
pub fn wait_all_in(db: &str, machines: &[Machine], logs: impl Fn() -> String, each: impl FnMut()) {
    wait_all_in_of(db, machines, SCANS, logs, each)
}

/// As `wait_all_in`, for machines of `scans` scans each.
pub fn wait_all_in_of(
    db: &str,
    machines: &[Machine],
    scans: usize,
    logs: impl Fn() -> String,
    mut each: impl FnMut(),
) {
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut since: Option<(Instant, Vec<usize>)> = None;
    loop {
        each();
        let done = machines.iter().all(|m| {
            let events = std::fs::read_to_string(m.state.join("events.jsonl")).unwrap_or_default();
            events.lines().count() >= scans
        });
        let all_in = done
            && machines.iter().all(|m| {
                let want = outbox_lines(m).len() as u64;
                Store::open(db)
                    .and_then(|mut s| s.seqs(&m.origin))
                    .is_ok_and(|seqs| seqs.len() as u64 == want)
            });
        let lengths: Vec<usize> = machines.iter().map(|m| outbox_lines(m).len()).collect();
        match &since {
            Some((t, l)) if all_in && *l == lengths => {
                if t.elapsed() >= Duration::from_secs(3) {
                    return;
                }
            }
            _ => since = all_in.then(|| (Instant::now(), lengths)),
        }
        assert!(
            Instant::now() < deadline,
            "not every message reached the office:\n{}",
            logs()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Nothing lost, nothing doubled, and what the office answers is each machine's own.
pub fn assert_every_outbox_stored_once(store: &mut Store, machines: &[Machine]) {
    for m in machines {
        let outbox = outbox_lines(m);
        let events = std::fs::read_to_string(m.state.join("events.jsonl")).unwrap();
        // The seqs are 1..=N, once each.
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
        let surface = outbox
            .iter()
            .filter(|e| matches!(e.body, Body::Surface(_)))
            .count();
        assert!(surface > 0, "{}: no surface sent", m.origin);
        assert_eq!(store.rows("surface", &m.origin).unwrap(), surface as u64);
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
            // Its centreline in the mine: the straight roadway's two ends, where the
            // placement puts them (to the mm the machine rounds to).
            let i = machines.iter().position(|x| x.origin == m.origin).unwrap();
            let line = got
                .centre_wkt
                .as_deref()
                .and_then(cutmap_office::store::wkt::parse_linestring_z)
                .unwrap_or_else(|| panic!("{} at {mid}: {:?}", m.origin, got.centre_wkt));
            let ends = [got.section.chainage_from_m, got.section.chainage_to_m];
            assert_eq!(line.len(), 2, "{} at {mid}: {line:?}", m.origin);
            for (p, c) in line.iter().zip(ends) {
                let want = mine_point(i, c);
                assert!(
                    (0..3).all(|k| (p[k] - want[k]).abs() <= 0.0005 + 1e-9),
                    "{} at chainage {c}: {p:?}, expected {want:?}",
                    m.origin
                );
            }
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
}

/// The unrolled map the office puts together from a machine's surface rows is, column by
/// column to the millimetre, the machine's own map (its last snapshot, opened as the
/// machine opens it); at the machine's first snapshot it is a part of it, and before its
/// first message there is none. `cutmap-office map` draws it and the change since.
pub fn assert_the_office_map_is_each_machines(db: &str, machines: &[Machine], dir: &Path) {
    use cutmap_office::map::{map_at, Grid};
    let mut store = Store::open(db).unwrap();
    for m in machines {
        let design = m.state.join("twin-design.toml");
        let own = cutmap_live::service::LiveMap::open(
            &design,
            &m.state.join("twin-machine.toml"),
            &m.state,
            cutmap_live::config::LiveConfig::default(),
            "the test".into(),
        )
        .unwrap();
        let want: std::collections::BTreeSet<(i32, u32, i16)> = own
            .map()
            .columns()
            .iter()
            .filter_map(|c| Some((c.i, c.u_bin, cutmap_core::engine::delta_mm(c.delta)?)))
            .collect();
        assert!(want.len() > 1000, "{}: {} columns", m.origin, want.len());
        let grid = Grid::of_design_file(&design).unwrap();
        let key = (SITE, m.origin.roadway.as_str());
        let now = map_at(&mut store, &grid, key, unix_now()).unwrap();
        let got: std::collections::BTreeSet<(i32, u32, i16)> = now
            .columns
            .iter()
            .map(|c| (c.i, c.u_bin, (c.delta * 1e3).round() as i16))
            .collect();
        assert_eq!(got.len(), now.columns.len(), "a column twice");
        assert_eq!(got, want, "{}", m.origin);
        // The first snapshot's map (after the first scan) is older and smaller.
        let outbox = outbox_lines(m);
        // The first snapshot's last row (its rows are made one after another).
        let surface = |e: &&Envelope| match &e.body {
            Body::Surface(s) => Some(s.map_scan),
            _ => None,
        };
        let first_scan = outbox.iter().find_map(|e| surface(&e)).unwrap();
        let first = outbox
            .iter()
            .filter(|e| surface(e) == Some(first_scan))
            .map(|e| e.time_unix_s)
            .fold(f64::MIN, f64::max);
        let early = map_at(&mut store, &grid, key, first).unwrap();
        assert!(
            !early.columns.is_empty() && early.columns.len() < now.columns.len(),
            "{}: {} columns at the first snapshot, {} at the end",
            m.origin,
            early.columns.len(),
            now.columns.len()
        );
        let before = outbox[0].time_unix_s - 1.0;
        assert!(map_at(&mut store, &grid, key, before)
            .unwrap()
            .columns
            .is_empty());
        // The command draws both.
        let office = PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office"));
        for (name, extra) in [
            ("map", vec![]),
            ("change", vec!["--since".to_string(), format!("{first}")]),
        ] {
            let png = dir.join(format!("{}-{name}.png", m.origin.roadway));
            let out = Command::new(&office)
                .args(["map", "--db", db, "--site", SITE, "--roadway"])
                .arg(&m.origin.roadway)
                .arg("--design")
                .arg(&design)
                .args(extra)
                .arg("--out")
                .arg(&png)
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout).to_string()
                + &String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "{text}");
            assert!(text.contains("wrote"), "{text}");
            let bytes = std::fs::read(&png).unwrap();
            assert_eq!(&bytes[1..4], b"PNG");
            // The IHDR's width and height: the report's unrolled map's size.
            let wh = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
            assert_eq!((wh(16), wh(20)), (1400, 700), "{name}");
        }
        // A design at other cells is refused, with the machine named.
        let wrong = dir.join("wrong-design.toml");
        std::fs::write(
            &wrong,
            std::fs::read_to_string(&design)
                .unwrap()
                .replacen("cell_m = 0.10", "cell_m = 0.20", 1),
        )
        .unwrap();
        let g = Grid::of_design_file(&wrong).unwrap();
        let err = map_at(&mut store, &g, key, unix_now()).err().unwrap();
        assert!(
            format!("{err:#}").contains(&format!("{} seq", m.origin)),
            "{err:#}"
        );
        // So is the same grid from another design file (its fingerprint differs), where
        // the grid alone would let a wrong map through.
        let other = dir.join("other-design.toml");
        let text = std::fs::read_to_string(&design).unwrap();
        std::fs::write(&other, format!("# another version\n{text}")).unwrap();
        let g = Grid::of_design_file(&other).unwrap();
        let err = format!(
            "{:#}",
            map_at(&mut store, &g, key, unix_now()).err().unwrap()
        );
        assert!(
            err.contains("XXH3") && err.contains(&format!("{} seq", m.origin)),
            "{err}"
        );
    }
}

/// The office's page, read by Python's `urllib` (a client no one here wrote): it lists
/// every roadway, draws a roadway's map at a date byte for byte as `cutmap-office map`
/// does, and answers a bad date or an unknown roadway with what was expected.
pub fn assert_the_page_draws_each_roadway(db: &str, machines: &[Machine], dir: &Path) {
    let port = free_port();
    let mut args: Vec<String> = vec!["page", "--db", db, "--site", SITE, "--listen"]
        .into_iter()
        .map(String::from)
        .collect();
    args.push(format!("127.0.0.1:{port}"));
    for m in machines {
        args.push("--design".into());
        args.push(format!(
            "{}={}",
            m.origin.roadway,
            m.state.join("twin-design.toml").display()
        ));
    }
    let office = PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office"));
    let mut page = Proc::start(&office, &args, dir.join("page.log"));
    let at = format!("{:.3}", unix_now());
    let m = &machines[1];
    let want = dir.join("page-want.png");
    let out = Command::new(&office)
        .args(["map", "--db", db, "--site", SITE, "--roadway"])
        .arg(&m.origin.roadway)
        .arg("--design")
        .arg(m.state.join("twin-design.toml"))
        .args(["--at", &at, "--out"])
        .arg(&want)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let script = r#"
import sys, time, urllib.request, urllib.error
base, out = sys.argv[1], sys.argv[2]
def get(path):
    try:
        with urllib.request.urlopen(base + path, timeout=60) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()
for _ in range(200):
    try:
        get("/")
        break
    except OSError:
        time.sleep(0.1)
status, kind, body = get("/")
assert status == 200 and kind.startswith("text/html"), (status, kind)
open(out + ".html", "wb").write(body)
for path, name in ((sys.argv[3], "png"), ("/map.png?roadway=r1&at=yesterday", "bad"), ("/map.png?roadway=r9", "unknown"), ("/map.png?roadway=r1&at=10", "early")):
    status, kind, body = get(path)
    open(out + "." + name, "wb").write(("%d %s\n" % (status, kind)).encode() + body)
"#;
    let base = format!("http://127.0.0.1:{port}");
    let stem = dir.join("page");
    let py = Command::new("python3")
        .args(["-c", script, &base])
        .arg(&stem)
        .arg(format!("/map.png?roadway={}&at={at}", m.origin.roadway))
        .output()
        .unwrap();
    let log = page.log();
    page.term();
    assert!(py.status.success(), "{py:?}\n{log}");
    let read = |ext: &str| std::fs::read(stem.with_extension(ext)).unwrap();
    let html = String::from_utf8(read("html")).unwrap();
    for m in machines {
        assert!(
            html.contains(&format!("<h2>{}</h2>", m.origin.roadway)),
            "{html}"
        );
        assert!(html.contains(&format!("{} (", m.origin.machine)), "{html}");
    }
    let png = read("png");
    let head = b"200 image/png\n";
    assert_eq!(&png[..head.len()], head);
    assert!(
        png[head.len()..] == std::fs::read(&want).unwrap()[..],
        "the page's picture is not cutmap-office map's"
    );
    let text = |ext: &str| String::from_utf8_lossy(&read(ext)).to_string();
    let bad = text("bad");
    assert!(
        bad.starts_with("400 ") && bad.contains("at \"yesterday\": expected"),
        "{bad}"
    );
    let unknown = text("unknown");
    assert!(
        unknown.starts_with("404 ") && unknown.contains("roadway \"r9\""),
        "{unknown}"
    );
    let early = text("early");
    assert!(
        early.starts_with("404 ") && early.contains("no surface stored"),
        "{early}"
    );
}

/// A damaged store: rows whose run overflows, overlaps another, or holds a blob of the
/// wrong size are named by machine and seq, never drawn; a command that reads does not
/// create a database, and a picture that cannot be written leaves no part behind.
pub fn assert_damaged_rows_are_named(db: &str, machines: &[Machine], dir: &Path) {
    use cutmap_office::map::{map_at, Grid};
    let m = &machines[0];
    let design = m.state.join("twin-design.toml");
    let grid = Grid::of_design_file(&design).unwrap();
    let key = (SITE, m.origin.roadway.as_str());
    let seq: i64 = rusqlite::Connection::open(db)
        .unwrap()
        .query_row(
            // The newest row of the last run: one of the map at "now".
            "SELECT seq FROM surface WHERE roadway = ?1
             ORDER BY first_slice DESC, time_unix_s DESC, seq DESC LIMIT 1",
            [&m.origin.roadway],
            |r| r.get(0),
        )
        .unwrap();
    for (n, (damage, said)) in [
        ("UPDATE surface SET first_slice = 4294967290", "lie beyond"),
        (
            "UPDATE surface SET delta_mm = substr(delta_mm, 1, 101)",
            "delta_mm holds 0",
        ),
        (
            "UPDATE surface SET delta_mm = substr(delta_mm, 1, 100)",
            "delta_mm holds 50",
        ),
        (
            "UPDATE surface SET slices = 0, delta_mm = x''",
            "at least one slice",
        ),
        (
            "UPDATE surface SET first_slice = first_slice + 1",
            "overlap",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let copy = dir.join(format!("damaged{n}.sqlite"));
        std::fs::copy(db, &copy).unwrap();
        let c = rusqlite::Connection::open(&copy).unwrap();
        c.execute(
            &format!("{damage} WHERE roadway = ?1 AND seq = ?2"),
            rusqlite::params![m.origin.roadway, seq],
        )
        .unwrap();
        drop(c);
        let mut store = Store::open_to_read(copy.to_str().unwrap()).unwrap();
        let err = format!(
            "{:#}",
            map_at(&mut store, &grid, key, unix_now()).err().unwrap()
        );
        assert!(
            err.contains(&format!("{} seq", m.origin)) && err.contains(said),
            "{damage}: {err}"
        );
    }
    let office = PathBuf::from(env!("CARGO_BIN_EXE_cutmap-office"));
    let run = |db: &Path, out: &Path| {
        Command::new(&office)
            .args(["map", "--site", SITE, "--roadway", "r0", "--db"])
            .arg(db)
            .arg("--design")
            .arg(&design)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let missing = dir.join("no-such.sqlite");
    let out = run(&missing, &dir.join("x.png"));
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && text.contains("no such database file"),
        "{text}"
    );
    assert!(!missing.exists(), "a reader created the database");
    let folder = dir.join("a-folder");
    std::fs::create_dir_all(&folder).unwrap();
    let out = run(Path::new(db), &folder);
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && text.contains("a folder"), "{text}");
    let parts: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".part"))
        .collect();
    assert!(parts.is_empty(), "{parts:?}");
}

//! `cutmap plan` end to end: from scans and from a saved map (`--map`) it gives the same
//! commands, byte for byte on every run, and `--dry-run` writes none; `--stations auto`
//! plans a hump longer than one station reaches from several stations without a pose,
//! every command's ball inside the outline band, and refuses a machine file without a
//! crawler speed with its file and line.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_cutmap"))
}
fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A 4.2 m × 3.2 m rectangular roadway's left wall and floor, roadway frame, with rock
/// 0.25 m proud of the left wall at chainage 7.0–7.6 m, 1.2–1.8 m up.
fn write_scan(dir: &Path) -> PathBuf {
    write_scan_with_hump(dir, 7.0..7.6)
}

/// [`write_scan`] with the hump over the chainages `hump`.
fn write_scan_with_hump(dir: &Path, hump_s: std::ops::Range<f64>) -> PathBuf {
    let mut pts = Vec::new();
    let mut s = 2.0;
    while s < 12.0 {
        let mut z = 0.05;
        while z < 3.15 {
            let hump = hump_s.contains(&s) && (1.2..1.8).contains(&z);
            pts.push([s, if hump { 1.85 } else { 2.1 }, z]);
            z += 0.02;
        }
        let mut y = -2.05;
        while y < 2.05 {
            pts.push([s, y, 0.0]);
            y += 0.02;
        }
        s += 0.02;
    }
    let p = dir.join("scan.ply");
    cutmap_io::write_points_ply(&p, &pts).unwrap();
    p
}

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(bin())
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

#[test]
fn plan_from_scans_and_from_a_saved_map_agree_and_repeat() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scan = write_scan(d);
    let design = d.join("design.toml");
    std::fs::write(
        &design,
        "[[alignment.element]]\nkind = \"straight\"\nlength_m = 20.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 4.2\nheight_m = 3.2\n\n[detect]\nface = \"none\"\n",
    )
    .unwrap();
    let machine = repo().join("examples/machines/ebz_class.toml");
    let s = |p: &Path| p.display().to_string();
    let common = |out: &Path| {
        vec![
            "plan".to_string(),
            "--design".into(),
            s(&design),
            "--machine".into(),
            s(&machine),
            "--pose".into(),
            "1.3,0,0,0,0,0".into(),
            "--no-pictures".into(),
            "--out".into(),
            s(out),
        ]
    };
    // From the scan, twice.
    let mut outs = Vec::new();
    for k in 0..2 {
        let out = d.join(format!("plan{k}"));
        let mut a = common(&out);
        a.push(s(&scan));
        let (ok, log) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(ok, "{log}");
        outs.push(out);
    }
    let c0 = std::fs::read(outs[0].join("commands.csv")).unwrap();
    let c1 = std::fs::read(outs[1].join("commands.csv")).unwrap();
    assert_eq!(c0, c1, "same input, same command bytes");
    assert_eq!(
        std::fs::read(outs[0].join("commands.json")).unwrap(),
        std::fs::read(outs[1].join("commands.json")).unwrap()
    );
    let rows = String::from_utf8(c0.clone()).unwrap().lines().count();
    assert!(rows > 1, "the hump must give commands");
    // From the map the first run saved.
    let out = d.join("from_map");
    let mut a = common(&out);
    a.push("--map".into());
    a.push(s(&outs[0].join("map.cutmap")));
    let (ok, log) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{log}");
    assert_eq!(
        std::fs::read(out.join("commands.csv")).unwrap(),
        c0,
        "a saved map plans the same"
    );
    // Dry run: checks, reports, writes no commands.
    let out = d.join("dry");
    let mut a = common(&out);
    a.push("--dry-run".into());
    a.push(s(&scan));
    let (ok, log) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{log}");
    assert!(log.contains("dry run"), "{log}");
    assert!(!out.join("commands.csv").exists());
}

const DESIGN: &str = "[[alignment.element]]\nkind = \"straight\"\nlength_m = 20.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 4.2\nheight_m = 3.2\n\n[detect]\nface = \"none\"\n";

#[test]
fn stations_auto_plans_a_long_hump_from_several_stations() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scan = write_scan_with_hump(d, 7.0..8.6);
    let design = d.join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let machine = repo().join("examples/machines/ebz_class.toml");
    let s = |p: &Path| p.display().to_string();
    let out = d.join("stations");
    let args = [
        "plan".to_string(),
        "--design".into(),
        s(&design),
        "--machine".into(),
        s(&machine),
        "--stations".into(),
        "auto".into(),
        "--no-pictures".into(),
        "--out".into(),
        s(&out),
        s(&scan),
    ];
    let (ok, log) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{log}");
    assert!(log.contains("needs "), "{log}");
    let csv = std::fs::read_to_string(out.join("commands.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..4],
        &["station", "station_chainage_m", "index", "time_s"]
    );
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let g = cutmap_core::plan::MachineModel::ebz_class_example().geometry;
    let (mut stations, mut cuts, mut trams) = (std::collections::BTreeSet::new(), 0, 0);
    let mut last_time = -1.0;
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), header.len(), "{line}");
        assert_eq!(f[col("index")].parse::<usize>().unwrap(), i);
        let t: f64 = f[col("time_s")].parse().unwrap();
        assert!(t >= last_time, "times run on: {line}");
        last_time = t;
        let station: usize = f[col("station")].parse().unwrap();
        let chainage: f64 = f[col("station_chainage_m")].parse().unwrap();
        stations.insert((station, (chainage * 1000.0).round() as i64));
        if f[col("kind")] == "Tram" {
            trams += 1;
            continue;
        }
        cuts += usize::from(f[col("kind")] == "Cut");
        // The head from the joints alone, the body on the centre line at the station
        // (straight roadway along X): its ball must stay inside the rectangle widened by
        // the 0.1 m band, with the 0.01 m safety margin.
        let deg = |n: &str| f[col(n)].parse::<f64>().unwrap().to_radians();
        let q = cutmap_core::kinematics::JointState::new(
            deg("theta1_deg"),
            deg("theta2_deg"),
            f[col("d_m")].parse().unwrap(),
        );
        let h = cutmap_core::kinematics::forward(&g, &q);
        let head = [chainage + h[0], h[1], h[2]];
        for (k, name) in ["head_x_m", "head_y_m", "head_z_m"].iter().enumerate() {
            let v: f64 = f[col(name)].parse().unwrap();
            assert!((v - head[k]).abs() < 1e-3, "{name} {v} vs {head:?}");
        }
        let r = g.head_radius;
        assert!(head[1].abs() + r <= 2.1 + 0.1 - 0.01 + 1e-4, "{line}");
        assert!(head[2] - r >= -0.1 + 0.01 - 1e-4, "{line}");
        assert!(head[2] + r <= 3.2 + 0.1 - 0.01 + 1e-4, "{line}");
    }
    assert!(cuts > 0);
    let n = stations.len();
    assert!(
        n >= 2,
        "a 1.6 m hump needs more than one station: {stations:?}"
    );
    assert_eq!(
        stations.iter().map(|s| s.0).collect::<Vec<_>>(),
        (0..n).collect::<Vec<_>>(),
        "one chainage per station"
    );
    assert_eq!(trams, n - 1, "one tram between consecutive stations");
    assert!(log.contains(&format!("{n} stations, ")), "{log}");
}

#[test]
fn stations_auto_needs_a_crawler_speed_with_its_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scan = write_scan(d);
    let design = d.join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let text = std::fs::read_to_string(repo().join("examples/machines/ebz_class.toml")).unwrap();
    let start = text.find("[tramming]").unwrap();
    let end = start + text[start..].find("speed_m_per_s").unwrap();
    let end = end + text[end..].find('\n').unwrap() + 1;
    let cut = format!("{}{}", &text[..start], &text[end..]);
    let machine = d.join("machine.toml");
    std::fs::write(&machine, &cut).unwrap();
    let s = |p: &Path| p.display().to_string();
    let args = [
        "plan".to_string(),
        "--design".into(),
        s(&design),
        "--machine".into(),
        s(&machine),
        "--stations".into(),
        "auto".into(),
        "--no-pictures".into(),
        "--out".into(),
        s(&d.join("out")),
        s(&scan),
    ];
    let (ok, log) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!ok, "{log}");
    let want = format!(
        "{}:{}: tramming.speed_m_per_s: missing",
        s(&machine),
        cut.lines().count()
    );
    assert!(log.contains(&want), "want {want:?} in {log}");
}

/// Issue 17: `plan` from the boom's state now. Started where the plan without a state
/// ends (its last command's joints), the first move's time is the slowest cylinder's
/// |Δl| / speed from that command's strokes to the new first command's, the example
/// file's speeds written down here (slew 0.04, lift 0.05, telescope 0.05 m/s); the same
/// state given as strokes gives the same plan; a state outside the limits and a
/// malformed flag are refused, saying why.
#[test]
fn plan_from_the_booms_state_now_times_and_checks_the_first_move() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scan = write_scan(d);
    let design = d.join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let machine = repo().join("examples/machines/ebz_class.toml");
    let s = |p: &Path| p.display().to_string();
    let go = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut a = vec![
            "plan".to_string(),
            "--design".into(),
            s(&design),
            "--machine".into(),
            s(&machine),
            "--pose".into(),
            "1.3,0,0,0,0,0".into(),
            "--no-pictures".into(),
            "--out".into(),
            s(&out),
        ];
        a.extend(extra.iter().map(|x| x.to_string()));
        a.push(s(&scan));
        let (ok, log) = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
        (ok, log, out)
    };
    let json = |p: PathBuf| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    // Without a state the first move is neither timed nor checked.
    let (ok, log, none) = go("none", &[]);
    assert!(ok, "{log}");
    assert!(json(none.join("plan.json"))["start_move_time_s"].is_null());
    let c0 = json(none.join("commands.json"));
    let last = &c0[c0.as_array().unwrap().len() - 1];
    let deg = |k: &str| last[k].as_f64().unwrap();
    let joints = format!("{},{},{}", deg("theta1_deg"), deg("theta2_deg"), deg("d_m"));
    let (ok, log, from_joints) = go("joints", &["--boom-joints", &joints]);
    assert!(ok, "{log}");
    assert!(log.contains("first move"), "{log}");
    let c1 = json(from_joints.join("commands.json"));
    let (a, b) = (&last["strokes"], &c1[0]["strokes"]);
    let dl = |k: &str| (a[k].as_f64().unwrap() - b[k].as_f64().unwrap()).abs();
    let want = (dl("slew_left") / 0.04)
        .max(dl("slew_right") / 0.04)
        .max(dl("lift") / 0.05)
        .max(dl("telescopic") / 0.05);
    let got = json(from_joints.join("plan.json"))["start_move_time_s"]
        .as_f64()
        .unwrap();
    assert!(
        want > 1.0,
        "the first command is away from the start: {want} s"
    );
    assert!(
        (got - want).abs() < 1e-6,
        "first move {got} s, by hand {want} s"
    );
    // The same state as the stroke sensors read it.
    let st = |k: &str| a[k].as_f64().unwrap();
    let strokes = format!(
        "{},{},{},{}",
        st("slew_left"),
        st("slew_right"),
        st("lift"),
        st("telescopic")
    );
    let (ok, log, from_strokes) = go("strokes", &["--boom-strokes", &strokes]);
    assert!(ok, "{log}");
    let got_s = json(from_strokes.join("plan.json"))["start_move_time_s"]
        .as_f64()
        .unwrap();
    assert!((got_s - got).abs() < 1e-6, "{got_s} vs {got}");
    assert_eq!(
        json(from_strokes.join("commands.json"))
            .as_array()
            .unwrap()
            .len(),
        c1.as_array().unwrap().len()
    );
    // Slewed 60°: beyond the ±38° the example boom slews.
    let (ok, log, _) = go("beyond", &["--boom-joints", "60,0,0.1"]);
    assert!(!ok && log.contains("plan.start"), "{log}");
    let (ok, log, _) = go("malformed", &["--boom-joints", "0,0"]);
    assert!(!ok && log.contains("expected 3 finite numbers"), "{log}");
    let (ok, log, _) = go(
        "both",
        &["--boom-joints", "0,0,0", "--boom-strokes", "0,0,0,0"],
    );
    assert!(!ok && log.contains("cannot be used with"), "{log}");
}

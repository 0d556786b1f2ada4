//! `cutmap plan` end to end: from scans and from a saved map (`--map`) it gives the same
//! commands, byte for byte on every run, and `--dry-run` writes none.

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
    let mut pts = Vec::new();
    let mut s = 2.0;
    while s < 12.0 {
        let mut z = 0.05;
        while z < 3.15 {
            let hump = (7.0..7.6).contains(&s) && (1.2..1.8).contains(&z);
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

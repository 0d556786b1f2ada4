//! The pipeline against the engine fed by hand: a run over files gives the map the engine
//! gives the same points, and a run resumed from the map saved after its second scan
//! gives that map too, telling its observer which scans were already in.

use std::path::{Path, PathBuf};

use cutmap_core::engine::{RoadwayMap, ScanSummary};
use cutmap_core::frames::{Cloud, Roadway};
use cutmap_pipeline::{build_map, run, Job, MapSettings, Observer, Scans};

const DESIGN: &str = r#"name = "pipeline-test"

[[alignment.element]]
kind = "straight"
length_m = 10.0

[section]
shape = "rectangle"
width_m = 4.0
height_m = 3.0

[raster]
cell_m = 0.10

[detect]
face = "none"
"#;

/// Scan `n`: the design surface from chainage 0 to 3 + 2n m on a grid offset per scan,
/// with a 0.2 m hump on the left wall at 2–3 m.
fn scan(n: usize) -> Vec<[f64; 3]> {
    let step = 0.04;
    let off = 0.01 * n as f64;
    let mut v = Vec::new();
    let mut s = off;
    while s < 3.0 + 2.0 * n as f64 {
        let mut b = -2.0 + off;
        while b < 2.0 {
            v.push([s, b, 0.0]);
            v.push([s, b, 3.0]);
            b += step;
        }
        let mut z = off;
        while z < 3.0 {
            let hump = (2.0..3.0).contains(&s) && (1.0..2.0).contains(&z);
            v.push([s, if hump { 1.8 } else { 2.0 }, z]);
            v.push([s, -2.0, z]);
            z += step;
        }
        s += step;
    }
    v
}

#[derive(Default)]
struct Told {
    already: Vec<PathBuf>,
    mapped: Vec<PathBuf>,
}

impl Observer for Told {
    fn already_in_map(&mut self, file: &Path) {
        self.already.push(file.to_path_buf());
    }
    fn mapped(&mut self, file: &Path, _s: &ScanSummary) {
        self.mapped.push(file.to_path_buf());
    }
}

fn job(dir: &Path, files: &[PathBuf], save: &str, resume: Option<PathBuf>) -> Job {
    Job {
        design_file: dir.join("design.toml"),
        settings: MapSettings::default(),
        scans: Scans {
            files: files.to_vec(),
            mine_to_roadway: None,
            list: None,
        },
        machine_file: None,
        save_dir: dir.join(save),
        resume,
    }
}

#[test]
fn a_run_over_files_is_the_engine_over_their_points_and_resumes_to_the_same_map() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(dir.join("design.toml"), DESIGN).unwrap();
    let files: Vec<PathBuf> = (0..3)
        .map(|n| {
            let p = dir.join(format!("scan{n}.ply"));
            cutmap_io::write_points_ply(&p, &scan(n)).unwrap();
            p
        })
        .collect();
    let design = cutmap_io::config::load_design(&dir.join("design.toml")).unwrap();

    // The engine by hand.
    let mut by_hand = RoadwayMap::new(&design.design, design.cell, design.detect.clone()).unwrap();
    for n in 0..3 {
        by_hand.add_roadway_scan(&Cloud::<Roadway>::assume_frame(scan(n)), None);
    }
    assert!(by_hand.report().cells.under > 0, "the hump is seen");

    // The whole run.
    for d in ["whole", "first", "rest"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    let map = build_map(&design, &MapSettings::default(), None).unwrap();
    let mut told = Told::default();
    let whole = run(job(dir, &files, "whole", None), map, &mut told).unwrap();
    assert_eq!(whole.map.cells_raw(), by_hand.cells_raw());
    assert_eq!(told.mapped, files);
    assert!(told.already.is_empty());

    // Two scans, then the run resumed from their saved map with all three.
    let map = build_map(&design, &MapSettings::default(), None).unwrap();
    run(
        job(dir, &files[..2], "first", None),
        map,
        &mut Told::default(),
    )
    .unwrap();
    let map = build_map(&design, &MapSettings::default(), None).unwrap();
    let mut told = Told::default();
    let resumed = run(
        job(dir, &files, "rest", Some(dir.join("first/map.cutmap"))),
        map,
        &mut told,
    )
    .unwrap();
    assert_eq!(told.already, files[..2].to_vec());
    assert_eq!(told.mapped, files[2..].to_vec());
    assert_eq!(resumed.map.cells_raw(), by_hand.cells_raw());
    assert_eq!(
        std::fs::read(dir.join("rest/map.cutmap")).unwrap(),
        std::fs::read(dir.join("whole/map.cutmap")).unwrap(),
        "the saved maps are the same bytes"
    );

    // Resuming with other scans is refused, naming the scan.
    let map = build_map(&design, &MapSettings::default(), None).unwrap();
    let other = [files[1].clone(), files[0].clone(), files[2].clone()];
    let e = run(
        job(dir, &other, "rest", Some(dir.join("first/map.cutmap"))),
        map,
        &mut Told::default(),
    )
    .err()
    .expect("refused");
    assert!(
        format!("{e:#}").contains("scan 1 of this run differs"),
        "{e:#}"
    );
}

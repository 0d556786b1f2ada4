//! Whole processes on the bench file, side by side in one run: the `cutmap detect
//! --no-pictures` a user runs (the file written as binary PLY, with a design file of the
//! bench's design), and the peers of `../shared/peers/` where they are built or
//! installed — Bonxai's `setValue` and `insertPointCloud` (`target/peers/bonxai_bench*`,
//! pinned to one core with `taskset` when there is one) and CloudCompare's cloud-to-mesh
//! distance (`CloudCompare` on the PATH, the design mesh from `design_mesh.py`). Rounds
//! alternate the sides so that a slow spell of the shared machine falls on both.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};

/// The bench design as a design file (`main.rs` builds the same design in code).
fn design_toml(length_m: f64, cell_m: f64) -> String {
    format!(
        "name = \"bench\"\n\n[[alignment.element]]\nkind = \"straight\"\nlength_m = {length_m}\n\n\
         [section]\nshape = \"semicircular_arch\"\nwidth_m = 5.0\nwall_height_m = 3.0\n\n\
         [raster]\ncell_m = {cell_m}\n\n[detect]\nface = \"none\"\nmin_hits = 1\n"
    )
}

/// What was found to run.
pub struct Sides {
    cutmap: Option<PathBuf>,
    bonxai: Option<PathBuf>,
    bonxai_native: Option<PathBuf>,
    cloudcompare: Option<PathBuf>,
    taskset: bool,
}

fn on_path(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join(name))
            .find(|f| f.is_file())
    })
}

impl Sides {
    /// `cutmap` beside this program, the peers where `../shared/peers/README.md` puts them.
    pub fn find() -> Sides {
        let exe = std::env::current_exe().ok();
        let beside = |n: &str| {
            exe.as_ref()
                .map(|e| e.with_file_name(n))
                .filter(|p| p.is_file())
        };
        let peer = |n: &str| Some(PathBuf::from("target/peers").join(n)).filter(|p| p.is_file());
        Sides {
            cutmap: beside("cutmap"),
            bonxai: peer("bonxai_bench"),
            bonxai_native: peer("bonxai_bench_native"),
            cloudcompare: on_path("CloudCompare"),
            taskset: on_path("taskset").is_some(),
        }
    }

    /// Says on stderr what is missing and how to get it.
    pub fn say_missing(&self) {
        if self.cutmap.is_none() {
            eprintln!("whole process: no cutmap beside cutmap-bench: cargo build --release -p cutmap -p cutmap-bench");
        }
        if self.bonxai_native.is_none() {
            eprintln!("peers: no target/peers/bonxai_bench_native: apt-get install -y g++ libeigen3-dev && bash ../shared/peers/build.sh");
        }
        if self.cloudcompare.is_none() {
            eprintln!("peers: no CloudCompare on the PATH: apt-get install -y cloudcompare");
        }
    }
}

/// The figures of the whole processes, with their ratios; `None` where a side is missing.
#[derive(Debug, Default, serde::Serialize)]
pub struct Figures {
    /// The whole `cutmap detect --no-pictures` process, points per second (median).
    pub detect_cli_points_per_s: Option<f64>,
    /// Its median wall time, s.
    pub detect_cli_s: Option<f64>,
    /// Bonxai `VoxelGrid::setValue` -O3 -march=native, one core, points/s (median).
    pub bonxai_set_value_native_points_per_s: Option<f64>,
    /// Bonxai `setValue` -O3, points/s.
    pub bonxai_set_value_points_per_s: Option<f64>,
    /// Bonxai `ProbabilisticMap::insertPointCloud` -march=native (ray casting), points/s.
    pub bonxai_insert_point_cloud_points_per_s: Option<f64>,
    /// The whole CloudCompare `-C2M_DIST` process on the same points and the design
    /// mesh, median wall time, s.
    pub cloudcompare_c2m_s: Option<f64>,
    /// Our map + classify, one thread, measured in the same rounds, points/s (median).
    pub map_classify_points_per_s: Option<f64>,
    /// Our map + classify with clearing, one thread, same rounds, points/s (median).
    pub clearing_points_per_s: Option<f64>,
    /// map + classify over Bonxai setValue native (paired by round).
    pub ratio_map_classify_to_bonxai_set_value_native: Option<f64>,
    /// With clearing over Bonxai insertPointCloud (paired by round).
    pub ratio_clearing_to_bonxai_insert: Option<f64>,
    /// CloudCompare's whole process time over ours (paired by round).
    pub ratio_detect_cli_to_cloudcompare: Option<f64>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Runs `cmd` to its end; seconds of wall time. Its output is kept for the error.
fn timed(cmd: &mut Command, what: &str) -> Result<(f64, String)> {
    let t = Instant::now();
    let out = cmd.output().with_context(|| format!("cannot run {what}"))?;
    let dt = t.elapsed().as_secs_f64();
    let so = String::from_utf8_lossy(&out.stdout).into_owned();
    if !out.status.success() {
        bail!(
            "{what} failed ({}):\n{}\n{so}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok((dt, so))
}

/// One Bonxai run: points per second from its `RESULT {json}` line.
fn bonxai(sides: &Sides, exe: &Path, f32: &Path, cell: f64, op: &str) -> Result<f64> {
    let mut cmd = if sides.taskset {
        let mut c = Command::new("taskset");
        c.args(["-c", "0"]).arg(exe);
        c
    } else {
        Command::new(exe)
    };
    cmd.arg(f32).arg(cell.to_string()).arg(op).arg("1");
    let (_, so) = timed(&mut cmd, &format!("{} {op}", exe.display()))?;
    let line = so
        .lines()
        .find_map(|l| l.strip_prefix("RESULT "))
        .with_context(|| format!("{}: no RESULT line in {so:?}", exe.display()))?;
    let v: serde_json::Value = serde_json::from_str(line)?;
    v["pts_per_s"]
        .as_f64()
        .with_context(|| format!("{}: no pts_per_s in {line}", exe.display()))
}

/// Runs the whole processes `runs` times, alternating; `ours` measures our one-thread
/// map + classify and clearing in-process for the paired ratios (points/s each).
pub fn measure(
    sides: &Sides,
    prefix: &Path,
    points: &[[f64; 3]],
    length_m: f64,
    cell_m: f64,
    runs: usize,
    ours: &mut dyn FnMut() -> Result<(f64, f64)>,
) -> Result<Figures> {
    let dir = PathBuf::from(format!("{}.whole", prefix.display()));
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let design = dir.join("design.toml");
    std::fs::write(&design, design_toml(length_m, cell_m))?;
    let ply = dir.join("points.ply");
    cutmap_io::write_points_ply(&ply, points)?;
    let f32 = prefix.with_extension("f32");
    let mesh = dir.join("design_mesh.ply");
    if sides.cloudcompare.is_some() && !mesh.is_file() {
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/peers/design_mesh.py");
        timed(
            Command::new("python3").arg(&script).arg(prefix).arg(&mesh),
            "design_mesh.py",
        )?;
    }
    let n = points.len() as f64;
    let mut f = Figures::default();
    let (mut detect, mut set_n, mut set, mut ins, mut cc, mut map, mut clear) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let (mut r_set, mut r_ins, mut r_cc) = (Vec::new(), Vec::new(), Vec::new());
    for round in 0..runs {
        let (m, c) = ours()?;
        map.push(m);
        clear.push(c);
        let mut detect_s = None;
        if let Some(exe) = &sides.cutmap {
            let out = dir.join(format!("out{round}"));
            let (dt, _) = timed(
                Command::new(exe)
                    .arg("detect")
                    .arg("--design")
                    .arg(&design)
                    .arg("--no-pictures")
                    .arg("--out")
                    .arg(&out)
                    .arg(&ply),
                "cutmap detect",
            )?;
            let _ = std::fs::remove_dir_all(&out);
            detect.push(dt);
            detect_s = Some(dt);
        }
        if let Some(exe) = &sides.bonxai_native {
            let v = bonxai(sides, exe, &f32, cell_m, "set_value")?;
            set_n.push(v);
            r_set.push(m / v);
            let v = bonxai(sides, exe, &f32, cell_m, "prob_insert")?;
            ins.push(v);
            r_ins.push(c / v);
        }
        if let Some(exe) = &sides.bonxai {
            set.push(bonxai(sides, exe, &f32, cell_m, "set_value")?);
        }
        if let Some(exe) = &sides.cloudcompare {
            let out = dir.join("cc_out.ply");
            let (dt, _) = timed(
                Command::new(exe)
                    .env("QT_QPA_PLATFORM", "offscreen")
                    .args(["-SILENT", "-NO_TIMESTAMP", "-AUTO_SAVE", "OFF", "-O"])
                    .arg(&ply)
                    .arg("-O")
                    .arg(&mesh)
                    .args(["-C2M_DIST", "-SAVE_CLOUDS", "FILE"])
                    .arg(&out),
                "CloudCompare -C2M_DIST",
            )?;
            let _ = std::fs::remove_file(&out);
            cc.push(dt);
            if let Some(d) = detect_s {
                r_cc.push(dt / d);
            }
        }
    }
    f.detect_cli_s = median(detect);
    f.detect_cli_points_per_s = f.detect_cli_s.map(|s| n / s);
    f.bonxai_set_value_native_points_per_s = median(set_n);
    f.bonxai_set_value_points_per_s = median(set);
    f.bonxai_insert_point_cloud_points_per_s = median(ins);
    f.cloudcompare_c2m_s = median(cc);
    f.map_classify_points_per_s = median(map);
    f.clearing_points_per_s = median(clear);
    f.ratio_map_classify_to_bonxai_set_value_native = median(r_set);
    f.ratio_clearing_to_bonxai_insert = median(r_ins);
    f.ratio_detect_cli_to_cloudcompare = median(r_cc);
    Ok(f)
}

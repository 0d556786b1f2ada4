//! `cutmap detect` with a design whose section comes from a DXF drawing (issue 18): the
//! committed example drawing (written by Python's ezdxf), a synthetic scan of that design
//! surface, and every occupied cell within tolerance.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_cutmap");
const EXAMPLE_DXF: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../examples/designs/custom_dxf.dxf"
);

/// The example's arch: 4.2 m between the walls, walls 2.6 m, a half-circle roof.
const W: f64 = 4.2;
const H: f64 = 2.6;

const DESIGN: &str = r#"name = "cli-dxf"

[[alignment.element]]
kind = "straight"
length_m = 6.0

[section]
shape = "custom"
dxf = "drawings/arch.dxf"
layer = "Section"

[raster]
cell_m = 0.10

[detect]
face = "none"
min_hits = 1
"#;

/// The design surface every 2 cm along 6 m: floor, walls and roof.
fn design_surface() -> Vec<[f64; 3]> {
    let r = W / 2.0;
    let mut v = Vec::new();
    for a in 0..300 {
        let s = (a as f64 + 0.25) * 0.02;
        for b in 0..210 {
            v.push([s, -r + (b as f64 + 0.25) * 0.02, 0.0]);
        }
        for b in 0..130 {
            let z = (b as f64 + 0.25) * 0.02;
            v.push([s, r, z]);
            v.push([s, -r, z]);
        }
        // Roof: 2 cm of arc per point.
        let n = (std::f64::consts::PI * r / 0.02) as usize;
        for b in 0..n {
            let t = (b as f64 + 0.5) / n as f64 * std::f64::consts::PI;
            v.push([s, r * t.cos(), H + r * t.sin()]);
        }
    }
    v
}

#[test]
fn detect_with_a_dxf_section_finds_its_own_design_surface_within_tolerance() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("drawings")).unwrap();
    std::fs::copy(EXAMPLE_DXF, dir.path().join("drawings/arch.dxf")).unwrap();
    let design = dir.path().join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let scan = dir.path().join("scan.ply");
    let pts = design_surface();
    cutmap_io::write_points_ply(&scan, &pts).unwrap();
    let out = dir.path().join("out");
    let o = Command::new(BIN)
        .args(["detect", "--design"])
        .arg(&design)
        .arg("--out")
        .arg(&out)
        .arg(&scan)
        .current_dir(dir.path())
        .output()
        .expect("run cutmap");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "exit {:?}\n{stderr}", o.status);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let cells = &report["cells"];
    assert_eq!(
        report["points_mapped"].as_u64(),
        Some(pts.len() as u64),
        "{report:#}"
    );
    assert_eq!(cells["under"].as_u64(), Some(0), "{report:#}");
    assert_eq!(cells["over"].as_u64(), Some(0), "{report:#}");
    assert_eq!(cells["not_excavated"].as_u64(), Some(0), "{report:#}");
    // Every occupied cell is within tolerance: 100 %.
    let within = cells["within"].as_u64().unwrap();
    assert_eq!(
        Some(within),
        report["occupied_cells"].as_u64(),
        "{report:#}"
    );
    assert!(within > 5000, "{within}");
}

#[test]
fn a_dxf_fault_names_the_design_line_and_the_drawing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("drawings")).unwrap();
    std::fs::write(
        dir.path().join("drawings/arch.dxf"),
        b"  0\nSECTION\n  2\nENTITIES\n",
    )
    .unwrap();
    let design = dir.path().join("design.toml");
    std::fs::write(&design, DESIGN).unwrap();
    let scan = dir.path().join("scan.ply");
    cutmap_io::write_points_ply(&scan, &[[1.0, 0.0, 1.0]]).unwrap();
    let o = Command::new(BIN)
        .args(["detect", "--design"])
        .arg(&design)
        .arg("--out")
        .arg(dir.path().join("out"))
        .arg(&scan)
        .current_dir(dir.path())
        .output()
        .expect("run cutmap");
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    let line = DESIGN.lines().position(|l| l.starts_with("dxf =")).unwrap() + 1;
    assert!(
        stderr.contains(&format!("design.toml:{line}: section.dxf: ")),
        "{stderr}"
    );
    assert!(
        stderr.contains("arch.dxf: line 4: expected the 0/EOF group that ends a DXF file"),
        "{stderr}"
    );
}

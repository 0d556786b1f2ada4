//! DXF section profiles (issue 18) read from files that Python's `ezdxf` (PyPI, a DXF
//! writer nobody here wrote) makes with `tests/python/dxf_write.py`: every one is the same
//! semicircular arch (floor 4.2 m, walls 2.6 m), checked against its analytic area and
//! against the built-in `semicircular_arch` shape, in every form a drawing may hold it;
//! and the faults a survey office's file may have. The committed example
//! (`examples/designs/custom_dxf.dxf`, also written by ezdxf) is read without Python.

mod common;

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use cutmap_core::design::{Outline, Section, Shape};
use cutmap_io::{read_dxf_profile, DxfProfile, DxfRequest, DxfUnit, IoError, UnitSource};

const W: f64 = 4.2;
const H: f64 = 2.6;
/// ezdxf, pinned: the version these files were checked with.
const EZDXF: &str = "ezdxf==1.4.5";

fn analytic_area() -> f64 {
    W * H + PI * W * W / 8.0
}

/// The ezdxf-written cases, made once per test run.
fn cases() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let (py, site) = common::python_with(EZDXF, "ezdxf", "py-dxf");
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dxf-cases");
        let _ = std::fs::remove_dir_all(&dir);
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/dxf_write.py");
        let out = Command::new(&py)
            .arg(script)
            .arg(&dir)
            .env("PYTHONPATH", &site)
            .output()
            .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
        assert!(
            out.status.success(),
            "dxf_write.py failed: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        dir
    })
}

fn case(name: &str) -> PathBuf {
    cases().join(name)
}

fn read(path: &Path, layer: Option<&str>) -> Result<DxfProfile, IoError> {
    read_dxf_profile(path, &DxfRequest { layer, units: None })
}

fn outline(p: &DxfProfile) -> Outline {
    Outline::from_bulged("dxf", &p.vertices).unwrap()
}

fn builtin() -> Outline {
    Section::new(
        "section",
        Shape::SemicircularArch {
            width: W,
            wall_height: H,
        },
    )
    .unwrap()
    .outline()
    .clone()
}

/// The outline is the arch: its area is the analytic one to 1e-9 relative, and the signed
/// deviation of a grid of points around it equals the built-in shape's to 1e-9 m.
fn assert_is_arch(o: &Outline, what: &str) {
    let a = o.area();
    assert!(
        ((a - analytic_area()) / analytic_area()).abs() < 1e-9,
        "{what}: area {a} vs {}",
        analytic_area()
    );
    let b = builtin();
    let mut n = 0;
    for i in 0..=60 {
        for j in 0..=60 {
            let p = [-3.0 + 0.1 * i as f64 + 0.013, -0.5 + 0.1 * j as f64 + 0.007];
            let (d1, d2) = (o.deviation(p).delta, b.deviation(p).delta);
            assert!(
                (d1 - d2).abs() < 1e-9,
                "{what}: deviation at {p:?}: {d1} vs built-in {d2}"
            );
            n += 1;
        }
    }
    assert_eq!(n, 61 * 61);
}

fn message(r: Result<DxfProfile, IoError>) -> String {
    match r {
        Ok(p) => panic!("expected an error, read {} vertices", p.vertices.len()),
        Err(e) => {
            eprintln!("message: {e}");
            e.to_string()
        }
    }
}

#[test]
fn lwpolyline_in_mm_is_the_analytic_arch() {
    let p = read(&case("arch_lw_mm.dxf"), Some("SECTION")).unwrap();
    assert_eq!(p.unit, DxfUnit::Millimetre);
    assert_eq!(p.unit_source, UnitSource::Header);
    assert_eq!(p.layer, "SECTION");
    assert!(p.entities.starts_with("LWPOLYLINE #"), "{}", p.entities);
    assert_eq!(p.vertices.len(), 4);
    assert_is_arch(&outline(&p), "lwpolyline mm");
    // Exact extent, arcs included: the crown at 2.6 + 2.1 m.
    let e = p.extent();
    for (got, want) in e.iter().zip([-2.1, 0.0, 2.1, H + W / 2.0]) {
        assert!((got - want).abs() < 1e-12, "{e:?}");
    }
}

#[test]
fn layer_names_match_case_insensitively() {
    let p = read(&case("arch_lw_mm.dxf"), Some("section")).unwrap();
    assert_eq!(p.layer, "SECTION");
}

#[test]
fn a_layer_named_in_chinese_matches_escaped_or_in_the_gbk_code_page() {
    let gbk = std::fs::read(case("arch_cjk_gbk.dxf")).unwrap();
    // 断 in GBK is B6 CF: the file really holds GBK bytes.
    assert!(gbk.windows(2).any(|w| w == [0xb6, 0xcf]));
    for f in ["arch_cjk_escaped.dxf", "arch_cjk_gbk.dxf"] {
        let p = read(&case(f), Some("断面")).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(p.layer, "断面", "{f}");
        assert_is_arch(&outline(&p), f);
    }
}

#[test]
fn line_arc_chain_in_random_order_and_directions_is_the_same_outline() {
    // The entities are on layer "section"; the roof is two arcs, the floor two lines.
    let order = std::fs::read_to_string(case("arch_chain_order.txt")).unwrap();
    assert_ne!(order.lines().next(), Some("line (-2.1, 0.0) (0.0, 0.0)"));
    let p = read(&case("arch_chain.dxf"), Some("SECTION")).unwrap();
    assert_eq!(p.unit, DxfUnit::Metre);
    assert!(
        p.entities.starts_with("6 curves joined from "),
        "{}",
        p.entities
    );
    assert_is_arch(&outline(&p), "line/arc chain");
}

#[test]
fn an_arc_seen_from_below_is_mirrored_into_place() {
    let p = read(&case("arch_chain_ocs.dxf"), Some("SECTION")).unwrap();
    let e = p.extent();
    for (got, want) in e
        .iter()
        .zip([5.0 - W / 2.0, 0.0, 5.0 + W / 2.0, H + W / 2.0])
    {
        assert!((got - want).abs() < 1e-12, "{e:?}");
    }
    let moved: Vec<([f64; 2], f64)> = p
        .vertices
        .iter()
        .map(|&(q, b)| ([q[0] - 5.0, q[1]], b))
        .collect();
    assert_is_arch(&Outline::from_bulged("dxf", &moved).unwrap(), "ocs arc");
}

#[test]
fn a_branch_is_named() {
    let m = message(read(&case("bad_branch.dxf"), Some("SECTION")));
    assert!(
        m.contains("layer \"SECTION\": expected curves joined end to end, two ends at each point, found 3 curve ends at (2.1, 2.6) m: LWPOLYLINE #"),
        "{m}"
    );
}

#[test]
fn old_style_polyline_in_cm_is_the_same_outline() {
    let p = read(&case("arch_polyline_cm.dxf"), Some("SECTION")).unwrap();
    assert_eq!(p.unit, DxfUnit::Centimetre);
    assert!(p.entities.starts_with("POLYLINE #"), "{}", p.entities);
    assert_is_arch(&outline(&p), "polyline cm");
}

#[test]
fn r12_polyline_drawn_clockwise_is_the_same_outline() {
    let p = read(&case("arch_polyline_r12.dxf"), Some("SECTION")).unwrap();
    assert_eq!(p.unit_source, UnitSource::AssumedMetres);
    assert_is_arch(&outline(&p), "R12 polyline, clockwise");
}

#[test]
fn inches_and_feet_from_the_header() {
    for (f, u) in [
        ("arch_lw_in.dxf", DxfUnit::Inch),
        ("arch_lw_ft.dxf", DxfUnit::Foot),
    ] {
        let p = read(&case(f), Some("SECTION")).unwrap();
        assert_eq!(p.unit, u, "{f}");
        assert_is_arch(&outline(&p), f);
    }
}

#[test]
fn binary_dxf_is_read() {
    let p = read(&case("arch_lw_bin.dxf"), Some("SECTION")).unwrap();
    assert_is_arch(&outline(&p), "binary");
}

#[test]
fn polyline_closed_by_repeating_its_first_vertex() {
    let p = read(&case("arch_lw_repeat.dxf"), Some("SECTION")).unwrap();
    assert_eq!(p.vertices.len(), 4);
    assert_is_arch(&outline(&p), "repeated first vertex");
}

#[test]
fn open_polyline_and_arc_join_and_a_unitless_drawing_is_metres() {
    let p = read(&case("arch_mixed_unitless.dxf"), Some("SECTION")).unwrap();
    assert_eq!(p.unit_source, UnitSource::AssumedMetres);
    assert_eq!(p.unit, DxfUnit::Metre);
    assert_is_arch(&outline(&p), "open polyline + arc");
    // The caller's unit overrides: the same drawing taken as decimetres is 10× smaller.
    let q = read_dxf_profile(
        &case("arch_mixed_unitless.dxf"),
        &DxfRequest {
            layer: Some("SECTION"),
            units: Some(DxfUnit::Decimetre),
        },
    )
    .unwrap();
    assert_eq!(q.unit_source, UnitSource::Caller);
    let a = outline(&q).area();
    assert!((a - analytic_area() / 100.0).abs() < 1e-9 * a, "{a}");
}

#[test]
fn survey_coordinates_are_kept_as_drawn() {
    let p = read(&case("arch_lw_mm_offset.dxf"), Some("SECTION")).unwrap();
    let e = p.extent();
    assert!((e[0] - (38_456.123 - 2.1)).abs() < 1e-9, "{e:?}");
    assert!((e[1] - 4_120.777).abs() < 1e-9, "{e:?}");
}

#[test]
fn without_a_layer_the_one_closed_outline_of_the_drawing_is_taken() {
    // bad_open.dxf: the only closed outline is on layer FRAME.
    let p = read(&case("bad_open.dxf"), None).unwrap();
    assert_eq!(p.layer, "FRAME");
    // arch_lw_mm.dxf: one on SECTION and a frame on FRAME.
    let m = message(read(&case("arch_lw_mm.dxf"), None));
    assert!(
        m.contains(
            "arch_lw_mm.dxf: the drawing: expected exactly one closed outline (name its layer"
        ),
        "{m}"
    );
    assert!(
        m.contains("on layer \"SECTION\"") && m.contains("on layer \"FRAME\""),
        "{m}"
    );
}

#[test]
fn a_layer_with_no_closed_outline_is_refused() {
    let m = message(read(&case("bad_open.dxf"), Some("SECTION")));
    assert!(
        m.contains("bad_open.dxf: layer \"SECTION\": expected a closed outline, found 1 open chain (LWPOLYLINE #"),
        "{m}"
    );
    assert!(m.contains("the nearest free ends are 4.2 m apart"), "{m}");
    let m = message(read(&case("bad_open.dxf"), Some("NO SUCH LAYER")));
    assert!(
        m.contains("layer \"NO SUCH LAYER\": expected a closed outline of LINE, ARC"),
        "{m}"
    );
}

#[test]
fn an_outline_inside_a_block_is_not_followed_and_the_message_says_so() {
    let m = message(read(&case("bad_block.dxf"), Some("SECTION")));
    assert!(
        m.contains("layer \"SECTION\": expected a closed outline of LINE, ARC, CIRCLE, LWPOLYLINE or POLYLINE entities, found no such entity (model space); block references are not followed: explode INSERT #"),
        "{m}"
    );
}

#[test]
fn an_open_chain_names_its_gap() {
    let m = message(read(&case("bad_gap.dxf"), Some("SECTION")));
    assert!(m.contains("bad_gap.dxf: layer \"SECTION\": expected a closed outline, found 1 open chain (4 curves from LINE #"), "{m}");
    assert!(m.contains("the nearest free ends are 0.005 m apart"), "{m}");
    assert!(
        m.contains("at (-2.1, 2.6) m") && m.contains("at (-2.1, 2.595) m"),
        "{m}"
    );
    assert!(m.contains("ARC #") && m.contains("LINE #"), "{m}");
}

#[test]
fn two_closed_outlines_are_refused_by_name() {
    let m = message(read(&case("bad_two.dxf"), Some("SECTION")));
    assert!(
        m.contains("layer \"SECTION\": expected exactly one closed outline (put the others on another layer), found 2: LWPOLYLINE #"),
        "{m}"
    );
    assert!(
        m.contains("LWPOLYLINE #31 (4.2 × 4.7 m); LWPOLYLINE #32 (3.78 × 4.23 m)"),
        "{m}"
    );
}

#[test]
fn a_spline_on_the_layer_is_refused() {
    let m = message(read(&case("bad_spline.dxf"), Some("SECTION")));
    assert!(
        m.contains(": SPLINE #") && m.contains("cannot be held exactly"),
        "{m}"
    );
}

// ---------------------------------------------------------------- without Python

fn example() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/designs/custom_dxf.dxf"
    ))
}

#[test]
fn committed_example_is_the_arch() {
    let p = read(&example(), Some("SECTION")).unwrap();
    assert_eq!(p.unit, DxfUnit::Millimetre);
    assert_is_arch(&outline(&p), "example");
}

#[test]
fn not_a_dxf_file() {
    let f = common::file("not.dxf", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR");
    let m = message(read(&f, None));
    assert!(
        m.contains("not.dxf: line 1: expected a DXF group code"),
        "{m}"
    );
    assert!(m.contains("binary data"), "{m}");
    let f = common::file("words.dxf", b"secret words of a text file\n");
    let m = message(read(&f, None));
    assert!(
        m.contains("found a line of 27 characters that is not a number"),
        "{m}"
    );
    assert!(!m.contains("secret"), "{m}");
    let f = common::file("empty.dxf", b"");
    let m = message(read(&f, None));
    assert!(
        m.contains("empty.dxf: byte offset 0: expected a DXF file, found an empty file"),
        "{m}"
    );
}

#[test]
fn truncated_dxf_is_refused() {
    let bytes = std::fs::read(example()).unwrap();
    for cut in [bytes.len() / 2, bytes.len() - 8, 40] {
        let f = common::file("cut.dxf", &bytes[..cut]);
        let m = message(read(&f, Some("SECTION")));
        assert!(
            m.contains("cut.dxf: line ")
                && m.contains("expected the 0/EOF group that ends a DXF file"),
            "cut at {cut}: {m}"
        );
    }
}

#[test]
fn a_bad_value_names_its_line() {
    let text = std::fs::read_to_string(example()).unwrap();
    // The first vertex x of the LWPOLYLINE on SECTION: the line after " 10" following
    // "AcDbPolyline" on that entity.
    let lines: Vec<&str> = text.lines().collect();
    let sec = lines
        .iter()
        .enumerate()
        .position(|(i, l)| {
            *l == "AcDbPolyline" && lines[..i].iter().rev().take(8).any(|x| *x == "SECTION")
        })
        .expect("the section LWPOLYLINE");
    let ten = sec + lines[sec..].iter().position(|l| l.trim() == "10").unwrap();
    let mut bad: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    bad[ten + 1] = "1x2".into();
    let f = common::file("badnum.dxf", (bad.join("\n") + "\n").as_bytes());
    let m = message(read(&f, Some("SECTION")));
    assert!(
        m.contains(&format!(
            "badnum.dxf: line {}: expected a number after the group code, found \"1x2\" for group code 10",
            ten + 2
        )),
        "{m}"
    );
    // A bulge (code 42) that is not a number.
    let b42 = sec + lines[sec..].iter().position(|l| l.trim() == "42").unwrap();
    let mut bad: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    bad[b42 + 1] = "one".into();
    let f = common::file("badbulge.dxf", (bad.join("\n") + "\n").as_bytes());
    let m = message(read(&f, Some("SECTION")));
    assert!(
        m.contains(&format!("badbulge.dxf: line {}: expected a number after the group code, found \"one\" for group code 42", b42 + 2)),
        "{m}"
    );
}

#[test]
fn a_drawing_too_big_for_the_memory_budget_is_refused_before_it_is_read() {
    let f = common::file("big.dxf", &vec![b' '; 1 << 20]);
    let old = cutmap_io::memory_limit();
    cutmap_io::set_memory_limit(16 << 20);
    let r = read(&f, Some("SECTION"));
    cutmap_io::set_memory_limit(old);
    let m = message(r);
    assert!(m.contains("big.dxf: its size: expected the dxf crate's parsed drawing (about 24 × the file) within the memory limit of 16777216 bytes"), "{m}");
}

/// Deterministic mutations of the example (bytes flipped, lines dropped or repeated, cut
/// short): every one is read or refused, none panics.
#[test]
fn mutated_files_never_panic() {
    let bytes = std::fs::read(example()).unwrap();
    // A binary copy written by the dxf crate itself, mutated too.
    let mut binary = Vec::new();
    dxf::Drawing::load(&mut &bytes[..])
        .unwrap()
        .save_binary(&mut binary)
        .unwrap();
    let rounds: usize = std::env::var("CUTMAP_DXF_MUTATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(400);
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let f = common::tmp("mutated.dxf");
    let (mut ok, mut refused) = (0, 0);
    for round in 0..rounds {
        let bytes = if round % 8 < 4 { &bytes } else { &binary };
        let mut b = bytes.clone();
        match round % 4 {
            0 => {
                for _ in 0..1 + next() % 8 {
                    let i = (next() as usize) % b.len();
                    b[i] = next() as u8;
                }
            }
            1 => {
                let lines: Vec<&[u8]> = bytes.split(|&c| c == b'\n').collect();
                let drop = (next() as usize) % lines.len();
                b = lines
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != drop)
                    .flat_map(|(_, l)| l.iter().copied().chain([b'\n']))
                    .collect();
            }
            2 => {
                // A digit line turned into another number.
                let s = String::from_utf8_lossy(bytes).to_string();
                let mut lines: Vec<String> = s.lines().map(str::to_string).collect();
                let i = (next() as usize) % lines.len();
                lines[i] = ["-1", "1e308", "nan", "99999999999", "0", "inf", ""]
                    [(next() % 7) as usize]
                    .into();
                b = (lines.join("\n") + "\n").into_bytes();
            }
            _ => {
                let cut = (next() as usize) % b.len();
                b.truncate(cut);
                b.extend_from_slice(b"  0\nEOF\n");
            }
        }
        std::fs::write(&f, &b).unwrap();
        match read(&f, Some("SECTION")) {
            Ok(p) => {
                ok += 1;
                let _ = Outline::from_bulged("m", &p.vertices);
            }
            Err(e) => {
                refused += 1;
                assert!(e.to_string().contains("mutated.dxf"), "{e}");
            }
        }
    }
    assert!(ok > 0 && refused > 0, "{ok} read, {refused} refused");
}

#[test]
fn place_moves_a_drawing_at_survey_coordinates_onto_the_centreline_and_floor() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("dxf-place");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(case("arch_lw_mm_offset.dxf"), dir.join("survey.dxf")).unwrap();
    let design = dir.join("design.toml");
    let text = "[[alignment.element]]\nkind = \"straight\"\nlength_m = 10.0\n\n[section]\nshape = \"custom\"\ndxf = \"survey.dxf\"\nlayer = \"SECTION\"\nplace = true\n";
    std::fs::write(&design, text).unwrap();
    let cfg = cutmap_io::config::load_design(&design).unwrap_or_else(|e| panic!("{e}"));
    assert_is_arch(cfg.design.section.outline(), "placed survey drawing");
}

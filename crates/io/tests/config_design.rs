//! Design files (issue 2): bad input gives clear errors naming the file, the line and the
//! field; the real Maoliling profile loads as a plausible horseshoe; every example design
//! in examples/designs/ loads.

use std::path::{Path, PathBuf};

use cutmap_core::design::Shape;
use cutmap_io::config::{load_design, ConfigError, DesignConfig};

const MAOLILING: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/real/rmtsa_maoliling_design_profiles/design_first_lining.txt"
);
const EXAMPLES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/designs");

/// Writes `text` as `<tmp>/<case>/design.toml` and loads it.
fn load(case: &str, text: &str) -> (PathBuf, Result<DesignConfig, ConfigError>) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("config_design")
        .join(case);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("design.toml");
    std::fs::write(&path, text).unwrap();
    let r = load_design(&path);
    (path, r)
}

fn err(case: &str, text: &str) -> String {
    let (path, r) = load(case, text);
    let e = match r {
        Ok(_) => panic!("{case}: loaded, expected an error"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains(&path.display().to_string()),
        "{case}: no file name in {e:?}"
    );
    e
}

/// 1-based line of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).expect(needle) + 1
}

const STRAIGHT: &str = "[[alignment.element]]\nkind = \"straight\"\nlength_m = 20.0\n";

fn rect(width: &str, extra: &str) -> String {
    format!(
        "name = \"t\"\n{STRAIGHT}\n[section]\nshape = \"rectangle\"\nwidth_m = {width}\nheight_m = 3.5\n{extra}"
    )
}

#[test]
fn negative_width_names_file_line_and_field() {
    let t = rect("-5.0", "");
    let e = err("negative_width", &t);
    let want = format!(
        "design.toml:{}: section.width_m = -5",
        line_of(&t, "width_m")
    );
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("> 0 m"), "{e}");
}

#[test]
fn zero_cell_size() {
    let t = rect("5.0", "\n[raster]\ncell_m = 0.0\n");
    let e = err("zero_cell", &t);
    let want = format!("design.toml:{}: raster.cell_m", line_of(&t, "cell_m"));
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("= 0"), "{e}");
    // Also three edges with one zero.
    let t = rect("5.0", "\n[raster]\ncell_m = [0.1, 0.0, 0.1]\n");
    let e = err("zero_cell_edge", &t);
    assert!(
        e.contains(&format!(
            "design.toml:{}: raster.cell_m[1]",
            line_of(&t, "cell_m")
        )),
        "{e}"
    );
}

#[test]
fn tolerance_larger_than_the_section() {
    let t = format!(
        "{STRAIGHT}\n[section]\nshape = \"rectangle\"\nwidth_m = 4.0\nheight_m = 3.0\n\n[tolerance]\nover_m = 0.1\nunder_m = 3.0\n"
    );
    let e = err("huge_tolerance", &t);
    let want = format!(
        "design.toml:{}: tolerance.under_m = 3",
        line_of(&t, "under_m")
    );
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("inscribed radius"), "{e}");
}

fn custom(vertices: &str) -> String {
    format!("{STRAIGHT}\n[section]\nshape = \"custom\"\nvertices = {vertices}\n")
}

#[test]
fn self_intersecting_custom_outline() {
    // A bow-tie: the floor and roof edges cross in the middle.
    let t = custom("[[-2.0, 0.0], [2.0, 0.0], [-2.0, 3.0], [2.0, 3.0]]");
    let e = err("bow_tie", &t);
    let want = format!("design.toml:{}: section.vertices", line_of(&t, "vertices"));
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("crosses itself"), "{e}");
}

#[test]
fn open_inline_outline_is_closed_automatically() {
    // Documented behaviour: the last vertex joins back to the first, so a rectangle can
    // be given by its four corners without repeating the first (and repeating it is fine).
    for (case, v) in [
        (
            "open_outline",
            "[[-2.0, 0.0], [2.0, 0.0], [2.0, 3.0], [-2.0, 3.0]]",
        ),
        (
            "closed_outline",
            "[[-2.0, 0.0], [2.0, 0.0], [2.0, 3.0], [-2.0, 3.0], [-2.0, 0.0]]",
        ),
    ] {
        let (_, r) = load(case, &custom(v));
        let cfg = r.unwrap();
        let o = cfg.design.section.outline();
        assert!((o.area() - 12.0).abs() < 1e-9, "{case}: {}", o.area());
        assert!((o.length() - 14.0).abs() < 1e-9, "{case}: {}", o.length());
    }
}

#[test]
fn outline_with_fewer_than_three_vertices() {
    let t = custom("[[-2.0, 0.0], [2.0, 0.0]]");
    let e = err("two_vertices", &t);
    let want = format!("design.toml:{}: section.vertices", line_of(&t, "vertices"));
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("at least 3"), "{e}");
    let t = custom("[[1.0, 2.0, 3.0, 4.0], [0.0, 0.0], [1.0, 0.0]]");
    let e = err("four_numbers", &t);
    assert!(e.contains("vertex 0 has 4 numbers"), "{e}");
}

#[test]
fn unknown_key_is_an_error_with_its_line() {
    let t = rect("5.0", "widht_m = 5.0\n");
    let e = err("unknown_key", &t);
    let want = format!("design.toml:{}:", line_of(&t, "widht_m"));
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("widht_m"), "{e}");
}

#[test]
fn curve_without_turn() {
    let t = format!(
        "{STRAIGHT}\n[[alignment.element]]\nkind = \"curve\"\nlength_m = 10.0\nradius_m = 40.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 5.0\nheight_m = 3.5\n"
    );
    let e = err("curve_no_turn", &t);
    // The field is not in the file: the line of its element's header.
    let header = t
        .lines()
        .enumerate()
        .filter(|(_, l)| l.contains("[[alignment.element]]"))
        .nth(1)
        .unwrap()
        .0
        + 1;
    let want = format!("design.toml:{header}: alignment.element[1].turn");
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("left") && e.contains("right"), "{e}");
}

#[test]
fn implausibly_wide_roadway() {
    let t = rect("500.0", "");
    let e = err("wide_500", &t);
    assert!(e.contains("section"), "{e}");
    assert!(e.contains("500.000 m in width"), "{e}");
    assert!(e.contains("metres"), "{e}");
    // It points into the [section] table (its header or the width line).
    let ok = [line_of(&t, "[section]"), line_of(&t, "width_m")]
        .iter()
        .any(|l| e.contains(&format!("design.toml:{l}:")));
    assert!(ok, "{e}");
}

#[test]
fn gradient_error_is_given_in_degrees() {
    // The file speaks degrees; a 40° gradient must be reported as 40, not as 0.698 rad.
    let t = String::from(
        "[[alignment.element]]\nkind = \"straight\"\nlength_m = 20.0\ngradient_deg = 40.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 5.0\nheight_m = 3.5\n"
    );
    let e = err("steep", &t);
    let want = format!(
        "design.toml:{}: alignment.element[0].gradient_deg = 40",
        line_of(&t, "gradient_deg")
    );
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
}

/// The file's points, independently: `y z` rows, `#` comments (GB18030 bytes, so read
/// raw and skip), sorted by angle about their centroid, shoelace area.
fn reference_profile() -> (f64, f64, f64) {
    let bytes = std::fs::read(MAOLILING).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for l in text.lines() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
        pts.push((v[0], v[1]));
    }
    assert_eq!(pts.len(), 1233);
    let n = pts.len() as f64;
    let (cy, cz) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    pts.sort_by(|a, b| {
        (a.1 - cz)
            .atan2(a.0 - cy)
            .total_cmp(&(b.1 - cz).atan2(b.0 - cy))
    });
    let mut twice = 0.0;
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        twice += a.0 * b.1 - b.0 * a.1;
    }
    let (ymin, ymax) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (zmin, zmax) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    (twice.abs() / 2.0, ymax - ymin, zmax - zmin)
}

#[test]
fn maoliling_custom_outline_from_the_real_file() {
    let t = format!(
        "name = \"maoliling\"\n{STRAIGHT}\n[section]\nshape = \"custom\"\nfile = \"{MAOLILING}\"\nsort_by_angle = true\nplace = true\n"
    );
    let (_, r) = load("maoliling", &t);
    let cfg = r.unwrap_or_else(|e| panic!("{e}"));
    let s = &cfg.design.section;
    assert!(matches!(s.shape(), Shape::Custom { .. }));
    let (area_ref, width_ref, height_ref) = reference_profile();
    let o = s.outline();
    assert!((s.height() - 10.21).abs() < 0.03, "height {}", s.height());
    assert!(
        (s.height() - height_ref).abs() < 0.005,
        "height {} vs {height_ref}",
        s.height()
    );
    assert!(
        (s.width() - width_ref).abs() < 0.005,
        "width {} vs {width_ref}",
        s.width()
    );
    assert!((15.5..17.0).contains(&s.width()), "width {}", s.width());
    assert!(
        (o.area() - area_ref).abs() / area_ref < 0.005,
        "area {} vs shoelace {area_ref}",
        o.area()
    );
    // A horseshoe fills most of its bounding box, well more than a triangle would.
    let fill = o.area() / (s.width() * s.height());
    assert!(
        (0.65..0.95).contains(&fill),
        "fill {fill}, area {}",
        o.area()
    );
    // Placed: centred on y = 0, floor at z = 0.
    let b = o.bbox();
    assert!((b[0] + b[2]).abs() < 0.01, "{b:?}");
    assert!(b[1].abs() < 0.01, "{b:?}");
    // The centreline point 5 m up is inside, about 5 m from the floor (the nearest part).
    let dev = o.deviation([0.0, 5.0]);
    assert!(dev.delta < -4.5 && dev.delta > -5.1, "{dev:?}");
}

#[test]
fn every_example_design_loads() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(EXAMPLES).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let cfg = load_design(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(cfg.design.alignment.length() > 0.0);
            names.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    for want in [
        "circle.toml",
        "curved.toml",
        "custom_dxf.toml",
        "custom_maoliling.toml",
        "landxml.toml",
        "rectangle.toml",
        "segmental_arch.toml",
        "semicircular_arch.toml",
        "three_centred_arch.toml",
        "trapezoid.toml",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "missing example {want}: {names:?}"
        );
    }
    // The curved one really curves: 31.4 m at R = 40 m turns 45° left.
    let c = load_design(&Path::new(EXAMPLES).join("curved.toml")).unwrap();
    let specs = c.design.alignment.specs();
    assert_eq!(specs.len(), 3);
    assert_eq!(specs[1].radius_m, Some(40.0));
    let (_, x, _, _) = c.design.alignment.frame_at(c.design.alignment.length());
    let az = x[1].atan2(x[0]).to_degrees();
    assert!((az - 45.0).abs() < 0.1, "{az}");
    // The satsop design too.
    load_design(&Path::new(EXAMPLES).join("../satsop/design.toml")).unwrap();
}

fn nth_header(t: &str, n: usize) -> usize {
    t.lines()
        .enumerate()
        .filter(|(_, l)| l.contains("[[alignment.element]]"))
        .nth(n)
        .unwrap()
        .0
        + 1
}

#[test]
fn curve_of_more_than_a_full_turn_names_its_length_line() {
    // Issue 19: 1,146° on a 5 m radius was accepted.
    let t = format!(
        "{STRAIGHT}\n[[alignment.element]]\nkind = \"curve\"\nturn = \"left\"\nradius_m = 5.0\nlength_m = 100.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 5.0\nheight_m = 3.5\n"
    );
    let e = err("full_turn", &t);
    let line = t
        .lines()
        .enumerate()
        .filter(|(_, l)| l.starts_with("length_m"))
        .nth(1)
        .unwrap()
        .0
        + 1;
    let want =
        format!("design.toml:{line}: alignment.element[1].length_m: the curve turns 1145.9°");
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
}

#[test]
fn alignment_that_comes_back_within_the_raster_names_element_and_chainages() {
    // Out 20 m, a half circle on the least radius (5 m), 20 m back: the legs run 10 m
    // apart. A 16 m × 12 m section has a half-diagonal of 10 m; with the 1 m margin the
    // raster reaches 11 m, and the legs are within reach of each other.
    let t = format!(
        "{STRAIGHT}\n[[alignment.element]]\nkind = \"curve\"\nturn = \"left\"\nradius_m = 5.0\nlength_m = 15.707963\n\n[[alignment.element]]\nkind = \"straight\"\nlength_m = 20.0\n\n[section]\nshape = \"rectangle\"\nwidth_m = 16.0\nheight_m = 12.0\n"
    );
    let e = err("hairpin", &t);
    let want = format!("design.toml:{}: alignment.element[2]: ", nth_header(&t, 2));
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(
        e.contains("comes within 10.00 m of itself at chainage"),
        "{e}"
    );
    assert!(e.contains("(element 0)"), "{e}");
    assert!(
        e.contains("(section half-diagonal 10.00 m + margin 1.00 m)"),
        "{e}"
    );
    // A narrower roadway (reach 3.05 + 1 m) takes the same hairpin.
    let narrow = t.replace(
        "width_m = 16.0\nheight_m = 12.0",
        "width_m = 5.0\nheight_m = 3.5",
    );
    let (_, r) = load("hairpin_narrow", &narrow);
    assert!(r.is_ok(), "{:?}", r.err());
}

// ---------------------------------------------------------------- DXF profiles (issue 18)

const EXAMPLE_DXF: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../examples/designs/custom_dxf.dxf"
);

/// A design with `[section]` `keys`, beside a copy of the example DXF as `profile.dxf`.
fn dxf_design(case: &str, keys: &str) -> (String, PathBuf, Result<DesignConfig, ConfigError>) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("config_design")
        .join(case);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(EXAMPLE_DXF, dir.join("profile.dxf")).unwrap();
    let t = format!("{STRAIGHT}\n[section]\nshape = \"custom\"\n{keys}\n");
    let (path, r) = load(case, &t);
    (t, path, r)
}

fn dxf_err(case: &str, keys: &str) -> (String, String) {
    let (t, path, r) = dxf_design(case, keys);
    let e = match r {
        Ok(_) => panic!("{case}: loaded, expected an error"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains(&path.display().to_string()), "{case}: {e}");
    (t, e)
}

#[test]
fn dxf_profile_loads_relative_to_the_design_file() {
    let (_, _, r) = dxf_design("dxf_ok", "dxf = \"profile.dxf\"\nlayer = \"section\"");
    let cfg = r.unwrap();
    let s = &cfg.design.section;
    let want = 4.2 * 2.6 + std::f64::consts::PI * 4.2 * 4.2 / 8.0;
    assert!((s.outline().area() - want).abs() < 1e-9 * want);
    match s.shape() {
        Shape::Custom { source } => {
            assert!(
                source.starts_with("profile.dxf layer \"SECTION\" (LWPOLYLINE #"),
                "{source}"
            )
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn dxf_needs_to_be_the_only_outline_source() {
    let (t, e) = dxf_err("dxf_and_file", "file = \"p.txt\"\ndxf = \"profile.dxf\"");
    assert!(
        e.contains(&format!(
            "design.toml:{}: section.shape: custom needs exactly one of file",
            line_of(&t, "shape =")
        )),
        "{e}"
    );
    assert!(e.contains("or dxf = \"…\""), "{e}");
    let (t, e) = dxf_err(
        "layer_alone",
        "vertices = [[0,0],[1,0],[1,1]]\nlayer = \"SECTION\"",
    );
    assert!(
        e.contains(&format!(
            "design.toml:{}: section.layer: only used with dxf",
            line_of(&t, "layer =")
        )),
        "{e}"
    );
    let (t, e) = dxf_err("dxf_sorted", "dxf = \"profile.dxf\"\nsort_by_angle = true");
    assert!(
        e.contains(&format!(
            "design.toml:{}: section.sort_by_angle: not used with dxf",
            line_of(&t, "sort_by_angle")
        )),
        "{e}"
    );
}

#[test]
fn bad_dxf_units_name_their_line() {
    let (t, e) = dxf_err(
        "dxf_units",
        "dxf = \"profile.dxf\"\nlayer = \"SECTION\"\ndxf_units = \"furlong\"",
    );
    assert!(
        e.contains(&format!(
            "design.toml:{}: section.dxf_units = \"furlong\": expected \"mm\"",
            line_of(&t, "dxf_units")
        )),
        "{e}"
    );
    // The caller's unit overrides the header: millimetres taken as metres are 4200 m.
    let (t, e) = dxf_err(
        "dxf_units_m",
        "dxf = \"profile.dxf\"\nlayer = \"SECTION\"\ndxf_units = \"m\"",
    );
    assert!(
        e.contains(&format!("design.toml:{}:", line_of(&t, "[section]"))),
        "{e}"
    );
    assert!(e.contains("4200.000 m in width"), "{e}");
}

#[test]
fn dxf_faults_name_the_design_line_and_the_drawing() {
    // Two closed outlines in the drawing and no layer named.
    let (t, e) = dxf_err("dxf_no_layer", "dxf = \"profile.dxf\"");
    let want = format!("design.toml:{}: section.dxf: ", line_of(&t, "dxf ="));
    assert!(e.contains(&want), "{e}\nexpected …{want}…");
    assert!(e.contains("profile.dxf: the drawing: expected exactly one closed outline (name its layer with layer = \"…\"), found 2"), "{e}");
    // A layer that does not exist.
    let (_, e) = dxf_err("dxf_wrong_layer", "dxf = \"profile.dxf\"\nlayer = \"AXIS\"");
    assert!(
        e.contains("profile.dxf: layer \"AXIS\": expected a closed outline of LINE"),
        "{e}"
    );
    // A missing file.
    let (_, e) = dxf_err("dxf_missing", "dxf = \"nothere.dxf\"\nlayer = \"SECTION\"");
    assert!(
        e.contains("section.dxf: ") && e.contains("nothere.dxf"),
        "{e}"
    );
}
/// Issue #18: `[alignment] file = "road.xml"` — a LandXML alignment in the design file.
mod landxml {
    use super::*;

    const SECTION: &str = "[section]\nshape = \"rectangle\"\nwidth_m = 4\nheight_m = 3\n";

    fn with_xml(case: &str, toml: &str, xml: &str) -> (PathBuf, Result<DesignConfig, ConfigError>) {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join("config_design")
            .join(case);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("road.xml"), xml).unwrap();
        load(case, toml)
    }

    fn example_xml() -> String {
        std::fs::read_to_string(Path::new(EXAMPLES).join("landxml.xml")).unwrap()
    }

    #[test]
    fn the_example_loads_with_its_placement_and_stations() {
        let c = load_design(&Path::new(EXAMPLES).join("landxml.toml")).unwrap();
        let a = &c.design.alignment;
        assert!(a.specs().is_empty());
        assert!((a.horizontal_at(a.length()) - 100.0).abs() < 1e-9);
        assert!((a.file_station(0.0) - 1000.0).abs() < 1e-9);
        assert_eq!(c.station_unit, Some(("meter".to_string(), 1.0)));
        // The placement puts the opening point at E 2000, N 5000, 100 m, X at 30°.
        let p = c.placement.expect("placement from the file");
        let to_mine = p.inverse();
        let o = to_mine.apply(cutmap_core::frames::Point::new(0.0, 0.0, 0.0));
        assert!(
            (o.x() - 2000.0).abs() < 1e-9
                && (o.y() - 5000.0).abs() < 1e-9
                && (o.z() - 100.0).abs() < 1e-9,
            "{o:?}"
        );
        let ahead = to_mine.apply(cutmap_core::frames::Point::new(10.0, 0.0, 0.0));
        let az = (ahead.y() - o.y()).atan2(ahead.x() - o.x()).to_degrees();
        assert!((az - 30.0).abs() < 1e-9, "{az}");
        // The end of the roadway in mine coordinates is the file's last End (N E order).
        let (c_end, _, _, _) = a.frame_at(a.length());
        let end = to_mine.apply(cutmap_core::frames::Point::new(
            c_end[0], c_end[1], c_end[2],
        ));
        assert!(
            (end.x() - 2034.2744479741956).abs() < 1e-9
                && (end.y() - 5_080.822_923_974_52).abs() < 1e-9,
            "{end:?}"
        );
    }

    #[test]
    fn file_and_elements_are_exclusive_and_errors_name_both_files() {
        let xml = example_xml();
        let both = format!("[alignment]\nfile = \"road.xml\"\n[[alignment.element]]\nkind = \"straight\"\nlength_m = 5\n{SECTION}");
        let (_, r) = with_xml("lx-both", &both, &xml);
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains("design.toml:2:") && e.contains("not both"),
            "{e}"
        );
        let placed = format!("[alignment]\nfile = \"road.xml\"\n{SECTION}[placement]\norigin_m = [0, 0, 0]\nazimuth_deg = 0\n");
        let (_, r) = with_xml("lx-placed", &placed, &xml);
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains("design.toml:8:") && e.contains("leave [placement] out"),
            "{e}"
        );
        let named = format!("[alignment]\nname = \"x\"\n[[alignment.element]]\nkind = \"straight\"\nlength_m = 5\n{SECTION}");
        let e = err("lx-name", &named);
        assert!(e.contains("alignment.file"), "{e}");
        // An error inside the LandXML: the design's line, then the XML's file:line.
        let bad = xml.replacen("spiType=\"clothoid\"", "spiType=\"cubic\"", 1);
        let toml = format!("name = \"t\"\n[alignment]\nfile = \"road.xml\"\n{SECTION}");
        let (_, r) = with_xml("lx-cubic", &toml, &bad);
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains("design.toml:3: alignment.file:")
                && e.contains("road.xml:8: Spiral[1]")
                && e.contains("\"cubic\""),
            "{e}"
        );
        let (_, r) = with_xml("lx-missing", &toml.replace("road.xml", "nowhere.xml"), &xml);
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains("nowhere.xml") && e.contains("cannot read"),
            "{e}"
        );
    }
}

//! LandXML 1.2 alignments (issue #18): public files this project did not write
//! (`tests/data/landxml/SOURCE.md`), a synthetic roadway whose coordinates mpmath computed
//! (`tests/python/landxml_synthetic.py`), and bad input.
#![allow(clippy::excessive_precision)] // values as the files print them

use std::path::{Path, PathBuf};

use cutmap_io::landxml::{parse_landxml_alignment, read_landxml_alignment, LandXmlAlignment};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/landxml")
        .join(name)
}

/// Mine (easting, northing) → the roadway frame's plan (x along the initial tangent).
fn to_roadway(a: &LandXmlAlignment, e: f64, n: f64) -> [f64; 2] {
    let (s, c) = a.azimuth.sin_cos();
    let (dx, dy) = (e - a.origin_m[0], n - a.origin_m[1]);
    [c * dx + s * dy, -s * dx + c * dy]
}

/// Each `CoordGeom` element's stated End (mine E, N, in metres), in order.
fn ends(text: &str, unit: f64) -> Vec<[f64; 2]> {
    let doc = roxmltree::Document::parse(text.trim_start_matches('\u{feff}')).unwrap();
    let geom = doc
        .descendants()
        .find(|n| n.has_tag_name("CoordGeom"))
        .unwrap();
    geom.children()
        .filter(|n| n.is_element() && n.tag_name().name() != "Feature")
        .map(|n| {
            let e = n.children().find(|c| c.has_tag_name("End")).unwrap();
            let v: Vec<f64> = e
                .text()
                .unwrap()
                .split_whitespace()
                .map(|w| w.parse().unwrap())
                .collect();
            [v[1] * unit, v[0] * unit]
        })
        .collect()
}

/// Greatest distance in plan between the file's element ends and the alignment laid out
/// from its lengths and curvatures, m.
fn drift(a: &LandXmlAlignment, text: &str, lengths_m: &[f64]) -> f64 {
    let mut h = 0.0;
    let mut worst: f64 = 0.0;
    for (end, l) in ends(text, a.unit_m).iter().zip(lengths_m) {
        h += l;
        let s = a.alignment.chainage_at_horizontal(h);
        let c = a.alignment.frame_at(s).0;
        let want = to_roadway(a, end[0], end[1]);
        worst = worst.max((c[0] - want[0]).hypot(c[1] - want[1]));
    }
    worst
}

/// The plan lengths of a file's elements, m, from its `length` attributes, else its points.
fn plan_lengths(text: &str, unit: f64) -> Vec<f64> {
    let doc = roxmltree::Document::parse(text.trim_start_matches('\u{feff}')).unwrap();
    let geom = doc
        .descendants()
        .find(|n| n.has_tag_name("CoordGeom"))
        .unwrap();
    geom.children()
        .filter(|n| n.is_element() && n.tag_name().name() != "Feature")
        .map(|n| n.attribute("length").unwrap().parse::<f64>().unwrap() * unit)
        .collect()
}

/// Tangent continuity and unit speed of the centreline, sampled every `step` m.
fn assert_smooth(a: &LandXmlAlignment, step: f64, max_kappa: f64) {
    let al = &a.alignment;
    let n = (al.length() / step).ceil() as usize;
    let mut prev = al.frame_at(0.0);
    for i in 1..=n {
        let s = (i as f64 * step).min(al.length());
        let ds = s - ((i - 1) as f64 * step).min(al.length());
        let cur = al.frame_at(s);
        let d: f64 = (0..3)
            .map(|k| (cur.0[k] - prev.0[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            d <= ds * (1.0 + 1e-9) && d >= ds * (1.0 - 1e-3),
            "step {d} for {ds} at {s}"
        );
        let turn: f64 = (0..3)
            .map(|k| (cur.1[k] - prev.1[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            turn <= ds * max_kappa * 1.01 + 1e-12,
            "a kink of {turn} rad at chainage {s}"
        );
        prev = cur;
    }
}

#[test]
fn aplitop_metric_alignment_with_clothoids_and_a_profile() {
    let path = data("UT-Alignment-Aplitop-1.xml");
    let text = std::fs::read_to_string(&path).unwrap();
    let a = read_landxml_alignment(&path, None, None).unwrap();
    assert_eq!(a.name, "Horizontal");
    assert_eq!(a.unit, "meter");
    let lengths = plan_lengths(&text, 1.0);
    let h_total: f64 = lengths.iter().sum();
    assert!((h_total - 507.067).abs() < 1e-3, "{h_total}");
    let al = &a.alignment;
    assert!((al.horizontal_at(al.length()) - h_total).abs() < 1e-3);
    // 3D length: longer than the plan by the grades' share (~ 2–5 %).
    assert!(
        al.length() > h_total && al.length() < h_total * 1.01,
        "{}",
        al.length()
    );
    let d = drift(&a, &text, &lengths);
    eprintln!("{}: drift {d:.3e} m", a.name);
    assert!(
        d < 2e-3,
        "laid-out alignment drifts {d} m from the file's points"
    );
    assert_smooth(&a, 0.25, 1.0 / 22.0);
    // Heights on the grade lines (PVIs 0 / 365.8, 79 / 372, 467 / 346, 507.067 / 350.7).
    assert!((a.origin_m[2] - 365.8).abs() < 1e-9);
    let z = |h: f64| al.frame_at(al.chainage_at_horizontal(h)).0[2] + a.origin_m[2];
    assert!((z(10.0) - (365.8 + 6.2 / 79.0 * 10.0)).abs() < 1e-6);
    assert!((z(500.0) - (346.0 + 4.7 / 40.067 * 33.0)).abs() < 1e-6);
    // Stations from staStart 0: the file's station is the horizontal distance.
    assert!((al.file_station(al.chainage_at_horizontal(196.49971)) - 196.49971).abs() < 1e-6);
}

#[test]
fn aplitop_compound_clothoids_without_a_profile() {
    let path = data("Alignment-Aplitop-2.xml");
    let text = std::fs::read_to_string(&path).unwrap();
    let a = read_landxml_alignment(&path, Some("Alignment2"), None).unwrap();
    assert!(a.profile.is_none());
    let lengths = plan_lengths(&text, 1.0);
    let al = &a.alignment;
    // Level: the 3D length is the plan length.
    assert!((al.length() - 5651.083).abs() < 1e-3, "{}", al.length());
    let d = drift(&a, &text, &lengths);
    eprintln!("{}: drift {d:.3e} m", a.name);
    assert!(
        d < 5e-3,
        "laid-out alignment drifts {d} m from the file's points over 5.6 km"
    );
    assert_smooth(&a, 1.0, 1.0 / 972.0);
}

#[test]
fn openroads_us_survey_feet_with_parabolic_curves() {
    let path = data("PR_Twin_Branch_section_alignment.xml");
    let text = std::fs::read_to_string(&path).unwrap();
    let a = read_landxml_alignment(&path, Some("PR_Twin_Branch_section"), None).unwrap();
    let ft = 1200.0 / 3937.0;
    assert_eq!(a.unit, "USSurveyFoot");
    assert!((a.unit_m - ft).abs() < 1e-15);
    let al = &a.alignment;
    let lengths = plan_lengths(&text, ft);
    let h_total: f64 = lengths.iter().sum();
    assert!((h_total / ft - 2796.6790253265699).abs() < 1e-6);
    assert!((al.horizontal_at(al.length()) - h_total).abs() < 1e-6);
    let d = drift(&a, &text, &lengths);
    eprintln!("{}: drift {d:.3e} m", a.name);
    assert!(d < 1e-3, "drift {d} m");
    // Plan 1/R and the sharpest vertical curve (−0.129 grade change over 400 ft).
    assert_smooth(&a, 1.0, 1.0 / (2600.0 * ft) + 0.1285 / (400.0 * ft));
    // The file's stations, in feet: 2103.72056 at the start, + the plan length at the end.
    assert!((al.file_station(0.0) / ft - 2103.72056).abs() < 1e-9);
    assert!((al.file_station(al.length()) / ft - (2103.72056 + 2796.6790253265699)).abs() < 1e-6);
    // Elevation on the first parabola (BVC at the first PVI, 2103.72247 ft / 796.56280 ft,
    // grades from the PVIs; z = z_bvc + g1 x + (g2 − g1) x² / 2L), here 50 ft in.
    let (s0, z0) = (2103.7224673486326, 796.56280347515894);
    let (s1, z1, l1) = (2276.8612336743163, 797.16981264013839, 346.27753265136721);
    let (s2, z2) = (3150.0000000000005, 783.52400000000023);
    let (g1, g2) = ((z1 - z0) / (s1 - s0), (z2 - z1) / (s2 - s1));
    let bvc = s1 - l1 / 2.0;
    let x = 50.0;
    let want = z0 + g1 * (bvc - s0) + g1 * x + (g2 - g1) * x * x / (2.0 * l1);
    let h = (bvc + x - 2103.72056) * ft;
    let got = (al.frame_at(al.chainage_at_horizontal(h)).0[2] + a.origin_m[2]) / ft;
    assert!((got - want).abs() < 1e-6, "{got} vs {want} ft");
}

#[test]
fn a_spiral_from_another_project_closes() {
    // A curve-to-tangent clothoid quoted in OpenInfraPlatform's precision test
    // (tum-gis/OpenInfraPlatform, PrecisionTest.h): R 63 m to INF over 100 m, cw, with its
    // Start, PI and End; the reader checks the clothoid closes on End within 1 mm and
    // that PI lies on both tangents.
    let text = r#"<?xml version="1.0"?>
<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">
<Units><Metric linearUnit="meter"/></Units>
<Alignments><Alignment name="oip" staStart="0"><CoordGeom>
<Spiral length="100." radiusEnd="INF" radiusStart="63." rot="cw" spiType="clothoid" theta="45.472840883399" totalY="25.28836814527" totalX="93.882217969276" tanLong="69.007833869073" tanShort="35.471630182656">
<Start>4007.416452674545 7812.092296369315</Start>
<PI>3973.275113622304 7821.715472328171</PI>
<End>3913.351640529602 7787.491818113435</End>
</Spiral></CoordGeom></Alignment></Alignments></LandXML>"#;
    let a = parse_landxml_alignment(Path::new("oip.xml"), text, None, None).unwrap();
    // theta: the heading turns 45.472840883399° (L / 2R in radians).
    let (_, x, _, _) = a.alignment.frame_at(a.alignment.length());
    let turn = x[1].atan2(x[0]).to_degrees();
    assert!((turn + 45.472840883399).abs() < 1e-9, "{turn}");
    let end = to_roadway(&a, 7787.491818113435, 3913.351640529602);
    let c = a.alignment.frame_at(100.0).0;
    assert!(
        (c[0] - end[0]).hypot(c[1] - end[1]) < 1e-6,
        "{c:?} vs {end:?}"
    );
    // totalX / totalY are the end in the frame of the tangent at the spiral's straight
    // end (here its End): check them too.
    let (_, xe, ye, _) = a.alignment.frame_at(100.0);
    let d = [0.0 - c[0], 0.0 - c[1]];
    let along = -(d[0] * xe[0] + d[1] * xe[1]);
    let across = (d[0] * ye[0] + d[1] * ye[1]).abs();
    assert!((along - 93.882217969276).abs() < 1e-6 && (across - 25.28836814527).abs() < 1e-6);
}

fn synthetic(unit: &str) -> (PathBuf, String) {
    let p = data(if unit == "m" {
        "synthetic_m.xml"
    } else {
        "synthetic_ft.xml"
    });
    let t = std::fs::read_to_string(&p).unwrap();
    (p, t)
}

#[test]
fn synthetic_roadway_in_metres_and_in_feet() {
    for unit in ["m", "ft"] {
        let (path, text) = synthetic(unit);
        let a = read_landxml_alignment(&path, Some("haulage-2"), None).unwrap();
        let al = &a.alignment;
        let u = a.unit_m;
        assert!((u - if unit == "m" { 1.0 } else { 0.3048 }).abs() < 1e-15);
        // Placement: N 5000, E 2000, heading 30° north of east, floor at 100 m.
        let o = a.origin_m;
        assert!((o[0] - 2000.0 * u / if unit == "m" { 1.0 } else { 0.3048 }).abs() < 1e-9);
        assert!(
            (a.azimuth - std::f64::consts::FRAC_PI_6).abs() < 1e-12,
            "{}",
            a.azimuth
        );
        assert!((o[2] - 100.0).abs() < 1e-9, "{o:?}");
        // The same 3D length as the core's closed form (grades and the crest parabola).
        let f = |w: f64| (w * (1.0 + w * w).sqrt() + w.asinh()) / 2.0;
        let want = 30.0 * 1.0009f64.sqrt()
            + (f(-0.02) - f(0.03)) / (-0.05 / 40.0)
            + 30.0 * 1.0004f64.sqrt();
        assert!(
            (al.length() - want).abs() < 1e-8,
            "{unit}: {} vs {want}",
            al.length()
        );
        let lengths = plan_lengths(&text, u);
        let d = drift(&a, &text, &lengths);
        eprintln!("{unit}: drift {d:.3e} m");
        assert!(d < 1e-9, "{unit}: drift {d} m");
        assert_smooth(&a, 0.01, 1.0 / 30.0 + 0.002);
        // Curvature: on the arc 1/30 per horizontal metre; half-way along a clothoid 1/60.
        let th = |s: f64| al.frame_at(s).1[2].asin();
        let s = al.chainage_at_horizontal(45.0);
        assert!((al.curvature_at(s) - th(s).cos() / 30.0).abs() < 1e-12);
        let s = al.chainage_at_horizontal(62.5);
        assert!((al.curvature_at(s) - th(s).cos() / 60.0).abs() < 1e-12);
        // Stations as the file states them, in metres (the feet file states the same
        // stations in feet: 1000 m = 3280.84 ft).
        assert!(
            (al.file_station(0.0) - 1000.0).abs() < 1e-9,
            "{unit}: {}",
            al.file_station(0.0)
        );
        let at = |h: f64| al.file_station(al.chainage_at_horizontal(h));
        assert!((at(50.0) - 1050.0).abs() < 1e-9);
        // Past the equation at internal 1060 (ahead 1055).
        assert!((at(80.0) - 1075.0).abs() < 1e-9, "{}", at(80.0));
        assert_eq!(al.chainages_at_station(1057.0).len(), 2);
        if unit == "ft" {
            assert!((al.file_station(0.0) / u - 1000.0 / 0.3048).abs() < 1e-9);
        }
    }
}

fn error_of(text: &str) -> String {
    parse_landxml_alignment(Path::new("road.xml"), text, None, None)
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_input_names_file_element_line_and_reason() {
    let (_, good) = synthetic("m");
    // Not well-formed: the parser's line and column.
    let broken = good.replacen("</Line>", "</Lin>", 1);
    let e = error_of(&broken);
    assert!(e.starts_with("road.xml:7:"), "{e}");
    assert!(e.contains("not well-formed"), "{e}");
    // A gap: the last line starts 5 cm back along its own direction from where the
    // spiral ends.
    let gap = good.replacen(
        "<Line length=\"30.000000000000000\"><Start>5051.0367624954007 2037.8500016851348</Start>",
        "<Line><Start>5050.9871194 2037.8559607</Start>",
        1,
    );
    let e = error_of(&gap);
    assert!(e.starts_with("road.xml:11: Line[4]"), "{e}");
    assert!(
        e.contains("gap") && e.contains("Spiral[3] (line 10)"),
        "{e}"
    );
    // A kink: the last line turned by moving its end 0.2 m sideways.
    let kink = good
        .replacen(
            "<Line length=\"30.000000000000000\"><Start>5051.0367624954007",
            "<Line><Start>5051.0367624954007",
            1,
        )
        .replacen(
            "<End>5080.8229239745204 2034.2744479741956</End>",
            "<End>5080.8229239745204 2034.4744479741956</End>",
            1,
        );
    let e = error_of(&kink);
    assert!(
        e.starts_with("road.xml:11: Line[4]") && e.contains("kink"),
        "{e}"
    );
    // An unknown spiral type is refused by name.
    let bloss = good.replacen("spiType=\"clothoid\"", "spiType=\"bloss\"", 1);
    let e = error_of(&bloss);
    assert!(
        e.starts_with("road.xml:8: Spiral[1]") && e.contains("\"bloss\""),
        "{e}"
    );
    // A clothoid that does not end where the file says.
    let open = good.replacen("radiusEnd=\"30.000000000000000\"", "radiusEnd=\"31\"", 1);
    let e = error_of(&open);
    assert!(
        e.contains("Spiral[1]") && e.contains("does not close"),
        "{e}"
    );
    // Element name and staStart in the label.
    let named = good
        .replacen("<Curve rot", "<Curve name=\"C7\" staStart=\"1035\" rot", 1)
        .replacen(
            "radius=\"30.000000000000000\" length",
            "radius=\"31\" length",
            1,
        );
    let e = error_of(&named);
    assert!(
        e.contains("Curve[2] (name \"C7\", staStart 1035)") && e.contains("radius"),
        "{e}"
    );
    // Units, alignment names, profile errors.
    let e = error_of(&good.replace("linearUnit=\"meter\"", "linearUnit=\"chain\""));
    assert!(e.contains("\"chain\""), "{e}");
    let e = parse_landxml_alignment(Path::new("road.xml"), &good, Some("main"), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no alignment named \"main\"") && e.contains("\"haulage-2\""),
        "{e}"
    );
    let e = error_of(&good.replace(
        "<ParaCurve length=\"40.000000000000000\">",
        "<ParaCurve length=\"140\">",
    ));
    assert!(e.starts_with("road.xml:17: ParaCurve[1]"), "{e}");
    let e = error_of(&good.replace("<PVI>1100.0000000000000", "<PVI>1090.0000000000000"));
    assert!(e.contains("cover"), "{e}");
    let e = error_of(
        &good
            .replace("<Units>", "<Unit>")
            .replace("</Units>", "</Unit>"),
    );
    assert!(e.contains("Units"), "{e}");
}

mod search {
    use super::*;
    use cutmap_core::design::Station;
    use cutmap_core::frames::Point;
    use proptest::prelude::*;
    use std::sync::OnceLock;

    /// Aplitop's alignment: arcs down to R 22 m between clothoids, on a parabolic profile.
    fn aplitop() -> &'static LandXmlAlignment {
        static A: OnceLock<LandXmlAlignment> = OnceLock::new();
        A.get_or_init(|| {
            read_landxml_alignment(&data("UT-Alignment-Aplitop-1.xml"), None, None).unwrap()
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Stations placed on the real file's roadway (a 4.5 m × 4 m section's reach) are
        /// found again, and the indexed search agrees with trying every piece.
        #[test]
        fn stations_round_trip_on_a_real_alignment(s in 0.0f64..515.0, y in -2.5f64..2.5, z in -0.3f64..4.0) {
            let a = &aplitop().alignment;
            let s = s.min(a.length());
            let p = a.place(Station { chainage: s, y, z });
            let st = a.locate(p);
            prop_assert!((st.chainage - s).abs() < 1e-7, "s {} -> {:?}", s, st);
            prop_assert!((st.y - y).abs() < 1e-7 && (st.z - z).abs() < 1e-7, "{:?}", st);
            prop_assert_eq!(st, a.locate_brute(p));
        }

        #[test]
        fn locate_equals_brute_near_a_real_alignment(s in -10.0f64..530.0, y in -12.0f64..12.0, z in -6.0f64..10.0) {
            let a = &aplitop().alignment;
            // Points around the centreline (not only on section planes).
            let c = a.frame_at(s).0;
            let p = Point::new(c[0] + y, c[1] - 0.7 * y, c[2] + z);
            prop_assert_eq!(a.locate(p), a.locate_brute(p));
        }
    }
}

#[test]
fn points_by_reference_and_a_circular_vertical_curve() {
    // A line whose ends are CgPoints (pntRef), then an arc; a sag CircCurve of R 800 m.
    let text = r#"<?xml version="1.0"?>
<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">
<Units><Metric linearUnit="meter"/></Units>
<CgPoints><CgPoint name="A">1000 500 12</CgPoint><CgPoint name="B">1030 500</CgPoint></CgPoints>
<Alignments><Alignment name="ref" staStart="0"><CoordGeom>
<Line><Start pntRef="A"/><End pntRef="B"/></Line>
<Curve rot="cw"><Start>1030 500</Start><Center>1030 540</Center><End>1058.2842712474619 511.7157287525381</End></Curve>
</CoordGeom>
<Profile><ProfAlign name="p"><PVI>0 10</PVI><CircCurve radius="800" length="32">30 9.4</CircCurve><PVI>61.41592653589793 10.0283185307</PVI></ProfAlign></Profile>
</Alignment></Alignments></LandXML>"#;
    let a = parse_landxml_alignment(Path::new("ref.xml"), text, None, None).unwrap();
    // Northing first: A is N 1000, E 500; the line runs north.
    assert_eq!(a.origin_m[..2], [500.0, 1000.0]);
    assert!((a.azimuth - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let al = &a.alignment;
    // The arc turns right (cw) by 45° over R 40 m.
    assert!((al.horizontal_at(al.length()) - (30.0 + 10.0 * std::f64::consts::PI)).abs() < 1e-9);
    let (_, x, _, _) = al.frame_at(al.length());
    let turn = x[1].atan2(x[0]);
    assert!((turn + std::f64::consts::FRAC_PI_4).abs() < 1e-9, "{turn}");
    // The sag curve: the grade angle rises through it at 1/R per metre of chainage.
    let s = al.chainage_at_horizontal(30.0);
    let th = |s: f64| al.frame_at(s).1[2].asin();
    let rate = (th(s + 0.5) - th(s - 0.5)) / 1.0;
    assert!((rate - 1.0 / 800.0).abs() < 1e-9, "{rate}");
}

/// Hostile LandXML: every prefix of a good file, and every number in it replaced by
/// extreme values, ends in an alignment or an error naming the file — never a panic or a
/// runaway (a tiny vertical radius would cut the roadway into millions of pieces: refused).
#[test]
fn truncated_and_mutated_files_end_in_alignments_or_errors() {
    let (_, good) = synthetic("m");
    let path = Path::new("hostile.xml");
    for cut in (0..good.len()).step_by(13) {
        if !good.is_char_boundary(cut) {
            continue;
        }
        if let Err(e) = parse_landxml_alignment(path, &good[..cut], None, None) {
            assert!(e.to_string().starts_with("hostile.xml:"), "{e}");
        }
    }
    // Every numeric token (in text and attributes) replaced, one at a time.
    let spans: Vec<(usize, usize)> = {
        let b = good.as_bytes();
        let mut v = Vec::new();
        let mut i = 0;
        while i < b.len() {
            if b[i].is_ascii_digit() && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) {
                let j = (i..b.len())
                    .find(|&j| !(b[j].is_ascii_digit() || b[j] == b'.'))
                    .unwrap_or(b.len());
                v.push((i, j));
                i = j;
            } else {
                i += 1;
            }
        }
        v
    };
    assert!(spans.len() > 40, "{}", spans.len());
    let mut errors = 0;
    for (i, j) in spans {
        for bad in [
            "1e308",
            "-1e308",
            "0",
            "NaN",
            "-0.000001",
            "1e-300",
            "99999999",
        ] {
            let t = format!("{}{bad}{}", &good[..i], &good[j..]);
            match parse_landxml_alignment(path, &t, None, None) {
                Ok(a) => assert!(a.alignment.length().is_finite() && a.alignment.length() > 0.0),
                Err(e) => {
                    errors += 1;
                    assert!(e.to_string().starts_with("hostile.xml:"), "{e}");
                }
            }
        }
    }
    assert!(errors > 100, "{errors}");
}

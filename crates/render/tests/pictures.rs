//! The pictures show what the geometry says: the design outline where it must be, an
//! under-excavated hump at its chainage and outline position in the unrolled map, and the
//! report is a well-formed HTML page whose images are PNG data URIs.
//!
//! Set `CUTMAP_RENDER_KEEP=DIR` to keep the pictures (to look at them).
//! `html_report_loads_in_headless_chromium` (ignored: `--ignored`) loads the report in headless Chromium
//! (`.ci/chromium-check.sh`, which installs Debian's `chromium` if missing).

use std::path::{Path, PathBuf};

use base64::Engine;
use cutmap_core::classes::CellClass;
use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::engine::{MapConfig, RoadwayMap};
use cutmap_core::filter::{FaceRule, ScanFilter};
use cutmap_core::frames::{Cloud, Roadway};
use cutmap_core::kinematics::CylinderStrokes;
use cutmap_core::plan::{Command, CommandKind};
use cutmap_core::raster::CellSize;
use cutmap_render::commands::{
    render_commands, TimeMark, COMMANDS_SIZE, STATION_COLOUR, TRAM_COLOUR,
};
use cutmap_render::html::{page_from, render_html, FolderFiles, PartFiles, ReportPage};
use cutmap_render::section::{
    default_stations, render_section, section_file_name, PointSample, SectionGeometry,
    SectionInput, SECTION_SIZE,
};
use cutmap_render::unrolled::{
    colour_range, delta_colour, is_over_colour, is_under_colour, render_unrolled, Quantity,
    UnrolledInput,
};
use cutmap_render::view3d::{render_view3d, View3dInput, Viewpoint, VIEW3D_SIZE};
use cutmap_render::{class_colour, Image, PixelMap, OUTLINE_COLOUR};

const W: f64 = 4.5;
const WALL: f64 = 2.0;
const LEN: f64 = 12.0;
/// The hump: rock 0.30 m proud of the left wall (y = +W/2), chainage 5–6 m, z 0.8–1.6 m.
const HUMP_H: f64 = 0.30;
const HUMP_S: (f64, f64) = (5.0, 6.0);
const HUMP_Z: (f64, f64) = (0.8, 1.6);
/// Over-break: 0.25 m beyond the roof crown, chainage 8–9 m, |y| < 0.6 m.
const POCKET_D: f64 = 0.25;
const POCKET_S: (f64, f64) = (8.0, 9.0);

fn design() -> Design {
    Design::new(
        Alignment::straight(LEN).unwrap(),
        Section::new(
            "section",
            Shape::SemicircularArch {
                width: W,
                wall_height: WALL,
            },
        )
        .unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

/// The design surface every 4 cm, with the hump and the pocket.
fn scan(design: &Design) -> Vec<[f64; 3]> {
    let o = design.section.outline();
    let step = 0.04;
    let ns = (LEN / step) as usize;
    let nu = (o.length() / step) as usize;
    let mut pts = Vec::with_capacity(ns * nu);
    for a in 0..ns {
        let s = (a as f64 + 0.3) * step;
        for b in 0..nu {
            let u = (b as f64 + 0.3) * o.length() / nu as f64;
            let p = o.point_at(u);
            let n = o.normal_at(u);
            let mut d = 0.0;
            if s > HUMP_S.0 && s < HUMP_S.1 && n[0] > 0.9 && p[1] > HUMP_Z.0 && p[1] < HUMP_Z.1 {
                d = -HUMP_H;
            }
            if s > POCKET_S.0 && s < POCKET_S.1 && p[1] > WALL + 1.5 && p[0].abs() < 0.6 {
                d = POCKET_D;
            }
            pts.push([s, p[0] + d * n[0], p[1] + d * n[1]]);
        }
    }
    pts
}

struct Fixture {
    design: Design,
    det: RoadwayMap,
    points: Vec<[f64; 3]>,
}

fn fixture() -> Fixture {
    let design = design();
    let cfg = MapConfig {
        filter: ScanFilter {
            face: FaceRule::None,
            ..ScanFilter::default()
        },
        ..MapConfig::default()
    };
    let mut det = RoadwayMap::new(&design, CellSize::cube(0.1).unwrap(), cfg).unwrap();
    let points = scan(&design);
    det.add_roadway_scan(&Cloud::<Roadway>::assume_frame(points.clone()), None);
    Fixture {
        design,
        det,
        points,
    }
}

fn keep(name: &str, img: &Image) {
    if let Ok(dir) = std::env::var("CUTMAP_RENDER_KEEP") {
        std::fs::create_dir_all(&dir).unwrap();
        img.save_png(&Path::new(&dir).join(name)).unwrap();
    }
}

/// True if a pixel within `r` of (x, y) is (nearly) the colour `c`.
fn near_colour(img: &Image, (x, y): (i32, i32), c: [u8; 3], r: i32) -> bool {
    for dy in -r..=r {
        for dx in -r..=r {
            if let Some(p) = img.pixel(x + dx, y + dy) {
                if (0..3).all(|k| (p[k] as i32 - c[k] as i32).abs() <= 40) {
                    return true;
                }
            }
        }
    }
    false
}

#[test]
fn section_plot_draws_the_outline_where_the_geometry_puts_it() {
    let f = fixture();
    let geometry = SectionGeometry::new(&f.design);
    let cells = f.det.classified_cells();
    let mut sample = PointSample::new(0.1, 3000);
    sample.add_roadway(&f.design, &f.points);
    let station = 5.55;
    let points = sample.near(station, 0.05);
    assert!(
        points.len() > 100,
        "points near the station: {}",
        points.len()
    );
    let plot = render_section(
        &SectionInput {
            design: &f.design,
            geometry: &geometry,
            chainage_m: station,
            cell: f.det.grid().cell(),
            cells: &cells,
            points: &points,
            points_half_width_m: 0.05,
            caption: "test",
        },
        SECTION_SIZE,
    )
    .unwrap();
    keep(&section_file_name(station), &plot.image);
    assert_eq!((plot.image.width, plot.image.height), SECTION_SIZE);
    // The hump's cells are drawn as under-excavated.
    assert!(
        plot.cells_drawn[0] > 0,
        "under cells drawn: {:?}",
        plot.cells_drawn
    );
    // Outline points: floor corners, wall mid-heights, the crown, shoulders.
    let r = W / 2.0;
    let on_outline = [
        [0.0, 0.0],
        [1.5, 0.0],
        [-r, 1.0],
        [-r, 1.9],
        [0.0, WALL + r],
        [
            r * std::f64::consts::FRAC_1_SQRT_2,
            WALL + r * std::f64::consts::FRAC_1_SQRT_2,
        ],
        [
            -r * std::f64::consts::FRAC_1_SQRT_2,
            WALL + r * std::f64::consts::FRAC_1_SQRT_2,
        ],
    ];
    for p in on_outline {
        let px = plot.pixel_of(p[0], p[1]);
        assert!(
            near_colour(&plot.image, px, OUTLINE_COLOUR, 1),
            "outline colour missing at y {} z {} (pixel {:?})",
            p[0],
            p[1],
            px
        );
    }
    // Left wall on the left of the picture (looking in the driving direction).
    assert!(plot.pixel_of(r, 1.0).0 < plot.pixel_of(-r, 1.0).0);
    // Equal scale: 1 m across and 1 m up are the same number of pixels (±1).
    let (a, b, c) = (
        plot.pixel_of(0.0, 0.0),
        plot.pixel_of(-1.0, 0.0),
        plot.pixel_of(0.0, 1.0),
    );
    assert!(((b.0 - a.0) - (a.1 - c.1)).abs() <= 1, "{a:?} {b:?} {c:?}");
    // The pixel mapping inverts.
    let (x, y) = plot.map.from_pixel(a.0, a.1).unwrap();
    assert!(x.abs() < 0.02 && y.abs() < 0.02, "{x} {y}");
}

#[test]
fn unrolled_map_shows_the_hump_at_its_chainage_and_outline_position() {
    let f = fixture();
    let columns = f.det.columns();
    let plot = render_unrolled(
        &UnrolledInput {
            design: &f.design,
            grid: f.det.grid(),
            columns: &columns,
            face_chainage_m: None,
            caption: "",
            range_m: None,
            quantity: Quantity::Deviation,
        },
        (1400, 700),
    )
    .unwrap();
    keep("unrolled.png", &plot.image);
    assert_eq!((plot.image.width, plot.image.height), (1400, 700));
    let o = f.design.section.outline();
    let hump_u = o.deviation([W / 2.0, (HUMP_Z.0 + HUMP_Z.1) / 2.0]).u;
    let crown_u = o.deviation([0.0, WALL + W / 2.0]).u;
    let s = (HUMP_S.0 + HUMP_S.1) / 2.0;
    for (ds, du) in [(0.0, 0.0), (-0.2, 0.1), (0.2, -0.1)] {
        let px = plot.map.to_pixel(s + ds, hump_u + du);
        let c = plot.image.pixel(px.0, px.1).unwrap();
        assert!(is_under_colour(c), "hump pixel {px:?} colour {c:?}");
    }
    // The over-break pocket is on the other side of the bar.
    let px = plot.map.to_pixel((POCKET_S.0 + POCKET_S.1) / 2.0, crown_u);
    let c = plot.image.pixel(px.0, px.1).unwrap();
    assert!(is_over_colour(c), "pocket pixel {px:?} colour {c:?}");
    // Elsewhere the surface is on the design: neither side.
    let px = plot.map.to_pixel(2.0, hump_u);
    let c = plot.image.pixel(px.0, px.1).unwrap();
    assert!(
        !is_under_colour(c) && !is_over_colour(c),
        "plain wall {c:?}"
    );
}

#[test]
fn view3d_shows_the_classes() {
    let f = fixture();
    let cells = f.det.classified_cells();
    assert!(cells.iter().any(|c| c.class == CellClass::Under));
    let img = render_view3d(
        &View3dInput {
            cells: &cells,
            cell: f.det.grid().cell(),
            title: "Raster map (test)",
        },
        &[Viewpoint::ABOVE_LEFT, Viewpoint::BELOW_RIGHT],
        VIEW3D_SIZE,
    )
    .unwrap();
    keep("view3d.png", &img);
    assert_eq!((img.width, img.height), VIEW3D_SIZE);
    // Some pixel of the under-excavated hump (on the left wall) shows in a shade of red.
    let red = class_colour(CellClass::Under);
    let reddish = img.rgb.chunks(3).filter(|p| {
        let s = p[0] as f64 / red[0] as f64;
        s > 0.4
            && (p[1] as f64 - red[1] as f64 * s).abs() < 12.0
            && (p[2] as f64 - red[2] as f64 * s).abs() < 12.0
            && p[0] > 90
    });
    assert!(reddish.count() > 50);
}

fn commands() -> Vec<Command> {
    (0..40)
        .map(|k| {
            let t = k as f64 * 1.5;
            let th1 = 20.0 * (k as f64 / 6.0).sin();
            let th2 = 10.0 + 0.3 * k as f64;
            Command {
                index: k,
                time_s: t,
                kind: if k % 10 == 0 {
                    CommandKind::Retreat
                } else {
                    CommandKind::Cut
                },
                region: 0,
                pass: 1,
                offset_m: 0.0,
                theta1_rad: th1.to_radians(),
                theta2_rad: th2.to_radians(),
                d_m: 0.2 + 0.01 * k as f64,
                theta1_deg: th1,
                theta2_deg: th2,
                strokes: CylinderStrokes {
                    slew_left: 0.01 * th1,
                    slew_right: -0.01 * th1,
                    lift: 0.005 * th2,
                    telescopic: 0.2 + 0.01 * k as f64,
                },
                head_roadway: [0.0; 3],
                target_roadway: [0.0; 3],
                target_chainage_m: 5.0,
                target_y_m: 0.0,
                target_z_m: 0.0,
            }
        })
        .collect()
}

#[test]
fn command_plot_draws_theta1_where_it_is() {
    let cmds = commands();
    let plot = render_commands(&cmds, &[], "test", COMMANDS_SIZE).unwrap();
    keep("commands.png", &plot.image);
    assert_eq!((plot.image.width, plot.image.height), COMMANDS_SIZE);
    // θ1's line (red) passes through its setpoints.
    for c in cmds.iter().step_by(7) {
        let px = plot.angles.to_pixel(c.time_s, c.theta1_deg);
        assert!(
            near_colour(&plot.image, px, [214, 39, 40], 2),
            "θ1 at {px:?}"
        );
    }
    // d (green) in the middle panel.
    let c = &cmds[20];
    let px = plot.extension.to_pixel(c.time_s, c.d_m);
    assert!(near_colour(&plot.image, px, [44, 160, 44], 2));
    assert!(render_commands(&[], &[], "", COMMANDS_SIZE).is_err());
}

#[test]
fn command_plot_shades_the_tramming_across_its_panels() {
    let cmds = commands();
    let last = cmds.last().unwrap().time_s;
    let marks = [
        TimeMark {
            start_s: 20.0,
            end_s: 27.0,
            label: "tram 0.50 m → station 2".into(),
        },
        // A tram after the last setpoint: the time axis runs on to it.
        TimeMark {
            start_s: last + 2.0,
            end_s: last + 12.0,
            label: "tram → station 3".into(),
        },
    ];
    let plot = render_commands(&cmds, &marks, "", COMMANDS_SIZE).unwrap();
    keep("commands_tram.png", &plot.image);
    let shaded = |map: &PixelMap, t: f64| {
        let r = map.data_range().1;
        let (y0, y1) = (r.start, r.end);
        // Of 11 heights in the panel's lower part (the legend is at the upper right), the
        // lines cover a few at most.
        (1..12)
            .filter(|k| {
                let px = map.to_pixel(t, y0 + (y1 - y0) * *k as f64 / 20.0);
                plot.image.pixel(px.0, px.1) == Some(TRAM_COLOUR)
            })
            .count()
    };
    for (name, map) in [
        ("angles", &plot.angles),
        ("extension", &plot.extension),
        ("strokes", &plot.strokes),
    ] {
        assert!(shaded(map, 23.5) >= 8, "{name}: inside the first tram");
        assert!(
            shaded(map, last + 7.0) >= 8,
            "{name}: the tram after the end"
        );
        assert_eq!(shaded(map, 10.0), 0, "{name}: while cutting");
        assert!(map.data_range().0.end >= last + 12.0, "{name}: the axis");
    }
    // The arrival at the station is a line.
    let ys = plot.angles.data_range().1;
    let px = plot.angles.to_pixel(27.0, (ys.start + ys.end) / 2.0);
    assert!(near_colour(&plot.image, px, STATION_COLOUR, 1));
    let bad = TimeMark {
        start_s: 5.0,
        end_s: 4.0,
        label: "backwards".into(),
    };
    let e = render_commands(&cmds, &[bad], "", COMMANDS_SIZE).unwrap_err();
    assert!(e.to_string().contains("backwards"), "{e}");
}

#[test]
fn unrolled_maps_drawn_on_one_scale_colour_a_deviation_alike() {
    let f = fixture();
    let columns = f.det.columns();
    let auto = colour_range(&f.design, &columns);
    let t = f.design.tolerance;
    assert!(auto >= 2.0 * t.over_m.max(t.under_m) - 1e-12, "{auto}");
    assert!(
        ((auto / 0.05) - (auto / 0.05).round()).abs() < 1e-9,
        "{auto}"
    );
    let draw = |range_m| {
        render_unrolled(
            &UnrolledInput {
                design: &f.design,
                grid: f.det.grid(),
                columns: &columns,
                face_chainage_m: None,
                caption: "",
                range_m,
                quantity: Quantity::Deviation,
            },
            (1400, 700),
        )
        .unwrap()
    };
    let own = draw(None);
    assert_eq!(own.range_m, auto);
    let wide = draw(Some(4.0 * auto));
    assert_eq!(wide.range_m, 4.0 * auto);
    // The deepest column: drawn in the colour of its δ on each plot's own bar.
    let c = columns
        .iter()
        .max_by(|a, b| a.delta.abs().total_cmp(&b.delta.abs()))
        .unwrap();
    let e = f.det.grid().cell().along;
    let (s, u) = (
        (c.i as f64 + 0.5) * e,
        (c.u_bin as f64 + 0.5) * f.det.grid().u_bin_m(),
    );
    for (plot, r) in [(&own, auto), (&wide, 4.0 * auto)] {
        let px = plot.map.to_pixel(s, u);
        assert!(
            near_colour(&plot.image, px, delta_colour(c.delta, r), 1),
            "δ {} on ±{r}: {:?}",
            c.delta,
            plot.image.pixel(px.0, px.1)
        );
    }
    // And the two scales tell apart: the wide plot's pixel is not the own scale's colour.
    let px = wide.map.to_pixel(s, u);
    assert!(!near_colour(
        &wide.image,
        px,
        delta_colour(c.delta, auto),
        0
    ));
    let bad = render_unrolled(
        &UnrolledInput {
            design: &f.design,
            grid: f.det.grid(),
            columns: &columns,
            face_chainage_m: None,
            caption: "",
            range_m: Some(0.0),
            quantity: Quantity::Deviation,
        },
        (700, 350),
    );
    assert!(bad.is_err());
}

/// Writes a detect-like output folder with report.json and the pictures.
fn write_folder(dir: &Path) {
    let f = fixture();
    let report = f.det.report();
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_vec_pretty(&report).unwrap(),
    )
    .unwrap();
    let cells = f.det.classified_cells();
    let columns = f.det.columns();
    let geometry = SectionGeometry::new(&f.design);
    let stations = default_stations(&columns, 0.1, &report.sections);
    assert!(stations.len() >= 3, "{stations:?}");
    assert!(
        stations.iter().any(|s| *s > HUMP_S.0 && *s < HUMP_S.1),
        "the deepest under-excavation has a station: {stations:?}"
    );
    for s in stations.iter().take(2) {
        let plot = render_section(
            &SectionInput {
                design: &f.design,
                geometry: &geometry,
                chainage_m: *s,
                cell: f.det.grid().cell(),
                cells: &cells,
                points: &[],
                points_half_width_m: 0.05,
                caption: "",
            },
            (500, 400),
        )
        .unwrap();
        plot.image
            .save_png(&dir.join(section_file_name(*s)))
            .unwrap();
    }
    let plot = render_unrolled(
        &UnrolledInput {
            design: &f.design,
            grid: f.det.grid(),
            columns: &columns,
            face_chainage_m: None,
            caption: "",
            range_m: None,
            quantity: Quantity::Deviation,
        },
        (700, 350),
    )
    .unwrap();
    plot.image.save_png(&dir.join("unrolled.png")).unwrap();
    let plot = render_commands(&commands(), &[], "", (600, 450)).unwrap();
    plot.image.save_png(&dir.join("commands.png")).unwrap();
}

/// The folder `write_folder` wrote, gathered as the command line gathers an output folder
/// (here without a manifest: this crate reads no files).
fn folder_files(dir: &Path) -> FolderFiles {
    let mut pictures = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.ends_with(".png") {
            pictures.push((name, std::fs::read(e.path()).unwrap()));
        }
    }
    let report = std::fs::read(dir.join("report.json"))
        .ok()
        .map(|b| serde_json::from_slice(&b).unwrap());
    FolderFiles {
        dir: dir.to_path_buf(),
        name: "test".into(),
        root: PartFiles {
            report,
            plan: None,
            pictures,
        },
        summary: None,
        subs: Vec::new(),
    }
}

fn collect_dir(dir: &Path) -> cutmap_render::Result<ReportPage> {
    page_from(folder_files(dir))
}

/// A strict-enough well-formedness check: every non-void element closed in order.
fn check_well_formed(html: &str) {
    const VOID: [&str; 4] = ["meta", "link", "img", "br"];
    let mut stack: Vec<String> = Vec::new();
    let mut rest = html;
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest.find('>').expect("unclosed tag");
        let tag = &rest[..end];
        rest = &rest[end + 1..];
        if tag.starts_with('!') {
            continue;
        }
        let name: String = tag
            .trim_start_matches('/')
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric())
            .collect();
        if tag.starts_with('/') {
            assert_eq!(
                stack.pop().as_deref(),
                Some(name.as_str()),
                "mismatched </{name}>"
            );
        } else if !VOID.contains(&name.as_str()) {
            stack.push(name);
        }
    }
    assert!(stack.is_empty(), "unclosed: {stack:?}");
}

fn chromium_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.ci/chromium-check.sh")
}

#[test]
fn html_report_is_self_contained_and_well_formed() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path());
    let path = dir.path().join("report.html");
    std::fs::write(&path, render_html(&collect_dir(dir.path()).unwrap())).unwrap();
    let html = std::fs::read_to_string(&path).unwrap();
    if let Ok(keep) = std::env::var("CUTMAP_RENDER_KEEP") {
        std::fs::create_dir_all(&keep).unwrap();
        std::fs::copy(&path, Path::new(&keep).join("report.html")).unwrap();
    }
    assert!(html.starts_with("<!DOCTYPE html>"));
    check_well_formed(&html);
    assert!(!html.contains("<script"), "no scripts");
    assert!(html.contains("Per section window"));
    let sections = collect_dir(dir.path()).unwrap().parts[0]
        .report
        .as_ref()
        .unwrap()
        .sections
        .len();
    assert!(
        html.matches("<tr>").count() > sections,
        "one row per section window"
    );
    // Every image is a PNG data URI that decodes to the picture written.
    let mut n = 0;
    for part in html.split("<img src=\"").skip(1) {
        let uri = &part[..part.find('"').unwrap()];
        let b64 = uri
            .strip_prefix("data:image/png;base64,")
            .expect("image is a PNG data URI");
        let png = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let img = image::load_from_memory(&png).unwrap();
        assert!(img.width() >= 400 && img.height() >= 300);
        n += 1;
    }
    assert_eq!(n, 4, "two sections, the unrolled map, the commands");
    // No reference to anything outside the file.
    for bad in ["src=\"http", "href=\"http", "src=\"file", "url("] {
        assert!(!html.contains(bad), "external reference {bad}");
    }
}

#[test]
#[ignore = "needs headless Chromium (Debian's chromium): .ci/run installs it and runs this with --ignored"]
fn html_report_loads_in_headless_chromium() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path());
    let path = dir.path().join("report.html");
    std::fs::write(&path, render_html(&collect_dir(dir.path()).unwrap())).unwrap();
    let out = std::process::Command::new("bash")
        .arg(chromium_script())
        .arg(&path)
        .output()
        .expect("run .ci/chromium-check.sh");
    assert!(
        out.status.success(),
        "headless Chromium: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn report_of_a_folder_without_report_json_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = collect_dir(dir.path()).unwrap_err().to_string();
    assert!(e.contains("report.json"), "{e}");
    // Escaping.
    let page = ReportPage {
        title: "<x & y>".into(),
        summary: None,
        parts: vec![],
    };
    let html = render_html(&page);
    assert!(html.contains("&lt;x &amp; y&gt;"));
}

/// A roadway longer than the picture is wide (400 m at 5 cm: 8,000 slices on some 1,100
/// pixels): each pixel shows the worst column it covers, so an under-excavated strip one
/// slice (5 cm) long still shows at its chainage and outline position, over-break beside
/// it too, and the plain wall between stays plain; unseen columns stay the no-data grey.
#[test]
fn a_map_longer_than_the_picture_keeps_a_strip_one_slice_long() {
    use cutmap_core::engine::Column;
    use cutmap_render::unrolled::{NO_DATA_COLOUR, OVER_CONTOUR_COLOUR, UNDER_CONTOUR_COLOUR};
    let rect = Shape::Rectangle {
        width: 5.0,
        height: 3.6,
    };
    let design = Design::new(
        Alignment::straight(400.0).unwrap(),
        Section::new("5.0 × 3.6", rect).unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    let map =
        RoadwayMap::new(&design, CellSize::cube(0.05).unwrap(), MapConfig::default()).unwrap();
    let (slices, nu) = (map.grid().slices(), map.grid().u_bins());
    assert!(slices >= 8000, "{slices}");
    let ub = map.grid().u_bin_m();
    // The strip: slice 3001 (150.05–150.10 m), u 4–5 m; over-break: slice 5001, u 8–9 m;
    // nothing seen at 300–310 m.
    let mut columns = Vec::new();
    for i in (0..7800u32).filter(|i| !(6000..6200).contains(i)) {
        for u in 0..nu {
            let uc = (u as f64 + 0.5) * ub;
            let delta = match i {
                3001 if (4.0..5.0).contains(&uc) => -0.25,
                5001 if (8.0..9.0).contains(&uc) => 0.25,
                _ => 0.003 * (((i * 7 + u * 3) % 5) as f64 - 2.0) / 2.0,
            };
            columns.push(map.column(i, u, delta, 10));
        }
    }
    let columns: Vec<Column> = columns;
    let plot = render_unrolled(
        &UnrolledInput {
            design: &design,
            grid: map.grid(),
            columns: &columns,
            face_chainage_m: None,
            caption: "",
            range_m: None,
            quantity: Quantity::Deviation,
        },
        (1400, 700),
    )
    .unwrap();
    keep("unrolled-long.png", &plot.image);
    let at = |s: f64, u: f64| {
        let p = plot.map.to_pixel(s, u);
        plot.image.pixel(p.0, p.1).unwrap()
    };
    // The strip shows, its colour or its tolerance contour drawn over it (a strip thinner
    // than a pixel is as wide as its contour).
    let (under, over) = (at(150.075, 4.5), at(250.075, 8.5));
    assert!(
        is_under_colour(under) || under == UNDER_CONTOUR_COLOUR,
        "{under:?}"
    );
    assert!(
        is_over_colour(over) || over == OVER_CONTOUR_COLOUR,
        "{over:?}"
    );
    let plain = at(200.0, 4.5);
    assert!(
        !is_under_colour(plain) && !is_over_colour(plain),
        "{plain:?}"
    );
    // Left of the strip by a few pixels: plain again (the strip is not smeared).
    let p = plot.map.to_pixel(150.075, 4.5);
    let (x, y) = plot.map.from_pixel(p.0 - 4, p.1).unwrap();
    let beside = at(x, y);
    assert!(!is_under_colour(beside), "{beside:?}");
    assert_eq!(at(305.0, 4.5), NO_DATA_COLOUR);
}

//! Pictures of the detection and plan outputs, and `cutmap report`: the glue between the
//! commands and `cutmap-render`.

use std::path::Path;

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

use cutmap_core::classes::ClassifiedCell;
use cutmap_core::engine::{Report, RoadwayMap};
use cutmap_core::plan::Command;
use cutmap_render::commands::{render_commands, TimeMark, COMMANDS_SIZE};
use cutmap_render::section::{
    default_stations, render_section, section_file_name, PointSample, SectionGeometry,
    SectionInput, SECTION_SIZE,
};
use cutmap_render::unrolled::{render_unrolled, Quantity, UnrolledInput, UNROLLED_SIZE};
use cutmap_render::view3d::{render_view3d, View3dInput, Viewpoint, VIEW3D_SIZE};

use crate::args::ReportArgs;

/// Which pictures `write_outputs` draws, and with what.
#[derive(Clone, Copy, Debug, Default)]
pub struct Pictures<'a> {
    /// Draw pictures at all (`--no-pictures` turns them off).
    pub enabled: bool,
    /// Scanned points for the cross-sections (none: cells only).
    pub points: Option<&'a PointSample>,
    /// Caption put before each title (e.g. "before compensation"), or empty.
    pub caption: &'a str,
    /// The unrolled map's colour bar, ± m: `None` for the map's own
    /// ([`cutmap_render::unrolled::colour_range`]); maps to be compared share one.
    pub range_m: Option<f64>,
}

impl Pictures<'_> {
    /// No pictures.
    pub fn off() -> Pictures<'static> {
        Pictures::default()
    }
}

/// Points kept per raster slice for the cross-sections.
pub const POINTS_PER_SLICE: usize = 4000;

fn bar(n: usize) -> ProgressBar {
    let pb = ProgressBar::new(n as u64);
    pb.set_style(
        ProgressStyle::with_template("pictures [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb
}

/// Writes the detection pictures into `out`: `section_<chainage>.png` at the default
/// stations, `unrolled.png` and `view3d.png`. `out` is the run's fresh staging folder, so
/// no earlier picture is there to remove (the published folder is replaced whole).
pub fn write_detect_pictures(
    out: &Path,
    det: &RoadwayMap,
    report: &Report,
    cells: &[ClassifiedCell],
    pics: &Pictures<'_>,
) -> Result<()> {
    if !pics.enabled {
        return Ok(());
    }
    let design = det.design();
    let cell = det.grid().cell();
    let columns = det.columns();
    let stations = default_stations(&columns, cell.along, &report.sections);
    let pb = bar(stations.len() + 2);
    let geometry = SectionGeometry::new(design);
    let half = cell.along / 2.0;
    for s in &stations {
        let name = section_file_name(*s);
        pb.set_message(name.clone());
        let points = pics.points.map(|p| p.near(*s, half)).unwrap_or_default();
        let plot = render_section(
            &SectionInput {
                design,
                geometry: &geometry,
                chainage_m: *s,
                cell,
                cells,
                points: &points,
                points_half_width_m: half,
                caption: pics.caption,
            },
            SECTION_SIZE,
        )?;
        plot.image.save_png(&out.join(&name))?;
        pb.inc(1);
    }
    pb.set_message("unrolled.png");
    if !columns.is_empty() {
        let plot = render_unrolled(
            &UnrolledInput {
                design,
                grid: det.grid(),
                columns: &columns,
                face_chainage_m: report.face_chainage_m,
                caption: pics.caption,
                range_m: pics.range_m,
                quantity: Quantity::Deviation,
            },
            UNROLLED_SIZE,
        )?;
        plot.image.save_png(&out.join("unrolled.png"))?;
    }
    pb.inc(1);
    pb.set_message("view3d.png");
    let title = if pics.caption.is_empty() {
        "Classified raster map".to_string()
    } else {
        format!("Classified raster map — {}", pics.caption)
    };
    let img = render_view3d(
        &View3dInput {
            cells,
            cell,
            title: &title,
        },
        &[Viewpoint::ABOVE_LEFT, Viewpoint::BELOW_RIGHT],
        VIEW3D_SIZE,
    )?;
    img.save_png(&out.join("view3d.png"))?;
    pb.inc(1);
    pb.finish_and_clear();
    Ok(())
}

/// Writes `commands.png` (θ1, θ2, d and the strokes over time) into `out`, if there are
/// commands.
pub fn write_commands_picture(
    out: &Path,
    commands: &[Command],
    trams: &[TimeMark],
    caption: &str,
) -> Result<()> {
    if commands.is_empty() {
        return Ok(());
    }
    let plot = render_commands(commands, trams, caption, COMMANDS_SIZE)?;
    plot.image.save_png(&out.join("commands.png"))?;
    Ok(())
}

/// Runs `cutmap report DIR`: writes DIR/report.html from the files the run's manifest
/// lists (`crate::report_folder`).
pub fn run(a: &ReportArgs) -> Result<()> {
    crate::report_folder::run(&a.dir)
}

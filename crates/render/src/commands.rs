//! The command plot (the paper's Fig. 14): the cutting-head setpoints θ1 (slewing,
//! positive left), θ2 (lifting, positive up), the telescopic extension d and the four
//! cylinder strokes over time, from the plan's [`Command`]s, with the machine's tramming
//! between stations shaded across the panels ([`TimeMark`]).

use cutmap_core::plan::Command;
use plotters::prelude::*;

use crate::common::{draw_err, draw_image, Image, PixelMap};
use crate::{RenderError, Result};

/// Default picture size of the command plot, pixels.
pub const COMMANDS_SIZE: (u32, u32) = (1200, 900);

/// A drawn command plot with the pixel mappings of its three panels.
#[derive(Clone, Debug)]
pub struct CommandsPlot {
    /// The picture.
    pub image: Image,
    /// Panel of the angles: x = time (s), y = degrees.
    pub angles: PixelMap,
    /// Panel of the telescopic extension: x = time (s), y = d (m).
    pub extension: PixelMap,
    /// Panel of the cylinder strokes: x = time (s), y = stroke Δl (m).
    pub strokes: PixelMap,
}

/// Colour of a tramming band.
pub const TRAM_COLOUR: [u8; 3] = [255, 224, 150];
/// Colour of the line where the machine arrives at a station.
pub const STATION_COLOUR: [u8; 3] = [120, 90, 20];

/// A span of the plan's time when the boom does not cut: the machine trams from `start_s`
/// to `end_s` (equal: a station change with no tram time) and cuts from a new station
/// after; `label` names it (e.g. "tram 1.50 m → station 2"), written from its start.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeMark {
    /// When the tram starts, s.
    pub start_s: f64,
    /// When the machine is at its new station, s.
    pub end_s: f64,
    /// What is written at the top of the first panel.
    pub label: String,
}

type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

fn range(series: &[Series<'_>]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for (_, _, v) in series {
        for &(_, y) in v {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if lo > hi {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// Draws the commands and the tramming `marks`, `size` pixels. `caption` goes before the
/// title (or empty).
pub fn render_commands(
    commands: &[Command],
    marks: &[TimeMark],
    caption: &str,
    size: (u32, u32),
) -> Result<CommandsPlot> {
    if commands.is_empty() {
        return Err(RenderError::Empty("no commands to plot".into()));
    }
    if let Some(m) = marks
        .iter()
        .find(|m| !(m.start_s.is_finite() && m.end_s.is_finite() && m.start_s <= m.end_s))
    {
        return Err(RenderError::Draw(format!(
            "tram mark '{}' from {} s to {} s: expected finite times, start <= end",
            m.label, m.start_s, m.end_s
        )));
    }
    let t_end = commands
        .iter()
        .map(|c| c.time_s)
        .chain(marks.iter().map(|m| m.end_s))
        .fold(0.0, f64::max)
        .max(1e-3);
    let pts = |f: &dyn Fn(&Command) -> f64| -> Vec<(f64, f64)> {
        commands.iter().map(|c| (c.time_s, f(c))).collect()
    };
    let panels: [(&str, Vec<Series<'_>>); 3] = [
        (
            "angle (°)",
            vec![
                (
                    "θ1 slewing (+ left)",
                    RGBColor(214, 39, 40),
                    pts(&|c| c.theta1_deg),
                ),
                (
                    "θ2 lifting (+ up)",
                    RGBColor(31, 119, 180),
                    pts(&|c| c.theta2_deg),
                ),
            ],
        ),
        (
            "extension d (m)",
            vec![(
                "d telescopic extension",
                RGBColor(44, 160, 44),
                pts(&|c| c.d_m),
            )],
        ),
        (
            "cylinder stroke Δl (m)",
            vec![
                (
                    "left slewing cylinder",
                    RGBColor(214, 39, 40),
                    pts(&|c| c.strokes.slew_left),
                ),
                (
                    "right slewing cylinder",
                    RGBColor(255, 127, 14),
                    pts(&|c| c.strokes.slew_right),
                ),
                (
                    "lifting cylinder",
                    RGBColor(31, 119, 180),
                    pts(&|c| c.strokes.lift),
                ),
                (
                    "telescopic cylinder",
                    RGBColor(44, 160, 44),
                    pts(&|c| c.strokes.telescopic),
                ),
            ],
        ),
    ];
    let mut maps = Vec::new();
    let image = draw_image(size.0, size.1, |root| {
        let title = format!(
            "{}Cutting commands: {} setpoints over {:.0} s",
            if caption.is_empty() {
                String::new()
            } else {
                format!("{caption} — ")
            },
            commands.len(),
            t_end
        );
        let root = root
            .margin(6, 0, 0, 0)
            .titled(&title, ("sans-serif", 22))
            .map_err(draw_err)?;
        let areas = root.split_evenly((3, 1));
        for (k, ((ydesc, series), area)) in panels.iter().zip(areas.iter()).enumerate() {
            let (y0, y1) = range(series);
            let mut chart = ChartBuilder::on(area)
                .margin(10)
                .x_label_area_size(if k == 2 { 45 } else { 25 })
                .y_label_area_size(75)
                .build_cartesian_2d(0.0..t_end, y0..y1)
                .map_err(draw_err)?;
            let mut mesh = chart.configure_mesh();
            let fmt = |v: &f64| {
                let v = if v.abs() < 1e-9 { 0.0 } else { *v };
                format!("{v:.2}")
            };
            mesh.y_desc(*ydesc)
                .y_label_formatter(&fmt)
                .axis_desc_style(("sans-serif", 15))
                .label_style(("sans-serif", 13))
                .light_line_style(RGBColor(238, 238, 238))
                .bold_line_style(RGBColor(215, 215, 215));
            if k == 2 {
                mesh.x_desc("time (s)");
            }
            mesh.draw().map_err(draw_err)?;
            let [r, g, b] = TRAM_COLOUR;
            chart
                .draw_series(marks.iter().filter(|m| m.end_s > m.start_s).map(|m| {
                    Rectangle::new([(m.start_s, y0), (m.end_s, y1)], RGBColor(r, g, b).filled())
                }))
                .map_err(draw_err)?;
            let [r, g, b] = STATION_COLOUR;
            chart
                .draw_series(marks.iter().map(|m| {
                    PathElement::new(
                        vec![(m.end_s, y0), (m.end_s, y1)],
                        RGBColor(r, g, b).stroke_width(1),
                    )
                }))
                .map_err(draw_err)?;
            if k == 0 {
                let top = y1 - (y1 - y0) * 0.02;
                chart
                    .draw_series(marks.iter().map(|m| {
                        Text::new(
                            m.label.clone(),
                            (m.start_s, top),
                            ("sans-serif", 12).into_font().color(&RGBColor(r, g, b)),
                        )
                    }))
                    .map_err(draw_err)?;
            }
            for (name, colour, v) in series {
                let c = *colour;
                chart
                    .draw_series(LineSeries::new(v.iter().copied(), c.stroke_width(2)))
                    .map_err(draw_err)?
                    .label(*name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                    });
                if v.len() <= 400 {
                    chart
                        .draw_series(v.iter().map(|&p| Circle::new(p, 2, c.filled())))
                        .map_err(draw_err)?;
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(140, 140, 140))
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(draw_err)?;
            maps.push(PixelMap::new(chart.as_coord_spec()));
        }
        Ok(())
    })?;
    let mut it = maps.into_iter();
    let (Some(angles), Some(extension), Some(strokes)) = (it.next(), it.next(), it.next()) else {
        return Err(RenderError::Draw("panels not drawn".into()));
    };
    Ok(CommandsPlot {
        image,
        angles,
        extension,
        strokes,
    })
}

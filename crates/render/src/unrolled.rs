//! The unrolled deviation map, the standard view of tunnel surveying: chainage along x,
//! outline length along y (floor, walls and roof marked), colour = deviation δ of the
//! as-built surface from the design outline, with a colour bar and the tolerance
//! contours δ = −t_neg and δ = +t_pos.
//!
//! The data are the detector's columns ([`cutmap_core::engine::RoadwayMap::columns`]): one
//! per observed (slice, outline-length bin), with the mean δ of the innermost cell.
//! Colours: δ < 0 (under-excavation, rock left inside) runs to red, δ > 0
//! (over-excavation) runs to blue, δ = 0 is near-white; unobserved is light grey.

use cutmap_core::design::Design;
use cutmap_core::engine::Column;
use cutmap_core::raster::RasterGrid;
use plotters::prelude::*;

use crate::common::{draw_err, draw_image, nice_step, rgb, Image, PixelMap, Rgb};
use crate::section::surface_name;
use crate::{contour, RenderError, Result};

/// Colour of unobserved parts of the map.
pub const NO_DATA_COLOUR: Rgb = [222, 222, 222];
/// Colour of the contour δ = −t_neg.
pub const UNDER_CONTOUR_COLOUR: Rgb = [0, 0, 0];
/// Colour of the contour δ = +t_pos.
pub const OVER_CONTOUR_COLOUR: Rgb = [90, 0, 110];

/// What the unrolled map shows.
#[derive(Clone, Copy, Debug)]
pub struct UnrolledInput<'a> {
    /// The design (outline for the surfaces, tolerances for the colour bar).
    pub design: &'a Design,
    /// The raster grid the columns come from.
    pub grid: &'a RasterGrid,
    /// The columns ([`cutmap_core::engine::RoadwayMap::columns`]).
    pub columns: &'a [Column],
    /// The working face, m, drawn as a line if given.
    pub face_chainage_m: Option<f64>,
    /// A caption put before the title, or empty.
    pub caption: &'a str,
    /// The colour bar's half range, m: `None` for [`colour_range`] of these columns. Two
    /// maps to be compared (before and after a re-cut) take the same value.
    pub range_m: Option<f64>,
    /// What the columns' `delta` is.
    pub quantity: Quantity,
}

/// What an unrolled map shows.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Quantity {
    /// δ of the as-built surface from the design outline; contours at the tolerance
    /// (the columns' bands).
    #[default]
    Deviation,
    /// Δ of the as-built surface between two surveys (`cutmap compare`), after − before;
    /// contours at ±`threshold_m` (give the columns that band).
    Change {
        /// |Δ| from which a column counts as changed, m.
        threshold_m: f64,
    },
}

/// The colour bar's half range for `columns` of `design`: twice the largest tolerance or
/// the 98th percentile of |δ|, whichever is larger, at least 5 cm, rounded up to 5 cm.
/// For one scale over several maps, take the largest of theirs.
pub fn colour_range(design: &Design, columns: &[Column]) -> f64 {
    let t = design.tolerance;
    let tmax = t
        .over_m
        .max(t.under_m)
        .max(t.floor_over_m)
        .max(t.floor_under_m);
    range_over(tmax, columns)
}

/// The colour bar's half range for a change map: as [`colour_range`], with the change
/// threshold for the tolerance.
pub fn change_range(threshold_m: f64, columns: &[Column]) -> f64 {
    range_over(threshold_m, columns)
}

fn range_over(tmax: f64, columns: &[Column]) -> f64 {
    let mut mags: Vec<f64> = columns.iter().map(|c| c.delta.abs()).collect();
    // The 98th percentile by selection, not a sort: a 1 km map at 5 cm has 6 M columns.
    let k = ((mags.len().max(1) - 1) as f64 * 0.98) as usize;
    let p98 = if mags.is_empty() {
        0.0
    } else {
        *mags.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let r = (2.0 * tmax).max(p98).max(0.05);
    (r / 0.05).ceil() * 0.05
}

/// A drawn unrolled map with its pixel mapping.
#[derive(Clone, Debug)]
pub struct UnrolledPlot {
    /// The picture.
    pub image: Image,
    /// Plot coordinates → pixels: x = chainage (m), y = outline length u (m, from the
    /// outline's first vertex, counter-clockwise).
    pub map: PixelMap,
    /// The colour bar spans δ ∈ [−range, +range], m.
    pub range_m: f64,
}

/// The colour of deviation `delta_m` on a colour bar of ±`range_m`: red for δ < 0
/// (under), blue for δ > 0 (over), near-white at 0.
pub fn delta_colour(delta_m: f64, range_m: f64) -> Rgb {
    let t = (delta_m / range_m.max(1e-9)).clamp(-1.0, 1.0);
    // A diverging red–white–blue ramp (ColorBrewer RdBu).
    const UNDER: [[f64; 3]; 3] = [
        [247.0, 247.0, 247.0],
        [239.0, 138.0, 98.0],
        [178.0, 24.0, 43.0],
    ];
    const OVER: [[f64; 3]; 3] = [
        [247.0, 247.0, 247.0],
        [103.0, 169.0, 207.0],
        [33.0, 102.0, 172.0],
    ];
    let ramp = if t < 0.0 { &UNDER } else { &OVER };
    let a = t.abs() * 2.0;
    let (k, f) = if a >= 1.0 { (1, a - 1.0) } else { (0, a) };
    let mut c = [0u8; 3];
    for ch in 0..3 {
        c[ch] = (ramp[k][ch] + f * (ramp[k + 1][ch] - ramp[k][ch])).round() as u8;
    }
    c
}

/// True if `c` is a colour of the "under" (δ < 0) half of the colour bar: clearly
/// redder than it is blue.
pub fn is_under_colour(c: Rgb) -> bool {
    c[0] as i32 - c[2] as i32 > 20
}

/// True if `c` is a colour of the "over" (δ > 0) half of the colour bar.
pub fn is_over_colour(c: Rgb) -> bool {
    c[2] as i32 - c[0] as i32 > 20
}

/// The tolerance contours' fields (`δ + band_under`, `δ − band_over`) on a grid of
/// `w × h` points, row by row from u = 0, and where a grid point lies in the plot.
type ContourFields = (
    usize,
    usize,
    Vec<f64>,
    Vec<f64>,
    Box<dyn Fn((f64, f64)) -> (f64, f64)>,
);

/// Default picture size of the unrolled map, pixels.
pub const UNROLLED_SIZE: (u32, u32) = (1400, 700);

/// Draws the unrolled map, `size` pixels.
pub fn render_unrolled(input: &UnrolledInput<'_>, size: (u32, u32)) -> Result<UnrolledPlot> {
    let cols = input.columns;
    if cols.is_empty() {
        return Err(RenderError::Empty(
            "no observed columns for the unrolled map".into(),
        ));
    }
    let e1 = input.grid.cell().along;
    let ub = input.grid.u_bin_m();
    let nu = input.grid.u_bins() as usize;
    let outline = input.design.section.outline();
    let total_u = outline.length();
    let i0 = cols.iter().map(|c| c.i).min().unwrap_or(0);
    let i1 = cols.iter().map(|c| c.i).max().unwrap_or(0);
    let (s0, s1) = (i0 as f64 * e1, (i1 + 1) as f64 * e1);
    let t = input.design.tolerance;
    let range = match input.range_m {
        Some(r) if r.is_finite() && r > 0.0 => r,
        Some(r) => {
            return Err(RenderError::Draw(format!(
                "colour range {r} m: expected a positive number"
            )))
        }
        None => match input.quantity {
            Quantity::Deviation => colour_range(input.design, cols),
            Quantity::Change { threshold_m } => change_range(threshold_m, cols),
        },
    };
    let change = match input.quantity {
        Quantity::Deviation => None,
        Quantity::Change { threshold_m } => Some(threshold_m),
    };

    // Surfaces along u: runs of the same name.
    let mut runs: Vec<(f64, f64, &'static str)> = Vec::new();
    let steps = 400;
    for k in 0..steps {
        let (ua, ubb) = (
            total_u * k as f64 / steps as f64,
            total_u * (k + 1) as f64 / steps as f64,
        );
        let name = surface_name(outline, (ua + ubb) / 2.0);
        match runs.last_mut() {
            Some(r) if r.2 == name => r.1 = ubb,
            _ => runs.push((ua, ubb, name)),
        }
    }

    let mut map = None;
    let image = draw_image(size.0, size.1, |root| {
        let title = format!(
            "{}{} ({:.0} cm cells)",
            if input.caption.is_empty() {
                String::new()
            } else {
                format!("{} — ", input.caption)
            },
            if change.is_some() {
                "Unrolled change map: Δ of the as-built surface, after − before"
            } else {
                "Unrolled deviation map: δ of the as-built surface from the design outline"
            },
            e1 * 100.0
        );
        let area = root
            .margin(8, 0, 0, 0)
            .titled(&title, ("sans-serif", 22))
            .map_err(draw_err)?;
        let (w, _) = area.dim_in_pixel();
        let (left, right) = area.split_horizontally(w.saturating_sub(260));
        let mut chart = ChartBuilder::on(&left)
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(s0..s1, 0.0..total_u)
            .map_err(draw_err)?;
        chart
            .plotting_area()
            .fill(&rgb(NO_DATA_COLOUR))
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("chainage (m)")
            .y_desc("outline length from the first vertex, u (m)")
            .axis_desc_style(("sans-serif", 16))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(draw_err)?;
        let nx = (i1 - i0 + 1) as usize;
        let (px, py) = chart.plotting_area().get_pixel_range();
        let (pw, ph) = ((px.end - px.start) as usize, (py.end - py.start) as usize);
        // The tolerance contours' fields: δ + band_under (under where < 0) and
        // δ − band_over (over where > 0), on a grid of `gw × gh` points, and where a grid
        // point (gx, gy) lies in the plot's coordinates.
        let (gw, gh, under, over, to_data): ContourFields = if nx <= pw && nu <= ph {
            // Display only: a lone unobserved bin between two observed ones of the
            // same slice (the outline's bins are not all hit by cell centres) takes
            // their mean.
            let mut seen = vec![f64::NAN; nx * nu];
            for c in cols {
                seen[c.u_bin as usize * nx + (c.i - i0) as usize] = c.delta;
            }
            let mut filled: Vec<Column> = Vec::new();
            for c in cols {
                let up = c.u_bin as usize + 2;
                let at = |u: usize| seen[u * nx + (c.i - i0) as usize];
                if up < nu && at(up - 1).is_nan() && !at(up).is_nan() {
                    filled.push(Column {
                        u_bin: c.u_bin + 1,
                        delta: (c.delta + at(up)) / 2.0,
                        ..*c
                    });
                }
            }
            chart
                .draw_series(cols.iter().chain(filled.iter()).map(|c| {
                    let (x, y) = (c.i as f64 * e1, c.u_bin as f64 * ub);
                    Rectangle::new(
                        [(x, y), (x + e1, y + ub)],
                        rgb(delta_colour(c.delta, range)).filled(),
                    )
                }))
                .map_err(draw_err)?;
            // The contours on the grid of column centres.
            let mut under = vec![f64::NAN; nx * nu];
            let mut over = vec![f64::NAN; nx * nu];
            for c in cols {
                let o = c.u_bin as usize * nx + (c.i - i0) as usize;
                under[o] = c.delta + c.band_under_m;
                over[o] = c.delta - c.band_over_m;
            }
            (
                nx,
                nu,
                under,
                over,
                Box::new(move |(gx, gy): (f64, f64)| (s0 + (gx + 0.5) * e1, (gy + 0.5) * ub)),
            )
        } else {
            // More columns than pixels (a long roadway): each pixel shows the column of
            // largest |δ| among those it covers, so no defect narrower than a pixel is
            // averaged away, and its contours are those of the pixel's most
            // under-excavated and most over-excavated column — 6 M rectangles are not
            // drawn one by one, nor a contour traced through 6 M points.
            let mut worst = vec![f64::NAN; pw * ph];
            let mut under = vec![f64::NAN; pw * ph];
            let mut over = vec![f64::NAN; pw * ph];
            let (sx, sy) = (pw as f64 / (s1 - s0), ph as f64 / total_u);
            let span = |a: f64, b: f64, n: usize| {
                let (a, b) = (a.max(0.0), b.min(n as f64));
                if b - a < 1.0 {
                    let m = (((a + b) / 2.0) as usize).min(n - 1);
                    m..m + 1
                } else {
                    a.round() as usize..(b.round() as usize).min(n)
                }
            };
            for c in cols {
                let x = (c.i as f64 * e1 - s0) * sx;
                let y = c.u_bin as f64 * ub * sy;
                let (du, dover) = (c.delta + c.band_under_m, c.delta - c.band_over_m);
                for qy in span(y, y + ub * sy, ph) {
                    // Rows from the bottom (u = 0), as the contour grid runs.
                    let r = qy * pw;
                    for qx in span(x, x + e1 * sx, pw) {
                        let k = r + qx;
                        if worst[k].is_nan() || worst[k].abs() < c.delta.abs() {
                            worst[k] = c.delta;
                        }
                        if under[k].is_nan() || du < under[k] {
                            under[k] = du;
                        }
                        if over[k].is_nan() || dover > over[k] {
                            over[k] = dover;
                        }
                    }
                }
            }
            for (k, d) in worst.iter().enumerate() {
                if !d.is_nan() {
                    let (qx, qy) = ((k % pw) as i32 + px.start, py.end - 1 - (k / pw) as i32);
                    root.draw_pixel((qx, qy), &rgb(delta_colour(*d, range)))
                        .map_err(draw_err)?;
                }
            }
            (
                pw,
                ph,
                under,
                over,
                Box::new(move |(gx, gy): (f64, f64)| (s0 + (gx + 0.5) / sx, (gy + 0.5) / sy)),
            )
        };
        for (field, colour) in [(&under, UNDER_CONTOUR_COLOUR), (&over, OVER_CONTOUR_COLOUR)] {
            let c = rgb(colour);
            chart
                .draw_series(contour::segments(gw, gh, field, 0.0).into_iter().map(|s| {
                    PathElement::new(vec![to_data(s[0]), to_data(s[1])], c.stroke_width(2))
                }))
                .map_err(draw_err)?;
        }
        // Surface borders and names.
        let grey = RGBColor(80, 80, 80);
        for r in runs.iter().skip(1) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(s0, r.0), (s1, r.0)],
                    grey.stroke_width(1),
                )))
                .map_err(draw_err)?;
        }
        if let Some(f) = input.face_chainage_m.filter(|f| *f > s0 && *f < s1) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(f, 0.0), (f, total_u)],
                    BLACK.stroke_width(2),
                )))
                .map_err(draw_err)?;
            let (px, py) = chart.backend_coord(&(f, total_u));
            root.draw(&Text::new("face", (px + 4, py + 4), ("sans-serif", 14)))
                .map_err(draw_err)?;
        }
        let (ax, ay) = chart.plotting_area().get_pixel_range();
        let font = ("sans-serif", 14).into_font();
        for r in &runs {
            let (_, py) = chart.backend_coord(&(s1, (r.0 + r.1) / 2.0));
            if (r.1 - r.0) / total_u > 0.03 {
                root.draw(&Text::new(r.2, (ax.end + 6, py - 7), font.clone()))
                    .map_err(draw_err)?;
            }
        }
        map = Some(PixelMap::new(chart.as_coord_spec()));

        // Colour bar, in the right part, aligned with the plot area.
        let (rx, _) = right.get_base_pixel();
        let (bx0, bx1) = (rx + 90, rx + 118);
        let (by0, by1) = (ay.start + 50, ay.end - 80);
        let to_py =
            |d: f64| by1 - ((d + range) / (2.0 * range) * (by1 - by0) as f64).round() as i32;
        for py in by0..=by1 {
            let d = -range + (by1 - py) as f64 / (by1 - by0) as f64 * 2.0 * range;
            root.draw(&Rectangle::new(
                [(bx0, py), (bx1, py + 1)],
                rgb(delta_colour(d, range)).filled(),
            ))
            .map_err(draw_err)?;
        }
        root.draw(&Rectangle::new(
            [(bx0, by0), (bx1, by1)],
            BLACK.stroke_width(1),
        ))
        .map_err(draw_err)?;
        let step = nice_step(2.0 * range, 8.0);
        let mut d = -(range / step).floor() * step;
        while d <= range + 1e-9 {
            let py = to_py(d);
            root.draw(&PathElement::new(vec![(bx1, py), (bx1 + 5, py)], BLACK))
                .map_err(draw_err)?;
            let label = if d.abs() < 1e-9 {
                "0.00".to_string()
            } else {
                format!("{d:+.2}")
            };
            root.draw(&Text::new(label, (bx1 + 8, py - 7), font.clone()))
                .map_err(draw_err)?;
            d += step;
        }
        let mut marks = match change {
            Some(thr) => vec![(-thr, UNDER_CONTOUR_COLOUR), (thr, OVER_CONTOUR_COLOUR)],
            None => vec![
                (-t.under_m, UNDER_CONTOUR_COLOUR),
                (t.over_m, OVER_CONTOUR_COLOUR),
            ],
        };
        if change.is_none() && t.floor_under_m != t.under_m {
            marks.push((-t.floor_under_m, UNDER_CONTOUR_COLOUR));
        }
        if change.is_none() && t.floor_over_m != t.over_m {
            marks.push((t.floor_over_m, OVER_CONTOUR_COLOUR));
        }
        let (symbol, top, bottom, lo, hi) = if change.is_some() {
            (
                "Δ (m)",
                "outward (more cut, spalling)",
                "inward (a layer, convergence)",
                "contour Δ = −threshold",
                "contour Δ = +threshold",
            )
        } else {
            (
                "δ (m)",
                "over (beyond outline)",
                "under (rock left inside)",
                "contour δ = −t_neg",
                "contour δ = +t_pos",
            )
        };
        for (d, c) in marks {
            let py = to_py(d);
            root.draw(&PathElement::new(
                vec![(bx0 - 8, py), (bx1, py)],
                rgb(c).stroke_width(2),
            ))
            .map_err(draw_err)?;
        }
        let small = ("sans-serif", 13).into_font();
        root.draw(&Text::new(symbol, (bx0 - 4, by0 - 42), ("sans-serif", 15)))
            .map_err(draw_err)?;
        root.draw(&Text::new(top, (rx + 40, by0 - 20), small.clone()))
            .map_err(draw_err)?;
        root.draw(&Text::new(bottom, (rx + 34, by1 + 6), small.clone()))
            .map_err(draw_err)?;
        // Legend of the lines.
        let ly = by1 + 36;
        for (k, (c, text)) in [
            (UNDER_CONTOUR_COLOUR, lo),
            (OVER_CONTOUR_COLOUR, hi),
            (NO_DATA_COLOUR, "not observed"),
        ]
        .into_iter()
        .enumerate()
        {
            let y = ly + 18 * k as i32;
            if c == NO_DATA_COLOUR {
                root.draw(&Rectangle::new(
                    [(rx + 60, y - 5), (rx + 84, y + 5)],
                    rgb(c).filled(),
                ))
                .map_err(draw_err)?;
            } else {
                root.draw(&PathElement::new(
                    vec![(rx + 60, y), (rx + 84, y)],
                    rgb(c).stroke_width(2),
                ))
                .map_err(draw_err)?;
            }
            root.draw(&Text::new(text, (rx + 90, y - 7), small.clone()))
                .map_err(draw_err)?;
        }
        Ok(())
    })?;
    Ok(UnrolledPlot {
        image,
        map: map
            .ok_or_else(|| crate::RenderError::Draw("the plot set no coordinate map".into()))?,
        range_m: range,
    })
}

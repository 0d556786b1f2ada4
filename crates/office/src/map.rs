//! A roadway's unrolled map from the store: as it was at a date, or the change between two
//! dates — the columns the machines sent (`surface` rows, mm), put back on the design's
//! grid and drawn by the render crate's unrolled map, the picture of the machine's own
//! report (`unrolled.png`) and of `cutmap compare` (`change.png`).
//!
//! The office holds no map of its own: the design file (the survey office's, the one the
//! machine was given) makes the grid, and a row whose grid differs from it is refused
//! with the machine and message named — a map drawn on the wrong grid would put every
//! column at the wrong chainage.

use std::path::Path;

use anyhow::{bail, Context, Result};

use cutmap_core::engine::{Column, MapConfig, RoadwayMap};
use cutmap_core::raster::CellSize;
use cutmap_render::unrolled::{render_unrolled, Quantity, UnrolledInput, UNROLLED_SIZE};

use crate::store::{Store, StoredSurface};

/// The grid a design file makes (no points in it: only its columns' places are used).
pub struct Grid {
    map: RoadwayMap,
    name: String,
}

impl Grid {
    /// The design file's grid.
    pub fn of_design_file(path: &Path) -> Result<Grid> {
        let d = cutmap_io::config::load_design(path)?;
        Grid::new(&d.design, d.cell, d.detect, d.name)
    }

    /// The grid of `design` at cells `cell`.
    pub fn new(
        design: &cutmap_core::design::Design,
        cell: CellSize,
        config: MapConfig,
        name: String,
    ) -> Result<Grid> {
        Ok(Grid {
            map: RoadwayMap::new(design, cell, config)?,
            name,
        })
    }
}

impl Grid {
    /// (slices, columns around the outline, column length in m).
    pub fn size(&self) -> (u32, u32, f64) {
        let g = self.map.grid();
        (g.slices(), g.u_bins(), g.u_bin_m())
    }
}

/// A roadway's map at one date, read back.
pub struct MapAt {
    /// Every column seen, in the store's order (by slice, then column).
    pub columns: Vec<Column>,
    /// Rows (runs of slices) it was put together from.
    pub rows: usize,
    /// The newest of them, s since 1970.
    pub newest_unix_s: Option<f64>,
}

/// The columns of `roadway` as they were at `at_unix_s`, on `grid`.
pub fn map_at(
    store: &mut Store,
    grid: &Grid,
    (site, roadway): (&str, &str),
    at_unix_s: f64,
) -> Result<MapAt> {
    let rows = store
        .surface_at(site, roadway, at_unix_s)
        .with_context(|| format!("cannot read the surface of {site}/{roadway}"))?;
    // Room for every column the rows hold: a 1 km map is 6 M of them, 330 MB grown by
    // doubling otherwise.
    let seen = rows
        .iter()
        .map(|r| {
            r.delta_mm
                .iter()
                .filter(|&&v| v != cutmap_messages::UNSEEN_MM)
                .count()
        })
        .sum();
    let mut columns = Vec::with_capacity(seen);
    for r in &rows {
        check(grid, r)?;
        grid.map
            .columns_of_mm(r.first_slice, &r.delta_mm, &mut columns);
    }
    Ok(MapAt {
        columns,
        rows: rows.len(),
        newest_unix_s: rows.iter().map(|r| r.time_unix_s).reduce(f64::max),
    })
}

/// A row's grid is the design's, and its slices lie on it.
fn check(grid: &Grid, r: &StoredSurface) -> Result<()> {
    let g = grid.map.grid();
    let (slice_m, nu, bin_m) = (g.cell().along, g.u_bins(), g.u_bin_m());
    let same = (r.slice_m - slice_m).abs() < 1e-9
        && r.u_bins == nu
        && (r.u_bin_m - bin_m).abs() < 1e-9
        && r.delta_mm.len() == r.slices as usize * nu as usize;
    if !same {
        bail!(
            "{} seq {}: its surface is on slices of {} m × {} columns of {} m, the design {:?} makes slices of {slice_m} m × {nu} columns of {bin_m} m: is it this roadway's design, at the cell size the machine maps with?",
            r.origin, r.seq, r.slice_m, r.u_bins, r.u_bin_m, grid.name
        );
    }
    if r.first_slice + r.slices > g.slices() {
        bail!(
            "{} seq {}: slices {}..{} lie beyond the design {:?}'s {} slices ({:.1} m): is it this roadway's design?",
            r.origin,
            r.seq,
            r.first_slice,
            r.first_slice + r.slices,
            grid.name,
            g.slices(),
            g.slices() as f64 * slice_m
        );
    }
    Ok(())
}

/// The change `after − before` of every column seen at both dates, banded at
/// ±`threshold_m` (as `cutmap compare` draws it).
pub fn change(before: &MapAt, after: &MapAt, threshold_m: f64) -> Vec<Column> {
    // Both are in (slice, column) order, as the store gives the runs: a merge, not a map
    // of 6 M keys.
    let key = |c: &Column| (c.i, c.u_bin);
    let mut out = Vec::new();
    let mut was = before.columns.iter().peekable();
    for c in &after.columns {
        while was.next_if(|b| key(b) < key(c)).is_some() {}
        if let Some(b) = was.next_if(|b| key(b) == key(c)) {
            out.push(Column {
                delta: c.delta - b.delta,
                band_under_m: threshold_m,
                band_over_m: threshold_m,
                ..*c
            });
        }
    }
    out
}

/// Draws `columns` (a map at a date, or with `change_threshold_m` a change): a PNG.
pub fn picture(
    grid: &Grid,
    columns: &[Column],
    caption: &str,
    change_threshold_m: Option<f64>,
) -> Result<Vec<u8>> {
    let plot = render_unrolled(
        &UnrolledInput {
            design: grid.map.design(),
            grid: grid.map.grid(),
            columns,
            face_chainage_m: None,
            caption,
            range_m: None,
            quantity: match change_threshold_m {
                None => Quantity::Deviation,
                Some(threshold_m) => Quantity::Change { threshold_m },
            },
        },
        UNROLLED_SIZE,
    )?;
    Ok(plot.image.png()?)
}

/// [`picture`], written to `out` by rename.
pub fn draw(
    grid: &Grid,
    columns: &[Column],
    caption: &str,
    change_threshold_m: Option<f64>,
    out: &Path,
) -> Result<()> {
    let png = picture(grid, columns, caption, change_threshold_m)?;
    let tmp = out.with_extension("png.part");
    std::fs::write(&tmp, png).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, out).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(())
}

/// A date as given (`--at`, the page's `at`): seconds since 1970, or RFC 3339 in UTC
/// (`2026-12-25T07:30:00Z`; the `Z` and the seconds may be left out).
pub fn parse_date(field: &str, text: &str) -> Result<f64, String> {
    let t = text.trim();
    if let Ok(s) = t.parse::<f64>() {
        if s.is_finite() && (0.0..=1e11).contains(&s) {
            return Ok(s);
        }
        return Err(format!(
            "{field} {t:?}: expected seconds since 1970 from 0 to 1e11"
        ));
    }
    let with_seconds = if t.len() == 16 {
        format!("{t}:00")
    } else {
        t.to_string()
    };
    let bare = with_seconds.trim_end_matches('Z');
    humantime::parse_rfc3339_weak(bare)
        .ok()
        .and_then(|d| d.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_secs_f64())
        .ok_or_else(|| {
            format!(
                "{field} {t:?}: expected seconds since 1970 or a UTC date such as 2026-12-25T07:30:00Z"
            )
        })
}

/// The picture's caption: the roadway and its date, or the two dates of a change.
pub fn caption(roadway: &str, at_unix_s: f64, since_unix_s: Option<f64>) -> String {
    match since_unix_s {
        None => format!("{roadway} at {}", show_date(at_unix_s)),
        Some(t0) => format!("{roadway} {} → {}", show_date(t0), show_date(at_unix_s)),
    }
}

/// A date as RFC 3339 UTC, to the second.
pub fn show_date(unix_s: f64) -> String {
    if !(0.0..1e11).contains(&unix_s) {
        return format!("{unix_s}");
    }
    let t = std::time::UNIX_EPOCH + std::time::Duration::from_secs_f64(unix_s);
    humantime::format_rfc3339_seconds(t).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_read_as_seconds_or_utc_and_back() {
        assert_eq!(parse_date("--at", "1798183502.5"), Ok(1798183502.5));
        let t = parse_date("--at", "2026-12-25T07:30:00Z").unwrap();
        assert_eq!(t, 1798183800.0);
        assert_eq!(parse_date("--at", "2026-12-25T07:30"), Ok(t));
        assert_eq!(show_date(t), "2026-12-25T07:30:00Z");
        for bad in ["yesterday", "-5", "2026-13-01T00:00:00Z", "NaN"] {
            let e = parse_date("--at", bad).unwrap_err();
            assert!(e.starts_with("--at"), "{e}");
        }
    }
}

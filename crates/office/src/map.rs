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
    /// The design file's XXH3-64 as the machines send it (16 hex digits), if from a file.
    design_xxh3: Option<String>,
}

impl Grid {
    /// The design file's grid.
    pub fn of_design_file(path: &Path) -> Result<Grid> {
        let d = cutmap_io::config::load_design(path)?;
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut g = Grid::new(&d.design, d.cell, d.detect, path.display().to_string())?;
        g.design_xxh3 = Some(format!("{:016x}", cutmap_io::mapfile::content_hash(&bytes)));
        Ok(g)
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
            design_xxh3: None,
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
    // Every row checked before any is read out: a damaged row is named, never drawn.
    let mut end = 0u64;
    for r in &rows {
        check(grid, r)?;
        if u64::from(r.first_slice) < end {
            bail!(
                "{} seq {}: slices {}.. overlap the run before them (to {end}): a damaged store",
                r.origin,
                r.seq,
                r.first_slice
            );
        }
        end = u64::from(r.first_slice) + u64::from(r.slices);
    }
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
        grid.map
            .columns_of_mm(r.first_slice, &r.delta_mm, &mut columns);
    }
    Ok(MapAt {
        columns,
        rows: rows.len(),
        newest_unix_s: rows.iter().map(|r| r.time_unix_s).reduce(f64::max),
    })
}

/// A row's grid is the design's (and its design file, where it says which), its size is
/// what it holds, and its slices lie on the grid.
fn check(grid: &Grid, r: &StoredSurface) -> Result<()> {
    let g = grid.map.grid();
    let (slice_m, nu, bin_m) = (g.cell().along, g.u_bins(), g.u_bin_m());
    let who = format!("{} seq {}", r.origin, r.seq);
    if let (Some(sent), Some(here)) = (&r.design_xxh3, &grid.design_xxh3) {
        if sent != here {
            bail!(
                "{who}: its surface was mapped with a design file of XXH3 {sent}, {} is {here}: another design, or another version of it — give the file the machine maps with",
                grid.name
            );
        }
    }
    let same =
        (r.slice_m - slice_m).abs() < 1e-9 && r.u_bins == nu && (r.u_bin_m - bin_m).abs() < 1e-9;
    if !same {
        bail!(
            "{who}: its surface is on slices of {} m × {} columns of {} m, the design {} makes slices of {slice_m} m × {nu} columns of {bin_m} m: is it this roadway's design, at the cell size the machine maps with?",
            r.slice_m, r.u_bins, r.u_bin_m, grid.name
        );
    }
    let want = u64::from(r.slices) * u64::from(nu);
    if r.slices == 0 || r.delta_mm.len() as u64 != want {
        bail!(
            "{who}: delta_mm holds {} whole values, expected slices × u_bins = {} × {nu} = {want} (at least one slice): a damaged row",
            r.delta_mm.len(),
            r.slices
        );
    }
    let last = u64::from(r.first_slice) + u64::from(r.slices);
    if last > u64::from(g.slices()) {
        bail!(
            "{who}: slices {}..{last} lie beyond the design {}'s {} slices ({:.1} m): is it this roadway's design?",
            r.first_slice,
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

/// Checks that `out` can be written: not a folder, in a folder that exists (before the
/// work of drawing).
pub fn check_out(out: &Path) -> Result<()> {
    if out.is_dir() || out.as_os_str().to_string_lossy().ends_with('/') {
        bail!(
            "--out {}: a folder; expected a file name (map.png)",
            out.display()
        );
    }
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(p) = parent {
        if !p.is_dir() {
            bail!(
                "--out {}: the folder {} does not exist",
                out.display(),
                p.display()
            );
        }
    }
    if out.file_name().is_none() {
        bail!("--out {}: expected a file name (map.png)", out.display());
    }
    Ok(())
}

/// [`picture`], written to `out` whole: a temporary file of this process beside it,
/// renamed over it (removed if anything fails, so no part is left behind).
pub fn draw(
    grid: &Grid,
    columns: &[Column],
    caption: &str,
    change_threshold_m: Option<f64>,
    out: &Path,
) -> Result<()> {
    check_out(out)?;
    let png = picture(grid, columns, caption, change_threshold_m)?;
    let name = out.file_name().unwrap_or_default().to_string_lossy();
    let tmp = out.with_file_name(format!(".{name}.{}.part", std::process::id()));
    let written = std::fs::write(&tmp, png).and_then(|()| std::fs::rename(&tmp, out));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        bail!("--out {}: cannot write it: {e}", out.display());
    }
    Ok(())
}

/// Dates from 1970 to this (5138-11-16) are taken.
const LAST_DATE_S: f64 = 1e11;

/// A date as given (`--at`, the page's `at`): seconds since 1970, or RFC 3339 in UTC
/// (`2026-12-25T07:30:00Z`; the `Z` and the seconds may be left out; no offsets).
pub fn parse_date(field: &str, text: &str) -> Result<f64, String> {
    let text = text.trim();
    // Named in errors, within reason (a page's query can be long).
    let t: String = text.chars().take(40).collect();
    let t = if t.len() < text.len() { &t } else { text };
    let expected = || {
        format!(
            "{field} {t:?}: expected seconds since 1970 or a UTC date such as 2026-12-25T07:30:00Z (no offset: give the time in UTC)"
        )
    };
    if let Ok(s) = text.parse::<f64>() {
        if s.is_finite() && (0.0..LAST_DATE_S).contains(&s) {
            return Ok(s);
        }
        return Err(format!(
            "{field} {t:?}: expected seconds since 1970, from 0 to below {LAST_DATE_S:e}"
        ));
    }
    let bare = text.strip_suffix('Z').unwrap_or(text);
    if bare.ends_with('Z') {
        return Err(expected());
    }
    let with_seconds = if bare.len() == 16 {
        format!("{bare}:00")
    } else {
        bare.to_string()
    };
    let s = humantime::parse_rfc3339_weak(&with_seconds)
        .ok()
        .and_then(|d| d.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_secs_f64())
        .ok_or_else(expected)?;
    if s >= LAST_DATE_S {
        return Err(format!("{field} {t:?}: expected a date before 5138"));
    }
    Ok(s)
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
    if !(0.0..LAST_DATE_S).contains(&unix_s) {
        return format!("{unix_s:e} s");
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
        assert_eq!(parse_date("--at", "2026-12-25T07:30Z"), Ok(t));
        for bad in [
            "yesterday",
            "-5",
            "2026-13-01T00:00:00Z",
            "NaN",
            "1e11",
            "9999-12-31T23:59:59Z",
            "2026-12-25T07:30:00ZZ",
            "2026-12-25T07:30:00+02:00",
        ] {
            let e = parse_date("--at", bad).unwrap_err();
            assert!(e.starts_with("--at"), "{e}");
        }
    }
}

//! Writing detection results: `report.json`, `sections.csv`, and the classified cells as
//! PLY. The JSON schema is documented in `docs/report.md`.

use std::io::Write;
use std::path::Path;

use cutmap_core::classes::ClassifiedCell;
use cutmap_core::engine::Report;

use crate::manifest::RunId;
use crate::{CellRecord, IoError};

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> IoError + '_ {
    move |source| IoError::Io {
        path: path.into(),
        source,
    }
}

/// Writes any serialisable value as pretty JSON, atomically (temporary file, then
/// rename), so a reader never sees half a report.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), IoError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| IoError::Io {
        path: path.into(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Writes bytes to `path` through a temporary file in the same folder, fsync, rename, then
/// fsync of the folder (so the rename itself survives a power cut): a reader, or a run
/// resumed after a crash, sees either the old file or the new one, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension()
            .map(|e| e.to_string_lossy())
            .unwrap_or_default()
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        // A full disk (or a file size limit) leaves no half-written temporary file.
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(&tmp)(e));
    }
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(path)(e));
    }
    sync_parent_dir(path)
}

/// Fsyncs the folder holding `path` (Unix; elsewhere a folder cannot be opened to sync it,
/// and the rename is as durable as the platform makes it).
fn sync_parent_dir(path: &Path) -> Result<(), IoError> {
    #[cfg(unix)]
    {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let d = std::fs::File::open(dir).map_err(io_err(dir))?;
        d.sync_all().map_err(io_err(dir))?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

/// A JSON object with the run id as its first key (`run_id`), then the value's own keys.
#[derive(serde::Serialize)]
struct WithRunId<'a, T> {
    run_id: &'a str,
    #[serde(flatten)]
    value: &'a T,
}

/// Writes a value that serialises as a JSON object (a struct or a map) like
/// [`write_json`], with `"run_id"` as its first key.
pub fn write_json_with_run_id<T: serde::Serialize>(
    path: &Path,
    run_id: &RunId,
    value: &T,
) -> Result<(), IoError> {
    write_json(
        path,
        &WithRunId {
            run_id: run_id.as_str(),
            value,
        },
    )
}

/// Writes the report as `report.json`, with the run id as its first key.
pub fn write_report_json(path: &Path, report: &Report, run_id: &RunId) -> Result<(), IoError> {
    write_json_with_run_id(path, run_id, report)
}

/// Writes the per-section table as CSV, one row per section window; the last column,
/// `run_id`, is the run's id on every row. For an alignment with a stationing of its own
/// (LandXML: the report's `station_unit_m`) two more columns after the chainages,
/// `station_from,station_to`: the file's stations at the window's ends, in the file's
/// unit, through its station equations. The chainage stays the 3D length.
pub fn write_sections_csv(path: &Path, report: &Report, run_id: &RunId) -> Result<(), IoError> {
    let stations = report.station_unit_m.is_some();
    let mut s = String::from(if stations {
        "chainage_from_m,chainage_to_m,station_from,station_to,"
    } else {
        "chainage_from_m,chainage_to_m,"
    });
    s.push_str(
        "design_area_m2,as_built_area_m2,under_area_m2,over_area_m2,deviation_percent,max_over_m,max_over_chainage_m,max_over_y_m,max_over_z_m,max_under_m,max_under_chainage_m,max_under_y_m,max_under_z_m,cells_within,cells_out_of_tolerance,cells_under,cells_over,coverage,low_coverage,run_id\n",
    );
    for r in &report.sections {
        s.push_str(&format!("{:.3},{:.3},", r.chainage_from_m, r.chainage_to_m));
        if stations {
            s.push_str(&format!(
                "{},{},",
                opt(r.station_from, 3),
                opt(r.station_to, 3)
            ));
        }
        s.push_str(&format!(
            "{:.4},{},{:.4},{:.4},{},{:.4},{:.3},{:.3},{:.3},{:.4},{:.3},{:.3},{:.3},{},{},{},{},{:.4},{},{}\n",
            r.design_area_m2,
            opt(r.as_built_area_m2, 4),
            r.under_area_m2,
            r.over_area_m2,
            opt(r.deviation_percent, 3),
            r.max_over.deviation_m,
            r.max_over.chainage_m,
            r.max_over.y_m,
            r.max_over.z_m,
            r.max_under.deviation_m,
            r.max_under.chainage_m,
            r.max_under.y_m,
            r.max_under.z_m,
            r.cells_within,
            r.cells_out_of_tolerance,
            r.cells_under,
            r.cells_over,
            r.coverage,
            r.low_coverage,
            run_id
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// A figure with `digits` decimals, or an empty field where there is none.
fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |v| format!("{v:.digits$}"))
}

/// Writes classified cells as a PLY (class and δ as vertex properties, colour by class).
pub fn write_classified_cells_ply(path: &Path, cells: &[ClassifiedCell]) -> Result<(), IoError> {
    let records: Vec<CellRecord> = cells
        .iter()
        .map(|c| {
            let p = c.centre_roadway;
            CellRecord {
                x: p.x(),
                y: p.y(),
                z: p.z(),
                chainage: c.centre.chainage,
                class: c.class as u8,
                delta: c.mean_delta_m as f32,
                delta_centre: c.centre_delta_m as f32,
                hits: c.points,
                score: c.score,
            }
        })
        .collect();
    crate::write_cells_ply(path, &records)
}

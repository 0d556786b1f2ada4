//! `cutmap compare`: two surveys of one roadway in, the change of its as-built surface
//! out (`cutmap_core::compare`). Each survey is mapped (or its saved map loaded) by the
//! pipeline `detect` uses, into its own folder of the output.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use cutmap_core::compare::{compare, ChangeSummary, Comparison};
use cutmap_core::engine::{Column, RoadwayMap};
use cutmap_io::manifest::RunIdHasher;
use cutmap_io::mapfile::MAP_FILE_NAME;
use cutmap_io::outdir::OutDir;
use cutmap_render::unrolled::{render_unrolled, Quantity, UnrolledInput, UNROLLED_SIZE};

use crate::args::{CompareArgs, DetectArgs};
use crate::detect::build_into;

/// What `compare.json` holds: the settings, both surveys, the totals and the sections
/// (the columns are in `changes.csv`).
#[derive(serde::Serialize)]
struct CompareJson<'a> {
    basis: &'static str,
    threshold_m: f64,
    section_step_m: f64,
    before: Survey,
    after: Survey,
    total: &'a ChangeSummary,
    sections: &'a [ChangeSummary],
}

/// One survey as the comparison took it.
#[derive(serde::Serialize)]
struct Survey {
    /// The map or scan files given.
    inputs: Vec<String>,
    /// Its map, in the output folder.
    map: String,
    /// Scans in the map.
    scans: usize,
    /// Columns with an as-built surface.
    columns: u64,
}

const BASIS: &str = "per column (chainage slice × outline-length bin) both maps see: Δ = δ_after − δ_before of the as-built surface (mean δ of its points); areas and volumes over the columns with |Δ| ≥ threshold_m; Δ < 0 inward (a layer, convergence), Δ > 0 outward (more cut, spalling)";

/// True if `side` names a saved map rather than scan files.
fn is_map(side: &[PathBuf]) -> bool {
    side.len() == 1 && (side[0].is_dir() || side[0].extension().is_some_and(|e| e == "cutmap"))
}

/// `detect`'s arguments for one survey.
fn side_args(a: &CompareArgs, side: &[PathBuf]) -> DetectArgs {
    let map = is_map(side);
    DetectArgs {
        design: a.design.clone(),
        out: a.out.clone(),
        scans: if map { Vec::new() } else { side.to_vec() },
        frame: a.frame,
        machine: a.machine.clone(),
        scan_list: None,
        allow_outside: false,
        cell: a.cell,
        min_hits: a.min_hits,
        face: a.face.clone(),
        face_setback: None,
        section_step: a.section_step,
        rule: None,
        margin: None,
        no_scan_checks: false,
        min_range: None,
        max_range: None,
        json: false,
        resume: map.then(|| side[0].clone()),
        no_pictures: true,
    }
}

/// Maps (or loads) one survey into `od`/`name`.
fn survey(a: &CompareArgs, od: &OutDir, name: &str, side: &[PathBuf]) -> Result<RoadwayMap> {
    let dir = od.path().join(name);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot make {}", dir.display()))?;
    let what = if is_map(side) { "map" } else { "scans" };
    let m = build_into(&side_args(a, side), od, &dir).with_context(|| {
        format!(
            "--{name} {}: the {what} of the {name} survey",
            side.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(" ")
        )
    })?;
    Ok(m.detector)
}

fn describe(side: &[PathBuf], map: &RoadwayMap, name: &str, columns: u64) -> Survey {
    Survey {
        inputs: side.iter().map(|p| p.display().to_string()).collect(),
        map: format!("{name}/{MAP_FILE_NAME}"),
        scans: map.scans().len(),
        columns,
    }
}

/// Runs `cutmap compare`.
pub fn run(a: &CompareArgs) -> Result<()> {
    if !(a.threshold.is_finite() && (0.0..=1.0).contains(&a.threshold)) {
        bail!(
            "--threshold {}: expected a change of 0–1 m (half a layer's thickness gives its area unbiased)",
            a.threshold
        );
    }
    for (name, side) in [("before", &a.before), ("after", &a.after)] {
        if side.len() > 1 && side.iter().any(|p| p.is_dir()) {
            bail!("--{name}: a map folder and scan files together: give one map, or scan files");
        }
        let mut seen = std::collections::HashSet::new();
        for p in side {
            let key = std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
            if !seen.insert(key) {
                bail!(
                    "--{name}: {} is given twice (its points would count twice)",
                    p.display()
                );
            }
        }
    }
    // The design first: its errors are its own, not a survey's.
    cutmap_io::config::load_design(&a.design)?;
    let od = crate::outputs::begin(&a.out)?;
    // A map inside --out would be replaced by this run before it is read again.
    for (name, side) in [("before", &a.before), ("after", &a.after)] {
        if is_map(side) {
            od.refuse_inside(&side[0], &format!("the --{name} map"))?;
        }
    }
    let before = survey(a, &od, "before", &a.before)?;
    let after = survey(a, &od, "after", &a.after)?;
    let step = before.config().section_step_m;
    let c = compare(&before, &after, a.threshold, step)?;
    if c.columns.is_empty() {
        bail!(
            "the two surveys share no column of the roadway ({} columns before, {} after): nothing to compare — are they of the same stretch, in the same frame (--frame)?",
            c.columns_before,
            c.columns_after
        );
    }
    let out = od.path();
    let mut id = RunIdHasher::new("compare");
    id.file("before", &out.join("before").join(MAP_FILE_NAME))?;
    id.file("after", &out.join("after").join(MAP_FILE_NAME))?;
    id.part("threshold", &a.threshold.to_bits().to_le_bytes());
    id.part("pictures", &[u8::from(!a.no_pictures)]);
    let run_id = id.finish();
    let json = CompareJson {
        basis: BASIS,
        threshold_m: c.threshold_m,
        section_step_m: c.section_step_m,
        before: describe(&a.before, &before, "before", c.columns_before),
        after: describe(&a.after, &after, "after", c.columns_after),
        total: &c.total,
        sections: &c.sections,
    };
    cutmap_io::report::write_json_with_run_id(&out.join("compare.json"), &run_id, &json)?;
    cutmap_io::write_change_sections_csv(&out.join("change_sections.csv"), &c, &run_id)?;
    cutmap_io::write_changes_csv(&out.join("changes.csv"), &c, &run_id)?;
    if !a.no_pictures && !c.columns.is_empty() {
        change_picture(out, &before, &c)?;
    }
    print_summary(&c);
    crate::outputs::commit(od, &run_id, "compare")?;
    outln!("wrote {}", a.out.display());
    Ok(())
}

/// `change.png`: the unrolled map of Δ, contours at ±threshold.
fn change_picture(out: &Path, map: &RoadwayMap, c: &Comparison) -> Result<()> {
    let columns: Vec<Column> = c
        .columns
        .iter()
        .map(|x| Column {
            i: x.i,
            u_bin: x.u_bin,
            delta: x.change_m,
            points: 0,
            band_under_m: c.threshold_m,
            band_over_m: c.threshold_m,
            area_m2: x.area_m2,
        })
        .collect();
    let plot = render_unrolled(
        &UnrolledInput {
            design: map.design(),
            grid: map.grid(),
            columns: &columns,
            face_chainage_m: None,
            caption: "",
            range_m: None,
            quantity: Quantity::Change {
                threshold_m: c.threshold_m,
            },
        },
        UNROLLED_SIZE,
    )?;
    plot.image.save_png(&out.join("change.png"))?;
    Ok(())
}

fn print_summary(c: &Comparison) {
    let t = &c.total;
    let mm = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:+.1} mm", v * 1e3));
    outln!(
        "compared             {} columns ({:.2} m²) of {} before and {} after, chainage {:.2}–{:.2} m",
        t.columns_compared,
        t.area_compared_m2,
        c.columns_before,
        c.columns_after,
        t.chainage_from_m,
        t.chainage_to_m
    );
    outln!(
        "change Δ             mean {}, min {}, max {}",
        mm(t.mean_change_m),
        mm(t.min_change_m),
        mm(t.max_change_m)
    );
    outln!(
        "inward (|Δ| ≥ {:.3} m) {:.3} m², {:.3} m³, mean {}",
        c.threshold_m,
        t.inward_area_m2,
        t.inward_volume_m3,
        mm(t.mean_inward_m.map(|v| -v))
    );
    outln!(
        "outward              {:.3} m², {:.3} m³, mean {}",
        t.outward_area_m2,
        t.outward_volume_m3,
        mm(t.mean_outward_m)
    );
}

//! `cutmap fit`: scans in, a design file out (`cutmap_core::fit`): a straight corridor of
//! a standard shape fitted from nothing, or the placement of a known design refined from
//! its `[placement]`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};

use cutmap_core::fit::{fit_placement, fit_section, FitOptions, Fitted, ShapeKind};
use cutmap_io::config::load_design;
use cutmap_io::manifest::{RunId, RunIdHasher};

use crate::args::FitArgs;

/// What `fit.json` holds besides the fit.
#[derive(serde::Serialize)]
struct FitJson<'a> {
    basis: &'static str,
    scans: Vec<String>,
    mode: &'static str,
    #[serde(flatten)]
    fit: &'a Fitted,
}

const BASIS: &str = "every point's residual is its δ from the design outline; Tukey-weighted least squares (inliers: |δ| below cutoff_m); σ from the weighted normal matrix and the inliers' scatter (lower bounds on a rough surface)";

/// Runs `cutmap fit`.
pub fn run(a: &FitArgs) -> Result<()> {
    if !(a.section_step.is_finite() && a.section_step > 0.0) {
        bail!(
            "--section-step {}: expected a length > 0, m",
            a.section_step
        );
    }
    let od = crate::outputs::begin(&a.out)?;
    for s in &a.scans {
        od.refuse_inside(s, "a scan")?;
    }
    let mut points = Vec::new();
    let mut id = RunIdHasher::new("fit");
    for s in &a.scans {
        let t = cutmap_io::read_points(s).with_context(|| format!("reading {}", s.display()))?;
        id.file("scan", s)?;
        points.extend(t.xyz);
    }
    let near = match &a.near {
        None => None,
        Some(t) => {
            let v: Vec<f64> = t
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .ok()
                .filter(|v: &Vec<f64>| v.len() == 2 && v.iter().all(|x| x.is_finite()))
                .with_context(|| format!("--near {t:?}: expected x,y (two numbers, m)"))?;
            id.part("near", t.as_bytes());
            Some([v[0], v[1]])
        }
    };
    let opts = FitOptions {
        section_step_m: a.section_step,
        near,
        azimuth_near_deg: a.azimuth_near.filter(|v| v.is_finite()),
        curved: a.curved,
        ..FitOptions::default()
    };
    id.part("curved", &[u8::from(a.curved)]);
    if let Some(v) = a.azimuth_near {
        if !v.is_finite() {
            bail!("--azimuth-near {v}: expected a finite angle, degrees");
        }
        id.part("azimuth_near", &v.to_bits().to_le_bytes());
    }
    let scans: Vec<String> = a.scans.iter().map(|p| p.display().to_string()).collect();
    let out = od.path().to_path_buf();
    let (fit, design_text, mode) = match (&a.shape, &a.design) {
        (Some(shape), None) => {
            let kind: ShapeKind = shape
                .parse()
                .map_err(|e: String| anyhow::anyhow!("--shape: {e}"))?;
            id.part("shape", kind.name().as_bytes());
            let f = fit_section(&points, kind, &opts).with_context(|| {
                format!("fitting a {} corridor to {}", kind.name(), scans.join(", "))
            })?;
            let name = a.name.clone().unwrap_or_else(|| {
                a.scans[0]
                    .file_stem()
                    .map(|s| format!("fitted-{}", s.to_string_lossy()))
                    .unwrap_or_else(|| "fitted".into())
            });
            let text = section_design(&f, kind, &name, &scans);
            (f, text, "section")
        }
        (None, Some(design)) if a.fit_placement => {
            od.refuse_inside(design, "the design file")?;
            id.file("design", design)?;
            let cfg = load_design(design)?;
            let start = cfg.placement.with_context(|| {
                format!(
                    "{}: --fit-placement starts from the design's [placement] (origin_m, azimuth_deg): give an approximate one",
                    design.display()
                )
            })?;
            if cfg.station_unit.is_some() {
                bail!(
                    "{}: the LandXML alignment places the roadway itself: nothing to fit",
                    design.display()
                );
            }
            let f = fit_placement(&points, &cfg.design, &start, &opts).with_context(|| {
                format!(
                    "fitting the placement of {} to {}",
                    design.display(),
                    scans.join(", ")
                )
            })?;
            let text = placement_design(design, &f)?;
            (f, text, "placement")
        }
        _ => bail!("give --shape SHAPE, or --design DESIGN.toml --fit-placement"),
    };
    id.part("section_step", &a.section_step.to_bits().to_le_bytes());
    let run_id = id.finish();
    cutmap_io::report::write_atomic(
        &out.join("design.toml"),
        format!("# run_id {run_id}\n{design_text}").as_bytes(),
    )?;
    cutmap_io::report::write_json_with_run_id(
        &out.join("fit.json"),
        &run_id,
        &FitJson {
            basis: BASIS,
            scans,
            mode,
            fit: &fit,
        },
    )?;
    write_windows_csv(&out.join("fit_sections.csv"), &fit, &run_id)?;
    print_fit(&fit);
    crate::outputs::commit(od, &run_id, "fit")?;
    outln!("wrote {}", a.out.display());
    Ok(())
}

fn print_fit(f: &Fitted) {
    let p = &f.placement;
    let s = &f.placement_sigma;
    outln!(
        "placement            origin [{:.4}, {:.4}, {:.4}] m (± {:.4} left, ± {:.4} up), azimuth {:.4}° ± {:.4}°, gradient {:.4}°{}",
        p.origin_m[0],
        p.origin_m[1],
        p.origin_m[2],
        s.left_m,
        s.up_m,
        p.azimuth_deg,
        s.azimuth_deg,
        p.gradient_deg,
        s.gradient_deg
            .map_or(" (the design's)".into(), |g| format!(" ± {g:.4}°"))
    );
    if let Some(k) = f.shape {
        let dims: Vec<String> = k
            .keys()
            .iter()
            .zip(f.dims_m.iter().zip(&f.dims_sigma_m))
            .map(|(key, (v, sd))| format!("{key} {v:.4} ± {sd:.4}"))
            .collect();
        outln!(
            "section              {}: {}; length {:.2} m{}",
            k.name(),
            dims.join(", "),
            f.length_m,
            f.radius_m.map_or(String::new(), |r| format!(
                ", radius {:.2} m ± {:.2} ({})",
                r.abs(),
                f.radius_sigma_m.unwrap_or(0.0),
                if r > 0.0 { "left" } else { "right" }
            ))
        );
    }
    outln!(
        "residuals            {} of {} points within {:.3} m, scatter {:.4} m, {} iterations",
        f.inliers,
        f.points,
        f.cutoff_m,
        f.scatter_m,
        f.iterations
    );
}

/// `text` for a comment line: control characters (a newline in a file name) shown as
/// `?`.
fn comment_safe(text: &str) -> String {
    text.chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect()
}

/// A design file for a fitted straight corridor.
fn section_design(f: &Fitted, kind: ShapeKind, name: &str, scans: &[String]) -> String {
    let p = &f.placement;
    let s = &f.placement_sigma;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Fitted by cutmap fit to {} ({} points, {} within {:.3} m of the outline, scatter {:.4} m).\n# Uncertainties are 1σ (lower bounds on a rough surface). The opening point is where\n# the scan's corridor begins along the axis.\nname = {}\n",
        comment_safe(&scans.join(", ")),
        f.points,
        f.inliers,
        f.cutoff_m,
        f.scatter_m,
        toml_edit::value(name)
    );
    let _ = writeln!(
        t,
        "[placement]\norigin_m = [{:.4}, {:.4}, {:.4}]   # ± {:.4} m left, ± {:.4} m up\nazimuth_deg = {:.5}   # ± {:.5}\n",
        p.origin_m[0], p.origin_m[1], p.origin_m[2], s.left_m, s.up_m, p.azimuth_deg, s.azimuth_deg
    );
    match f.radius_m {
        Some(r) => {
            let _ = writeln!(
                t,
                "[[alignment.element]]\nkind = \"curve\"\nlength_m = {:.3}\nradius_m = {:.3}   # ± {:.3}\nturn = \"{}\"\ngradient_deg = {:.5}   # ± {:.5}\n",
                f.length_m,
                r.abs(),
                f.radius_sigma_m.unwrap_or(0.0),
                if r > 0.0 { "left" } else { "right" },
                p.gradient_deg,
                s.gradient_deg.unwrap_or(0.0)
            );
        }
        None => {
            let _ = writeln!(
                t,
                "[[alignment.element]]\nkind = \"straight\"\nlength_m = {:.3}\ngradient_deg = {:.5}   # ± {:.5}\n",
                f.length_m,
                p.gradient_deg,
                s.gradient_deg.unwrap_or(0.0)
            );
        }
    }
    let _ = writeln!(t, "[section]\nshape = \"{}\"", kind.name());
    for (k, (v, sd)) in kind.keys().iter().zip(f.dims_m.iter().zip(&f.dims_sigma_m)) {
        let _ = writeln!(t, "{k} = {v:.4}   # ± {sd:.4}");
    }
    t.push_str("\n[tolerance]\nover_m = 0.10\nunder_m = 0.10\n\n[raster]\ncell_m = 0.10\n\n[detect]\nface = \"none\"\n");
    t
}

/// The design file given, with its `[placement]` set to the fitted one and relative
/// paths made absolute (the file is written elsewhere); its comments kept.
fn placement_design(design: &Path, f: &Fitted) -> Result<String> {
    let text =
        std::fs::read_to_string(design).with_context(|| format!("reading {}", design.display()))?;
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .with_context(|| format!("{}: not TOML", design.display()))?;
    let base = design.parent().unwrap_or(Path::new("."));
    for (table, key) in [
        ("section", "file"),
        ("section", "dxf"),
        ("alignment", "file"),
    ] {
        let rel = doc
            .get(table)
            .and_then(|t| t.get(key))
            .and_then(|v| v.as_str())
            .map(str::to_owned);
        if let Some(rel) = rel {
            if Path::new(&rel).is_relative() {
                let abs =
                    std::fs::canonicalize(base.join(&rel)).unwrap_or_else(|_| base.join(&rel));
                doc[table][key] = toml_edit::value(abs.display().to_string());
            }
        }
    }
    let p = &f.placement;
    let s = &f.placement_sigma;
    let mut origin = toml_edit::Array::new();
    for v in p.origin_m {
        origin.push((v * 1e4).round() / 1e4);
    }
    doc["placement"]["origin_m"] = toml_edit::value(origin);
    doc["placement"]["azimuth_deg"] = toml_edit::value((p.azimuth_deg * 1e5).round() / 1e5);
    let head = format!(
        "# [placement] fitted by cutmap fit --fit-placement: ± {:.4} m left, ± {:.4} m up, azimuth ± {:.5}°;\n# {} of {} points within {:.3} m of the outline, scatter {:.4} m. The rest is {}.\n",
        s.left_m,
        s.up_m,
        s.azimuth_deg,
        f.inliers,
        f.points,
        f.cutoff_m,
        f.scatter_m,
        comment_safe(&design.display().to_string())
    );
    Ok(format!("{head}{doc}"))
}

fn write_windows_csv(path: &Path, f: &Fitted, run_id: &RunId) -> Result<()> {
    let mut s =
        String::from("chainage_from_m,chainage_to_m,points,inliers,rms_m,median_m,run_id\n");
    let o = |v: f64| {
        if v.is_finite() {
            format!("{v:.4}")
        } else {
            String::new()
        }
    };
    for w in &f.windows {
        let _ = writeln!(
            s,
            "{:.3},{:.3},{},{},{},{},{run_id}",
            w.chainage_from_m,
            w.chainage_to_m,
            w.points,
            w.inliers,
            o(w.rms_m),
            o(w.median_m)
        );
    }
    cutmap_io::report::write_atomic(path, s.as_bytes())?;
    Ok(())
}

//! `report.html`: one self-contained HTML file an engineer opens in any browser — the
//! summary table, the per-section table and the pictures, inlined as base64 PNG data
//! URIs. No scripts, no external resources.
//!
//! [`page_from`] lays out the files of an output folder of `cutmap detect`, `plan` or
//! `demo` ([`FolderFiles`]: `report.json`, schema `docs/report.md`, and the pictures beside
//! it; for a demo folder, each sub-folder holding a `report.json` — `before/`,
//! `before_5cm/`, `after/` — is a part, with `summary.json` and the pictures of the folder
//! itself). This crate reads no files: the caller gathers them (the command line checks
//! each against the run's manifest).

use std::path::PathBuf;

use base64::Engine;
use serde_json::Value;

use cutmap_core::engine::{Extreme, Report};

use crate::{RenderError, Result};

/// A picture of the report.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Picture {
    /// Caption under the picture.
    pub caption: String,
    /// The PNG file's bytes.
    pub png: Vec<u8>,
}

/// One part of the report: a detection result (a `report.json`) with its pictures.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportPart {
    /// Heading of the part.
    pub heading: String,
    /// The `report.json`, if any.
    pub report: Option<Report>,
    /// The parsed `plan.json`, if any.
    pub plan: Option<Value>,
    /// Its pictures.
    pub pictures: Vec<Picture>,
}

/// The whole report page.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportPage {
    /// The page title.
    pub title: String,
    /// The demo's `summary.json`, if any.
    pub summary: Option<Value>,
    /// The parts.
    pub parts: Vec<ReportPart>,
}

/// The files of one folder of a report, as gathered by the caller.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PartFiles {
    /// `report.json`, read as the report it is.
    pub report: Option<Report>,
    /// `plan.json`, parsed.
    pub plan: Option<Value>,
    /// The pictures: file name (e.g. `section_4.00.png`) and PNG bytes, in any order.
    pub pictures: Vec<(String, Vec<u8>)>,
}

/// The files of an output folder, as gathered by the caller.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FolderFiles {
    /// The folder (for messages).
    pub dir: PathBuf,
    /// Its name, for the page title.
    pub name: String,
    /// The folder's own files.
    pub root: PartFiles,
    /// The demo's `summary.json`, parsed.
    pub summary: Option<Value>,
    /// Sub-folders holding a `report.json`, by name.
    pub subs: Vec<(String, PartFiles)>,
}

/// Caption and sort key of a picture file name.
fn caption_of(name: &str) -> (u8, f64, String) {
    let stem = name.trim_end_matches(".png");
    if let Some(s) = stem.strip_prefix("section_") {
        let ch: f64 = s.parse().unwrap_or(f64::MAX);
        return (
            0,
            ch,
            format!("Cross-section at chainage {s} m, looking in the driving direction"),
        );
    }
    match stem {
        "unrolled" => (
            1,
            0.0,
            "Unrolled deviation map (chainage × outline length)".into(),
        ),
        "view3d" => (2, 0.0, "3D view of the classified raster map".into()),
        "commands" => (
            3,
            0.0,
            "Cutting commands: θ1, θ2, d and cylinder strokes over time".into(),
        ),
        _ => (4, 0.0, stem.replace('_', " ")),
    }
}

/// Pictures in reading order: cross-sections by chainage, the unrolled map, the 3D view,
/// the commands, then any others by name.
pub fn pictures_of(files: Vec<(String, Vec<u8>)>) -> Vec<Picture> {
    let mut found: Vec<(u8, f64, String, String, Vec<u8>)> = files
        .into_iter()
        .map(|(name, png)| {
            let (k, ch, caption) = caption_of(&name);
            (k, ch, name, caption, png)
        })
        .collect();
    found.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
    found
        .into_iter()
        .map(|(_, _, _, caption, png)| Picture { caption, png })
        .collect()
}

fn heading_of(folder: &str) -> String {
    match folder {
        "before" => "Before compensation (10 cm cells)".into(),
        "before_5cm" => "Before compensation (5 cm cells)".into(),
        "after" => "After compensation (re-scan, 10 cm cells)".into(),
        other => other.to_string(),
    }
}

/// Lays out the files of an output folder of `cutmap detect`, `plan` or `demo` as a
/// report page. Refused if no part holds a `report.json`.
pub fn page_from(files: FolderFiles) -> Result<ReportPage> {
    let FolderFiles {
        dir,
        name,
        root,
        summary,
        mut subs,
    } = files;
    let mut parts = Vec::new();
    if root.report.is_some() {
        parts.push(ReportPart {
            heading: if root.plan.is_some() {
                "Detection and plan".into()
            } else {
                "Detection".into()
            },
            report: root.report,
            plan: root.plan,
            pictures: pictures_of(root.pictures),
        });
    } else {
        let rank = |n: &str| match n {
            "before" => 0,
            "before_5cm" => 1,
            "after" => 2,
            _ => 3,
        };
        subs.sort_by(|a, b| rank(&a.0).cmp(&rank(&b.0)).then(a.0.cmp(&b.0)));
        for (name, part) in subs {
            parts.push(ReportPart {
                heading: heading_of(&name),
                report: part.report,
                plan: part.plan,
                pictures: pictures_of(part.pictures),
            });
        }
        if !root.pictures.is_empty() {
            parts.push(ReportPart {
                heading: "Compensation".into(),
                report: None,
                plan: None,
                pictures: pictures_of(root.pictures),
            });
        }
    }
    if !parts.iter().any(|p| p.report.is_some()) {
        return Err(RenderError::Input {
            path: dir.join("report.json"),
            message: "no report.json here or in a sub-folder: give an output folder of cutmap detect, plan or demo".into(),
        });
    }
    Ok(ReportPage {
        title: format!("cutmap report — {name}"),
        summary,
        parts,
    })
}

/// Escapes text for HTML.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

fn get<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.').try_fold(v, |v, k| v.get(k))
}

fn num(v: &Value, path: &str, digits: usize) -> String {
    match get(v, path) {
        Some(Value::Number(n)) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
            (Some(u), _, _) if digits == 0 => u.to_string(),
            (_, Some(i), _) if digits == 0 => i.to_string(),
            (_, _, Some(f)) => format!("{f:.digits$}"),
            _ => n.to_string(),
        },
        Some(Value::String(s)) => escape(s),
        Some(Value::Null) | None => "—".into(),
        Some(other) => escape(&other.to_string()),
    }
}

fn pct(v: &Value, path: &str) -> String {
    match get(v, path).and_then(Value::as_f64) {
        Some(f) => format!("{:.1} %", 100.0 * f),
        None => "—".into(),
    }
}

fn row(out: &mut String, k: &str, v: String) {
    out.push_str(&format!("<tr><th>{}</th><td>{}</td></tr>\n", escape(k), v));
}

/// A float with `digits` decimals.
fn f(v: f64, digits: usize) -> String {
    format!("{v:.digits$}")
}

/// An optional float with `digits` decimals, "—" for none.
fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".into(), |v| f(v, digits))
}

/// A share as a percentage with one decimal.
fn share(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

fn summary_table(r: &Report) -> String {
    let mut t = String::from("<table class=\"kv\">\n");
    row(&mut t, "points read", r.points_in.to_string());
    row(&mut t, "points mapped", r.points_mapped.to_string());
    let rm = &r.removed;
    row(
        &mut t,
        "points removed",
        format!(
            "non-finite {}, range {}, machine body {}, its shadow {}, outside raster {}, isolated {}",
            rm.non_finite,
            rm.out_of_range,
            rm.body_mask,
            rm.body_shadow,
            rm.outside_raster,
            rm.isolated
        ),
    );
    let c = r.cell_size_m;
    row(
        &mut t,
        "cell size (m)",
        format!("{} × {} × {}", f(c.along, 3), f(c.across, 3), f(c.up, 3)),
    );
    row(&mut t, "occupied cells", r.occupied_cells.to_string());
    row(&mut t, "data reduction", share(r.data_reduction));
    let rule = serde_json::to_value(r.rule)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    row(&mut t, "class rule", escape(&rule));
    row(
        &mut t,
        "cells",
        format!(
            "<span class=\"under\">under {}</span>, <span class=\"over\">over {}</span>, within {}, not yet excavated {}",
            r.cells.under, r.cells.over, r.cells.within, r.cells.not_excavated
        ),
    );
    row(
        &mut t,
        "rule disagreements (cells)",
        r.rule_disagreements.to_string(),
    );
    let v = &r.volume_m3;
    row(
        &mut t,
        "under-excavation volume",
        format!(
            "{} m³ ({} m³/m; beyond tolerance {} m³)",
            f(v.under, 3),
            f(v.under_per_m, 3),
            f(v.under_beyond_tolerance, 3)
        ),
    );
    row(
        &mut t,
        "over-excavation volume",
        format!(
            "{} m³ ({} m³/m; beyond tolerance {} m³)",
            f(v.over, 3),
            f(v.over_per_m, 3),
            f(v.over_beyond_tolerance, 3)
        ),
    );
    row(
        &mut t,
        "observed share of the surface",
        share(v.observed_share),
    );
    row(&mut t, "evaluated length (m)", f(r.evaluated_length_m, 2));
    row(
        &mut t,
        "working face (chainage, m)",
        opt(r.face_chainage_m, 2),
    );
    row(&mut t, "scans", r.scans.len().to_string());
    t.push_str("</table>\n");
    t
}

fn sections_table(r: &Report) -> String {
    if r.sections.is_empty() {
        return "<p>No section windows.</p>\n".into();
    }
    // A design with its own stationing (LandXML) gets the file's stations beside the
    // chainages.
    let unit = r.station_unit_m.map(|u| match u {
        u if (u - 1.0).abs() < 1e-12 => "m".to_string(),
        u if (u - 0.3048).abs() < 1e-9 => "ft".to_string(),
        u if (u - 1200.0 / 3937.0).abs() < 1e-9 => "US ft".to_string(),
        u => format!("× {u} m"),
    });
    let mut t = String::from("<table class=\"grid\">\n<thead><tr><th>from (m)</th><th>to (m)</th>");
    if let Some(u) = &unit {
        t.push_str(&format!(
            "<th>station from ({0})</th><th>station to ({0})</th>",
            escape(u)
        ));
    }
    t.push_str(
        "<th>design area (m²)</th><th>as-built area (m²)</th><th>under area (m²)</th><th>over area (m²)</th><th>deviation (%)</th><th>max under (m)</th><th>at chainage, y, z (m)</th><th>max over (m)</th><th>at chainage, y, z (m)</th><th>cells under</th><th>cells over</th><th>cells within</th><th>coverage</th></tr></thead>\n<tbody>\n",
    );
    let at = |e: &Extreme| format!("{}, {}, {}", f(e.chainage_m, 2), f(e.y_m, 2), f(e.z_m, 2));
    let class = |n: u64, c: &str| {
        if n > 0 {
            format!(" class=\"{c}\"")
        } else {
            String::new()
        }
    };
    for s in &r.sections {
        t.push_str(&format!(
            "<tr><td>{}</td><td>{}</td>",
            f(s.chainage_from_m, 2),
            f(s.chainage_to_m, 2)
        ));
        if unit.is_some() {
            t.push_str(&format!(
                "<td>{}</td><td>{}</td>",
                opt(s.station_from, 3),
                opt(s.station_to, 3)
            ));
        }
        t.push_str(&format!(
            "<td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td{}>{}</td><td{}>{}</td><td>{}</td><td>{}</td></tr>\n",
            f(s.design_area_m2, 3),
            opt(s.as_built_area_m2, 3),
            f(s.under_area_m2, 3),
            f(s.over_area_m2, 3),
            opt(s.deviation_percent, 2),
            f(s.max_under.deviation_m, 3),
            at(&s.max_under),
            f(s.max_over.deviation_m, 3),
            at(&s.max_over),
            class(s.cells_under, "under"),
            s.cells_under,
            class(s.cells_over, "over"),
            s.cells_over,
            s.cells_within,
            if s.low_coverage {
                format!("{} (low)", share(s.coverage))
            } else {
                share(s.coverage)
            },
        ));
    }
    t.push_str("</tbody>\n</table>\n");
    t
}

fn plan_table(p: &Value) -> String {
    let len = |k: &str| match get(p, k) {
        Some(Value::Array(a)) => a.len().to_string(),
        _ => "—".into(),
    };
    let mut t = String::from("<table class=\"kv\">\n");
    row(&mut t, "regions", len("regions"));
    row(&mut t, "commands", len("commands"));
    row(&mut t, "unreachable targets", len("unreachable"));
    row(&mut t, "cutting time (s)", num(p, "total_time_s", 1));
    t.push_str("</table>\n");
    t
}

fn demo_summary(s: &Value) -> String {
    let mut t = String::from("<table class=\"kv\">\n");
    if let Some(Value::Array(scans)) = get(s, "paper_basis.scans") {
        for r in scans {
            row(
                &mut t,
                &format!("scan {}, paper basis", num(r, "index", 0)),
                format!(
                    "{} occupied 10 cm cells from {} points, data reduction {}",
                    num(r, "cells_10cm", 0),
                    num(r, "points", 0),
                    pct(r, "data_reduction")
                ),
            );
        }
    }
    row(
        &mut t,
        "paper",
        format!(
            "{} points per scan, {} cells at 10 cm, data reduction {}",
            num(s, "paper.points_per_scan", 0),
            num(s, "paper.cells_10cm", 0),
            pct(s, "paper.data_reduction")
        ),
    );
    row(
        &mut t,
        "points (all scans)",
        num(s, "superposed.points_total", 0),
    );
    for (k, label) in [
        ("superposed.cells_10cm", "superposed 10 cm map"),
        ("superposed.cells_5cm", "superposed 5 cm map"),
    ] {
        row(
            &mut t,
            label,
            format!(
                "{} occupied cells from {} points, data reduction {}",
                num(s, &format!("{k}.occupied"), 0),
                num(s, &format!("{k}.points_mapped"), 0),
                pct(s, &format!("{k}.data_reduction"))
            ),
        );
    }
    for (k, label) in [
        ("superposed.before", "map before compensation"),
        ("superposed.after", "map after compensation"),
    ] {
        row(
            &mut t,
            label,
            format!(
                "<span class=\"under\">under {}</span>, <span class=\"over\">over {}</span> cells; under {} m³, over {} m³",
                num(s, &format!("{k}.cells.under"), 0),
                num(s, &format!("{k}.cells.over"), 0),
                num(s, &format!("{k}.volume_m3_under"), 3),
                num(s, &format!("{k}.volume_m3_over"), 3)
            ),
        );
    }
    row(
        &mut t,
        "truth (twin's surface)",
        format!(
            "under {} → {} m², over {} → {} m²; deepest cut {} m beyond the outline, {} m beyond outline + t_pos",
            num(s, "truth.under_area_m2_before", 3),
            num(s, "truth.under_area_m2_after", 3),
            num(s, "truth.over_area_m2_before", 3),
            num(s, "truth.over_area_m2_after", 3),
            num(s, "truth.max_cut_beyond_outline_m", 3),
            num(s, "truth.max_cut_beyond_tolerance_m", 3)
        ),
    );
    row(&mut t, "commands", num(s, "compensation.commands", 0));
    row(
        &mut t,
        "time of the plans (s)",
        num(s, "compensation.cutting_time_s", 1),
    );
    row(
        &mut t,
        "planned minimum clearance (m)",
        num(s, "compensation.min_clearance_m", 3),
    );
    t.push_str("</table>\n");
    if let Some(Value::Array(rounds)) = get(s, "compensation.rounds") {
        if !rounds.is_empty() {
            t.push_str("<h3>Compensation rounds</h3>\n<table class=\"grid\">\n<thead><tr><th>round</th><th>stations at (m)</th><th>commands</th><th>unreachable</th><th>time (s)</th><th>under cells before</th><th>under cells after</th></tr></thead>\n<tbody>\n");
            for r in rounds {
                t.push_str(&format!(
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                    num(r, "round", 0),
                    stations_at(r),
                    num(r, "commands", 0),
                    num(r, "unreachable", 0),
                    num(r, "time_s", 1),
                    num(r, "under_before", 0),
                    num(r, "under_after", 0)
                ));
            }
            t.push_str("</tbody>\n</table>\n");
        }
    }
    t
}

/// A round's station chainages, m, in tramming order ("8.25, 9.50").
fn stations_at(round: &Value) -> String {
    match round.get("stations") {
        Some(Value::Array(st)) if !st.is_empty() => st
            .iter()
            .map(|s| num(s, "chainage_m", 2))
            .collect::<Vec<_>>()
            .join(", "),
        _ => "—".into(),
    }
}

/// The base64 data URI of PNG bytes.
pub fn png_data_uri(png: &[u8]) -> String {
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(png)
    )
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Arial,sans-serif;margin:24px;color:#222;max-width:1500px}\
h1{font-size:24px}h2{font-size:20px;border-bottom:2px solid #ccc;padding-bottom:4px;margin-top:36px}h3{font-size:16px}\
table{border-collapse:collapse;margin:8px 0 16px 0;font-size:13px}\
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}\
table.kv th{text-align:left;background:#f4f4f4}table.kv td{text-align:left}\
table.grid thead th{background:#eee;position:sticky;top:0}\
.under{color:#b2182b;font-weight:bold}.over{color:#2166ac;font-weight:bold}\
figure{margin:16px 0}figure.half{display:inline-block;width:49%;margin:8px 0.5%;vertical-align:top}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:13px;color:#555}\
.note{font-size:13px;color:#555}";

/// The page as one self-contained HTML document.
pub fn render_html(page: &ReportPage) -> String {
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    h.push_str("<link rel=\"icon\" href=\"data:,\">\n");
    h.push_str(&format!("<title>{}</title>\n", escape(&page.title)));
    h.push_str(&format!("<style>{STYLE}</style>\n</head>\n<body>\n"));
    h.push_str(&format!("<h1>{}</h1>\n", escape(&page.title)));
    h.push_str("<p class=\"note\">Signed deviation δ &gt; 0 beyond the design outline (into the rock, over-excavation), δ &lt; 0 inside the opening (under-excavation: rock still to cut). Lengths in m, areas in m², volumes in m³. Chainage: length along the designed centreline from the opening point.</p>\n");
    if let Some(s) = &page.summary {
        h.push_str("<h2>Summary of the run</h2>\n");
        h.push_str(&demo_summary(s));
    }
    for part in &page.parts {
        h.push_str(&format!("<h2>{}</h2>\n", escape(&part.heading)));
        if let Some(r) = &part.report {
            h.push_str("<h3>Summary</h3>\n");
            h.push_str(&summary_table(r));
        }
        if let Some(p) = &part.plan {
            h.push_str("<h3>Plan</h3>\n");
            h.push_str(&plan_table(p));
        }
        for pic in &part.pictures {
            let class = if pic.caption.starts_with("Cross-section") {
                " class=\"half\""
            } else {
                ""
            };
            h.push_str(&format!(
                "<figure{}><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>\n",
                class,
                png_data_uri(&pic.png),
                escape(&pic.caption),
                escape(&pic.caption)
            ));
        }
        if let Some(r) = &part.report {
            h.push_str("<h3>Per section window</h3>\n");
            h.push_str(&sections_table(r));
        }
    }
    h.push_str("</body>\n</html>\n");
    h
}

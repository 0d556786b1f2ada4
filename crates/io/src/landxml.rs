//! LandXML 1.2 alignments, as a mine's survey office keeps its designs: the plan
//! (`CoordGeom`: `Line`, `Curve`, clothoid `Spiral`), the vertical profile
//! (`Profile/ProfAlign`: `PVI`, `ParaCurve`, `CircCurve`), the station equations
//! (`StaEquation`) and the length unit (`Units`).
//!
//! **Coordinates.** LandXML writes a point as text `northing easting [elevation]` (a
//! `pntRef` names a `CgPoint` of the same form). They become mine coordinates
//! x = easting, y = northing (z up: right-handed); an elevation in a plan point is ignored
//! (heights come from the profile).
//!
//! **Stations.** The alignment's `staStart` is the station of its first point; the
//! *internal* station is `staStart` plus the horizontal distance along the plan. PVI
//! stations and `StaEquation@staInternal` are internal stations; a `StaEquation` restates
//! stations from there on as `staAhead` plus the distance (minus it when
//! `staIncrement="decreasing"`). The design's chainage stays the 3D length along the
//! centreline; [`cutmap_core::design::Alignment::file_station`] gives the station as the
//! file states it (in metres: divide by [`LandXmlAlignment::unit_m`] for the file's unit).
//!
//! **Placement.** The roadway frame's origin is the alignment's first point (at the
//! profile's height there), its X axis the initial tangent: [`LandXmlAlignment::origin_m`]
//! and [`LandXmlAlignment::azimuth`] place it in the mine frame.
//!
//! **Checks,** each naming the file, the element (tag, index in `CoordGeom` or
//! `ProfAlign`, its `name` and `staStart` if given) and its line: an element must end
//! where its own geometry takes it and agree with its stated `length` / `radius` (within
//! [`CLOSE_M`]); consecutive elements must meet (a gap of at most [`GAP_M`]) and be
//! tangent (a kink of at most [`KINK_RAD`]); a spiral must be a clothoid (other `spiType`s
//! are refused by name). Not well-formed XML is reported at the parser's line and column.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cutmap_core::design::{
    Alignment, PlanElement, Pvi, StationEquation, Stationing, VerticalCurve,
};
use roxmltree::{Document, Node};

/// Largest LandXML file read, bytes (an alignment is kilobytes; a file with surfaces can
/// be large, and is parsed whole).
pub const MAX_LANDXML_BYTES: u64 = 256 << 20;

/// Most a consecutive element may start away from where the previous one ends, m.
pub const GAP_M: f64 = 0.001;
/// Most a consecutive element's start direction may differ from the previous one's end
/// direction, rad (0.0057°: 0.1 mm per metre).
pub const KINK_RAD: f64 = 1e-4;
/// Most an element's stated end may differ from its own geometry, m; a stated `length`
/// or `radius` may also differ by [`CLOSE_REL`] of itself (exporters round radii and
/// coordinates separately: a 1387.185 m radius 1.3 mm off its points is seen in a real
/// file).
pub const CLOSE_M: f64 = 0.001;
/// Relative part of the tolerance on a stated `length` or `radius` (10 ppm).
pub const CLOSE_REL: f64 = 1e-5;

/// A LandXML file could not be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LandXmlError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<crate::IoError>,
    },
    /// The file is not well-formed XML.
    #[error("{path}:{line}:{column}: not well-formed XML: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: u32,
        /// 1-based column.
        column: u32,
        /// The parser's message.
        message: String,
    },
    /// The content is not a usable alignment.
    #[error("{path}:{line}: {element}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 1-based line of the element.
        line: u32,
        /// The element: tag, index, name and start station.
        element: String,
        /// What is wrong.
        message: String,
    },
}

/// An alignment read from a LandXML file.
#[derive(Clone, Debug)]
pub struct LandXmlAlignment {
    /// The alignment's `name`.
    pub name: String,
    /// The geometry from the opening point, in the roadway frame (metres).
    pub alignment: Alignment,
    /// The opening point in mine coordinates (x easting, y northing, z height), m.
    pub origin_m: [f64; 3],
    /// Direction of the roadway's X axis in the mine frame, from mine X (east) towards
    /// mine Y (north), rad.
    pub azimuth: f64,
    /// Metres per unit of the file (1 for metres, 0.3048 for feet, 1200/3937 for US
    /// survey feet).
    pub unit_m: f64,
    /// The file's linear unit as written (`meter`, `USSurveyFoot`, …).
    pub unit: String,
    /// The profile's name, if the file has one (`None`: no profile, the design is level).
    pub profile: Option<String>,
}

/// One plan element as read, in metres and mine coordinates.
struct Plan {
    label: String,
    line: u32,
    start: [f64; 2],
    end: [f64; 2],
    dir0: f64,
    dir1: f64,
    element: PlanElement,
}

struct Ctx<'a> {
    path: &'a Path,
    doc: &'a Document<'a>,
    unit: f64,
}

impl Ctx<'_> {
    fn line(&self, n: Node) -> u32 {
        self.doc.text_pos_at(n.range().start).row
    }
    fn err(&self, n: Node, element: &str, message: impl Into<String>) -> LandXmlError {
        self.err_at(self.line(n), element, message)
    }
    fn err_at(&self, line: u32, element: &str, message: impl Into<String>) -> LandXmlError {
        LandXmlError::Invalid {
            path: self.path.to_path_buf(),
            line,
            element: element.to_string(),
            message: message.into(),
        }
    }
    fn number(&self, n: Node, label: &str, attr: &str) -> Result<Option<f64>, LandXmlError> {
        match n.attribute(attr) {
            None => Ok(None),
            Some(v) => match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(self.err(n, label, format!("{attr}=\"{v}\" is not a number"))),
            },
        }
    }
    /// A point child (`Start`, `End`, `Center`, `PI`) as mine [easting, northing], m.
    fn point(&self, n: Node, label: &str, tag: &str) -> Result<Option<[f64; 2]>, LandXmlError> {
        let Some(p) = child(n, tag) else {
            return Ok(None);
        };
        let text = match (
            p.text().map(str::trim).filter(|t| !t.is_empty()),
            p.attribute("pntRef"),
        ) {
            (Some(t), _) => t.to_string(),
            (None, Some(r)) => {
                let cg = self.doc.descendants().find(|c| {
                    c.is_element()
                        && c.tag_name().name() == "CgPoint"
                        && c.attribute("name") == Some(r)
                });
                match cg.and_then(|c| c.text()) {
                    Some(t) => t.trim().to_string(),
                    None => {
                        return Err(self.err(
                            p,
                            label,
                            format!("<{tag} pntRef=\"{r}\">: no CgPoint of that name"),
                        ))
                    }
                }
            }
            (None, None) => return Err(self.err(p, label, format!("<{tag}> has no coordinates"))),
        };
        let v: Vec<f64> = text
            .split_whitespace()
            .map(|w| w.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| {
                self.err(
                    p,
                    label,
                    format!("<{tag}>{text}</{tag}>: expected \"northing easting\" numbers"),
                )
            })?;
        if v.len() < 2 || v.iter().any(|x| !x.is_finite()) {
            return Err(self.err(
                p,
                label,
                format!("<{tag}>{text}</{tag}>: expected \"northing easting\" numbers"),
            ));
        }
        Ok(Some([v[1] * self.unit, v[0] * self.unit]))
    }
    fn need_point(&self, n: Node, label: &str, tag: &str) -> Result<[f64; 2], LandXmlError> {
        self.point(n, label, tag)?
            .ok_or_else(|| self.err(n, label, format!("has no <{tag}>")))
    }
}

fn child<'a, 'i>(n: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

fn label(n: Node, index: usize) -> String {
    let mut s = format!("{}[{index}]", n.tag_name().name());
    let mut extra = Vec::new();
    if let Some(v) = n.attribute("name") {
        extra.push(format!("name \"{v}\""));
    }
    if let Some(v) = n.attribute("staStart") {
        extra.push(format!("staStart {v}"));
    }
    if !extra.is_empty() {
        let _ = write!(s, " ({})", extra.join(", "));
    }
    s
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}
fn angle(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[1] - from[1]).atan2(to[0] - from[0])
}
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

/// Radius attribute: a number, or `INF` (a straight end of a spiral).
fn radius(ctx: &Ctx, n: Node, label: &str, attr: &str) -> Result<Option<f64>, LandXmlError> {
    let Some(v) = n.attribute(attr) else {
        return Err(ctx.err(
            n,
            label,
            format!("has no {attr} (a radius in file units, or INF)"),
        ));
    };
    let t = v.trim();
    if t.eq_ignore_ascii_case("inf") || t.eq_ignore_ascii_case("infinity") {
        return Ok(None);
    }
    match t.parse::<f64>() {
        Ok(r) if r.is_infinite() && r > 0.0 => Ok(None),
        Ok(r) if r.is_finite() && r > 0.0 => Ok(Some(r * ctx.unit)),
        _ => Err(ctx.err(
            n,
            label,
            format!("{attr}=\"{v}\": expected a radius > 0 or INF"),
        )),
    }
}

fn rot(ctx: &Ctx, n: Node, label: &str) -> Result<f64, LandXmlError> {
    match n.attribute("rot") {
        Some("ccw") => Ok(1.0),
        Some("cw") => Ok(-1.0),
        Some(o) => Err(ctx.err(n, label, format!("rot=\"{o}\": expected \"cw\" or \"ccw\""))),
        None => Err(ctx.err(n, label, "has no rot (\"cw\" or \"ccw\")")),
    }
}

/// The shortest radius a roadway alignment may turn on, m (as a TOML curve's).
const MIN_RADIUS_M: f64 = 5.0;

fn check_length(ctx: &Ctx, n: Node, label: &str, geometric: f64) -> Result<(), LandXmlError> {
    if let Some(l) = ctx.number(n, label, "length")? {
        let l = l * ctx.unit;
        if (l - geometric).abs() > CLOSE_M + CLOSE_REL * l.abs() {
            return Err(ctx.err(
                n,
                label,
                format!(
                    "length {:.4} m disagrees with its geometry ({geometric:.4} m from its points): more than {CLOSE_M} m + {CLOSE_REL} of it",
                    l
                ),
            ));
        }
    }
    Ok(())
}

fn read_line(ctx: &Ctx, n: Node, label: String) -> Result<Plan, LandXmlError> {
    let start = ctx.need_point(n, &label, "Start")?;
    let end = ctx.need_point(n, &label, "End")?;
    let l = dist(start, end);
    check_length(ctx, n, &label, l)?;
    let dir = angle(start, end);
    Ok(Plan {
        line: ctx.line(n),
        label,
        start,
        end,
        dir0: dir,
        dir1: dir,
        element: PlanElement {
            length_m: l,
            curvature_start: 0.0,
            curvature_end: 0.0,
        },
    })
}

fn read_curve(ctx: &Ctx, n: Node, label: String) -> Result<Plan, LandXmlError> {
    let start = ctx.need_point(n, &label, "Start")?;
    let end = ctx.need_point(n, &label, "End")?;
    let centre = ctx.need_point(n, &label, "Center")?;
    let sign = rot(ctx, n, &label)?;
    let r = dist(start, centre);
    let r_end = dist(end, centre);
    if (r - r_end).abs() > CLOSE_M {
        return Err(ctx.err(
            n,
            &label,
            format!("does not close: Start is {r:.4} m from Center but End {r_end:.4} m (more than {CLOSE_M} m apart)"),
        ));
    }
    if let Some(ra) = ctx.number(n, &label, "radius")? {
        if (ra * ctx.unit - r).abs() > CLOSE_M + CLOSE_REL * r {
            return Err(ctx.err(
                n,
                &label,
                format!(
                    "radius {:.4} m disagrees with Start–Center ({r:.4} m)",
                    ra * ctx.unit
                ),
            ));
        }
    }
    if r < MIN_RADIUS_M {
        return Err(ctx.err(
            n,
            &label,
            format!("radius {r:.3} m: a roadway curve needs at least {MIN_RADIUS_M} m"),
        ));
    }
    let (a0, a1) = (angle(centre, start), angle(centre, end));
    let sweep = (sign * (a1 - a0)).rem_euclid(std::f64::consts::TAU);
    let l = r * sweep;
    if l <= 0.0 {
        return Err(ctx.err(n, &label, "has no length (Start and End coincide)"));
    }
    check_length(ctx, n, &label, l)?;
    let half_pi = std::f64::consts::FRAC_PI_2;
    Ok(Plan {
        line: ctx.line(n),
        label,
        start,
        end,
        dir0: a0 + sign * half_pi,
        dir1: a1 + sign * half_pi,
        element: PlanElement {
            length_m: l,
            curvature_start: sign / r,
            curvature_end: sign / r,
        },
    })
}

fn read_spiral(ctx: &Ctx, n: Node, label: String) -> Result<Plan, LandXmlError> {
    match n.attribute("spiType") {
        None | Some("clothoid") => {}
        Some(other) => {
            return Err(ctx.err(
                n,
                &label,
                format!("spiral type \"{other}\" is not supported: only clothoid spirals are"),
            ))
        }
    }
    let start = ctx.need_point(n, &label, "Start")?;
    let end = ctx.need_point(n, &label, "End")?;
    let sign = rot(ctx, n, &label)?;
    let l = ctx
        .number(n, &label, "length")?
        .ok_or_else(|| ctx.err(n, &label, "has no length"))?
        * ctx.unit;
    if l <= 0.0 {
        return Err(ctx.err(n, &label, format!("length {l} m: must be > 0")));
    }
    let (r0, r1) = (
        radius(ctx, n, &label, "radiusStart")?,
        radius(ctx, n, &label, "radiusEnd")?,
    );
    if r0.is_none() && r1.is_none() {
        return Err(ctx.err(
            n,
            &label,
            "radiusStart and radiusEnd are both INF: that is a line",
        ));
    }
    for r in [r0, r1].into_iter().flatten() {
        if r < MIN_RADIUS_M {
            return Err(ctx.err(
                n,
                &label,
                format!("radius {r:.3} m: a roadway curve needs at least {MIN_RADIUS_M} m"),
            ));
        }
    }
    let k = |r: Option<f64>| r.map_or(0.0, |r| sign / r);
    let element = PlanElement {
        length_m: l,
        curvature_start: k(r0),
        curvature_end: k(r1),
    };
    let (local, turn) = element.end_local();
    let chord = local[0].hypot(local[1]);
    let chord_file = dist(start, end);
    if (chord - chord_file).abs() > CLOSE_M {
        return Err(ctx.err(
            n,
            &label,
            format!(
                "does not close: a clothoid of length {l:.4} m from radius {} to {} ends {chord:.4} m from its start, the file's End is {chord_file:.4} m away (more than {CLOSE_M} m)",
                r0.map_or("INF".to_string(), |r| format!("{r:.4} m")),
                r1.map_or("INF".to_string(), |r| format!("{r:.4} m")),
            ),
        ));
    }
    let dir0 = angle(start, end) - local[1].atan2(local[0]);
    let dir1 = dir0 + turn;
    if let Some(pi) = ctx.point(n, &label, "PI")? {
        for (what, a, b, d) in [("start", start, pi, dir0), ("end", pi, end, dir1)] {
            if dist(a, b) > 100.0 * CLOSE_M && wrap(angle(a, b) - d).abs() > KINK_RAD {
                return Err(ctx.err(
                    n,
                    &label,
                    format!(
                        "PI is off the clothoid's {what} tangent by {:.4}° (at most {:.4}°)",
                        wrap(angle(a, b) - d).abs().to_degrees(),
                        KINK_RAD.to_degrees()
                    ),
                ));
            }
        }
    }
    Ok(Plan {
        line: ctx.line(n),
        label,
        start,
        end,
        dir0,
        dir1,
        element,
    })
}

/// Reads alignment `name` (or the only one) from a LandXML file; `profile` picks a
/// `ProfAlign` by name when the file has several.
pub fn read_landxml_alignment(
    path: &Path,
    name: Option<&str>,
    profile: Option<&str>,
) -> Result<LandXmlAlignment, LandXmlError> {
    let bytes =
        crate::guard::read_all(path, MAX_LANDXML_BYTES).map_err(|e| LandXmlError::Read {
            path: path.into(),
            source: Box::new(e),
        })?;
    let text = String::from_utf8(bytes).map_err(|e| LandXmlError::Syntax {
        path: path.into(),
        line: 0,
        column: 0,
        message: format!("not UTF-8 text: {e}"),
    })?;
    parse_landxml_alignment(path, &text, name, profile)
}

/// [`read_landxml_alignment`] on text already read (`path` names it in errors).
pub fn parse_landxml_alignment(
    path: &Path,
    text: &str,
    name: Option<&str>,
    profile: Option<&str>,
) -> Result<LandXmlAlignment, LandXmlError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let doc = Document::parse(text).map_err(|e| LandXmlError::Syntax {
        path: path.into(),
        line: e.pos().row,
        column: e.pos().col,
        message: e.to_string(),
    })?;
    let root = doc.root_element();
    let mut ctx = Ctx {
        path,
        doc: &doc,
        unit: 1.0,
    };
    if root.tag_name().name() != "LandXML" {
        return Err(ctx.err(
            root,
            root.tag_name().name(),
            "the root element is not <LandXML>",
        ));
    }
    // Units.
    let units = child(root, "Units").ok_or_else(|| {
        ctx.err(
            root,
            "LandXML",
            "has no <Units>: the length unit is unknown",
        )
    })?;
    let system = units
        .children()
        .find(|c| c.is_element() && matches!(c.tag_name().name(), "Metric" | "Imperial"))
        .ok_or_else(|| ctx.err(units, "Units", "has no <Metric> or <Imperial>"))?;
    let unit_name = system.attribute("linearUnit").unwrap_or("").to_string();
    let unit = match unit_name.as_str() {
        "meter" => 1.0,
        "millimeter" => 0.001,
        "centimeter" => 0.01,
        "kilometer" => 1000.0,
        "foot" => 0.3048,
        "USSurveyFoot" => 1200.0 / 3937.0,
        other => {
            return Err(ctx.err(
                system,
                system.tag_name().name(),
                format!("linearUnit=\"{other}\" is not supported: meter, millimeter, centimeter, kilometer, foot or USSurveyFoot"),
            ))
        }
    };
    ctx.unit = unit;
    // The alignment.
    let all: Vec<Node> = root
        .descendants()
        .filter(|n| n.is_element() && n.tag_name().name() == "Alignment")
        .collect();
    let names: Vec<&str> = all
        .iter()
        .map(|n| n.attribute("name").unwrap_or(""))
        .collect();
    let al = match name {
        Some(want) => all
            .iter()
            .find(|n| n.attribute("name") == Some(want))
            .copied()
            .ok_or_else(|| {
                ctx.err(
                    root,
                    "Alignments",
                    format!(
                        "no alignment named \"{want}\" (the file has: {})",
                        quoted(&names)
                    ),
                )
            })?,
        None if all.len() == 1 => all[0],
        None => {
            return Err(ctx.err(
                root,
                "Alignments",
                format!(
                    "{} alignments ({}): name the one to use with alignment.name",
                    all.len(),
                    quoted(&names)
                ),
            ))
        }
    };
    let al_label = label(al, all.iter().position(|n| *n == al).unwrap_or(0));
    let sta_start = ctx.number(al, &al_label, "staStart")?.unwrap_or(0.0) * unit;
    let geom =
        child(al, "CoordGeom").ok_or_else(|| ctx.err(al, &al_label, "has no <CoordGeom>"))?;
    // Plan elements.
    let mut plans: Vec<Plan> = Vec::new();
    let mut prev: Option<(usize, [f64; 2], f64)> = None; // (plan index, end, end direction)
    for (i, n) in geom.children().filter(|c| c.is_element()).enumerate() {
        let lab = label(n, i);
        let p = match n.tag_name().name() {
            "Line" => read_line(&ctx, n, lab)?,
            "Curve" => read_curve(&ctx, n, lab)?,
            "Spiral" => read_spiral(&ctx, n, lab)?,
            "Feature" => continue,
            other => {
                return Err(ctx.err(
                    n,
                    &lab,
                    format!("<{other}> is not supported in CoordGeom: Line, Curve and Spiral are"),
                ))
            }
        };
        if let Some((j, end, dir)) = prev {
            let gap = dist(end, p.start);
            if gap > GAP_M {
                return Err(ctx.err(
                    n,
                    &p.label,
                    format!(
                        "starts {gap:.4} m from where {} (line {}) ends: a gap (at most {GAP_M} m)",
                        plans[j].label, plans[j].line
                    ),
                ));
            }
            let short = p.element.length_m < GAP_M && p.element.curvature_start == 0.0;
            let kink = wrap(p.dir0 - dir);
            if !short && kink.abs() > KINK_RAD {
                return Err(ctx.err(
                    n,
                    &p.label,
                    format!(
                        "starts at {:.4}° to the tangent where {} (line {}) ends: a kink (at most {:.4}°)",
                        kink.to_degrees(),
                        plans[j].label,
                        plans[j].line,
                        KINK_RAD.to_degrees()
                    ),
                ));
            }
        }
        // A line shorter than the gap allowed (an exporter's zero-length tangent) has no
        // direction of its own: keep the previous element's.
        if p.element.length_m < GAP_M && p.element.curvature_start == 0.0 {
            if let Some(pr) = prev.as_mut() {
                pr.1 = p.end;
                continue;
            }
        }
        prev = Some((plans.len(), p.end, p.dir1));
        plans.push(p);
    }
    let Some(first) = plans.first() else {
        return Err(ctx.err(geom, "CoordGeom", "has no Line, Curve or Spiral"));
    };
    let (origin_xy, azimuth) = (first.start, first.dir0);
    // Profile.
    let (pvis, pvi_at, profile_name, z0) = read_profile(&ctx, al, &al_label, profile, sta_start)?;
    let h_total: f64 = plans.iter().map(|p| p.element.length_m).sum();
    let pvis = pvis.unwrap_or_else(|| {
        vec![
            Pvi {
                h_m: 0.0,
                z_m: 0.0,
                curve: None,
            },
            Pvi {
                h_m: h_total,
                z_m: 0.0,
                curve: None,
            },
        ]
    });
    // Station equations.
    let mut equations: Vec<StationEquation> = Vec::new();
    let mut stationing = Stationing {
        start: sta_start,
        equations: Vec::new(),
        unit_m: Some(unit),
    };
    for (i, n) in al
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "StaEquation")
        .enumerate()
    {
        let lab = label(n, i);
        let ahead = ctx
            .number(n, &lab, "staAhead")?
            .ok_or_else(|| ctx.err(n, &lab, "has no staAhead"))?
            * unit;
        let back = ctx.number(n, &lab, "staBack")?.map(|v| v * unit);
        let internal = match (ctx.number(n, &lab, "staInternal")?.map(|v| v * unit), back) {
            (Some(i), _) => i,
            (None, Some(b)) => match stationing.internal(b).as_slice() {
                [one] => *one,
                _ => {
                    return Err(ctx.err(
                        n,
                        &lab,
                        "has no staInternal and its staBack is not a unique station",
                    ))
                }
            },
            (None, None) => return Err(ctx.err(n, &lab, "has neither staInternal nor staBack")),
        };
        if let Some(b) = back {
            let stated = stationing.stated(internal);
            if (stated - b).abs() > CLOSE_M {
                return Err(ctx.err(
                    n,
                    &lab,
                    format!(
                        "staBack {:.4} disagrees with the station there ({:.4}, file units)",
                        b / unit,
                        stated / unit
                    ),
                ));
            }
        }
        let rel = internal - sta_start;
        if !(-CLOSE_M..=h_total + CLOSE_M).contains(&rel) {
            return Err(ctx.err(
                n,
                &lab,
                format!(
                    "staInternal {:.4} lies outside the alignment (stations {:.4} to {:.4}, file units)",
                    internal / unit,
                    sta_start / unit,
                    (sta_start + h_total) / unit
                ),
            ));
        }
        if equations.last().is_some_and(|e| e.internal >= internal) {
            return Err(ctx.err(
                n,
                &lab,
                "station equations must be in increasing staInternal",
            ));
        }
        let decreasing = match n.attribute("staIncrement") {
            None | Some("increasing") => false,
            Some("decreasing") => true,
            Some(o) => {
                return Err(ctx.err(
                    n,
                    &lab,
                    format!("staIncrement=\"{o}\": expected \"increasing\" or \"decreasing\""),
                ))
            }
        };
        equations.push(StationEquation {
            internal,
            ahead,
            decreasing,
        });
        stationing.equations = equations.clone();
    }
    let plan: Vec<PlanElement> = plans.iter().map(|p| p.element).collect();
    let alignment =
        Alignment::from_geometry("alignment", &plan, &pvis, stationing).map_err(|e| {
            // Name the file's element behind the core's field (`alignment.plan[3]: …`).
            let msg = e.to_string();
            let (field, text) = msg.split_once(": ").unwrap_or(("", msg.as_str()));
            let index = |key: &str| {
                field
                    .strip_prefix(key)
                    .and_then(|v| v.split(']').next())
                    .and_then(|v| v.parse::<usize>().ok())
            };
            let at = match index("alignment.plan[").and_then(|i| plans.get(i)) {
                Some(p) => Some((p.line, p.label.clone())),
                None => index("alignment.profile[")
                    .and_then(|i| pvi_at.get(i))
                    .cloned(),
            };
            match at {
                Some((line, lab)) => ctx.err_at(line, &lab, text.to_string()),
                None => ctx.err(al, &al_label, text.to_string()),
            }
        })?;
    Ok(LandXmlAlignment {
        name: al.attribute("name").unwrap_or("").to_string(),
        alignment,
        origin_m: [origin_xy[0], origin_xy[1], z0],
        azimuth,
        unit_m: unit,
        unit: unit_name,
        profile: profile_name,
    })
}

fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ")
}

type ProfileRead = (Option<Vec<Pvi>>, Vec<(u32, String)>, Option<String>, f64);

/// The profile's PVIs (horizontal distances from the opening point) with each one's line
/// and label, its name, and the height at the opening point.
fn read_profile(
    ctx: &Ctx,
    al: Node,
    al_label: &str,
    want: Option<&str>,
    sta_start: f64,
) -> Result<ProfileRead, LandXmlError> {
    let profs: Vec<Node> = al
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "Profile")
        .flat_map(|p| {
            p.children()
                .filter(|c| c.is_element() && c.tag_name().name() == "ProfAlign")
        })
        .collect();
    let names: Vec<&str> = profs
        .iter()
        .map(|n| n.attribute("name").unwrap_or(""))
        .collect();
    let pa = match want {
        Some(w) => Some(
            profs
                .iter()
                .find(|n| n.attribute("name") == Some(w))
                .copied()
                .ok_or_else(|| {
                    ctx.err(
                        al,
                        al_label,
                        format!(
                            "no ProfAlign named \"{w}\" (the alignment has: {})",
                            quoted(&names)
                        ),
                    )
                })?,
        ),
        None if profs.len() <= 1 => profs.first().copied(),
        None => {
            return Err(ctx.err(
                al,
                al_label,
                format!(
                    "{} profiles ({}): name the one to use with alignment.profile",
                    profs.len(),
                    quoted(&names)
                ),
            ))
        }
    };
    let Some(pa) = pa else {
        return Ok((None, Vec::new(), None, 0.0));
    };
    let mut pvis = Vec::new();
    for (i, n) in pa.children().filter(|c| c.is_element()).enumerate() {
        let tag = n.tag_name().name();
        let lab = label(n, i);
        let curve = match tag {
            "PVI" => None,
            "ParaCurve" => Some(VerticalCurve::Parabola {
                length_m: ctx
                    .number(n, &lab, "length")?
                    .ok_or_else(|| ctx.err(n, &lab, "has no length"))?
                    * ctx.unit,
            }),
            "CircCurve" => Some(VerticalCurve::Circle {
                radius_m: ctx
                    .number(n, &lab, "radius")?
                    .ok_or_else(|| ctx.err(n, &lab, "has no radius"))?
                    * ctx.unit,
            }),
            "Feature" => continue,
            other => {
                return Err(ctx.err(
                    n,
                    &lab,
                    format!(
                        "<{other}> is not supported in ProfAlign: PVI, ParaCurve and CircCurve are"
                    ),
                ))
            }
        };
        let text = n.text().unwrap_or("").trim();
        let v: Vec<f64> = text
            .split_whitespace()
            .filter_map(|w| w.parse().ok())
            .collect();
        if v.len() != 2
            || text.split_whitespace().count() != 2
            || v.iter().any(|x: &f64| !x.is_finite())
        {
            return Err(ctx.err(
                n,
                &lab,
                format!("<{tag}>{text}</{tag}>: expected \"station elevation\""),
            ));
        }
        pvis.push((
            n,
            lab,
            Pvi {
                h_m: v[0] * ctx.unit - sta_start,
                z_m: v[1] * ctx.unit,
                curve,
            },
        ));
    }
    let list: Vec<Pvi> = pvis.iter().map(|p| p.2).collect();
    let at = pvis.iter().map(|p| (ctx.line(p.0), p.1.clone())).collect();
    // The opening point's height: on a vertical curve if one spans h = 0.
    let z0 = cutmap_core::design::profile_height_at(&list, 0.0).unwrap_or(match list.as_slice() {
        [a, b, ..] => a.z_m + (b.z_m - a.z_m) / (b.h_m - a.h_m) * (0.0 - a.h_m),
        _ => 0.0,
    });
    Ok((Some(list), at, pa.attribute("name").map(str::to_string), z0))
}

//! The configuration files a user writes: the design (`design.toml`), the machine
//! (`machine.toml`) and the scan list. Units are in the key names (`_m`, `_deg`):
//! metres and degrees in files, radians in code.
//!
//! Every error names the file, the line when it can be found, the field, what was found
//! and what was expected: `design.toml:14: section.width_m = -5: must be a finite number
//! > 0 m`. Field-by-field documentation with examples: `docs/design-file.md`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use cutmap_core::classes::ClassRule;
use cutmap_core::design::{
    place_profile, Alignment, Design, ElementSpec, Outline, Section, Shape, Tolerance,
};
use cutmap_core::engine::MapConfig;
use cutmap_core::filter::{BodyBox, FaceRule};
use cutmap_core::frames::{Body, Lidar, Mine, Roadway, RotationConvention, Transform};
use cutmap_core::kinematics::KinematicsConfig;
use cutmap_core::raster::CellSize;
use cutmap_core::CoreError;

/// A configuration file could not be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML or has unknown / mistyped keys.
    #[error("{path}:{line}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line (0 if unknown).
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{path}:{line}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 1-based line of the field (0 if the field was not written in the file).
        line: usize,
        /// The dotted field name.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The file is not a regular file or is larger than a configuration file may be.
    #[error(transparent)]
    Input(Box<crate::IoError>),
    /// A file named by this one could not be read.
    #[error("{path}:{line}: {field}: {source}")]
    Referenced {
        /// The configuration file.
        path: PathBuf,
        /// 1-based line of the field (0 if unknown).
        line: usize,
        /// The field naming the other file.
        field: String,
        /// Why it failed.
        #[source]
        source: Box<crate::IoError>,
    },
}

/// Largest design or machine file read, bytes (a hand-written TOML file is kilobytes; an
/// inline custom outline of 10^5 vertices about 3 MB).
pub const MAX_TOML_BYTES: u64 = 16 << 20;
/// Largest scan list read, bytes (about a million lines).
pub const MAX_SCAN_LIST_BYTES: u64 = 64 << 20;

fn read(path: &Path, max: u64) -> Result<String, ConfigError> {
    let bytes = crate::guard::read_all(path, max).map_err(|e| match e {
        crate::IoError::Io { source, .. } => ConfigError::Read {
            path: path.into(),
            source,
        },
        other => ConfigError::Input(Box::new(other)),
    })?;
    String::from_utf8(bytes).map_err(|e| ConfigError::Syntax {
        path: path.into(),
        line: 0,
        message: format!("not UTF-8 text: {e}"),
    })
}

fn parse<T: for<'de> Deserialize<'de>>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| line_at(text, s.start)).unwrap_or(0);
        // The parser may quote a value: keep a long one from filling the terminal.
        let message = e.message().trim();
        let message = if message.chars().count() > 300 {
            let cut: String = message.chars().take(300).collect();
            format!("{cut}… (message cut)")
        } else {
            message.to_string()
        };
        ConfigError::Syntax {
            path: path.into(),
            line,
            message,
        }
    })
}

/// A TOML settings file read and typed, with where each key is written: for files of
/// other crates (the live service's `live.toml`) with the same size limit, syntax errors
/// (`file:line: message`) and field errors ([`TomlFile::invalid`]) as the design file.
pub struct TomlFile<T> {
    /// The typed content.
    pub value: T,
    /// The file.
    pub path: PathBuf,
    lines: HashMap<String, usize>,
}

impl<T: for<'de> Deserialize<'de>> TomlFile<T> {
    /// Reads and parses `path` (at most [`MAX_TOML_BYTES`]).
    pub fn load(path: &Path) -> Result<TomlFile<T>, ConfigError> {
        let text = read(path, MAX_TOML_BYTES)?;
        let value = parse(path, &text)?;
        Ok(TomlFile {
            value,
            path: path.to_path_buf(),
            lines: key_lines(&text),
        })
    }
}

impl<T> TomlFile<T> {
    /// An error about `field` (dotted, e.g. `ros.pose_type`) at the line it is written on
    /// (its table's line if the key is absent).
    pub fn invalid(&self, field: &str, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.clone(),
            line: line_of(&self.lines, field),
            field: field.to_string(),
            message: message.into(),
        }
    }
}

/// Where each dotted key of a TOML file is written (1-based lines). Arrays of tables get
/// an index: the second `[[alignment.element]]`'s `length_m` is
/// `alignment.element[1].length_m`.
///
/// From the spans of the `toml` crate's own parse (`toml::de::DeTable`), so inline tables,
/// dotted keys and multi-line arrays are placed as the parser sees them; a validation error
/// found after deserialising still points at its line. Empty if the text does not parse
/// (the deserialiser then reports the syntax error with its own span).
pub fn key_lines(text: &str) -> HashMap<String, usize> {
    let mut lines = HashMap::new();
    if let Ok(doc) = toml::de::DeTable::parse(text) {
        walk_keys(text, "", doc.get_ref(), &mut lines);
    }
    lines
}

fn line_at(text: &str, byte: usize) -> usize {
    text.as_bytes()[..byte.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn walk_keys(
    text: &str,
    prefix: &str,
    table: &toml::de::DeTable<'_>,
    out: &mut HashMap<String, usize>,
) {
    for (k, v) in table.iter() {
        let name = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        out.insert(name.clone(), line_at(text, k.span().start));
        match v.get_ref() {
            toml::de::DeValue::Table(t) => walk_keys(text, &name, t, out),
            toml::de::DeValue::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    if let toml::de::DeValue::Table(t) = e.get_ref() {
                        let n = format!("{name}[{i}]");
                        out.insert(n.clone(), line_at(text, e.span().start));
                        walk_keys(text, &n, t, out);
                    }
                }
            }
            _ => {}
        }
    }
}

/// The line for a field name from a core error (`raster.cell_m[0] (along)` → the line of
/// `raster.cell_m`); falls back to the field's table, then 0.
fn line_of(lines: &HashMap<String, usize>, field: &str) -> usize {
    let mut f = field.split(' ').next().unwrap_or(field).to_string();
    loop {
        if let Some(l) = lines.get(&f) {
            return *l;
        }
        if f.ends_with(']') {
            if let Some(i) = f.rfind('[') {
                f.truncate(i);
                continue;
            }
        }
        match f.rfind('.') {
            Some(i) => f.truncate(i),
            None => return 0,
        }
    }
}

fn core_error(path: &Path, lines: &HashMap<String, usize>, e: CoreError) -> ConfigError {
    let field = match &e {
        CoreError::InvalidValue { field, .. }
        | CoreError::OutlineNotClosed { field, .. }
        | CoreError::OutlineSelfIntersecting { field, .. }
        | CoreError::OutlineTooSmall { field, .. }
        | CoreError::Alignment { field, .. }
        | CoreError::RasterTooLarge { field, .. } => field.clone(),
        _ => String::new(),
    };
    ConfigError::Invalid {
        path: path.into(),
        line: line_of(lines, &field),
        field,
        message: e.to_string(),
    }
}

fn invalid(
    path: &Path,
    lines: &HashMap<String, usize>,
    field: &str,
    message: String,
) -> ConfigError {
    ConfigError::Invalid {
        path: path.into(),
        line: line_of(lines, field),
        field: field.into(),
        message: if message.starts_with("= ") {
            format!("{field} {message}")
        } else {
            format!("{field}: {message}")
        },
    }
}

// ---------------------------------------------------------------- design file

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignFile {
    name: Option<String>,
    alignment: AlignmentFile,
    section: SectionFile,
    #[serde(default)]
    tolerance: ToleranceFile,
    #[serde(default)]
    raster: RasterFile,
    #[serde(default)]
    detect: DetectFile,
    placement: Option<PlacementFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlacementFile {
    origin_m: [f64; 3],
    azimuth_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AlignmentFile {
    #[serde(default)]
    element: Vec<ElementFile>,
    /// A LandXML 1.2 file holding the alignment, relative to the design file.
    file: Option<PathBuf>,
    /// The alignment's `name` in that file (needed when it has several).
    name: Option<String>,
    /// The `ProfAlign`'s name (needed when the alignment has several profiles).
    profile: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
enum ElementKind {
    Straight,
    Curve,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
enum Turn {
    Left,
    Right,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ElementFile {
    kind: ElementKind,
    length_m: f64,
    #[serde(default)]
    gradient_deg: f64,
    radius_m: Option<f64>,
    turn: Option<Turn>,
    azimuth_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
enum ShapeName {
    Rectangle,
    Trapezoid,
    SemicircularArch,
    SegmentalArch,
    ThreeCentredArch,
    Circle,
    Custom,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SectionFile {
    shape: ShapeName,
    width_m: Option<f64>,
    height_m: Option<f64>,
    bottom_width_m: Option<f64>,
    top_width_m: Option<f64>,
    wall_height_m: Option<f64>,
    rise_m: Option<f64>,
    shoulder_radius_m: Option<f64>,
    diameter_m: Option<f64>,
    /// Custom: a file of `y z` rows, relative to the design file.
    file: Option<PathBuf>,
    /// Custom: inline vertices `[y, z]` or `[y, z, bulge]`.
    vertices: Option<Vec<Vec<f64>>>,
    /// Custom: a DXF drawing holding the outline, relative to the design file.
    dxf: Option<PathBuf>,
    /// Custom, with `dxf`: the layer holding the outline (case-insensitive).
    layer: Option<String>,
    /// Custom, with `dxf`: the drawing's unit, overriding its `$INSUNITS`.
    dxf_units: Option<String>,
    /// Custom: sort the file's points by angle about their centroid.
    #[serde(default)]
    sort_by_angle: bool,
    /// Custom: centre on y = 0 and put the lowest point at z = 0.
    #[serde(default)]
    place: bool,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ToleranceFile {
    over_m: Option<f64>,
    under_m: Option<f64>,
    floor_over_m: Option<f64>,
    floor_under_m: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RasterFile {
    /// A number (cube edge, m) or `[along_m, across_m, up_m]`; read by [`cell_size`] so a
    /// wrong shape gets a message in the file's own terms.
    cell_m: Option<toml::Value>,
    margin_m: Option<f64>,
}

/// `raster.cell_m` as a cube edge or three edges, m.
fn cell_edges(
    path: &Path,
    lines: &HashMap<String, usize>,
    v: &toml::Value,
) -> Result<[f64; 3], ConfigError> {
    let number = |v: &toml::Value| match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    };
    let found = match v {
        toml::Value::Array(a) => {
            let nums: Vec<f64> = a.iter().filter_map(number).collect();
            if a.len() == 3 && nums.len() == 3 {
                return Ok([nums[0], nums[1], nums[2]]);
            }
            if nums.len() == a.len() {
                format!("an array of {} numbers", a.len())
            } else {
                format!("an array of {} values, not all numbers", a.len())
            }
        }
        other => match number(other) {
            Some(e) => return Ok([e, e, e]),
            None => format!("a {}", other.type_str()),
        },
    };
    Err(invalid(
        path,
        lines,
        "raster.cell_m",
        format!("expected a number (cube edge, m) or [along_m, across_m, up_m], found {found}"),
    ))
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct DetectFile {
    min_hits: Option<u32>,
    face: Option<String>,
    face_chainage_m: Option<f64>,
    face_setback_m: Option<f64>,
    face_coverage: Option<f64>,
    body_shadow: Option<bool>,
    section_step_m: Option<f64>,
    min_coverage: Option<f64>,
    rule: Option<ClassRule>,
}

/// The raster margin a design may ask for, m (what the raster accepts).
const MARGIN_M: (f64, f64) = (0.0, 20.0);

/// The lidar range limits a machine file may give, m (what the detector accepts).
const MIN_RANGE_M: (f64, f64) = (0.0, 1.0e4);
const MAX_RANGE_M: f64 = 1.0e5;

/// A design file, loaded and validated.
#[derive(Clone, Debug)]
pub struct DesignConfig {
    /// The design's name (`name = …`), or the file stem.
    pub name: String,
    /// The roadway design.
    pub design: Design,
    /// Cell edges (`[raster] cell_m`, default 0.10 m as in the paper).
    pub cell: CellSize,
    /// Map settings (`[raster] margin_m` and `[detect]`), defaults otherwise.
    pub detect: MapConfig,
    /// Where the roadway frame lies in the mine survey frame (`[placement]`): the
    /// opening point and the azimuth of the roadway's X axis (from mine X towards mine Y).
    pub placement: Option<Transform<Mine, Roadway>>,
    /// For an alignment from a LandXML file: the unit its stations are stated in and
    /// metres per unit (`Alignment::file_station` gives metres).
    pub station_unit: Option<(String, f64)>,
}

/// Loads and validates a design file.
pub fn load_design(path: &Path) -> Result<DesignConfig, ConfigError> {
    let text = read(path, MAX_TOML_BYTES)?;
    let raw: DesignFile = parse(path, &text)?;
    let lines = key_lines(&text);
    let ce = |e| core_error(path, &lines, e);
    let al = &raw.alignment;
    let landxml = match (&al.file, al.element.is_empty()) {
        (Some(_), false) => {
            return Err(invalid(
                path,
                &lines,
                "alignment.file",
                "give either file (a LandXML alignment) or [[alignment.element]], not both".into(),
            ))
        }
        (Some(f), true) => {
            let full = path.parent().unwrap_or(Path::new(".")).join(f);
            let x = crate::landxml::read_landxml_alignment(
                &full,
                al.name.as_deref(),
                al.profile.as_deref(),
            )
            .map_err(|e| invalid(path, &lines, "alignment.file", e.to_string()))?;
            Some(x)
        }
        (None, _) => {
            if al.name.is_some() || al.profile.is_some() {
                return Err(invalid(
                    path,
                    &lines,
                    if al.name.is_some() {
                        "alignment.name"
                    } else {
                        "alignment.profile"
                    },
                    "names an alignment in a LandXML file: give the file with alignment.file"
                        .into(),
                ));
            }
            None
        }
    };
    let alignment = if let Some(x) = &landxml {
        x.alignment.clone()
    } else {
        let mut specs = Vec::new();
        for (i, e) in raw.alignment.element.iter().enumerate() {
            let f = format!("alignment.element[{i}]");
            let radius = match e.kind {
                ElementKind::Straight => {
                    if e.radius_m.is_some() || e.turn.is_some() {
                        return Err(invalid(
                            path,
                            &lines,
                            &format!("{f}.radius_m"),
                            "a straight has no radius_m or turn".into(),
                        ));
                    }
                    None
                }
                ElementKind::Curve => {
                    let r = e.radius_m.ok_or_else(|| {
                        invalid(
                            path,
                            &lines,
                            &f,
                            "a curve needs radius_m (m, > 0) and turn = \"left\" or \"right\""
                                .into(),
                        )
                    })?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(invalid(
                            path,
                            &lines,
                            &format!("{f}.radius_m"),
                            format!(
                                "{}: must be > 0 m (give the direction with turn)",
                                crate::num(r)
                            ),
                        ));
                    }
                    match e.turn {
                        Some(Turn::Left) => Some(r),
                        Some(Turn::Right) => Some(-r),
                        None => {
                            return Err(invalid(
                                path,
                                &lines,
                                &format!("{f}.turn"),
                                "missing: expected \"left\" or \"right\"".into(),
                            ))
                        }
                    }
                }
            };
            if !(e.gradient_deg.is_finite() && e.gradient_deg.abs() <= 35.0) {
                return Err(invalid(
                    path,
                    &lines,
                    &format!("{f}.gradient_deg"),
                    format!(
                        "= {}: must be within ±35° (degrees)",
                        crate::num(e.gradient_deg)
                    ),
                ));
            }
            specs.push(ElementSpec {
                length_m: e.length_m,
                radius_m: radius,
                gradient: e.gradient_deg.to_radians(),
                azimuth: e.azimuth_deg.map(f64::to_radians),
            });
        }
        // Core names the field in radians' terms for gradients; the file has degrees.
        Alignment::new("alignment.element", &specs).map_err(ce)?
    };
    let section = load_section(path, &lines, &raw.section)?;
    let t = &raw.tolerance;
    let d = Tolerance::default();
    let tolerance = Tolerance {
        over_m: t.over_m.unwrap_or(d.over_m),
        under_m: t.under_m.unwrap_or(d.under_m),
        floor_over_m: t.floor_over_m.or(t.over_m).unwrap_or(d.floor_over_m),
        floor_under_m: t.floor_under_m.or(t.under_m).unwrap_or(d.floor_under_m),
    };
    let design = Design::new(alignment, section, tolerance).map_err(ce)?;
    let cell = match &raw.raster.cell_m {
        None => CellSize::cube(0.10),
        Some(v) => {
            let e = cell_edges(path, &lines, v)?;
            CellSize::new(e[0], e[1], e[2])
        }
    }
    .map_err(ce)?;
    let mut detect = MapConfig::default();
    if let Some(m) = raw.raster.margin_m {
        // The raster checks this only when it is built, far from the file: check here so
        // the message names the line.
        let (lo, hi) = MARGIN_M;
        if !(m.is_finite() && (lo..=hi).contains(&m)) {
            return Err(invalid(
                path,
                &lines,
                "raster.margin_m",
                format!("= {}: expected between {lo} and {hi} m", crate::num(m)),
            ));
        }
        detect.margin_m = m;
    }
    let df = &raw.detect;
    if let Some(v) = df.min_hits {
        detect.min_hits = v;
    }
    detect.filter.face = match (df.face.as_deref(), df.face_chainage_m) {
        (_, Some(s)) => FaceRule::Given(s),
        (None | Some("auto"), None) => FaceRule::Auto,
        (Some("none"), None) => FaceRule::None,
        (Some(other), None) => {
            return Err(invalid(
                path,
                &lines,
                "detect.face",
                format!("\"{other}\": expected \"auto\" or \"none\" (or give face_chainage_m)"),
            ))
        }
    };
    if let Some(v) = df.face_setback_m {
        detect.filter.face_setback_m = v;
    }
    if let Some(v) = df.face_coverage {
        detect.filter.face_coverage = v;
    }
    if let Some(v) = df.body_shadow {
        detect.filter.body_shadow = v;
    }
    if let Some(v) = df.min_coverage {
        detect.min_coverage = v;
    }
    if let Some(v) = df.section_step_m {
        detect.section_step_m = v;
    }
    if let Some(v) = df.rule {
        detect.rule = v;
    }
    detect.validate().map_err(ce)?;
    // Last, so that every file refused before for another field keeps its message.
    design
        .alignment
        .check_clearance(
            if landxml.is_some() {
                "alignment.file"
            } else {
                "alignment.element"
            },
            design.section.outline().half_diagonal(),
            detect.margin_m,
        )
        .map_err(ce)?;
    let name = raw.name.unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    let placement = match (&raw.placement, &landxml) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                path,
                &lines,
                "placement.origin_m",
                "the LandXML alignment places the roadway (its first point, its initial tangent): leave [placement] out".into(),
            ))
        }
        (None, Some(x)) => Some(
            Transform::<Roadway, Mine>::assume_pose(
                RotationConvention::YawPitchRoll,
                [x.azimuth, 0.0, 0.0],
                x.origin_m,
            )
            .inverse(),
        ),
        (None, None) => None,
        (Some(p), None) => {
            if !(p.origin_m.iter().all(|v| v.is_finite()) && p.azimuth_deg.is_finite()) {
                return Err(invalid(
                    path,
                    &lines,
                    "placement.origin_m",
                    "origin_m and azimuth_deg must be finite (m, degrees)".into(),
                ));
            }
            // Roadway → mine: rotate by the azimuth about Z, then shift to the origin.
            let to_mine = Transform::<Roadway, Mine>::assume_pose(
                RotationConvention::YawPitchRoll,
                [p.azimuth_deg.to_radians(), 0.0, 0.0],
                p.origin_m,
            );
            Some(to_mine.inverse())
        }
    };
    let station_unit = landxml.as_ref().map(|x| (x.unit.clone(), x.unit_m));
    Ok(DesignConfig {
        name,
        design,
        cell,
        detect,
        placement,
        station_unit,
    })
}

fn load_section(
    path: &Path,
    lines: &HashMap<String, usize>,
    s: &SectionFile,
) -> Result<Section, ConfigError> {
    let need = |v: Option<f64>, name: &str| {
        v.ok_or_else(|| {
            invalid(
                path,
                lines,
                &format!("section.{name}"),
                "missing: this shape needs it (m)".into(),
            )
        })
    };
    let shape = match s.shape {
        ShapeName::Rectangle => Shape::Rectangle {
            width: need(s.width_m, "width_m")?,
            height: need(s.height_m, "height_m")?,
        },
        ShapeName::Trapezoid => Shape::Trapezoid {
            bottom_width: need(s.bottom_width_m, "bottom_width_m")?,
            top_width: need(s.top_width_m, "top_width_m")?,
            height: need(s.height_m, "height_m")?,
        },
        ShapeName::SemicircularArch => Shape::SemicircularArch {
            width: need(s.width_m, "width_m")?,
            wall_height: need(s.wall_height_m, "wall_height_m")?,
        },
        ShapeName::SegmentalArch => Shape::SegmentalArch {
            width: need(s.width_m, "width_m")?,
            wall_height: need(s.wall_height_m, "wall_height_m")?,
            rise: need(s.rise_m, "rise_m")?,
        },
        ShapeName::ThreeCentredArch => Shape::ThreeCentredArch {
            width: need(s.width_m, "width_m")?,
            wall_height: need(s.wall_height_m, "wall_height_m")?,
            rise: need(s.rise_m, "rise_m")?,
            shoulder_radius: need(s.shoulder_radius_m, "shoulder_radius_m")?,
        },
        ShapeName::Circle => Shape::Circle {
            diameter: need(s.diameter_m, "diameter_m")?,
        },
        ShapeName::Custom => return load_custom(path, lines, s),
    };
    let section = Section::new("section", shape).map_err(|e| core_error(path, lines, e))?;
    check_plausible(path, lines, &section)?;
    Ok(section)
}

fn load_custom(
    path: &Path,
    lines: &HashMap<String, usize>,
    s: &SectionFile,
) -> Result<Section, ConfigError> {
    if s.dxf.is_none() {
        for (key, set) in [
            ("layer", s.layer.is_some()),
            ("dxf_units", s.dxf_units.is_some()),
        ] {
            if set {
                return Err(invalid(
                    path,
                    lines,
                    &format!("section.{key}"),
                    "only used with dxf = \"…\"".into(),
                ));
            }
        }
    }
    let (vertices, source): (Vec<([f64; 2], f64)>, String) =
        match (&s.file, &s.vertices, &s.dxf) {
            (None, None, Some(f)) => return load_dxf(path, lines, s, f),
            (Some(f), None, None) => {
                let full = path.parent().unwrap_or(Path::new(".")).join(f);
                let pts = crate::read_yz_profile(&full).map_err(|e| ConfigError::Referenced {
                    path: path.into(),
                    line: line_of(lines, "section.file"),
                    field: "section.file".into(),
                    source: Box::new(e),
                })?;
                let (pts, _) = if s.place || s.sort_by_angle {
                    place_profile(&pts, s.sort_by_angle)
                } else {
                    (pts, [0.0, 0.0])
                };
                (
                    pts.into_iter().map(|p| (p, 0.0)).collect(),
                    f.display().to_string(),
                )
            }
            (None, Some(v), None) => {
                let mut out = Vec::new();
                for (i, row) in v.iter().enumerate() {
                    match row.as_slice() {
                        [y, z] => out.push(([*y, *z], 0.0)),
                        [y, z, b] => out.push(([*y, *z], *b)),
                        _ => {
                            return Err(invalid(
                                path,
                                lines,
                                "section.vertices",
                                format!(
                            "vertex {i} has {} numbers: expected [y_m, z_m] or [y_m, z_m, bulge]",
                            row.len()
                        ),
                            ))
                        }
                    }
                }
                (out, "inline vertices".into())
            }
            _ => return Err(invalid(
                path,
                lines,
                "section.shape",
                "custom needs exactly one of file = \"…\", vertices = [[y, z], …] or dxf = \"…\""
                    .into(),
            )),
        };
    let outline = Outline::from_bulged("section.vertices", &vertices)
        .map_err(|e| core_error(path, lines, e))?;
    let section = Section::custom(source, outline);
    check_plausible(path, lines, &section)?;
    Ok(section)
}

/// `[section] shape = "custom", dxf = "…"`: the one closed outline on `layer` (or in the
/// whole drawing when no layer is named), in the drawing's units or `dxf_units`.
fn load_dxf(
    path: &Path,
    lines: &HashMap<String, usize>,
    s: &SectionFile,
    f: &Path,
) -> Result<Section, ConfigError> {
    if s.sort_by_angle {
        return Err(invalid(
            path,
            lines,
            "section.sort_by_angle",
            "not used with dxf = \"…\" (a drawing's curves are joined end to end)".into(),
        ));
    }
    let units = match &s.dxf_units {
        None => None,
        Some(u) => Some(crate::DxfUnit::from_name(u).ok_or_else(|| {
            invalid(
                path,
                lines,
                "section.dxf_units",
                format!(
                    "= {u:?}: expected \"mm\", \"cm\", \"dm\", \"m\", \"in\", \"ft\" or \"yd\""
                ),
            )
        })?),
    };
    if s.layer.as_deref().is_some_and(|l| l.trim().is_empty()) {
        return Err(invalid(
            path,
            lines,
            "section.layer",
            "is empty: name the layer holding the outline, or leave the key out".into(),
        ));
    }
    let full = path.parent().unwrap_or(Path::new(".")).join(f);
    let request = crate::DxfRequest {
        layer: s.layer.as_deref(),
        units,
    };
    let profile =
        crate::read_dxf_profile(&full, &request).map_err(|e| ConfigError::Referenced {
            path: path.into(),
            line: line_of(lines, "section.dxf"),
            field: "section.dxf".into(),
            source: Box::new(e),
        })?;
    let outline = if s.place {
        let b = profile.extent();
        let shift = [-(b[0] + b[2]) / 2.0, -b[1]];
        let moved: Vec<([f64; 2], f64)> = profile
            .vertices
            .iter()
            .map(|&(p, bulge)| ([p[0] + shift[0], p[1] + shift[1]], bulge))
            .collect();
        Outline::from_bulged("section.dxf", &moved)
    } else {
        Outline::from_bulged("section.dxf", &profile.vertices)
    }
    .map_err(|e| core_error(path, lines, e))?;
    let source = format!(
        "{} layer {:?} ({})",
        f.display(),
        profile.layer,
        profile.entities
    );
    let section = Section::custom(source, outline);
    if profile.unit_source == crate::UnitSource::AssumedMetres
        && !(0.5..=50.0).contains(&section.width())
    {
        return Err(invalid(
            path,
            lines,
            "section.dxf",
            format!(
                "the drawing has no units ($INSUNITS), so it was taken as metres, and its outline \
                 is {} m wide: a roadway is 0.5 to 50 m (set dxf_units = \"mm\" or the unit it \
                 is drawn in)",
                crate::num(section.width())
            ),
        ));
    }
    check_plausible(path, lines, &section)?;
    Ok(section)
}

/// A roadway is metres to tens of metres across: anything else is a unit mistake.
fn check_plausible(
    path: &Path,
    lines: &HashMap<String, usize>,
    s: &Section,
) -> Result<(), ConfigError> {
    for (what, v) in [("width", s.width()), ("height", s.height())] {
        if !(0.5..=50.0).contains(&v) {
            let v = if (1e-3..1e6).contains(&v) {
                format!("{v:.3}")
            } else {
                crate::num(v)
            };
            return Err(invalid(path, lines, "section", format!("the section is {v} m in {what}: a roadway is 0.5 to 50 m (are the units metres?)")));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- machine file

#[derive(Deserialize)]
struct MachineFile {
    name: Option<String>,
    lidar: LidarFile,
    #[serde(default)]
    navigation: NavigationFile,
    tramming: Option<TrammingFile>,
    #[serde(default)]
    body_mask: Vec<BoxFile>,
    boom: Option<toml::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TrammingFile {
    speed_m_per_s: Option<f64>,
    lateral_offsets_m: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LidarFile {
    rotation: RotationConvention,
    angles_deg: [f64; 3],
    position_m: [f64; 3],
    min_range_m: Option<f64>,
    max_range_m: Option<f64>,
    resolution_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NavigationFile {
    rotation: RotationConvention,
    position_sigma_m: Option<f64>,
    angle_sigma_deg: Option<f64>,
    k_sigma: Option<f64>,
}

impl Default for NavigationFile {
    fn default() -> Self {
        NavigationFile {
            rotation: RotationConvention::YawPitchRoll,
            position_sigma_m: None,
            angle_sigma_deg: None,
            k_sigma: None,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxFile {
    name: String,
    min_m: [f64; 3],
    max_m: [f64; 3],
}

/// The cutting boom of a machine file: geometry, joint limits, cylinders.
#[derive(Clone, Debug)]
pub struct MachineKinematics {
    /// Boom geometry, m.
    pub geometry: cutmap_core::kinematics::BoomGeometry,
    /// Joint limits.
    pub limits: cutmap_core::kinematics::JointLimits,
    /// The hydraulic cylinders.
    pub cylinders: cutmap_core::kinematics::Cylinders,
    /// `[boom] body_radius_m`: the boom arm's radius, m, if given.
    pub body_radius_m: Option<f64>,
}

/// A machine file, loaded and validated.
#[derive(Clone, Debug)]
pub struct MachineConfig {
    /// The machine's name.
    pub name: String,
    /// The lidar mounting R1, T1 (SPEC eq. 2).
    pub mount: Transform<Lidar, Body>,
    /// How the scan list's pose angles compose (`[navigation] rotation`).
    pub pose_rotation: RotationConvention,
    /// Range limits of the lidar, m.
    pub range_m: (Option<f64>, Option<f64>),
    /// `[lidar] resolution_deg`: the lidar's finest angular step, degrees, if given; the
    /// bin of free-space clearing's range image.
    pub resolution_deg: Option<f64>,
    /// The machine's own body, in the body frame.
    pub body_mask: Vec<BodyBox>,
    /// Boom geometry, joint limits and cylinders, if the file has `[boom]` and
    /// `[cylinders.*]`.
    pub kinematics: Option<MachineKinematics>,
    /// How well the positioning system knows the pose (`[navigation] position_sigma_m`,
    /// `angle_sigma_deg`, optional `k_sigma`, default 3), if stated.
    pub pose_uncertainty: Option<cutmap_core::plan::PoseUncertainty>,
    /// `[tramming] speed_m_per_s`: the crawler speed, m/s, if given.
    pub tram_speed_m_per_s: Option<f64>,
    /// `[tramming] lateral_offsets_m`: where across the roadway the machine may stand
    /// at a station, m from the centre line (positive left), if given.
    pub lateral_offsets_m: Option<Vec<f64>>,
    /// The file this came from.
    pub path: PathBuf,
    /// Line of `[tramming] speed_m_per_s` (of `[tramming]` without it; the file's last
    /// line without either), for errors about the crawler speed.
    pub tram_speed_line: usize,
}

impl MachineConfig {
    /// The planner's machine model, if the file has a boom: geometry, limits, cylinders,
    /// the boom radius (default: as thick as the head) and the crawler speed.
    pub fn machine_model(&self) -> Option<cutmap_core::plan::MachineModel> {
        self.kinematics.as_ref().map(|k| {
            let mut m = cutmap_core::plan::MachineModel::new(k.geometry, k.limits, k.cylinders);
            if let Some(r) = k.body_radius_m {
                m.boom_radius_m = r;
            }
            m.tram_speed_m_per_s = self.tram_speed_m_per_s;
            m
        })
    }

    /// The map settings for scans of this machine: `base` (the design file's, with any
    /// command-line overrides) with the lidar's range limits (unless `keep_min_range` /
    /// `keep_max_range`: given on the command line) and the machine's body mask. Every
    /// command that maps this machine's scans (`detect --scan-list`, `live`) uses it.
    pub fn map_config(
        &self,
        base: &MapConfig,
        keep_min_range: bool,
        keep_max_range: bool,
    ) -> MapConfig {
        let mut c = base.clone();
        if let (Some(v), false) = (self.range_m.0, keep_min_range) {
            c.filter.min_range_m = v;
        }
        if let (Some(v), false) = (self.range_m.1, keep_max_range) {
            c.filter.max_range_m = v;
        }
        if let Some(v) = self.resolution_deg {
            // A bin finer than the lidar's step only leaves bins empty, and costs
            // memory that clearing reads at random (20 MB at the default 0.25°).
            c.filter.clear_bin_deg = v;
        }
        c.filter.body_mask = self.body_mask.clone();
        c
    }

    /// The crawler speed, m/s, for `purpose` (e.g. "--stations auto times the tramming
    /// between stations"), or an error naming the file and line where it belongs.
    pub fn require_tram_speed(&self, purpose: &str) -> Result<f64, ConfigError> {
        self.tram_speed_m_per_s.ok_or_else(|| ConfigError::Invalid {
            path: self.path.clone(),
            line: self.tram_speed_line,
            field: "tramming.speed_m_per_s".into(),
            message: format!(
                "tramming.speed_m_per_s: missing; {purpose} at the machine's crawler speed: add `[tramming]` with `speed_m_per_s = …` (m/s, > 0)"
            ),
        })
    }
}

/// Loads and validates a machine file.
pub fn load_machine(path: &Path) -> Result<MachineConfig, ConfigError> {
    let text = read(path, MAX_TOML_BYTES)?;
    let raw: MachineFile = parse(path, &text)?;
    let lines = key_lines(&text);
    for (i, a) in raw.lidar.angles_deg.iter().enumerate() {
        if !(a.is_finite() && a.abs() <= 360.0) {
            return Err(invalid(
                path,
                &lines,
                "lidar.angles_deg",
                format!("angle {i} = {}: must be within ±360°", crate::num(*a)),
            ));
        }
    }
    for (i, p) in raw.lidar.position_m.iter().enumerate() {
        if !(p.is_finite() && p.abs() <= 50.0) {
            return Err(invalid(
                path,
                &lines,
                "lidar.position_m",
                format!(
                    "coordinate {i} = {}: must be within ±50 m of the body origin",
                    crate::num(*p)
                ),
            ));
        }
    }
    // Range limits: checked here, with the machine file's line and field names (the
    // detector would find them only when the scans are mapped, as `detect.…` settings).
    let (lo, hi) = MIN_RANGE_M;
    if let Some(v) = raw.lidar.min_range_m {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(invalid(
                path,
                &lines,
                "lidar.min_range_m",
                format!("= {}: expected between {lo} and {hi} m", crate::num(v)),
            ));
        }
    }
    if let Some(v) = raw.lidar.max_range_m {
        let lo = raw.lidar.min_range_m.unwrap_or(0.0);
        if !(v.is_finite() && v > 0.0 && (lo..=MAX_RANGE_M).contains(&v)) {
            return Err(invalid(
                path,
                &lines,
                "lidar.max_range_m",
                format!(
                    "= {}: expected more than 0 m, at least min_range_m ({} m) and at most {MAX_RANGE_M} m",
                    crate::num(v),
                    crate::num(lo)
                ),
            ));
        }
    }
    if let Some(v) = raw.lidar.resolution_deg {
        let (lo, hi) = cutmap_core::filter::CLEAR_BIN_DEG;
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(invalid(
                path,
                &lines,
                "lidar.resolution_deg",
                format!(
                    "= {}: expected the lidar's finest angular step, between {lo} and {hi} degrees",
                    crate::num(v)
                ),
            ));
        }
    }
    let mut body_mask = Vec::new();
    for (i, b) in raw.body_mask.iter().enumerate() {
        for a in 0..3 {
            if !(b.min_m[a].is_finite()
                && b.max_m[a].is_finite()
                && b.min_m[a] <= b.max_m[a]
                && b.max_m[a].abs() <= 50.0
                && b.min_m[a].abs() <= 50.0)
            {
                return Err(invalid(path, &lines, &format!("body_mask[{i}].max_m"), format!("axis {a}: min {} … max {}: expected finite metres with min <= max, within ±50 m", crate::num(b.min_m[a]), crate::num(b.max_m[a]))));
            }
        }
        body_mask.push(BodyBox {
            name: b.name.clone(),
            min: b.min_m,
            max: b.max_m,
        });
    }
    let angles = raw.lidar.angles_deg.map(f64::to_radians);
    let mount = Transform::assume_pose(raw.lidar.rotation, angles, raw.lidar.position_m);
    let kinematics = if raw.boom.is_some() {
        let k: KinematicsConfig = parse(path, &text)?;
        let body_radius_m = k.boom.body_radius_m;
        let (geometry, limits, cylinders) = k.into_model().map_err(|e| {
            let msg = e.to_string();
            let field = msg.split(' ').next().unwrap_or("").to_string();
            ConfigError::Invalid {
                path: path.into(),
                line: line_of(&lines, &field),
                field,
                message: msg,
            }
        })?;
        Some(MachineKinematics {
            geometry,
            limits,
            cylinders,
            body_radius_m,
        })
    } else {
        None
    };
    let nav = &raw.navigation;
    let pose_uncertainty = match (nav.position_sigma_m, nav.angle_sigma_deg) {
        (None, None) => {
            if nav.k_sigma.is_some() {
                return Err(invalid(
                    path,
                    &lines,
                    "navigation.k_sigma",
                    "needs position_sigma_m and angle_sigma_deg beside it".into(),
                ));
            }
            None
        }
        (Some(p), Some(a)) => {
            let u = cutmap_core::plan::PoseUncertainty {
                position_sigma_m: p,
                angle_sigma_rad: a.to_radians(),
                k_sigma: nav.k_sigma.unwrap_or(3.0),
            };
            for (field, v, ok, want) in [
                (
                    "navigation.position_sigma_m",
                    p,
                    p.is_finite() && (0.0..=1.0).contains(&p),
                    "between 0 and 1 m",
                ),
                (
                    "navigation.angle_sigma_deg",
                    a,
                    a.is_finite() && (0.0..=10.0).contains(&a),
                    "between 0 and 10 degrees",
                ),
                (
                    "navigation.k_sigma",
                    u.k_sigma,
                    u.k_sigma.is_finite() && (1.0..=10.0).contains(&u.k_sigma),
                    "between 1 and 10",
                ),
            ] {
                if !ok {
                    return Err(invalid(
                        path,
                        &lines,
                        field,
                        format!("= {v}: must be {want}"),
                    ));
                }
            }
            Some(u)
        }
        (Some(_), None) | (None, Some(_)) => {
            let field = if nav.position_sigma_m.is_none() {
                "navigation.angle_sigma_deg"
            } else {
                "navigation.position_sigma_m"
            };
            return Err(invalid(
                path,
                &lines,
                field,
                "give both position_sigma_m (m) and angle_sigma_deg (degrees), or neither".into(),
            ));
        }
    };
    let tram_speed_m_per_s = match raw.tramming.as_ref().and_then(|t| t.speed_m_per_s) {
        None => None,
        Some(v) => {
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return Err(invalid(
                    path,
                    &lines,
                    "tramming.speed_m_per_s",
                    format!("= {v}: must be > 0 and at most 10 m/s"),
                ));
            }
            Some(v)
        }
    };
    let lateral_offsets_m = raw
        .tramming
        .as_ref()
        .and_then(|t| t.lateral_offsets_m.clone());
    if let Some(o) = &lateral_offsets_m {
        if o.is_empty() {
            return Err(invalid(
                path,
                &lines,
                "tramming.lateral_offsets_m",
                "= []: give at least one offset (0.0: on the centre line)".into(),
            ));
        }
        for (i, v) in o.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 5.0) {
                return Err(invalid(
                    path,
                    &lines,
                    "tramming.lateral_offsets_m",
                    format!(
                        "offset {i} = {}: must be within ±5 m of the centre line",
                        crate::num(*v)
                    ),
                ));
            }
        }
    }
    let tram_speed_line = match line_of(&lines, "tramming.speed_m_per_s") {
        0 => text.lines().count().max(1),
        l => l,
    };
    Ok(MachineConfig {
        name: raw.name.unwrap_or_else(|| "machine".into()),
        mount,
        pose_rotation: raw.navigation.rotation,
        range_m: (raw.lidar.min_range_m, raw.lidar.max_range_m),
        resolution_deg: raw.lidar.resolution_deg,
        body_mask,
        kinematics,
        pose_uncertainty,
        tram_speed_m_per_s,
        lateral_offsets_m,
        path: path.into(),
        tram_speed_line,
    })
}

// ---------------------------------------------------------------- scan list

/// One scan of a scan list: its file and the machine's pose in the roadway when it was
/// taken.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanEntry {
    /// The point file, resolved against the scan list's folder.
    pub file: PathBuf,
    /// Body origin in the roadway frame (T2), m.
    pub position_m: [f64; 3],
    /// The three pose angles (R2), degrees, in the machine file's `[navigation]` order.
    pub angles_deg: [f64; 3],
    /// 1-based line in the scan list.
    pub line: usize,
}

/// Columns [`list_columns`] keeps; the rest of a line is only counted (a 64 MiB line of
/// commas must not become a vector of 32 M slices).
pub const LIST_COLUMNS_KEPT: usize = 16;

/// The columns of one line of a scan list (or a list like it): whitespace or commas
/// separate them, `#` starts a comment. The first [`LIST_COLUMNS_KEPT`] and how many there
/// are; `None` for a line with none.
pub fn list_columns(line: &str) -> Option<(Vec<&str>, usize)> {
    let l = line.split('#').next().unwrap_or("").trim();
    if l.is_empty() {
        return None;
    }
    let mut it = l
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|c| !c.is_empty());
    let kept: Vec<&str> = it.by_ref().take(LIST_COLUMNS_KEPT).collect();
    let count = kept.len() + it.count();
    Some((kept, count))
}

/// Reads a scan list: one scan per line, `file x_m y_m z_m yaw_deg pitch_deg roll_deg`
/// (whitespace or commas), `#` comments and blank lines ignored. Files are resolved
/// relative to the list's folder and must stay inside it (see [`load_scan_list_with`]).
pub fn load_scan_list(path: &Path) -> Result<Vec<ScanEntry>, ConfigError> {
    load_scan_list_with(path, false)
}

/// [`load_scan_list`]; with `allow_outside`, files may lie outside the list's folder
/// (absolute paths, `../`, links out). Without it, a file whose real path (links
/// followed) leaves the folder is an error naming the list's line, never read.
pub fn load_scan_list_with(
    path: &Path,
    allow_outside: bool,
) -> Result<Vec<ScanEntry>, ConfigError> {
    let text = read(path, MAX_SCAN_LIST_BYTES)?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let root = if allow_outside {
        None
    } else {
        Some(
            std::fs::canonicalize(dir).map_err(|source| ConfigError::Read {
                path: dir.into(),
                source,
            })?,
        )
    };
    let mut out = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let Some((cols, count)) = list_columns(raw) else {
            continue;
        };
        let bad = |message: String| ConfigError::Syntax {
            path: path.into(),
            line: n + 1,
            message,
        };
        if count != 7 {
            return Err(bad(format!(
                "{} columns: expected 7: file x_m y_m z_m yaw_deg pitch_deg roll_deg",
                count
            )));
        }
        let mut v = [0.0; 6];
        const NAMES: [&str; 6] = ["x_m", "y_m", "z_m", "yaw_deg", "pitch_deg", "roll_deg"];
        for i in 0..6 {
            v[i] = cols[i + 1].parse::<f64>().map_err(|_| {
                bad(format!(
                    "column {} ({}) = \"{}\": expected a number",
                    i + 2,
                    NAMES[i],
                    crate::guard::shown(cols[i + 1])
                ))
            })?;
            let limit = if i < 3 { 1.0e5 } else { 360.0 };
            if !(v[i].is_finite() && v[i].abs() <= limit) {
                return Err(bad(format!(
                    "column {} ({}) = {}: must be finite and within ±{limit}",
                    i + 2,
                    NAMES[i],
                    crate::num(v[i])
                )));
            }
        }
        let file = dir.join(cols[0]);
        if let Some(root) = &root {
            inside(path, n + 1, root, &file)?;
        }
        out.push(ScanEntry {
            file,
            position_m: [v[0], v[1], v[2]],
            angles_deg: [v[3], v[4], v[5]],
            line: n + 1,
        });
    }
    if out.is_empty() {
        return Err(ConfigError::Syntax {
            path: path.into(),
            line: 0,
            message:
                "no scans listed: expected lines `file x_m y_m z_m yaw_deg pitch_deg roll_deg`"
                    .into(),
        });
    }
    Ok(out)
}

/// Checks that a scan list's file, links followed, lies inside `root` (the list's folder).
fn inside(list: &Path, line: usize, root: &Path, file: &Path) -> Result<(), ConfigError> {
    let real = std::fs::canonicalize(file).map_err(|e| ConfigError::Invalid {
        path: list.into(),
        line,
        field: "file".into(),
        message: format!(
            "scan file {}: {e}",
            crate::guard::shown(&file.display().to_string())
        ),
    })?;
    if real.starts_with(root) {
        return Ok(());
    }
    Err(ConfigError::Invalid {
        path: list.into(),
        line,
        field: "file".into(),
        message: format!(
            "scan file {} is {}, outside the scan list's folder {}: expected a file inside \
             it (give --allow-outside to read files elsewhere)",
            file.display(),
            real.display(),
            root.display()
        ),
    })
}

/// The pose of one scan list entry as a transform body → roadway.
pub fn entry_pose(entry: &ScanEntry, convention: RotationConvention) -> Transform<Body, Roadway> {
    Transform::assume_pose(
        convention,
        entry.angles_deg.map(f64::to_radians),
        entry.position_m,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_handles_arrays_of_tables() {
        let t = "name = \"x\"\n[[alignment.element]]\nkind = \"straight\"\nlength_m = 5\n[[alignment.element]]\nlength_m = 7\n[section]\nwidth_m = -5\n";
        let l = key_lines(t);
        assert_eq!(l["alignment.element[1].length_m"], 6);
        assert_eq!(l["section.width_m"], 8);
        assert_eq!(line_of(&l, "alignment.element[0].length_m"), 4);
        assert_eq!(line_of(&l, "section.height_m"), 7);
    }
}

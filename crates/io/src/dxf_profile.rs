//! A section profile from a DXF drawing: the one closed outline on a layer, as the bulged
//! vertices `(y, z, bulge)` in metres that [`cutmap_core::design::Outline::from_bulged`]
//! takes.
//!
//! **Frame.** The drawing's X is the section's y and its Y the section's z (SPEC §2: y
//! left, z up). The drawing therefore shows the section as seen from the working face
//! looking back towards the opening (the drawing's right is the roadway's left); a
//! symmetric profile is the same either way. Z coordinates are ignored; entities must lie
//! in planes parallel to XY (extrusion direction ±Z).
//!
//! **Entities.** `LWPOLYLINE` and `POLYLINE` (2D, or 3D without bulges; closed by the
//! closed flag or by a last vertex on the first; per-vertex bulges), `CIRCLE`, and chains of
//! `LINE`, `ARC` and open polylines joined end to end into one closed loop, in any order and
//! direction. Ends closer than 10⁻⁶ of the extent of the layer's curves are one point. Text,
//! dimensions, hatches, points and block references (`INSERT`, not followed) are ignored;
//! `SPLINE`, `ELLIPSE` and meshes on the layer are refused (they cannot be held exactly).
//! Only model space is read. Layer names match case-insensitively, as DXF layer names do.
//!
//! **Units.** From the header's `$INSUNITS` (mm, cm, dm, m, in, ft, yd); a drawing without
//! units (`$INSUNITS` 0 or absent, as in R12 files) is taken as metres unless the caller
//! says otherwise ([`DxfRequest::units`], which also overrides the header).
//!
//! **Text.** R2007 and later are UTF-8; before that, text (layer names) is in the
//! drawing's `$DWGCODEPAGE` (`ANSI_936` = GBK for Chinese drawings, other ANSI code pages
//! likewise); `\U+XXXX` escapes are decoded by the `dxf` crate.
//!
//! **Input.** The file is read whole within [`MAX_DXF_BYTES`] and the memory budget (the
//! parsed drawing takes about 24 × the file), then
//! parsed by the `dxf` crate (text and binary DXF). The crate accepts a file that simply
//! stops, so the end (`0`/`EOF`) is checked here; its parse errors become [`IoError::Dxf`]
//! with the line (text) or byte offset (binary).

use std::io::Cursor;
use std::path::Path;

use dxf::entities::{Entity, EntityType};
use dxf::enums::Units;
use dxf::{Drawing, DxfError};

use crate::IoError;

/// Largest DXF file read, bytes: a section drawing is kilobytes, a mine's whole survey plan
/// tens of megabytes. The `dxf` crate holds the file and its parsed entities in memory,
/// about [`PARSED_PER_BYTE`] bytes a byte of file, which must also fit the memory budget
/// (`--memory-limit`, default 1 GiB: files up to about 44 MiB).
pub const MAX_DXF_BYTES: u64 = 64 << 20;

/// Peak memory per byte of DXF file while the `dxf` crate parses it (measured: a 50 MiB
/// file of 600,000 LINEs peaked at 1.1 GB, 22 ×; rounded up).
const PARSED_PER_BYTE: u64 = 24;

/// A length unit of a DXF drawing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DxfUnit {
    /// Millimetres (`$INSUNITS` 4).
    Millimetre,
    /// Centimetres (5).
    Centimetre,
    /// Decimetres (14).
    Decimetre,
    /// Metres (6).
    Metre,
    /// International inches (1).
    Inch,
    /// International feet (2).
    Foot,
    /// Yards (10).
    Yard,
}

impl DxfUnit {
    /// The unit for a short name: `mm`, `cm`, `dm`, `m`, `in`, `ft`, `yd`.
    pub fn from_name(name: &str) -> Option<DxfUnit> {
        Some(match name {
            "mm" => DxfUnit::Millimetre,
            "cm" => DxfUnit::Centimetre,
            "dm" => DxfUnit::Decimetre,
            "m" => DxfUnit::Metre,
            "in" => DxfUnit::Inch,
            "ft" => DxfUnit::Foot,
            "yd" => DxfUnit::Yard,
            _ => return None,
        })
    }

    /// Metres in one unit.
    pub fn metres(self) -> f64 {
        match self {
            DxfUnit::Millimetre => 1e-3,
            DxfUnit::Centimetre => 1e-2,
            DxfUnit::Decimetre => 0.1,
            DxfUnit::Metre => 1.0,
            DxfUnit::Inch => 0.0254,
            DxfUnit::Foot => 0.3048,
            DxfUnit::Yard => 0.9144,
        }
    }

    /// The short name (`mm`, …).
    pub fn name(self) -> &'static str {
        match self {
            DxfUnit::Millimetre => "mm",
            DxfUnit::Centimetre => "cm",
            DxfUnit::Decimetre => "dm",
            DxfUnit::Metre => "m",
            DxfUnit::Inch => "in",
            DxfUnit::Foot => "ft",
            DxfUnit::Yard => "yd",
        }
    }
}

/// Where the drawing's unit came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum UnitSource {
    /// The header's `$INSUNITS`.
    Header,
    /// The caller's [`DxfRequest::units`].
    Caller,
    /// Neither: the drawing has no units and is taken as metres.
    AssumedMetres,
}

/// What to take from a DXF file.
#[derive(Debug, Clone, Default)]
pub struct DxfRequest<'a> {
    /// The layer holding the outline (case-insensitive). `None`: the drawing must hold
    /// exactly one closed outline on all its layers together.
    pub layer: Option<&'a str>,
    /// The drawing's unit, overriding the header's `$INSUNITS`.
    pub units: Option<DxfUnit>,
}

/// A closed outline read from a DXF file.
#[derive(Debug, Clone)]
pub struct DxfProfile {
    /// Vertices `([y, z], bulge)` in metres, bulge = tan(sweep / 4) of the piece to the next
    /// vertex (positive: counter-clockwise); the loop closes back to the first.
    pub vertices: Vec<([f64; 2], f64)>,
    /// The layer it was on, as the drawing spells it.
    pub layer: String,
    /// The entities it was made of, e.g. `LWPOLYLINE #2F` or `4 entities from LINE #30`.
    pub entities: String,
    /// The drawing's unit.
    pub unit: DxfUnit,
    /// Where the unit came from.
    pub unit_source: UnitSource,
}

impl DxfProfile {
    /// The exact bounding box `[y_min, z_min, y_max, z_max]` of the outline, m, arcs
    /// included.
    pub fn extent(&self) -> [f64; 4] {
        extent(&self.vertices)
    }
}

/// The exact bounding box of a closed loop of bulged vertices.
fn extent(v: &[([f64; 2], f64)]) -> [f64; 4] {
    use std::f64::consts::{FRAC_PI_2, TAU};
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut add = |q: [f64; 2]| {
        b[0] = b[0].min(q[0]);
        b[1] = b[1].min(q[1]);
        b[2] = b[2].max(q[0]);
        b[3] = b[3].max(q[1]);
    };
    for (i, &(a, bulge)) in v.iter().enumerate() {
        add(a);
        let c = v[(i + 1) % v.len()].0;
        let d = dist(a, c);
        if bulge == 0.0 || d == 0.0 {
            continue;
        }
        let sweep = 4.0 * bulge.atan();
        let r = d * (1.0 + bulge * bulge) / (4.0 * bulge.abs());
        // The centre lies to the chord's left by (d/2)(1 − β²)/(2β).
        let off = d / 2.0 * (1.0 - bulge * bulge) / (2.0 * bulge);
        let n = [-(c[1] - a[1]) / d, (c[0] - a[0]) / d];
        let m = [
            (a[0] + c[0]) / 2.0 + n[0] * off,
            (a[1] + c[1]) / 2.0 + n[1] * off,
        ];
        let start = (a[1] - m[1]).atan2(a[0] - m[0]);
        for k in 0..4 {
            let psi = k as f64 * FRAC_PI_2;
            let into = if sweep > 0.0 {
                (psi - start).rem_euclid(TAU) < sweep
            } else {
                (start - psi).rem_euclid(TAU) < -sweep
            };
            if into {
                add([m[0] + r * psi.cos(), m[1] + r * psi.sin()]);
            }
        }
    }
    b
}

/// Reads the closed section outline of `path` (see the module documentation).
pub fn read_dxf_profile(path: &Path, request: &DxfRequest<'_>) -> Result<DxfProfile, IoError> {
    let len = crate::guard::check_regular(path)?;
    if len <= MAX_DXF_BYTES {
        check_parse_budget(path, len)?;
    }
    let bytes = crate::guard::read_all(path, MAX_DXF_BYTES)?;
    read_dxf_profile_from_bytes(path, &bytes, request)
}

/// The parse of a `len`-byte drawing must fit the memory budget.
fn check_parse_budget(path: &Path, len: u64) -> Result<(), IoError> {
    crate::guard::check_budget(
        path,
        "its size",
        format!("the dxf crate's parsed drawing (about {PARSED_PER_BYTE} × the file)"),
        len.saturating_mul(PARSED_PER_BYTE),
    )
}

/// [`read_dxf_profile`] on a drawing in memory (fuzzing, tests); `path` only names it in
/// errors.
pub fn read_dxf_profile_from_bytes(
    path: &Path,
    bytes: &[u8],
    request: &DxfRequest<'_>,
) -> Result<DxfProfile, IoError> {
    let len = bytes.len() as u64;
    if len > MAX_DXF_BYTES {
        return Err(IoError::TooLarge {
            path: path.to_path_buf(),
            size: len,
            limit: MAX_DXF_BYTES,
        });
    }
    check_parse_budget(path, len)?;
    let err = |at: String, expected: &str, found: String| IoError::Dxf {
        path: path.to_path_buf(),
        at,
        expected: expected.to_string(),
        found,
    };
    let fault = |(at, expected, found): Fault| err(at, expected, found);
    let (binary, codepage) = check_envelope(bytes).map_err(fault)?;
    // Before R2007 text is in the drawing's code page ($DWGCODEPAGE); the dxf crate reads
    // windows-1252 unless told (and switches to UTF-8 itself from R2007 on).
    let encoding = codepage
        .as_deref()
        .and_then(encoding_of)
        .unwrap_or(encoding_rs::WINDOWS_1252);
    // The text checks above keep the values the dxf crate is known to panic on (dates out
    // of chrono's range) from reaching it; a binary file is not checked value by value, and
    // the crate is 16,000 lines: any other panic is caught here as the last resort, so a
    // bad file is an error and not a crash (the default hook still prints the panic line).
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        Drawing::load_with_encoding(&mut Cursor::new(bytes), encoding)
    }));
    let drawing = match loaded {
        Ok(Ok(d)) => d,
        Ok(Err(e)) => {
            let (at, found) = parse_error(&e, binary);
            return Err(err(at, "a DXF drawing the dxf crate can read", found));
        }
        Err(_) => {
            return Err(err(
                "parsing".into(),
                "a DXF drawing the dxf crate can read",
                "a value it cannot handle (it stopped with an internal error)".into(),
            ))
        }
    };
    let (unit, unit_source) = match (request.units, unit_of(drawing.header.default_drawing_units)) {
        (Some(u), _) => (u, UnitSource::Caller),
        (None, Some(u)) => (u, UnitSource::Header),
        (None, None) => (DxfUnit::Metre, UnitSource::AssumedMetres),
    };
    if let (None, Err(n)) = (
        request.units,
        known_unit(drawing.header.default_drawing_units),
    ) {
        return Err(err(
            "header $INSUNITS".into(),
            "mm, cm, dm, m, in, ft, yd or none (or dxf_units = \"…\" in the design)",
            n,
        ));
    }
    let shapes = collect(&drawing, request.layer).map_err(fault)?;
    let loops = closed_loops(&shapes, unit).map_err(fault)?;
    let chosen = choose(loops, &shapes, request.layer, unit).map_err(|mut f| {
        // No outline: perhaps it is inside a block.
        let blocks = inserts(&drawing, request.layer);
        if f.1.starts_with("a closed outline") && !blocks.is_empty() {
            f.2.push_str(&format!(
                "; block references are not followed: explode {}",
                blocks.join(", ")
            ));
        }
        fault(f)
    })?;
    let k = unit.metres();
    Ok(DxfProfile {
        vertices: chosen
            .vertices
            .iter()
            .map(|&(p, b)| ([p[0] * k, p[1] * k], b))
            .collect(),
        layer: chosen.layer,
        entities: chosen.entities,
        unit,
        unit_source,
    })
}

/// (where, expected, found) of a fault, before the path is added.
type Fault = (String, &'static str, String);

// ---------------------------------------------------------------- the file's envelope

/// Largest date or duration (days) passed to the dxf crate: a Julian date of 10^7 is the
/// year 22,666, far inside chrono's range.
const MAX_DATE_DAYS: f64 = 1e7;

const BINARY_SENTINEL: &[u8] = b"AutoCAD Binary DXF\r\n\x1a\0";

/// The text encoding of a `$DWGCODEPAGE` (`ANSI_936`: GBK, the code page of Chinese
/// drawings before R2007).
fn encoding_of(codepage: &str) -> Option<&'static encoding_rs::Encoding> {
    use encoding_rs::*;
    Some(match codepage.to_ascii_uppercase().as_str() {
        "ANSI_936" | "GB2312" | "GBK" => GBK,
        "ANSI_950" | "BIG5" => BIG5,
        "ANSI_932" | "DOS932" => SHIFT_JIS,
        "ANSI_949" => EUC_KR,
        "ANSI_874" => WINDOWS_874,
        "ANSI_1250" => WINDOWS_1250,
        "ANSI_1251" => WINDOWS_1251,
        "ANSI_1253" => WINDOWS_1253,
        "ANSI_1254" => WINDOWS_1254,
        "ANSI_1255" => WINDOWS_1255,
        "ANSI_1256" => WINDOWS_1256,
        "ANSI_1257" => WINDOWS_1257,
        "ANSI_1258" => WINDOWS_1258,
        _ => return None,
    })
}

/// Checks that the bytes start and end like a DXF file: (`true` for binary DXF, the
/// text file's `$DWGCODEPAGE`).
fn check_envelope(bytes: &[u8]) -> Result<(bool, Option<String>), Fault> {
    if bytes.is_empty() {
        return Err(("byte offset 0".into(), "a DXF file", "an empty file".into()));
    }
    if bytes.starts_with(BINARY_SENTINEL) {
        let end = bytes
            .iter()
            .rposition(|&b| !matches!(b, 0x1a))
            .map_or(0, |i| i + 1);
        if !bytes[..end].ends_with(b"EOF\0") {
            return Err((
                format!("byte offset {}", bytes.len()),
                "the 0/EOF group that ends a binary DXF file",
                "the file ending without it (truncated?)".into(),
            ));
        }
        return Ok((true, None));
    }
    if bytes.starts_with(b"AutoCAD DXB") {
        return Err((
            "byte offset 0".into(),
            "a DXF file (text or binary)",
            "a DXB file".into(),
        ));
    }
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    // Text DXF: pairs of lines, a group code (an integer) then its value, up to 0/EOF.
    // Checked here because the dxf crate ends the drawing quietly at a blank code line or
    // at the end of the input, which would take a cut or damaged outline for a whole one.
    let total = bytes.split(|&b| b == b'\n').count() - usize::from(bytes.ends_with(b"\n"));
    let truncated = || {
        (
            format!("line {total}"),
            "the 0/EOF group that ends a DXF file",
            "the file ending without it (truncated?)".to_string(),
        )
    };
    let mut lines = bytes.split(|&b| b == b'\n').enumerate();
    let mut first = true;
    // The last 0/<type> and 9/<$VARIABLE>: the dates the dxf crate converts (header $TD…,
    // LAYER_INDEX time stamps) make it panic when out of chrono's range.
    let (mut kind, mut var): (Vec<u8>, Vec<u8>) = (Vec::new(), Vec::new());
    let mut codepage = None;
    loop {
        let Some((i, code)) = lines.next() else {
            return Err(truncated());
        };
        let c = std::str::from_utf8(trim(code))
            .ok()
            .and_then(|s| s.parse::<i32>().ok());
        let Some(c) = c else {
            if trim(code).is_empty() && lines.all(|(_, l)| trim(l).is_empty()) {
                return Err(truncated());
            }
            return Err((
                format!("line {}", i + 1),
                if first {
                    "a DXF group code (an integer such as 0 or 999) or the binary DXF sentinel"
                } else {
                    "a DXF group code (an integer)"
                },
                describe_line(code),
            ));
        };
        first = false;
        let Some((j, value)) = lines.next() else {
            return Err(truncated());
        };
        if c == 0 && trim(value) == b"EOF" {
            return Ok((false, codepage));
        }
        // The dxf crate may pass over a value it cannot parse and read on out of step:
        // numbers are checked here, with their line.
        let v = std::str::from_utf8(trim(value)).unwrap_or("");
        let bad = match value_kind(c) {
            Kind::Real => v.parse::<f64>().is_err(),
            Kind::Integer => v.parse::<i64>().is_err(),
            Kind::Other => false,
        };
        match c {
            0 => kind = trim(value).to_vec(),
            9 => var = trim(value).to_vec(),
            3 if var == b"$DWGCODEPAGE" && kind == b"SECTION" => {
                codepage = Some(String::from_utf8_lossy(trim(value)).into_owned());
            }
            _ => {}
        }
        let date = c == 40 && (var.starts_with(b"$TD") || kind == b"LAYER_INDEX");
        if date && !bad && !v.parse::<f64>().is_ok_and(|d| d.abs() <= MAX_DATE_DAYS) {
            return Err((
                format!("line {}", j + 1),
                "a date or duration of at most 10^7 days",
                format!("{} for group code 40", describe_value(value)),
            ));
        }
        if bad {
            return Err((
                format!("line {}", j + 1),
                if value_kind(c) == Kind::Real {
                    "a number after the group code"
                } else {
                    "an integer after the group code"
                },
                format!("{} for group code {c}", describe_value(value)),
            ));
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Real,
    Integer,
    Other,
}

/// The value type of a group code (DXF reference, "group code value types").
fn value_kind(code: i32) -> Kind {
    match code {
        10..=59 | 110..=149 | 210..=239 | 460..=469 | 1010..=1059 => Kind::Real,
        60..=79
        | 90..=99
        | 160..=179
        | 270..=289
        | 370..=389
        | 400..=409
        | 420..=429
        | 440..=459
        | 1060..=1071 => Kind::Integer,
        _ => Kind::Other,
    }
}

/// A value that should have been a number, described without quoting more than a short
/// numeric-looking text.
fn describe_value(l: &[u8]) -> String {
    let l = trim(l);
    match std::str::from_utf8(l) {
        Ok(s)
            if s.len() <= 24
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "+-.,".contains(c)) =>
        {
            format!("{s:?}")
        }
        _ => describe_line(l),
    }
}

fn trim(l: &[u8]) -> &[u8] {
    let s = l
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(l.len());
    let e = l
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(s, |i| i + 1);
    &l[s..e.max(s)]
}

/// A line of a file that is not DXF, described without quoting it (it may be anything).
fn describe_line(l: &[u8]) -> String {
    let l = trim(l);
    if l.is_empty() {
        return "a blank line".into();
    }
    if std::str::from_utf8(l).is_err() || l.iter().any(|&b| b < 0x20 && b != b'\t') {
        format!("a line of {} bytes of binary data", l.len())
    } else {
        format!("a line of {} characters that is not a number", l.len())
    }
}

fn parse_error(e: &DxfError, binary: bool) -> (String, String) {
    let at = |o: usize| {
        if binary {
            format!("byte offset {o}")
        } else {
            format!("line {o}")
        }
    };
    match e {
        DxfError::IoError(e) => ("reading".into(), e.to_string()),
        DxfError::ParseFloatError(_, o) => (at(*o), "a value that is not a number".into()),
        DxfError::ParseIntError(_, o) => (
            at(*o),
            "a group code or integer that is not an integer".into(),
        ),
        DxfError::ParseError(o) => (at(*o), "a malformed group".into()),
        DxfError::UnexpectedCode(c, o) => (at(*o), format!("the unexpected group code {c}")),
        DxfError::UnexpectedCodePair(p, s) => (
            at(p.offset),
            format!("an unexpected group with code {} ({s})", p.code),
        ),
        DxfError::UnexpectedByte(b, o) => (at(*o), format!("the unexpected byte 0x{b:02x}")),
        DxfError::UnexpectedEndOfInput => ("the end".into(), "the file ending early".into()),
        DxfError::UnexpectedEnumValue(o) => (at(*o), "a value out of its allowed range".into()),
        DxfError::ExpectedTableType(o) => (at(*o), "a table without its 2/<type> group".into()),
        DxfError::WrongValueType(o) => (
            at(*o),
            "a value of the wrong type for its group code".into(),
        ),
        other => ("parsing".into(), other.to_string()),
    }
}

fn unit_of(u: Units) -> Option<DxfUnit> {
    Some(match u {
        Units::Millimeters => DxfUnit::Millimetre,
        Units::Centimeters => DxfUnit::Centimetre,
        Units::Decimeters => DxfUnit::Decimetre,
        Units::Meters => DxfUnit::Metre,
        Units::Inches => DxfUnit::Inch,
        Units::Feet => DxfUnit::Foot,
        Units::Yards => DxfUnit::Yard,
        _ => return None,
    })
}

/// `Ok` for a unit this reader knows (or none), `Err(its name)` for the others (miles,
/// microns, light years…: surely a mistake for a roadway section).
fn known_unit(u: Units) -> Result<(), String> {
    if u == Units::Unitless || unit_of(u).is_some() {
        Ok(())
    } else {
        Err(format!("{u:?} ({})", u as i32))
    }
}

// ---------------------------------------------------------------- entities to paths

/// One curve of the drawing as bulged vertices in the drawing's XY (its units).
#[derive(Debug, Clone)]
struct Path2 {
    /// `LINE #2F`.
    name: String,
    layer: String,
    /// Vertices and the bulge of the piece to the next one (the last bulge is unused
    /// unless `closed`).
    v: Vec<([f64; 2], f64)>,
    closed: bool,
}

impl Path2 {
    fn start(&self) -> [f64; 2] {
        self.v[0].0
    }
    fn end(&self) -> [f64; 2] {
        self.v[self.v.len() - 1].0
    }
    /// The same curve traversed the other way.
    fn reversed(&self) -> Vec<([f64; 2], f64)> {
        let n = self.v.len();
        (0..n)
            .map(|k| {
                let p = self.v[n - 1 - k].0;
                let b = if k + 1 < n { -self.v[n - 2 - k].1 } else { 0.0 };
                (p, b)
            })
            .collect()
    }
}

fn entity_name(e: &Entity, kind: &str, index: usize) -> String {
    if e.common.handle.0 != 0 {
        format!("{kind} #{}", e.common.handle.as_string())
    } else {
        format!("{kind} (entity {} of the ENTITIES section)", index + 1)
    }
}

/// `+1.0` for an entity in the XY plane seen from +Z, `-1.0` seen from −Z (its OCS X is
/// the drawing's −X and its arcs turn the other way), `None` otherwise.
fn plane_sign(n: &dxf::Vector) -> Option<f64> {
    let len = (n.x * n.x + n.y * n.y + n.z * n.z).sqrt();
    if !len.is_finite() || len == 0.0 || (n.x.abs() + n.y.abs()) > 1e-9 * len {
        return None;
    }
    Some(if n.z > 0.0 { 1.0 } else { -1.0 })
}

/// Paths of the curves in model space on `layer`. With no layer, the whole drawing, and an
/// entity that cannot be a section outline is skipped rather than refused.
fn collect(drawing: &Drawing, layer: Option<&str>) -> Result<Vec<Path2>, Fault> {
    let mut out = Vec::new();
    for (i, e) in drawing.entities().enumerate() {
        if e.common.is_in_paper_space || layer.is_some_and(|l| !same_layer(&e.common.layer, l)) {
            continue;
        }
        let kind = entity_kind(&e.specific);
        let name = entity_name(e, kind, i);
        match to_path(&e.specific, kind, &name) {
            Ok(Some((v, closed))) => out.push(Path2 {
                name,
                layer: e.common.layer.clone(),
                v,
                closed,
            }),
            Ok(None) => {}
            Err(f) if layer.is_some() => return Err(f),
            Err(_) => {}
        }
    }
    Ok(out)
}

/// The block references (`INSERT #2A`, at most five) in model space on `layer`.
fn inserts(drawing: &Drawing, layer: Option<&str>) -> Vec<String> {
    let mut out: Vec<String> = drawing
        .entities()
        .enumerate()
        .filter(|(_, e)| {
            matches!(e.specific, EntityType::Insert(_))
                && !e.common.is_in_paper_space
                && layer.is_none_or(|l| same_layer(&e.common.layer, l))
        })
        .map(|(i, e)| entity_name(e, "INSERT", i))
        .take(6)
        .collect();
    if out.len() == 6 {
        out[5] = "…".into();
    }
    out
}

/// The bulged vertices of one entity and whether it is closed; `None` for an entity that
/// is not a curve (text, dimensions…).
#[allow(clippy::type_complexity)]
fn to_path(
    e: &EntityType,
    kind: &str,
    name: &str,
) -> Result<Option<(Vec<([f64; 2], f64)>, bool)>, Fault> {
    let off_plane = || {
        (
            name.to_string(),
            "a curve in the drawing's XY plane (extrusion direction 0,0,±1)",
            "another extrusion direction".to_string(),
        )
    };
    let (v, closed): (Vec<([f64; 2], f64)>, bool) = match e {
        EntityType::Line(l) => (
            vec![([l.p1.x, l.p1.y], 0.0), ([l.p2.x, l.p2.y], 0.0)],
            false,
        ),
        EntityType::Arc(a) => {
            let s = plane_sign(&a.normal).ok_or_else(off_plane)?;
            let sweep = (a.end_angle - a.start_angle).rem_euclid(360.0);
            if !(a.radius > 0.0 && sweep > 0.0 && sweep.is_finite() && a.radius.is_finite()) {
                return Err((
                    name.to_string(),
                    "an arc of positive radius and a start angle other than its end angle",
                    format!(
                        "radius {}, angles {}° to {}°",
                        crate::num(a.radius),
                        crate::num(a.start_angle),
                        crate::num(a.end_angle)
                    ),
                ));
            }
            let at = |deg: f64| {
                let t = deg.to_radians();
                [
                    s * (a.center.x + a.radius * t.cos()),
                    a.center.y + a.radius * t.sin(),
                ]
            };
            // Counter-clockwise in its own plane: seen from −Z it turns clockwise.
            let b = s * (sweep.to_radians() / 4.0).tan();
            (vec![(at(a.start_angle), b), (at(a.end_angle), 0.0)], false)
        }
        EntityType::Circle(c) => {
            let s = plane_sign(&c.normal).ok_or_else(off_plane)?;
            if !(c.radius.is_finite() && c.radius > 0.0) {
                return Err((
                    name.to_string(),
                    "a circle of positive radius",
                    format!("radius {}", crate::num(c.radius)),
                ));
            }
            let (x, y, r) = (s * c.center.x, c.center.y, c.radius);
            (vec![([x + r, y], 1.0), ([x - r, y], 1.0)], true)
        }
        EntityType::LwPolyline(p) => {
            let s = plane_sign(&p.extrusion_direction).ok_or_else(off_plane)?;
            let v = p
                .vertices
                .iter()
                .map(|q| ([s * q.x, q.y], s * q.bulge))
                .collect();
            (v, p.is_closed())
        }
        EntityType::Polyline(p) => {
            if p.is_3d_polygon_mesh() || p.is_polyface_mesh() {
                return Err((
                    name.to_string(),
                    "a 2D polyline (LINE, ARC, LWPOLYLINE or POLYLINE for a section outline)",
                    "a polygon or polyface mesh".into(),
                ));
            }
            if p.spline_fit_vertices_added() {
                return Err((
                    name.to_string(),
                    "a polyline of straight and bulged pieces",
                    "a spline-fit polyline (convert it to a polyline with arcs)".into(),
                ));
            }
            let (s, bulges) = if p.is_3d_polyline() {
                (1.0, false)
            } else {
                (plane_sign(&p.normal).ok_or_else(off_plane)?, true)
            };
            let v = p
                .vertices()
                .map(|q| {
                    let b = if bulges { s * q.bulge } else { 0.0 };
                    ([s * q.location.x, q.location.y], b)
                })
                .collect();
            (v, p.is_closed())
        }
        EntityType::Spline(_) | EntityType::Ellipse(_) => {
            return Err((
                name.to_string(),
                "only LINE, ARC, CIRCLE, LWPOLYLINE or POLYLINE on the section layer",
                format!(
                    "a {kind}, which cannot be held exactly (convert it to a polyline with arcs)"
                ),
            ))
        }
        _ => return Ok(None),
    };
    if v.is_empty() {
        return Err((name.to_string(), "a polyline with vertices", "none".into()));
    }
    if let Some((q, b)) = v
        .iter()
        .find(|(q, b)| !(q[0].is_finite() && q[1].is_finite() && b.is_finite()))
    {
        return Err((
            name.to_string(),
            "finite coordinates and bulges",
            format!(
                "({}, {}) bulge {}",
                crate::num(q[0]),
                crate::num(q[1]),
                crate::num(*b)
            ),
        ));
    }
    Ok(Some((v, closed)))
}

/// DXF layer names are case-insensitive.
fn same_layer(a: &str, b: &str) -> bool {
    a == b || a.to_lowercase() == b.to_lowercase()
}

fn entity_kind(e: &EntityType) -> &'static str {
    match e {
        EntityType::Line(_) => "LINE",
        EntityType::Arc(_) => "ARC",
        EntityType::Circle(_) => "CIRCLE",
        EntityType::LwPolyline(_) => "LWPOLYLINE",
        EntityType::Polyline(_) => "POLYLINE",
        EntityType::Spline(_) => "SPLINE",
        EntityType::Ellipse(_) => "ELLIPSE",
        _ => "entity",
    }
}

// ---------------------------------------------------------------- joining

/// A closed outline found in the drawing (its units).
#[derive(Debug, Clone)]
struct Loop {
    layer: String,
    entities: String,
    vertices: Vec<([f64; 2], f64)>,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The closed outlines among `paths`: closed polylines and circles as they are, the open
/// curves of each layer joined end to end. Open curves left over are an error only if no
/// closed outline is found (see [`choose`]); a branch (three or more ends at one point) is
/// an error at once.
fn closed_loops(paths: &[Path2], unit: DxfUnit) -> Result<Vec<Loop>, Fault> {
    let tol = tolerance(paths);
    let mut loops = Vec::new();
    let mut open: Vec<usize> = Vec::new();
    for (i, p) in paths.iter().enumerate() {
        if p.closed {
            loops.push(Loop {
                layer: p.layer.clone(),
                entities: p.name.clone(),
                vertices: p.v.clone(),
            });
        } else if p.v.len() >= 3 && dist(p.start(), p.end()) <= tol {
            // Closed by repeating its first vertex.
            let mut v = p.v.clone();
            v.pop();
            loops.push(Loop {
                layer: p.layer.clone(),
                entities: p.name.clone(),
                vertices: v,
            });
        } else if p.v.len() >= 2 && dist(p.start(), p.end()) > tol {
            open.push(i);
        }
        // A single vertex or a zero-length curve adds nothing.
    }
    let (joined, _) = join(paths, &open, tol, unit)?;
    loops.extend(joined);
    Ok(loops)
}

/// 10⁻⁶ of the extent of all curve ends (drawing units).
fn tolerance(paths: &[Path2]) -> f64 {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in paths {
        for (q, _) in &p.v {
            b[0] = b[0].min(q[0]);
            b[1] = b[1].min(q[1]);
            b[2] = b[2].max(q[0]);
            b[3] = b[3].max(q[1]);
        }
    }
    let extent = (b[2] - b[0]).max(b[3] - b[1]);
    if extent.is_finite() {
        1e-6 * extent
    } else {
        0.0
    }
}

/// An end of an open path: (path index into `paths`, `true` for its end, the point).
type End = (usize, bool, [f64; 2]);

/// Joins the open paths `open` into closed loops, per layer. Returns the loops and the
/// chains left open (each with its two free ends).
fn join(
    paths: &[Path2],
    open: &[usize],
    tol: f64,
    unit: DxfUnit,
) -> Result<(Vec<Loop>, Vec<Vec<usize>>), Fault> {
    // Ends sorted by x; ends within `tol` (and on the same layer) are one node.
    let mut ends: Vec<End> = Vec::with_capacity(2 * open.len());
    for &i in open {
        ends.push((i, false, paths[i].start()));
        ends.push((i, true, paths[i].end()));
    }
    let n = ends.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| ends[a].2[0].total_cmp(&ends[b].2[0]));
    for (k, &a) in order.iter().enumerate() {
        for &b in &order[k + 1..] {
            if ends[b].2[0] - ends[a].2[0] > tol {
                break;
            }
            if dist(ends[a].2, ends[b].2) <= tol
                && same_layer(&paths[ends[a].0].layer, &paths[ends[b].0].layer)
            {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra] = rb;
            }
        }
    }
    let node: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
    let mut at_node: std::collections::HashMap<usize, Vec<usize>> = Default::default();
    for (i, &nd) in node.iter().enumerate() {
        at_node.entry(nd).or_default().push(i);
    }
    // A branch: three or more curve ends at one point.
    let mut branches: Vec<&Vec<usize>> = at_node.values().filter(|v| v.len() > 2).collect();
    branches.sort_by_key(|v| v[0]);
    if let Some(v) = branches.first() {
        let names: Vec<String> = v.iter().map(|&e| paths[ends[e].0].name.clone()).collect();
        return Err((
            format!("layer {:?}", paths[ends[v[0]].0].layer),
            "curves joined end to end, two ends at each point",
            format!(
                "{} curve ends at {}: {}",
                v.len(),
                point(ends[v[0]].2, unit),
                names.join(", ")
            ),
        ));
    }
    // Walk the chains: from each unvisited path, follow both ways. `ends[2k]` is the
    // start of `open[k]`, `ends[2k + 1]` its end.
    let other_at = |e: usize| -> Option<usize> {
        at_node
            .get(&node[e])
            .and_then(|v| v.iter().copied().find(|&x| x != e))
    };
    let mut seen = vec![false; open.len()];
    let mut loops = Vec::new();
    let mut chains = Vec::new();
    for k0 in 0..open.len() {
        if seen[k0] {
            continue;
        }
        // Forward from the path's end.
        let mut seq: Vec<(usize, bool)> = vec![(open[k0], false)]; // (path, reversed)
        seen[k0] = true;
        let mut cur = 2 * k0 + 1;
        let mut closed = false;
        while let Some(e) = other_at(cur) {
            let k = e / 2;
            if k == k0 {
                closed = true;
                break;
            }
            if seen[k] {
                break;
            }
            seen[k] = true;
            let rev = e % 2 == 1; // entered at its end: walk it backwards
            seq.push((open[k], rev));
            cur = if rev { 2 * k } else { 2 * k + 1 };
        }
        if !closed {
            // Backward from the first path's start.
            let mut cur = 2 * k0;
            while let Some(e) = other_at(cur) {
                let k = e / 2;
                if seen[k] {
                    break;
                }
                seen[k] = true;
                let rev = e % 2 == 0; // entered at its start going backwards
                seq.insert(0, (open[k], rev));
                cur = if rev { 2 * k + 1 } else { 2 * k };
            }
            chains.push(seq.iter().map(|s| s.0).collect());
            continue;
        }
        let mut v = Vec::new();
        for &(p, rev) in &seq {
            let mut pv = if rev {
                paths[p].reversed()
            } else {
                paths[p].v.clone()
            };
            pv.pop();
            v.extend(pv);
        }
        let first = &paths[seq[0].0];
        let entities = if seq.len() == 1 {
            first.name.clone()
        } else {
            format!("{} curves joined from {}", seq.len(), first.name)
        };
        loops.push(Loop {
            layer: first.layer.clone(),
            entities,
            vertices: v,
        });
    }
    Ok((loops, chains))
}

fn point(p: [f64; 2], unit: DxfUnit) -> String {
    format!("({}, {}) {}", fmt(p[0]), fmt(p[1]), unit.name())
}

fn fmt(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// The one loop to use, or why there is none.
fn choose(
    mut loops: Vec<Loop>,
    paths: &[Path2],
    layer: Option<&str>,
    unit: DxfUnit,
) -> Result<Loop, Fault> {
    let place = match layer {
        Some(l) => format!("layer {l:?}"),
        None => "the drawing".to_string(),
    };
    match loops.len() {
        1 => Ok(loops.remove(0)),
        0 if paths.is_empty() => Err((
            place,
            "a closed outline of LINE, ARC, CIRCLE, LWPOLYLINE or POLYLINE entities",
            "no such entity (model space)".into(),
        )),
        0 => Err((place, "a closed outline", no_loop(paths, unit))),
        n => {
            let names: Vec<String> = loops
                .iter()
                .map(|l| {
                    let b = extent(&l.vertices);
                    let what = if layer.is_some() {
                        l.entities.clone()
                    } else {
                        format!("{} on layer {:?}", l.entities, l.layer)
                    };
                    format!(
                        "{what} ({} × {} {})",
                        fmt(b[2] - b[0]),
                        fmt(b[3] - b[1]),
                        unit.name()
                    )
                })
                .collect();
            Err((
                place,
                if layer.is_some() {
                    "exactly one closed outline (put the others on another layer)"
                } else {
                    "exactly one closed outline (name its layer with layer = \"…\")"
                },
                format!("{n}: {}", names.join("; ")),
            ))
        }
    }
}

/// Why no closed outline: the open chains and the narrowest gap between free ends.
fn no_loop(paths: &[Path2], unit: DxfUnit) -> String {
    let tol = tolerance(paths);
    let open: Vec<usize> = (0..paths.len())
        .filter(|&i| {
            !paths[i].closed
                && paths[i].v.len() >= 2
                && dist(paths[i].start(), paths[i].end()) > tol
        })
        .collect();
    let chains = match join(paths, &open, tol, unit) {
        Ok((_, c)) => c,
        Err((_, _, found)) => return found,
    };
    if chains.is_empty() {
        return "no open curve either (only points or zero-length curves)".into();
    }
    // Free ends of each chain: the ends not shared with another path of the chain.
    let mut free: Vec<(usize, [f64; 2], String)> = Vec::new();
    for (c, chain) in chains.iter().enumerate() {
        let all: Vec<(usize, [f64; 2])> = chain
            .iter()
            .flat_map(|&p| [(p, paths[p].start()), (p, paths[p].end())])
            .collect();
        for (i, &(p, q)) in all.iter().enumerate() {
            let shared = all
                .iter()
                .enumerate()
                .any(|(j, &(_, r))| j != i && dist(q, r) <= tol);
            if !shared {
                free.push((c, q, paths[p].name.clone()));
            }
        }
    }
    let mut best: Option<(f64, usize, usize)> = None;
    for i in 0..free.len() {
        for j in i + 1..free.len() {
            let d = dist(free[i].1, free[j].1);
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, i, j));
            }
        }
    }
    let list: Vec<String> = chains
        .iter()
        .map(|c| {
            if c.len() == 1 {
                paths[c[0]].name.clone()
            } else {
                format!("{} curves from {}", c.len(), paths[c[0]].name)
            }
        })
        .collect();
    let mut s = format!(
        "{} open chain{} ({})",
        chains.len(),
        if chains.len() == 1 { "" } else { "s" },
        list.join("; ")
    );
    if let Some((d, i, j)) = best {
        s.push_str(&format!(
            ": the nearest free ends are {} {} apart: {} at {} and {} at {} (ends closer than {} {} are joined)",
            fmt(d),
            unit.name(),
            free[i].2,
            point(free[i].1, unit),
            free[j].2,
            point(free[j].1, unit),
            fmt(tol),
            unit.name()
        ));
    }
    s
}

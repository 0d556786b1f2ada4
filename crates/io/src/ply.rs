//! PLY reader and writers.
//!
//! The reader is written by hand rather than with `ply-rs-bw`: that crate's default element is a
//! string-keyed map per vertex, which is far too slow (and memory hungry) for the millions of
//! points of a tunnel scan. This parser streams over a `BufReader`, decodes only x/y/z and the
//! optional intensity at precomputed byte offsets, reads fixed-size binary records in chunks,
//! and skips everything else (extra properties, extra elements, list properties) without
//! materialising it.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::path::Path;

use crate::{check_finite, check_len, sink, CellRecord, IoError, PointTable, Sink};

/// Longest header line accepted, bytes (guards against a binary file with no newline).
const MAX_HEADER_LINE: u64 = 64 * 1024;
/// Bytes per read when decoding fixed-size binary records.
const CHUNK_BYTES: usize = 256 * 1024;

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Decodes one value; `b` must hold at least `self.size()` bytes (callers slice exactly).
    fn decode(self, b: &[u8], big: bool) -> f64 {
        fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
            let mut a = [0u8; N];
            let n = N.min(b.len());
            a[..n].copy_from_slice(&b[..n]);
            a
        }
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let a = arr::<$n>(b);
                f64::from(if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                })
            }};
        }
        match self {
            Scalar::I8 => num!(i8, 1),
            Scalar::U8 => num!(u8, 1),
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

impl Element {
    /// Record size in bytes if no property is a list.
    fn fixed_size(&self) -> Option<usize> {
        self.props.iter().try_fold(0usize, |acc, p| match p.kind {
            Kind::Scalar(s) => Some(acc + s.size()),
            Kind::List { .. } => None,
        })
    }

    /// Smallest possible binary record size (lists counted as empty).
    fn min_binary_size(&self) -> u64 {
        self.props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => s.size() as u64,
                Kind::List { count, .. } => count.size() as u64,
            })
            .sum()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the first data byte.
    data_offset: u64,
    /// Number of header lines (the `end_header` line included).
    lines: usize,
}

fn header_err(path: &Path, line: usize, expected: &str, found: &str) -> IoError {
    IoError::PlyHeader {
        path: path.to_path_buf(),
        line,
        expected: expected.to_string(),
        found: found.to_string(),
    }
}

/// Reads one line (up to `MAX_HEADER_LINE` bytes); `None` at end of file.
fn read_header_line<R: BufRead>(reader: &mut R, buf: &mut Vec<u8>) -> io::Result<Option<usize>> {
    buf.clear();
    let n = reader
        .by_ref()
        .take(MAX_HEADER_LINE)
        .read_until(b'\n', buf)?;
    if n == 0 {
        return Ok(None);
    }
    Ok(Some(n))
}

const TYPE_LIST: &str =
    "a ply scalar type (char, uchar, short, ushort, int, uint, float, double, int8, uint8, \
     int16, uint16, int32, uint32, float32, float64)";

fn parse_header<R: BufRead>(path: &Path, reader: &mut R) -> Result<Header, IoError> {
    let mut buf = Vec::new();
    let mut offset = 0u64;
    let mut line_no = 0usize;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(n) = read_header_line(reader, &mut buf).map_err(|e| IoError::io(path, e))? else {
            if line_no == 0 {
                return Err(IoError::empty(path));
            }
            return Err(header_err(path, line_no + 1, "end_header", "end of file"));
        };
        offset += n as u64;
        line_no += 1;
        let text = String::from_utf8_lossy(&buf);
        let text = text.trim_end_matches(['\n', '\r']);
        if line_no == 1 {
            if text != "ply" {
                return Err(header_err(path, 1, "\"ply\" magic line", text));
            }
            continue;
        }
        let toks: Vec<&str> = text.split_whitespace().collect();
        match toks.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                let enc = match toks.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLe,
                    Some("binary_big_endian") => Encoding::BinaryBe,
                    _ => {
                        return Err(header_err(
                            path,
                            line_no,
                            "format ascii|binary_little_endian|binary_big_endian 1.0",
                            text,
                        ))
                    }
                };
                if toks.len() != 3 || !toks[2].starts_with('1') {
                    return Err(header_err(path, line_no, "ply format version 1.0", text));
                }
                encoding = Some(enc);
            }
            Some("element") => {
                let count = match (toks.len(), toks.get(2).and_then(|c| c.parse::<u64>().ok())) {
                    (3, Some(c)) => c,
                    _ => {
                        return Err(header_err(
                            path,
                            line_no,
                            "element <name> <non-negative count>",
                            text,
                        ))
                    }
                };
                elements.push(Element {
                    name: toks[1].to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(header_err(
                        path,
                        line_no,
                        "an element line before the first property",
                        text,
                    ));
                };
                let (kind, name) = if toks.get(1) == Some(&"list") {
                    if toks.len() != 5 {
                        return Err(header_err(
                            path,
                            line_no,
                            "property list <count type> <item type> <name>",
                            text,
                        ));
                    }
                    let count = Scalar::parse(toks[2])
                        .filter(|s| s.is_integer())
                        .ok_or_else(|| {
                            header_err(
                                path,
                                line_no,
                                "an integer ply type for the list count",
                                text,
                            )
                        })?;
                    let item = Scalar::parse(toks[3])
                        .ok_or_else(|| header_err(path, line_no, TYPE_LIST, text))?;
                    (Kind::List { count, item }, toks[4])
                } else {
                    if toks.len() != 3 {
                        return Err(header_err(path, line_no, "property <type> <name>", text));
                    }
                    let s = Scalar::parse(toks[1])
                        .ok_or_else(|| header_err(path, line_no, TYPE_LIST, text))?;
                    (Kind::Scalar(s), toks[2])
                };
                el.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            Some("end_header") => {
                let Some(encoding) = encoding else {
                    return Err(header_err(
                        path,
                        line_no,
                        "a format line before end_header",
                        text,
                    ));
                };
                return Ok(Header {
                    encoding,
                    elements,
                    data_offset: offset,
                    lines: line_no,
                });
            }
            Some(_) => {
                return Err(header_err(
                    path,
                    line_no,
                    "format, comment, obj_info, element, property or end_header",
                    text,
                ))
            }
        }
    }
}

/// Where the wanted vertex properties live.
struct VertexLayout {
    /// Property indices of x, y, z.
    xyz: [usize; 3],
    /// Property index of the intensity, if any.
    intensity: Option<usize>,
}

fn vertex_layout(path: &Path, el: &Element) -> Result<VertexLayout, IoError> {
    let find = |name: &str| {
        el.props
            .iter()
            .position(|p| p.name == name && matches!(p.kind, Kind::Scalar(_)))
    };
    let mut xyz = [0usize; 3];
    for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
        *slot = find(name).ok_or_else(|| IoError::MissingProperty {
            path: path.to_path_buf(),
            element: el.name.clone(),
            property: name.to_string(),
        })?;
    }
    let intensity = find("intensity").or_else(|| find("scalar_intensity"));
    Ok(VertexLayout { xyz, intensity })
}

/// Reads until `buf` is full or end of file; returns the number of bytes read.
fn read_full<R: Read>(reader: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Reads a PLY file (ascii, binary little-endian or binary big-endian).
///
/// Needs an element `vertex` with scalar properties `x`, `y`, `z` (any scalar type, metres);
/// an `intensity` (or `scalar_intensity`) property is returned as `f32`. Properties may come in
/// any order; other properties and elements (lists included, e.g. `face`) are skipped.
/// Elements after `vertex` are not read.
///
/// Errors: [`IoError::Empty`] for an empty file or zero vertices, [`IoError::PlyHeader`] for a
/// malformed header (unknown type, bad format line…), [`IoError::MissingProperty`] when x/y/z
/// are absent, [`IoError::Truncated`] (byte offset) when binary data ends early or a count
/// claims more data than the file holds, [`IoError::PlyAscii`] (line) for bad ascii data,
/// [`IoError::NonFinite`] (vertex index) for NaN/∞ coordinates.
pub fn read_ply(path: &Path) -> Result<PointTable, IoError> {
    sink::collect(path, |s| read_ply_file(path, s))
}

/// The vertex count of a PLY header (a progress hint), `None` if unreadable.
pub(crate) fn count_hint(path: &Path) -> Option<u64> {
    let file = File::open(path).ok()?;
    let header = parse_header(path, &mut BufReader::new(file)).ok()?;
    header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .map(|e| e.count)
}

pub(crate) fn read_ply_file(path: &Path, sink: &mut Sink) -> Result<(), IoError> {
    let (file, file_len) = crate::guard::open(path)?;
    read_ply_stream(
        path,
        BufReader::with_capacity(CHUNK_BYTES, file),
        file_len,
        sink,
    )
}

/// Reads PLY from any buffered source of `file_len` bytes into `sink`.
pub(crate) fn read_ply_stream<R: BufRead>(
    path: &Path,
    mut reader: R,
    file_len: u64,
    sink: &mut Sink,
) -> Result<(), IoError> {
    if file_len == 0 {
        return Err(IoError::empty(path));
    }
    let header = parse_header(path, &mut reader)?;
    let Some(vi) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(header_err(
            path,
            header.lines,
            "an \"element vertex <count>\" line before end_header",
            "end_header",
        ));
    };
    let layout = vertex_layout(path, &header.elements[vi])?;
    if header.elements[vi].count == 0 {
        return Err(IoError::empty(path));
    }
    let available = file_len.saturating_sub(header.data_offset);
    match header.encoding {
        Encoding::Ascii => read_ascii(path, reader, &header, vi, &layout, available, sink),
        Encoding::BinaryLe | Encoding::BinaryBe => {
            read_binary(path, reader, &header, vi, &layout, available, sink)
        }
    }
}

/// Declares the vertex stream to the sink, reserving only what the file can actually hold.
fn begin(
    sink: &mut Sink,
    count: u64,
    available: u64,
    min_record: u64,
    intensity: bool,
) -> Result<(), IoError> {
    sink.begin(intensity, count.min(available / min_record.max(1)))
}

fn push_point(path: &Path, sink: &mut Sink, p: [f64; 3], i: Option<f64>) -> Result<(), IoError> {
    sink.push(path, p, i.map(|v| v as f32))
}

fn truncated(path: &Path, offset: u64, expected: String) -> IoError {
    IoError::Truncated {
        path: path.to_path_buf(),
        offset,
        expected,
        found: "end of file".to_string(),
    }
}

fn read_binary<R: BufRead>(
    path: &Path,
    mut reader: R,
    header: &Header,
    vi: usize,
    layout: &VertexLayout,
    available: u64,
    sink: &mut Sink,
) -> Result<(), IoError> {
    let big = header.encoding == Encoding::BinaryBe;
    // Up-front check: do the elements up to and including `vertex` fit in the file at all?
    let mut need = 0u64;
    for el in &header.elements[..=vi] {
        let size = el.min_binary_size();
        let el_need = el.count.saturating_mul(size);
        if need.saturating_add(el_need) > available {
            return Err(IoError::Truncated {
                path: path.to_path_buf(),
                offset: header.data_offset + need.min(available),
                expected: format!(
                    "{} {} records of at least {} bytes ({} bytes)",
                    el.count, el.name, size, el_need
                ),
                found: format!(
                    "{} bytes before end of file",
                    available.saturating_sub(need)
                ),
            });
        }
        need += el_need;
    }

    let mut pos = header.data_offset;
    for el in &header.elements[..vi] {
        skip_binary_element(path, &mut reader, el, big, &mut pos)?;
    }

    let el = &header.elements[vi];
    begin(
        sink,
        el.count,
        available,
        el.min_binary_size(),
        layout.intensity.is_some(),
    )?;
    match el.fixed_size() {
        Some(rs) => {
            let rs = rs.max(1);
            // Byte offsets and types of x, y, z, intensity inside a record.
            let mut offs = Vec::with_capacity(el.props.len());
            let mut acc = 0usize;
            for p in &el.props {
                offs.push(acc);
                if let Kind::Scalar(s) = p.kind {
                    acc += s.size();
                }
            }
            let field = |k: usize| {
                let ty = match el.props[k].kind {
                    Kind::Scalar(s) => s,
                    Kind::List { item, .. } => item,
                };
                (offs[k], ty)
            };
            let fx = field(layout.xyz[0]);
            let fy = field(layout.xyz[1]);
            let fz = field(layout.xyz[2]);
            let fi = layout.intensity.map(field);
            let dec = |rec: &[u8], (o, t): (usize, Scalar)| {
                rec.get(o..o + t.size())
                    .map_or(f64::NAN, |b| t.decode(b, big))
            };

            let per_chunk = (CHUNK_BYTES / rs).max(1) as u64;
            let mut buf = vec![0u8; per_chunk as usize * rs];
            let mut index = 0u64;
            while index < el.count {
                let n = per_chunk.min(el.count - index) as usize;
                let want = &mut buf[..n * rs];
                let got = read_full(&mut reader, want).map_err(|e| IoError::io(path, e))?;
                if got < want.len() {
                    let full = (got / rs) as u64;
                    return Err(truncated(
                        path,
                        pos + got as u64,
                        format!(
                            "{} bytes for vertex record {} of {}",
                            rs,
                            index + full,
                            el.count
                        ),
                    ));
                }
                for rec in want.chunks_exact(rs) {
                    let p = [dec(rec, fx), dec(rec, fy), dec(rec, fz)];
                    let i = fi.map(|f| dec(rec, f));
                    push_point(path, sink, p, i)?;
                    index += 1;
                }
                pos += want.len() as u64;
            }
        }
        None => {
            let mut vals = vec![0f64; el.props.len()];
            for index in 0..el.count {
                read_binary_record(path, &mut reader, el, big, &mut pos, index, Some(&mut vals))?;
                let p = [
                    vals[layout.xyz[0]],
                    vals[layout.xyz[1]],
                    vals[layout.xyz[2]],
                ];
                let i = layout.intensity.map(|k| vals[k]);
                push_point(path, sink, p, i)?;
            }
        }
    }
    Ok(())
}

fn skip_binary_element<R: BufRead>(
    path: &Path,
    reader: &mut R,
    el: &Element,
    big: bool,
    pos: &mut u64,
) -> Result<(), IoError> {
    match el.fixed_size() {
        Some(rs) => {
            let n = el.count.saturating_mul(rs as u64);
            let copied = io::copy(&mut reader.by_ref().take(n), &mut io::sink())
                .map_err(|e| IoError::io(path, e))?;
            if copied < n {
                return Err(truncated(
                    path,
                    *pos + copied,
                    format!("{} {} records of {} bytes", el.count, el.name, rs),
                ));
            }
            *pos += n;
        }
        None => {
            for index in 0..el.count {
                read_binary_record(path, reader, el, big, pos, index, None)?;
            }
        }
    }
    Ok(())
}

/// Reads one binary record property by property (needed when it has list properties).
/// Scalar values are stored in `vals` (indexed like `el.props`) when given.
fn read_binary_record<R: BufRead>(
    path: &Path,
    reader: &mut R,
    el: &Element,
    big: bool,
    pos: &mut u64,
    index: u64,
    mut vals: Option<&mut [f64]>,
) -> Result<(), IoError> {
    let mut b = [0u8; 8];
    for (k, p) in el.props.iter().enumerate() {
        let mut read_one = |s: Scalar, what: &str, pos: &mut u64| -> Result<f64, IoError> {
            let want = &mut b[..s.size()];
            let got = read_full(reader, want).map_err(|e| IoError::io(path, e))?;
            if got < want.len() {
                return Err(truncated(
                    path,
                    *pos + got as u64,
                    format!(
                        "{} bytes of {} {:?} in {} record {}",
                        s.size(),
                        what,
                        p.name,
                        el.name,
                        index
                    ),
                ));
            }
            *pos += want.len() as u64;
            Ok(s.decode(want, big))
        };
        match p.kind {
            Kind::Scalar(s) => {
                let v = read_one(s, "property", pos)?;
                if let Some(vals) = vals.as_deref_mut() {
                    vals[k] = v;
                }
            }
            Kind::List { count, item } => {
                let at = *pos;
                let n = read_one(count, "list count", pos)?;
                if n < 0.0 {
                    return Err(IoError::Truncated {
                        path: path.to_path_buf(),
                        offset: at,
                        expected: format!("a non-negative list count for {:?}", p.name),
                        found: format!("{n}"),
                    });
                }
                let n = (n as u64).saturating_mul(item.size() as u64);
                let copied = io::copy(&mut reader.by_ref().take(n), &mut io::sink())
                    .map_err(|e| IoError::io(path, e))?;
                if copied < n {
                    return Err(truncated(
                        path,
                        *pos + copied,
                        format!(
                            "{} bytes of list {:?} in {} record {}",
                            n, p.name, el.name, index
                        ),
                    ));
                }
                *pos += n;
            }
        }
    }
    Ok(())
}

/// Whitespace-separated token stream over the ascii data section, with line numbers.
struct Tokens<R> {
    reader: R,
    line: Vec<u8>,
    at: usize,
    line_no: usize,
}

impl<R: BufRead> Tokens<R> {
    /// Returns the byte range of the next token in `self.line`, or `None` at end of file.
    fn next(&mut self) -> io::Result<Option<(usize, usize)>> {
        loop {
            while self.at < self.line.len() && self.line[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
            if self.at < self.line.len() {
                let start = self.at;
                while self.at < self.line.len() && !self.line[self.at].is_ascii_whitespace() {
                    self.at += 1;
                }
                return Ok(Some((start, self.at)));
            }
            self.line.clear();
            self.at = 0;
            if self.reader.read_until(b'\n', &mut self.line)? == 0 {
                return Ok(None);
            }
            self.line_no += 1;
        }
    }

    fn text(&self, (a, b): (usize, usize)) -> &[u8] {
        &self.line[a..b]
    }
}

fn read_ascii<R: BufRead>(
    path: &Path,
    reader: R,
    header: &Header,
    vi: usize,
    layout: &VertexLayout,
    available: u64,
    sink: &mut Sink,
) -> Result<(), IoError> {
    let mut toks = Tokens {
        reader,
        line: Vec::new(),
        at: 0,
        line_no: header.lines,
    };
    for el in &header.elements[..vi] {
        // A record of no property is no text: its count, which the file need not back with
        // any byte (the fuzzer's 555 555 555 took 10 s to count through), is passed over.
        if el.props.is_empty() {
            continue;
        }
        for index in 0..el.count {
            ascii_record(path, &mut toks, el, index, None)?;
        }
    }
    let el = &header.elements[vi];
    // Each ascii value takes at least two bytes (a digit and a separator).
    begin(
        sink,
        el.count,
        available,
        2 * el.props.len() as u64,
        layout.intensity.is_some(),
    )?;
    let mut vals = vec![0f64; el.props.len()];
    for index in 0..el.count {
        ascii_record(path, &mut toks, el, index, Some(&mut vals))?;
        let p = [
            vals[layout.xyz[0]],
            vals[layout.xyz[1]],
            vals[layout.xyz[2]],
        ];
        let i = layout.intensity.map(|k| vals[k]);
        push_point(path, sink, p, i)?;
    }
    Ok(())
}

fn ascii_record<R: BufRead>(
    path: &Path,
    toks: &mut Tokens<R>,
    el: &Element,
    index: u64,
    mut vals: Option<&mut [f64]>,
) -> Result<(), IoError> {
    for (k, p) in el.props.iter().enumerate() {
        let mut number = |what: &str| -> Result<f64, IoError> {
            let expected = || format!("a number for {what} {:?} of {} {}", p.name, el.name, index);
            let Some(r) = toks.next().map_err(|e| IoError::io(path, e))? else {
                return Err(IoError::PlyAscii {
                    path: path.to_path_buf(),
                    line: toks.line_no + 1,
                    expected: expected(),
                    found: "end of file".to_string(),
                });
            };
            let raw = toks.text(r);
            std::str::from_utf8(raw)
                .ok()
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| IoError::PlyAscii {
                    path: path.to_path_buf(),
                    line: toks.line_no,
                    expected: expected(),
                    found: String::from_utf8_lossy(raw).into_owned(),
                })
        };
        match p.kind {
            Kind::Scalar(_) => {
                let v = number("property")?;
                if let Some(vals) = vals.as_deref_mut() {
                    vals[k] = v;
                }
            }
            Kind::List { .. } => {
                let n = number("list count")?;
                if !(n >= 0.0 && n.fract() == 0.0) {
                    return Err(IoError::PlyAscii {
                        path: path.to_path_buf(),
                        line: toks.line_no,
                        expected: format!("a non-negative integer list count for {:?}", p.name),
                        found: format!("{n}"),
                    });
                }
                for _ in 0..(n as u64) {
                    if toks.next().map_err(|e| IoError::io(path, e))?.is_none() {
                        return Err(IoError::PlyAscii {
                            path: path.to_path_buf(),
                            line: toks.line_no + 1,
                            expected: format!(
                                "{n} list items for {:?} of {} {}",
                                p.name, el.name, index
                            ),
                            found: "end of file".to_string(),
                        });
                    }
                }
            }
        }
    }
    Ok(())
}

fn check_all_finite<'a>(
    path: &Path,
    pts: impl Iterator<Item = &'a [f64; 3]>,
) -> Result<(), IoError> {
    for (i, p) in pts.enumerate() {
        check_finite(path, i as u64, p)?;
    }
    Ok(())
}

fn create(path: &Path) -> Result<BufWriter<File>, IoError> {
    File::create(path)
        .map(|f| BufWriter::with_capacity(CHUNK_BYTES, f))
        .map_err(|e| IoError::io(path, e))
}

/// Writes points as a binary little-endian PLY: element `vertex` with `double x, y, z` (metres).
///
/// Errors: [`IoError::NonFinite`] if a coordinate is NaN/∞ (nothing is written then),
/// [`IoError::Io`] on write failure.
pub fn write_points_ply(path: &Path, xyz: &[[f64; 3]]) -> Result<(), IoError> {
    check_all_finite(path, xyz.iter())?;
    let mut w = create(path)?;
    let run = |w: &mut BufWriter<File>| -> io::Result<()> {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment cutmap-io points, metres\n\
             element vertex {}\nproperty double x\nproperty double y\nproperty double z\n\
             end_header\n",
            xyz.len()
        )?;
        for p in xyz {
            for c in p {
                w.write_all(&c.to_le_bytes())?;
            }
        }
        w.flush()
    };
    run(&mut w).map_err(|e| IoError::io(path, e))
}

/// RGB colour for a cell class: 0 within = green, 1 under = red, 2 over = blue,
/// 3 not yet excavated = grey, other = white.
pub(crate) fn class_colour(class: u8) -> [u8; 3] {
    match class {
        0 => [60, 180, 75],
        1 => [230, 25, 75],
        2 => [0, 130, 200],
        3 => [160, 160, 160],
        _ => [255, 255, 255],
    }
}

/// Writes classified cells as a binary little-endian PLY that CloudCompare opens.
///
/// Element `vertex` with, in order: `double x, y, z` (metres), `double chainage` (metres),
/// `uchar class`, `float delta, delta_centre` (metres: the mean of the cell's points, and
/// of its centre), `uint hits` (points counted), `uchar score` (occupancy) and `uchar red,
/// green, blue` coloured by class (0 within = (60,180,75), 1 under = (230,25,75), 2 over =
/// (0,130,200), 3 not yet excavated = (160,160,160), other = white). 49 bytes per cell.
///
/// Errors: [`IoError::NonFinite`] if x/y/z is NaN/∞ (nothing is written then),
/// [`IoError::Io`] on write failure.
pub fn write_cells_ply(path: &Path, cells: &[CellRecord]) -> Result<(), IoError> {
    for (i, c) in cells.iter().enumerate() {
        check_finite(path, i as u64, &[c.x, c.y, c.z])?;
    }
    let mut w = create(path)?;
    let run = |w: &mut BufWriter<File>| -> io::Result<()> {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\n\
             comment cutmap-io classified cells, lengths in metres\n\
             comment class 0 within, 1 under, 2 over, 3 not yet excavated\n\
             element vertex {}\n\
             property double x\nproperty double y\nproperty double z\n\
             property double chainage\nproperty uchar class\n\
             property float delta\nproperty float delta_centre\n\
             property uint hits\nproperty uchar score\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\n\
             end_header\n",
            cells.len()
        )?;
        let mut rec = [0u8; 49];
        for c in cells {
            rec[0..8].copy_from_slice(&c.x.to_le_bytes());
            rec[8..16].copy_from_slice(&c.y.to_le_bytes());
            rec[16..24].copy_from_slice(&c.z.to_le_bytes());
            rec[24..32].copy_from_slice(&c.chainage.to_le_bytes());
            rec[32] = c.class;
            rec[33..37].copy_from_slice(&c.delta.to_le_bytes());
            rec[37..41].copy_from_slice(&c.delta_centre.to_le_bytes());
            rec[41..45].copy_from_slice(&c.hits.to_le_bytes());
            rec[45] = c.score;
            rec[46..49].copy_from_slice(&class_colour(c.class));
            w.write_all(&rec)?;
        }
        w.flush()
    };
    run(&mut w).map_err(|e| IoError::io(path, e))
}

/// Writes classified points as a binary little-endian PLY that CloudCompare opens.
///
/// Element `vertex` with, in order: `double x, y, z` (metres), `uchar class` (0 within,
/// 1 under, 2 over, 3 not yet excavated, as in [`CellRecord::class`]), `float delta` (signed
/// deviation δ from design, metres, > 0 beyond the outline) and `uchar red, green, blue`
/// coloured by class as in [`write_cells_ply`]. 32 bytes per point.
///
/// Errors: [`IoError::LengthMismatch`] if `class` or `delta` is not one per point,
/// [`IoError::NonFinite`] if x/y/z is NaN/∞ (nothing is written then), [`IoError::Io`] on
/// write failure.
pub fn write_classified_points_ply(
    path: &Path,
    xyz: &[[f64; 3]],
    class: &[u8],
    delta: &[f32],
) -> Result<(), IoError> {
    check_len(path, "class", xyz.len(), class.len())?;
    check_len(path, "delta", xyz.len(), delta.len())?;
    check_all_finite(path, xyz.iter())?;
    let mut w = create(path)?;
    let run = |w: &mut BufWriter<File>| -> io::Result<()> {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\n\
             comment cutmap-io classified points, lengths in metres\n\
             comment class 0 within, 1 under, 2 over, 3 not yet excavated\n\
             element vertex {}\n\
             property double x\nproperty double y\nproperty double z\n\
             property uchar class\nproperty float delta\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\n\
             end_header\n",
            xyz.len()
        )?;
        let mut rec = [0u8; 32];
        for ((p, &c), &d) in xyz.iter().zip(class).zip(delta) {
            rec[0..8].copy_from_slice(&p[0].to_le_bytes());
            rec[8..16].copy_from_slice(&p[1].to_le_bytes());
            rec[16..24].copy_from_slice(&p[2].to_le_bytes());
            rec[24] = c;
            rec[25..29].copy_from_slice(&d.to_le_bytes());
            rec[29..32].copy_from_slice(&class_colour(c));
            w.write_all(&rec)?;
        }
        w.flush()
    };
    run(&mut w).map_err(|e| IoError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_decode_all_types() {
        assert_eq!(Scalar::I8.decode(&[0xff], false), -1.0);
        assert_eq!(Scalar::U8.decode(&[0xff], false), 255.0);
        assert_eq!(Scalar::I16.decode(&[0xff, 0xfe], true), -2.0);
        assert_eq!(Scalar::U16.decode(&[0x01, 0x02], false), 513.0);
        assert_eq!(Scalar::I32.decode(&(-7i32).to_be_bytes(), true), -7.0);
        assert_eq!(Scalar::U32.decode(&7u32.to_le_bytes(), false), 7.0);
        assert_eq!(Scalar::F32.decode(&1.5f32.to_be_bytes(), true), 1.5);
        assert_eq!(Scalar::F64.decode(&(-2.25f64).to_le_bytes(), false), -2.25);
        // Short slices never panic.
        assert_eq!(Scalar::F64.decode(&[], false), 0.0);
    }

    #[test]
    fn type_aliases() {
        for (a, b) in [
            ("char", "int8"),
            ("uchar", "uint8"),
            ("short", "int16"),
            ("ushort", "uint16"),
            ("int", "int32"),
            ("uint", "uint32"),
            ("float", "float32"),
            ("double", "float64"),
        ] {
            assert_eq!(Scalar::parse(a), Scalar::parse(b));
            assert!(Scalar::parse(a).is_some());
        }
        assert!(Scalar::parse("flaot").is_none());
    }

    #[test]
    fn colours() {
        assert_eq!(class_colour(0), [60, 180, 75]);
        assert_eq!(class_colour(1), [230, 25, 75]);
        assert_eq!(class_colour(2), [0, 130, 200]);
        assert_eq!(class_colour(3), [160, 160, 160]);
        assert_eq!(class_colour(9), [255, 255, 255]);
    }
}

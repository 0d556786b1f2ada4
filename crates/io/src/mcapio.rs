//! ROS 2 bags in MCAP: a hand-written, bounds-checked MCAP record walker (zstd or
//! uncompressed chunks; lz4 chunks are reported as an error) that hands on every message, and
//! the point-cloud reader on top of it (`sensor_msgs/msg/PointCloud2`, decoded by
//! [`crate::ros2`]). The `mcap` crate is used for writing only ([`crate::ros2`]'s recorder).

use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Read;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use crate::ros2::pointcloud2::CloudLayout;
use crate::ros2::MsgType;
use crate::{sink, IoError, PointTable, Sink};

/// One PointCloud2 message of a bag: one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct McapScan {
    /// The channel's topic, e.g. `/lidar/points`.
    pub topic: String,
    /// The header's `frame_id`.
    pub frame_id: String,
    /// Message log time, nanoseconds (as recorded by the bag).
    pub log_time_ns: u64,
    /// The scan's points (finite, metres, in `frame_id`); NaN points (no return) dropped.
    pub points: PointTable,
}

fn merr(path: &Path, at: String, expected: impl Into<String>, found: impl Into<String>) -> IoError {
    IoError::malformed(path, "mcap", at, expected, found)
}

/// Reads every `sensor_msgs/msg/PointCloud2` message of an MCAP file, concatenated in file
/// order (see [`read_mcap_scans`] to keep the scans apart). Messages on other schemas are
/// skipped. Fields `x`, `y`, `z` (any PointField datatype) are required; a field `intensity`
/// is returned as `f32`. Points with a NaN coordinate (no return, `is_dense = false`) are
/// skipped.
///
/// Errors: [`IoError::Malformed`] (naming the message index, topic and CDR byte offset, or
/// the MCAP record that is malformed), [`IoError::NonFinite`] for ±∞,
/// [`IoError::Empty`] if there is no point at all.
pub fn read_mcap(path: &Path) -> Result<PointTable, IoError> {
    sink::collect(path, |s| read_mcap_file(path, s))
}

/// Reads every PointCloud2 message of an MCAP file as one scan each, in file order.
///
/// Errors: as [`read_mcap`]; [`IoError::Empty`] if the bag holds no PointCloud2 message.
pub fn read_mcap_scans(path: &Path) -> Result<Vec<McapScan>, IoError> {
    let bytes = crate::guard::read_all(path, u64::MAX)?;
    let mut scans = Vec::new();
    for_each_cloud(path, &bytes, &mut |meta, cloud| {
        let mut t = PointTable::default();
        let mut f = |chunk: PointTable| -> Result<(), IoError> {
            t = chunk;
            Ok(())
        };
        let mut s = Sink::new(usize::MAX, &mut f, &|_| {});
        emit(path, &cloud, &mut s)?;
        s.finish()?;
        scans.push(McapScan {
            topic: meta.topic,
            frame_id: cloud.frame_id.clone(),
            log_time_ns: meta.log_time,
            points: t,
        });
        Ok(())
    })?;
    if scans.is_empty() {
        return Err(IoError::empty(path));
    }
    Ok(scans)
}

pub(crate) fn read_mcap_file(path: &Path, sink: &mut Sink) -> Result<(), IoError> {
    let bytes = crate::guard::read_all(path, u64::MAX)?;
    read_mcap_bytes(path, &bytes, sink)
}

/// Reads an in-memory MCAP into `sink`; a chunk never spans two messages.
pub(crate) fn read_mcap_bytes(path: &Path, bytes: &[u8], sink: &mut Sink) -> Result<(), IoError> {
    for_each_cloud(path, bytes, &mut |_, cloud| {
        emit(path, &cloud, sink)?;
        sink.flush()
    })
}

/// Where a point cloud came from: its topic and log time.
struct Meta {
    topic: String,
    log_time: u64,
}

/// One message as the walker finds it, borrowed from the file (or its decompressed chunk).
pub(crate) struct RawMessage<'a> {
    /// 0-based index of the message in the file.
    pub(crate) index: usize,
    pub(crate) topic: &'a str,
    /// The channel's schema name (`""` for a channel without a schema).
    pub(crate) schema_name: &'a str,
    pub(crate) encoding: &'a str,
    pub(crate) sequence: u32,
    pub(crate) log_time: u64,
    pub(crate) publish_time: u64,
    pub(crate) data: &'a [u8],
}

/// A bounds-checked little-endian reader over one record body.
struct Rec<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Rec<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.b.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }

    fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|s| u16::from_le_bytes([s[0], s[1]]))
    }

    fn u32(&mut self) -> Option<u32> {
        self.take(4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    fn u64(&mut self) -> Option<u64> {
        self.take(8)
            .map(|s| u64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]))
    }

    /// A u32-length-prefixed string.
    fn string(&mut self) -> Option<String> {
        let n = self
            .take(4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))?;
        let s = self.take(usize::try_from(n).ok()?)?;
        Some(String::from_utf8_lossy(s).into_owned())
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = self.b.get(self.pos..).unwrap_or(&[]);
        self.pos = self.b.len();
        s
    }
}

/// Schemas and channels seen so far, the running message index, and how the walk ends.
#[derive(Default)]
struct State {
    /// Schema id → name.
    schemas: HashMap<u16, String>,
    /// Channel id → (topic, schema id, message encoding).
    channels: HashMap<u16, (String, u16, String)>,
    messages: usize,
    /// A file cut short is not an error ([`crate::ros2::read_log`]): the walk stops at the
    /// last whole record.
    tolerant: bool,
    /// Where the data ended without a footer (the end of the last whole record).
    cut: Option<u64>,
    /// Byte offset in the file of the slice being walked (a streamed record's start).
    base: u64,
}

/// Calls `f` with every message of an in-memory MCAP file, in file order. Returns where the
/// file was cut short: `Some(offset)` if it ends without a footer (after its last whole
/// record at `offset`), `None` if it ends with a footer and the closing magic.
///
/// `tolerant`: a partial last record (a recorder killed mid-write) ends the walk there
/// instead of being an error; so does a missing or partial closing magic. Either way, a
/// whole record that is malformed is an error naming the file and its byte offset.
pub(crate) fn walk_messages(
    path: &Path,
    bytes: &[u8],
    tolerant: bool,
    f: &mut dyn FnMut(RawMessage<'_>) -> Result<(), IoError>,
) -> Result<Option<u64>, IoError> {
    if tolerant && bytes.len() < crate::MCAP_MAGIC.len() && crate::MCAP_MAGIC.starts_with(bytes) {
        return Ok(Some(0));
    }
    if bytes.is_empty() {
        return Err(IoError::empty(path));
    }
    if !bytes.starts_with(crate::MCAP_MAGIC) {
        return Err(merr(
            path,
            "byte offset 0".into(),
            "the MCAP magic \\x89MCAP0\\r\\n",
            format!("{:02x?}", &bytes[..bytes.len().min(8)]),
        ));
    }
    let mut st = State {
        tolerant,
        ..State::default()
    };
    // Guard against a panic in the record parser on corrupt input (as for LAZ).
    let run = || walk(path, bytes, 8, None, &mut st, f);
    match catch_unwind(AssertUnwindSafe(run)) {
        Ok(r) => r?,
        Err(panic) => {
            let found = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a decoder panic".to_string());
            return Err(merr(path, "data".into(), "a well-formed MCAP file", found));
        }
    }
    Ok(st.cut)
}

/// [`walk_messages`] (tolerant) over a file read record by record: memory holds one
/// top-level record (a chunk, or one unchunked message) at a time, so a recording of any
/// length replays in bounded memory. Each record is checked against the memory budget.
pub(crate) fn walk_messages_stream(
    path: &Path,
    r: &mut dyn Read,
    size: u64,
    f: &mut dyn FnMut(RawMessage<'_>) -> Result<(), IoError>,
) -> Result<Option<u64>, IoError> {
    let io = |e| IoError::io(path, e);
    // Reads as much of `buf` as the file holds; how much.
    let fill = |r: &mut dyn Read, buf: &mut [u8]| -> Result<usize, IoError> {
        let mut n = 0;
        while n < buf.len() {
            match r.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io(e)),
            }
        }
        Ok(n)
    };
    let mut magic = [0u8; 8];
    let n = fill(r, &mut magic)?;
    if n < 8 && crate::MCAP_MAGIC.starts_with(&magic[..n]) {
        // Empty, or cut inside the magic: a recorder stopped before its first record.
        return Ok(Some(0));
    }
    if magic != *crate::MCAP_MAGIC {
        return Err(merr(
            path,
            "byte offset 0".into(),
            "the MCAP magic \\x89MCAP0\\r\\n",
            format!("{:02x?}", &magic[..n]),
        ));
    }
    let mut st = State {
        tolerant: true,
        ..State::default()
    };
    let mut pos: u64 = 8;
    let mut rec = Vec::new();
    loop {
        let mut h = [0u8; 9];
        let n = fill(r, &mut h)?;
        if n < 9 {
            return Ok(Some(pos)); // no footer: the file ends after its last whole record
        }
        let len = u64::from_le_bytes([h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]]);
        if len > size.saturating_sub(pos + 9) {
            return Ok(Some(pos)); // a partial last record: a recorder stopped mid-write
        }
        if h[0] == 0x02 {
            // Footer: the closing magic must follow.
            std::io::copy(&mut r.take(len), &mut std::io::sink()).map_err(io)?;
            let mut m = [0u8; 8];
            let k = fill(r, &mut m)?;
            return Ok((k < 8 || m != *crate::MCAP_MAGIC).then_some(pos + 9 + len));
        }
        crate::guard::check_budget(
            path,
            format!("record at byte offset {pos}"),
            "an MCAP record",
            len + 9,
        )?;
        rec.clear();
        rec.extend_from_slice(&h);
        rec.resize(9 + len as usize, 0);
        let got = fill(r, &mut rec[9..])?;
        if got < len as usize {
            return Ok(Some(pos));
        }
        st.base = pos;
        let run = || walk(path, &rec, 0, None, &mut st, f);
        match catch_unwind(AssertUnwindSafe(run)) {
            Ok(res) => res?,
            Err(_) => {
                return Err(merr(
                    path,
                    format!("record at byte offset {pos}"),
                    "a well-formed MCAP record",
                    "a decoder panic",
                ))
            }
        }
        st.cut = None;
        pos += 9 + len;
    }
}

/// Calls `f` with every PointCloud2 message, parsed (messages on other schemas skipped).
fn for_each_cloud(
    path: &Path,
    bytes: &[u8],
    f: &mut dyn FnMut(Meta, CloudLayout<'_>) -> Result<(), IoError>,
) -> Result<(), IoError> {
    walk_messages(path, bytes, false, &mut |m| {
        if MsgType::from_ros_name(m.schema_name) != Some(MsgType::PointCloud2) {
            return Ok(());
        }
        let at = format!("message {} (topic {})", m.index, m.topic);
        if m.encoding != "cdr" {
            return Err(merr(
                path,
                at,
                "message encoding \"cdr\"",
                format!("{:?}", m.encoding),
            ));
        }
        // Every point must lie in the message's data, so the data length bounds the count.
        let cloud = CloudLayout::parse(m.data, u64::MAX).map_err(|e| {
            merr(
                path,
                format!("{at}, CDR byte offset {}", e.offset),
                format!(
                    "{} (field {}) in a sensor_msgs/msg/PointCloud2",
                    e.expected, e.field
                ),
                e.found,
            )
        })?;
        let meta = Meta {
            topic: m.topic.to_string(),
            log_time: m.log_time,
        };
        f(meta, cloud)
    })
    .map(|_| ())
}

/// Puts a cloud's points into `sink`: NaN points (no return) skipped, ±∞ an error.
fn emit(path: &Path, cloud: &CloudLayout<'_>, sink: &mut Sink) -> Result<(), IoError> {
    sink.begin(cloud.has_intensity(), cloud.points())?;
    cloud.try_for_each(|p, i| {
        if p.iter().any(|v| v.is_nan()) {
            return Ok(());
        }
        sink.push(path, p, i)
    })
}

/// Walks the records of `b` from `start` (the file, or one decompressed chunk whose file
/// offset is `chunk`). Our own walk and record parsing rather than the `mcap` crate's reader
/// and `parse_record`, which allocate the sizes that chunk, record and string headers claim
/// before checking them (found by fuzzing: a 1 kB file asked for 2^48 bytes, another for
/// 1.9 GB). Every length here is checked against the bytes really
/// there, and chunks are decompressed as a stream, so memory grows only with real data.
fn walk(
    path: &Path,
    b: &[u8],
    start: usize,
    chunk: Option<usize>,
    st: &mut State,
    f: &mut dyn FnMut(RawMessage<'_>) -> Result<(), IoError>,
) -> Result<(), IoError> {
    let base = st.base;
    let at = |pos: usize| match chunk {
        None => format!("record at byte offset {}", base + pos as u64),
        Some(c) => format!(
            "record at byte {pos} of the chunk at byte offset {}",
            base + c as u64
        ),
    };
    // In the file itself (not a chunk), a tolerant walk ends at a partial record.
    let cut_here = |st: &mut State, pos: usize| {
        if st.tolerant && chunk.is_none() {
            st.cut = Some(pos as u64);
            true
        } else {
            false
        }
    };
    let mut pos = start;
    while pos < b.len() {
        if chunk.is_none() && b.len() - pos == 8 && b[pos..] == *crate::MCAP_MAGIC {
            return Ok(()); // closing magic
        }
        let Some(h) = b.get(pos..pos + 9) else {
            if cut_here(st, pos) {
                return Ok(());
            }
            return Err(merr(
                path,
                at(pos),
                "a 9-byte record header (opcode, u64 length)",
                format!("{} bytes before the end", b.len() - pos),
            ));
        };
        let op = h[0];
        let len = u64::from_le_bytes([h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]]);
        let body = pos + 9;
        let left = (b.len() - body) as u64;
        if len > left {
            if cut_here(st, pos) {
                return Ok(());
            }
            return Err(merr(
                path,
                at(pos),
                format!("a record of at most {left} bytes (what is left)"),
                format!("a length of {len} bytes"),
            ));
        }
        let end = body + len as usize;
        let mut r = Rec {
            b: &b[body..end],
            pos: 0,
        };
        let bad = |what: &str| {
            merr(
                path,
                at(pos),
                format!("{what} inside the record's {len} bytes"),
                "a record too short for it",
            )
        };
        match op {
            0x02 if chunk.is_none() => {
                // Footer: the closing magic must follow (a tolerant walk notes its absence).
                if b.get(end..) != Some(crate::MCAP_MAGIC) {
                    cut_here(st, end);
                }
                return Ok(());
            }
            0x03 => {
                // Schema: id u16, name, encoding, data.
                let id = r.u16().ok_or_else(|| bad("a schema id"))?;
                let name = r.string().ok_or_else(|| bad("a schema name"))?;
                st.schemas.insert(id, name);
            }
            0x04 => {
                // Channel: id u16, schema id u16, topic, message encoding, metadata.
                let id = r.u16().ok_or_else(|| bad("a channel id"))?;
                let schema = r.u16().ok_or_else(|| bad("a schema id"))?;
                let topic = r.string().ok_or_else(|| bad("a channel topic"))?;
                let enc = r.string().ok_or_else(|| bad("a message encoding"))?;
                st.channels.insert(id, (topic, schema, enc));
            }
            0x05 => {
                // Message: channel id u16, sequence u32, log time u64, publish time u64, data.
                let channel_id = r.u16().ok_or_else(|| bad("a channel id"))?;
                let sequence = r.u32().ok_or_else(|| bad("a sequence number"))?;
                let log_time = r.u64().ok_or_else(|| bad("a log time"))?;
                let publish_time = r.u64().ok_or_else(|| bad("a publish time"))?;
                let index = st.messages;
                st.messages += 1;
                let Some((topic, schema, encoding)) = st.channels.get(&channel_id) else {
                    return Err(merr(
                        path,
                        format!("message {index}"),
                        "a channel record before its messages",
                        format!("unknown channel id {channel_id}"),
                    ));
                };
                f(RawMessage {
                    index,
                    topic,
                    schema_name: st.schemas.get(schema).map_or("", |s| s.as_str()),
                    encoding,
                    sequence,
                    log_time,
                    publish_time,
                    data: r.rest(),
                })?;
            }
            0x06 if chunk.is_none() => {
                // Chunk: start u64, end u64, uncompressed size u64, crc u32, compression,
                // records length u64, records.
                r.take(16).ok_or_else(|| bad("chunk start and end times"))?;
                let raw = r.u64().ok_or_else(|| bad("an uncompressed size"))?;
                r.take(4).ok_or_else(|| bad("a crc"))?;
                let comp = r.string().ok_or_else(|| bad("a compression name"))?;
                let n = r.u64().ok_or_else(|| bad("a records length"))?;
                let data = usize::try_from(n)
                    .ok()
                    .and_then(|n| r.take(n))
                    .ok_or_else(|| bad(&format!("{n} bytes of records")))?;
                let plain = decompress(path, pos, raw, &comp, data)?;
                walk(path, &plain, 0, Some(pos), st, f)?;
            }
            _ => {}
        }
        pos = end;
    }
    if chunk.is_none() {
        st.cut = Some(pos as u64);
    }
    Ok(())
}

fn decompress<'a>(
    path: &Path,
    pos: usize,
    uncompressed_size: u64,
    compression: &str,
    data: &'a [u8],
) -> Result<Cow<'a, [u8]>, IoError> {
    let at = || format!("chunk record at byte offset {pos}");
    let plain: Cow<[u8]> = match compression {
        "" => Cow::Borrowed(data),
        "zstd" => {
            // The stated size is what the decompressed chunk is allowed to grow to: a few
            // hundred kB of zstd can expand to gigabytes, so it must fit the budget first.
            crate::guard::check_budget(path, at(), "a decompressed chunk", uncompressed_size)?;
            let mut out = Vec::new();
            let mut dec = zstd::stream::read::Decoder::with_buffer(data)
                .map_err(|e| merr(path, at(), "zstd-compressed records", e.to_string()))?;
            (&mut dec)
                .take(uncompressed_size.saturating_add(1))
                .read_to_end(&mut out)
                .map_err(|e| merr(path, at(), "zstd-compressed records", e.to_string()))?;
            Cow::Owned(out)
        }
        other => {
            return Err(merr(
                path,
                at(),
                "chunk compression \"zstd\" or none",
                format!("{other:?}"),
            ))
        }
    };
    if plain.len() as u64 != uncompressed_size {
        let more = if plain.len() as u64 > uncompressed_size {
            "more than "
        } else {
            ""
        };
        return Err(merr(
            path,
            at(),
            format!(
                "{} uncompressed bytes (the chunk header)",
                uncompressed_size
            ),
            format!("{more}{} bytes", plain.len()),
        ));
    }
    Ok(plain)
}

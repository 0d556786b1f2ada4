//! MCAP logs of ROS 2 messages: an append-only recorder that survives a kill -9, a reader
//! of every message of any MCAP file that tolerates a file cut short, and a whole-file
//! writer.
//!
//! The recorder writes unchunked records (the `mcap` crate's `Writer` with
//! `use_chunks(false)`) straight to the file, with no buffer in between: when
//! [`Recorder::append`] returns, the message is in the operating system's hands and a killed
//! process loses nothing of it (a power cut can, until [`Recorder::sync`]). A file that was
//! being written when the process died has no summary and no footer, and possibly half a
//! record at its end; [`read_log`] returns every whole message before that and says where the
//! file stops. Files rotate when they pass a size; each finished file has its summary
//! (schemas, channels, statistics) and footer, so any MCAP reader reads it.
//!
//! Reading goes through the crate's own bounds-checked MCAP walker (see `mcapio.rs`), not
//! the `mcap` crate's reader, which allocates what record headers claim before checking.

use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, ErrorKind};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{McapError, WriteOptions, Writer};

use super::keys::MsgType;
use crate::IoError;

/// One message of an MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    /// The channel's topic.
    pub topic: String,
    /// The channel's schema name (`sensor_msgs/msg/PointCloud2`; empty without a schema).
    pub schema_name: String,
    /// The channel's message encoding (`cdr` for ROS 2).
    pub message_encoding: String,
    /// The message's sequence number as recorded.
    pub sequence: u32,
    /// When the message was logged, nanoseconds.
    pub log_time_ns: u64,
    /// When the message was published, nanoseconds.
    pub publish_time_ns: u64,
    /// The serialized message (CDR with its encapsulation header, for ROS 2).
    pub data: Vec<u8>,
}

/// What reading an MCAP file found beside its messages.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogEnd {
    /// The file ended before its footer (a recorder killed mid-write): byte offset where the
    /// last complete record ended; the messages before it were all returned.
    pub cut_short_at: Option<u64>,
}

/// Calls `f` with every message of an MCAP file in file order (chunked zstd or
/// unchunked; the existing walker's bounds checks and the memory guard apply). A file cut
/// short (no footer, a partial last record) is not an error: it returns the messages
/// before the cut and says where. Errors name the file and byte offset.
///
/// The file is read whole (it must fit `--memory-limit`); an error from `f` stops the read
/// and is returned.
pub fn read_log(
    path: &Path,
    f: &mut dyn FnMut(LogMessage) -> Result<(), IoError>,
) -> Result<LogEnd, IoError> {
    let (file, size) = crate::guard::open(path)?;
    let mut r = std::io::BufReader::with_capacity(1 << 20, file);
    let cut = crate::mcapio::walk_messages_stream(path, &mut r, size, &mut |m| {
        f(LogMessage {
            topic: m.topic.to_string(),
            schema_name: m.schema_name.to_string(),
            message_encoding: m.encoding.to_string(),
            sequence: m.sequence,
            log_time_ns: m.log_time,
            publish_time_ns: m.publish_time,
            data: m.data.to_vec(),
        })
    })?;
    Ok(LogEnd { cut_short_at: cut })
}

/// The `mcap` crate's errors as this crate's: I/O errors keep their kind.
fn werr(path: &Path, e: McapError) -> IoError {
    match e {
        McapError::Io(source) => IoError::io(path, source),
        other => IoError::io(path, std::io::Error::other(other.to_string())),
    }
}

impl LogPosition {
    /// The number of a recorder's file (`live-000012.mcap` → 12), if it has one.
    pub fn file_number(&self) -> Option<u64> {
        let stem = self.file.strip_suffix(".mcap")?;
        let digits = &stem[stem.rfind('-')? + 1..];
        (digits.len() >= 6 && digits.bytes().all(|b| b.is_ascii_digit()))
            .then(|| digits.parse().ok())
            .flatten()
    }

    /// Recording order: by file number (numerically: `live-1000000` follows
    /// `live-999999`), then index; a file without a number sorts by name, first.
    pub fn order_key(&self) -> (u64, &str, u64) {
        match self.file_number() {
            Some(n) => (n, "", self.index),
            None => (0, self.file.as_str(), self.index),
        }
    }
}

/// Where a message went: file name (no folder) and its 0-based index in that file.
/// Not `Ord`: compare with [`LogPosition::order_key`] (by name, `live-1000000` would sort
/// before `live-999999`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LogPosition {
    /// File name, e.g. `live-000003.mcap`.
    pub file: String,
    /// 0-based index of the message in that file.
    pub index: u64,
}

/// The schemas and channels written to one file, by type and by (topic, type).
#[derive(Default)]
struct Ids {
    schemas: HashMap<MsgType, u16>,
    channels: HashMap<(String, MsgType), u16>,
}

impl Ids {
    /// The channel of `topic` with `ty`, added to the file (with its schema) on first use.
    fn channel<W: std::io::Write + std::io::Seek>(
        &mut self,
        w: &mut Writer<W>,
        topic: &str,
        ty: MsgType,
    ) -> Result<u16, McapError> {
        if let Some(&id) = self.channels.get(&(topic.to_string(), ty)) {
            return Ok(id);
        }
        let schema = match self.schemas.get(&ty) {
            Some(&id) => id,
            None => {
                let id = w.add_schema(ty.ros_name(), "ros2msg", ty.schema_text().as_bytes())?;
                self.schemas.insert(ty, id);
                id
            }
        };
        let id = w.add_channel(schema, topic, "cdr", &BTreeMap::new())?;
        self.channels.insert((topic.to_string(), ty), id);
        Ok(id)
    }
}

/// The file a recorder is writing.
struct Current {
    name: String,
    path: PathBuf,
    writer: Writer<File>,
    /// A second handle on the same open file, for its size and for fsync.
    handle: File,
    ids: Ids,
    messages: u64,
}

impl Current {
    /// Writes the summary and footer, then fsyncs.
    fn finish(mut self) -> Result<(), IoError> {
        self.writer.finish().map_err(|e| werr(&self.path, e))?;
        self.handle
            .sync_all()
            .map_err(|e| IoError::io(&self.path, e))
    }
}

/// An append-only MCAP recorder: files `<dir>/<prefix>-<000001>.mcap`, a new file when the
/// current one passes `rotate_bytes` (checked before each message: the file that passes it
/// is finished when the next message comes, or on `finish`). Unchunked records, each message written and flushed
/// to the OS before `append` returns (so a kill -9 loses nothing appended); `sync()` fsyncs
/// the current file; the footer/summary written on rotation and on `finish`. Opening a
/// folder that already has files continues with the next number (never overwrites).
///
/// Dropping a recorder without [`Recorder::finish`] still writes the current file's footer
/// (the `mcap` writer does so on drop), but ignores errors.
pub struct Recorder {
    dir: PathBuf,
    prefix: String,
    rotate_bytes: u64,
    /// Number of the next file to create.
    next: u64,
    current: Option<Current>,
    /// Next sequence number per topic, across files.
    sequences: HashMap<String, u32>,
}

impl Recorder {
    /// Opens a recorder in `dir` (created if missing) and creates its first file, numbered
    /// after the last `<prefix>-NNNNNN.mcap` already there.
    ///
    /// Errors: a prefix that is empty or holds a path separator, a folder that cannot be
    /// created or listed, a file that cannot be created.
    pub fn open(dir: &Path, prefix: &str, rotate_bytes: u64) -> Result<Recorder, IoError> {
        Self::open_from(dir, prefix, rotate_bytes, 1)
    }

    /// [`Recorder::open`], numbering the first file at least `first`: a reader that keeps
    /// positions (a map snapshot naming `live-000007.mcap#12`) must never see a later
    /// message under an earlier name, even if the folder's files were deleted meanwhile.
    pub fn open_from(
        dir: &Path,
        prefix: &str,
        rotate_bytes: u64,
        first: u64,
    ) -> Result<Recorder, IoError> {
        if prefix.is_empty() || prefix.contains(['/', '\\']) || prefix.starts_with('.') {
            return Err(IoError::io(
                dir,
                std::io::Error::new(
                    ErrorKind::InvalidInput,
                    format!(
                        "recorder prefix: expected a file name prefix without '/' or '\\' \
                         and not starting with '.', found {prefix:?}"
                    ),
                ),
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| IoError::io(dir, e))?;
        let last = Self::numbered_files(dir, prefix)?
            .last()
            .map_or(0, |(n, _)| *n);
        let mut r = Recorder {
            dir: dir.to_path_buf(),
            prefix: prefix.to_string(),
            rotate_bytes,
            next: (last + 1).max(first),
            current: None,
            sequences: HashMap::new(),
        };
        r.start_file()?;
        Ok(r)
    }

    /// Creates the next numbered file (never an existing one) and writes its MCAP header.
    fn start_file(&mut self) -> Result<(), IoError> {
        loop {
            let name = format!("{}-{:06}.mcap", self.prefix, self.next);
            let path = self.dir.join(&name);
            self.next += 1;
            let file = match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => f,
                // Another recorder took this number meanwhile: take the next.
                Err(e) if e.kind() == ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(IoError::io(&path, e)),
            };
            let handle = file.try_clone().map_err(|e| IoError::io(&path, e))?;
            let writer = WriteOptions::new()
                .use_chunks(false)
                .profile("ros2")
                .library(concat!("cutmap ", env!("CARGO_PKG_VERSION")))
                .create(file)
                .map_err(|e| werr(&path, e))?;
            self.current = Some(Current {
                name,
                path,
                writer,
                handle,
                ids: Ids::default(),
                messages: 0,
            });
            return Ok(());
        }
    }

    /// Appends one message (CDR bytes of `ty`) on `topic`; returns where it went. The
    /// message is in the file (in the OS's cache) when this returns. A current file that has
    /// passed `rotate_bytes` is finished first and the message starts the next file, so an
    /// error means the message was not recorded.
    pub fn append(
        &mut self,
        topic: &str,
        ty: MsgType,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<LogPosition, IoError> {
        if let Some(cur) = &self.current {
            let size = cur
                .handle
                .metadata()
                .map_err(|e| IoError::io(&cur.path, e))?
                .len();
            if cur.messages > 0 && size >= self.rotate_bytes {
                if let Some(done) = self.current.take() {
                    done.finish()?;
                }
            }
        }
        if self.current.is_none() {
            self.start_file()?;
        }
        let Some(cur) = self.current.as_mut() else {
            return Err(IoError::io(
                &self.dir,
                std::io::Error::other("recorder has no open file"),
            ));
        };
        let path = &cur.path;
        let channel_id = cur
            .ids
            .channel(&mut cur.writer, topic, ty)
            .map_err(|e| werr(path, e))?;
        let seq = self.sequences.entry(topic.to_string()).or_insert(0);
        let header = MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        cur.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| werr(path, e))?;
        cur.writer.flush().map_err(|e| werr(path, e))?;
        *seq = seq.wrapping_add(1);
        let pos = LogPosition {
            file: cur.name.clone(),
            index: cur.messages,
        };
        cur.messages += 1;
        Ok(pos)
    }

    /// Fsyncs the current file (its data, to the disk).
    pub fn sync(&mut self) -> Result<(), IoError> {
        match &self.current {
            Some(cur) => cur
                .handle
                .sync_data()
                .map_err(|e| IoError::io(&cur.path, e)),
            None => Ok(()),
        }
    }

    /// Writes the current file's summary and footer and fsyncs it.
    pub fn finish(mut self) -> Result<(), IoError> {
        match self.current.take() {
            Some(cur) => cur.finish(),
            None => Ok(()),
        }
    }

    /// The number the next file will take (a recorder reopened after a failure continues
    /// from it, never below).
    pub fn next_number(&self) -> u64 {
        self.next
    }

    /// Files of a recorder folder, in order.
    pub fn files(dir: &Path, prefix: &str) -> Result<Vec<PathBuf>, IoError> {
        Ok(Self::numbered_files(dir, prefix)?
            .into_iter()
            .map(|(_, p)| p)
            .collect())
    }

    /// The `<prefix>-<number>.mcap` files of `dir` (number of at least 6 digits), by number.
    pub fn numbered_files(dir: &Path, prefix: &str) -> Result<Vec<(u64, PathBuf)>, IoError> {
        let mut out = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(|e| IoError::io(dir, e))? {
            let entry = entry.map_err(|e| IoError::io(dir, e))?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            let number = name
                .strip_prefix(prefix)
                .and_then(|s| s.strip_prefix('-'))
                .and_then(|s| s.strip_suffix(".mcap"))
                .filter(|s| s.len() >= 6 && s.bytes().all(|b| b.is_ascii_digit()))
                .and_then(|s| s.parse::<u64>().ok());
            if let Some(n) = number {
                out.push((n, entry.path()));
            }
        }
        out.sort();
        Ok(out)
    }
}

/// Writes a whole MCAP file (chunked, zstd) of messages: for `cutmap simulate --mcap`.
///
/// One channel per (topic, type), schemas `ros2msg`, message encoding `cdr`, publish time
/// = log time, sequence numbers counted per topic from 0. The file is replaced if it exists.
pub fn write_mcap(
    path: &Path,
    messages: &[(String, MsgType, u64, Vec<u8>)],
) -> Result<(), IoError> {
    let file = File::create(path).map_err(|e| IoError::io(path, e))?;
    let mut w = WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("ros2")
        .library(concat!("cutmap ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| werr(path, e))?;
    let mut ids = Ids::default();
    let mut sequences: HashMap<&str, u32> = HashMap::new();
    for (topic, ty, log_time, data) in messages {
        let channel_id = ids.channel(&mut w, topic, *ty).map_err(|e| werr(path, e))?;
        let seq = sequences.entry(topic.as_str()).or_insert(0);
        let header = MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: *log_time,
            publish_time: *log_time,
        };
        *seq = seq.wrapping_add(1);
        w.write_to_known_channel(&header, data)
            .map_err(|e| werr(path, e))?;
    }
    w.finish().map_err(|e| werr(path, e))?;
    let buf = w.into_inner();
    let file = buf
        .into_inner()
        .map_err(|e| IoError::io(path, e.into_error()))?;
    file.sync_all().map_err(|e| IoError::io(path, e))
}

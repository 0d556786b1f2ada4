//! What the machine has told the mine (`[publish]`, docs/messages.md): every message, in
//! order, numbered from 1 on this state folder, appended to `<state>/outbox.jsonl` before
//! it is published — so a subscriber that missed some (a network cut, an office restart)
//! asks the machine's history queryable for everything after the last it has, and gets
//! the same bytes again.
//!
//! Bounded: past `outbox_rotate_mb` the file becomes `outbox.1.jsonl` (replacing the one
//! before), so the folder holds at most two files' worth; a subscriber away longer than
//! that has lost the oldest part, and is told so by the first seq it gets back.
//!
//! A crash can leave half a line at the end: it is cut off at the next start (the
//! message it was never went out: it was being written).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::{bail, Context, Result};

use cutmap_messages::{Body, Envelope, Origin};

use crate::config::PublishSettings;

/// The outbox's name in `--state DIR`.
pub const OUTBOX_FILE: &str = "outbox.jsonl";
/// The file before it.
pub const OUTBOX_OLD: &str = "outbox.1.jsonl";
/// At most this many messages answer one history query; the asker asks again after
/// the last.
pub const HISTORY_LIMIT: usize = 2_000;

/// Where a message goes once it is in the outbox (the Zenoh session's put).
pub type Sink = Box<dyn Fn(&str, &[u8]) + Send>;

/// The outbox of one state folder.
pub struct Outbox {
    dir: PathBuf,
    origin: Origin,
    file: File,
    bytes: u64,
    rotate_bytes: u64,
    last_seq: u64,
    sinks: Vec<Sink>,
    head: Arc<Mutex<Head>>,
}

/// The newest message (its seq and line), shared with the history queryable: a query for
/// nothing new, and `?last`, are answered without reading the files.
#[derive(Clone, Debug, Default)]
pub struct Head {
    /// Its seq (0: none yet).
    pub seq: u64,
    /// Its line, without the newline.
    pub line: Vec<u8>,
}

impl Outbox {
    /// Opens (or starts) the outbox of `dir`: the next message is numbered after the last
    /// one in it. An outbox of another origin is refused (one folder, one machine on one
    /// roadway).
    pub fn open(dir: &Path, s: &PublishSettings) -> Result<Outbox> {
        let path = dir.join(OUTBOX_FILE);
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let mut text = Vec::new();
        file.read_to_end(&mut text)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let whole = text.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        if whole < text.len() {
            tracing::warn!(target: "cutmap::live", "{}: {} bytes after the last whole line (a write cut off by a crash): cut off", path.display(), text.len() - whole);
            file.set_len(whole as u64)
                .with_context(|| format!("cannot cut {}", path.display()))?;
            file.seek(SeekFrom::End(0))?;
            text.truncate(whole);
        }
        let mut last = last_message(&path, &text);
        if last.is_none() {
            if let Ok(t) = std::fs::read(dir.join(OUTBOX_OLD)) {
                last = last_message(&dir.join(OUTBOX_OLD), &t);
            }
        }
        if let Some(e) = &last {
            if e.origin != s.origin {
                bail!(
                    "{}: the outbox is of {}, and [publish] names {}: one state folder is one machine on one roadway; give another --state",
                    path.display(),
                    e.origin,
                    s.origin
                );
            }
        }
        let head = Head {
            seq: last.as_ref().map_or(0, |e| e.seq),
            line: last.as_ref().map(Envelope::encode).unwrap_or_default(),
        };
        Ok(Outbox {
            dir: dir.to_path_buf(),
            origin: s.origin.clone(),
            file,
            bytes: whole as u64,
            rotate_bytes: s.outbox_rotate_bytes,
            last_seq: head.seq,
            sinks: Vec::new(),
            head: Arc::new(Mutex::new(head)),
        })
    }

    /// Sends every message from now on to `sink` too (beside any sink added before).
    pub fn add_sink(&mut self, sink: Sink) {
        self.sinks.push(sink);
    }

    /// The origin of its messages.
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// The last seq given.
    pub fn last_seq(&self) -> u64 {
        self.last_seq
    }

    /// The newest message, shared.
    pub fn head(&self) -> Arc<Mutex<Head>> {
        self.head.clone()
    }

    /// Numbers `body`, appends it, and publishes it. A message that cannot be appended is
    /// not published either, and its number is given to the next one: what went out is
    /// always in the outbox.
    pub fn push(&mut self, body: Body) -> Option<Envelope> {
        let e = Envelope::new(
            self.origin.clone(),
            self.last_seq + 1,
            crate::state::unix_now(),
            body,
        );
        let mut line = e.encode();
        line.push(b'\n');
        if self.bytes > 0 && self.bytes + line.len() as u64 > self.rotate_bytes {
            if let Err(err) = self.rotate() {
                tracing::error!(target: "cutmap::live", "cannot set the outbox aside: {err:#}");
            }
        }
        if let Err(err) = self.file.write_all(&line) {
            tracing::error!(target: "cutmap::live", "cannot append to {}: {err}: message {} not published", OUTBOX_FILE, e.seq);
            // Half a line would join the next one: cut back to the last whole line.
            if let Err(err) = self.file.set_len(self.bytes) {
                tracing::error!(target: "cutmap::live", "cannot cut {} back: {err}", OUTBOX_FILE);
            }
            return None;
        }
        self.bytes += line.len() as u64;
        self.last_seq = e.seq;
        line.pop();
        if let Ok(mut h) = self.head.lock() {
            h.seq = e.seq;
            h.line.clone_from(&line);
        }
        for sink in &self.sinks {
            sink(&e.key(), &line);
        }
        Some(e)
    }

    /// Puts the outbox on disk (with the map's snapshot).
    pub fn sync(&self) -> Result<()> {
        self.file
            .sync_data()
            .with_context(|| format!("cannot sync {}", self.dir.join(OUTBOX_FILE).display()))
    }

    fn rotate(&mut self) -> Result<()> {
        self.file.sync_data()?;
        std::fs::rename(self.dir.join(OUTBOX_FILE), self.dir.join(OUTBOX_OLD))?;
        self.file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(self.dir.join(OUTBOX_FILE))?;
        self.bytes = 0;
        Ok(())
    }
}

/// The last message of an outbox file's text that reads (whole lines; a line that does
/// not read is named and passed over).
fn last_message(path: &Path, text: &[u8]) -> Option<Envelope> {
    let whole = text.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    let lines: Vec<&[u8]> = text[..whole].split(|b| *b == b'\n').collect();
    for (i, line) in lines.iter().enumerate().rev() {
        if line.is_empty() {
            continue;
        }
        match decode_line(line) {
            Ok(e) => return Some(e),
            Err(err) => {
                tracing::warn!(target: "cutmap::live", "{}: line {}: {err:#}: passed over", path.display(), i + 1)
            }
        }
    }
    None
}

fn decode_line(line: &[u8]) -> Result<Envelope> {
    // The key is the envelope's own: a line is checked for its shape and version.
    #[derive(serde::Deserialize)]
    struct Key {
        site: String,
        roadway: String,
        machine: String,
        kind: String,
    }
    let k: Key = serde_json::from_slice(line).context("not a message of docs/messages.md")?;
    let key = Origin {
        site: k.site,
        roadway: k.roadway,
        machine: k.machine,
    }
    .key(&k.kind);
    Ok(Envelope::decode(&key, line)?)
}

/// The messages after `since` still in `dir`'s outbox, oldest first, at most
/// [`HISTORY_LIMIT`]. A line being written as this reads (the last, without its newline)
/// is left for the next query.
pub fn history(dir: &Path, since: u64) -> Result<Vec<Envelope>> {
    // Both files opened before either is read, the current one first: a rotation in
    // between renames the file this holds open, so no message falls between the two reads
    // (one read twice is passed over by its seq).
    let open = |name: &str| -> Result<Option<File>> {
        match File::open(dir.join(name)) {
            Ok(f) => Ok(Some(f)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("cannot open {}", dir.join(name).display())),
        }
    };
    let current = open(OUTBOX_FILE)?;
    let old = open(OUTBOX_OLD)?;
    let mut out = Vec::new();
    for (name, f) in [(OUTBOX_OLD, old), (OUTBOX_FILE, current)] {
        let Some(mut f) = f else { continue };
        let path = dir.join(name);
        let mut text = Vec::new();
        f.read_to_end(&mut text)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let whole = text.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        for (i, line) in text[..whole].split(|b| *b == b'\n').enumerate() {
            if line.is_empty() {
                continue;
            }
            // Only the seq first: most lines of a long outbox are before `since`.
            #[derive(serde::Deserialize)]
            struct Seq {
                seq: u64,
            }
            let Ok(seq) = serde_json::from_slice::<Seq>(line) else {
                tracing::warn!(target: "cutmap::live", "{}: line {}: not a message: passed over", path.display(), i + 1);
                continue;
            };
            if seq.seq <= since || out.last().is_some_and(|e: &Envelope| e.seq >= seq.seq) {
                continue;
            }
            match decode_line(line) {
                Ok(e) => out.push(e),
                Err(err) => {
                    tracing::warn!(target: "cutmap::live", "{}: line {}: {err:#}: passed over", path.display(), i + 1);
                    continue;
                }
            }
            if out.len() >= HISTORY_LIMIT {
                return Ok(out);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cutmap_messages::ScanSummary;

    fn settings(machine: &str, rotate: u64) -> PublishSettings {
        PublishSettings {
            origin: Origin::new("north", "r1", machine).unwrap(),
            outbox_rotate_bytes: rotate,
            mqtt: None,
        }
    }

    fn scan(n: u64) -> Body {
        Body::Scan(ScanSummary {
            map_scan: Some(n),
            outcome: "mapped".into(),
            ..Default::default()
        })
    }

    #[test]
    fn numbers_go_on_across_restarts_a_torn_line_and_a_rotation() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = Outbox::open(dir.path(), &settings("m", 1 << 20)).unwrap();
        for n in 1..=3 {
            assert_eq!(o.push(scan(n)).unwrap().seq, n);
        }
        drop(o);
        // A crash in the middle of the fourth line.
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.path().join(OUTBOX_FILE))
            .unwrap();
        f.write_all(b"{\"v\":1,\"site\":\"nor").unwrap();
        let mut o = Outbox::open(dir.path(), &settings("m", 600)).unwrap();
        assert_eq!(o.last_seq(), 3);
        // Small files: the outbox is set aside as it grows.
        for n in 4..=12 {
            assert_eq!(o.push(scan(n)).unwrap().seq, n);
        }
        assert!(dir.path().join(OUTBOX_OLD).is_file());
        let h = history(dir.path(), 0).unwrap();
        let seqs: Vec<u64> = h.iter().map(|e| e.seq).collect();
        // What the two files hold: a tail of 1..=12, in order, with no gap.
        assert_eq!(*seqs.last().unwrap(), 12);
        assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
        assert_eq!(
            history(dir.path(), 10)
                .unwrap()
                .iter()
                .map(|e| e.seq)
                .collect::<Vec<_>>(),
            vec![11, 12]
        );
        assert!(history(dir.path(), 12).unwrap().is_empty());
        // A line that does not read (a disk that filled up mid-line): passed over.
        let mut f = OpenOptions::new()
            .append(true)
            .open(dir.path().join(OUTBOX_FILE))
            .unwrap();
        f.write_all(b"{\"seq\":13,\"garbage\n").unwrap();
        drop(o);
        let mut o = Outbox::open(dir.path(), &settings("m", 600)).unwrap();
        assert_eq!(o.last_seq(), 12);
        assert_eq!(o.push(scan(13)).unwrap().seq, 13);
        assert_eq!(
            history(dir.path(), 11)
                .unwrap()
                .iter()
                .map(|e| e.seq)
                .collect::<Vec<_>>(),
            vec![12, 13]
        );
        assert_eq!(o.head().lock().unwrap().seq, 13);
        drop(o);
        // Another machine's names on the same folder.
        let e = Outbox::open(dir.path(), &settings("other", 1 << 20))
            .err()
            .unwrap();
        assert!(format!("{e:#}").contains("north/r1/m"), "{e:#}");
    }

    #[test]
    fn the_sink_gets_the_line_that_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = Outbox::open(dir.path(), &settings("m", 1 << 20)).unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        o.add_sink(Box::new(move |k, b| {
            tx.send((k.to_string(), b.to_vec())).unwrap()
        }));
        let e = o.push(scan(1)).unwrap();
        let (k, b) = rx.recv().unwrap();
        assert_eq!(k, "cutmap/v1/north/r1/m/scan");
        assert_eq!(Envelope::decode(&k, &b).unwrap(), e);
        assert_eq!(history(dir.path(), 0).unwrap(), vec![e]);
    }
}

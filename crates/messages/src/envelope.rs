//! A message on the wire: one JSON object, `{"v":1,"site":…,"roadway":…,"machine":…,
//! "seq":…,"time_unix_s":…,"kind":…,"body":{…}}`, under the key its origin and kind give.
//! JSON, not a binary encoding: a mine's telemetry systems, MQTT tools and a surveyor's
//! script read it as it is, and a section update of 20 windows is some 10 kB.

use serde::{Deserialize, Serialize};

use crate::body::Body;
use crate::origin::{Origin, VERSION};

/// Larger messages are refused before they are parsed (a 1 km window at 0.2 m sections
/// is some 3 MB).
pub const MAX_MESSAGE_BYTES: usize = 16 << 20;

/// The largest seq (a database's signed 64-bit integer holds it).
pub const MAX_SEQ: u64 = i64::MAX as u64;

/// A message with its origin and number.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// [`VERSION`].
    pub v: u32,
    /// Where it is from.
    #[serde(flatten)]
    pub origin: Origin,
    /// Its number in the machine's outbox, from 1, never reused on a state folder.
    pub seq: u64,
    /// When the machine made it, s since 1970 (the machine's clock).
    pub time_unix_s: f64,
    /// What it says.
    #[serde(flatten)]
    pub body: Body,
}

/// A message that cannot be taken.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// Not JSON of the envelope's shape.
    #[error("key {key}: byte {byte} (line {line}, column {column}): {message}")]
    Json {
        /// The key it came under.
        key: String,
        /// Line of the error, from 1.
        line: usize,
        /// Column, from 1.
        column: usize,
        /// Byte offset of the line's start plus the column (approximate for
        /// multi-line payloads).
        byte: usize,
        /// What serde_json found.
        message: String,
    },
    /// Another version of the message set.
    #[error("key {key}: message set version {found}, expected {VERSION}")]
    Version {
        /// The key.
        key: String,
        /// The `v` found.
        found: u32,
    },
    /// The key and the envelope disagree.
    #[error("key {key}: {message}")]
    Mismatch {
        /// The key.
        key: String,
        /// What disagrees.
        message: String,
    },
    /// Too large.
    #[error("key {key}: {found} bytes, more than the {MAX_MESSAGE_BYTES} a message may have")]
    TooLarge {
        /// The key.
        key: String,
        /// Its size.
        found: usize,
    },
}

impl Envelope {
    /// A message of this version.
    pub fn new(origin: Origin, seq: u64, time_unix_s: f64, body: Body) -> Envelope {
        Envelope {
            v: VERSION,
            origin,
            seq,
            time_unix_s,
            body,
        }
    }

    /// The key it travels under.
    pub fn key(&self) -> String {
        self.origin.key(self.body.kind())
    }

    /// One line of JSON (no newline in it).
    pub fn encode(&self) -> Vec<u8> {
        // Every field is a number, a string, a bool or a sequence of them: it encodes.
        serde_json::to_vec(self).unwrap_or_else(|e| unreachable!("an envelope encodes: {e}"))
    }

    /// Reads a message that came under `key`, and checks that the key, the version, the
    /// origin's names and the seq agree with it.
    pub fn decode(key: &str, bytes: &[u8]) -> Result<Envelope, DecodeError> {
        let k = || key.to_string();
        if bytes.len() > MAX_MESSAGE_BYTES {
            return Err(DecodeError::TooLarge {
                key: k(),
                found: bytes.len(),
            });
        }
        // The version first, so a v2 message is named as one, not as a field error.
        #[derive(Deserialize)]
        struct V {
            v: u32,
        }
        let json_err = |e: serde_json::Error| {
            let byte = line_start(bytes, e.line()) + e.column().saturating_sub(1);
            DecodeError::Json {
                key: k(),
                line: e.line(),
                column: e.column(),
                byte,
                message: e.to_string(),
            }
        };
        let v: V = serde_json::from_slice(bytes).map_err(json_err)?;
        if v.v != VERSION {
            return Err(DecodeError::Version {
                key: k(),
                found: v.v,
            });
        }
        let e: Envelope = serde_json::from_slice(bytes).map_err(json_err)?;
        let mismatch = |message: String| DecodeError::Mismatch { key: k(), message };
        e.origin.validate().map_err(|x| mismatch(x.to_string()))?;
        if e.seq == 0 || e.seq > MAX_SEQ {
            return Err(mismatch(format!(
                "seq {}: expected a number from 1 to {MAX_SEQ}",
                e.seq
            )));
        }
        if !e.time_unix_s.is_finite() {
            return Err(mismatch(format!(
                "time_unix_s {}: expected a finite time",
                e.time_unix_s
            )));
        }
        match &e.body {
            Body::Surface(s) => {
                s.rows().map_err(mismatch)?;
            }
            Body::Sections(u) => u.check_centrelines().map_err(mismatch)?,
            _ => {}
        }
        if e.key() != key {
            return Err(mismatch(format!(
                "the envelope is from {} of kind {}, which travels under {}",
                e.origin,
                e.body.kind(),
                e.key()
            )));
        }
        Ok(e)
    }
}

impl Envelope {
    /// Reads a message a machine answered under its history key
    /// (`cutmap/v1/<site>/<roadway>/<machine>/history`): the envelope must be that
    /// machine's, of any kind.
    pub fn decode_history(key: &str, bytes: &[u8]) -> Result<Envelope, DecodeError> {
        let mismatch = |message: String| DecodeError::Mismatch {
            key: key.to_string(),
            message,
        };
        let (origin, kind) = Origin::parse_key(key).map_err(mismatch)?;
        if kind != "history" {
            return Err(mismatch(format!(
                "a history answer comes under …/history, not …/{kind}"
            )));
        }
        #[derive(Deserialize)]
        struct Kind {
            kind: String,
        }
        let k: Kind = serde_json::from_slice(bytes).map_err(|e| DecodeError::Json {
            key: key.to_string(),
            line: e.line(),
            column: e.column(),
            byte: line_start(bytes, e.line()) + e.column().saturating_sub(1),
            message: e.to_string(),
        })?;
        if !["scan", "sections", "plan", "surface"].contains(&k.kind.as_str()) {
            return Err(mismatch(format!(
                "kind {:?}: expected scan, sections, plan or surface",
                k.kind
            )));
        }
        Envelope::decode(&origin.key(&k.kind), bytes)
    }
}

/// The byte offset where line `line` (from 1) starts.
fn line_start(bytes: &[u8], line: usize) -> usize {
    if line <= 1 {
        return 0;
    }
    bytes
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .nth(line - 2)
        .map_or(bytes.len(), |(i, _)| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{PlanEvent, ScanSummary, SectionsUpdate};
    use cutmap_core::engine::SectionReport;
    use proptest::prelude::*;

    fn origin() -> Origin {
        Origin::new("north", "r12", "ebz-7").unwrap()
    }

    proptest! {
        /// Every message reads back as itself, numbers to the last bit.
        #[test]
        fn a_message_round_trips(seq in 1u64..=MAX_SEQ, t in 0.0f64..4e9, a in proptest::num::f64::NORMAL,
                                 c in -1e4f64..1e4, n in 0u64..1_000_000, which in 0u8..3) {
            let body = match which {
                0 => Body::Scan(ScanSummary { map_scan: Some(n), stamp_ns: n as i64, outcome: "mapped".into(),
                    pose: Some([a, c, 0.0, 1.0, -2.0, 3.5]), chainage_m: Some(c), ..Default::default() }),
                1 => Body::Sections(SectionsUpdate { map_scan: n, from_m: c, to_m: c + 1.0,
                    sections: vec![SectionReport { chainage_from_m: c, design_area_m2: a.abs(), as_built_area_m2: Some(a), ..Default::default() }],
                    ..Default::default() }),
                _ => Body::Plan(PlanEvent { plan_id: n, phase: "approved".into(), min_clearance_m: Some(a), ..Default::default() }),
            };
            let e = Envelope::new(origin(), seq, t, body);
            let bytes = e.encode();
            prop_assert!(!bytes.contains(&b'\n'));
            prop_assert_eq!(Envelope::decode(&e.key(), &bytes).unwrap(), e);
        }
    }

    #[test]
    fn bad_messages_are_named() {
        let e = Envelope::new(origin(), 3, 1.0, Body::Scan(ScanSummary::default()));
        let good = String::from_utf8(e.encode()).unwrap();
        // Another key than the envelope's.
        let err = Envelope::decode("cutmap/v1/north/r13/ebz-7/scan", good.as_bytes()).unwrap_err();
        assert!(
            err.to_string()
                .contains("travels under cutmap/v1/north/r12/ebz-7/scan"),
            "{err}"
        );
        // Another version.
        let v2 = good.replacen("\"v\":1", "\"v\":2", 1);
        let err = Envelope::decode(&e.key(), v2.as_bytes()).unwrap_err();
        assert!(
            matches!(err, DecodeError::Version { found: 2, .. }),
            "{err}"
        );
        // A field of the wrong type, on the second line: line, column and byte.
        let bad = good.replacen("\"seq\":3", "\n\"seq\":\"three\"", 1);
        let err = Envelope::decode(&e.key(), bad.as_bytes()).unwrap_err();
        let DecodeError::Json { line, byte, .. } = &err else {
            panic!("{err}")
        };
        assert_eq!(*line, 2);
        assert!(*byte > good.find("\"seq\"").unwrap(), "{err}");
        // A field this version does not know (a later machine's): read, and ignored.
        let extra = good.replacen("\"points\":0", "\"points\":0,\"pointz\":1", 1);
        assert_eq!(Envelope::decode(&e.key(), extra.as_bytes()).unwrap(), e);
        // seq 0, a seq past a database's integers, and a name that is key structure.
        let zero = good.replacen("\"seq\":3", "\"seq\":0", 1);
        let err = Envelope::decode(&e.key(), zero.as_bytes()).unwrap_err();
        assert!(err.to_string().contains("seq 0"), "{err}");
        let huge = good.replacen("\"seq\":3", &format!("\"seq\":{}", u64::MAX), 1);
        assert!(Envelope::decode(&e.key(), huge.as_bytes()).is_err());
        let star = good.replacen("\"r12\"", "\"*\"", 1);
        assert!(Envelope::decode("cutmap/v1/north/*/ebz-7/scan", star.as_bytes()).is_err());
        assert!(Envelope::decode(&e.key(), b"").is_err());
        // A history answer: under the machine's history key, of that machine only.
        let o = origin();
        assert_eq!(
            Envelope::decode_history(&o.history_key(), good.as_bytes()).unwrap(),
            e
        );
        let other = Origin::new("north", "r12", "ebz-8").unwrap();
        assert!(Envelope::decode_history(&other.history_key(), good.as_bytes()).is_err());
        assert!(Envelope::decode_history(&o.key("scan"), good.as_bytes()).is_err());
        assert!(Envelope::decode(&e.key(), &[0xff, 0xfe]).is_err());
    }

    /// A section's centreline in the mine: read back to the bit; one line per section of
    /// two or more points, else named.
    #[test]
    fn centrelines_are_one_per_section() {
        let s = |a: f64| SectionReport {
            chainage_from_m: a,
            chainage_to_m: a + 1.0,
            ..Default::default()
        };
        let line = |a: f64| {
            vec![
                [5000.0 + a, 2000.125, -310.5],
                [5001.0 + a, 2000.125, -310.45],
            ]
        };
        let mut u = SectionsUpdate {
            map_scan: 4,
            from_m: 3.0,
            to_m: 5.0,
            sections: vec![s(3.0), s(4.0)],
            centrelines_mine: vec![line(3.0), line(4.0)],
            ..Default::default()
        };
        let e = Envelope::new(origin(), 3, 1.0, Body::Sections(u.clone()));
        assert_eq!(Envelope::decode(&e.key(), &e.encode()).unwrap(), e);
        u.centrelines_mine.pop();
        let e = Envelope::new(origin(), 3, 1.0, Body::Sections(u.clone()));
        let err = Envelope::decode(&e.key(), &e.encode()).unwrap_err();
        assert!(err.to_string().contains("1 lines for 2 sections"), "{err}");
        u.centrelines_mine = vec![line(3.0), vec![[1.0, 2.0, 3.0]]];
        let e = Envelope::new(origin(), 3, 1.0, Body::Sections(u.clone()));
        let err = Envelope::decode(&e.key(), &e.encode()).unwrap_err();
        assert!(
            err.to_string().contains("centrelines_mine[1]: 1 points"),
            "{err}"
        );
        // None (an older machine, a design not placed in the mine): no field at all.
        u.centrelines_mine.clear();
        let e = Envelope::new(origin(), 3, 1.0, Body::Sections(u));
        assert!(!String::from_utf8(e.encode())
            .unwrap()
            .contains("centrelines"));
    }
}

//! OMG CDR as ROS 2 puts it on the wire: a bounds-checked reader (both endiannesses, XCDR1
//! and plain XCDR2) and a little-endian XCDR1 writer.
//!
//! A serialized message starts with a 4-byte encapsulation header: `00 00` CDR big endian,
//! `00 01` CDR little endian (XCDR1, what rmw_zenoh, Fast DDS and Cyclone DDS send by
//! default), `00 06` / `00 07` plain CDR2 big / little endian; two option bytes follow.
//! Primitives are aligned to their size, counted from the end of that header; XCDR2 caps the
//! alignment at 4 (a `float64` after a `uint32` starts at the next multiple of 4, not 8).
//!
//! Every read names the field it is for, so an error reads
//! `CDR byte offset 212: field point_step: expected 4 bytes, found 2 bytes left`.

/// Where a message failed to decode: the byte offset (from the start of the serialized
/// message, encapsulation header included), the field, what was expected and what was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("CDR byte offset {offset}: field {field}: expected {expected}, found {found}")]
pub struct DecodeError {
    /// Byte offset from the start of the message (the encapsulation header is bytes 0..4).
    pub offset: usize,
    /// The field being read, as in the .msg definition (`header.frame_id`, `point_step`…).
    pub field: String,
    /// What the decoder expected there.
    pub expected: String,
    /// What it found.
    pub found: String,
}

impl DecodeError {
    /// A decode error at `offset` in `field`.
    pub fn new(
        offset: usize,
        field: impl Into<String>,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Self {
        DecodeError {
            offset,
            field: field.into(),
            expected: expected.into(),
            found: found.into(),
        }
    }
}

/// Size of the encapsulation header; alignment is counted from its end.
const ENCAPSULATION: usize = 4;

/// A bounds-checked CDR cursor over one serialized message. Reads borrow from the message
/// (a 10 MB point blob is a slice, not a copy).
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    b: &'a [u8],
    pos: usize,
    le: bool,
    /// Largest alignment: 8 for XCDR1, 4 for XCDR2.
    max_align: usize,
}

impl<'a> CdrReader<'a> {
    /// Reads the encapsulation header and returns a cursor just after it.
    pub fn new(bytes: &'a [u8]) -> Result<Self, DecodeError> {
        let Some(h) = bytes.get(..ENCAPSULATION) else {
            return Err(DecodeError::new(
                0,
                "encapsulation header",
                "4 bytes",
                format!("{} bytes", bytes.len()),
            ));
        };
        let (le, max_align) = match (h[0], h[1]) {
            (0, 0) => (false, 8),
            (0, 1) => (true, 8),
            (0, 6) => (false, 4),
            (0, 7) => (true, 4),
            (a, b) => {
                return Err(DecodeError::new(
                    0,
                    "encapsulation header",
                    "plain CDR (00 00 or 00 01) or plain CDR2 (00 06 or 00 07)",
                    format!("{a:02x} {b:02x}"),
                ))
            }
        };
        Ok(CdrReader {
            b: bytes,
            pos: ENCAPSULATION,
            le,
            max_align,
        })
    }

    /// Byte offset of the next read, from the start of the message.
    pub fn offset(&self) -> usize {
        self.pos
    }

    /// Bytes left after the cursor.
    pub fn remaining(&self) -> usize {
        self.b.len().saturating_sub(self.pos)
    }

    /// `true` for little-endian data (`00 01`, `00 07`).
    pub fn little_endian(&self) -> bool {
        self.le
    }

    /// An error at the cursor for `field`.
    pub fn error(
        &self,
        field: &str,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> DecodeError {
        DecodeError::new(self.pos, field, expected, found)
    }

    /// Skips the padding before a primitive of `size` bytes.
    fn align(&mut self, size: usize, field: &str) -> Result<(), DecodeError> {
        let a = size.min(self.max_align);
        let pad = (a - (self.pos - ENCAPSULATION) % a) % a;
        self.take(pad, field).map(|_| ())
    }

    /// The next `n` bytes, unaligned.
    pub fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8], DecodeError> {
        let left = self.remaining();
        if n > left {
            return Err(self.error(field, format!("{n} bytes"), format!("{left} bytes left")));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// An aligned primitive of `N` bytes, in the message's byte order, as little-endian bytes.
    fn prim<const N: usize>(&mut self, field: &str) -> Result<[u8; N], DecodeError> {
        self.align(N, field)?;
        let s = self.take(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if !self.le {
            a.reverse();
        }
        Ok(a)
    }

    /// A `uint8` (also `byte`, `char`).
    pub fn u8(&mut self, field: &str) -> Result<u8, DecodeError> {
        Ok(self.take(1, field)?[0])
    }

    /// A `bool`: one byte, 0 or 1 (any other value is an error).
    pub fn bool(&mut self, field: &str) -> Result<bool, DecodeError> {
        let at = self.pos;
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(DecodeError::new(at, field, "a bool 0 or 1", v.to_string())),
        }
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &str) -> Result<u32, DecodeError> {
        self.prim::<4>(field).map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &str) -> Result<i32, DecodeError> {
        self.prim::<4>(field).map(i32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &str) -> Result<f64, DecodeError> {
        self.prim::<8>(field).map(f64::from_le_bytes)
    }

    /// `N` consecutive `float64` (a fixed array such as `float64[36] covariance`).
    pub fn f64_array<const N: usize>(&mut self, field: &str) -> Result<[f64; N], DecodeError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// A sequence length whose elements take at least `min_elem_bytes` each: a length the
    /// remaining bytes cannot hold is an error here, before anyone allocates for it.
    pub fn seq_len(&mut self, field: &str, min_elem_bytes: usize) -> Result<usize, DecodeError> {
        let at = self.pos;
        let n = self.u32(field)? as usize;
        let need = n.saturating_mul(min_elem_bytes);
        if need > self.remaining() {
            return Err(DecodeError::new(
                at,
                field,
                format!(
                    "a sequence length whose {n} elements ({need} bytes at least) fit the \
                     message"
                ),
                format!("{} bytes left after the length", self.remaining()),
            ));
        }
        Ok(n)
    }

    /// A `string`: a `uint32` length counting the terminating NUL, the bytes, the NUL. A
    /// missing NUL (length 0, which some writers send for "") is accepted; invalid UTF-8 is
    /// an error.
    pub fn string(&mut self, field: &str) -> Result<String, DecodeError> {
        let n = self.seq_len(field, 1)?;
        let at = self.pos;
        let s = self.take(n, field)?;
        let s = s.strip_suffix(&[0]).unwrap_or(s);
        match std::str::from_utf8(s) {
            Ok(t) => Ok(t.to_string()),
            Err(e) => Err(DecodeError::new(
                at,
                field,
                "a UTF-8 string",
                format!("invalid UTF-8 at byte {} of the string", e.valid_up_to()),
            )),
        }
    }

    /// A `uint8[]` sequence, borrowed.
    pub fn bytes(&mut self, field: &str) -> Result<&'a [u8], DecodeError> {
        let n = self.seq_len(field, 1)?;
        self.take(n, field)
    }
}

/// A little-endian XCDR1 (`00 01`) writer.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A writer holding the encapsulation header `00 01 00 00`.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// [`CdrWriter::new`] with room for `bytes` bytes.
    pub fn with_capacity(bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(bytes.max(ENCAPSULATION));
        buf.extend_from_slice(&[0, 1, 0, 0]);
        CdrWriter { buf }
    }

    fn align(&mut self, size: usize) {
        let pad = (size - (self.buf.len() - ENCAPSULATION) % size) % size;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A sequence length (callers then write the elements). Lengths beyond `u32::MAX`
    /// cannot be expressed in CDR; they are written as `u32::MAX` (no ROS message is 4 GB).
    pub fn seq_len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    /// A `string` (length with the NUL, bytes, NUL).
    pub fn string(&mut self, s: &str) {
        self.seq_len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, b: &[u8]) {
        self.seq_len(b.len());
        self.buf.extend_from_slice(b);
    }

    /// Raw bytes, unaligned (the elements of a `uint8[]` written piecewise after
    /// [`CdrWriter::seq_len`]).
    pub fn raw(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }

    /// The serialized message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_the_header_end_and_xcdr2_caps_it_at_4() {
        // u32 1 at 4..8, f64 at 12..20 (XCDR1: aligned to 8 from byte 4).
        let mut w = CdrWriter::new();
        w.u32(1);
        w.f64(2.5);
        let b = w.finish();
        assert_eq!(b.len(), 20);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u32("a").unwrap(), 1);
        assert_eq!(r.f64("b").unwrap(), 2.5);
        // The same values as plain CDR2 big endian: f64 right after the u32.
        let mut b2 = vec![0, 6, 0, 0];
        b2.extend_from_slice(&1u32.to_be_bytes());
        b2.extend_from_slice(&2.5f64.to_be_bytes());
        let mut r = CdrReader::new(&b2).unwrap();
        assert_eq!(r.u32("a").unwrap(), 1);
        assert_eq!(r.f64("b").unwrap(), 2.5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn errors_name_offset_field_and_bytes_left() {
        let b = [0u8, 1, 0, 0, 7, 0];
        let mut r = CdrReader::new(&b).unwrap();
        let e = r.u32("point_step").unwrap_err();
        assert_eq!(
            e.to_string(),
            "CDR byte offset 4: field point_step: expected 4 bytes, found 2 bytes left"
        );
        let e = CdrReader::new(&[0, 9, 0, 0]).unwrap_err();
        assert!(e.to_string().contains("found 00 09"), "{e}");
    }

    #[test]
    fn a_sequence_longer_than_the_message_is_refused_before_allocation() {
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let b = w.finish();
        let mut r = CdrReader::new(&b).unwrap();
        let e = r.seq_len("fields", 12).unwrap_err();
        assert_eq!(e.offset, 4);
        assert!(e.found.contains("0 bytes left"), "{e}");
    }
}

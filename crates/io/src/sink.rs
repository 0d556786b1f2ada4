//! Where readers put their points: a chunking sink shared by every format, so that whole
//! reads, chunked (streamed) reads and in-memory reads run the same parser code.

use std::path::Path;

use crate::{check_finite, IoError, PointTable};

/// Largest number of points reserved up front, whatever a header claims (the vectors still
/// grow as real points arrive).
const MAX_RESERVE: u64 = 1 << 22;

/// Collects points, hands them on in chunks of at most `chunk` points.
pub(crate) struct Sink<'a> {
    chunk: usize,
    table: PointTable,
    /// Points handed on in earlier chunks.
    flushed: u64,
    f: &'a mut dyn FnMut(PointTable) -> Result<(), IoError>,
    progress: &'a dyn Fn(u64),
}

impl<'a> Sink<'a> {
    pub(crate) fn new(
        chunk: usize,
        f: &'a mut dyn FnMut(PointTable) -> Result<(), IoError>,
        progress: &'a dyn Fn(u64),
    ) -> Self {
        Sink {
            chunk: chunk.max(1),
            table: PointTable::default(),
            flushed: 0,
            f,
            progress,
        }
    }

    /// Number of points received so far.
    pub(crate) fn count(&self) -> u64 {
        self.flushed + self.table.xyz.len() as u64
    }

    /// Declares whether the coming points carry an intensity, and reserves room for up to
    /// `hint` of them (callers bound `hint` by what the file can hold).
    pub(crate) fn begin(&mut self, intensity: bool, hint: u64) -> Result<(), IoError> {
        if self.table.intensity.is_some() != intensity && !self.table.xyz.is_empty() {
            self.flush()?;
        }
        if self.table.xyz.is_empty() {
            self.table.intensity = intensity.then(Vec::new);
        }
        let want = hint.min(self.chunk as u64).min(MAX_RESERVE) as usize;
        let want = want.saturating_sub(self.table.xyz.len());
        self.table.xyz.reserve(want);
        if let Some(i) = self.table.intensity.as_mut() {
            i.reserve(want);
        }
        Ok(())
    }

    /// Adds one point (checked finite; its index in the error is the running count).
    pub(crate) fn push(
        &mut self,
        path: &Path,
        p: [f64; 3],
        intensity: Option<f32>,
    ) -> Result<(), IoError> {
        check_finite(path, self.count(), &p)?;
        let len = self.table.xyz.len();
        if self.chunk != usize::MAX && len == self.table.xyz.capacity() {
            // Grow geometrically but never past the chunk size.
            let more = len.max(1024).min(self.chunk - len);
            self.table.xyz.reserve_exact(more);
            if let Some(v) = self.table.intensity.as_mut() {
                v.reserve_exact(more);
            }
        }
        self.table.xyz.push(p);
        if let Some(v) = self.table.intensity.as_mut() {
            v.push(intensity.unwrap_or(0.0));
        }
        if self.table.xyz.len() >= self.chunk {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands on the points collected so far (nothing if none).
    pub(crate) fn flush(&mut self) -> Result<(), IoError> {
        if self.table.xyz.is_empty() {
            return Ok(());
        }
        let intensity = self.table.intensity.is_some();
        let cap = self.table.xyz.len().min(self.chunk);
        let next = PointTable {
            xyz: Vec::with_capacity(if self.chunk == usize::MAX { 0 } else { cap }),
            intensity: intensity
                .then(|| Vec::with_capacity(if self.chunk == usize::MAX { 0 } else { cap })),
        };
        let t = std::mem::replace(&mut self.table, next);
        self.flushed += t.xyz.len() as u64;
        (self.f)(t)?;
        (self.progress)(self.flushed);
        Ok(())
    }

    /// Flushes the last chunk; returns the total number of points.
    pub(crate) fn finish(mut self) -> Result<u64, IoError> {
        self.flush()?;
        Ok(self.flushed)
    }
}

/// Runs a reader into one table (a whole read). [`IoError::Empty`] if it gives no point.
pub(crate) fn collect(
    path: &Path,
    run: impl FnOnce(&mut Sink) -> Result<(), IoError>,
) -> Result<PointTable, IoError> {
    let mut out: Option<PointTable> = None;
    let mut f = |t: PointTable| -> Result<(), IoError> {
        match out.as_mut() {
            None => out = Some(t),
            Some(o) => {
                match (o.intensity.as_mut(), t.intensity) {
                    (Some(a), Some(b)) => a.extend(b),
                    _ => o.intensity = None,
                }
                o.xyz.extend(t.xyz);
            }
        }
        Ok(())
    };
    let mut sink = Sink::new(usize::MAX, &mut f, &|_| {});
    run(&mut sink)?;
    sink.finish()?;
    match out {
        Some(t) if !t.xyz.is_empty() => Ok(t),
        _ => Err(IoError::empty(path)),
    }
}

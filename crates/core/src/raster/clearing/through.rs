//! The rays that may pass through the cells of one block, found once for the block so
//! that most of its cells need no clearing test of their own.
//!
//! [`super::RangeImage::rays_through`] clears a cell only if a kept ray passes through
//! it (within its inscribed ball, ending beyond it). Of the occupied cells near rays
//! most lie on the surface, where the rays end: measured on the shared 1 M-point tunnel
//! at 5 cm, 1.18 M cells a file were tested and 40 k had a ray through them. The block
//! test ([`super::RangeImage::points_seen_through`]) lists the few kept rays that come
//! near enough to the block's slices and end far enough beyond them to pass through one
//! of its cells ([`ThroughBound`]); a cell that none of them passes through, by the very
//! arithmetic of the clearing test (`t_perp2`), is left untested — the test
//! would have cleared nothing. The same cells are cleared; a test of a cell against its
//! whole window of bins is made only where a ray went through.

/// What a ray must do near a point of a segment to be able to pass through a cell
/// centred near that point: come within √`radius2` of the point (as the image measures
/// distances: squared, with its rounded directions) and end more than `beyond` past it
/// (m; may be negative).
#[derive(Clone, Copy, Debug)]
pub struct ThroughBound {
    /// Squared radius around the point, m².
    pub radius2: f64,
    /// How far past the point the ray must end, m.
    pub beyond: f64,
}

impl ThroughBound {
    /// The bound for cells of smallest half-edge `half_min` and half-diagonal
    /// `half_diag` (noise margin `noise_m`, as [`super::RangeImage::rays_through`] takes
    /// them) whose centres lie within `spread` of the segment's points and within
    /// `range_m` of the scanner. The test counts a ray through a cell if it passes
    /// within the inscribed ball (its `r² − t²` ≤ `half_min²`) and ends more than
    /// `half_diag + noise` past the centre. So the ray passes within
    /// √(`half_min²` + rounding) + `spread` of the cell's segment point and ends more
    /// than `half_diag + noise − spread` past it; the image's own rounding is added to
    /// the radius once more, as the block test measures it the same way.
    pub fn for_cells(
        half_min: f64,
        half_diag: f64,
        noise_m: f64,
        spread: f64,
        range_m: f64,
    ) -> ThroughBound {
        let eps2 = DIRECTION_ROUNDING * (range_m + 1.0) * (range_m + 1.0);
        let radius = (half_min * half_min + eps2).sqrt() + spread + SLACK_M;
        ThroughBound {
            radius2: radius * radius + eps2,
            beyond: half_diag + noise_m - spread * (1.0 + 1e-6) - SLACK_M,
        }
    }
}

/// Relative error of a range image's unit directions (f32) in a squared distance,
/// doubled: |d|² = 1 ± 1.2e-7, so `r² − t²` is the squared distance to the ray's line
/// within 1.2e-7 t².
const DIRECTION_ROUNDING: f64 = 2.5e-7;

/// Slack on the bound's distances, m: far more than the f64 rounding of a block's points
/// against its cells' (about 1e-14 m), far less than a cell.
const SLACK_M: f64 = 1e-4;

/// Rays a block keeps at most; a block near more is tested cell by cell.
const THROUGH_RAYS: usize = 24;

/// The kept rays (unit direction, range) that may pass through a cell of a block, each
/// with the mask of the block's slices it may pass through a cell of.
#[derive(Clone, Debug)]
pub struct ThroughRays {
    len: usize,
    rays: [[f32; 4]; THROUGH_RAYS],
    masks: [u32; THROUGH_RAYS],
    /// False when a ray could not be listed (too many, or unsure): then every cell may
    /// be passed through.
    complete: bool,
}

impl Default for ThroughRays {
    fn default() -> Self {
        ThroughRays {
            len: 0,
            rays: [[0.0; 4]; THROUGH_RAYS],
            masks: [0; THROUGH_RAYS],
            complete: true,
        }
    }
}

impl ThroughRays {
    /// Lists a ray that may pass through cells of the slices in `mask`.
    #[inline]
    pub(super) fn push(&mut self, ray: [f32; 4], mask: u32) {
        match (self.rays.get_mut(self.len), self.masks.get_mut(self.len)) {
            (Some(r), Some(m)) => {
                *r = ray;
                *m = mask;
                self.len += 1;
            }
            _ => self.complete = false,
        }
    }

    /// Every cell may be passed through (the block test was unsure).
    #[inline]
    pub(super) fn give_up(&mut self) {
        self.complete = false;
    }

    /// Whether a listed ray passes through the cell centred at `v` (relative to the
    /// origin) of slice `slice`, as [`super::RangeImage::rays_through`] counts one
    /// through; true when the list is not complete.
    #[inline(always)]
    pub fn may_pass(
        &self,
        slice: u32,
        v: [f64; 3],
        half_min: f64,
        half_diag: f64,
        noise_m: f64,
    ) -> bool {
        if !self.complete {
            return true;
        }
        let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        let (hin2, hd2, beyond) = (
            half_min * half_min,
            half_diag * half_diag,
            half_diag + noise_m,
        );
        let bit = 1u32 << slice.min(31);
        let mut any = false;
        for (ray, mask) in self.rays.iter().zip(&self.masks).take(self.len) {
            any |= (mask & bit != 0) & passes_through(v, r2, ray, hin2, hd2, beyond);
        }
        any
    }
}

/// Whether the kept ray `d` (unit direction, range) passes through the cell centred at
/// `v` (`r2` = |v|²) as the clearing test counts it: it may touch the cell (within the
/// circumscribed ball, squared radius `hd2`, ahead), is not blocked by it (ends more
/// than `beyond` past its centre) and passes within the inscribed ball (`hin2`), by the
/// test's own arithmetic ([`t_perp2`], which `bins_in` takes too), so that the two
/// agree to the bit.
#[inline(always)]
fn passes_through(v: [f64; 3], r2: f64, d: &[f32; 4], hin2: f64, hd2: f64, beyond: f64) -> bool {
    let (t, perp2) = t_perp2(v, r2, d);
    // (As `bins_in` reads: not passed over, not blocking, and within the inscribed ball.)
    !(perp2 > hd2 || t <= 0.0 || d[3] as f64 <= t + beyond) && perp2 <= hin2
}

/// How far along the kept ray `d` the cell centre `v` lies, and `r2 − t²` (`r2` = |v|²):
/// its squared distance to the ray's line as the clearing test takes it.
#[inline(always)]
pub(super) fn t_perp2(v: [f64; 3], r2: f64, d: &[f32; 4]) -> (f64, f64) {
    let t = v[0] * d[0] as f64 + v[1] * d[1] as f64 + v[2] * d[2] as f64;
    (t, r2 - t * t)
}

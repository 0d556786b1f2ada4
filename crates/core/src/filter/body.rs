//! The machine's own body in its scans: the boxes of the body frame that hold the
//! machine, and the shadow they cast from the scanner.
//!
//! A return inside a box is the machine itself. A return *behind* a box, seen from the
//! scanner, can be a mixed pixel: where the beam's footprint straddles the body's edge
//! the range finder mixes the echo of the edge with the echo of the rock behind it and
//! reports a point hanging in free space between the two. Such points sit just beyond
//! the boxes, in cells no later scan sees through (the lidar rides on the machine, so
//! the body hides the same places at every station): clearing never empties them, and
//! the map reads them as rock left inside the design — cells the compensation then
//! chases. So the mask also drops a return whose ray from the scanner crosses a box, as
//! ROS's `robot_self_filter` labels such points `SHADOW`.
//!
//! The boxes' margin is what catches the mixed returns: a footprint that straddles an
//! edge has its centre ray within the footprint's radius of it (millimetres at these
//! ranges), well inside a mask grown by a few centimetres. What the shadow costs is the
//! real rock seen within that margin of the body's silhouette, which the other scans
//! see. Not a crate: a slab test per box is a dozen lines, and no kept crate offers a
//! body mask in our frames.

use crate::error::{within, Result};

/// An axis-aligned box of the machine body frame whose points are the machine itself.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BodyBox {
    /// What part of the machine it covers.
    pub name: String,
    /// Minimum corner in the body frame, m.
    pub min: [f64; 3],
    /// Maximum corner in the body frame, m.
    pub max: [f64; 3],
}

impl BodyBox {
    /// Checks every box of a mask: finite corners, max ≥ min, within 1 km.
    pub fn validate_all(mask: &[BodyBox]) -> Result<()> {
        for (i, b) in mask.iter().enumerate() {
            for a in 0..3 {
                within(
                    &format!("body_mask[{i}].min_m[{a}]"),
                    b.min[a],
                    -1.0e3,
                    1.0e3,
                    "m",
                )?;
                let f = format!("body_mask[{i}].max_m[{a}]");
                within(&f, b.max[a], b.min[a], 1.0e3, "m (>= min_m)")?;
            }
        }
        Ok(())
    }

    /// True if the body-frame point lies in the box.
    #[inline]
    pub fn contains(&self, p: [f64; 3]) -> bool {
        // Without branches: the mask folds it over all its boxes.
        (p[0] >= self.min[0])
            & (p[0] <= self.max[0])
            & (p[1] >= self.min[1])
            & (p[1] <= self.max[1])
            & (p[2] >= self.min[2])
            & (p[2] <= self.max[2])
    }

    /// The box round `boxes` (empty, min > max, if there are none).
    fn round<'b>(boxes: impl Iterator<Item = &'b BodyBox>) -> BodyBox {
        let mut r = BodyBox {
            name: "bound".into(),
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        };
        for b in boxes {
            for i in 0..3 {
                r.min[i] = r.min[i].min(b.min[i]);
                r.max[i] = r.max[i].max(b.max[i]);
            }
        }
        r
    }

    /// True if the segment from `a` to `b` (body frame) meets the box: the slab test,
    /// the segment's parameter range [0, 1] narrowed axis by axis.
    #[inline]
    pub fn crosses(&self, a: [f64; 3], b: [f64; 3]) -> bool {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        self.crossed_by(a, d, d.map(|x| 1.0 / x))
    }

    /// [`BodyBox::crosses`] for the segment from `a` along `d` (t ∈ [0, 1]), with
    /// `inv` = 1 / d taken once for all the boxes of a mask.
    #[inline]
    fn crossed_by(&self, a: [f64; 3], d: [f64; 3], inv: [f64; 3]) -> bool {
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for i in 0..3 {
            if d[i] == 0.0 {
                if a[i] < self.min[i] || a[i] > self.max[i] {
                    return false;
                }
                continue;
            }
            let (ta, tb) = ((self.min[i] - a[i]) * inv[i], (self.max[i] - a[i]) * inv[i]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
            if t0 > t1 {
                return false;
            }
        }
        true
    }
}

/// What the mask makes of a return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyVerdict {
    /// Neither in the body nor behind it: rock, or air.
    Free,
    /// Inside a box: the machine.
    Inside,
    /// Outside every box, but its ray from the scanner crosses one.
    Shadow,
}

/// A mask ready for one scan: the boxes and, if shadows are cast, the scanner in the
/// body frame. Judging is per return, on the mapping's hot path: a return outside the
/// box round all the boxes is in none; a ray is slab-tested only against the casting
/// boxes whose cone from the scanner it lies in ([`Cone`]: a dot product, where the
/// slab test is a dozen operations and branches), with the segment's inverse direction
/// taken once for all of them.
#[derive(Clone, Debug)]
pub struct BodyMask<'a> {
    boxes: &'a [BodyBox],
    scanner: Option<[f64; 3]>,
    /// The boxes that cast a shadow: all but those holding the scanner (from inside a
    /// box every ray would cross it).
    casting: Vec<Cone<'a>>,
    /// The box round all of `boxes`: a return outside it is in none (most returns, which
    /// then skip the box-by-box test).
    all: BodyBox,
}

impl<'a> BodyMask<'a> {
    /// The mask of `boxes`, casting shadows from `scanner` (body frame) if given.
    pub fn new(boxes: &'a [BodyBox], scanner: Option<[f64; 3]>) -> BodyMask<'a> {
        // A scanner at no place (a mount that is not finite) would have every segment
        // "cross" a box (NaN passes the slab test): it casts no shadow.
        let scanner = scanner.filter(|o| o.iter().all(|v| v.is_finite()));
        let casting = match scanner {
            Some(o) => boxes
                .iter()
                .filter(|b| !b.contains(o))
                .map(|b| Cone::of(b, o))
                .collect(),
            None => Vec::new(),
        };
        BodyMask {
            boxes,
            scanner,
            casting,
            all: BodyBox::round(boxes.iter()),
        }
    }

    /// Whether the body-frame return `p` is the machine, in its shadow, or free.
    #[inline]
    pub fn judge(&self, p: [f64; 3]) -> BodyVerdict {
        if self.all.contains(p)
            && self
                .boxes
                .iter()
                .fold(false, |inside, b| inside | b.contains(p))
        {
            return BodyVerdict::Inside;
        }
        let Some(o) = self.scanner else {
            return BodyVerdict::Free;
        };
        if self.casting.is_empty() {
            return BodyVerdict::Free;
        }
        let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        // The cones first, without branches (a bit per box), then the slab test of the
        // boxes whose cone holds the ray: most rays hold none, or one.
        let mut near = 0u64;
        for (k, c) in self.casting.iter().enumerate().take(64) {
            near |= (!c.misses(d, n2) as u64) << k;
        }
        let inv = d.map(|x| 1.0 / x);
        while near != 0 {
            let k = near.trailing_zeros() as usize;
            near &= near - 1;
            if self.casting[k].b.crossed_by(o, d, inv) {
                return BodyVerdict::Shadow;
            }
        }
        // A mask of more than 64 casting boxes: the rest box by box.
        if self
            .casting
            .iter()
            .skip(64)
            .any(|c| c.b.crossed_by(o, d, inv))
        {
            return BodyVerdict::Shadow;
        }
        BodyVerdict::Free
    }
}

/// A casting box as the scanner sees it: the cone from the scanner round the box's
/// bounding ball. A ray that crosses the box has a point in the ball, so its direction
/// lies within the cone: a ray outside the cone cannot cross the box. (A scanner within
/// the ball has no such cone: every ray is tested.)
#[derive(Clone, Debug)]
struct Cone<'a> {
    b: &'a BodyBox,
    /// Unit direction from the scanner to the box's centre.
    axis: [f64; 3],
    /// The cosine of the cone's half-angle, less a margin for rounding (−2: no cone),
    /// and its square.
    cos: f64,
    cos2: f64,
}

impl<'a> Cone<'a> {
    fn of(b: &'a BodyBox, o: [f64; 3]) -> Cone<'a> {
        let c = [0, 1, 2].map(|i| 0.5 * (b.min[i] + b.max[i]) - o[i]);
        let h = [0, 1, 2].map(|i| 0.5 * (b.max[i] - b.min[i]));
        let l = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        // The ball's radius, grown by far more than the rounding of these sums.
        let r = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt() * (1.0 + 1e-9) + 1e-9;
        if l <= r || l.is_nan() || r.is_nan() {
            return Cone {
                b,
                axis: [0.0; 3],
                cos: -2.0,
                cos2: 4.0,
            };
        }
        let s = r / l;
        let cos = (1.0 - s * s).sqrt() - 1e-9;
        Cone {
            b,
            axis: c.map(|v| v / l),
            cos,
            cos2: cos * cos,
        }
    }

    /// True if the ray along `d` (of squared length `n2`) surely misses the box: its
    /// angle to the axis is wider than the cone's (dot < |d| cos, squared to spare the
    /// root; a cone of 90° or more misses nothing). NaN, and a ray too long to square,
    /// miss nothing.
    #[inline(always)]
    fn misses(&self, d: [f64; 3], n2: f64) -> bool {
        let dot = d[0] * self.axis[0] + d[1] * self.axis[1] + d[2] * self.axis[2];
        (self.cos > 0.0) & n2.is_finite() & ((dot < 0.0) | (dot * dot < n2 * self.cos2))
    }
}

//! One scan through the engine: read in pieces (the points filtered, located and kept
//! until the whole scan can be judged), then judged, cleared against and merged.

use crate::filter::BodyVerdict;
use crate::frames::{Frame, Point, Rigid};
use crate::raster::{FaceHits, Located, RangeImage, RangeLimits, Xyz};

use super::report::FilterCounts;

/// How a scan's points reach the roadway: input → body (for the mask), input →
/// roadway, and the scanner's position in the input frame (range limits, clearing).
#[derive(Clone, Copy, Debug)]
pub(super) struct Chain {
    pub to_body: Option<Rigid>,
    pub to_roadway: Rigid,
    pub origin: Option<[f64; 3]>,
}

/// A scan being read in pieces, in frame `F` ([`super::RoadwayMap::begin_lidar_scan`],
/// [`super::RoadwayMap::begin_roadway_scan`]).
#[derive(Debug)]
pub struct PendingScan<F: Frame> {
    pub(super) inner: Pending,
    pub(super) frame: std::marker::PhantomData<F>,
}

#[derive(Debug)]
pub(super) struct Pending {
    pub chain: Chain,
    /// The scan's located points (16 bytes each), until it is judged; in a direct scan
    /// only the piece being added.
    pub located: Vec<Located>,
    pub removed: FilterCounts,
    /// Returns within the dust range.
    pub near: u64,
    pub image: Option<RangeImage>,
    pub points: u64,
    pub in_raster: u64,
    /// Located points within the design band of the outline (the placement check).
    pub near_outline: u64,
    /// The drivable cells the scan hit (with an automatic face).
    pub face: Option<FaceHits>,
    /// Points go straight into the map piece by piece: the scan cannot be kept out
    /// (checks off, or no scanner position: a survey file is taken with warnings).
    pub direct: bool,
}

/// The range image of the last scan, emptied, kept for the next. A new image is 16 bytes
/// a bin of zeroed memory (4 MB at the live map's 0.5° bins, 20 MB at 0.25°): zeroing it
/// was a tenth of a paper-rig scan's update, where [`RangeImage::reset`] costs only the
/// bins the scan used. A clone of the map starts without one.
#[derive(Debug, Default)]
pub(super) struct SpareImage(std::sync::Mutex<Option<RangeImage>>);

impl Clone for SpareImage {
    fn clone(&self) -> Self {
        SpareImage::default()
    }
}

impl SpareImage {
    /// The spare image if it has bins of `bin_deg`, else a new one.
    pub fn take(&self, bin_deg: f64) -> RangeImage {
        let spare = self.0.lock().unwrap_or_else(|e| e.into_inner()).take();
        match spare {
            Some(img) if img.has_bins_of(bin_deg) => img,
            _ => RangeImage::new(bin_deg),
        }
    }

    /// Keeps `img`, emptied, for the next scan.
    pub fn put(&mut self, mut img: RangeImage) {
        img.reset();
        *self.0.get_mut().unwrap_or_else(|e| e.into_inner()) = Some(img);
    }
}

/// Range image batches (see [`RangeImage::add_all`]).
const IMAGE_BATCH: usize = 64;

/// The finite points of `pts` the body mask (`judge`) leaves free, counting what is
/// dropped, with the range image and the dust count filled on the way.
pub(super) fn prefilter<P: Xyz>(
    p: &mut Pending,
    pts: &[P],
    judge: impl Fn([f64; 3]) -> BodyVerdict,
    range: Option<RangeLimits>,
    dust_range_m: f64,
) -> Vec<[f64; 3]> {
    let mut kept = Vec::with_capacity(pts.len());
    let mut batch = [[0f64; 3]; IMAGE_BATCH];
    let mut n = 0;
    let dust2 = dust_range_m * dust_range_m;
    for q in pts {
        let q = q.xyz();
        if !(q[0].is_finite() && q[1].is_finite() && q[2].is_finite()) {
            p.removed.non_finite += 1;
            continue;
        }
        if let Some(r) = &range {
            let v = [q[0] - r.origin[0], q[1] - r.origin[1], q[2] - r.origin[2]];
            let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            if r2 < r.min_m * r.min_m || r2 > r.max_m * r.max_m {
                p.removed.out_of_range += 1;
                continue;
            }
            if p.image.is_some() {
                batch[n] = v;
                n += 1;
                if n == IMAGE_BATCH {
                    if let Some(img) = p.image.as_mut() {
                        img.add_all(&batch);
                    }
                    n = 0;
                }
            }
            if !kept_by_body(&mut p.removed, judge(q)) {
                continue;
            }
            p.near += (r2 < dust2) as u64;
        } else if !kept_by_body(&mut p.removed, judge(q)) {
            continue;
        }
        kept.push(q);
    }
    if let Some(img) = p.image.as_mut() {
        img.add_all(&batch[..n]);
    }
    kept
}

/// Whether the body mask's verdict keeps a return, counting it if not.
#[inline]
fn kept_by_body(removed: &mut FilterCounts, verdict: BodyVerdict) -> bool {
    match verdict {
        BodyVerdict::Free => true,
        BodyVerdict::Inside => {
            removed.body_mask += 1;
            false
        }
        BodyVerdict::Shadow => {
            removed.body_shadow += 1;
            false
        }
    }
}

/// Points of `pts` with a coordinate that is not finite.
pub(super) fn non_finite(pts: &[[f64; 3]]) -> u64 {
    pts.iter()
        .map(|q| !(q[0].is_finite() && q[1].is_finite() && q[2].is_finite()) as u64)
        .sum()
}

/// A scanner position that is a position.
pub(super) fn finite_origin<F: Frame>(o: Option<Point<F>>) -> Option<[f64; 3]> {
    o.map(|o| o.to_array())
        .filter(|o| o.iter().all(|v| v.is_finite()))
}

//! The map engine: the one map of a roadway that every command drives — `detect`,
//! `plan`, `demo`, the closed loop, the bench and the live mode — scan by scan.
//!
//! Per scan: the scan filter (range limits, the machine's body, non-finite returns),
//! the frame chain → station → cell of every point with its δ ([`Occupancy::locate`],
//! vectorised), the scan checks ([`checks`]), free-space clearing against the scan's
//! range image, then the merge: every point adds to its cell's hysteresis score and to
//! the cell's [`crate::raster::CellPoints`]. From the cells: both class rules, the
//! as-built surface of every unrolled column ([`surface`]), volumes and section windows
//! ([`report`]).
//!
//! ```
//! use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
//! use cutmap_core::engine::{MapConfig, RoadwayMap};
//! use cutmap_core::frames::{Cloud, Roadway};
//! use cutmap_core::raster::CellSize;
//!
//! let design = Design::new(
//!     Alignment::straight(10.0)?,
//!     Section::new("section", Shape::Rectangle { width: 4.0, height: 3.0 })?,
//!     Tolerance::default(),
//! )?;
//! let mut map = RoadwayMap::new(&design, CellSize::cube(0.1)?, MapConfig::default())?;
//! // A patch of rock 0.3 m inside the left wall: under-excavation.
//! let mut pts = Vec::new();
//! for i in 0..20 { for k in 0..20 { pts.push([4.0 + 0.01 * i as f64, 1.7, 1.0 + 0.01 * k as f64]); } }
//! map.add_roadway_scan(&Cloud::<Roadway>::assume_frame(pts), None);
//! assert!(map.report().cells.under > 0);
//! # Ok::<(), cutmap_core::CoreError>(())
//! ```

mod checks;
mod config;
mod counts;
mod report;
mod scan;
mod surface;

pub use checks::{FaultLimits, ScanFault};
pub use config::MapConfig;
pub use report::{Extreme, FilterCounts, Report, ScanSummary, SectionReport, Volumes};
pub use scan::PendingScan;
pub use surface::{delta_mm, Column, UNSEEN_MM};

use crate::classes::{classes_of, CellClass, ClassCounts, ClassRule, ClassifiedCell};
use crate::design::{Design, Station};
use crate::error::Result;
use crate::filter::{BodyMask, BodyVerdict, FaceRule};
use crate::frames::{Body, Cloud, Frame, Lidar, Point, Rigid, Roadway, Transform};
use crate::raster::{find_face, CellPoints, CellSize, FaceHits, Occupancy, RangeImage, RasterGrid};

use scan::{Chain, Pending, SpareImage};

/// Points a direct scan locates and merges at a time: large enough for the threads to
/// share the locating (at least [`crate::raster::PAR_MIN_POINTS`]), small enough that
/// the located points (16 bytes each) stay in cache.
const DIRECT_RUN: usize = 1 << 17;

/// The map of one roadway, built scan by scan and classified: the object a long-running
/// service keeps per heading.
#[derive(Clone, Debug)]
pub struct RoadwayMap {
    design: Design,
    grid: RasterGrid,
    occ: Occupancy,
    config: MapConfig,
    /// On a design of one straight element, roadway → (chainage, y, z) as one rigid map.
    straight: Option<Rigid>,
    /// Section (y, z) of each outline bin's foot.
    foot: Vec<[f64; 2]>,
    scans: Vec<ScanSummary>,
    spare_image: SpareImage,
    /// Class counts per chunk (`counts.rs`).
    count_cache: counts::CountCache,
}

impl RoadwayMap {
    /// An empty map over the design's raster.
    pub fn new(design: &Design, cell: CellSize, config: MapConfig) -> Result<RoadwayMap> {
        config.validate()?;
        let grid = RasterGrid::new(design, cell, config.margin_m)?;
        let mut occ = Occupancy::new(&grid);
        occ.team(config.threads);
        let outline = design.section.outline();
        let foot = (0..grid.u_bins())
            .map(|u| outline.point_at((u as f64 + 0.5) * grid.u_bin_m()))
            .collect();
        Ok(RoadwayMap {
            design: design.clone(),
            straight: straight_station(design),
            grid,
            occ,
            config,
            foot,
            scans: Vec::new(),
            spare_image: SpareImage::default(),
            count_cache: counts::CountCache::default(),
        })
    }

    /// The design.
    pub fn design(&self) -> &Design {
        &self.design
    }
    /// The raster grid.
    pub fn grid(&self) -> &RasterGrid {
        &self.grid
    }
    /// The occupancy layer (scores and points of every cell).
    pub fn occupancy(&self) -> &Occupancy {
        &self.occ
    }
    /// The settings.
    pub fn config(&self) -> &MapConfig {
        &self.config
    }
    /// Summaries of the scans added so far.
    pub fn scans(&self) -> &[ScanSummary] {
        &self.scans
    }
    /// Sets the threads used from now on (at least 1).
    pub fn set_threads(&mut self, threads: usize) {
        self.config.threads = threads.max(1);
        self.occ.team(self.config.threads);
    }
    /// Sets the working face from now on (`FaceRule::Given`, or `None`: the scans hold
    /// no face).
    pub fn set_face(&mut self, face: FaceRule) {
        self.config.filter.face = face;
    }
    /// Bytes held by the occupancy layer.
    pub fn bytes(&self) -> u64 {
        self.occ.bytes()
    }

    /// Rebuilds a map from saved parts (map snapshots): its cells as `(slice, table
    /// index, score, points)` and its scan summaries. Cells outside the raster or with
    /// a score of 0 are refused with their place in `cells`.
    pub fn from_parts(
        design: &Design,
        cell: CellSize,
        config: MapConfig,
        cells: &[(u32, u32, u8, CellPoints)],
        scans: Vec<ScanSummary>,
    ) -> std::result::Result<RoadwayMap, (usize, String)> {
        let mut map = RoadwayMap::new(design, cell, config).map_err(|e| (0, e.to_string()))?;
        let nk = map.grid.k_range().1;
        for (n, &(i, t, score, pts)) in cells.iter().enumerate() {
            if t as usize >= map.grid.cells_per_section()
                || !map.occ.restore(i, t / nk, t % nk, score, pts)
            {
                return Err((
                    n,
                    format!(
                        "cell (slice {i}, table {t}, score {score}) is not a cell of this raster"
                    ),
                ));
            }
        }
        map.scans = scans;
        Ok(map)
    }

    /// Every occupied cell as `(slice, table index, score, points)`, in that order (for
    /// snapshots; see [`RoadwayMap::from_parts`]).
    pub fn cells_raw(&self) -> Vec<(u32, u32, u8, CellPoints)> {
        let nk = self.grid.k_range().1;
        let mut v = Vec::new();
        self.occ
            .for_each_cell(0, self.grid.slices(), |i, j, k, s, p| {
                v.push((i, j * nk + k, s, p))
            });
        v.sort_unstable_by_key(|c| ((c.0 as u64) << 32) | c.1 as u64);
        v
    }

    /// Adds a scan in the lidar frame, taken with the lidar mounted by `mount` (R1, T1)
    /// and the machine at `pose` (R2, T2) in the roadway.
    pub fn add_lidar_scan(
        &mut self,
        cloud: &Cloud<Lidar>,
        mount: &Transform<Lidar, Body>,
        pose: &Transform<Body, Roadway>,
    ) -> ScanSummary {
        let mut scan = self.begin_lidar_scan(mount, pose);
        self.add_points(&mut scan, cloud);
        self.finish_scan(scan)
    }

    /// Adds a scan already in the roadway frame. With the scanner's position `origin`
    /// the range limits, the scan checks and free-space clearing apply; the body mask
    /// needs a pose and does not.
    pub fn add_roadway_scan(
        &mut self,
        cloud: &Cloud<Roadway>,
        origin: Option<Point<Roadway>>,
    ) -> ScanSummary {
        let mut scan = self.begin_roadway_scan(origin);
        self.add_points(&mut scan, cloud);
        self.finish_scan(scan)
    }

    /// Starts a lidar-frame scan to be read in pieces ([`RoadwayMap::add_points`], then
    /// [`RoadwayMap::finish_scan`]); the same as [`RoadwayMap::add_lidar_scan`] in one go.
    pub fn begin_lidar_scan(
        &self,
        mount: &Transform<Lidar, Body>,
        pose: &Transform<Body, Roadway>,
    ) -> PendingScan<Lidar> {
        let chain = Chain {
            to_body: (!self.config.filter.body_mask.is_empty()).then(|| Rigid::of(mount)),
            to_roadway: Rigid::of(&mount.then(pose)),
            origin: Some([0.0; 3]),
        };
        self.begin(chain)
    }

    /// Starts a roadway-frame scan to be read in pieces; see [`RoadwayMap::add_roadway_scan`].
    pub fn begin_roadway_scan(&self, origin: Option<Point<Roadway>>) -> PendingScan<Roadway> {
        self.begin(Chain {
            to_body: None,
            to_roadway: Rigid::identity(),
            origin: scan::finite_origin(origin),
        })
    }

    fn begin<F: Frame>(&self, chain: Chain) -> PendingScan<F> {
        let f = &self.config.filter;
        let clearing = f.clearing && chain.origin.is_some();
        // Only a machine's scan (its scanner position known) can be kept out.
        let direct = !self.config.faults.reject || chain.origin.is_none();
        PendingScan {
            inner: Pending {
                chain,
                located: Vec::new(),
                removed: FilterCounts::default(),
                near: 0,
                image: clearing.then(|| self.spare_image.take(f.clear_bin_deg)),
                points: 0,
                in_raster: 0,
                near_outline: 0,
                face: matches!(f.face, FaceRule::Auto).then(FaceHits::default),
                direct,
            },
            frame: std::marker::PhantomData,
        }
    }

    /// Adds a piece of a scan. Where the scan cannot be kept out (scan checks off, or no
    /// scanner position), points go straight into the map, [`DIRECT_RUN`] at a time
    /// (memory bounded by that, the located points kept in cache); otherwise they wait,
    /// 16 bytes each, until [`RoadwayMap::finish_scan`] has judged the whole scan.
    pub fn add_points<F: Frame>(&mut self, scan: &mut PendingScan<F>, cloud: &Cloud<F>) {
        let p = &mut scan.inner;
        let pts = cloud.as_slice();
        p.points += pts.len() as u64;
        let f = &self.config.filter;
        let range = p.chain.origin.map(|o| crate::raster::RangeLimits {
            origin: o,
            min_m: f.min_range_m,
            max_m: f.max_range_m,
        });
        let to_body = p.chain.to_body;
        if range.is_none() && to_body.is_none() {
            // Nothing to filter but non-finite points, which find no cell: located
            // straight from the caller's points, no copy.
            let non_finite = scan::non_finite(pts);
            p.removed.non_finite += non_finite;
            let outside = self.add_kept(p, pts);
            p.removed.outside_raster += outside.saturating_sub(non_finite);
        } else {
            // The scanner in the body frame casts the body's shadow.
            let scanner = match (to_body, p.chain.origin) {
                (Some(b), Some(o)) if f.body_shadow => Some(b.apply(o)),
                _ => None,
            };
            let mask = BodyMask::new(&f.body_mask, scanner);
            let kept = scan::prefilter(
                p,
                pts,
                |q| match &to_body {
                    Some(b) => mask.judge(b.apply(q)),
                    None => BodyVerdict::Free,
                },
                range,
                self.config.faults.dust_range_m,
            );
            p.removed.outside_raster += self.add_kept(p, &kept);
        }
    }

    /// Locates the filtered points of a piece into the scan (a direct scan: into the
    /// map); returns the points outside the raster.
    fn add_kept(&mut self, p: &mut Pending, kept: &[[f64; 3]]) -> u64 {
        let run = if p.direct {
            DIRECT_RUN
        } else {
            kept.len().max(1)
        };
        let mut outside = 0;
        for part in kept.chunks(run) {
            let before = p.located.len();
            let counts = self.locate(&p.chain.to_roadway, part, &mut p.located);
            outside += counts.outside_raster;
            p.in_raster += counts.in_raster;
            p.near_outline += counts.near_outline;
            let piece = &p.located[before..];
            if let Some(face) = p.face.as_mut() {
                face.add(&self.grid, piece.iter().map(|l| (l.slice(), l.table())));
            }
            if p.direct {
                self.occ.commit_par(piece, self.config.threads);
                if p.image.is_some() {
                    // The scan's own cells, which its clearing leaves alone (see `finish`).
                    self.occ.stage_more(piece);
                }
                p.located.truncate(before);
            }
        }
        outside
    }

    /// Locates points of a frame whose map to the roadway is `to_roadway`, appending
    /// them to `out` in their order. A large piece is cut in as many runs as there are
    /// threads, located side by side on the occupancy layer's helper threads, and the
    /// runs appended in order: the same points as on one thread, in the same order.
    fn locate(
        &mut self,
        to_roadway: &Rigid,
        pts: &[[f64; 3]],
        out: &mut Vec<crate::raster::Located>,
    ) -> crate::raster::HitCounts {
        let threads = self.config.threads;
        let (workers, team) = match threads > 1 && pts.len() >= crate::raster::PAR_MIN_POINTS {
            true => self.occ.team(threads),
            false => (1, Default::default()),
        };
        if workers <= 1 {
            return self.locate_run(to_roadway, pts, out);
        }
        let per = pts.len().div_ceil(workers);
        let runs = team.run(workers, |w| {
            let run = &pts[(w * per).min(pts.len())..((w + 1) * per).min(pts.len())];
            let mut v = Vec::new();
            let c = self.locate_run(to_roadway, run, &mut v);
            (v, c)
        });
        let mut counts = crate::raster::HitCounts::default();
        out.reserve(runs.iter().map(|r| r.0.len()).sum());
        for (v, c) in runs {
            out.extend_from_slice(&v);
            counts.add(&c);
        }
        counts
    }

    fn locate_run(
        &self,
        to_roadway: &Rigid,
        pts: &[[f64; 3]],
        out: &mut Vec<crate::raster::Located>,
    ) -> crate::raster::HitCounts {
        let band = self.config.faults.design_band_m as f32;
        match &self.straight {
            Some(s) => self
                .occ
                .locate(&self.grid, &s.after(to_roadway), None, pts, band, out),
            None => {
                let design = &self.design;
                let station = |p: [f64; 3]| {
                    let st = design
                        .alignment
                        .locate(Point::from_array(to_roadway.apply(p)));
                    [st.chainage, st.y, st.z]
                };
                self.occ.locate(&self.grid, &station, None, pts, band, out)
            }
        }
    }

    /// Judges and merges a scan read in pieces.
    pub fn finish_scan<F: Frame>(&mut self, scan: PendingScan<F>) -> ScanSummary {
        let Pending {
            chain,
            located,
            removed,
            near,
            image,
            points,
            in_raster,
            near_outline,
            face: face_hits,
            direct,
        } = scan.inner;
        let ev = checks::ScanEvidence {
            points,
            located: &located,
            in_raster,
            near_outline,
            outside_raster: removed.outside_raster,
            near,
        };
        let placement = checks::placement(&self.config.faults, &ev);
        // The checks judge a machine's scan (its scanner position known); a survey file
        // registered in the roadway or mine frame is taken as it is, with warnings.
        let judged = !direct && chain.origin.is_some();
        let (mut faults, mut warnings) = (Vec::new(), Vec::new());
        for f in placement {
            match f {
                ScanFault::WrongRoadway { .. } if judged => faults.push(f),
                _ => warnings.push(f),
            }
        }
        if judged {
            // The partial-scan check's reference: the last accepted scans (a bounded
            // number, so that a shift of scans costs each scan no more than the first).
            let prior: Vec<u64> = self
                .scans
                .iter()
                .rev()
                .filter(|s| s.faults.is_empty())
                .take(checks::PRIOR_SCANS)
                .map(|s| s.points)
                .collect();
            let mut probe = surface::SurfaceProbe::default();
            let surface = |i: u32, u: u32| probe.at(self, i, u);
            faults.extend(checks::assess(
                &self.config.faults,
                &self.grid,
                &ev,
                &prior,
                surface,
            ));
        }
        let f = &self.config.filter;
        let face = match f.face {
            FaceRule::None => None,
            FaceRule::Given(s) => Some(s),
            FaceRule::Auto => face_hits.and_then(|h| find_face(&self.grid, f.face_coverage, &h)),
        };
        let merged = faults.is_empty() || !self.config.faults.reject;
        let mut cleared = 0;
        if merged {
            if let (Some(img), Some(o)) = (&image, chain.origin) {
                // The cells this scan hits are not seen through by it: staged first,
                // left alone by its clearing (a direct scan staged them piece by piece).
                if !direct {
                    self.occ.stage(&located);
                }
                cleared = self.clear(&chain.to_roadway, o, img);
            }
            self.occ.unstage();
            if !direct {
                self.occ.commit_par(&located, self.config.threads);
            }
            self.occ.shrink();
        } else if direct {
            self.occ.unstage();
        }
        if let Some(img) = image {
            self.spare_image.put(img);
        }
        let summary = ScanSummary {
            index: self.scans.len(),
            points,
            points_in_raster: in_raster,
            face_chainage_m: face,
            cleared_cells: cleared,
            merged,
            faults,
            warnings,
            removed,
        };
        self.scans.push(summary.clone());
        summary
    }

    /// Free-space clearing of one scan around its scanner `origin` (input frame).
    fn clear(&mut self, to_roadway: &Rigid, origin: [f64; 3], img: &RangeImage) -> u64 {
        let f = &self.config.filter;
        let noise = f.clear_noise_m;
        let reach_img = img.max_range_m().min(f.max_range_m);
        // On a curve a cell within reach can lie farther along the chainage than the
        // reach: give it the section's half-size on top.
        let reach = reach_img + self.design.section.outline().half_diagonal();
        let threads = self.config.threads;
        let design = &self.design;
        match &self.straight {
            Some(s) => {
                let to = s.after(to_roadway);
                let from = to.inverse();
                let s_o = to.apply(origin)[0];
                if !s_o.is_finite() {
                    return 0;
                }
                self.occ.clear(
                    &self.grid,
                    img,
                    origin,
                    s_o,
                    reach,
                    noise,
                    &|st| from.apply(st),
                    threads,
                )
            }
            None => {
                let back = to_roadway.inverse();
                let o_st = design
                    .alignment
                    .locate(Point::from_array(to_roadway.apply(origin)));
                if !(o_st.chainage.is_finite() && o_st.y.is_finite() && o_st.z.is_finite()) {
                    return 0;
                }
                let place = |st: [f64; 3]| {
                    let p = design.alignment.place(Station {
                        chainage: st[0],
                        y: st[1],
                        z: st[2],
                    });
                    back.apply(p.to_array())
                };
                self.occ.clear(
                    &self.grid,
                    img,
                    origin,
                    o_st.chainage,
                    reach,
                    noise,
                    &place,
                    threads,
                )
            }
        }
    }

    /// The working face the map stands for: the last face found by a merged scan (a
    /// rejected scan's face is not trusted), m.
    pub fn face_chainage_m(&self) -> Option<f64> {
        match self.config.filter.face {
            FaceRule::Given(s) => Some(s),
            FaceRule::None => None,
            FaceRule::Auto => self
                .scans
                .iter()
                .rev()
                .filter(|s| s.merged)
                .find_map(|s| s.face_chainage_m),
        }
    }

    /// The first slice at or beyond the face: slices whose centre lies before
    /// face − setback are excavated.
    fn face_limit(&self) -> u32 {
        let e1 = self.grid.cell().along;
        self.face_chainage_m().map_or(u32::MAX, |f| {
            let l = ((f - self.config.filter.face_setback_m) / e1 - 0.5).ceil();
            l.clamp(0.0, u32::MAX as f64) as u32
        })
    }

    /// Calls `f` for every counted cell of slices `[from, to)` (chunk order) with its
    /// table index, score, points and classes `(configured rule, other rule)`.
    fn for_each_counted(
        &self,
        from: u32,
        to: u32,
        mut f: impl FnMut(u32, u32, u8, CellPoints, (CellClass, CellClass)),
    ) {
        let lim = self.face_limit();
        let min = self.config.min_score();
        let nk = self.grid.k_range().1;
        let rule = self.config.rule;
        self.occ.for_each_cell(from, to, |i, j, k, score, pts| {
            if score < min {
                return;
            }
            let t = j * nk + k;
            let classes = if i >= lim {
                (CellClass::NotExcavated, CellClass::NotExcavated)
            } else {
                let (centre, points) = classes_of(
                    self.grid.section_cell_at(t).zone,
                    pts.under_point(),
                    pts.over_point(),
                );
                match rule {
                    ClassRule::Centre => (centre, points),
                    ClassRule::Points => (points, centre),
                }
            };
            f(i, t, score, pts, classes);
        });
    }

    /// Counted cells per class under the configured rule, without building the cells.
    ///
    /// Counted again only in the chunks that changed since the last call (`counts.rs`):
    /// the same figures as [`RoadwayMap::counts_anew`], at the cost of what changed.
    pub fn counts(&self) -> ClassCounts {
        use crate::raster::OCC_CHUNK_SLICES;
        let slices = self.grid.slices();
        let (lim, min, rule) = (self.face_limit(), self.config.min_score(), self.config.rule);
        let span = |ci: usize| {
            let from = ci as u32 * OCC_CHUNK_SLICES;
            (from, (from + OCC_CHUNK_SLICES).min(slices))
        };
        self.count_cache.total(
            self.occ.chunks(),
            |ci| {
                let (from, to) = span(ci);
                counts::CountKey {
                    generation: self.occ.chunk_generation(ci),
                    face: lim.clamp(from, to),
                    min_score: min,
                    rule,
                }
            },
            |ci| {
                let (from, to) = span(ci);
                self.counts_between(from, to)
            },
        )
    }

    /// [`RoadwayMap::counts`] counted over every cell now (the reference it is tested
    /// against).
    pub fn counts_anew(&self) -> ClassCounts {
        self.counts_between(0, self.grid.slices())
    }

    fn counts_between(&self, from: u32, to: u32) -> ClassCounts {
        let mut c = ClassCounts::default();
        self.for_each_counted(from, to, |_, _, _, _, (class, _)| c.add(class));
        c
    }

    /// Every counted cell with its class, in cell-key order.
    pub fn classified_cells(&self) -> Vec<ClassifiedCell> {
        self.classified_cells_between(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// [`RoadwayMap::classified_cells`] of the slices whose centre lies in
    /// `[from_m, to_m)` of chainage: near the machine it costs what the window holds.
    pub fn classified_cells_between(&self, from_m: f64, to_m: f64) -> Vec<ClassifiedCell> {
        let (from, to) = self.slices_between(from_m, to_m);
        // On a straight design the roadway point of a station is one rigid map.
        let back = self.straight.map(|s| s.inverse());
        // The cells come chunk by chunk, block by block: sorted first as 16-byte records
        // by (slice, table index) — the cell-key order, as the key grows with both — and
        // only then built (a sort of the 120-byte cells took a fifth of `detect`).
        let mut found: Vec<(u64, CellPoints, u8, CellClass, CellClass)> = Vec::new();
        self.for_each_counted(from, to, |i, t, score, pts, (class, other)| {
            found.push((((i as u64) << 32) | t as u64, pts, score, class, other));
        });
        found.sort_unstable_by_key(|c| c.0);
        found
            .into_iter()
            .map(|(it, pts, score, class, other)| {
                let (i, t) = ((it >> 32) as u32, it as u32);
                let (j, k) = self.grid.jk_of(t);
                let key = self.occ.key(i, j, k);
                let sc = self.grid.section_cell_at(t);
                let centre = self.grid.centre(key);
                ClassifiedCell {
                    key,
                    centre,
                    centre_roadway: match &back {
                        Some(b) => {
                            Point::from_array(b.apply([centre.chainage, centre.y, centre.z]))
                        }
                        None => self.design.alignment.place(centre),
                    },
                    zone: sc.zone,
                    class,
                    other_rule_class: other,
                    score,
                    points: pts.points(),
                    centre_delta_m: sc.delta as f64,
                    mean_delta_m: pts.mean_delta_m(sc.delta),
                    under_point: pts.under_point(),
                    over_point: pts.over_point(),
                }
            })
            .collect()
    }

    /// The slices `[from, to)` whose centre lies in `[from_m, to_m)` (what
    /// [`RoadwayMap::report_between`] reports).
    fn slices_between(&self, from_m: f64, to_m: f64) -> (u32, u32) {
        let e1 = self.grid.cell().along;
        let slice = |s: f64| {
            ((s / e1) - 0.5)
                .ceil()
                .clamp(0.0, self.grid.slices() as f64) as u32
        };
        (slice(from_m), slice(to_m))
    }

    /// The unrolled map: the as-built surface of every observed column (slice, outline
    /// bin), sorted by (slice, bin).
    pub fn columns(&self) -> Vec<Column> {
        self.columns_between(0, self.grid.slices())
    }

    /// The column (slice `i`, outline bin `u`) of this map's grid with its surface at
    /// deviation `delta_m` over `points` points, as [`RoadwayMap::columns`] gives it (its
    /// bands and area): a column read back from elsewhere (the office's store).
    pub fn column(&self, i: u32, u: u32, delta_m: f64, points: u32) -> Column {
        surface::column_at(self, i, u, delta_m, points)
    }

    /// The columns of a run of slices from `first` given as whole millimetres of δ,
    /// `u_bins` a slice ([`UNSEEN_MM`]: none), appended to `out`: [`RoadwayMap::column`]
    /// of each (the office's map, read back from the surface the machine sent).
    pub fn columns_of_mm(&self, first: u32, mm: &[i16], out: &mut Vec<Column>) {
        surface::columns_of_mm(self, first, mm, out)
    }

    /// [`RoadwayMap::columns`] of slices `[from, to)` only.
    pub fn columns_between(&self, from: u32, to: u32) -> Vec<Column> {
        surface::columns(self, from, to)
    }

    /// Classifies the map and measures it.
    pub fn report(&self) -> Report {
        self.report_between(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// [`RoadwayMap::report`] and the [`RoadwayMap::classified_cells`] it was made from,
    /// listed once (a command that writes both lists them once).
    pub fn report_and_cells(&self) -> (Report, Vec<ClassifiedCell>) {
        let cells = self.classified_cells();
        let r = self.report_of_window(&cells, f64::NEG_INFINITY, f64::INFINITY);
        (r, cells)
    }

    /// [`RoadwayMap::report`] of the slices whose centre lies in `[from_m, to_m)`: the
    /// region around the machine that the live mode reports after every scan, at the cost
    /// of what the window holds. Counts, volumes and sections are of the window; the scan
    /// summaries and the face are the map's.
    pub fn report_between(&self, from_m: f64, to_m: f64) -> Report {
        self.report_of_window(&self.classified_cells_between(from_m, to_m), from_m, to_m)
    }

    /// [`RoadwayMap::report_between`] from the window's cells already listed by
    /// [`RoadwayMap::classified_cells_between`] with the same bounds.
    pub fn report_of_window(&self, cells: &[ClassifiedCell], from_m: f64, to_m: f64) -> Report {
        self.window_report(cells, from_m, to_m, &self.scans).0
    }

    /// The window's figures of [`RoadwayMap::report_of_window`] — counts, volumes,
    /// sections, the face — and the window's columns they were made from (the live mode
    /// sends them to the operator's page), with the slices `[from, to)` they cover; the
    /// report holds no scan summaries and no filter counts. The live loop makes one after
    /// every scan: copying every scan's summary into it grew with the shift.
    pub fn report_and_columns_of_window(
        &self,
        cells: &[ClassifiedCell],
        from_m: f64,
        to_m: f64,
    ) -> (Report, Vec<Column>, (u32, u32)) {
        self.window_report(cells, from_m, to_m, &[])
    }

    fn window_report(
        &self,
        cells: &[ClassifiedCell],
        from_m: f64,
        to_m: f64,
        scans: &[ScanSummary],
    ) -> (Report, Vec<Column>, (u32, u32)) {
        let (from, to) = self.slices_between(from_m, to_m);
        let columns = self.columns_between(from, to);
        let mut r = report::build(&report::Parts {
            cell: self.grid.cell(),
            u_bins: self.grid.u_bins(),
            u_bin_m: self.grid.u_bin_m(),
            design_area_m2: self.design.section.outline().area(),
            foot: &self.foot,
            rule: self.config.rule,
            section_step_m: self.config.section_step_m,
            min_coverage: self.config.min_coverage,
            cells,
            columns: &columns,
            scans,
            face_chainage_m: self.face_chainage_m(),
        });
        report::add_stations(&mut r, &self.design.alignment);
        (r, columns, (from, to))
    }
}

/// On a design of one straight element, roadway → (chainage, y, z) is one rigid map;
/// the hot loop folds it into the scan's transform instead of projecting per point.
fn straight_station(design: &Design) -> Option<Rigid> {
    let specs = design.alignment.specs();
    if specs.len() != 1 || specs[0].radius_m.is_some() {
        return None;
    }
    let (c, x, y, z) = design.alignment.frame_at(0.0);
    let t = [
        -(x[0] * c[0] + x[1] * c[1] + x[2] * c[2]),
        -(y[0] * c[0] + y[1] * c[1] + y[2] * c[2]),
        -(z[0] * c[0] + z[1] * c[1] + z[2] * c[2]),
    ];
    Some(Rigid::from_rows([x, y, z], t))
}

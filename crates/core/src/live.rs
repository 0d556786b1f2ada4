//! The live map: the occupancy layer driven scan by scan, as a machine's controller
//! runs it beside the lidar.
//!
//! Per scan: frame chain → station → cell → zone of the cell centre → hit score
//! ([`Occupancy`]), after free-space clearing against the scan's range image. No
//! per-point δ statistics are kept (that is the [`crate::detect::Detector`]'s report
//! path): cells are classified by the paper's centre rule, which is what the
//! compensation planner needs, and a whole scan costs a few milliseconds.

use crate::design::Design;
use crate::detect::{
    find_face, straight_station, Affine, BodyBox, CellClass, ClassCounts, ClassifiedCell, FaceRule,
    CLEAR_BIN_DEG,
};
use crate::error::{within, Result};
use crate::frames::{Body, Lidar, Point, Roadway, Transform};
use crate::raster::{
    CellSize, CellStats, HitCounts, Occupancy, RangeImage, RangeLimits, RasterGrid, Xyz, Zone,
    OCC_HIT,
};

/// Settings of a [`LiveMap`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LiveConfig {
    /// Margin of the raster beyond the outline's bounding box, m.
    pub margin_m: f64,
    /// Free-space clearing for scans whose scanner position is known.
    pub clearing: bool,
    /// Range image bin, degrees: about the scanner's angular step.
    pub clear_bin_deg: f64,
    /// Range noise allowed before a return counts as beyond a cell, m.
    pub clear_noise_m: f64,
    /// Returns nearer than this to the scanner are dropped (the machine itself), m.
    pub min_range_m: f64,
    /// Returns farther than this are dropped, m.
    pub max_range_m: f64,
    /// Score a cell needs to be counted and classified ([`OCC_HIT`] per point; 4: two
    /// points, a lone return is noise).
    pub min_score: u8,
    /// Where the working face is: cells at or beyond it are not yet excavated, never
    /// under-excavation. `Auto` (the default) finds it in every scan, as the detector
    /// does; `None` says the scans hold no face (the whole design length is cut).
    pub face: FaceRule,
    /// Share of the drivable section a scan's points must cover within 0.5 m for
    /// `FaceRule::Auto` to take it as the face.
    pub face_coverage: f64,
    /// Cells within this of the working face are left to the face, m.
    pub face_setback_m: f64,
    /// Threads for mapping and clearing (1: the caller's thread only).
    pub threads: usize,
    /// Boxes of the machine body frame whose points are the machine itself (lidar
    /// scans only: they come with the mount).
    pub body_mask: Vec<BodyBox>,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            margin_m: 0.5,
            clearing: true,
            clear_bin_deg: 0.25,
            clear_noise_m: 0.01,
            min_range_m: 0.5,
            max_range_m: 60.0,
            min_score: 2 * OCC_HIT,
            face: FaceRule::Auto,
            face_coverage: 0.5,
            face_setback_m: 0.2,
            threads: 1,
            body_mask: Vec::new(),
        }
    }
}

impl LiveConfig {
    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        within("live.margin_m", self.margin_m, 0.0, 20.0, "m")?;
        within(
            "live.clear_bin_deg",
            self.clear_bin_deg,
            CLEAR_BIN_DEG.0,
            CLEAR_BIN_DEG.1,
            "degrees",
        )?;
        within("live.clear_noise_m", self.clear_noise_m, 0.0, 1.0, "m")?;
        within("live.min_range_m", self.min_range_m, 0.0, 100.0, "m")?;
        within("live.max_range_m", self.max_range_m, 0.1, 1.0e4, "m")?;
        within("live.min_score", self.min_score as f64, 1.0, 15.0, "score")?;
        within("live.face_setback_m", self.face_setback_m, 0.0, 10.0, "m")?;
        within(
            "live.face_coverage",
            self.face_coverage,
            0.01,
            1.0,
            "(fraction)",
        )?;
        if let FaceRule::Given(s) = self.face {
            within("live.face", s, -1.0e5, 1.0e5, "m of chainage")?;
        }
        within("live.threads", self.threads as f64, 1.0, 1024.0, "threads")?;
        BodyBox::validate_all(&self.body_mask)?;
        if self.min_range_m >= self.max_range_m {
            return Err(crate::CoreError::InvalidValue {
                field: "live.min_range_m".into(),
                value: self.min_range_m,
                expected: format!("less than live.max_range_m ({})", self.max_range_m),
            });
        }
        Ok(())
    }
}

/// What one scan did to the live map.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct LiveScan {
    /// Points given.
    pub points: u64,
    /// Mapping counts: in the raster, outside, out of range, per zone, new cells.
    pub hits: HitCounts,
    /// Points on the machine body (the body mask).
    pub masked: u64,
    /// Cells this scan saw through and freed.
    pub cleared_cells: u64,
    /// Occupied cells after the scan.
    pub occupied_cells: u64,
}

/// How points of a scan's frame reach (chainage, y, z), and back.
#[derive(Clone, Copy, Debug)]
enum StationMap {
    /// One straight element: a rigid map both ways.
    Straight { to: Affine, from: Affine },
    /// Curves: input → roadway, then the alignment's projection.
    Curved {
        to_roadway: Affine,
        from_roadway: Affine,
    },
}

/// Points a worker of the range image takes at a time.
const IMAGE_RUN: usize = 4096;

/// Adds the returns of `pts` within the squared range limits around `o` to `img`.
/// Gathered in batches for [`RangeImage::add_all`].
fn fill_image<P: Xyz>(img: &mut RangeImage, pts: &[P], o: [f64; 3], rmin2: f64, rmax2: f64) {
    const N: usize = 64;
    let mut batch = [[0f64; 3]; N];
    let mut n = 0;
    for p in pts {
        let p = p.xyz();
        let v = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        batch[n] = v;
        n += (r2 >= rmin2 && r2 <= rmax2) as usize;
        if n == N {
            img.add_all(&batch);
            n = 0;
        }
    }
    img.add_all(&batch[..n]);
}

/// (chainage, y, z) of a point of a scan's frame on a design with curves: into the
/// roadway frame, then the alignment's projection.
#[inline]
fn curve_station(design: &Design, to_roadway: &Affine, p: [f64; 3]) -> [f64; 3] {
    let st = design
        .alignment
        .locate(Point::from_array(to_roadway.apply(p)));
    [st.chainage, st.y, st.z]
}

/// The occupancy of a designed roadway, scan by scan.
#[derive(Clone, Debug)]
pub struct LiveMap {
    design: Design,
    grid: RasterGrid,
    occ: Occupancy,
    config: LiveConfig,
    straight: Option<Affine>,
    face_chainage_m: Option<f64>,
    /// Range images, one per thread, kept between scans.
    images: Vec<RangeImage>,
}

impl LiveMap {
    /// An empty map of `design` with cells of `cell`.
    pub fn new(design: &Design, cell: CellSize, config: LiveConfig) -> Result<LiveMap> {
        config.validate()?;
        let grid = RasterGrid::new(design, cell, config.margin_m)?;
        let mut occ = Occupancy::new(&grid);
        // The helper threads now, not in the first scan.
        occ.team(config.threads);
        Ok(LiveMap {
            occ,
            grid,
            design: design.clone(),
            straight: straight_station(design),
            face_chainage_m: match config.face {
                FaceRule::Given(s) => Some(s),
                _ => None,
            },
            config,
            images: Vec::new(),
        })
    }

    /// The raster.
    pub fn grid(&self) -> &RasterGrid {
        &self.grid
    }
    /// The occupancy scores.
    pub fn occupancy(&self) -> &Occupancy {
        &self.occ
    }
    /// The settings.
    pub fn config(&self) -> &LiveConfig {
        &self.config
    }
    /// Sets the threads used from now on (at least 1).
    pub fn set_threads(&mut self, threads: usize) {
        self.config.threads = threads.max(1);
        self.occ.team(self.config.threads);
    }
    /// Sets the working face, m of chainage (`FaceRule::Given`; `None`: the scans hold
    /// no face): cells at or beyond it are not yet excavated.
    pub fn set_face_chainage(&mut self, face_m: Option<f64>) {
        self.face_chainage_m = face_m.filter(|f| f.is_finite());
        self.config.face = match self.face_chainage_m {
            Some(s) => FaceRule::Given(s),
            None => FaceRule::None,
        };
    }

    /// The working face in use, m of chainage (`None`: no face).
    pub fn face_chainage_m(&self) -> Option<f64> {
        self.face_chainage_m
    }

    fn map_for(&self, to_roadway: Affine) -> StationMap {
        match &self.straight {
            Some(s) => {
                let to = s.after(&to_roadway);
                StationMap::Straight {
                    to,
                    from: to.inverse(),
                }
            }
            None => StationMap::Curved {
                to_roadway,
                from_roadway: to_roadway.inverse(),
            },
        }
    }

    /// Adds a scan whose points are in the roadway frame; `origin` is the scanner's
    /// position (range limits and clearing need it).
    pub fn add_roadway_scan<P: Xyz>(
        &mut self,
        pts: &[P],
        origin: Option<Point<Roadway>>,
    ) -> LiveScan {
        let map = self.map_for(Affine::identity());
        let origin = origin
            .map(|o| o.to_array())
            .filter(|o| o.iter().all(|v| v.is_finite()));
        self.add(pts, map, origin)
    }

    /// Adds a scan in the lidar frame, carried through the mount and the machine's pose.
    pub fn add_lidar_scan<P: Xyz>(
        &mut self,
        pts: &[P],
        mount: &Transform<Lidar, Body>,
        pose: &Transform<Body, Roadway>,
    ) -> LiveScan {
        let map = self.map_for(Affine::of(&mount.then(pose)));
        if self.config.body_mask.is_empty() {
            return self.add(pts, map, Some([0.0; 3]));
        }
        let to_body = Affine::of(mount);
        let kept: Vec<[f64; 3]> = pts
            .iter()
            .map(Xyz::xyz)
            .filter(|p| {
                let q = to_body.apply(*p);
                !self.config.body_mask.iter().any(|b| b.contains(q))
            })
            .collect();
        let mut scan = self.add(&kept, map, Some([0.0; 3]));
        scan.masked = (pts.len() - kept.len()) as u64;
        scan.points = pts.len() as u64;
        scan
    }

    fn add<P: Xyz>(&mut self, pts: &[P], map: StationMap, origin: Option<[f64; 3]>) -> LiveScan {
        let threads = self.config.threads.max(1);
        let range = origin.map(|o| RangeLimits {
            origin: o,
            min_m: self.config.min_range_m,
            max_m: self.config.max_range_m,
        });
        let mut cleared = 0;
        let mut image_back = None;
        let clearing = self.config.clearing && origin.is_some();
        // With clearing the scan's own cells are found first: clearing leaves them alone
        // (a cell the scan hits it has not seen through), then they are hit.
        let mut staged = None;
        if let (true, Some(o)) = (clearing, origin) {
            let (counts, image) = self.stage_and_image(pts, &map, range, o, threads);
            staged = Some(counts);
            let s_o = self.station_of(&map, o)[0];
            // On a curve a cell within the image's reach can lie farther along the
            // chainage than the reach: give it the section's half-size on top.
            let reach = image.max_range_m() + self.design.section.outline().half_diagonal();
            let design = &self.design;
            cleared = match map {
                StationMap::Straight { from, .. } => self.occ.clear(
                    &self.grid,
                    &image,
                    o,
                    s_o,
                    reach,
                    self.config.clear_noise_m,
                    &|st| from.apply(st),
                    threads,
                ),
                StationMap::Curved { from_roadway, .. } => self.occ.clear(
                    &self.grid,
                    &image,
                    o,
                    s_o,
                    reach,
                    self.config.clear_noise_m,
                    &|st: [f64; 3]| {
                        let p = design.alignment.place(crate::design::Station {
                            chainage: st[0],
                            y: st[1],
                            z: st[2],
                        });
                        from_roadway.apply(p.to_array())
                    },
                    threads,
                ),
            };
            image_back = Some(image);
        }
        let design = &self.design;
        let hits = match (staged, map) {
            (Some(mut counts), _) => {
                counts.new_cells = self.occ.commit_staged();
                counts
            }
            (None, StationMap::Straight { to, .. }) => {
                self.occ.add_points_par(&to, range, pts, threads)
            }
            (None, StationMap::Curved { to_roadway, .. }) => self.occ.add_points_par(
                &|p| curve_station(design, &to_roadway, p),
                range,
                pts,
                threads,
            ),
        };
        if let Some(img) = image_back {
            self.images.insert(0, img);
        }
        self.occ.shrink();
        if self.config.face == FaceRule::Auto {
            // The face of this scan; a scan that shows none keeps the one before.
            if let Some(f) = self.scan_face(pts, &map, range) {
                self.face_chainage_m = Some(f);
            }
        }
        LiveScan {
            points: pts.len() as u64,
            masked: 0,
            hits,
            cleared_cells: cleared,
            occupied_cells: self.occ.occupied_cells(),
        }
    }

    /// The face in one scan's points, the detector's rule (`detect::find_face`).
    fn scan_face<P: Xyz>(
        &self,
        pts: &[P],
        map: &StationMap,
        range: Option<RangeLimits>,
    ) -> Option<f64> {
        let mut cells = Vec::new();
        match map {
            StationMap::Straight { to, .. } => {
                self.occ
                    .cells_in_zone(to, range, pts, Zone::Drivable, &mut cells)
            }
            StationMap::Curved { to_roadway, .. } => self.occ.cells_in_zone(
                &|p| curve_station(&self.design, to_roadway, p),
                range,
                pts,
                Zone::Drivable,
                &mut cells,
            ),
        }
        let located: Vec<(u32, u32, f32)> = cells.into_iter().map(|(i, t)| (i, t, 0.0)).collect();
        find_face(&self.grid, self.config.face_coverage, &located)
    }

    fn station_of(&self, map: &StationMap, p: [f64; 3]) -> [f64; 3] {
        match map {
            StationMap::Straight { to, .. } => to.apply(p),
            StationMap::Curved { to_roadway, .. } => curve_station(&self.design, to_roadway, p),
        }
    }

    /// Stages the scan's hits ([`Occupancy::stage_points`]) and builds its range image
    /// around `o`, on `threads` threads: the caller stages while the helpers fill
    /// images, then it fills too, runs of points taken as the workers free up (a point
    /// costs the image about 1.6 times what it costs the staging); the images are
    /// merged into the largest. The image is the same however its points were shared
    /// out ([`RangeImage::merge`]). Measured with `cutmap-bench` on the project's 2-core
    /// VM, a 45 k-point scan: 0.57 ms for both on one thread, 0.38 ms on two (when the
    /// staging ran first and the image on halves of the points, with the image point by
    /// point: 0.82 ms on one thread, 0.68 on two).
    fn stage_and_image<P: Xyz>(
        &mut self,
        pts: &[P],
        map: &StationMap,
        range: Option<RangeLimits>,
        o: [f64; 3],
        threads: usize,
    ) -> (HitCounts, RangeImage) {
        let design = &self.design;
        let stage = |occ: &mut Occupancy| match *map {
            StationMap::Straight { to, .. } => occ.stage_points(&to, range, pts),
            StationMap::Curved { to_roadway, .. } => {
                occ.stage_points(&|p| curve_station(design, &to_roadway, p), range, pts)
            }
        };
        let (workers, team) = match threads > 1 && pts.len() >= IMAGE_RUN {
            true => self.occ.team(threads),
            false => (1, Default::default()),
        };
        let (rmin2, rmax2) = (
            self.config.min_range_m.powi(2),
            self.config.max_range_m.powi(2),
        );
        let bin = self.config.clear_bin_deg;
        // One image per worker, kept between scans (every one used is reset).
        let mut images = std::mem::take(&mut self.images);
        images.truncate(workers);
        images.resize_with(workers, || RangeImage::new(bin));
        if workers <= 1 {
            let counts = stage(&mut self.occ);
            let mut img = images.remove(0);
            img.reset();
            fill_image(&mut img, pts, o, rmin2, rmax2);
            self.images = images;
            return (counts, img);
        }
        use std::sync::atomic::{AtomicUsize, Ordering};
        use std::sync::{Mutex, PoisonError};
        fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
            m.lock().unwrap_or_else(PoisonError::into_inner)
        }
        let occ = Mutex::new(&mut self.occ);
        let staged = Mutex::new(HitCounts::default());
        let slots: Vec<Mutex<&mut RangeImage>> = images.iter_mut().map(Mutex::new).collect();
        let next = AtomicUsize::new(0);
        team.run(workers, |w| {
            let mut img = lock(&slots[w]);
            img.reset();
            if w == 0 {
                *lock(&staged) = stage(&mut lock(&occ));
            }
            loop {
                let r = next.fetch_add(1, Ordering::Relaxed);
                let Some(part) = pts.chunks(IMAGE_RUN).nth(r) else {
                    break;
                };
                fill_image(&mut img, part, o, rmin2, rmax2);
            }
        });
        drop(slots);
        let counts = staged.into_inner().unwrap_or_else(PoisonError::into_inner);
        // The smaller images into the largest (the same result either way).
        let most = (0..images.len())
            .max_by_key(|&i| images[i].bins_held())
            .unwrap_or(0);
        images.swap(0, most);
        let (first, rest) = images.split_at_mut(1);
        for img in rest.iter() {
            first[0].merge(img);
        }
        let first = images.remove(0);
        self.images = images;
        (counts, first)
    }

    /// The first slice at or beyond the face (the detector's rule: slices whose centre
    /// lies before face − setback are excavated).
    fn face_limit(&self) -> u32 {
        let e1 = self.grid.cell().along;
        self.face_chainage_m.map_or(u32::MAX, |f| {
            ((f - self.config.face_setback_m) / e1 - 0.5)
                .ceil()
                .clamp(0.0, u32::MAX as f64) as u32
        })
    }

    /// Calls `f(i, j, k, score, class)` for every counted cell (at least
    /// [`LiveConfig::min_score`]) of slices `[from, to)`, classified by the centre rule.
    fn for_each_classified(
        &self,
        from: u32,
        to: u32,
        mut f: impl FnMut(u32, u32, u32, u8, CellClass),
    ) {
        let lim = self.face_limit();
        let nk = self.grid.k_range().1;
        let min = self.config.min_score;
        self.occ.for_each_occupied(from, to, |i, j, k, score| {
            if score < min {
                return;
            }
            let class = if i >= lim {
                CellClass::NotExcavated
            } else {
                match self.grid.section_cell_at(j * nk + k).zone {
                    Zone::Drivable => CellClass::Under,
                    Zone::Undrivable => CellClass::Over,
                    _ => CellClass::Within,
                }
            };
            f(i, j, k, score, class);
        });
    }

    /// Every counted cell (at least [`LiveConfig::min_score`]), classified by the centre
    /// rule, in cell-key order: what [`crate::plan::plan`] takes. Its statistics carry
    /// the score as hits and the centre's δ (the live map keeps no per-point δ). The
    /// whole map: near the machine, [`LiveMap::classified_cells_between`] costs what the
    /// window holds.
    pub fn classified_cells(&self) -> Vec<ClassifiedCell> {
        self.classified_cells_between(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// [`LiveMap::classified_cells`] of the slices whose centre lies in
    /// `[from_m, to_m)` of chainage.
    pub fn classified_cells_between(&self, from_m: f64, to_m: f64) -> Vec<ClassifiedCell> {
        let e1 = self.grid.cell().along;
        let slice = |s: f64| {
            ((s / e1) - 0.5)
                .ceil()
                .clamp(0.0, self.grid.slices() as f64) as u32
        };
        let (from, to) = (slice(from_m), slice(to_m));
        let nk = self.grid.k_range().1;
        let mut out = Vec::new();
        self.for_each_classified(from, to, |i, j, k, score, class| {
            let key = self.occ.key(i, j, k);
            let sc = self.grid.section_cell_at(j * nk + k);
            let hits = score.div_ceil(OCC_HIT) as u32;
            let centre = self.grid.centre(key);
            out.push(ClassifiedCell {
                key,
                centre,
                centre_roadway: self.design.alignment.place(centre),
                stats: CellStats {
                    hits,
                    excavated_hits: if class == CellClass::NotExcavated {
                        0
                    } else {
                        hits
                    },
                    delta_min: sc.delta,
                    delta_max: sc.delta,
                    delta_sum: sc.delta * hits as f32,
                },
                zone: sc.zone,
                class,
                other_rule_class: class,
            });
        });
        out.sort_unstable_by_key(|c| c.key);
        out
    }

    /// Counted cells per class (centre rule), without building the cells.
    pub fn counts(&self) -> ClassCounts {
        let mut c = ClassCounts::default();
        self.for_each_classified(0, self.grid.slices(), |_, _, _, _, class| match class {
            CellClass::Under => c.under += 1,
            CellClass::Over => c.over += 1,
            CellClass::Within => c.within += 1,
            CellClass::NotExcavated => c.not_excavated += 1,
        });
        c
    }

    /// Bytes held: the occupancy layer and the kept range images.
    pub fn bytes(&self) -> u64 {
        self.occ.bytes() + self.images.iter().map(RangeImage::bytes).sum::<u64>()
    }
}

//! The occupancy layer (`raster::Occupancy`) and the range image it clears against
//! (`raster::RangeImage`), checked against independent truth: a plain hash map of
//! saturating scores computed from the grid's cell size and offsets, and range images
//! built and queried by hand.

use std::collections::HashMap;

use cutmap_core::design::{Alignment, Design, Section, Shape, Tolerance};
use cutmap_core::raster::{
    CellKey, CellSize, HitCounts, Occupancy, RangeImage, RangeLimits, RasterGrid, OCC_CHUNK_SLICES,
    OCC_HIT, OCC_MISS, OCC_SCORE_MAX, PAR_MIN_POINTS,
};
use proptest::prelude::*;

fn design(length: f64, width: f64, height: f64) -> Design {
    Design::new(
        Alignment::straight(length).unwrap(),
        Section::new("section", Shape::Rectangle { width, height }).unwrap(),
        Tolerance::default(),
    )
    .unwrap()
}

fn grid(length: f64, width: f64, height: f64, cell: CellSize, margin: f64) -> RasterGrid {
    RasterGrid::new(&design(length, width, height), cell, margin).unwrap()
}

/// The identity station: on a single level straight along X the roadway frame *is*
/// (chainage, y, z), so test points are given as stations directly.
fn ident(p: [f64; 3]) -> [f64; 3] {
    p
}

type Cell3 = (u32, u32, u32);

/// The independent model of the occupancy layer: cell of a point by floor division of
/// the station by the cell edges, table-relative (j − j0, k − k0); +OCC_HIT per point,
/// saturating at OCC_SCORE_MAX.
struct Model {
    slices: u32,
    j0: i32,
    nj: u32,
    k0: i32,
    nk: u32,
    cell: CellSize,
    scores: HashMap<Cell3, u8>,
}

impl Model {
    fn new(g: &RasterGrid) -> Model {
        let (j0, nj) = g.j_range();
        let (k0, nk) = g.k_range();
        Model {
            slices: g.slices(),
            j0,
            nj,
            k0,
            nk,
            cell: g.cell(),
            scores: HashMap::new(),
        }
    }

    fn cell_of(&self, p: [f64; 3]) -> Option<Cell3> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let i = (p[0] / self.cell.along).floor();
        let j = (p[1] / self.cell.across).floor() - self.j0 as f64;
        let k = (p[2] / self.cell.up).floor() - self.k0 as f64;
        let ok = i >= 0.0
            && i < self.slices as f64
            && j >= 0.0
            && j < self.nj as f64
            && k >= 0.0
            && k < self.nk as f64;
        ok.then_some((i as u32, j as u32, k as u32))
    }

    /// Maps a batch the way the layer should; returns its expected counts.
    fn add(&mut self, g: &RasterGrid, range: Option<RangeLimits>, pts: &[[f64; 3]]) -> HitCounts {
        let mut c = HitCounts::default();
        for p in pts {
            if let Some(r) = range {
                let d2: f64 = (0..3).map(|a| (p[a] - r.origin[a]).powi(2)).sum();
                // A NaN distance is out of range too.
                if !(d2 >= r.min_m * r.min_m && d2 <= r.max_m * r.max_m) {
                    c.out_of_range += 1;
                    continue;
                }
            }
            match self.cell_of(*p) {
                None => c.outside_raster += 1,
                Some(cell) => {
                    c.in_raster += 1;
                    let key = CellKey {
                        i: cell.0 as i32,
                        j: cell.1 as i32 + self.j0,
                        k: cell.2 as i32 + self.k0,
                    };
                    c.per_zone[g.section_cell(key).zone as usize] += 1;
                    let s = self.scores.entry(cell).or_insert(0);
                    if *s == 0 {
                        c.new_cells += 1;
                    }
                    *s = (*s + OCC_HIT).min(OCC_SCORE_MAX);
                }
            }
        }
        c
    }
}

fn occupied(o: &Occupancy, from: u32, to: u32) -> HashMap<Cell3, u8> {
    let mut m = HashMap::new();
    o.for_each_occupied(from, to, |i, j, k, s| {
        assert!(
            m.insert((i, j, k), s).is_none(),
            "({i}, {j}, {k}) visited twice"
        );
    });
    m
}

/// Every cell of the model has its score in the layer, the layer holds nothing else,
/// and the counts agree.
fn assert_matches(o: &Occupancy, g: &RasterGrid, m: &Model) {
    for (&(i, j, k), &s) in &m.scores {
        assert_eq!(o.score(i, j, k), s, "score of ({i}, {j}, {k})");
        let key = o.key(i, j, k);
        assert_eq!(
            key,
            CellKey {
                i: i as i32,
                j: j as i32 + m.j0,
                k: k as i32 + m.k0
            }
        );
        assert_eq!(g.key_of(&g.centre(key)), Some(key));
    }
    assert_eq!(o.occupied_cells(), m.scores.len() as u64);
    let seen = occupied(o, 0, g.slices());
    assert_eq!(seen, m.scores, "for_each_occupied over the whole raster");
}

/// A point strictly inside cell (i, j, k) (table-relative), away from its faces by 5 %
/// of an edge: no rounding question about which cell it is in.
fn inside(g: &RasterGrid, c: Cell3, f: [f64; 3]) -> [f64; 3] {
    let cell = g.cell();
    let (j0, _) = g.j_range();
    let (k0, _) = g.k_range();
    let f = f.map(|v| 0.05 + 0.9 * v);
    [
        (c.0 as f64 + f[0]) * cell.along,
        ((c.1 as i32 + j0) as f64 + f[1]) * cell.across,
        ((c.2 as i32 + k0) as f64 + f[2]) * cell.up,
    ]
}

#[derive(Clone, Debug)]
enum Pt {
    /// A point inside a cell near the raster's corner (cells there get many points:
    /// saturation).
    Cluster(u32, u32, u32, [f64; 3]),
    /// A point inside any cell of the raster, given as fractions of its extent.
    Anywhere([f64; 3], [f64; 3]),
    /// Any coordinates in a box larger than the raster (some land outside).
    Loose([f64; 3]),
    /// Not a number, or infinite, in one coordinate.
    Hostile(usize, f64, [f64; 3]),
}

fn pt() -> impl Strategy<Value = Pt> {
    let unit = || [0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0];
    prop_oneof![
        4 => (0u32..3, 0u32..3, 0u32..3, unit()).prop_map(|(i, j, k, f)| Pt::Cluster(i, j, k, f)),
        3 => (unit(), unit()).prop_map(|(a, f)| Pt::Anywhere(a, f)),
        2 => [-3.0f64..15.0, -5.0f64..5.0, -2.0f64..6.0].prop_map(Pt::Loose),
        1 => (
            0usize..3,
            prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(1e300)],
            unit()
        )
            .prop_map(|(a, v, f)| Pt::Hostile(a, v, f)),
    ]
}

fn realise(g: &RasterGrid, p: &Pt) -> [f64; 3] {
    let (_, nj) = g.j_range();
    let (_, nk) = g.k_range();
    let n = [g.slices(), nj, nk];
    match p {
        Pt::Cluster(i, j, k, f) => inside(g, (*i, *j, *k), *f),
        Pt::Anywhere(a, f) => {
            let c = [0, 1, 2].map(|x| ((a[x] * n[x] as f64) as u32).min(n[x] - 1));
            inside(g, (c[0], c[1], c[2]), *f)
        }
        Pt::Loose(q) => *q,
        Pt::Hostile(a, v, f) => {
            let mut q = inside(g, (1, 1, 1), *f);
            q[*a] = *v;
            q
        }
    }
}

/// Raster shapes: (length, width, height, cell edges). Odd and even cell counts across
/// and up (the blocks are 2 × 2 there), a partial last chunk, several chunks.
const SHAPES: [(f64, f64, f64, [f64; 3]); 4] = [
    (10.0, 4.0, 3.0, [0.1, 0.1, 0.1]),
    (7.3, 3.3, 2.7, [0.13, 0.07, 0.11]),
    (2.0, 1.5, 1.0, [0.05, 0.25, 0.2]),
    (12.0, 5.0, 3.5, [0.3, 0.15, 0.1]),
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn add_points_matches_a_hash_map_model(
        shape in 0usize..SHAPES.len(),
        margin in prop_oneof![Just(0.0), Just(0.5), 0.0f64..1.0],
        batches in proptest::collection::vec(proptest::collection::vec(pt(), 0..300), 1..4),
        ranged in proptest::option::of(([-1.0f64..11.0, -2.0f64..2.0, 0.0f64..3.0], 0.0f64..2.0, 1.0f64..8.0)),
        f32_input in any::<bool>(),
    ) {
        let (len, w, h, e) = SHAPES[shape];
        let g = grid(len, w, h, CellSize::new(e[0], e[1], e[2]).unwrap(), margin);
        let mut o = Occupancy::new(&g);
        let mut m = Model::new(&g);
        let range = ranged.map(|(origin, min_m, extra)| RangeLimits { origin, min_m, max_m: min_m + extra });
        prop_assert_eq!(o.chunks() as u32, g.slices().div_ceil(OCC_CHUNK_SLICES));
        for batch in &batches {
            let pts: Vec<[f64; 3]> = batch.iter().map(|p| realise(&g, p)).collect();
            let got = if f32_input {
                // The layer reads f32 files too: the model sees the same f32 values.
                let p32: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|v| v as f32)).collect();
                let back: Vec<[f64; 3]> = p32.iter().map(|p| p.map(|v| v as f64)).collect();
                let want = m.add(&g, range, &back);
                let got = o.add_points(&ident, range, &p32);
                prop_assert_eq!(got, want);
                got
            } else {
                let want = m.add(&g, range, &pts);
                let got = o.add_points(&ident, range, &pts);
                prop_assert_eq!(got, want);
                got
            };
            prop_assert_eq!(got.in_raster, got.per_zone.iter().sum::<u64>());
            prop_assert_eq!(
                got.in_raster + got.outside_raster + got.out_of_range,
                batch.len() as u64
            );
            assert_matches(&o, &g, &m);
        }
        // A slice window of for_each_occupied is the model restricted to it.
        let (a, b) = (g.slices() / 3, g.slices() / 3 + OCC_CHUNK_SLICES + 5);
        let want: HashMap<Cell3, u8> =
            m.scores.iter().filter(|(c, _)| c.0 >= a && c.0 < b).map(|(c, s)| (*c, *s)).collect();
        prop_assert_eq!(occupied(&o, a, b), want);
        prop_assert!(occupied(&o, b, a).is_empty());
        prop_assert!(occupied(&o, g.slices(), u32::MAX).is_empty());
        // Cells next to occupied ones and never hit read 0.
        for &(i, j, k) in m.scores.keys() {
            for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                let n = (i + di, j + dj, k + dk);
                if !m.scores.contains_key(&n) {
                    prop_assert_eq!(o.score(n.0, n.1, n.2), 0);
                }
            }
        }
        if m.scores.is_empty() {
            prop_assert!(o.bytes() > 0, "the zone table at least");
        }
    }
}

/// Deterministic points over the whole raster plus outliers, from a fixed LCG.
fn many_points(g: &RasterGrid, n: usize, seed: u64, where_: &str) -> Vec<[f64; 3]> {
    let mut x = seed;
    let mut u = move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let len = g.slices() as f64 * g.cell().along;
    let (j0, nj) = g.j_range();
    let (k0, nk) = g.k_range();
    let (e2, e3) = (g.cell().across, g.cell().up);
    (0..n)
        .map(|t| {
            let s = match where_ {
                // All in one chunk: the split of chunks between threads is lopsided.
                "one_chunk" => 3.0 * g.cell().along + 0.5 * g.cell().along * u(),
                // Most in the first metre, the rest spread.
                "skewed" if t % 10 != 0 => u(),
                _ => -0.5 + (len + 1.0) * u(),
            };
            let y = (j0 as f64 - 1.0 + (nj as f64 + 2.0) * u()) * e2;
            let z = (k0 as f64 - 1.0 + (nk as f64 + 2.0) * u()) * e3;
            match t % 997 {
                0 => [f64::NAN, y, z],
                1 => [s, f64::INFINITY, z],
                _ => [s, y, z],
            }
        })
        .collect()
}

#[test]
fn parallel_mapping_equals_one_thread() {
    let g = grid(20.0, 4.0, 3.0, CellSize::cube(0.1).unwrap(), 0.5);
    assert!(g.slices() / OCC_CHUNK_SLICES >= 2);
    let n = 250_000;
    assert!(n >= PAR_MIN_POINTS);
    for (where_, threads) in [
        ("spread", 2),
        ("spread", 3),
        ("one_chunk", 2),
        ("skewed", 2),
    ] {
        let pts = many_points(&g, n, 7 + threads as u64, where_);
        let range = Some(RangeLimits {
            origin: [10.0, 0.0, 1.5],
            min_m: 0.5,
            max_m: 9.0,
        });
        for r in [None, range] {
            let mut one = Occupancy::new(&g);
            let mut par = Occupancy::new(&g);
            let mut model = Model::new(&g);
            // Twice: the second pass reuses the parallel path's scratch and hits
            // blocks that already exist.
            for pass in 0..2 {
                let want = model.add(&g, r, &pts);
                let a = one.add_points(&ident, r, &pts);
                let b = par.add_points_par(&ident, r, &pts, threads);
                assert_eq!(a, want, "{where_} {threads} {pass}: one thread vs model");
                assert_eq!(b, a, "{where_} {threads} {pass}: counts");
                assert_eq!(
                    occupied(&par, 0, g.slices()),
                    occupied(&one, 0, g.slices()),
                    "{where_} {threads} {pass}: scores"
                );
                assert_eq!(par.occupied_cells(), one.occupied_cells());
            }
            assert_matches(&par, &g, &model);
        }
    }
    // Below the threshold the parallel call is the one-thread call.
    let pts = many_points(&g, 1000, 3, "spread");
    let mut one = Occupancy::new(&g);
    let mut par = Occupancy::new(&g);
    assert_eq!(
        one.add_points(&ident, None, &pts),
        par.add_points_par(&ident, None, &pts, 2)
    );
    assert_eq!(occupied(&one, 0, g.slices()), occupied(&par, 0, g.slices()));
}

#[test]
fn hits_and_misses_by_hand() {
    // nk odd: the last block row is half used.
    let g = [2.6, 2.65, 2.7, 2.75]
        .iter()
        .map(|h| grid(5.0, 3.3, *h, CellSize::cube(0.1).unwrap(), 0.0))
        .find(|g| g.k_range().1 % 2 == 1)
        .expect("a height with an odd number of cells up");
    let (_, nj) = g.j_range();
    let (_, nk) = g.k_range();
    let mut o = Occupancy::new(&g);

    // One hit needs two misses to free.
    assert!(o.hit(20, 4, 6), "a free cell becomes occupied");
    assert_eq!(o.score(20, 4, 6), OCC_HIT);
    assert_eq!((OCC_HIT, OCC_MISS), (2, 1));
    assert!(!o.miss(20, 4, 6), "one miss leaves it occupied");
    assert_eq!(o.score(20, 4, 6), 1);
    assert_eq!(o.occupied_cells(), 1);
    assert!(o.miss(20, 4, 6), "the second miss frees it");
    assert_eq!(o.score(20, 4, 6), 0);
    assert_eq!(o.occupied_cells(), 0);
    assert!(!o.miss(20, 4, 6), "a free cell stays free");
    assert_eq!(o.score(20, 4, 6), 0);
    assert_eq!(o.occupied_cells(), 0);

    // Saturation: 2, 4, …, 14, then 15 however many more.
    let mut want = 0u8;
    for n in 0..20 {
        let new = o.hit(33, nj - 1, nk - 1);
        assert_eq!(new, n == 0);
        want = (want + OCC_HIT).min(OCC_SCORE_MAX);
        assert_eq!(o.score(33, nj - 1, nk - 1), want);
    }
    assert_eq!(want, OCC_SCORE_MAX);
    // A hit on a cell one miss below the top goes back to the top, not over it.
    assert!(!o.miss(33, nj - 1, nk - 1));
    assert!(!o.hit(33, nj - 1, nk - 1));
    assert_eq!(o.score(33, nj - 1, nk - 1), OCC_SCORE_MAX);
    // Its 63 block mates (same 16 slices, same 2 × 2 across and up) are untouched.
    let i0 = 33 / OCC_CHUNK_SLICES * OCC_CHUNK_SLICES;
    for i in i0..i0 + OCC_CHUNK_SLICES {
        for j in (nj - 1) & !1..=(nj - 1) | 1 {
            for k in (nk - 1) & !1..=(nk - 1) | 1 {
                if (i, j, k) != (33, nj - 1, nk - 1) {
                    assert_eq!(o.score(i, j, k), 0, "({i}, {j}, {k})");
                }
            }
        }
    }
    let mut seen = vec![];
    o.for_each_occupied(0, u32::MAX, |i, j, k, s| seen.push((i, j, k, s)));
    assert_eq!(seen, vec![(33, nj - 1, nk - 1, OCC_SCORE_MAX)]);
    // A saturated cell takes OCC_SCORE_MAX misses.
    for n in 1..OCC_SCORE_MAX {
        assert!(!o.miss(33, nj - 1, nk - 1), "miss {n}");
        assert_eq!(o.score(33, nj - 1, nk - 1), OCC_SCORE_MAX - n);
    }
    assert!(o.miss(33, nj - 1, nk - 1));
    assert_eq!(o.occupied_cells(), 0);
    o.for_each_occupied(0, u32::MAX, |i, j, k, s| panic!("({i}, {j}, {k}) = {s}"));

    // Outside the raster: nothing, no panic, no count.
    for (i, j, k) in [
        (g.slices(), 0, 0),
        (0, nj, 0),
        (0, 0, nk),
        (u32::MAX, u32::MAX, u32::MAX),
    ] {
        assert!(!o.hit(i, j, k));
        assert!(!o.miss(i, j, k));
        assert_eq!(o.score(i, j, k), 0);
    }
    assert_eq!(o.occupied_cells(), 0);
    // A miss on a cell of a block never made makes nothing.
    let before = o.bytes();
    assert!(!o.miss(3, 3, 3));
    assert_eq!(o.bytes(), before);
}

#[test]
fn clear_frees_a_seen_through_cell_in_two_scans() {
    // Straight: station = roadway frame, so `place` is the identity.
    let g = grid(20.0, 4.0, 3.0, CellSize::cube(0.1).unwrap(), 0.5);
    let (j0, _) = g.j_range();
    let (k0, _) = g.k_range();
    let origin = [5.0, 0.0, 1.5];
    // The cell holding (8.05, 0.05, 1.55): 3 m ahead of the scanner, on its axis.
    let key = g
        .key_of(&cutmap_core::design::Station {
            chainage: 8.05,
            y: 0.05,
            z: 1.55,
        })
        .unwrap();
    let (i, j, k) = (key.i as u32, (key.j - j0) as u32, (key.k - k0) as u32);
    // A cell behind the wall, on the same line of sight as a wall return.
    let hidden = (i, (22 - j0) as u32, k);
    for threads in [1, 2] {
        let mut o = Occupancy::new(&g);
        o.hit(i, j, k);
        o.hit(hidden.0, hidden.1, hidden.2);
        let score_hidden = o.score(hidden.0, hidden.1, hidden.2);
        let mut img = RangeImage::new(0.25);
        // A ray through the cell centre ending 5 m beyond it.
        let c = g.centre(key);
        img.add([
            c.chainage + 5.0 - origin[0],
            c.y - origin[1],
            c.z - origin[2],
        ]);
        // A wall return short of the hidden cell, on its line of sight.
        let h = g.centre(o.key(hidden.0, hidden.1, hidden.2));
        let dir = [h.chainage - origin[0], h.y - origin[1], h.z - origin[2]];
        let f = 0.8;
        img.add(dir.map(|v| v * f));
        let reach = img.max_range_m();
        let run =
            |o: &mut Occupancy| o.clear(&g, &img, origin, origin[0], reach, 0.01, &ident, threads);
        assert_eq!(run(&mut o), 0, "one miss leaves it occupied");
        assert_eq!(o.score(i, j, k), OCC_HIT - OCC_MISS);
        assert_eq!(run(&mut o), 1, "the second frees it");
        assert_eq!(o.score(i, j, k), 0);
        for _ in 0..3 {
            assert_eq!(run(&mut o), 0);
        }
        assert_eq!(
            o.score(hidden.0, hidden.1, hidden.2),
            score_hidden,
            "occluded: never cleared"
        );
        assert_eq!(o.occupied_cells(), 1);
        // Each ray through takes OCC_MISS off: four points (score 8), three rays
        // through the cell in three bins (1.5 bins apart) leave 5.
        let mut o = Occupancy::new(&g);
        for _ in 0..4 {
            o.hit(i, j, k);
        }
        assert_eq!(o.score(i, j, k), 4 * OCC_HIT);
        let mut three = RangeImage::new(0.25);
        let v = [c.chainage - origin[0], c.y - origin[1], c.z - origin[2]];
        for dy in [0.0, 0.02, -0.02] {
            three.add([2.0 * v[0], 2.0 * (v[1] + dy), 2.0 * v[2]]);
        }
        assert_eq!(three.rays_through(v, 0.05, 0.05 * 3f64.sqrt(), 0.01), 3);
        let reach3 = three.max_range_m();
        assert_eq!(
            o.clear(&g, &three, origin, origin[0], reach3, 0.01, &ident, threads),
            0
        );
        assert_eq!(o.score(i, j, k), 4 * OCC_HIT - 3 * OCC_MISS);
        assert_eq!(
            o.clear(&g, &three, origin, origin[0], reach3, 0.01, &ident, threads),
            0
        );
        assert_eq!(o.score(i, j, k), 4 * OCC_HIT - 6 * OCC_MISS);
        assert_eq!(
            o.clear(&g, &three, origin, origin[0], reach3, 0.01, &ident, threads),
            1,
            "2 − 3 saturates at 0: freed"
        );
        assert_eq!(o.score(i, j, k), 0);
        // Out of reach: the same image, but only 1 m of chainage either side of the
        // scanner searched (the cell is 3 m ahead).
        let mut o = Occupancy::new(&g);
        o.hit(i, j, k);
        for _ in 0..3 {
            assert_eq!(
                o.clear(&g, &img, origin, origin[0], 1.0, 0.01, &ident, threads),
                0
            );
        }
        assert_eq!(o.score(i, j, k), OCC_HIT);
    }
}

/// `seen_through` of a 10 cm cube centred at `v` (half-edge 5 cm, half-diagonal
/// 8.66 cm), range noise 1 cm.
fn through(img: &RangeImage, v: [f64; 3]) -> bool {
    img.seen_through(v, 0.05, 0.05 * 3f64.sqrt(), 0.01)
}

#[test]
fn seen_through_by_hand() {
    let c = [5.0, 0.0, 0.0];
    let half_diag = 0.05 * 3f64.sqrt();

    let empty = RangeImage::new(0.25);
    assert!(!through(&empty, c), "empty image");
    assert_eq!(empty.max_range_m(), 0.0);
    assert_eq!(empty.nearest_at(c), None);

    // A ray through the centre, ending well beyond: seen through.
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.0, 0.0]);
    assert!(through(&img, c));
    assert_eq!(img.nearest_at([1.0, 0.0, 0.0]), Some(10.0));
    assert_eq!(img.max_range_m(), 10.0);
    // Ending just past the far ball (t + half-diagonal + noise): through; just short of
    // it: maybe in the cell, so not.
    for (end, want) in [
        (5.0 + half_diag + 0.01 + 0.005, true),
        (5.0 + half_diag + 0.01 - 0.005, false),
        (5.02, false),
        (4.0, false),
    ] {
        let mut img = RangeImage::new(0.25);
        img.add([end, 0.0, 0.0]);
        assert_eq!(through(&img, c), want, "ray ending at {end}");
    }
    // A ray missing the cell: along another axis, or passing 20 cm off the centre.
    let mut img = RangeImage::new(0.25);
    img.add([0.0, 10.0, 0.0]);
    assert!(!through(&img, c));
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.4, 0.0]);
    assert!(!through(&img, c), "passes 0.2 m from the centre");
    // Within the half-diagonal but not the half-edge: may have touched the cell, so it
    // neither proves it empty nor (ending beyond) blocks.
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.14, 0.0]); // 7 cm off at 5 m
    assert!(!through(&img, c));
    // ... and 3 cm off is through.
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.06, 0.0]);
    assert!(through(&img, c));
    // Every bin's ray that crossed counts once: three bins, three rays; two returns in
    // one bin, only its nearest.
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.0, 0.0]);
    img.add([10.0, 0.06, 0.0]);
    img.add([10.0, -0.06, 0.0]);
    assert_eq!(img.rays_through(c, 0.05, half_diag, 0.01), 3);
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.0, 0.0]);
    img.add([11.0, 0.001, 0.0]);
    assert_eq!(img.nearest_at(c), Some(10.0));
    assert_eq!(img.rays_through(c, 0.05, half_diag, 0.01), 1);
    // The opposite direction does not count.
    let mut img = RangeImage::new(0.25);
    img.add([-10.0, 0.0, 0.0]);
    assert!(!through(&img, c));
    // One ray through and one ending in the cell: the return in the cell wins.
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.0, 0.0]);
    img.add([5.01, 0.03, 0.0]);
    assert!(!through(&img, c));
    // Not-a-number or zero directions: false, no panic.
    let img = {
        let mut i = RangeImage::new(0.25);
        i.add([10.0, 0.0, 0.0]);
        i.add([f64::NAN, 1.0, 0.0]);
        i.add([0.0, 0.0, 0.0]);
        i
    };
    assert!(!through(&img, [f64::NAN, 0.0, 0.0]));
    assert!(!through(&img, [0.0, 0.0, 0.0]));
    assert!(through(&img, c));
    // Every image keeps its bins' nearest returns.
    let mut plain = RangeImage::new(0.25);
    plain.add([10.0, 0.0, 0.0]);
    assert!(through(&plain, c));
    assert_eq!(plain.nearest_at(c), Some(10.0));
    // A return on a face's diagonal edge is kept, not dropped; NaN is ignored.
    let mut edge = RangeImage::new(1.0);
    edge.add([5.0, 5.0, 0.0]);
    edge.add([f64::NAN, f64::NAN, f64::NAN]);
    assert_eq!(edge.nearest_at([5.0, 5.0, 0.0]), Some(50f32.sqrt()));
    assert_eq!(edge.max_range_m() as f32, 50f32.sqrt());
    // The nearest return of a bin is the one kept.
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.0, 0.0]);
    img.add([4.0, 0.0, 0.0]);
    img.add([12.0, 0.0, 0.0]);
    assert_eq!(img.nearest_at(c), Some(4.0));
    assert_eq!(img.max_range_m(), 12.0);
    assert!(!through(&img, c), "occluded by the 4 m return");
    // On every face of the cube map.
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            let mut v = [0.0; 3];
            v[axis] = 5.0 * sign;
            let mut img = RangeImage::new(0.25);
            img.add(v.map(|x| 2.0 * x));
            assert!(through(&img, v), "axis {axis} sign {sign}");
            img.add(v.map(|x| 0.5 * x));
            assert!(!through(&img, v), "axis {axis} sign {sign}");
        }
    }
}

#[test]
fn reset_and_merge() {
    let c = [5.0, 0.0, 0.0];
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 0.0, 0.0]);
    img.add([0.0, -3.0, 1.0]);
    img.reset();
    assert!(!through(&img, c), "reset empties it");
    assert_eq!(img.nearest_at(c), None);
    assert_eq!(img.nearest_at([0.0, -3.0, 1.0]), None);
    assert_eq!(img.max_range_m(), 0.0);
    img.add([10.0, 0.0, 0.0]);
    assert!(through(&img, c), "usable after a reset");
    assert_eq!(img.nearest_at(c), Some(10.0));

    // Merge keeps the nearer return of each bin, and the farther maximum.
    let mut a = RangeImage::new(0.25);
    a.add([10.0, 0.0, 0.0]);
    a.add([0.0, 7.0, 0.0]);
    let mut b = RangeImage::new(0.25);
    b.add([6.0, 0.0, 0.0]);
    b.add([0.0, 9.0, 0.0]);
    b.add([0.0, 0.0, -20.0]);
    let far = [8.0, 0.0, 0.0];
    assert!(through(&a, far));
    a.merge(&b);
    assert_eq!(a.nearest_at(c), Some(6.0));
    assert_eq!(a.nearest_at([0.0, 1.0, 0.0]), Some(7.0));
    assert_eq!(a.nearest_at([0.0, 0.0, -1.0]), Some(20.0));
    assert_eq!(a.max_range_m(), 20.0);
    assert!(through(&a, c), "the 6 m return passes the cell at 5 m");
    assert!(
        !through(&a, far),
        "the 6 m return now blocks the cell at 8 m"
    );
    // The merge equals one image of all the returns.
    let mut all = RangeImage::new(0.25);
    for v in [
        [10.0, 0.0, 0.0],
        [0.0, 7.0, 0.0],
        [6.0, 0.0, 0.0],
        [0.0, 9.0, 0.0],
        [0.0, 0.0, -20.0],
    ] {
        all.add(v);
    }
    for v in [c, far, [0.0, 5.0, 0.0], [0.0, 8.0, 0.0], [0.0, 0.0, -10.0]] {
        assert_eq!(through(&a, v), through(&all, v), "{v:?}");
        assert_eq!(a.nearest_at(v), all.nearest_at(v), "{v:?}");
    }
    // After resetting the target, a merge copies the other image.
    a.reset();
    a.merge(&b);
    assert_eq!(a.nearest_at([0.0, 1.0, 0.0]), Some(9.0));
    // Images of other bins do not merge.
    let mut coarse = RangeImage::new(2.0);
    coarse.add([3.0, 0.0, 0.0]);
    let mut fine = RangeImage::new(0.25);
    fine.add([10.0, 0.0, 0.0]);
    fine.merge(&coarse);
    assert_eq!(fine.nearest_at(c), Some(10.0));
}

/// Found writing these tests, fixed since: `RangeImage::rays_through` once searched
/// the bins about a cell's direction on the cube-map face of its centre only, so a
/// return on the neighbouring face that ended inside the cell did not block it.
#[test]
fn rays_through_misses_returns_across_a_cube_face_edge() {
    let hd = 0.05 * 3f64.sqrt();
    let c = [5.0, 4.99, 0.0]; // on the +x face, 0.06° from its edge with +y
    let mut img = RangeImage::new(0.25);
    img.add([10.0, 9.98, 0.0]); // through the centre, ending far beyond (+x face)
    assert_eq!(img.rays_through(c, 0.05, hd, 0.01), 1);
    // The same return 2 cm from the centre on the +x side blocks it ...
    let mut same = img.clone();
    same.add([5.0, 4.97, 0.0]);
    assert_eq!(same.rays_through(c, 0.05, hd, 0.01), 0);
    // ... but not 2.2 cm away on the +y side of the diagonal.
    img.add([4.98, 5.0, 0.0]);
    assert_eq!(
        img.rays_through(c, 0.05, hd, 0.01),
        0,
        "a return inside the cell must block it"
    );
}

/// Segments and rays at random: `any_ray_near_segment` may say true when unsure, but
/// when it says false no kept ray comes within the radius of the segment (checked by
/// sampling the segment densely); `points_near_rays` leaves out only points no kept ray
/// comes near.
#[test]
fn any_ray_near_segment_never_misses_a_ray() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut img = RangeImage::new(1.0);
    let mut rays = Vec::new();
    for _ in 0..3000 {
        let d = [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let r = 2.0 + 28.0 * rnd();
        let q = [d[0] / n * r, d[1] / n * r, d[2] / n * r];
        img.add(q);
        rays.push(q);
    }
    // Only each bin's nearest return is kept: the truth is over those.
    let kept: Vec<[f64; 3]> = rays
        .iter()
        .filter(|q| {
            let r = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() as f32;
            img.nearest_at(**q) == Some(r)
        })
        .copied()
        .collect();
    let (mut said_false, mut checked) = (0, 0);
    for _ in 0..3000 {
        let c = [
            40.0 * (rnd() - 0.5),
            40.0 * (rnd() - 0.5),
            40.0 * (rnd() - 0.5),
        ];
        let dir = [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5];
        let len = 0.2 + 0.8 * rnd();
        let a = [
            c[0] - dir[0] * len,
            c[1] - dir[1] * len,
            c[2] - dir[2] * len,
        ];
        let b = [
            c[0] + dir[0] * len,
            c[1] + dir[1] * len,
            c[2] + dir[2] * len,
        ];
        let radius = 0.05 + 0.1 * rnd();
        checked += 1;
        // The points version: no kept ray near a point left out of the mask.
        let mask = img.points_near_rays(a, b, radius, 16);
        for i in (0..16).filter(|i| mask & (1 << i) == 0) {
            let f = i as f64 / 15.0;
            let p = [
                a[0] + f * (b[0] - a[0]),
                a[1] + f * (b[1] - a[1]),
                a[2] + f * (b[2] - a[2]),
            ];
            for q in &kept {
                let rq = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
                let t = (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]) / rq;
                let perp2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - t * t;
                assert!(
                    !(t > 0.0 && perp2 < radius * radius * 0.999),
                    "point {i} of {a:?}–{b:?} (mask {mask:#x}): ray {q:?} passes {} m from it",
                    perp2.sqrt()
                );
            }
        }
        if img.any_ray_near_segment(a, b, radius) {
            continue;
        }
        assert_eq!(mask, 0, "no ray near the segment, none near its points");
        said_false += 1;
        for q in &kept {
            let rq = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
            let d = [q[0] / rq, q[1] / rq, q[2] / rq];
            for k in 0..=200 {
                let f = k as f64 / 200.0;
                let p = [
                    a[0] + f * (b[0] - a[0]),
                    a[1] + f * (b[1] - a[1]),
                    a[2] + f * (b[2] - a[2]),
                ];
                let t = p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
                let perp2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - t * t;
                assert!(
                    !(t > 0.0 && perp2 < radius * radius * 0.999),
                    "segment {a:?}–{b:?} r {radius}: ray {q:?} passes {} m from it",
                    perp2.sqrt()
                );
            }
        }
    }
    assert!(
        said_false > checked / 4,
        "the test must exercise the false case: {said_false}/{checked}"
    );
}

/// The clearing's block-level shortcut changes nothing: on a straight and on curves,
/// `Occupancy::clear` frees exactly the cells, and takes off exactly the scores, that
/// `RangeImage::rays_through` gives cell by cell.
#[test]
fn clearing_equals_the_cell_by_cell_test_on_straights_and_curves() {
    use cutmap_core::design::{ElementSpec, Station};
    for radius in [None, Some(25.0), Some(-12.0)] {
        let d = Design::new(
            Alignment::new(
                "a",
                &[ElementSpec {
                    length_m: 40.0,
                    radius_m: radius,
                    gradient: 0.02,
                    azimuth: None,
                }],
            )
            .unwrap(),
            Section::new(
                "section",
                Shape::Rectangle {
                    width: 4.0,
                    height: 3.0,
                },
            )
            .unwrap(),
            Tolerance::default(),
        )
        .unwrap();
        let cell = CellSize::cube(0.05).unwrap();
        let g = RasterGrid::new(&d, cell, 0.5).unwrap();
        let station = |p: [f64; 3]| {
            let st = d
                .alignment
                .locate(cutmap_core::frames::Point::from_array(p));
            [st.chainage, st.y, st.z]
        };
        let place = |st: [f64; 3]| {
            d.alignment
                .place(Station {
                    chainage: st[0],
                    y: st[1],
                    z: st[2],
                })
                .to_array()
        };
        // The walls, floor and roof, every 4 cm, 1 cm of pseudo-random roughness.
        let mut pts = Vec::new();
        let mut h = 0u64;
        let mut wobble = || {
            h = h
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((h >> 40) as f64 / (1u64 << 24) as f64 - 0.5) * 0.02
        };
        let mut s = 1.0;
        while s < 39.0 {
            let mut z = 0.02;
            while z < 3.0 {
                pts.push(place([s, -2.0 + wobble(), z]));
                pts.push(place([s, 2.0 + wobble(), z]));
                z += 0.04;
            }
            let mut y = -1.98;
            while y < 2.0 {
                pts.push(place([s, y, wobble()]));
                pts.push(place([s, y, 3.0 + wobble()]));
                y += 0.04;
            }
            s += 0.04;
        }
        let mut o = Occupancy::new(&g);
        o.add_points(&station, None, &pts);
        // A scan from the centreline at chainage 20 m: a coarse fan onto the same
        // surfaces 0.2 m farther out (cut back), so that many cells are seen through.
        let origin = place([20.0, 0.3, 1.4]);
        let mut img = RangeImage::new(0.5);
        for p in &pts {
            let v = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let k = (r + 0.2) / r;
            if r < 30.0 && h.is_multiple_of(3) {
                img.add([v[0] * k, v[1] * k, v[2] * k]);
            }
            h = h.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        // Truth: every occupied cell through rays_through, scores taken off by hand.
        let half_min = 0.025;
        let half_diag = 0.025 * 3f64.sqrt();
        let mut expect = HashMap::new();
        let (j0, k0) = (g.j_range().0, g.k_range().0);
        o.for_each_occupied(0, g.slices(), |i, j, k, score| {
            let c = place([
                (i as f64 + 0.5) * 0.05,
                (j as f64 + j0 as f64 + 0.5) * 0.05,
                (k as f64 + k0 as f64 + 0.5) * 0.05,
            ]);
            let v = [c[0] - origin[0], c[1] - origin[1], c[2] - origin[2]];
            let r2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            let rays = if r2 <= img.max_range_m().powi(2) {
                img.rays_through(v, half_min, half_diag, 0.01)
            } else {
                0
            };
            let off = (rays.min(OCC_SCORE_MAX as u32) as u8).saturating_mul(OCC_MISS);
            expect.insert((i, j, k), score.saturating_sub(off));
        });
        let s_o = station(origin)[0];
        let freed = o.clear(
            &g,
            &img,
            origin,
            s_o,
            img.max_range_m() + 2.6,
            0.01,
            &place,
            1,
        );
        let mut got = HashMap::new();
        o.for_each_occupied(0, g.slices(), |i, j, k, score| {
            got.insert((i, j, k), score);
        });
        let expect_freed = expect.values().filter(|s| **s == 0).count() as u64;
        expect.retain(|_, s| *s > 0);
        assert!(
            expect_freed > 100,
            "{radius:?}: the scan must free cells: {expect_freed}"
        );
        assert_eq!(freed, expect_freed, "{radius:?}");
        assert_eq!(got, expect, "{radius:?}");
    }
}

/// A return inside a cell near the scanner blocks it even when it lies many bins off
/// the cell's direction (the window once stopped at 3 bins; found by review).
#[test]
fn a_return_inside_a_near_cell_blocks_it() {
    let mut img = RangeImage::new(0.25);
    img.add([6.0, 0.0, 0.0]);
    assert_eq!(img.rays_through([3.0, 0.0, 0.0], 0.05, 0.0866, 0.01), 1);
    img.add([2.96, 0.048, 0.0]);
    assert_eq!(img.rays_through([3.0, 0.0, 0.0], 0.05, 0.0866, 0.01), 0);
    let mut img = RangeImage::new(0.25);
    img.add([3.0, 0.0, 0.0]);
    assert_eq!(img.rays_through([1.0, 0.0, 0.0], 0.025, 0.0433, 0.01), 1);
    img.add([1.0, 0.02, 0.02]);
    assert_eq!(img.rays_through([1.0, 0.0, 0.0], 0.025, 0.0433, 0.01), 0);
    // Nearer than the widest window: not judged.
    let mut img = RangeImage::new(0.25);
    img.add([3.0, 0.0, 0.0]);
    assert_eq!(img.rays_through([0.2, 0.0, 0.0], 0.05, 0.0866, 0.01), 0);
}

/// Cells the scan hits itself are left alone by its clearing (as in the detector):
/// staged, cleared, committed, a cell crossed by the scan's rays and hit by one of its
/// points keeps its score and gains the hit; without staging it loses a ray's worth.
#[test]
fn the_scans_own_cells_are_not_cleared_by_it() {
    let g = grid(20.0, 4.0, 3.0, CellSize::cube(0.1).unwrap(), 0.5);
    let cell = [5.05, 0.05, 1.55];
    let origin = [2.0, 0.05, 1.55];
    // A ray along +x through the cell, ending 3 m beyond it.
    let mut img = RangeImage::new(0.5);
    img.add([6.0, 0.0, 0.0]);
    let place = |st: [f64; 3]| st;
    let run = |staged: bool| {
        let mut o = Occupancy::new(&g);
        o.add_points(&ident, None, &[cell]);
        if staged {
            o.stage_points(&ident, None, &[cell]);
        }
        o.clear(&g, &img, origin, origin[0], 10.0, 0.01, &place, 1);
        if staged {
            o.commit_staged();
        } else {
            o.add_points(&ident, None, &[cell]);
        }
        let k = key_of(&g, cell);
        o.score(k.0, k.1, k.2)
    };
    assert_eq!(run(true), 2 * OCC_HIT);
    assert_eq!(run(false), 2 * OCC_HIT - OCC_MISS);
}

fn key_of(g: &RasterGrid, p: [f64; 3]) -> (u32, u32, u32) {
    let k = g
        .key_of(&cutmap_core::design::Station {
            chainage: p[0],
            y: p[1],
            z: p[2],
        })
        .unwrap();
    (
        k.i as u32,
        (k.j - g.j_range().0) as u32,
        (k.k - g.k_range().0) as u32,
    )
}

/// Points beyond the range limits, NaN and the empty lanes of a batch never reach the
/// station closure (on a curve it is a Newton solve a point; found by review: 50 k NaN
/// points took 65 ms).
#[test]
fn the_station_closure_sees_only_points_in_range() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let g = grid(10.0, 4.0, 3.0, CellSize::cube(0.1).unwrap(), 0.5);
    let calls = AtomicUsize::new(0);
    let counted = |p: [f64; 3]| {
        calls.fetch_add(1, Ordering::Relaxed);
        p
    };
    let range = Some(RangeLimits {
        origin: [5.0, 0.0, 1.5],
        min_m: 0.5,
        max_m: 3.0,
    });
    // 70 points in range (a batch and a bit), 30 beyond, 20 NaN, 10 inside min range.
    let mut pts = Vec::new();
    for n in 0..70 {
        pts.push([4.0 + 0.02 * n as f64, 1.0, 1.5]);
    }
    for n in 0..30 {
        pts.push([9.0, -1.5 + 0.01 * n as f64, 0.5]);
    }
    for _ in 0..20 {
        pts.push([f64::NAN, 0.0, 1.0]);
    }
    for n in 0..10 {
        pts.push([5.0 + 0.01 * n as f64, 0.0, 1.6]);
    }
    let mut o = Occupancy::new(&g);
    let got = o.add_points(&counted, range, &pts);
    assert_eq!(calls.load(Ordering::Relaxed), 70);
    assert_eq!(got.out_of_range, 60);
    assert_eq!(got.in_raster, 70);
}

/// A station closure that panics part way leaves the layer usable: the occupied count
/// is counted again from the blocks (found by review: it said 0, then overflowed).
#[test]
fn a_panicking_station_closure_leaves_a_true_count() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let g = grid(20.0, 4.0, 3.0, CellSize::cube(0.1).unwrap(), 0.5);
    let pts = many_points(&g, 300_000, 11, "spread");
    for threads in [1, 2] {
        let mut o = Occupancy::new(&g);
        let calls = AtomicUsize::new(0);
        let bomb = |p: [f64; 3]| {
            if calls.fetch_add(1, Ordering::Relaxed) == 150_000 {
                panic!("station closure failed");
            }
            p
        };
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            o.add_points_par(&bomb, None, &pts, threads)
        }));
        assert!(r.is_err(), "{threads} threads: the closure panicked");
        let held = occupied(&o, 0, g.slices()).len() as u64;
        assert!(held > 0);
        assert_eq!(
            o.occupied_cells(),
            held,
            "{threads} threads: after the panic"
        );
        // And the layer goes on: the same points again, then every cell missed away.
        o.add_points_par(&ident, None, &pts, threads);
        assert_eq!(o.occupied_cells(), occupied(&o, 0, g.slices()).len() as u64);
        let cells: Vec<Cell3> = occupied(&o, 0, g.slices()).into_keys().collect();
        for _ in 0..OCC_SCORE_MAX {
            for &(i, j, k) in &cells {
                o.miss(i, j, k);
            }
        }
        assert_eq!(o.occupied_cells(), 0, "{threads} threads: all missed away");
    }
}

//! The as-built roadway: the design surface plus a deviation heightfield δ(s, u) over
//! chainage s and outline length u, a working face, and cutting that removes rock.
//!
//! The rock surface at (s, u) is the outline point `outline.point_at(u) +
//! δ·outline.normal_at(u)` in the section plane at chainage s: δ > 0 is over-break (rock
//! removed beyond the design), δ < 0 is rock left inside the design (under-excavation).
//! A roadway point p is *free space* iff, with `(st, dev) = design.deviation(p)`,
//! `dev.delta < δ(st.chainage, dev.u)` and `st.chainage < face(st.y, st.z)`; everything
//! else is rock. The field is stored on a regular grid (f32, bilinear, u wraps round the
//! outline); before its first and beyond its last row the end rows continue.

use cutmap_core::design::{Design, Outline};
use cutmap_core::frames::{Point, Roadway};

use crate::error::{positive, within, Result, SimError};
use crate::rng::SplitMix64;

/// A rectangle of the unrolled surface: chainage × outline length. `u` bounds are not
/// wrapped (they may run below 0 or past the outline length); [`Footprint::contains`]
/// wraps.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Footprint {
    /// First chainage, m.
    pub s_min_m: f64,
    /// Last chainage, m.
    pub s_max_m: f64,
    /// First outline length coordinate, m (unwrapped).
    pub u_min_m: f64,
    /// Last outline length coordinate, m (unwrapped).
    pub u_max_m: f64,
}

impl Footprint {
    /// True if (s, u) lies in the rectangle (u taken modulo `outline_length_m`).
    pub fn contains(&self, s_m: f64, u_m: f64, outline_length_m: f64) -> bool {
        if s_m < self.s_min_m || s_m > self.s_max_m {
            return false;
        }
        let c = 0.5 * (self.u_min_m + self.u_max_m);
        let d = wrap_half(u_m - c, outline_length_m);
        d.abs() <= 0.5 * (self.u_max_m - self.u_min_m)
    }
    /// The rectangle grown by `margin_m` on every side.
    pub fn grown(&self, margin_m: f64) -> Footprint {
        Footprint {
            s_min_m: self.s_min_m - margin_m,
            s_max_m: self.s_max_m + margin_m,
            u_min_m: self.u_min_m - margin_m,
            u_max_m: self.u_max_m + margin_m,
        }
    }
}

/// Wraps `d` into `[−L/2, L/2)`.
fn wrap_half(d: f64, l: f64) -> f64 {
    (d + 0.5 * l).rem_euclid(l) - 0.5 * l
}

/// Shape shared by humps and pockets: a flat top of `height_m` with cosine edges of width
/// `ramp_m`, over a footprint of `length_m` (along s) × `width_m` (along u) centred at
/// (`chainage_m`, `u_m`). The profile is `min(w(s), w(u))` with
/// `w(x) = 1` on the flat top, `½(1 + cos(π·(|x| − a)/ramp))` on the edges (a = half size
/// − ramp) and 0 beyond; so every level set is a rectangle ([`Hump::footprint_deeper_than`]).
/// `ramp_m` = half the smaller size gives a pure cosine bump (no flat top).
macro_rules! patch_feature {
    ($name:ident, $sign:ident, $what:literal) => {
        #[doc = concat!("A ", $what, " of the as-built surface: a flat top of `height_m` with cosine edges of width `ramp_m` over a `length_m` (along the chainage) × `width_m` (along the outline) footprint centred at (`chainage_m`, `u_m`). The profile is `min(w(s), w(u))`, `w` = 1 on the flat top, `½(1 + cos(π·(|x| − a)/ramp_m))` on the edges (a = half size − ramp_m), 0 beyond, so every level set is a rectangle; `ramp_m` = half the smaller size gives a pure cosine bump.")]
        #[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
        pub struct $name {
            /// Chainage of the centre, m.
            pub chainage_m: f64,
            /// Outline length coordinate of the centre, m (0 = floor centre, counter-clockwise
            /// in the section: left floor, left wall, roof, right wall).
            pub u_m: f64,
            /// Full footprint length along the chainage, m.
            pub length_m: f64,
            /// Full footprint width along the outline, m.
            pub width_m: f64,
            /// Height of the flat top above (hump: inward from) the design surface, m (> 0).
            pub height_m: f64,
            /// Width of the cosine edges, m (> 0, at most half the smaller size).
            pub ramp_m: f64,
        }

        impl $name {
            /// Signed contribution of this feature to δ at (s, u), m.
            pub fn delta_at(&self, s_m: f64, u_m: f64, outline_length_m: f64) -> f64 {
                self.height_m * $sign * self.profile(s_m, u_m, outline_length_m)
            }
            /// Profile in [0, 1] at (s, u).
            fn profile(&self, s_m: f64, u_m: f64, l: f64) -> f64 {
                let ws = edge((s_m - self.chainage_m).abs(), self.length_m / 2.0, self.ramp_m);
                if ws == 0.0 {
                    return 0.0;
                }
                let wu = edge(wrap_half(u_m - self.u_m, l).abs(), self.width_m / 2.0, self.ramp_m);
                ws.min(wu)
            }
            /// The whole footprint (where the feature changes δ at all).
            pub fn footprint(&self) -> Footprint {
                Footprint {
                    s_min_m: self.chainage_m - self.length_m / 2.0,
                    s_max_m: self.chainage_m + self.length_m / 2.0,
                    u_min_m: self.u_m - self.width_m / 2.0,
                    u_max_m: self.u_m + self.width_m / 2.0,
                }
            }
            /// The exact rectangle where the feature alone reaches at least `depth_m` (m);
            /// `None` if it is never that high.
            pub fn footprint_deeper_than(&self, depth_m: f64) -> Option<Footprint> {
                if depth_m > self.height_m {
                    return None;
                }
                let q = (depth_m / self.height_m).max(0.0);
                let reach = self.ramp_m * (2.0 * q - 1.0).clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
                let hs = self.length_m / 2.0 - self.ramp_m + reach;
                let hu = self.width_m / 2.0 - self.ramp_m + reach;
                Some(Footprint {
                    s_min_m: self.chainage_m - hs,
                    s_max_m: self.chainage_m + hs,
                    u_min_m: self.u_m - hu,
                    u_max_m: self.u_m + hu,
                })
            }
            fn validate(&self, field: &str, outline_length_m: f64) -> Result<()> {
                within(&format!("{field}.chainage_m"), self.chainage_m, -1.0e5, 1.0e5, "m")?;
                within(&format!("{field}.u_m"), self.u_m, -1.0e4, 1.0e4, "m")?;
                positive(&format!("{field}.length_m"), self.length_m, 1.0e3, "m")?;
                positive(&format!("{field}.width_m"), self.width_m, outline_length_m, "m (at most the outline length)")?;
                positive(&format!("{field}.height_m"), self.height_m, 2.0, "m")?;
                let half = 0.5 * self.length_m.min(self.width_m);
                positive(&format!("{field}.ramp_m"), self.ramp_m, half, "m (at most half the smaller footprint size)")?;
                Ok(())
            }
        }
    };
}

fn edge(x: f64, half: f64, ramp: f64) -> f64 {
    let a = half - ramp;
    if x <= a {
        1.0
    } else if x >= half {
        0.0
    } else {
        0.5 * (1.0 + (std::f64::consts::PI * (x - a) / ramp).cos())
    }
}

const INWARD: f64 = -1.0;
const OUTWARD: f64 = 1.0;

patch_feature!(
    Hump,
    INWARD,
    "hump (under-excavation: rock left inside the design, δ < 0)"
);
patch_feature!(
    Pocket,
    OUTWARD,
    "pocket (over-break: rock removed beyond the design, δ > 0)"
);

/// Smooth roughness: the sum of [`Roughness::COMPONENTS`] seeded sinusoids over (s, u),
/// wavelengths within ±40 % of `wavelength_m`, random directions and phases, weights
/// normalised so |δ| never exceeds `amplitude_m`. Periodic round the outline.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Roughness {
    /// Largest deviation the roughness can add, m (≥ 0).
    pub amplitude_m: f64,
    /// Typical wavelength, m.
    pub wavelength_m: f64,
    /// Seed of the component directions, wavelengths and phases.
    pub seed: u64,
}

impl Roughness {
    /// Number of sinusoids summed.
    pub const COMPONENTS: usize = 6;

    /// The components as (weight m, k_s 1/m, k_u 1/m, phase rad); k_u makes whole cycles
    /// round an outline of length `outline_length_m`.
    fn components(&self, outline_length_m: f64) -> Vec<(f64, f64, f64, f64)> {
        let mut r = SplitMix64::stream(self.seed, 0x524f_5547, 0);
        let mut c: Vec<(f64, f64, f64, f64)> = (0..Self::COMPONENTS)
            .map(|_| {
                let w = r.range(0.5, 1.0);
                let lambda = self.wavelength_m * r.range(0.6, 1.4);
                let theta = r.range(0.0, std::f64::consts::PI);
                let phase = r.range(0.0, std::f64::consts::TAU);
                let ks = theta.cos() / lambda;
                let cycles = (outline_length_m * theta.sin() / lambda).round();
                (w, ks, cycles / outline_length_m, phase)
            })
            .collect();
        let total: f64 = c.iter().map(|x| x.0).sum();
        for x in &mut c {
            x.0 *= self.amplitude_m / total;
        }
        c
    }
}

/// What the as-built roadway looks like.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AsBuiltSpec {
    /// First chainage of the deviation field, m.
    pub s_min_m: f64,
    /// Last chainage of the deviation field, m.
    pub s_max_m: f64,
    /// Grid spacing of the field along s and u, m (about 0.01–0.02).
    pub resolution_m: f64,
    /// Chainage of the working face, m: rock for s > face.
    pub face_chainage_m: f64,
    /// How much deeper the face's centre is than its edges, m (a gentle concave cut
    /// face; 0 = plane).
    pub face_concavity_m: f64,
    /// Under-excavated humps.
    pub humps: Vec<Hump>,
    /// Over-break pockets.
    pub pockets: Vec<Pocket>,
    /// Surface roughness (none: a perfectly smooth cut).
    pub roughness: Option<Roughness>,
}

impl AsBuiltSpec {
    /// A roadway cut exactly to the design from `s_min_m` to the face.
    pub fn perfect(s_min_m: f64, face_chainage_m: f64, s_max_m: f64) -> AsBuiltSpec {
        AsBuiltSpec {
            s_min_m,
            s_max_m,
            resolution_m: 0.02,
            face_chainage_m,
            face_concavity_m: 0.0,
            humps: Vec::new(),
            pockets: Vec::new(),
            roughness: None,
        }
    }
}

/// Where a ray met rock.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HitKind {
    /// The roadway surface (floor, walls, roof).
    Surface,
    /// The working face.
    Face,
    /// The machine's own body.
    Body,
}

/// A ray's first contact with rock.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RockHit {
    /// Distance from the ray origin, m.
    pub range_m: f64,
    /// The contact point.
    pub point: Point<Roadway>,
    /// Surface or face.
    pub kind: HitKind,
}

/// What one cut removed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CutStats {
    /// Field nodes whose δ grew.
    pub nodes_changed: usize,
    /// Rock removed, m³ (Σ Δδ · node area, ignoring the outline's curvature).
    pub volume_m3: f64,
}

/// Largest field accepted, nodes.
const MAX_NODES: usize = 40_000_000;
/// Smallest sphere-tracing step, m.
const MIN_STEP_M: f64 = 0.002;
/// Bisection stops at this bracket, m.
const BISECT_M: f64 = 1.0e-4;
/// Cap on the field's slope factor used to size sphere-tracing steps.
const MAX_LIPSCHITZ: f64 = 10.0;

/// The as-built roadway: the design, the deviation field and the working face. Ray
/// casting takes `&self` and is deterministic; cutting takes `&mut self` and only ever
/// removes rock.
#[derive(Clone, Debug)]
pub struct AsBuilt {
    design: Design,
    spec: AsBuiltSpec,
    s0: f64,
    ds: f64,
    ns: usize,
    du: f64,
    nu: usize,
    len_u: f64,
    /// δ at node (i, j) = `delta[i·nu + j]`, m.
    delta: Vec<f32>,
    /// Outline point and outward normal at each u node.
    u_table: Vec<([f64; 2], [f64; 2])>,
    face: f64,
    face_centre: [f64; 2],
    face_half: [f64; 2],
    face_lip: f64,
    /// Bound on |∇F| used for step sizes.
    lip: f64,
    /// Largest −δ anywhere (≥ 0), m: rock lies nowhere deeper inside the design.
    max_inward: f64,
    /// Largest δ anywhere (≥ 0), m.
    max_outward: f64,
}

impl AsBuilt {
    /// Builds the as-built roadway from the design and the spec (field names in errors
    /// start with `as_built.`).
    pub fn new(design: Design, spec: &AsBuiltSpec) -> Result<AsBuilt> {
        let outline: &Outline = design.section.outline();
        let len_u = outline.length();
        within("as_built.s_min_m", spec.s_min_m, -1.0e5, 1.0e5, "m")?;
        within(
            "as_built.s_max_m",
            spec.s_max_m,
            spec.s_min_m + 1e-3,
            1.0e5,
            "m (> s_min_m)",
        )?;
        within("as_built.resolution_m", spec.resolution_m, 0.002, 0.5, "m")?;
        within(
            "as_built.face_chainage_m",
            spec.face_chainage_m,
            -1.0e5,
            1.0e5,
            "m",
        )?;
        within(
            "as_built.face_concavity_m",
            spec.face_concavity_m,
            0.0,
            0.5,
            "m",
        )?;
        for (i, h) in spec.humps.iter().enumerate() {
            h.validate(&format!("as_built.humps[{i}]"), len_u)?;
        }
        for (i, p) in spec.pockets.iter().enumerate() {
            p.validate(&format!("as_built.pockets[{i}]"), len_u)?;
        }
        if let Some(r) = &spec.roughness {
            within(
                "as_built.roughness.amplitude_m",
                r.amplitude_m,
                0.0,
                0.5,
                "m",
            )?;
            within(
                "as_built.roughness.wavelength_m",
                r.wavelength_m,
                4.0 * spec.resolution_m,
                100.0,
                "m (at least 4 grid steps)",
            )?;
        }
        let ns = ((spec.s_max_m - spec.s_min_m) / spec.resolution_m).ceil() as usize + 1;
        let nu = ((len_u / spec.resolution_m).ceil() as usize).max(4);
        if ns.saturating_mul(nu) > MAX_NODES {
            return Err(SimError::InvalidValue {
                field: "as_built.resolution_m".into(),
                value: spec.resolution_m,
                expected: format!("too fine: {ns} × {nu} nodes, over the limit of {MAX_NODES}"),
            });
        }
        let ds = (spec.s_max_m - spec.s_min_m) / (ns - 1) as f64;
        let du = len_u / nu as f64;
        let u_table: Vec<([f64; 2], [f64; 2])> = (0..nu)
            .map(|j| {
                let u = j as f64 * du;
                (outline.point_at(u), outline.normal_at(u))
            })
            .collect();
        let rough = spec
            .roughness
            .map(|r| r.components(len_u))
            .unwrap_or_default();
        let mut delta = vec![0f32; ns * nu];
        for i in 0..ns {
            let s = spec.s_min_m + i as f64 * ds;
            let humps: Vec<&Hump> = spec
                .humps
                .iter()
                .filter(|h| (s - h.chainage_m).abs() < h.length_m / 2.0)
                .collect();
            let pockets: Vec<&Pocket> = spec
                .pockets
                .iter()
                .filter(|h| (s - h.chainage_m).abs() < h.length_m / 2.0)
                .collect();
            for j in 0..nu {
                let u = j as f64 * du;
                let mut d = 0.0;
                for &(w, ks, ku, ph) in &rough {
                    d += w * (std::f64::consts::TAU * (ks * s + ku * u) + ph).sin();
                }
                for h in &humps {
                    d += h.delta_at(s, u, len_u);
                }
                for p in &pockets {
                    d += p.delta_at(s, u, len_u);
                }
                delta[i * nu + j] = d as f32;
            }
        }
        let b = outline.bbox();
        let face_half = [0.5 * (b[2] - b[0]), 0.5 * (b[3] - b[1])];
        let face_lip =
            1.0 + 2.0 * spec.face_concavity_m * (1.0 / face_half[0] + 1.0 / face_half[1]);
        let mut ab = AsBuilt {
            design,
            spec: spec.clone(),
            s0: spec.s_min_m,
            ds,
            ns,
            du,
            nu,
            len_u,
            delta,
            u_table,
            face: spec.face_chainage_m,
            face_centre: [0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])],
            face_half,
            face_lip,
            lip: 1.0,
            max_inward: 0.0,
            max_outward: 0.0,
        };
        ab.lip = ab.slope_factor(0, ns);
        ab.max_inward = ab.delta.iter().fold(0f64, |m, &d| m.max(-(d as f64)));
        ab.max_outward = ab.delta.iter().fold(0f64, |m, &d| m.max(d as f64));
        Ok(ab)
    }

    /// The design.
    pub fn design(&self) -> &Design {
        &self.design
    }
    /// The spec it was built from (the face and the field may since have been cut).
    pub fn spec(&self) -> &AsBuiltSpec {
        &self.spec
    }
    /// Chainage of the working face (its edges; the centre may be deeper by the
    /// concavity), m.
    pub fn face_chainage(&self) -> f64 {
        self.face
    }
    /// Chainage of the face at section point (y, z), m.
    pub fn face_at(&self, y_m: f64, z_m: f64) -> f64 {
        let c = self.spec.face_concavity_m;
        if c == 0.0 {
            return self.face;
        }
        let a = (y_m - self.face_centre[0]) / self.face_half[0];
        let b = (z_m - self.face_centre[1]) / self.face_half[1];
        self.face + c * (1.0 - a * a - b * b).max(0.0)
    }
    /// Outline length, m (the period of u).
    pub fn outline_length(&self) -> f64 {
        self.len_u
    }
    /// Grid size `(nodes along s, nodes along u)`.
    pub fn grid_shape(&self) -> (usize, usize) {
        (self.ns, self.nu)
    }
    /// Grid spacing `(along s, along u)`, m.
    pub fn grid_spacing(&self) -> (f64, f64) {
        (self.ds, self.du)
    }
    /// (s, u) of node (i, j), m. Panics if out of the grid.
    pub fn node_su(&self, i: usize, j: usize) -> (f64, f64) {
        assert!(
            i < self.ns && j < self.nu,
            "node ({i}, {j}) outside the grid"
        );
        (self.s0 + i as f64 * self.ds, j as f64 * self.du)
    }
    /// δ at node (i, j), m. Panics if out of the grid.
    pub fn node_delta(&self, i: usize, j: usize) -> f64 {
        assert!(
            i < self.ns && j < self.nu,
            "node ({i}, {j}) outside the grid"
        );
        self.delta[i * self.nu + j] as f64
    }
    /// The rock surface point of node (i, j) and its outward normal (roadway frame).
    pub fn node_surface(&self, i: usize, j: usize) -> (Point<Roadway>, [f64; 3]) {
        let (s, _) = self.node_su(i, j);
        let (p0, n3) = self.normal_line(s, j);
        let d = self.node_delta(i, j);
        (
            Point::new(p0[0] + d * n3[0], p0[1] + d * n3[1], p0[2] + d * n3[2]),
            n3,
        )
    }
    /// Design outline point (roadway frame) and outward normal of u node `j` at chainage s.
    fn normal_line(&self, s: f64, j: usize) -> ([f64; 3], [f64; 3]) {
        let (c, _, ey, ez) = self.design.alignment.frame_at(s);
        let (pt, n) = self.u_table[j];
        (
            [
                c[0] + pt[0] * ey[0] + pt[1] * ez[0],
                c[1] + pt[0] * ey[1] + pt[1] * ez[1],
                c[2] + pt[0] * ey[2] + pt[1] * ez[2],
            ],
            [
                n[0] * ey[0] + n[1] * ez[0],
                n[0] * ey[1] + n[1] * ez[1],
                n[0] * ey[2] + n[1] * ez[2],
            ],
        )
    }

    /// The as-built deviation δ at chainage `s_m` and outline length `u_m` (bilinear;
    /// u wraps; s is clamped to the field), m.
    pub fn deviation_at(&self, s_m: f64, u_m: f64) -> f64 {
        let x = ((s_m - self.s0) / self.ds).clamp(0.0, (self.ns - 1) as f64);
        let i0 = (x.floor() as usize).min(self.ns - 2);
        let fx = x - i0 as f64;
        let y = u_m.rem_euclid(self.len_u) / self.du;
        let j0f = y.floor();
        let fy = y - j0f;
        let j0 = (j0f as usize) % self.nu;
        let j1 = (j0 + 1) % self.nu;
        let r0 = i0 * self.nu;
        let r1 = r0 + self.nu;
        let d = &self.delta;
        let a = d[r0 + j0] as f64 * (1.0 - fy) + d[r0 + j1] as f64 * fy;
        let b = d[r1 + j0] as f64 * (1.0 - fy) + d[r1 + j1] as f64 * fy;
        a * (1.0 - fx) + b * fx
    }

    /// Evaluates (wall term, face term, design δ) at p: F = max(wall, face) > 0 in rock.
    #[inline]
    fn eval(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let (st, dev) = self.design.deviation(Point::from_array(p));
        let wall = dev.delta - self.deviation_at(st.chainage, dev.u);
        let face = st.chainage - self.face_at(st.y, st.z);
        (wall, face, dev.delta)
    }

    /// Implicit value of the rock at p, m: > 0 inside rock, < 0 in free space, 0 on the
    /// surface (about the distance to it near the surface).
    pub fn solid_value(&self, p: Point<Roadway>) -> f64 {
        let (w, f, _) = self.eval(p.to_array());
        w.max(f)
    }
    /// The rock's outward unit normal at a surface point p (pointing into the open
    /// space): the gradient of [`AsBuilt::solid_value`] by central differences over
    /// ±2 mm, negated; straight up if the field is flat there to rounding.
    pub fn surface_normal(&self, p: Point<Roadway>) -> [f64; 3] {
        const H: f64 = 0.002;
        let q = p.to_array();
        let mut g = [0.0; 3];
        for (a, ga) in g.iter_mut().enumerate() {
            let (mut lo, mut hi) = (q, q);
            lo[a] -= H;
            hi[a] += H;
            let (wl, fl, _) = self.eval(lo);
            let (wh, fh, _) = self.eval(hi);
            *ga = -(wh.max(fh) - wl.max(fl)) / (2.0 * H);
        }
        let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        if n > 1e-12 {
            g.map(|v| v / n)
        } else {
            [0.0, 0.0, 1.0]
        }
    }

    /// True if p is open space (not rock).
    pub fn is_free(&self, p: Point<Roadway>) -> bool {
        self.solid_value(p) < 0.0
    }

    /// A lower bound on the distance from a free point to rock, m.
    #[inline]
    fn safe_distance(&self, e: (f64, f64, f64)) -> f64 {
        let (wall, face, design_delta) = e;
        let far = -design_delta - self.max_inward;
        let near = -wall / self.lip;
        let d_wall = far.max(near);
        let d_face = -face / self.face_lip;
        0.9 * d_wall.min(d_face)
    }

    /// Casts a ray from `origin` along `dir` (need not be unit) against the rock, out to
    /// `max_range_m`. Sphere tracing with steps bounded by the field's slope (at least
    /// 2 mm), then bisection to 0.1 mm and a final linear interpolation. `None`: no rock
    /// within range, or the origin is in rock.
    pub fn cast_ray(
        &self,
        origin: Point<Roadway>,
        dir: [f64; 3],
        max_range_m: f64,
    ) -> Option<RockHit> {
        let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
        let ok = n.is_finite() && n > 0.0 && max_range_m > 0.0 && origin.is_finite();
        if !ok {
            return None;
        }
        let d = [dir[0] / n, dir[1] / n, dir[2] / n];
        let o = origin.to_array();
        let at = |t: f64| [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        let mut t = 0.0;
        let mut e = self.eval(o);
        if e.0.max(e.1) >= 0.0 {
            return None;
        }
        loop {
            let step = self.safe_distance(e).max(MIN_STEP_M);
            let mut tn = t + step;
            let last = tn >= max_range_m;
            if last {
                tn = max_range_m;
            }
            let en = self.eval(at(tn));
            if en.0.max(en.1) >= 0.0 {
                return Some(self.refine(&at, (t, e), (tn, en)));
            }
            if last {
                return None;
            }
            t = tn;
            e = en;
        }
    }

    fn refine(
        &self,
        at: &impl Fn(f64) -> [f64; 3],
        free: (f64, (f64, f64, f64)),
        rock: (f64, (f64, f64, f64)),
    ) -> RockHit {
        let (mut a, mut fa) = (free.0, free.1 .0.max(free.1 .1));
        let (mut b, mut eb) = (rock.0, rock.1);
        let mut fb = eb.0.max(eb.1);
        while b - a > BISECT_M {
            let m = 0.5 * (a + b);
            let em = self.eval(at(m));
            let fm = em.0.max(em.1);
            if fm >= 0.0 {
                b = m;
                fb = fm;
                eb = em;
            } else {
                a = m;
                fa = fm;
            }
        }
        let t = if fb - fa > 0.0 {
            a + (b - a) * (-fa) / (fb - fa)
        } else {
            b
        };
        RockHit {
            range_m: t,
            point: Point::from_array(at(t)),
            kind: if eb.1 >= eb.0 {
                HitKind::Face
            } else {
                HitKind::Surface
            },
        }
    }

    /// Bound on |∇F| from the field's node differences over rows `[i0, i1)`.
    fn slope_factor(&self, i0: usize, i1: usize) -> f64 {
        let mut g2: f64 = 0.0;
        for i in i0..i1.min(self.ns) {
            let r = i * self.nu;
            for j in 0..self.nu {
                let d = self.delta[r + j] as f64;
                let gu = (self.delta[r + (j + 1) % self.nu] as f64 - d) / self.du;
                let gs = if i + 1 < self.ns {
                    (self.delta[r + self.nu + j] as f64 - d) / self.ds
                } else {
                    0.0
                };
                g2 = g2.max(gu * gu + gs * gs);
            }
        }
        // 1 for the design distance, 1.2 for u stretching round inside arcs and corners.
        (1.0 + 1.2 * g2.sqrt()).min(MAX_LIPSCHITZ)
    }

    /// Cuts with a ball (the cutting head) of `radius_m` centred at `centre`: every field
    /// node whose surface point lies in the ball has δ pushed out to where the ball
    /// reaches along that node's normal line. δ never decreases. Nodes whose rock the
    /// ball only meets beyond their surface (a cavity behind rock) are left alone: the
    /// head comes from the open roadway. The face is not cut (see
    /// [`AsBuilt::advance_face`]).
    pub fn cut_ball(&mut self, centre: Point<Roadway>, radius_m: f64) -> Result<CutStats> {
        check_ball("cut.centre", centre, radius_m)?;
        let (stats, rows) = self.cut_ball_inner(centre.to_array(), radius_m);
        self.after_cut(rows);
        Ok(stats)
    }

    /// Cuts with a ball of `radius_m` swept along the segment `from` → `to`, sampled
    /// closely enough that the scallops between samples stay under 0.1 mm.
    pub fn cut_sweep(
        &mut self,
        from: Point<Roadway>,
        to: Point<Roadway>,
        radius_m: f64,
    ) -> Result<CutStats> {
        check_ball("cut.from", from, radius_m)?;
        check_ball("cut.to", to, radius_m)?;
        let len = from.distance(&to);
        // Balls h apart leave scallops of about h²/(8r) between them: keep them < 0.1 mm.
        let h = (8.0 * radius_m * 1e-4).sqrt().min(0.5 * radius_m);
        let n = ((len / h).ceil() as usize).max(1);
        if n > 10_000_000 {
            return Err(SimError::InvalidValue {
                field: "cut.to".into(),
                value: len,
                expected: "sweep too long for the grid (over 10 million samples)".into(),
            });
        }
        let (a, b) = (from.to_array(), to.to_array());
        // Snapshot the rows the sweep can touch, to count distinct changed nodes.
        let ra = self.rows_of(a, radius_m);
        let rb = self.rows_of(b, radius_m);
        let rows = (ra.0.min(rb.0), ra.1.max(rb.1));
        let before: Vec<f32> = self.delta[rows.0 * self.nu..rows.1 * self.nu].to_vec();
        let mut total = CutStats::default();
        for k in 0..=n {
            let f = k as f64 / n as f64;
            let c = [
                a[0] + f * (b[0] - a[0]),
                a[1] + f * (b[1] - a[1]),
                a[2] + f * (b[2] - a[2]),
            ];
            let (s, _) = self.cut_ball_inner(c, radius_m);
            total.volume_m3 += s.volume_m3;
        }
        total.nodes_changed = before
            .iter()
            .zip(&self.delta[rows.0 * self.nu..rows.1 * self.nu])
            .filter(|(x, y)| x != y)
            .count();
        self.after_cut(rows);
        Ok(total)
    }

    /// Field rows `[lo, hi)` a ball at `c` of radius `r` can touch.
    fn rows_of(&self, c: [f64; 3], r: f64) -> (usize, usize) {
        let st = self.design.alignment.locate(Point::from_array(c));
        // On a curve a ball of radius r can reach a little further in chainage at the
        // outside of the bend; 1.5 r + a node covers any sane radius.
        let reach = 1.5 * r + self.ds;
        let lo = ((st.chainage - reach - self.s0) / self.ds)
            .floor()
            .clamp(0.0, self.ns as f64) as usize;
        let hi = (((st.chainage + reach - self.s0) / self.ds).ceil() + 1.0)
            .clamp(0.0, self.ns as f64) as usize;
        (lo, hi.max(lo))
    }

    fn cut_ball_inner(&mut self, c: [f64; 3], r: f64) -> (CutStats, (usize, usize)) {
        let (lo, hi) = self.rows_of(c, r);
        // Only outline nodes near the ball's section position can be reached: the ball
        // can only move a node whose δ lies within the ball, so its outline point lies
        // within r + max|δ| of the centre (plus a margin for curves).
        let st = self.design.alignment.locate(Point::from_array(c));
        let reach = r + self.max_inward.max(self.max_outward) + 0.05 + r * r * 0.2;
        let cand: Vec<usize> = (0..self.nu)
            .filter(|&j| {
                let p = self.u_table[j].0;
                (p[0] - st.y).powi(2) + (p[1] - st.z).powi(2) <= reach * reach
            })
            .collect();
        let mut stats = CutStats::default();
        let area = self.ds * self.du;
        for i in lo..hi {
            let s = self.s0 + i as f64 * self.ds;
            let (cl, _, ey, ez) = self.design.alignment.frame_at(s);
            for &j in &cand {
                let (pt, n) = self.u_table[j];
                let mut w = [0.0; 3];
                let mut n3 = [0.0; 3];
                for k in 0..3 {
                    w[k] = cl[k] + pt[0] * ey[k] + pt[1] * ez[k] - c[k];
                    n3[k] = n[0] * ey[k] + n[1] * ez[k];
                }
                let b = n3[0] * w[0] + n3[1] * w[1] + n3[2] * w[2];
                let cc = w[0] * w[0] + w[1] * w[1] + w[2] * w[2] - r * r;
                let disc = b * b - cc;
                if disc <= 0.0 {
                    continue;
                }
                let sq = disc.sqrt();
                let (t_min, t_max) = (-b - sq, -b + sq);
                let idx = i * self.nu + j;
                let old = self.delta[idx] as f64;
                if old >= t_min && old < t_max {
                    let new = (t_max as f32).max(self.delta[idx]);
                    if new > self.delta[idx] {
                        stats.volume_m3 += (new as f64 - old) * area;
                        stats.nodes_changed += 1;
                        self.delta[idx] = new;
                        self.max_outward = self.max_outward.max(new as f64);
                    }
                }
            }
        }
        (stats, (lo, hi))
    }

    fn after_cut(&mut self, rows: (usize, usize)) {
        if rows.0 < rows.1 {
            let lo = rows.0.saturating_sub(1);
            self.lip = self.lip.max(self.slope_factor(lo, rows.1 + 1));
        }
    }

    /// Moves the working face forward to `new_chainage_m` (the rock before it is gone;
    /// the walls there take the field's δ).
    pub fn advance_face(&mut self, new_chainage_m: f64) -> Result<()> {
        within(
            "advance_face.chainage_m",
            new_chainage_m,
            -1.0e5,
            1.0e5,
            "m",
        )?;
        if new_chainage_m < self.face {
            return Err(SimError::FaceBackwards {
                field: "advance_face.chainage_m".into(),
                current_m: self.face,
                requested_m: new_chainage_m,
            });
        }
        self.face = new_chainage_m;
        Ok(())
    }
}

fn check_ball(field: &str, c: Point<Roadway>, r: f64) -> Result<()> {
    if !c.is_finite() {
        return Err(SimError::InvalidValue {
            field: field.into(),
            value: f64::NAN,
            expected: "coordinates must be finite metres".into(),
        });
    }
    positive("cut.radius_m", r, 5.0, "m")?;
    Ok(())
}

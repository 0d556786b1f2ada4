//! Coordinate frames (SPEC §2) as types.
//!
//! A point carries its frame in its type ([`Point<F>`]), a rigid transform carries both
//! ends ([`Transform<From, To>`]), so applying the lidar mounting to a point that is
//! already in the roadway frame does not compile:
//!
//! ```compile_fail
//! use cutmap_core::frames::{Body, Lidar, Point, Roadway, Transform};
//! let mount = Transform::<Lidar, Body>::identity();
//! let p = Point::<Roadway>::new(1.0, 2.0, 3.0);
//! let _ = mount.apply(p); // error: expected Point<Lidar>, found Point<Roadway>
//! ```
//!
//! Hot loops do not go through these wrappers point by point: a [`Cloud<F>`] is one
//! contiguous `Vec<[f64; 3]>` tagged with its frame, and [`Transform::apply_cloud`] runs a
//! plain matrix loop over it.

use std::fmt;
use std::marker::PhantomData;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

mod rigid;
pub use rigid::Rigid;

/// A coordinate frame: a zero-sized marker type. All frames are right-handed, in metres.
pub trait Frame: Copy + Clone + fmt::Debug + Default + PartialEq + Send + Sync + 'static {
    /// Short name used in messages and file headers.
    const NAME: &'static str;
}

/// Lidar frame L: origin at the scanner centre, the scanner's own axes. For a two-axis
/// scanner (SPEC eq. 1) `y` points along α = 0, β = 0 and `z` up the β axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Lidar;
/// Machine body frame V: origin at the bottom centre of the roadheader; X forward along
/// the machine's bottom centreline, Z up perpendicular to the machine's floor, Y left.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Body;
/// Roadway frame T: origin at the roadway's opening point on the floor centreline; X
/// forward along the floor centreline (driving direction), Z up, Y left.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Roadway;

/// Mine survey frame M: the mine's surveying grid (or any site frame a scan was
/// registered in), right-handed, Z up. A design's placement says where the roadway
/// frame's origin and X axis lie in it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Mine;

impl Frame for Mine {
    const NAME: &'static str = "mine";
}
impl Frame for Lidar {
    const NAME: &'static str = "lidar";
}
impl Frame for Body {
    const NAME: &'static str = "body";
}
impl Frame for Roadway {
    const NAME: &'static str = "roadway";
}

/// A point in frame `F`, metres.
#[derive(Clone, Copy, PartialEq)]
pub struct Point<F: Frame> {
    coords: Point3<f64>,
    frame: PhantomData<F>,
}

impl<F: Frame> fmt::Debug for Point<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Point<{}>({}, {}, {})",
            F::NAME,
            self.coords.x,
            self.coords.y,
            self.coords.z
        )
    }
}

impl<F: Frame> Point<F> {
    /// A point from its coordinates in frame `F`, metres.
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self::from_array([x, y, z])
    }
    /// A point from an `[x, y, z]` array in frame `F`, metres.
    pub fn from_array(a: [f64; 3]) -> Self {
        Point {
            coords: Point3::new(a[0], a[1], a[2]),
            frame: PhantomData,
        }
    }
    /// The coordinates as `[x, y, z]`, metres.
    pub fn to_array(self) -> [f64; 3] {
        [self.coords.x, self.coords.y, self.coords.z]
    }
    /// x coordinate, metres.
    pub fn x(&self) -> f64 {
        self.coords.x
    }
    /// y coordinate, metres.
    pub fn y(&self) -> f64 {
        self.coords.y
    }
    /// z coordinate, metres.
    pub fn z(&self) -> f64 {
        self.coords.z
    }
    /// The underlying nalgebra point (frame dropped: use with care).
    pub fn coords(&self) -> Point3<f64> {
        self.coords
    }
    /// Distance to another point of the same frame, metres.
    pub fn distance(&self, other: &Point<F>) -> f64 {
        (self.coords - other.coords).norm()
    }
    /// True if every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.coords.iter().all(|c| c.is_finite())
    }
}

/// SPEC eq. 1: a two-axis scanner's measurement (range `d` m, horizontal angle `alpha`
/// rad, vertical angle `beta` rad) as a point in the lidar frame.
///
/// `x = d·cos β·sin α, y = d·cos β·cos α, z = d·sin β`, so `y` points along α = β = 0.
pub fn polar_to_cartesian(d: f64, alpha: f64, beta: f64) -> Point<Lidar> {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    Point::new(d * cb * sa, d * cb * ca, d * sb)
}

/// Which way three angles compose into a rotation; a configuration names one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationConvention {
    /// The paper's order: `R = Rx(a)·Ry(b)·Rz(c)` with angles `[a, b, c]`.
    PaperXyz,
    /// Navigation order: `R = Rz(yaw)·Ry(pitch)·Rx(roll)` with angles `[yaw, pitch, roll]`.
    YawPitchRoll,
}

impl RotationConvention {
    /// The rotation matrix for three angles in radians, in this convention's order.
    pub fn matrix(self, angles: [f64; 3]) -> Matrix3<f64> {
        match self {
            RotationConvention::PaperXyz => rx(angles[0]) * ry(angles[1]) * rz(angles[2]),
            RotationConvention::YawPitchRoll => rz(angles[0]) * ry(angles[1]) * rx(angles[2]),
        }
    }
    /// The three angles (radians) of a rotation matrix in this convention's order: the
    /// inverse of [`RotationConvention::matrix`], the middle angle in [−π/2, π/2] (at ±π/2
    /// the first and last angles share one degree of freedom; the first is returned 0).
    /// For a pose that arrives as a quaternion (ROS 2): the map records poses as angles.
    pub fn angles(self, r: &Matrix3<f64>) -> [f64; 3] {
        match self {
            RotationConvention::PaperXyz => {
                // R = Rx(a)·Ry(b)·Rz(c): row 0 is (cb·cc, −cb·sc, sb), column 2 is
                // (sb, −sa·cb, ca·cb).
                let b = r[(0, 2)].clamp(-1.0, 1.0).asin();
                if r[(0, 2)].abs() >= 1.0 - 1e-15 {
                    return [0.0, b, r[(1, 0)].atan2(r[(1, 1)])];
                }
                [
                    (-r[(1, 2)]).atan2(r[(2, 2)]),
                    b,
                    (-r[(0, 1)]).atan2(r[(0, 0)]),
                ]
            }
            RotationConvention::YawPitchRoll => {
                // R = Rz(y)·Ry(p)·Rx(r): column 0 is (cy·cp, sy·cp, −sp), row 2 is
                // (−sp, cp·sr, cp·cr).
                let p = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
                if r[(2, 0)].abs() >= 1.0 - 1e-15 {
                    return [0.0, p, (-r[(1, 2)]).atan2(r[(1, 1)])];
                }
                [r[(1, 0)].atan2(r[(0, 0)]), p, r[(2, 1)].atan2(r[(2, 2)])]
            }
        }
    }

    /// The name used in configuration files.
    pub fn name(self) -> &'static str {
        match self {
            RotationConvention::PaperXyz => "paper_xyz",
            RotationConvention::YawPitchRoll => "yaw_pitch_roll",
        }
    }
}

/// Rotation about X by `a` radians (the paper's Rx).
pub fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
/// Rotation about Y by `b` radians (the paper's Ry).
pub fn ry(b: f64) -> Matrix3<f64> {
    let (s, c) = b.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
/// Rotation about Z by `c` radians (the paper's Rz).
pub fn rz(c: f64) -> Matrix3<f64> {
    let (s, co) = c.sin_cos();
    Matrix3::new(co, -s, 0.0, s, co, 0.0, 0.0, 0.0, 1.0)
}

/// A rigid transform taking points of frame `From` into frame `To`: `p_To = R·p_From + T`.
#[derive(Clone, Copy, PartialEq)]
pub struct Transform<From: Frame, To: Frame> {
    iso: Isometry3<f64>,
    frames: PhantomData<(From, To)>,
}

impl<A: Frame, B: Frame> fmt::Debug for Transform<A, B> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Transform<{} -> {}>({:?})", A::NAME, B::NAME, self.iso)
    }
}

impl<A: Frame, B: Frame> Transform<A, B> {
    /// The identity: frames `A` and `B` coincide.
    pub fn identity() -> Self {
        Transform {
            iso: Isometry3::identity(),
            frames: PhantomData,
        }
    }

    /// Asserts that frame `A` sits in frame `B` with rotation `rotation` (three angles in
    /// radians, composed per `convention`) and origin at `translation_m` (metres, in `B`).
    ///
    /// # Correctness
    /// Nothing can check this relation: it is what a survey of the lidar mounting (R1, T1,
    /// SPEC eq. 2) or the machine's navigation system (R2, T2, eq. 3) says. The angles must
    /// be given in the convention the source uses.
    pub fn assume_pose(
        convention: RotationConvention,
        angles_rad: [f64; 3],
        translation_m: [f64; 3],
    ) -> Self {
        let m = convention.matrix(angles_rad);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
        Transform {
            iso: Isometry3::from_parts(Translation3::from(Vector3::from(translation_m)), rot),
            frames: PhantomData,
        }
    }

    /// Asserts the transform from a rotation matrix and a translation (metres).
    ///
    /// # Correctness
    /// As for [`Transform::assume_pose`]; the matrix is re-orthonormalised.
    pub fn assume_matrix(rotation: Matrix3<f64>, translation_m: [f64; 3]) -> Self {
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rotation));
        Transform {
            iso: Isometry3::from_parts(Translation3::from(Vector3::from(translation_m)), rot),
            frames: PhantomData,
        }
    }

    /// Maps a point of frame `A` into frame `B`.
    pub fn apply(&self, p: Point<A>) -> Point<B> {
        Point {
            coords: self.iso * p.coords,
            frame: PhantomData,
        }
    }

    /// Rotates a direction of frame `A` into frame `B` (no translation).
    pub fn apply_vector(&self, v: [f64; 3]) -> [f64; 3] {
        let r = self.iso.rotation * Vector3::from(v);
        [r.x, r.y, r.z]
    }

    /// Composes `self: A → B` with `next: B → C` into `A → C` (SPEC eq. 4:
    /// `p_T = R2·R1·p_L + R2·T1 + T2`).
    pub fn then<C: Frame>(&self, next: &Transform<B, C>) -> Transform<A, C> {
        Transform {
            iso: next.iso * self.iso,
            frames: PhantomData,
        }
    }

    /// The inverse transform `B → A`.
    pub fn inverse(&self) -> Transform<B, A> {
        Transform {
            iso: self.iso.inverse(),
            frames: PhantomData,
        }
    }

    /// The rotation matrix R.
    pub fn rotation(&self) -> Matrix3<f64> {
        *self.iso.rotation.to_rotation_matrix().matrix()
    }

    /// The translation T, metres: where `A`'s origin lies in `B`.
    pub fn translation(&self) -> [f64; 3] {
        let t = self.iso.translation.vector;
        [t.x, t.y, t.z]
    }

    /// Maps a whole cloud; one tight loop over the contiguous array.
    pub fn apply_cloud(&self, cloud: &Cloud<A>) -> Cloud<B> {
        let m = self.rotation();
        let t = self.translation();
        let xyz = cloud
            .xyz
            .iter()
            .map(|p| {
                [
                    m[(0, 0)] * p[0] + m[(0, 1)] * p[1] + m[(0, 2)] * p[2] + t[0],
                    m[(1, 0)] * p[0] + m[(1, 1)] * p[1] + m[(1, 2)] * p[2] + t[1],
                    m[(2, 0)] * p[0] + m[(2, 1)] * p[1] + m[(2, 2)] * p[2] + t[2],
                ]
            })
            .collect();
        Cloud {
            xyz,
            frame: PhantomData,
        }
    }
}

/// A point cloud in frame `F`: one contiguous array of `[x, y, z]` in metres.
#[derive(Clone, PartialEq, Default)]
pub struct Cloud<F: Frame> {
    xyz: Vec<[f64; 3]>,
    frame: PhantomData<F>,
}

impl<F: Frame> fmt::Debug for Cloud<F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Cloud<{}>({} points)", F::NAME, self.xyz.len())
    }
}

impl<F: Frame> Cloud<F> {
    /// Tags raw coordinates as being in frame `F`.
    ///
    /// # Correctness
    /// The caller knows which frame the file or sensor delivers; nothing here can check it.
    pub fn assume_frame(xyz: Vec<[f64; 3]>) -> Self {
        Cloud {
            xyz,
            frame: PhantomData,
        }
    }
    /// The coordinates, metres.
    pub fn as_slice(&self) -> &[[f64; 3]] {
        &self.xyz
    }
    /// Gives the coordinates back.
    pub fn into_inner(self) -> Vec<[f64; 3]> {
        self.xyz
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }
    /// True if the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }
    /// Point `i` with its frame, if it exists.
    pub fn get(&self, i: usize) -> Option<Point<F>> {
        self.xyz.get(i).map(|a| Point::from_array(*a))
    }
    /// Appends a point.
    pub fn push(&mut self, p: Point<F>) {
        self.xyz.push(p.to_array());
    }
    /// Iterates the points with their frame.
    pub fn iter(&self) -> impl Iterator<Item = Point<F>> + '_ {
        self.xyz.iter().map(|a| Point::from_array(*a))
    }
}

impl<F: Frame> FromIterator<Point<F>> for Cloud<F> {
    fn from_iter<I: IntoIterator<Item = Point<F>>>(iter: I) -> Self {
        Cloud::assume_frame(iter.into_iter().map(|p| p.to_array()).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn polar_axes_follow_spec_eq1() {
        let p = polar_to_cartesian(2.0, 0.0, 0.0);
        assert_relative_eq!(p.y(), 2.0, epsilon = 1e-12);
        let p = polar_to_cartesian(2.0, FRAC_PI_2, 0.0);
        assert_relative_eq!(p.x(), 2.0, epsilon = 1e-12);
        let p = polar_to_cartesian(2.0, 0.3, FRAC_PI_2);
        assert_relative_eq!(p.z(), 2.0, epsilon = 1e-12);
        let p = polar_to_cartesian(3.0, 0.4, -0.2);
        assert_relative_eq!(p.coords().coords.norm(), 3.0, epsilon = 1e-12);
    }

    #[test]
    fn paper_order_is_rx_ry_rz() {
        // Rz(90°) first: x → y; then Ry(0), Rx(90°): y → z. So x ends on z.
        let m = RotationConvention::PaperXyz.matrix([FRAC_PI_2, 0.0, FRAC_PI_2]);
        let v = m * Vector3::new(1.0, 0.0, 0.0);
        assert_relative_eq!(v, Vector3::new(0.0, 0.0, 1.0), epsilon = 1e-12);
    }

    #[test]
    fn yaw_pitch_roll_order_is_rz_ry_rx() {
        // Rx(roll 90°) first: y → z; then Rz(yaw 90°) leaves z. Pitch 0.
        let m = RotationConvention::YawPitchRoll.matrix([FRAC_PI_2, 0.0, FRAC_PI_2]);
        let v = m * Vector3::new(0.0, 1.0, 0.0);
        assert_relative_eq!(v, Vector3::new(0.0, 0.0, 1.0), epsilon = 1e-12);
        // Yaw alone turns forward to the left.
        let m = RotationConvention::YawPitchRoll.matrix([FRAC_PI_2, 0.0, 0.0]);
        let v = m * Vector3::new(1.0, 0.0, 0.0);
        assert_relative_eq!(v, Vector3::new(0.0, 1.0, 0.0), epsilon = 1e-12);
        // Positive pitch about +Y tips the nose down (right-hand rule).
        let m = RotationConvention::YawPitchRoll.matrix([0.0, 0.1, 0.0]);
        assert!((m * Vector3::new(1.0, 0.0, 0.0)).z < 0.0);
    }

    #[test]
    fn chain_matches_eq4() {
        let r1 = RotationConvention::PaperXyz.matrix([0.1, -0.2, 0.3]);
        let r2 = RotationConvention::YawPitchRoll.matrix([0.4, 0.05, -0.02]);
        let t1 = [1.2, 0.1, 2.0];
        let t2 = [10.0, -0.3, 0.05];
        let l2v = Transform::<Lidar, Body>::assume_matrix(r1, t1);
        let v2t = Transform::<Body, Roadway>::assume_matrix(r2, t2);
        let l2t = l2v.then(&v2t);
        let pl = Point::<Lidar>::new(3.0, -1.0, 0.5);
        let got = l2t.apply(pl).coords().coords;
        let want = r2 * r1 * pl.coords().coords + r2 * Vector3::from(t1) + Vector3::from(t2);
        assert_relative_eq!(got, want, epsilon = 1e-12);
        let back = l2t.inverse().apply(l2t.apply(pl));
        assert!(back.distance(&pl) < 1e-12);
        let cloud = Cloud::<Lidar>::assume_frame(vec![pl.to_array()]);
        let c = l2t.apply_cloud(&cloud);
        assert_relative_eq!(Vector3::from(c.as_slice()[0]), want, epsilon = 1e-12);
    }
}

//! Quaternions `h = h1 + h2 î + h3 ĵ + h4 k̂` (thesis Definitions I.1–I.6).

use core::fmt;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use nalgebra::{Matrix3, Matrix4, Vector4};

/// A quaternion `w + x î + y ĵ + z k̂`, stored as `[w, x, y, z]`.
///
/// `vec4(h) = [w x y z]ᵀ` (Definition I.4). A rotation of angle `φ` (radians)
/// about the unit axis `n` is the unit quaternion `cos(φ/2) + sin(φ/2) n`
/// (Fact 2.1); rotations compose left to right, `r_a_c = r_a_b * r_b_c`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quaternion {
    /// Real (scalar) part `h1`.
    pub w: f64,
    /// `î` coefficient `h2`.
    pub x: f64,
    /// `ĵ` coefficient `h3`.
    pub y: f64,
    /// `k̂` coefficient `h4`.
    pub z: f64,
}

impl Quaternion {
    /// The zero quaternion.
    pub const ZERO: Self = Self::new(0.0, 0.0, 0.0, 0.0);
    /// The identity (the real number 1).
    pub const ONE: Self = Self::new(1.0, 0.0, 0.0, 0.0);
    /// The imaginary unit `î`.
    pub const I: Self = Self::new(0.0, 1.0, 0.0, 0.0);
    /// The imaginary unit `ĵ`.
    pub const J: Self = Self::new(0.0, 0.0, 1.0, 0.0);
    /// The imaginary unit `k̂`.
    pub const K: Self = Self::new(0.0, 0.0, 0.0, 1.0);

    /// `w + x î + y ĵ + z k̂`.
    #[must_use]
    pub const fn new(w: f64, x: f64, y: f64, z: f64) -> Self {
        Self { w, x, y, z }
    }

    /// The pure quaternion `v1 î + v2 ĵ + v3 k̂` of a 3-vector.
    #[must_use]
    pub const fn pure(v: [f64; 3]) -> Self {
        Self::new(0.0, v[0], v[1], v[2])
    }

    /// The rotation of `angle` radians about `axis` (Fact 2.1).
    ///
    /// The axis is normalised here; a zero (or non-finite) axis has no
    /// direction to turn about and gives the identity.
    #[must_use]
    pub fn from_axis_angle(axis: [f64; 3], angle: f64) -> Self {
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        if n == 0.0 || !n.is_finite() {
            return Self::ONE;
        }
        let (s, c) = (0.5 * angle).sin_cos();
        let k = s / n;
        Self::new(c, k * axis[0], k * axis[1], k * axis[2])
    }

    /// The rotation given by URDF roll-pitch-yaw angles (radians): roll about
    /// the fixed x axis, then pitch about fixed y, then yaw about fixed z, i.e.
    /// `r = r_z(yaw) r_y(pitch) r_x(roll)`.
    #[must_use]
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self::from_axis_angle([0.0, 0.0, 1.0], yaw)
            * Self::from_axis_angle([0.0, 1.0, 0.0], pitch)
            * Self::from_axis_angle([1.0, 0.0, 0.0], roll)
    }

    /// `vec4(h) = [w x y z]ᵀ` (Definition I.4).
    #[must_use]
    pub fn vec4(&self) -> Vector4<f64> {
        Vector4::new(self.w, self.x, self.y, self.z)
    }

    /// The quaternion whose `vec4` is `v`.
    #[must_use]
    pub fn from_vec4(v: &Vector4<f64>) -> Self {
        Self::new(v[0], v[1], v[2], v[3])
    }

    /// `[w, x, y, z]`.
    #[must_use]
    pub const fn to_array(&self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }

    /// The imaginary part as a 3-vector `[x, y, z]`.
    #[must_use]
    pub const fn vector(&self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }

    /// `Re(h) = h1`, as a quaternion with zero imaginary part.
    #[must_use]
    pub const fn re(&self) -> Self {
        Self::new(self.w, 0.0, 0.0, 0.0)
    }

    /// `Im(h) = h2 î + h3 ĵ + h4 k̂`.
    #[must_use]
    pub const fn im(&self) -> Self {
        Self::new(0.0, self.x, self.y, self.z)
    }

    /// The conjugate `h* = h1 − h2 î − h3 ĵ − h4 k̂` (Definition I.1).
    #[must_use]
    pub const fn conjugate(&self) -> Self {
        Self::new(self.w, -self.x, -self.y, -self.z)
    }

    /// The Euclidean inner product of `vec4(self)` and `vec4(other)`.
    #[must_use]
    pub fn dot(&self, other: &Self) -> f64 {
        self.w * other.w + self.x * other.x + self.y * other.y + self.z * other.z
    }

    /// `‖h‖² = h h*`.
    #[must_use]
    pub fn norm_squared(&self) -> f64 {
        self.dot(self)
    }

    /// `‖h‖ = √(h h*)` (Definition I.6).
    #[must_use]
    pub fn norm(&self) -> f64 {
        self.norm_squared().sqrt()
    }

    /// `h / ‖h‖`, or `None` when `h` is zero or not finite.
    #[must_use]
    pub fn try_normalize(&self) -> Option<Self> {
        let n = self.norm();
        (n > 0.0 && n.is_finite()).then(|| *self / n)
    }

    /// `h⁻¹ = h* / ‖h‖²`, or `None` when `h` is zero or not finite.
    #[must_use]
    pub fn try_inverse(&self) -> Option<Self> {
        let n2 = self.norm_squared();
        (n2 > 0.0 && n2.is_finite()).then(|| self.conjugate() / n2)
    }

    /// Whether every component is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// The largest absolute component difference is at most `tol`.
    #[must_use]
    pub fn approx_eq(&self, other: &Self, tol: f64) -> bool {
        (self.w - other.w).abs() <= tol
            && (self.x - other.x).abs() <= tol
            && (self.y - other.y).abs() <= tol
            && (self.z - other.z).abs() <= tol
    }

    /// The Hamilton operator `H⁺(h)`, with `vec4(h h') = H⁺(h) vec4(h')`
    /// (Definition I.5; the thesis misprints its last row).
    #[must_use]
    pub fn hamiplus4(&self) -> Matrix4<f64> {
        let Self { w, x, y, z } = *self;
        Matrix4::new(
            w, -x, -y, -z, //
            x, w, -z, y, //
            y, z, w, -x, //
            z, -y, x, w,
        )
    }

    /// The Hamilton operator `H⁻(h)`, with `vec4(h' h) = H⁻(h) vec4(h')`
    /// (Definition I.5).
    #[must_use]
    pub fn haminus4(&self) -> Matrix4<f64> {
        let Self { w, x, y, z } = *self;
        Matrix4::new(
            w, -x, -y, -z, //
            x, w, z, -y, //
            y, -z, w, x, //
            z, y, -x, w,
        )
    }

    /// The rotation angle `φ ∈ [0, 2π]` of a unit quaternion
    /// `cos(φ/2) + sin(φ/2) n` (computed with `atan2`, accurate near 0 and π).
    #[must_use]
    pub fn rotation_angle(&self) -> f64 {
        let s = (self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        2.0 * s.atan2(self.w)
    }

    /// The unit rotation axis `n` of a unit quaternion; `k̂` = `[0, 0, 1]` for
    /// the identity, whose axis is arbitrary (as in DQ Robotics).
    #[must_use]
    pub fn rotation_axis(&self) -> [f64; 3] {
        let s = (self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        if s == 0.0 {
            [0.0, 0.0, 1.0]
        } else {
            [self.x / s, self.y / s, self.z / s]
        }
    }

    /// The logarithm of a unit quaternion, `log(r) = ½ φ n` (the primary part
    /// of Definition I.13): a pure quaternion.
    #[must_use]
    pub fn log_unit(&self) -> Self {
        let s = (self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        if s == 0.0 {
            return Self::ZERO;
        }
        let half_phi = s.atan2(self.w);
        let k = half_phi / s;
        Self::new(0.0, k * self.x, k * self.y, k * self.z)
    }

    /// The exponential of a pure quaternion `g`:
    /// `cos‖g‖ + sin‖g‖/‖g‖ g` (the primary part of Definition I.14). The real
    /// part of `g` is ignored, as in the definition, which takes `Re(g) = 0`.
    #[must_use]
    pub fn exp_pure(&self) -> Self {
        let phi = (self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        if phi == 0.0 {
            return Self::ONE;
        }
        let (s, c) = phi.sin_cos();
        let k = s / phi;
        Self::new(c, k * self.x, k * self.y, k * self.z)
    }

    /// `r^{e} = exp(e log r)` for a unit quaternion (Definition I.15).
    #[must_use]
    pub fn pow_unit(&self, e: f64) -> Self {
        (self.log_unit() * e).exp_pure()
    }

    /// Rotates the 3-vector `v` by this unit quaternion: `vec3(r v r*)`.
    #[must_use]
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        // r v r* = v + 2w (u × v) + 2 u × (u × v), u = Im(r): 15 mul, no temporaries.
        let u = [self.x, self.y, self.z];
        let c = cross(u, v);
        let cc = cross(u, c);
        [
            v[0] + 2.0 * (self.w * c[0] + cc[0]),
            v[1] + 2.0 * (self.w * c[1] + cc[1]),
            v[2] + 2.0 * (self.w * c[2] + cc[2]),
        ]
    }

    /// The rotation matrix of a unit quaternion.
    #[must_use]
    pub fn to_rotation_matrix(&self) -> Matrix3<f64> {
        let Self { w, x, y, z } = *self;
        Matrix3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        )
    }
}

/// `a × b` for 3-vectors.
#[must_use]
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The conjugation matrix `C4 = diag(1, −1, −1, −1)`: `vec4(h*) = C4 vec4(h)`.
#[must_use]
pub fn c4() -> Matrix4<f64> {
    Matrix4::from_diagonal(&Vector4::new(1.0, -1.0, -1.0, -1.0))
}

impl Add for Quaternion {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.w + o.w, self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl Sub for Quaternion {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.w - o.w, self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl AddAssign for Quaternion {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl SubAssign for Quaternion {
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl Neg for Quaternion {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.w, -self.x, -self.y, -self.z)
    }
}

/// The Hamilton product (Definition I.3).
impl Mul for Quaternion {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        )
    }
}

impl MulAssign for Quaternion {
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}

impl Mul<f64> for Quaternion {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self::new(self.w * k, self.x * k, self.y * k, self.z * k)
    }
}

impl Mul<Quaternion> for f64 {
    type Output = Quaternion;
    fn mul(self, q: Quaternion) -> Quaternion {
        q * self
    }
}

impl Div<f64> for Quaternion {
    type Output = Self;
    fn div(self, k: f64) -> Self {
        Self::new(self.w / k, self.x / k, self.y / k, self.z / k)
    }
}

impl fmt::Display for Quaternion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} + {}î + {}ĵ + {}k̂", self.w, self.x, self.y, self.z)
    }
}

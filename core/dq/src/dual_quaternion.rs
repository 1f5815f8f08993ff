//! General dual quaternions `h = P(h) + ε D(h)` (thesis Definitions I.7–I.12).

use core::fmt;
use core::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

use nalgebra::{SMatrix, SVector, Vector4};

use crate::{Quaternion, UnitDualQuaternion};

/// An 8-vector `vec8(h)`.
pub type Vector8 = SVector<f64, 8>;
/// An 8×8 matrix, the shape of `H⁺`, `H⁻` and `C8`.
pub type Matrix8 = SMatrix<f64, 8, 8>;

/// A dual quaternion `P + ε D` with `ε² = 0`, `ε ≠ 0`.
///
/// Stored as its primary part `p = P(h)` and dual part `d = D(h)`;
/// `vec8(h) = [vec4(P(h)); vec4(D(h))]` (Definition I.11). Rigid motions are
/// the unit ones, see [`UnitDualQuaternion`]; this type carries the general
/// algebra (sums, differences, errors such as `1 − x* x_d`, Jacobian columns).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DualQuaternion {
    /// The primary part `P(h)`.
    pub p: Quaternion,
    /// The dual part `D(h)`.
    pub d: Quaternion,
}

impl DualQuaternion {
    /// The zero dual quaternion.
    pub const ZERO: Self = Self::new(Quaternion::ZERO, Quaternion::ZERO);
    /// The identity `1`.
    pub const ONE: Self = Self::new(Quaternion::ONE, Quaternion::ZERO);
    /// The dual unit `ε`.
    pub const E: Self = Self::new(Quaternion::ZERO, Quaternion::ONE);

    /// `p + ε d`.
    #[must_use]
    pub const fn new(p: Quaternion, d: Quaternion) -> Self {
        Self { p, d }
    }

    /// The dual quaternion whose `vec8` is `v = [P; D]`.
    #[must_use]
    pub fn from_vec8(v: &Vector8) -> Self {
        Self::new(
            Quaternion::new(v[0], v[1], v[2], v[3]),
            Quaternion::new(v[4], v[5], v[6], v[7]),
        )
    }

    /// The dual quaternion of the 8 numbers `[P; D]`.
    #[must_use]
    pub const fn from_array(a: [f64; 8]) -> Self {
        Self::new(
            Quaternion::new(a[0], a[1], a[2], a[3]),
            Quaternion::new(a[4], a[5], a[6], a[7]),
        )
    }

    /// `vec8(h) = [vec4(P(h)); vec4(D(h))]` (Definition I.11).
    #[must_use]
    pub fn vec8(&self) -> Vector8 {
        Vector8::from_column_slice(&self.to_array())
    }

    /// The 8 numbers `[P; D]`.
    #[must_use]
    pub const fn to_array(&self) -> [f64; 8] {
        [
            self.p.w, self.p.x, self.p.y, self.p.z, self.d.w, self.d.x, self.d.y, self.d.z,
        ]
    }

    /// `vec4(P(h))` and `vec4(D(h))`.
    #[must_use]
    pub fn vec4s(&self) -> (Vector4<f64>, Vector4<f64>) {
        (self.p.vec4(), self.d.vec4())
    }

    /// `P(h)`, the primary part.
    #[must_use]
    pub const fn primary(&self) -> Quaternion {
        self.p
    }

    /// `D(h)`, the dual part.
    #[must_use]
    pub const fn dual(&self) -> Quaternion {
        self.d
    }

    /// `Re(h) = Re(P(h)) + ε Re(D(h))` (Definition I.7).
    #[must_use]
    pub const fn re(&self) -> Self {
        Self::new(self.p.re(), self.d.re())
    }

    /// `Im(h) = Im(P(h)) + ε Im(D(h))`.
    #[must_use]
    pub const fn im(&self) -> Self {
        Self::new(self.p.im(), self.d.im())
    }

    /// The conjugate `h* = P(h)* + ε D(h)*` (Definition I.10).
    #[must_use]
    pub const fn conjugate(&self) -> Self {
        Self::new(self.p.conjugate(), self.d.conjugate())
    }

    /// The dual-number norm `‖h‖ = √(h h*)` (Definition I.12), returned as a
    /// dual quaternion with only real parts, `‖P‖ + ε (P·D)/‖P‖`, as DQ Robotics
    /// does. A zero primary part gives zero.
    #[must_use]
    pub fn norm(&self) -> Self {
        let a = self.p.norm();
        if a == 0.0 {
            return Self::ZERO;
        }
        let b = self.p.dot(&self.d) / a;
        Self::new(
            Quaternion::new(a, 0.0, 0.0, 0.0),
            Quaternion::new(b, 0.0, 0.0, 0.0),
        )
    }

    /// `h ‖h‖⁻¹`, the closest unit dual quaternion in the dual-number sense;
    /// `None` when `P(h)` is zero or any component is not finite.
    #[must_use]
    pub fn try_normalize(&self) -> Option<UnitDualQuaternion> {
        let a = self.p.norm();
        if !(a > 0.0 && a.is_finite() && self.d.is_finite()) {
            return None;
        }
        let b = self.p.dot(&self.d) / a;
        // (a + εb)⁻¹ = 1/a − ε b/a²
        let p = self.p / a;
        let d = self.d / a - self.p * (b / (a * a));
        Some(UnitDualQuaternion::new_unchecked(Self::new(p, d)))
    }

    /// `h⁻¹ = h* (h h*)⁻¹`, or `None` when `P(h)` is zero or not finite.
    /// `h h* = ‖P‖² + ε 2 P·D` is a dual number, so the inverse exists exactly
    /// when `P(h) ≠ 0`.
    #[must_use]
    pub fn try_inverse(&self) -> Option<Self> {
        let s0 = self.p.norm_squared();
        if !(s0 > 0.0 && s0.is_finite() && self.d.is_finite()) {
            return None;
        }
        let s1 = 2.0 * self.p.dot(&self.d);
        let c = self.conjugate();
        let inv0 = 1.0 / s0;
        let inv1 = -s1 / (s0 * s0);
        Some(Self::new(c.p * inv0, c.d * inv0 + c.p * inv1))
    }

    /// Whether every component is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.p.is_finite() && self.d.is_finite()
    }

    /// The Euclidean norm of `vec8(h)`, the error measure the thesis uses
    /// (e.g. `e(k) = ‖vec8(1 − x* x_d)‖`).
    #[must_use]
    pub fn vec_norm(&self) -> f64 {
        (self.p.norm_squared() + self.d.norm_squared()).sqrt()
    }

    /// The largest absolute component difference is at most `tol`.
    #[must_use]
    pub fn approx_eq(&self, other: &Self, tol: f64) -> bool {
        self.p.approx_eq(&other.p, tol) && self.d.approx_eq(&other.d, tol)
    }

    /// The Hamilton operator `H⁺(h)` (Definition I.9):
    /// `vec8(h h') = H⁺(h) vec8(h')`.
    #[must_use]
    pub fn hamiplus8(&self) -> Matrix8 {
        let hp = self.p.hamiplus4();
        let hd = self.d.hamiplus4();
        let mut m = Matrix8::zeros();
        m.fixed_view_mut::<4, 4>(0, 0).copy_from(&hp);
        m.fixed_view_mut::<4, 4>(4, 0).copy_from(&hd);
        m.fixed_view_mut::<4, 4>(4, 4).copy_from(&hp);
        m
    }

    /// The Hamilton operator `H⁻(h)` (Definition I.9):
    /// `vec8(h' h) = H⁻(h) vec8(h')`.
    #[must_use]
    pub fn haminus8(&self) -> Matrix8 {
        let hp = self.p.haminus4();
        let hd = self.d.haminus4();
        let mut m = Matrix8::zeros();
        m.fixed_view_mut::<4, 4>(0, 0).copy_from(&hp);
        m.fixed_view_mut::<4, 4>(4, 0).copy_from(&hd);
        m.fixed_view_mut::<4, 4>(4, 4).copy_from(&hp);
        m
    }

    /// The exponential of a dual quaternion with `Re(g) = 0` (Definition I.14):
    /// `P(exp g) = exp(P(g))`, `D(exp g) = D(g) P(exp g)`. Real parts of `g`
    /// are ignored, as the definition takes them to be zero. The result is a
    /// unit dual quaternion exactly when `P(g)·D(g) = 0`, as for every
    /// `log(x)` of a pose.
    #[must_use]
    pub fn exp(&self) -> Self {
        let p = self.p.exp_pure();
        Self::new(p, self.d.im() * p)
    }
}

/// The conjugation matrix `C8 = diag(1, −1, −1, −1, 1, −1, −1, −1)`:
/// `vec8(h*) = C8 vec8(h)` (Definition I.11).
#[must_use]
pub fn c8() -> Matrix8 {
    Matrix8::from_diagonal(&Vector8::from_column_slice(&[
        1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0,
    ]))
}

impl Add for DualQuaternion {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.p + o.p, self.d + o.d)
    }
}

impl Sub for DualQuaternion {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.p - o.p, self.d - o.d)
    }
}

impl AddAssign for DualQuaternion {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl SubAssign for DualQuaternion {
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl Neg for DualQuaternion {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.p, -self.d)
    }
}

/// `h h' = P P' + ε (P D' + D P')` (Definition I.8).
impl Mul for DualQuaternion {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self::new(self.p * o.p, self.p * o.d + self.d * o.p)
    }
}

impl Mul<f64> for DualQuaternion {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self::new(self.p * k, self.d * k)
    }
}

impl Mul<DualQuaternion> for f64 {
    type Output = DualQuaternion;
    fn mul(self, h: DualQuaternion) -> DualQuaternion {
        h * self
    }
}

impl From<Quaternion> for DualQuaternion {
    /// A quaternion is a dual quaternion with zero dual part.
    fn from(q: Quaternion) -> Self {
        Self::new(q, Quaternion::ZERO)
    }
}

impl fmt::Display for DualQuaternion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}) + ε({})", self.p, self.d)
    }
}

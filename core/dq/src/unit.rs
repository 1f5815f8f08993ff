//! Unit dual quaternions: rigid motions `x = r + ½ ε t r` (Fact 2.3).

use core::fmt;
use core::ops::{Deref, Mul};

use nalgebra::Matrix4;

use crate::{DualQuaternion, Quaternion};

/// A unit dual quaternion `x = r + ½ ε t r`: a rigid motion (pose).
///
/// `r` is the unit rotation quaternion and `t = t_x î + t_y ĵ + t_z k̂` the
/// translation in metres, expressed in the frame the pose is written in:
/// `x_a_b` is frame `b` seen from frame `a`, and `x_a_c = x_a_b * x_b_c`.
/// Stored as `[P; D] = [r; ½ t r]` (see [`DualQuaternion`]).
///
/// The invariant `‖P‖ = 1`, `P·D = 0` holds up to rounding: products of unit
/// dual quaternions stay unit (proved by the property tests), and
/// [`UnitDualQuaternion::renormalize`] removes accumulated drift. `x` and `−x`
/// are the same pose (the double cover); [`UnitDualQuaternion::approx_eq_pose`]
/// compares poses with that in mind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitDualQuaternion(DualQuaternion);

/// The reason a dual quaternion is refused as a unit one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotUnit {
    /// `‖P(h)‖ − 1`.
    pub primary_norm_error: f64,
    /// `P(h)·D(h)`, which is zero for unit dual quaternions.
    pub orthogonality_error: f64,
}

impl fmt::Display for NotUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "not a unit dual quaternion: ‖P‖ − 1 = {:e}, P·D = {:e}",
            self.primary_norm_error, self.orthogonality_error
        )
    }
}

impl std::error::Error for NotUnit {}

impl UnitDualQuaternion {
    /// The identity pose: no rotation, no translation.
    pub const IDENTITY: Self = Self(DualQuaternion::ONE);

    /// Wraps `h` without checking it; for values that are unit by
    /// construction (products of unit dual quaternions, the output of a
    /// normalisation). A wrong value gives wrong poses, never undefined
    /// behaviour.
    #[must_use]
    pub const fn new_unchecked(h: DualQuaternion) -> Self {
        Self(h)
    }

    /// Accepts `h` when `|‖P‖ − 1| ≤ tol` and `|P·D| ≤ tol`.
    ///
    /// # Errors
    /// [`NotUnit`] with both deviations otherwise (also for non-finite input).
    pub fn try_new(h: DualQuaternion, tol: f64) -> Result<Self, NotUnit> {
        let e = NotUnit {
            primary_norm_error: h.p.norm() - 1.0,
            orthogonality_error: h.p.dot(&h.d),
        };
        if e.primary_norm_error.abs() <= tol && e.orthogonality_error.abs() <= tol && h.is_finite()
        {
            Ok(Self(h))
        } else {
            Err(e)
        }
    }

    /// `h ‖h‖⁻¹`, or `None` when `P(h)` is zero or not finite.
    #[must_use]
    pub fn try_new_normalize(h: DualQuaternion) -> Option<Self> {
        h.try_normalize()
    }

    /// The pure rotation `r` (normalised here; a zero quaternion gives the
    /// identity).
    #[must_use]
    pub fn from_rotation(r: Quaternion) -> Self {
        Self(DualQuaternion::from(
            r.try_normalize().unwrap_or(Quaternion::ONE),
        ))
    }

    /// The pure translation `1 + ½ ε t`, `t` in metres.
    #[must_use]
    pub fn from_translation(t: [f64; 3]) -> Self {
        Self(DualQuaternion::new(
            Quaternion::ONE,
            Quaternion::pure([0.5 * t[0], 0.5 * t[1], 0.5 * t[2]]),
        ))
    }

    /// The pose with rotation `r` and translation `t`: `r + ½ ε t r`, i.e.
    /// translate by `t`, then rotate by `r` about the new origin.
    /// `r` is normalised here.
    #[must_use]
    pub fn from_rotation_translation(r: Quaternion, t: [f64; 3]) -> Self {
        let r = r.try_normalize().unwrap_or(Quaternion::ONE);
        Self(DualQuaternion::new(r, Quaternion::pure(t) * r * 0.5))
    }

    /// The dual quaternion, by value.
    #[must_use]
    pub const fn into_inner(self) -> DualQuaternion {
        self.0
    }

    /// The dual quaternion, by reference.
    #[must_use]
    pub const fn as_dual_quaternion(&self) -> &DualQuaternion {
        &self.0
    }

    /// The rotation `r = P(x)`.
    #[must_use]
    pub const fn rotation(&self) -> Quaternion {
        self.0.p
    }

    /// The translation quaternion `t = 2 D(x) P(x)*` (pure).
    #[must_use]
    pub fn translation_quaternion(&self) -> Quaternion {
        self.0.d * self.0.p.conjugate() * 2.0
    }

    /// The translation `[t_x, t_y, t_z]` in metres.
    #[must_use]
    pub fn translation(&self) -> [f64; 3] {
        // Only the imaginary part of 2 D P* is needed: 12 products, not 16.
        let (p, d) = (self.0.p, self.0.d);
        [
            2.0 * (-d.w * p.x + d.x * p.w - d.y * p.z + d.z * p.y),
            2.0 * (-d.w * p.y + d.x * p.z + d.y * p.w - d.z * p.x),
            2.0 * (-d.w * p.z - d.x * p.y + d.y * p.x + d.z * p.w),
        ]
    }

    /// The rotation angle `φ ∈ [0, 2π]` of `P(x)`.
    #[must_use]
    pub fn rotation_angle(&self) -> f64 {
        self.0.p.rotation_angle()
    }

    /// The unit rotation axis of `P(x)` (`k̂` for no rotation).
    #[must_use]
    pub fn rotation_axis(&self) -> [f64; 3] {
        self.0.p.rotation_axis()
    }

    /// The conjugate `x*`, which for a unit dual quaternion is its inverse
    /// (Fact 2.4).
    #[must_use]
    pub const fn conjugate(&self) -> Self {
        Self(self.0.conjugate())
    }

    /// The inverse pose, `x⁻¹ = x*`.
    #[must_use]
    pub const fn inverse(&self) -> Self {
        self.conjugate()
    }

    /// `log(x) = ½ φ n + ε ½ t` (Definition I.13): a pure dual quaternion.
    #[must_use]
    pub fn log(&self) -> DualQuaternion {
        let t = self.translation();
        DualQuaternion::new(
            self.0.p.log_unit(),
            Quaternion::pure([0.5 * t[0], 0.5 * t[1], 0.5 * t[2]]),
        )
    }

    /// `exp(g)` of a pure dual quaternion with `P(g)·D(g) = 0` (Definition
    /// I.14), the inverse of [`UnitDualQuaternion::log`]. The result is
    /// renormalised, so any `g` gives a valid pose.
    #[must_use]
    pub fn exp(g: &DualQuaternion) -> Self {
        let e = g.exp();
        e.try_normalize().unwrap_or(Self::IDENTITY)
    }

    /// `x^{e} = exp(e log x)` (Definition I.15), with the logarithm of
    /// Definition I.13 as DQ Robotics defines it.
    ///
    /// That logarithm keeps rotation and translation apart, so `x^{e}` has
    /// rotation `r^{e}` and translation `e·t`. It equals the `e`-fold product
    /// exactly when rotation and translation commute (a screw along the
    /// rotation axis: pure rotations, pure translations); for a general pose
    /// `x^{2} ≠ x x`. The constrained interpolation of thesis §3.2.3 only
    /// takes powers of rotations, where both agree.
    #[must_use]
    pub fn pow(&self, e: f64) -> Self {
        Self::exp(&(self.log() * e))
    }

    /// Removes rounding drift: the closest unit dual quaternion.
    #[must_use]
    pub fn renormalize(&self) -> Self {
        self.0.try_normalize().unwrap_or(*self)
    }

    /// Component-wise equality within `tol` (no double-cover folding).
    #[must_use]
    pub fn approx_eq(&self, other: &Self, tol: f64) -> bool {
        self.0.approx_eq(&other.0, tol)
    }

    /// Whether `self` and `other` are the same rigid motion within `tol`,
    /// component-wise: `x ≈ y` or `x ≈ −y` (both represent one pose).
    #[must_use]
    pub fn approx_eq_pose(&self, other: &Self, tol: f64) -> bool {
        self.0.approx_eq(&other.0, tol) || self.0.approx_eq(&(-other.0), tol)
    }

    /// The 4×4 homogeneous transformation matrix of this pose.
    #[must_use]
    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let r = self.0.p.to_rotation_matrix();
        let t = self.translation();
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m[(0, 3)] = t[0];
        m[(1, 3)] = t[1];
        m[(2, 3)] = t[2];
        m
    }

    /// Transforms a point: `R p + t`.
    #[must_use]
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let v = self.0.p.rotate(p);
        let t = self.translation();
        [v[0] + t[0], v[1] + t[1], v[2] + t[2]]
    }
}

impl Default for UnitDualQuaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Deref for UnitDualQuaternion {
    type Target = DualQuaternion;
    fn deref(&self) -> &DualQuaternion {
        &self.0
    }
}

impl From<UnitDualQuaternion> for DualQuaternion {
    fn from(x: UnitDualQuaternion) -> Self {
        x.0
    }
}

/// Composition of rigid motions stays a rigid motion.
impl Mul for UnitDualQuaternion {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self(self.0 * o.0)
    }
}

impl Mul<DualQuaternion> for UnitDualQuaternion {
    type Output = DualQuaternion;
    #[inline]
    fn mul(self, o: DualQuaternion) -> DualQuaternion {
        self.0 * o
    }
}

impl Mul<UnitDualQuaternion> for DualQuaternion {
    type Output = DualQuaternion;
    #[inline]
    fn mul(self, o: UnitDualQuaternion) -> DualQuaternion {
        self * o.0
    }
}

impl fmt::Display for UnitDualQuaternion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

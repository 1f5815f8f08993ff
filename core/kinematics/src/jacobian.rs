//! Forward kinematics and the analytical Jacobians.
//!
//! For joint `i` with unit axis `a` in its joint frame `x⁻ᵢ` (base included),
//! the derivative of the effector pose is `∂x/∂qᵢ = ½ wᵢ x`, where
//! `wᵢ = x⁻ᵢ a x⁻ᵢ*` is the joint axis as a Plücker line in the base frame:
//! `wᵢ = l + ε (p × l)` for a revolute joint (`l` its direction, `p` a point on
//! it) and `wᵢ = ε l` for a prismatic one. One forward pass gives the pose and
//! all `n` columns, with no allocation.

use nalgebra::{Dyn, Matrix4xX, OMatrix, U6, U8};
use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion, cross};

use crate::chain::{JointKind, SerialChain};
use crate::{Error, Result};

/// An 8×n matrix: the pose Jacobian `J` or the frame-invariant `N`.
pub type Matrix8xX = OMatrix<f64, U8, Dyn>;

/// A 6×n matrix: the twist Jacobian `W` whose column `i` is joint `i`'s
/// axis as a Plücker line `[l; m]` in the base's reference frame.
pub type Matrix6xX = OMatrix<f64, U6, Dyn>;

/// `x · M(q)` for a revolute joint: `M = cos(q/2) + sin(q/2) a`, no dual part.
#[inline(always)]
fn mul_rotation(x: UnitDualQuaternion, axis: [f64; 3], q: f64) -> UnitDualQuaternion {
    let (s, c) = (0.5 * q).sin_cos();
    let m = Quaternion::new(c, s * axis[0], s * axis[1], s * axis[2]);
    let h = x.into_inner();
    UnitDualQuaternion::new_unchecked(DualQuaternion::new(h.p * m, h.d * m))
}

/// `x · M(q)` for a prismatic joint: `M = 1 + ε ½ q a`.
#[inline(always)]
fn mul_translation(x: UnitDualQuaternion, axis: [f64; 3], q: f64) -> UnitDualQuaternion {
    let h = x.into_inner();
    let t = Quaternion::pure([0.5 * q * axis[0], 0.5 * q * axis[1], 0.5 * q * axis[2]]);
    UnitDualQuaternion::new_unchecked(DualQuaternion::new(h.p, h.d + h.p * t))
}

impl SerialChain {
    #[inline(always)]
    fn advance(&self, i: usize, x: UnitDualQuaternion, q: f64) -> UnitDualQuaternion {
        let j = &self.joints()[i];
        match j.kind {
            JointKind::Revolute => mul_rotation(x, j.axis, q),
            JointKind::Prismatic => mul_translation(x, j.axis, q),
        }
    }

    /// One forward pass: calls `f(i, l, m)` with joint `i`'s axis line
    /// `l + ε m` in the base frame (`l = 0` for a prismatic joint, whose `m`
    /// is its direction) and returns the effector pose.
    #[inline(always)]
    fn for_each_axis(
        &self,
        q: &[f64],
        mut f: impl FnMut(usize, [f64; 3], [f64; 3]),
    ) -> UnitDualQuaternion {
        let joints = self.joints();
        let mut x = UnitDualQuaternion::IDENTITY;
        for (i, &qi) in q.iter().enumerate() {
            let xm = self.joint_frame(i, x);
            let l = xm.rotation().rotate(joints[i].axis);
            match joints[i].kind {
                JointKind::Revolute => f(i, l, cross(xm.translation(), l)),
                JointKind::Prismatic => f(i, [0.0; 3], l),
            }
            x = self.advance(i, xm, qi);
        }
        x * self.tail()
    }

    /// The joint frame of joint `i` given the moved frame of joint `i−1`.
    #[inline(always)]
    fn joint_frame(&self, i: usize, prev: UnitDualQuaternion) -> UnitDualQuaternion {
        if i == 0 {
            self.fixed()[0]
        } else {
            prev * self.fixed()[i]
        }
    }

    /// The effector pose `x(q)` in the base's reference frame (the FKM).
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] when `q.len() ≠ n`.
    pub fn fkm(&self, q: &[f64]) -> Result<UnitDualQuaternion> {
        self.check_len(q)?;
        let mut x = UnitDualQuaternion::IDENTITY;
        for (i, &qi) in q.iter().enumerate() {
            x = self.advance(i, self.joint_frame(i, x), qi);
        }
        Ok(x * self.tail())
    }

    /// The pose of every link frame, base first excluded: entry `i` is the
    /// frame of link `i+1` (DH frame `i+1`, or the URDF child link of joint
    /// `i`), without the effector frame. The last entry times the effector
    /// frame is [`SerialChain::fkm`].
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] when `q.len() ≠ n`.
    pub fn link_frames(&self, q: &[f64]) -> Result<Vec<UnitDualQuaternion>> {
        self.check_len(q)?;
        let mut frames = Vec::with_capacity(q.len());
        let mut x = UnitDualQuaternion::IDENTITY;
        for (i, &qi) in q.iter().enumerate() {
            x = self.advance(i, self.joint_frame(i, x), qi);
            frames.push(x * self.joints()[i].after);
        }
        Ok(frames)
    }

    /// The pose of every joint frame (where joint `i`'s axis lives, before it
    /// moves), with the joint's axis direction and a point on it in the base's
    /// reference frame.
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] when `q.len() ≠ n`.
    pub fn joint_frames(&self, q: &[f64]) -> Result<Vec<UnitDualQuaternion>> {
        self.check_len(q)?;
        let mut frames = Vec::with_capacity(q.len());
        let mut x = UnitDualQuaternion::IDENTITY;
        for (i, &qi) in q.iter().enumerate() {
            let xm = self.joint_frame(i, x);
            frames.push(xm);
            x = self.advance(i, xm, qi);
        }
        Ok(frames)
    }

    /// The twist Jacobian `W` (6×n) into a caller-owned matrix, with the
    /// effector pose: column `i` is `[l; m]`, joint `i`'s axis line `l + ε m`
    /// in the base's reference frame (`m = p × l` for a revolute joint through
    /// `p`; `l = 0`, `m` = the direction for a prismatic one). The spatial
    /// twist `ξ = ω + ε v₀ = Σ wᵢ q̇ᵢ` gives `ẋ = ½ ξ x`, so the pose Jacobian
    /// is `J = ½ H⁻(x) S W` with `S` placing `[l; m]` in rows 1–3 and 5–7:
    /// `J` factors through the rank-≤6 matrix `W`, which controllers exploit.
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] when `q.len() ≠ n` or `w` does not have
    /// `n` columns.
    pub fn twist_jacobian_into(&self, q: &[f64], w: &mut Matrix6xX) -> Result<UnitDualQuaternion> {
        self.check_len(q)?;
        if w.ncols() != q.len() {
            return Err(Error::WrongJointCount {
                expected: q.len(),
                got: w.ncols(),
            });
        }
        Ok(self.for_each_axis(q, |i, l, m| {
            w.column_mut(i)
                .copy_from_slice(&[l[0], l[1], l[2], m[0], m[1], m[2]]);
        }))
    }

    /// The analytical pose Jacobian `J` (8×n), `vec8(ẋ) = J q̇`, with the pose.
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] when `q.len() ≠ n`.
    pub fn pose_jacobian(&self, q: &[f64]) -> Result<(UnitDualQuaternion, Matrix8xX)> {
        let mut jac = Matrix8xX::zeros(self.dof());
        let x = self.pose_jacobian_into(q, &mut jac)?;
        Ok((x, jac))
    }

    /// [`SerialChain::pose_jacobian`] into a caller-owned 8×n matrix (no
    /// allocation: the form for control loops). Returns the effector pose.
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] when `q.len() ≠ n` or `jac` does not have
    /// `n` columns.
    pub fn pose_jacobian_into(&self, q: &[f64], jac: &mut Matrix8xX) -> Result<UnitDualQuaternion> {
        self.check_len(q)?;
        if jac.ncols() != q.len() {
            return Err(Error::WrongJointCount {
                expected: q.len(),
                got: jac.ncols(),
            });
        }
        // First pass: the joint axes as lines, stored in the columns.
        let xe = self
            .for_each_axis(q, |i, l, m| {
                jac.column_mut(i)
                    .copy_from_slice(&[0.0, l[0], l[1], l[2], 0.0, m[0], m[1], m[2]]);
            })
            .into_inner();
        // Second pass: ∂x/∂qᵢ = ½ wᵢ x.
        for i in 0..q.len() {
            let mut col = jac.column_mut(i);
            let wl = Quaternion::new(0.0, 0.5 * col[1], 0.5 * col[2], 0.5 * col[3]);
            let wm = Quaternion::new(0.0, 0.5 * col[5], 0.5 * col[6], 0.5 * col[7]);
            let p = wl * xe.p;
            let d = wl * xe.d + wm * xe.p;
            col.copy_from_slice(&[p.w, p.x, p.y, p.z, d.w, d.x, d.y, d.z]);
        }
        Ok(UnitDualQuaternion::new_unchecked(xe))
    }
}

/// The rotation Jacobian `J_r` (4×n), `vec4(ṙ) = J_r q̇`: the four upper rows
/// of the pose Jacobian (thesis Eq. 2.17).
#[must_use]
pub fn rotation_jacobian(jac: &Matrix8xX) -> Matrix4xX<f64> {
    jac.fixed_rows::<4>(0).into_owned()
}

/// The translation Jacobian `J_t` (4×n), `vec4(ṫ) = J_t q̇` with
/// `t = 2 D(x) P(x)*` (thesis Eq. 2.16; DQ Robotics'
/// `J_t = 2 H⁻(P(x)*) J_D + 2 H⁺(D(x)) C4 J_P`). The first row is zero.
#[must_use]
pub fn translation_jacobian(jac: &Matrix8xX, x: &UnitDualQuaternion) -> Matrix4xX<f64> {
    let mut out = Matrix4xX::zeros(jac.ncols());
    translation_jacobian_into(jac, x, &mut out);
    out
}

/// [`translation_jacobian`] into a caller-owned 4×n matrix with as many
/// columns as `jac`. Extra or missing columns are left alone.
pub fn translation_jacobian_into(
    jac: &Matrix8xX,
    x: &UnitDualQuaternion,
    out: &mut Matrix4xX<f64>,
) {
    let pc = x.p.conjugate();
    let d = x.d;
    for (i, c) in jac.column_iter().enumerate().take(out.ncols()) {
        let dp = Quaternion::new(c[0], c[1], c[2], c[3]);
        let dd = Quaternion::new(c[4], c[5], c[6], c[7]);
        let t = (dd * pc + d * dp.conjugate()) * 2.0;
        out.column_mut(i).copy_from_slice(&t.to_array());
    }
}

/// The frame-invariant Jacobian `N = H⁻(x_d) C8 J` of thesis §2.2.3 (8×n):
/// `d/dt vec8(x* x_d) = N q̇`, so the error `e = 1 − x* x_d` moves as
/// `ė = −N q̇`.
#[must_use]
pub fn frame_invariant_jacobian(jac: &Matrix8xX, xd: &UnitDualQuaternion) -> Matrix8xX {
    let mut out = Matrix8xX::zeros(jac.ncols());
    frame_invariant_jacobian_into(jac, xd, &mut out);
    out
}

/// [`frame_invariant_jacobian`] into a caller-owned 8×n matrix. Column `i` is
/// `vec8(Jᵢ* x_d)`, since `H⁻(x_d) vec8(h) = vec8(h x_d)` and
/// `C8 vec8(h) = vec8(h*)`.
pub fn frame_invariant_jacobian_into(
    jac: &Matrix8xX,
    xd: &UnitDualQuaternion,
    out: &mut Matrix8xX,
) {
    let xd = xd.into_inner();
    for (i, c) in jac.column_iter().enumerate().take(out.ncols()) {
        let h = DualQuaternion::from_array([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]);
        let v = h.conjugate() * xd;
        out.column_mut(i).copy_from_slice(&v.to_array());
    }
}

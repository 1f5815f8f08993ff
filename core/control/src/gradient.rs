//! The analytic gradient of a singularity measure of the pose Jacobian.
//!
//! The pose Jacobian factors as `J = C(x) W(θ)` (see [`crate::decomposition`]):
//! `W`'s columns are the joint axes `ξᵢ` as spatial twists (Plücker lines),
//! `C = ½ H⁻(x) S`. A simple singular value has the derivative
//! `∂σₖ/∂θⱼ = uₖᵀ (∂J/∂θⱼ) vₖ` (`uₖ`, `vₖ` its left and right singular
//! vectors), and both factors have closed-form derivatives:
//!
//! - `∂x/∂θⱼ = ½ ξⱼ x`, so `∂C/∂θⱼ · a = ¼ vec8((S a) ξⱼ x)` for a 6-vector
//!   `a` (`H⁻(h) vec8(g) = vec8(g h)`, linear in `h`);
//! - the axis `ξᵢ` moves with the joints before it and not with the others:
//!   `∂ξᵢ/∂θⱼ = ξⱼ × ξᵢ` (the Lie bracket of spatial twists, `[lⱼ × lᵢ;
//!   lⱼ × mᵢ + mⱼ × lᵢ]`) for `j < i`, zero for `j ≥ i`. So
//!   `(∂W/∂θⱼ) v = ξⱼ × Σ_{i>j} vᵢ ξᵢ`, a suffix sum.
//!
//! With one decomposition (the one the controller makes anyway) the whole
//! gradient of `σₖ` costs `O(n)` dual quaternion products, against the
//! `n + 1` Jacobians and decompositions of forward differences (Eq. 2.32).
//! Where a needed singular value is zero (a singularity) its right vector
//! is undefined; the callers then fall back to the numeric gradient.

use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion};
use trocar_kinematics::Matrix6xX;

use crate::decomposition::PoseTask;

/// A 6-vector `[l; m]` as the pure dual quaternion `l + ε m`.
fn twist(v: &[f64]) -> DualQuaternion {
    DualQuaternion::new(
        Quaternion::new(0.0, v[0], v[1], v[2]),
        Quaternion::new(0.0, v[3], v[4], v[5]),
    )
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The Lie bracket `a × b` of two spatial twists `[l; m]`.
fn bracket(a: &[f64], b: &[f64; 6]) -> [f64; 6] {
    let (la, ma) = ([a[0], a[1], a[2]], [a[3], a[4], a[5]]);
    let (lb, mb) = ([b[0], b[1], b[2]], [b[3], b[4], b[5]]);
    let l = cross(la, lb);
    let m1 = cross(la, mb);
    let m2 = cross(ma, lb);
    [
        l[0],
        l[1],
        l[2],
        m1[0] + m2[0],
        m1[1] + m2[1],
        m1[2] + m2[2],
    ]
}

/// `∂σₖ/∂θ` into `out` (n entries) for the `k`-th singular value of the
/// pose Jacobian `C(x) W` decomposed in `task`; `right` is n entries of
/// scratch. Returns `σₖ`, or `None` when it is zero (no gradient).
pub(crate) fn singular_value_gradient(
    task: &PoseTask,
    x: &UnitDualQuaternion,
    w: &Matrix6xX,
    k: usize,
    right: &mut [f64],
    out: &mut [f64],
) -> Option<f64> {
    let (sigma, u) = task.singular_triple(w, k, right)?;
    let x = *x.as_dual_quaternion();
    // a = W v (the twist the right vector makes), as a dual quaternion.
    let mut a = [0.0; 6];
    for (i, vi) in right.iter().enumerate() {
        for (r, ar) in a.iter_mut().enumerate() {
            *ar += w[(r, i)] * vi;
        }
    }
    let sa = twist(&a);
    // The suffix sum Σ_{i>j} vᵢ ξᵢ, from the last joint back.
    let mut suffix = [0.0; 6];
    for j in (0..right.len()).rev() {
        let col = w.column(j);
        let xi = [col[0], col[1], col[2], col[3], col[4], col[5]];
        let moved = twist(&bracket(&xi, &suffix));
        let d = (sa * twist(&xi) * 0.25 + moved * 0.5) * x;
        out[j] = u.dot(&d.vec8());
        for (s, c) in suffix.iter_mut().zip(xi) {
            *s += right[j] * c;
        }
    }
    Some(sigma)
}

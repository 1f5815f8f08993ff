//! Singular value decompositions of task Jacobians, without allocation.
//!
//! Pose tasks (`J`, `N`) have the form `A = C W`: `C` is 8×6 of full column
//! rank (`½ H⁻(x) S`, or `H⁻(x_d) C8 ½ H⁻(x) S` for `N`) and `W` is the 6×n
//! twist Jacobian. With `Cᵀ C = L Lᵀ` (Cholesky) and
//! `Lᵀ W Wᵀ L = V Λ Vᵀ` (a 6×6 symmetric eigenproblem), the non-zero
//! singular values of `A` are `√Λ` and every spectral inverse is
//! `A^inv = Wᵀ L V diag(f) Vᵀ L⁻¹ Cᵀ`, exactly (the two remaining output
//! directions of `A` are annihilated by `Aᵀ`). This is the exact
//! Moore–Penrose inverse at a fraction of an 8×n SVD's cost, and it is
//! checked against nalgebra's SVD in the tests.
//!
//! Four-row tasks (translation, rotation Jacobians) use the 4×4 eigenproblem
//! of `A Aᵀ` directly.

use nalgebra::{Matrix4, Matrix6, SMatrix, SymmetricEigen, Vector4, Vector6};
use trocar_kinematics::{Matrix6xX, Matrix8xX};

use crate::inverse::{Inverse, Spectrum};

/// An 8×6 matrix, the `C` factor of a pose task `A = C W`.
pub type Matrix8x6 = SMatrix<f64, 8, 6>;
/// An 8-vector.
pub type Vector8 = SMatrix<f64, 8, 1>;

/// Sorts eigenpairs by eigenvalue, largest first (insertion sort: tiny sizes).
fn sorted_order<const D: usize>(values: &[f64; D]) -> [usize; D] {
    let mut idx: [usize; D] = std::array::from_fn(|i| i);
    for i in 1..D {
        let mut j = i;
        while j > 0 && values[idx[j - 1]] < values[idx[j]] {
            idx.swap(j - 1, j);
            j -= 1;
        }
    }
    idx
}

/// Eigenvalues and eigenvectors of the symmetric 6×6 `m` by cyclic Jacobi
/// rotations, started from the orthonormal basis in `v` (re-orthonormalised
/// here) and left there on return. Control loops call this with the basis of
/// the previous step: the rotated matrix is then nearly diagonal and one or
/// two sweeps reach machine precision, against ~6 from the identity. Jacobi
/// also resolves small eigenvalues to high relative accuracy.
fn jacobi6(m: &Matrix6<f64>, v: &mut Matrix6<f64>) -> [f64; 6] {
    orthonormalize(v);
    let mut a = v.tr_mul(&(m * *v));
    let scale: f64 = (0..6)
        .map(|i| a[(i, i)] * a[(i, i)])
        .sum::<f64>()
        .max(f64::MIN_POSITIVE);
    for _sweep in 0..30 {
        let mut off = 0.0;
        for p in 0..5 {
            for q in p + 1..6 {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off <= 1e-32 * scale {
            break;
        }
        for p in 0..5 {
            for q in p + 1..6 {
                let apq = a[(p, q)];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..6 {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..6 {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
                for k in 0..6 {
                    let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                    v[(k, p)] = c * vkp - s * vkq;
                    v[(k, q)] = s * vkp + c * vkq;
                }
            }
        }
    }
    std::array::from_fn(|i| a[(i, i)])
}

/// Modified Gram–Schmidt on the columns of `v`; a degenerate basis is
/// replaced by the identity.
fn orthonormalize(v: &mut Matrix6<f64>) {
    for j in 0..6 {
        for k in 0..j {
            let d = v.column(j).dot(&v.column(k));
            let ck = v.column(k).into_owned();
            v.column_mut(j).axpy(-d, &ck, 1.0);
        }
        let n = v.column(j).norm();
        if !(n > 1e-6 && n.is_finite()) {
            *v = Matrix6::identity();
            return;
        }
        v.column_mut(j).unscale_mut(n);
    }
}

/// The spectral decomposition of a pose task `A = C W` (8×n).
#[derive(Debug, Clone)]
pub struct PoseTask {
    c: Matrix8x6,
    l: Matrix6<f64>,
    v: Matrix6<f64>,
    sigma: [f64; 6],
    weights: [f64; 6],
    spectrum: Spectrum,
}

impl PoseTask {
    /// Decomposes `A = C W` and applies the filter of `inverse`.
    /// Returns `None` when `C` is not of full column rank (it always is for
    /// a unit pose) or holds non-finite numbers.
    #[must_use]
    pub fn new(c: &Matrix8x6, w: &Matrix6xX, inverse: &dyn Inverse) -> Option<Self> {
        Self::new_warm(c, w, inverse, &mut Matrix6::identity())
    }

    /// [`PoseTask::new`], starting the eigensolver from the eigenvectors
    /// `warm` of a nearby task (e.g. the previous control step) and leaving
    /// this task's eigenvectors there. Any orthonormal `warm` gives the same
    /// result to rounding; a close one is faster.
    #[must_use]
    pub fn new_warm(
        c: &Matrix8x6,
        w: &Matrix6xX,
        inverse: &dyn Inverse,
        warm: &mut Matrix6<f64>,
    ) -> Option<Self> {
        let mut gw = Matrix6::zeros();
        for col in w.column_iter() {
            gw.ger(1.0, &col, &col, 1.0);
        }
        let gc = c.tr_mul(c);
        let l = gc.cholesky()?.unpack();
        let m = l.tr_mul(&(gw * l));
        if !m.iter().all(|v| v.is_finite()) {
            return None;
        }
        let values = jacobi6(&m, warm);
        let order = sorted_order(&values);
        let mut v = Matrix6::zeros();
        let mut sigma = [0.0; 6];
        for (k, &i) in order.iter().enumerate() {
            v.set_column(k, &warm.column(i));
            sigma[k] = values[i].max(0.0).sqrt();
        }
        *warm = v;
        let spectrum = Spectrum {
            sigma_max: sigma[0],
            sigma_min: sigma[5],
            rank: 6,
        };
        let weights = std::array::from_fn(|k| inverse.weight(sigma[k], k, &spectrum));
        Some(Self {
            c: *c,
            l,
            v,
            sigma,
            weights,
            spectrum,
        })
    }

    /// The six non-zero singular values of `A`, largest first.
    #[must_use]
    pub fn singular_values(&self) -> [f64; 6] {
        self.sigma
    }

    /// `σ₁`, `σ₆` and the rank 6.
    #[must_use]
    pub fn spectrum(&self) -> Spectrum {
        self.spectrum
    }

    /// `out = A^inv b` (`out` has `n` entries, `w` is the `W` given to `new`).
    pub fn solve(&self, w: &Matrix6xX, b: &Vector8, out: &mut [f64]) {
        let y = self.c.tr_mul(b);
        // z = L⁻¹ y (forward substitution; L is lower triangular).
        let z = self
            .l
            .solve_lower_triangular(&y)
            .unwrap_or_else(Vector6::zeros);
        let mut s = self.v.tr_mul(&z);
        for k in 0..6 {
            s[k] *= self.weights[k];
        }
        let u = self.l * (self.v * s);
        for (i, o) in out.iter_mut().enumerate() {
            *o = w.column(i).dot(&u);
        }
    }

    /// `A v` for an n-vector `v`.
    #[must_use]
    pub fn apply(&self, w: &Matrix6xX, v: &[f64]) -> Vector8 {
        let mut t = Vector6::zeros();
        for (i, vi) in v.iter().enumerate() {
            t += w.column(i) * *vi;
        }
        self.c * t
    }

    /// The `k`-th singular triple of `A` (largest first): `σ_k`, the left
    /// singular vector `u_k = C L⁻ᵀ v_k` (unit, 8 entries) and the right one
    /// `Wᵀ L v_k / σ_k` into `right` (n entries). `None` when `σ_k` is too
    /// small for the right vector to be defined to working precision.
    #[must_use]
    pub fn singular_triple(
        &self,
        w: &Matrix6xX,
        k: usize,
        right: &mut [f64],
    ) -> Option<(f64, Vector8)> {
        let sigma = *self.sigma.get(k)?;
        let floor = 1e-12 * self.sigma[0].max(f64::MIN_POSITIVE);
        if sigma.is_nan() || sigma <= floor {
            return None;
        }
        let vk = self.v.column(k).into_owned();
        let y = self.l.tr_solve_lower_triangular(&vk)?;
        let u = self.c * y;
        let lv = self.l * vk;
        for (i, o) in right.iter_mut().enumerate() {
            *o = w.column(i).dot(&lv) / sigma;
        }
        Some((sigma, u))
    }
}

/// The spectral decomposition of a task with at most 4 rows (translation
/// or rotation Jacobians).
#[derive(Debug, Clone)]
pub struct SmallTask {
    u: Matrix4<f64>,
    sigma: [f64; 4],
    weights: [f64; 4],
    spectrum: Spectrum,
}

impl SmallTask {
    /// Decomposes the 4×n `a`, whose structural rank is `rank` (3 for the
    /// translation and rotation Jacobians), and applies the filter.
    #[must_use]
    pub fn new(a: &nalgebra::Matrix4xX<f64>, rank: usize, inverse: &dyn Inverse) -> Option<Self> {
        let mut g = Matrix4::zeros();
        for col in a.column_iter() {
            g.ger(1.0, &col, &col, 1.0);
        }
        if !g.iter().all(|v| v.is_finite()) {
            return None;
        }
        let eig = SymmetricEigen::new(g);
        let values: [f64; 4] = std::array::from_fn(|i| eig.eigenvalues[i]);
        let order = sorted_order(&values);
        let mut u = Matrix4::zeros();
        let mut sigma = [0.0; 4];
        for (k, &i) in order.iter().enumerate() {
            u.set_column(k, &eig.eigenvectors.column(i));
            sigma[k] = values[i].max(0.0).sqrt();
        }
        let rank = rank.clamp(1, 4);
        let spectrum = Spectrum {
            sigma_max: sigma[0],
            sigma_min: sigma[rank - 1],
            rank,
        };
        let weights = std::array::from_fn(|k| {
            if k < rank {
                inverse.weight(sigma[k], k, &spectrum)
            } else {
                0.0
            }
        });
        Some(Self {
            u,
            sigma,
            weights,
            spectrum,
        })
    }

    /// The singular values, largest first.
    #[must_use]
    pub fn singular_values(&self) -> [f64; 4] {
        self.sigma
    }

    /// `σ₁`, `σ_r` and `r`.
    #[must_use]
    pub fn spectrum(&self) -> Spectrum {
        self.spectrum
    }

    /// `out = A^inv b`.
    pub fn solve(&self, a: &nalgebra::Matrix4xX<f64>, b: &Vector4<f64>, out: &mut [f64]) {
        let mut s = self.u.tr_mul(b);
        for k in 0..4 {
            s[k] *= self.weights[k];
        }
        let y = self.u * s;
        for (i, o) in out.iter_mut().enumerate() {
            *o = a.column(i).dot(&y);
        }
    }
}

/// `C` of the pose Jacobian, `J = ½ H⁻(x) S W`: columns 1–3 and 5–7 of
/// `½ H⁻(x)`.
#[must_use]
pub fn pose_factor(x: &trocar_dq::UnitDualQuaternion) -> Matrix8x6 {
    let h = x.haminus8();
    let mut c = Matrix8x6::zeros();
    for (k, col) in [1usize, 2, 3, 5, 6, 7].into_iter().enumerate() {
        c.set_column(k, &(h.column(col) * 0.5));
    }
    c
}

/// `C` of the frame-invariant Jacobian, `N = H⁻(x_d) C8 J`.
#[must_use]
pub fn invariant_factor(
    x: &trocar_dq::UnitDualQuaternion,
    xd: &trocar_dq::UnitDualQuaternion,
) -> Matrix8x6 {
    let mut hc = xd.haminus8();
    // H⁻(x_d) C8: flip the sign of columns 1–3 and 5–7.
    for col in [1usize, 2, 3, 5, 6, 7] {
        hc.column_mut(col).neg_mut();
    }
    hc * pose_factor(x)
}

/// `J = C W` as an 8×n matrix (for reports and tests).
pub fn assemble(c: &Matrix8x6, w: &Matrix6xX, out: &mut Matrix8xX) {
    out.gemm(1.0, c, w, 0.0);
}

//! Manipulability measures of thesis §2.4.1.

use nalgebra::{DMatrix, SVD};

use crate::Matrix8xX;

/// How far a configuration is from a singularity, from the singular values
/// of the pose Jacobian `J` (8×n, rank ≤ 6).
#[derive(Debug, Clone, PartialEq)]
pub struct Manipulability {
    /// All `min(8, n)` singular values, largest first.
    pub singular_values: Vec<f64>,
    /// `r = min(6, n)`: how many singular values the measures use.
    pub rank_used: usize,
    /// `w_dq = σ1 σ2 … σr` (with `r = 6` for a 6+ DOF arm).
    pub w_dq: f64,
    /// `κ = σ1 / σr` (infinite at a singularity).
    pub kappa: f64,
    /// `1/κ = σr / σ1`, in [0, 1]: 0 at a singularity, 1 when isotropic.
    pub inv_kappa: f64,
    /// `σr`, the smallest singular value that counts.
    pub sigma_min: f64,
}

impl Manipulability {
    /// The measures of the Jacobian `jac`.
    #[must_use]
    pub fn of(jac: &Matrix8xX) -> Self {
        let n = jac.ncols();
        let m = DMatrix::from_column_slice(8, n, jac.as_slice());
        let svd = SVD::new(m, false, false);
        let mut s: Vec<f64> = svd.singular_values.iter().copied().collect();
        s.sort_by(|a, b| b.total_cmp(a));
        Self::from_singular_values(s)
    }

    /// The measures from singular values sorted largest first.
    #[must_use]
    pub fn from_singular_values(singular_values: Vec<f64>) -> Self {
        let r = singular_values.len().min(6);
        let (first, last) = match (
            singular_values.first(),
            singular_values.get(r.wrapping_sub(1)),
        ) {
            (Some(f), Some(l)) => (*f, *l),
            _ => (0.0, 0.0),
        };
        let w_dq = singular_values.iter().take(r).product();
        let inv_kappa = if first > 0.0 { last / first } else { 0.0 };
        let kappa = if last > 0.0 {
            first / last
        } else {
            f64::INFINITY
        };
        Self {
            singular_values,
            rank_used: r,
            w_dq,
            kappa,
            inv_kappa,
            sigma_min: last,
        }
    }
}

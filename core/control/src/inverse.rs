//! Singularity-robust inverses of thesis §2.3, as spectral filters.
//!
//! Every inverse here has the form `A^inv = Aᵀ U diag(fᵢ) Uᵀ`, where
//! `A Aᵀ = U diag(σᵢ²) Uᵀ`: it acts on each output singular direction `uᵢ`
//! by a weight `fᵢ` that depends on `σᵢ`. Moore–Penrose (2.22) takes
//! `fᵢ = 1/σᵢ²` (0 for a zero σ); damped least squares (2.23)
//! `fᵢ = 1/(σᵢ² + α²)`; the numerically filtered inverse (2.24)–(2.25)
//! `fᵢ = 1/(σᵢ² + β² + α² [i = r])` with `α²` growing as `σ_r` falls below a
//! threshold. A controller computes the decomposition once and takes any
//! inverse through the [`Inverse`] trait.

use crate::Result;
use crate::error::{non_negative, positive};

/// The singular values a filter sees, largest first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spectrum {
    /// `σ₁`, the largest singular value.
    pub sigma_max: f64,
    /// `σ_r`, the smallest singular value that the task's structure allows
    /// to be non-zero (`r = 6` for pose tasks, 3 for translation or rotation).
    pub sigma_min: f64,
    /// `r`, counted from 1.
    pub rank: usize,
}

impl Spectrum {
    /// `κ = σ₁/σ_r` (infinite at a singularity).
    #[must_use]
    pub fn kappa(&self) -> f64 {
        if self.sigma_min > 0.0 {
            self.sigma_max / self.sigma_min
        } else {
            f64::INFINITY
        }
    }
}

/// A matrix inverse given as a filter on the singular values.
pub trait Inverse: std::fmt::Debug + Send + Sync {
    /// A short name for reports.
    fn name(&self) -> &'static str;

    /// The weight `fᵢ` of singular direction `i` (0-based, largest first)
    /// with singular value `sigma`.
    fn weight(&self, sigma: f64, i: usize, spectrum: &Spectrum) -> f64;

    /// Whether this inverse departs from Moore–Penrose at this spectrum.
    fn damping_active(&self, spectrum: &Spectrum) -> bool;
}

/// Singular values below `RANK_TOLERANCE · σ₁` count as zero in the
/// Moore–Penrose inverse. Eigenvalues of `A Aᵀ` carry absolute errors of
/// about `ε σ₁²`, so smaller singular values cannot be told from zero.
pub const RANK_TOLERANCE: f64 = 1e-7;

/// The Moore–Penrose inverse `A†` (Definition 2.6, Eq. 2.22): exact
/// least-squares, minimum-norm, and unbounded near singularities.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MoorePenrose;

impl Inverse for MoorePenrose {
    fn name(&self) -> &'static str {
        "Moore–Penrose"
    }

    fn weight(&self, sigma: f64, _i: usize, spectrum: &Spectrum) -> f64 {
        if sigma > RANK_TOLERANCE * spectrum.sigma_max {
            1.0 / (sigma * sigma)
        } else {
            0.0
        }
    }

    fn damping_active(&self, _spectrum: &Spectrum) -> bool {
        false
    }
}

/// The damped least-squares inverse `A⁺ = Aᵀ (A Aᵀ + α² I)⁻¹`
/// (Definition 2.7, Eq. 2.23): bounded, `‖A⁺‖ ≤ 1/(2α)`, never exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damped {
    alpha2: f64,
}

impl Damped {
    /// With damping `α² > 0` (the thesis prints `λ² = 0.1` in §2.5).
    ///
    /// # Errors
    /// [`crate::Error::InvalidParameter`] unless `α²` is finite and `> 0`.
    pub fn new(alpha2: f64) -> Result<Self> {
        Ok(Self {
            alpha2: positive("damping α²", alpha2)?,
        })
    }

    /// `α²`.
    #[must_use]
    pub fn alpha2(&self) -> f64 {
        self.alpha2
    }
}

impl Inverse for Damped {
    fn name(&self) -> &'static str {
        "damped least squares"
    }

    fn weight(&self, sigma: f64, _i: usize, _spectrum: &Spectrum) -> f64 {
        1.0 / (sigma * sigma + self.alpha2)
    }

    fn damping_active(&self, _spectrum: &Spectrum) -> bool {
        true
    }
}

/// The numerically filtered damped inverse of Maciejewski and Chiaverini
/// (Eqs. 2.24–2.25): `Aᵀ (A Aᵀ + β² I + α² u_r u_rᵀ)⁻¹` with
/// `α² = (1 − (σ_r/λ)²) α²_max` when `σ_r < λ`, else 0. It damps only the
/// direction that is becoming singular, plus a small isotropic `β²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    alpha_max2: f64,
    beta2: f64,
    threshold: f64,
}

impl Filtered {
    /// With the largest damping `α²_max > 0`, isotropic damping `β² ≥ 0`
    /// and the threshold `λ > 0` on `σ_r` (§2.5 prints `λ² = 0.1`,
    /// `β² = 0.01`, `μ = 0.1`; read here as `α²_max`, `β²`, `λ`).
    ///
    /// # Errors
    /// [`crate::Error::InvalidParameter`] for a value out of its range.
    pub fn new(alpha_max2: f64, beta2: f64, threshold: f64) -> Result<Self> {
        Ok(Self {
            alpha_max2: positive("largest damping α²_max", alpha_max2)?,
            beta2: non_negative("isotropic damping β²", beta2)?,
            threshold: positive("singular value threshold λ", threshold)?,
        })
    }

    /// `α²` at the given `σ_r` (Eq. 2.24).
    #[must_use]
    pub fn alpha2(&self, sigma_min: f64) -> f64 {
        if sigma_min >= self.threshold {
            0.0
        } else {
            let r = sigma_min / self.threshold;
            (1.0 - r * r) * self.alpha_max2
        }
    }
}

impl Inverse for Filtered {
    fn name(&self) -> &'static str {
        "numerically filtered"
    }

    fn weight(&self, sigma: f64, i: usize, spectrum: &Spectrum) -> f64 {
        let mut d = sigma * sigma + self.beta2;
        if i + 1 == spectrum.rank {
            d += self.alpha2(spectrum.sigma_min);
        }
        if d > 0.0 { 1.0 / d } else { 0.0 }
    }

    fn damping_active(&self, spectrum: &Spectrum) -> bool {
        self.beta2 > 0.0 || spectrum.sigma_min < self.threshold
    }
}

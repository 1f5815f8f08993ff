//! Singularity evasion in the nullspace of the pose task (Eqs. 2.28, 2.29,
//! 2.32 and 3.3).

use nalgebra::Matrix6;
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{Matrix6xX, SerialChain};

use crate::controller::{Controller, StepReport, begin};
use crate::decomposition::{PoseTask, Vector8, invariant_factor, pose_factor};
use crate::error::{non_negative, positive};
use crate::inverse::{Inverse, MoorePenrose, Spectrum};
use crate::laws::{invariant_error, nearest_cover, report};
use crate::{Error, Result};

/// The singularity measure `s(θ)` of the pose Jacobian `J`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// `κ(J) = σ₁/σ₆ ≥ 1`, infinite at a singularity.
    Kappa,
    /// `1/κ(J) ∈ [0, 1]`, continuous through singularities (footnote 4 of
    /// §2.4.1 prefers it).
    InverseKappa,
    /// `σ₆`, the smallest singular value (the distance to the nearest
    /// singular Jacobian).
    SigmaMin,
    /// Yoshikawa's manipulability `σ₁ σ₂ ⋯ σ₆ = √det(J Jᵀ)` over the six
    /// non-zero singular values.
    Manipulability,
}

/// How [`NullspaceController`] takes the gradient of its measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Gradient {
    /// In closed form from the one decomposition of the step
    /// ([`singularity_gradient_analytic`]); the numeric one where a
    /// singular value it needs is zero.
    #[default]
    Analytic,
    /// Forward differences at the encoder resolution, `n + 1`
    /// decompositions (Eq. 2.32, [`singularity_gradient`]): the reference.
    Numeric,
}

impl Measure {
    fn of(self, task: &PoseTask) -> f64 {
        let s = task.spectrum();
        match self {
            Self::Kappa => s.kappa(),
            Self::InverseKappa => {
                if s.sigma_max > 0.0 {
                    s.sigma_min / s.sigma_max
                } else {
                    0.0
                }
            }
            Self::SigmaMin => s.sigma_min,
            Self::Manipulability => task.singular_values().iter().product(),
        }
    }
}

/// `s(θ)` for the pose Jacobian at `q`; `w` is a 6×n scratch matrix.
///
/// # Errors
/// [`Error::Kinematics`] for a `q` or `w` of the wrong size.
pub fn singularity_measure(
    chain: &SerialChain,
    q: &[f64],
    measure: Measure,
    w: &mut Matrix6xX,
) -> Result<f64> {
    measure_warm(chain, q, measure, w, &mut Matrix6::identity())
}

fn measure_warm(
    chain: &SerialChain,
    q: &[f64],
    measure: Measure,
    w: &mut Matrix6xX,
    warm: &mut Matrix6<f64>,
) -> Result<f64> {
    let (_, task) = decompose(chain, q, w, warm)?;
    Ok(measure.of(&task))
}

/// The pose Jacobian's decomposition at `q` (`W` into `w`), and the pose.
fn decompose(
    chain: &SerialChain,
    q: &[f64],
    w: &mut Matrix6xX,
    warm: &mut Matrix6<f64>,
) -> Result<(UnitDualQuaternion, PoseTask)> {
    let x = chain.twist_jacobian_into(q, w)?;
    let task = PoseTask::new_warm(&pose_factor(&x), w, &MoorePenrose, warm).ok_or_else(|| {
        Error::InvalidTarget {
            reason: "non-finite Jacobian".into(),
        }
    })?;
    Ok((x, task))
}

/// The gradient of `s(θ)` in closed form (the module `gradient` derives it: one
/// decomposition, then `O(n)` dual quaternion products per singular value
/// the measure needs). Returns `s(θ)`; `grad` receives the gradient;
/// `scratch_a`, `scratch_b` (n entries) and `w` (6×n) are scratch space.
/// Where a singular value the measure needs is zero (at a singularity,
/// where `κ` is infinite and the others are not differentiable) it falls
/// back to [`singularity_gradient`].
///
/// # Errors
/// [`Error::Kinematics`] for buffers of the wrong size.
pub fn singularity_gradient_analytic(
    chain: &SerialChain,
    q: &[f64],
    measure: Measure,
    grad: &mut [f64],
    scratch_a: &mut [f64],
    scratch_b: &mut [f64],
    w: &mut Matrix6xX,
) -> Result<f64> {
    let mut warm = Matrix6::identity();
    match analytic_warm(chain, q, measure, grad, scratch_a, scratch_b, w, &mut warm)? {
        Some(s) => Ok(s),
        None => gradient_warm(chain, q, measure, grad, scratch_a, w, &mut warm),
    }
}

/// The closed-form gradient, `None` where a needed singular value is zero.
#[allow(clippy::too_many_arguments, reason = "scratch buffers, no allocation")]
fn analytic_warm(
    chain: &SerialChain,
    q: &[f64],
    measure: Measure,
    grad: &mut [f64],
    a: &mut [f64],
    b: &mut [f64],
    w: &mut Matrix6xX,
    warm: &mut Matrix6<f64>,
) -> Result<Option<f64>> {
    use crate::gradient::singular_value_gradient as dsigma;
    let (x, task) = decompose(chain, q, w, warm)?;
    let s = measure.of(&task);
    match measure {
        Measure::SigmaMin => {
            if dsigma(&task, &x, w, 5, a, grad).is_none() {
                return Ok(None);
            }
        }
        Measure::Kappa | Measure::InverseKappa => {
            let (Some(s1), Some(s6)) = (
                dsigma(&task, &x, w, 0, a, grad),
                dsigma(&task, &x, w, 5, a, b),
            ) else {
                return Ok(None);
            };
            // grad holds ∂σ₁, b holds ∂σ₆.
            let (num, den) = if measure == Measure::Kappa {
                (s1, s6)
            } else {
                (s6, s1)
            };
            for (g, d6) in grad.iter_mut().zip(b.iter()) {
                let (dn, dd) = if measure == Measure::Kappa {
                    (*g, *d6)
                } else {
                    (*d6, *g)
                };
                *g = (dn * den - num * dd) / (den * den);
            }
        }
        Measure::Manipulability => {
            // ∂Π σ = Π σ · Σ ∂σₖ / σₖ.
            grad.fill(0.0);
            for k in 0..6 {
                let Some(sk) = dsigma(&task, &x, w, k, a, b) else {
                    return Ok(None);
                };
                for (g, d) in grad.iter_mut().zip(b.iter()) {
                    *g += s * d / sk;
                }
            }
        }
    }
    Ok(Some(s))
}

/// The numerical gradient of `s(θ)` by forward differences (Eq. 2.32),
/// `∂s/∂θᵢ ≈ (s(θ + δᵢ eᵢ) − s(θ))/δᵢ`, with `δᵢ` the encoder resolution
/// `λᵢ` of joint `i` (the thesis requires `δᵢ ≤ λᵢ`): `n + 1` evaluations.
/// Returns `s(θ)`; `grad` receives the gradient, `scratch_q` (n entries) and
/// `w` (6×n) are scratch space.
///
/// # Errors
/// [`Error::Kinematics`] for buffers of the wrong size.
pub fn singularity_gradient(
    chain: &SerialChain,
    q: &[f64],
    measure: Measure,
    grad: &mut [f64],
    scratch_q: &mut [f64],
    w: &mut Matrix6xX,
) -> Result<f64> {
    gradient_warm(
        chain,
        q,
        measure,
        grad,
        scratch_q,
        w,
        &mut Matrix6::identity(),
    )
}

/// [`singularity_gradient`] with the eigensolver warm-started from `warm`
/// (the eigenvectors at a nearby configuration; updated to those at `q`):
/// the `n` perturbed evaluations all start from the basis at `q`.
fn gradient_warm(
    chain: &SerialChain,
    q: &[f64],
    measure: Measure,
    grad: &mut [f64],
    scratch_q: &mut [f64],
    w: &mut Matrix6xX,
    warm: &mut Matrix6<f64>,
) -> Result<f64> {
    let s0 = measure_warm(chain, q, measure, w, warm)?;
    scratch_q.copy_from_slice(q);
    for (i, g) in grad.iter_mut().enumerate() {
        let delta = chain.joints()[i].resolution;
        scratch_q[i] = q[i] + delta;
        let mut basis = *warm;
        let s = measure_warm(chain, scratch_q, measure, w, &mut basis)?;
        scratch_q[i] = q[i];
        *g = (s - s0) / delta;
    }
    Ok(s0)
}

/// Parameters of the secondary objective of (3.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evasion {
    /// Which measure `s(θ)` to drive.
    pub measure: Measure,
    /// How its gradient is taken.
    pub gradient: Gradient,
    /// Its desired value `s_d` (§3.5 uses 1: an isotropic Jacobian).
    pub desired: f64,
    /// The gain `K_s ≥ 0` (0 switches the objective off).
    pub gain: f64,
}

/// Frame-invariant pose control with singularity evasion in its nullspace
/// (Eq. 3.3, the form of 2.29):
/// `θ̇ = K N^inv vec8(1 − x* x_d) + (I − N^inv N) K_s J_s^inv (s_d − s(θ))`,
/// with `J_s = ∇s` from [`singularity_gradient_analytic`] (or, with
/// [`Gradient::Numeric`], [`singularity_gradient`]). The printed (3.3) writes
/// `(s(θ) − s_d)`, which with a positive gain drives `s = 1/κ` *away* from
/// `s_d = 1`, toward the singularity; the sign here drives `s` toward `s_d`.
/// `J_s^inv` of the 1×n row `g` is the `secondary` inverse applied to it
/// (`g/‖g‖²` for Moore–Penrose, `g/(‖g‖² + α²)` damped).
#[derive(Debug)]
pub struct NullspaceController {
    chain: SerialChain,
    gain: f64,
    inverse: Box<dyn Inverse>,
    secondary: Box<dyn Inverse>,
    evasion: Evasion,
    w: Matrix6xX,
    w_scratch: Matrix6xX,
    grad: Vec<f64>,
    q_scratch: Vec<f64>,
    g_scratch: Vec<f64>,
    v2: Vec<f64>,
    tmp: Vec<f64>,
    warm_n: Matrix6<f64>,
    warm_j: Matrix6<f64>,
}

impl NullspaceController {
    /// A controller with primary gain `K > 0`, the primary inverse, the
    /// inverse used for the 1×n gradient row, and the evasion objective.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a gain out of range or a
    /// non-finite `s_d`.
    pub fn new(
        chain: SerialChain,
        gain: f64,
        inverse: Box<dyn Inverse>,
        secondary: Box<dyn Inverse>,
        evasion: Evasion,
    ) -> Result<Self> {
        positive("gain K", gain)?;
        non_negative("secondary gain K_s", evasion.gain)?;
        if !evasion.desired.is_finite() {
            return Err(Error::InvalidParameter {
                name: "desired measure s_d",
                value: evasion.desired,
                expected: "a finite number",
            });
        }
        let n = chain.dof();
        Ok(Self {
            chain,
            gain,
            inverse,
            secondary,
            evasion,
            w: Matrix6xX::zeros(n),
            w_scratch: Matrix6xX::zeros(n),
            grad: vec![0.0; n],
            q_scratch: vec![0.0; n],
            g_scratch: vec![0.0; n],
            v2: vec![0.0; n],
            tmp: vec![0.0; n],
            warm_n: Matrix6::identity(),
            warm_j: Matrix6::identity(),
        })
    }

    /// The gradient `∇s` of the last step.
    #[must_use]
    pub fn gradient(&self) -> &[f64] {
        &self.grad
    }

    /// The secondary joint velocity of the last step, after projection.
    #[must_use]
    pub fn secondary_velocity(&self) -> &[f64] {
        &self.v2
    }
}

impl Controller for NullspaceController {
    fn name(&self) -> &str {
        "pose (Invariant) + singularity evasion in the nullspace"
    }

    fn chain(&self) -> &SerialChain {
        &self.chain
    }

    fn velocity(
        &mut self,
        q: &[f64],
        target: &UnitDualQuaternion,
        qdot: &mut [f64],
    ) -> Result<StepReport> {
        let x = begin(&self.chain, &mut self.w, q, target, qdot)?;
        let xd = nearest_cover(&x, target);
        let e = Vector8::from_column_slice(&invariant_error(&x, &xd).to_array());
        let task = PoseTask::new_warm(
            &invariant_factor(&x, &xd),
            &self.w,
            self.inverse.as_ref(),
            &mut self.warm_n,
        )
        .ok_or_else(|| Error::InvalidTarget {
            reason: "non-finite Jacobian".into(),
        })?;
        task.solve(&self.w, &(e * self.gain), qdot);

        if self.evasion.gain > 0.0 {
            let analytic = match self.evasion.gradient {
                Gradient::Analytic => analytic_warm(
                    &self.chain,
                    q,
                    self.evasion.measure,
                    &mut self.grad,
                    &mut self.q_scratch,
                    &mut self.g_scratch,
                    &mut self.w_scratch,
                    &mut self.warm_j,
                )?,
                Gradient::Numeric => None,
            };
            let s = match analytic {
                Some(s) => s,
                None => gradient_warm(
                    &self.chain,
                    q,
                    self.evasion.measure,
                    &mut self.grad,
                    &mut self.q_scratch,
                    &mut self.w_scratch,
                    &mut self.warm_j,
                )?,
            };
            // J_s^inv (s_d − s) for the row g: the filter at σ = ‖g‖.
            let gnorm = self.grad.iter().map(|g| g * g).sum::<f64>().sqrt();
            let row = Spectrum {
                sigma_max: gnorm,
                sigma_min: gnorm,
                rank: 1,
            };
            let k = if gnorm > 0.0 {
                self.secondary.weight(gnorm, 0, &row)
                    * self.evasion.gain
                    * (self.evasion.desired - s)
            } else {
                0.0
            };
            for (v, g) in self.v2.iter_mut().zip(&self.grad) {
                *v = k * g;
            }
            // (I − N^inv N) v2.
            let nv = task.apply(&self.w, &self.v2);
            task.solve(&self.w, &nv, &mut self.tmp);
            for ((o, v), t) in qdot.iter_mut().zip(self.v2.iter_mut()).zip(&self.tmp) {
                *v -= t;
                *o += *v;
            }
        } else {
            self.v2.fill(0.0);
        }
        let s = task.spectrum();
        Ok(report(
            x,
            e.norm(),
            s,
            self.inverse.damping_active(&s),
            qdot,
        ))
    }
}

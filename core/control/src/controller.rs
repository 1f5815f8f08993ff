//! The controller interface, joint limits, and step diagnostics.

use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::SerialChain;

use crate::error::positive;
use crate::{Error, Result};

/// What one control step computed, returned with its joint velocities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The effector pose `x(k)` the step started from.
    pub pose: UnitDualQuaternion,
    /// The norm of the error the law drives to zero (its own metric: e.g.
    /// `‖vec8(x_d − x)‖` or `‖vec8(1 − x* x_d)‖`).
    pub error_norm: f64,
    /// `σ_r` of the task Jacobian being inverted.
    pub sigma_min: f64,
    /// `κ = σ₁/σ_r` of that Jacobian (infinite when singular).
    pub kappa: f64,
    /// Whether the inverse departed from Moore–Penrose (damping applied).
    pub damping_active: bool,
    /// The largest `|θ̇ᵢ|` the law asked for, before limits.
    pub requested_peak_velocity: f64,
    /// The largest `|θ̇ᵢ|` after limits.
    pub peak_velocity: f64,
    /// The factor in [0, 1] the whole step was scaled by to honour limits
    /// (1: untouched).
    pub limit_scale: f64,
}

/// A kinematic control law `θ̇ = f(θ, x_d)`.
pub trait Controller: Send {
    /// A short name for reports.
    fn name(&self) -> &str;

    /// The chain this controller drives.
    fn chain(&self) -> &SerialChain;

    /// Writes the joint velocity the law asks for at `q` toward `target`
    /// into `qdot` (rad/s or m/s; no limits applied).
    ///
    /// # Errors
    /// [`Error::Kinematics`] for a `q` or `qdot` of the wrong length or a
    /// non-finite `q`; [`Error::InvalidTarget`] for a target that is not a
    /// finite unit dual quaternion.
    fn velocity(
        &mut self,
        q: &[f64],
        target: &UnitDualQuaternion,
        qdot: &mut [f64],
    ) -> Result<StepReport>;

    /// One control step `θ(k+1) = θ(k) + T θ̇`, with `θ̇` from
    /// [`Controller::velocity`] scaled as a whole (its direction kept) so
    /// that no joint exceeds its velocity limit and `θ(k+1)` stays within the
    /// position limits. `T` is the control period in seconds; the thesis'
    /// discrete laws such as (3.2), whose gain is per iteration, use `T = 1`.
    ///
    /// # Errors
    /// As [`Controller::velocity`], and [`Error::InvalidParameter`] for a
    /// period that is not `> 0`.
    fn step(
        &mut self,
        q: &[f64],
        target: &UnitDualQuaternion,
        period: f64,
        q_next: &mut [f64],
    ) -> Result<StepReport> {
        positive("control period T", period)?;
        let mut report = self.velocity(q, target, q_next)?;
        let (scale, peak) = integrate_limited(self.chain(), q, q_next, period);
        report.limit_scale = scale;
        report.peak_velocity = peak;
        Ok(report)
    }
}

/// Turns the joint velocity in `qdot_then_q` into the next configuration
/// `θ + T s θ̇` in place, with `s` = [`limit_scale`]. Returns `s` and the peak
/// applied speed. [`Controller::step`] is `velocity` followed by this; call
/// it yourself to see the law's velocity before the limits.
pub fn integrate_limited(
    chain: &SerialChain,
    q: &[f64],
    qdot_then_q: &mut [f64],
    period: f64,
) -> (f64, f64) {
    let scale = limit_scale(chain, q, qdot_then_q, period);
    let mut peak = 0.0f64;
    for (next, &qi) in qdot_then_q.iter_mut().zip(q) {
        // A zero scale (including a non-finite θ̇) means no motion at all: NaN · 0 is NaN.
        let v = if scale > 0.0 { *next * scale } else { 0.0 };
        peak = peak.max(v.abs());
        *next = qi + period * v;
    }
    (scale, peak)
}

/// The largest `s ∈ [0, 1]` such that `s θ̇` respects every velocity limit
/// and `θ + T s θ̇` every position limit. A joint already beyond a limit may
/// move back but not further out; a non-finite `θ̇` gives 0 (no motion).
#[must_use]
pub fn limit_scale(chain: &SerialChain, q: &[f64], qdot: &[f64], period: f64) -> f64 {
    let mut s = 1.0f64;
    for ((j, &qi), &v) in chain.joints().iter().zip(q).zip(qdot) {
        if !v.is_finite() {
            return 0.0;
        }
        let speed = v.abs();
        if speed > j.limits.velocity {
            s = s.min(j.limits.velocity / speed);
        }
        let dq = period * v;
        if dq > 0.0 {
            s = s.min(((j.limits.upper - qi) / dq).max(0.0));
        } else if dq < 0.0 {
            s = s.min(((j.limits.lower - qi) / dq).max(0.0));
        }
    }
    s.clamp(0.0, 1.0)
}

/// Checks a target pose.
pub(crate) fn check_target(target: &UnitDualQuaternion) -> Result<()> {
    if !target.is_finite() {
        return Err(Error::InvalidTarget {
            reason: "it has NaN or infinite components".into(),
        });
    }
    UnitDualQuaternion::try_new(target.into_inner(), 1e-9)
        .map(|_| ())
        .map_err(|e| Error::InvalidTarget {
            reason: e.to_string(),
        })
}

/// Checks a configuration and an output buffer against the chain.
pub(crate) fn check_io(chain: &SerialChain, q: &[f64], out: &[f64]) -> Result<()> {
    chain.check_configuration(q)?;
    if out.len() != q.len() {
        return Err(trocar_kinematics::Error::WrongJointCount {
            expected: q.len(),
            got: out.len(),
        }
        .into());
    }
    Ok(())
}

/// The checks every law starts with (configuration, output buffer, target),
/// then the twist Jacobian `w` and pose at `q`.
pub(crate) fn begin(
    chain: &SerialChain,
    w: &mut trocar_kinematics::Matrix6xX,
    q: &[f64],
    target: &UnitDualQuaternion,
    qdot: &[f64],
) -> Result<UnitDualQuaternion> {
    check_io(chain, q, qdot)?;
    check_target(target)?;
    Ok(chain.twist_jacobian_into(q, w)?)
}

/// The largest absolute value.
pub(crate) fn peak(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

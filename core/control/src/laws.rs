//! The control laws of thesis chapter 2.

use nalgebra::{Matrix4xX, Vector4};
use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion};
use trocar_kinematics::{Matrix6xX, SerialChain};

use crate::controller::{Controller, StepReport, begin, check_io, check_target, peak};
use crate::decomposition::{PoseTask, SmallTask, Vector8, invariant_factor, pose_factor};
use crate::error::positive;
use crate::inverse::{Inverse, Spectrum};
use crate::{Error, Result};

/// The sign of `xd` (both signs are the same pose) closest to `x`: the
/// printed laws have no rule for the double cover, and the far sign asks the
/// arm to turn a full extra revolution.
#[must_use]
pub fn nearest_cover(x: &UnitDualQuaternion, xd: &UnitDualQuaternion) -> UnitDualQuaternion {
    if x.p.dot(&xd.p) < 0.0 {
        UnitDualQuaternion::new_unchecked(-xd.into_inner())
    } else {
        *xd
    }
}

/// The frame-invariant error `e = 1 − x* x_d` (Eq. 2.21), with `x_d` on the
/// cover nearest to `x` so that `e → 0` (not 2) as `x → x_d`.
#[must_use]
pub fn invariant_error(x: &UnitDualQuaternion, xd: &UnitDualQuaternion) -> DualQuaternion {
    let xd = nearest_cover(x, xd);
    DualQuaternion::ONE - x.conjugate().into_inner() * xd.into_inner()
}

/// How a pose controller measures its error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseError {
    /// `vec8(x_d − x)` with the pose Jacobian `J` (Eqs. 2.18/2.19).
    Subtractive,
    /// `vec8(1 − x* x_d)` with `N = H⁻(x_d) C8 J` (§2.2.3, Eq. 3.2).
    Invariant,
}

fn vec8(h: &DualQuaternion) -> Vector8 {
    Vector8::from_column_slice(&h.to_array())
}

pub(crate) fn report(
    pose: UnitDualQuaternion,
    error_norm: f64,
    s: Spectrum,
    damping: bool,
    qdot: &[f64],
) -> StepReport {
    let p = peak(qdot);
    StepReport {
        pose,
        error_norm,
        sigma_min: s.sigma_min,
        kappa: s.kappa(),
        damping_active: damping,
        requested_peak_velocity: p,
        peak_velocity: p,
        limit_scale: 1.0,
    }
}

fn singular(what: &str) -> Error {
    Error::InvalidTarget {
        reason: format!("the {what} could not be decomposed (non-finite numbers)"),
    }
}

/// Pose control `θ̇ = K A^inv e` with `A = J, e = vec8(x_d − x)` or
/// `A = N, e = vec8(1 − x* x_d)`, and any [`Inverse`].
#[derive(Debug)]
pub struct PoseController {
    name: String,
    chain: SerialChain,
    error: PoseError,
    gain: f64,
    inverse: Box<dyn Inverse>,
    w: Matrix6xX,
    warm: nalgebra::Matrix6<f64>,
}

impl PoseController {
    /// A pose controller with scalar gain `K > 0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a gain that is not finite and `> 0`.
    pub fn new(
        chain: SerialChain,
        error: PoseError,
        gain: f64,
        inverse: Box<dyn Inverse>,
    ) -> Result<Self> {
        let n = chain.dof();
        Ok(Self {
            name: format!("pose ({error:?}, {})", inverse.name()),
            chain,
            error,
            gain: positive("gain K", gain)?,
            inverse,
            w: Matrix6xX::zeros(n),
            warm: nalgebra::Matrix6::identity(),
        })
    }

    /// Renames the controller (for reports).
    #[must_use]
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The decomposition of the task Jacobian at `q` (for analysis).
    ///
    /// # Errors
    /// As [`Controller::velocity`].
    pub fn task(
        &mut self,
        q: &[f64],
        target: &UnitDualQuaternion,
    ) -> Result<(UnitDualQuaternion, PoseTask, Vector8)> {
        self.chain.check_configuration(q)?;
        check_target(target)?;
        let x = self.chain.twist_jacobian_into(q, &mut self.w)?;
        let (c, e) = match self.error {
            PoseError::Subtractive => {
                let xd = nearest_cover(&x, target);
                (pose_factor(&x), vec8(&(xd.into_inner() - x.into_inner())))
            }
            PoseError::Invariant => {
                let xd = nearest_cover(&x, target);
                (invariant_factor(&x, &xd), vec8(&invariant_error(&x, &xd)))
            }
        };
        let task = PoseTask::new_warm(&c, &self.w, self.inverse.as_ref(), &mut self.warm)
            .ok_or_else(|| singular("pose Jacobian"))?;
        Ok((x, task, e))
    }

    /// The twist Jacobian of the last call.
    #[must_use]
    pub fn twist_jacobian(&self) -> &Matrix6xX {
        &self.w
    }
}

impl Controller for PoseController {
    fn name(&self) -> &str {
        &self.name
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
        check_io(&self.chain, q, qdot)?;
        let (x, task, e) = self.task(q, target)?;
        task.solve(&self.w, &(e * self.gain), qdot);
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

/// Which part of the pose a [`PartialController`] controls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The translation `t`, with the translation Jacobian `J_t` (Eq. 2.16).
    Translation,
    /// The rotation `r`, with the rotation Jacobian `J_r` (Eq. 2.17).
    Rotation,
}

/// `J_t` (4×n) from the twist Jacobian: `ṫ = v₀ + ω × t`.
fn translation_jacobian_from_twist(w: &Matrix6xX, t: [f64; 3], out: &mut Matrix4xX<f64>) {
    for (i, c) in w.column_iter().enumerate() {
        let (o, v) = ([c[0], c[1], c[2]], [c[3], c[4], c[5]]);
        let oxt = trocar_dq::cross(o, t);
        out.column_mut(i)
            .copy_from_slice(&[0.0, v[0] + oxt[0], v[1] + oxt[1], v[2] + oxt[2]]);
    }
}

/// `J_r` (4×n) from the twist Jacobian: `ṙ = ½ ω r`.
fn rotation_jacobian_from_twist(w: &Matrix6xX, r: Quaternion, out: &mut Matrix4xX<f64>) {
    for (i, c) in w.column_iter().enumerate() {
        let d = Quaternion::pure([c[0], c[1], c[2]]) * r * 0.5;
        out.column_mut(i).copy_from_slice(&d.to_array());
    }
}

/// The error of a part: `vec4(t_d − t)` or `vec4(r_d − r)` (nearest cover).
fn part_error(part: Part, x: &UnitDualQuaternion, target: &UnitDualQuaternion) -> Vector4<f64> {
    match part {
        Part::Translation => {
            let (t, td) = (x.translation(), target.translation());
            Vector4::new(0.0, td[0] - t[0], td[1] - t[1], td[2] - t[2])
        }
        Part::Rotation => (nearest_cover(x, target).rotation() - x.rotation()).vec4(),
    }
}

fn part_jacobian(part: Part, w: &Matrix6xX, x: &UnitDualQuaternion, out: &mut Matrix4xX<f64>) {
    match part {
        Part::Translation => translation_jacobian_from_twist(w, x.translation(), out),
        Part::Rotation => rotation_jacobian_from_twist(w, x.rotation(), out),
    }
}

/// Translation-only or rotation-only control (Eqs. 2.16, 2.17):
/// `θ̇ = K J_t^inv vec4(t_d − t)` or `θ̇ = K J_r^inv vec4(r_d − r)`.
#[derive(Debug)]
pub struct PartialController {
    name: String,
    chain: SerialChain,
    part: Part,
    gain: f64,
    inverse: Box<dyn Inverse>,
    w: Matrix6xX,
    a: Matrix4xX<f64>,
}

impl PartialController {
    /// A translation- or rotation-only controller with gain `K > 0`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a gain that is not finite and `> 0`.
    pub fn new(
        chain: SerialChain,
        part: Part,
        gain: f64,
        inverse: Box<dyn Inverse>,
    ) -> Result<Self> {
        let n = chain.dof();
        Ok(Self {
            name: format!("{part:?} only ({})", inverse.name()),
            chain,
            part,
            gain: positive("gain K", gain)?,
            inverse,
            w: Matrix6xX::zeros(n),
            a: Matrix4xX::zeros(n),
        })
    }
}

impl Controller for PartialController {
    fn name(&self) -> &str {
        &self.name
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
        part_jacobian(self.part, &self.w, &x, &mut self.a);
        let e = part_error(self.part, &x, target);
        let task = SmallTask::new(&self.a, 3, self.inverse.as_ref())
            .ok_or_else(|| singular("task Jacobian"))?;
        task.solve(&self.a, &(e * self.gain), qdot);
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

/// Task priority with translation first and orientation in its nullspace
/// (Eq. 2.30):
/// `θ̇ = J_t^inv K_p vec4(t_d − t) + (I − J_t^inv J_t) J_r^inv K_o vec4(r_d − r)`.
/// The reported error is the primary one, `‖t_d − t‖`.
#[derive(Debug)]
pub struct TaskPriorityController {
    chain: SerialChain,
    kp: f64,
    ko: f64,
    inv_t: Box<dyn Inverse>,
    inv_r: Box<dyn Inverse>,
    w: Matrix6xX,
    jt: Matrix4xX<f64>,
    jr: Matrix4xX<f64>,
    v2: Vec<f64>,
    tmp: Vec<f64>,
}

impl TaskPriorityController {
    /// With gains `K_p, K_o > 0` and an inverse for each task.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a gain that is not finite and `> 0`.
    pub fn new(
        chain: SerialChain,
        kp: f64,
        ko: f64,
        inv_t: Box<dyn Inverse>,
        inv_r: Box<dyn Inverse>,
    ) -> Result<Self> {
        let n = chain.dof();
        Ok(Self {
            chain,
            kp: positive("translation gain K_p", kp)?,
            ko: positive("orientation gain K_o", ko)?,
            inv_t,
            inv_r,
            w: Matrix6xX::zeros(n),
            jt: Matrix4xX::zeros(n),
            jr: Matrix4xX::zeros(n),
            v2: vec![0.0; n],
            tmp: vec![0.0; n],
        })
    }
}

impl Controller for TaskPriorityController {
    fn name(&self) -> &str {
        "task priority (translation, then orientation)"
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
        part_jacobian(Part::Translation, &self.w, &x, &mut self.jt);
        part_jacobian(Part::Rotation, &self.w, &x, &mut self.jr);
        let et = part_error(Part::Translation, &x, target);
        let er = part_error(Part::Rotation, &x, target);
        let tt = SmallTask::new(&self.jt, 3, self.inv_t.as_ref())
            .ok_or_else(|| singular("translation Jacobian"))?;
        let tr = SmallTask::new(&self.jr, 3, self.inv_r.as_ref())
            .ok_or_else(|| singular("rotation Jacobian"))?;
        tt.solve(&self.jt, &(et * self.kp), qdot);
        tr.solve(&self.jr, &(er * self.ko), &mut self.v2);
        // (I − J_t^inv J_t) v2 = v2 − J_t^inv (J_t v2).
        let jv = &self.jt * nalgebra::DVectorView::from_slice(&self.v2, self.v2.len());
        tt.solve(&self.jt, &jv, &mut self.tmp);
        for ((o, v), t) in qdot.iter_mut().zip(&self.v2).zip(&self.tmp) {
            *o += v - t;
        }
        let s = tt.spectrum();
        let damping = self.inv_t.damping_active(&s) || self.inv_r.damping_active(&tr.spectrum());
        Ok(report(x, et.norm(), s, damping, qdot))
    }
}

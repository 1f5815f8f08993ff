//! The endoscope controller of thesis §3.2: camera commands → reference
//! poses that keep the remote center of motion (RCM) → dual quaternion
//! constrained interpolation → the frame-invariant pose controller.
//!
//! # Conventions
//! The effector frame follows §3.2.1: at start-up its origin is the point of
//! the shaft that sits in the trocar, its z axis runs along the shaft into the
//! patient and its y axis is the camera's "up". That first pose is the RCM
//! pose `x_rcm = x(0)`. The four commands, in radians and metres:
//!
//! | command | motion | positive means |
//! |---|---|---|
//! | `u_alpha` | rotation about the effector x axis, `r_x(u_α)` | the view tilts **down** (toward −y) |
//! | `u_beta` | rotation about the effector y axis, `r_y(u_β)` | the view pans **left** (toward +x; x = y × z points left for a camera looking along +z with y up) |
//! | `u_gamma` | rotation about the shaft, `r_z(u_γ)` | the camera turns **clockwise**, seen from behind it along the view |
//! | `u_z` | translation along the shaft, `t_z(u_z)` | **in**, deeper into the patient |
//!
//! and `x_d = x_rcm r_x(u_α) r_y(u_β) r_z(u_γ) t_z(u_z)` (Eq. 3.1), which keeps
//! the shaft through the RCM point for every command.

use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::SerialChain;

use crate::controller::{Controller, StepReport, integrate_limited};
use crate::error::{non_negative, positive};
use crate::inverse::MoorePenrose;
use crate::laws::{PoseController, PoseError, invariant_error};
use crate::nullspace::{Evasion, NullspaceController};
use crate::{Damped, Error, Result};

mod command;
use command::tz;
pub use command::{AxisShaping, CameraCommand, InputFilter};

/// Distance from `point` to the line through `t` along the unit `dir`.
#[must_use]
pub fn point_line_distance(point: [f64; 3], t: [f64; 3], dir: [f64; 3]) -> f64 {
    let d = [point[0] - t[0], point[1] - t[1], point[2] - t[2]];
    let c = trocar_dq::cross(d, dir);
    (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
}

/// The RCM error of effector pose `x` (metres): the distance from the trocar
/// point `p_rcm` to the shaft line (through `x`'s origin along its z axis).
#[must_use]
pub fn rcm_error(x: &UnitDualQuaternion, p_rcm: [f64; 3]) -> f64 {
    point_line_distance(p_rcm, x.translation(), x.rotation().rotate([0.0, 0.0, 1.0]))
}

/// The tool-tip tracking error (metres): the distance between the shaft
/// points `tip` metres beyond the effector origin along z in the actual and
/// the desired pose (`tip = 0`: the controlled point itself).
#[must_use]
pub fn tip_error(x: &UnitDualQuaternion, xd: &UnitDualQuaternion, tip: f64) -> f64 {
    let a = x.transform_point([0.0, 0.0, tip]);
    let b = xd.transform_point([0.0, 0.0, tip]);
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// A path of RCM-constrained poses from (the RCM-shifted) `x(l)` to `x_d`
/// (§3.2.3, Eqs. 3.4–3.8).
#[derive(Debug, Clone, PartialEq)]
pub struct ConstrainedPath {
    x_rcm: UnitDualQuaternion,
    r_l: Quaternion,
    r_inc: Quaternion,
    t_l: f64,
    t_inc: f64,
    steps: usize,
}

impl ConstrainedPath {
    /// Interpolates `n` intermediate poses between `x` (the current pose) and
    /// `xd` (the desired one), both seen from `x_rcm`:
    /// `r_l = P(x_rcm* x)` (3.5); `t_l` the z component of the translation of
    /// `(x_rcm r_l)* x`, with the x and y components forced to 0 (the printed
    /// `(x_rcm^l r_rcm^l)*` is read as `(x_rcm r_rcm^l)*`, which the algebra of
    /// (3.4) requires); `r_d`, `t_d` likewise from `xd`;
    /// `r_inc = exp(log(r_l* r_d)/(n+1))` (3.6), with `r_d` taken on the cover
    /// nearest `r_l` so the rotation takes the short way;
    /// `t_inc = (t_d − t_l)/(n+1)` (3.7); and
    /// `c(m) = r_l r_inc^m (1 + ½ ε (t_l + m t_inc) k̂)` (3.8).
    #[must_use]
    pub fn new(
        x_rcm: &UnitDualQuaternion,
        x: &UnitDualQuaternion,
        xd: &UnitDualQuaternion,
        n: usize,
    ) -> Self {
        let (r_l, t_l) = rcm_coordinates(x_rcm, x);
        let (r_d, t_d) = rcm_coordinates(x_rcm, xd);
        let r_d = if r_l.dot(&r_d) < 0.0 { -r_d } else { r_d };
        let k = 1.0 / (n as f64 + 1.0);
        let r_inc = (r_l.conjugate() * r_d).pow_unit(k);
        Self {
            x_rcm: *x_rcm,
            r_l,
            r_inc,
            t_l,
            t_inc: (t_d - t_l) * k,
            steps: n + 1,
        }
    }

    /// The number of poses on the path, `N + 1` (the last is `x_d`).
    #[must_use]
    pub fn len(&self) -> usize {
        self.steps
    }

    /// Always false: a path has at least its final pose.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// `x_rcm c(m)` for `m ∈ [0, N+1]`; `m = 0` is `x'(l)`, the current pose
    /// shifted onto the RCM, and `m = N + 1` is `x_d`.
    #[must_use]
    pub fn pose(&self, m: usize) -> UnitDualQuaternion {
        let m = m.min(self.steps);
        // r_inc^m by repeated products keeps it exactly consistent with 3.6.
        #[allow(clippy::cast_precision_loss)]
        let r = self.r_l * self.r_inc.pow_unit(m as f64);
        #[allow(clippy::cast_precision_loss)]
        let t = self.t_l + m as f64 * self.t_inc;
        let c = UnitDualQuaternion::from_rotation(r) * tz(t);
        (self.x_rcm * c).renormalize()
    }
}

/// `(r, t_z)` with `x = x_rcm r t_z(t_z) (+ the x, y residue dropped)`.
fn rcm_coordinates(x_rcm: &UnitDualQuaternion, x: &UnitDualQuaternion) -> (Quaternion, f64) {
    let rel = x_rcm.conjugate() * *x;
    let r = rel.rotation();
    let t = (UnitDualQuaternion::from_rotation(r).conjugate() * rel).translation();
    (r, t[2])
}

/// The controller's configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RcmConfig {
    /// The gain `K` of (3.2)/(3.3).
    pub gain: f64,
    /// The control period `T` in seconds; the thesis' §3.3 counts iterations
    /// with a per-iteration gain, which is `T = 1`.
    pub period: f64,
    /// `N`, the number of intermediate poses of an interpolation.
    pub interpolation_points: usize,
    /// `e_a`: an interpolation is built when `e(k)` toward the commanded
    /// pose exceeds it; smaller errors are tracked directly.
    pub interpolation_threshold: f64,
    /// An intermediate pose counts as reached, and the next is sent, when
    /// `e(k)` falls below this (§3.3: 0.001).
    pub step_tolerance: f64,
    /// Halt when `σ_min(N)` falls below this ("stop and demand manual
    /// reconfiguration", §3.2.2).
    pub singularity_threshold: f64,
    /// Optional singularity evasion in the nullspace of `N` (3.3).
    pub evasion: Option<Evasion>,
    /// A pose given directly (not from commands) must keep the RCM within
    /// this distance, metres.
    pub rcm_tolerance: f64,
}

impl Default for RcmConfig {
    fn default() -> Self {
        Self {
            gain: 0.3,
            period: 1.0,
            interpolation_points: 5,
            interpolation_threshold: 0.01,
            step_tolerance: 1e-3,
            singularity_threshold: 1e-3,
            evasion: None,
            rcm_tolerance: 1e-6,
        }
    }
}

/// When an intermediate pose reached is replaced by the next one (§3.3
/// leaves it open; the iteration counts differ by about 20 % at N = 100).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReferenceSwitch {
    /// In the iteration whose error fell below the step tolerance: the next
    /// pose is tracked at once (the default).
    #[default]
    Same,
    /// In the iteration after: the error is measured before the update,
    /// the step that found it small still tracks the reached pose, and the
    /// switch takes effect at k + 1.
    Next,
}

/// Why the controller stopped the arm.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Fault {
    /// `σ_min(N)` fell below the threshold: the arm needs manual
    /// reconfiguration. Latched until [`RcmController::reset`].
    Singularity {
        /// `σ_min(N)` when it happened.
        sigma_min: f64,
        /// The threshold.
        threshold: f64,
    },
    /// A joint limit stops the motion (the step would leave the limits, and
    /// scaling it down leaves no motion).
    JointLimit {
        /// The joint at its limit in the direction the law pushes.
        joint: String,
    },
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Singularity {
                sigma_min,
                threshold,
            } => write!(
                f,
                "near a singularity: σ_min(N) = {sigma_min:.3e} < {threshold:.3e}; reconfigure the arm by hand, then reset"
            ),
            Self::JointLimit { joint } => write!(
                f,
                "joint {joint} is at its limit in the commanded direction"
            ),
        }
    }
}

/// What one RCM controller step did.
#[derive(Debug, Clone, PartialEq)]
pub struct RcmStep {
    /// The inner controller's report (pose, `e(k)`, `σ_min`, `κ`, speeds).
    pub report: StepReport,
    /// The pose commanded by the surgeon, `x_d(k)` of (3.1).
    pub commanded: UnitDualQuaternion,
    /// The pose tracked this step (an intermediate pose while interpolating).
    pub tracked: UnitDualQuaternion,
    /// `e(k)` toward `commanded`.
    pub error_to_commanded: f64,
    /// `(m, N + 1)` while following an interpolated path.
    pub path_position: Option<(usize, usize)>,
    /// Whether a new reference was sent to the inner controller this step
    /// (the blue crosses of Figs. 3.9/3.10).
    pub new_reference: bool,
    /// The RCM error of the pose the step started from, metres.
    pub rcm_error: f64,
    /// Set when the arm did not move, with the reason.
    pub fault: Option<Fault>,
}

/// The laparoscopic camera controller of §3.2 for any serial arm.
pub struct RcmController {
    chain: SerialChain,
    config: RcmConfig,
    x_rcm: UnitDualQuaternion,
    inner: Box<dyn Controller>,
    path: Option<(ConstrainedPath, UnitDualQuaternion, usize)>,
    latched: Option<Fault>,
    switch: ReferenceSwitch,
    /// With [`ReferenceSwitch::Next`]: the pose tracked was reached in the
    /// previous step; the next one takes over in this one.
    switch_pending: bool,
}

impl std::fmt::Debug for RcmController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RcmController")
            .field("chain", &self.chain.name())
            .field("config", &self.config)
            .field("x_rcm", &self.x_rcm)
            .field("latched", &self.latched)
            .field("switch", &self.switch)
            .finish_non_exhaustive()
    }
}

impl RcmController {
    /// A controller for `chain` whose effector frame follows the convention
    /// above, inserted at `q0`: `x_rcm = x(q0)`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a configuration value out of range;
    /// [`Error::Kinematics`] when `q0` has the wrong length, is not finite or
    /// lies outside the joint limits.
    pub fn new(chain: SerialChain, q0: &[f64], config: RcmConfig) -> Result<Self> {
        positive("gain K", config.gain)?;
        positive("control period T", config.period)?;
        positive(
            "interpolation threshold e_a",
            config.interpolation_threshold,
        )?;
        positive("step tolerance", config.step_tolerance)?;
        non_negative("singularity threshold", config.singularity_threshold)?;
        positive("RCM tolerance", config.rcm_tolerance)?;
        chain.check_within_limits(q0)?;
        let x_rcm = chain.fkm(q0)?;
        let inner: Box<dyn Controller> = match config.evasion {
            None => Box::new(PoseController::new(
                chain.clone(),
                PoseError::Invariant,
                config.gain,
                Box::new(MoorePenrose),
            )?),
            Some(evasion) => Box::new(NullspaceController::new(
                chain.clone(),
                config.gain,
                Box::new(MoorePenrose),
                Box::new(Damped::new(1e-6)?),
                evasion,
            )?),
        };
        Ok(Self {
            chain,
            config,
            x_rcm,
            inner,
            path: None,
            latched: None,
            switch: ReferenceSwitch::Same,
            switch_pending: false,
        })
    }

    /// Takes a registered trocar point (metres, the chain's frame) as the
    /// RCM instead of the start pose's position: `x_rcm` keeps the start
    /// orientation and moves to `point`, and the controller brings the
    /// shaft onto it at its gain. Refused when the start pose is more than
    /// `max_offset` from the point (the arm is not at that trocar).
    ///
    /// # Errors
    /// [`Error::TrocarMismatch`] naming both positions and the distance.
    pub fn with_rcm_point(mut self, point: [f64; 3], max_offset: f64) -> Result<Self> {
        check_trocar(self.x_rcm.translation(), point, max_offset)?;
        self.x_rcm = UnitDualQuaternion::from_rotation_translation(self.x_rcm.rotation(), point);
        Ok(self)
    }

    /// The RCM pose `x_rcm = x(0)`.
    #[must_use]
    pub fn rcm_pose(&self) -> UnitDualQuaternion {
        self.x_rcm
    }

    /// The trocar point, metres.
    #[must_use]
    pub fn rcm_point(&self) -> [f64; 3] {
        self.x_rcm.translation()
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &RcmConfig {
        &self.config
    }

    /// The chain.
    #[must_use]
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// The latched fault, if the controller is halted.
    #[must_use]
    pub fn fault(&self) -> Option<&Fault> {
        self.latched.as_ref()
    }

    /// Clears a latched fault after manual reconfiguration, and any path.
    pub fn reset(&mut self) {
        self.latched = None;
        self.path = None;
        self.switch_pending = false;
    }

    /// The controller switching intermediate poses as `switch` says
    /// (default [`ReferenceSwitch::Same`]).
    #[must_use]
    pub fn with_reference_switch(mut self, switch: ReferenceSwitch) -> Self {
        self.switch = switch;
        self
    }

    /// The RCM frame `x_rcm` (the start pose, or the registered trocar).
    #[must_use]
    pub fn x_rcm(&self) -> UnitDualQuaternion {
        self.x_rcm
    }

    /// The reference `x_d = x_rcm r_x r_y r_z t_z` of (3.1).
    #[must_use]
    pub fn reference(&self, cmd: &CameraCommand) -> UnitDualQuaternion {
        (self.x_rcm * cmd.motion()).renormalize()
    }

    /// One step toward the pose the camera command asks for.
    ///
    /// # Errors
    /// [`Error::InvalidCommand`] for a non-finite command and the errors of
    /// [`RcmController::step_pose`]; on error `q_next` is `q` (no motion).
    pub fn step(&mut self, q: &[f64], cmd: &CameraCommand, q_next: &mut [f64]) -> Result<RcmStep> {
        hold(q, q_next);
        cmd.check()?;
        let xd = self.reference(cmd);
        self.advance(q, &xd, q_next)
    }

    /// One step toward a desired pose given directly; it must keep the RCM
    /// (its shaft line within `rcm_tolerance` of the trocar point).
    ///
    /// # Errors
    /// [`Error::InvalidTarget`] for a non-unit pose, [`Error::OffRcm`] for
    /// one off the RCM,
    /// [`Error::Kinematics`] for a bad `q`; on error `q_next` is `q`.
    pub fn step_pose(
        &mut self,
        q: &[f64],
        xd: &UnitDualQuaternion,
        q_next: &mut [f64],
    ) -> Result<RcmStep> {
        hold(q, q_next);
        crate::controller::check_target(xd)?;
        let off = rcm_error(xd, self.rcm_point());
        if off > self.config.rcm_tolerance {
            return Err(Error::OffRcm {
                distance_mm: off * 1e3,
                tolerance_mm: self.config.rcm_tolerance * 1e3,
            });
        }
        self.advance(q, xd, q_next)
    }

    fn advance(
        &mut self,
        q: &[f64],
        xd: &UnitDualQuaternion,
        q_next: &mut [f64],
    ) -> Result<RcmStep> {
        self.chain.check_configuration(q)?;
        if q_next.len() != q.len() {
            return Err(trocar_kinematics::Error::WrongJointCount {
                expected: q.len(),
                got: q_next.len(),
            }
            .into());
        }
        let x = self.chain.fkm(q)?;
        let e_cmd = invariant_error(&x, xd).vec_norm();
        let mut new_reference = false;
        // Keep following a path toward this same commanded pose; otherwise
        // start one when the commanded pose is far, or track it directly.
        let same_goal = self
            .path
            .as_ref()
            .is_some_and(|(_, goal, _)| goal.approx_eq_pose(xd, 1e-12));
        if !same_goal {
            self.path = None;
            self.switch_pending = false;
            if e_cmd > self.config.interpolation_threshold {
                let p = ConstrainedPath::new(&self.x_rcm, &x, xd, self.config.interpolation_points);
                self.path = Some((p, *xd, 1));
                new_reference = true;
            }
        }
        let tolerance = self.config.step_tolerance;
        let tracked = match (&mut self.path, self.switch) {
            (Some((path, _, m)), ReferenceSwitch::Same) => {
                let mut pose = path.pose(*m);
                if *m < path.len() && invariant_error(&x, &pose).vec_norm() < tolerance {
                    *m += 1;
                    new_reference = true;
                    pose = path.pose(*m);
                }
                pose
            }
            (Some((path, _, m)), ReferenceSwitch::Next) => {
                if std::mem::take(&mut self.switch_pending) && *m < path.len() {
                    *m += 1;
                    new_reference = true;
                }
                let pose = path.pose(*m);
                self.switch_pending =
                    *m < path.len() && invariant_error(&x, &pose).vec_norm() < tolerance;
                pose
            }
            (None, _) => *xd,
        };
        let path_position = self.path.as_ref().map(|(p, _, m)| (*m, p.len()));
        let rcm = rcm_error(&x, self.rcm_point());

        let mut report = self.inner.velocity(q, &tracked, q_next)?;
        let mut fault = self.latched.clone();
        if fault.is_none() && report.sigma_min < self.config.singularity_threshold {
            fault = Some(Fault::Singularity {
                sigma_min: report.sigma_min,
                threshold: self.config.singularity_threshold,
            });
            self.latched.clone_from(&fault);
        }
        if fault.is_some() {
            hold(q, q_next);
            report.peak_velocity = 0.0;
            report.limit_scale = 0.0;
        } else {
            let (scale, peak) = integrate_limited(&self.chain, q, q_next, self.config.period);
            report.limit_scale = scale;
            report.peak_velocity = peak;
            if scale == 0.0 && report.requested_peak_velocity > 0.0 {
                hold(q, q_next);
                fault = Some(Fault::JointLimit {
                    joint: self.blocking_joint(q),
                });
            }
        }
        Ok(RcmStep {
            report,
            commanded: *xd,
            tracked,
            error_to_commanded: e_cmd,
            path_position,
            new_reference,
            rcm_error: rcm,
            fault,
        })
    }

    fn blocking_joint(&self, q: &[f64]) -> String {
        self.chain
            .joints()
            .iter()
            .zip(q)
            .min_by(|(a, qa), (b, qb)| {
                let ma = (a.limits.upper - **qa).min(**qa - a.limits.lower);
                let mb = (b.limits.upper - **qb).min(**qb - b.limits.lower);
                ma.total_cmp(&mb)
            })
            .map_or_else(String::new, |(j, _)| j.name.clone())
    }
}

fn hold(q: &[f64], q_next: &mut [f64]) {
    if q_next.len() == q.len() {
        q_next.copy_from_slice(q);
    }
}

/// `e(k) = ‖vec8(1 − x* x_d)‖`, the error of (3.2), on the nearest cover.
#[must_use]
pub fn camera_error(x: &UnitDualQuaternion, xd: &UnitDualQuaternion) -> f64 {
    invariant_error(x, xd).vec_norm()
}

/// A registered trocar `point` is at most `max_offset` from the effector's
/// `start` position (where the arm begins: it must be at that trocar).
///
/// # Errors
/// [`Error::TrocarMismatch`] naming both positions and the distance.
pub(crate) fn check_trocar(start: [f64; 3], point: [f64; 3], max_offset: f64) -> Result<()> {
    let d = ((start[0] - point[0]).powi(2)
        + (start[1] - point[1]).powi(2)
        + (start[2] - point[2]).powi(2))
    .sqrt();
    if d.is_nan() || d > max_offset {
        return Err(Error::TrocarMismatch {
            point,
            start,
            offset_mm: d * 1e3,
            max_mm: max_offset * 1e3,
        });
    }
    Ok(())
}

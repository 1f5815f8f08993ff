//! `trocar.RcmCameraController`: the thesis' RCM camera controller (§3.2,
//! with constrained interpolation), stepped from Python; its error
//! measures; and `trocar.experiment`, the thesis experiments with the data
//! `trocar experiment … --json` prints.

use std::sync::Mutex;

use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController, RcmStep};
use trocar_dq::UnitDualQuaternion;

use crate::dq::Dq;
use crate::robot::Robot;
use crate::{TrocarError, to_array1};

fn refused(e: &impl std::fmt::Display) -> PyErr {
    TrocarError::new_err(e.to_string())
}

fn pose(x: &Dq, what: &str) -> PyResult<UnitDualQuaternion> {
    UnitDualQuaternion::try_new(x.0, 1e-10)
        .map_err(|e| TrocarError::new_err(format!("{what} is not a pose: {e}")))
}

/// The controller behind a mutex, or why it cannot be used.
fn lock<T>(m: &Mutex<T>) -> PyResult<std::sync::MutexGuard<'_, T>> {
    m.lock().map_err(|_| {
        TrocarError::new_err("the controller failed in another thread; make a new one")
    })
}

/// A configuration and a target pose from Python, checked.
fn q_and_pose<'a>(
    q: &'a PyArrayLike1<'_, f64, AllowTypeChange>,
    xd: &Dq,
) -> PyResult<(&'a [f64], UnitDualQuaternion)> {
    Ok((numbers(q, "q")?, pose(xd, "xd")?))
}

fn numbers<'a>(a: &'a PyArrayLike1<'_, f64, AllowTypeChange>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|e| TrocarError::new_err(format!("{what}: not a flat array of numbers: {e}")))
}

fn command(u: &PyArrayLike1<'_, f64, AllowTypeChange>) -> PyResult<CameraCommand> {
    match *numbers(u, "u")? {
        [a, b, g, z] if [a, b, g, z].iter().all(|v| v.is_finite()) => Ok(CameraCommand {
            u_alpha: a,
            u_beta: b,
            u_gamma: g,
            u_z: z,
        }),
        [_, _, _, _] => Err(TrocarError::new_err(
            "u: NaN or infinite command; nothing moved",
        )),
        ref other => Err(TrocarError::new_err(format!(
            "u = [u_alpha, u_beta, u_gamma, u_z] has 4 numbers, not {}",
            other.len()
        ))),
    }
}

/// The RCM camera controller of thesis §3.2: the camera command
/// `u = [u_α, u_β, u_γ, u_z]` (rad, rad, rad, m) about the trocar, the arm
/// pivoting about it, with constrained interpolation over `N` poses and a
/// halt near singularities.
#[pyclass(name = "RcmCameraController", module = "trocar", frozen)]
pub struct RcmCameraController {
    // Python may call from several threads; the controller is stepped by
    // one at a time.
    state: Mutex<State>,
}

struct State {
    ctrl: RcmController,
    last: Option<RcmStep>,
}

impl RcmCameraController {
    fn state(&self) -> PyResult<std::sync::MutexGuard<'_, State>> {
        lock(&self.state)
    }
}

#[pymethods]
impl RcmCameraController {
    /// `RcmCameraController(robot, q0, gain=0.3, period=1.0, ...)`: the
    /// trocar is the effector at `q0` (or `rcm_point`, within
    /// `max_offset` m of it). `gain` is K per second; with the default
    /// `period = 1` it is per iteration, as in §3.3.
    #[new]
    #[pyo3(signature = (
        robot, q0, gain = 0.3, period = 1.0, interpolation_points = 5,
        interpolation_threshold = 0.01, step_tolerance = 1e-3,
        singularity_threshold = 1e-3, rcm_point = None, max_offset = 0.002
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        robot: &Robot,
        q0: PyArrayLike1<'_, f64, AllowTypeChange>,
        gain: f64,
        period: f64,
        interpolation_points: usize,
        interpolation_threshold: f64,
        step_tolerance: f64,
        singularity_threshold: f64,
        rcm_point: Option<[f64; 3]>,
        max_offset: f64,
    ) -> PyResult<Self> {
        let config = RcmConfig {
            gain,
            period,
            interpolation_points,
            interpolation_threshold,
            step_tolerance,
            singularity_threshold,
            ..RcmConfig::default()
        };
        let q0 = numbers(&q0, "q0")?;
        let mut ctrl =
            RcmController::new(robot.chain.clone(), q0, config).map_err(|e| refused(&e))?;
        if let Some(p) = rcm_point {
            ctrl = ctrl
                .with_rcm_point(p, max_offset)
                .map_err(|e| refused(&e))?;
        }
        Ok(Self {
            state: Mutex::new(State { ctrl, last: None }),
        })
    }

    /// One control step from `q` toward the command `u`: the next joint
    /// values. When the controller halts (a singularity, a joint limit) it
    /// returns `q` unchanged and `fault` says why.
    fn step<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
        u: PyArrayLike1<'_, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = numbers(&q, "q")?;
        let cmd = command(&u)?;
        let mut next = vec![0.0; q.len()];
        let mut st = self.state()?;
        let step = st.ctrl.step(q, &cmd, &mut next).map_err(|e| refused(&e))?;
        st.last = Some(step);
        Ok(to_array1(py, &next))
    }

    /// The pose `x_d = x_rcm r_x(u_α) r_y(u_β) r_z(u_γ) t_z(u_z)` the
    /// command `u` asks for (Eq. 3.1).
    fn reference(&self, u: PyArrayLike1<'_, f64, AllowTypeChange>) -> PyResult<Dq> {
        Ok(Dq(self.state()?.ctrl.reference(&command(&u)?).into_inner()))
    }

    /// The trocar frame `x_rcm`.
    #[getter]
    fn rcm_pose(&self) -> PyResult<Dq> {
        Ok(Dq(self.state()?.ctrl.rcm_pose().into_inner()))
    }

    /// Why the controller halted (latched until `reset()`), or None.
    #[getter]
    fn fault(&self) -> PyResult<Option<String>> {
        Ok(self.state()?.ctrl.fault().map(ToString::to_string))
    }

    /// Clears a halt and the interpolation in progress.
    fn reset(&self) -> PyResult<()> {
        self.state()?.ctrl.reset();
        Ok(())
    }

    /// What the last step did, or None before the first: `error` (e(k)
    /// toward the pose tracked), `error_to_commanded`, `sigma_min`,
    /// `kappa`, `rcm_error` (m, of the pose the step started from),
    /// `new_reference`, `path_position` ((m, N + 1) or None), `limit_scale`,
    /// `fault` (str or None).
    #[getter]
    fn last<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let st = self.state()?;
        let Some(s) = &st.last else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("error", s.report.error_norm)?;
        d.set_item("error_to_commanded", s.error_to_commanded)?;
        d.set_item("sigma_min", s.report.sigma_min)?;
        d.set_item("kappa", s.report.kappa)?;
        d.set_item("rcm_error", s.rcm_error)?;
        d.set_item("new_reference", s.new_reference)?;
        d.set_item("path_position", s.path_position)?;
        d.set_item("limit_scale", s.report.limit_scale)?;
        d.set_item("fault", s.fault.as_ref().map(ToString::to_string))?;
        Ok(Some(d))
    }
}

/// The singular-value inverse a pose controller uses: `"pinv"`
/// (Moore–Penrose), `"damped"` (`damping` = α², Eq. 2.23) or `"filtered"`
/// (`alpha_max2`, `beta2`, `threshold`, Eqs. 2.24–2.25).
fn inverse(
    kind: &str,
    damping: f64,
    filtered: (f64, f64, f64),
) -> PyResult<Box<dyn trocar_control::Inverse>> {
    use trocar_control::{Damped, Filtered, MoorePenrose};
    Ok(match kind {
        "pinv" => Box::new(MoorePenrose),
        "damped" => Box::new(Damped::new(damping).map_err(|e| refused(&e))?),
        "filtered" => {
            Box::new(Filtered::new(filtered.0, filtered.1, filtered.2).map_err(|e| refused(&e))?)
        }
        other => {
            return Err(TrocarError::new_err(format!(
                "inverse = {other:?}: \"pinv\", \"damped\" or \"filtered\""
            )));
        }
    })
}

/// A pose controller of thesis chapter 2: `θ̇ = K A^inv e` with
/// `error = "subtractive"` (`A = J`, `e = vec8(x_d − x)`, Eqs. 2.18/2.19)
/// or `"invariant"` (`A = N = H⁻(x_d) C8 J`, `e = vec8(1 − x* x_d)`), and
/// the inverse `"pinv"`, `"damped"` or `"filtered"`.
#[pyclass(name = "PoseController", module = "trocar", frozen)]
pub struct PoseController {
    state: Mutex<(
        trocar_control::PoseController,
        Option<trocar_control::StepReport>,
    )>,
}

#[pymethods]
impl PoseController {
    /// `PoseController(robot, gain=1.0, error="invariant", inverse="pinv",
    /// damping=0.01, alpha_max2=0.1, beta2=0.01, threshold=0.1)`.
    #[new]
    #[pyo3(signature = (
        robot, gain = 1.0, error = "invariant", inverse = "pinv", damping = 0.01,
        alpha_max2 = 0.1, beta2 = 0.01, threshold = 0.1
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        robot: &Robot,
        gain: f64,
        error: &str,
        inverse: &str,
        damping: f64,
        alpha_max2: f64,
        beta2: f64,
        threshold: f64,
    ) -> PyResult<Self> {
        use trocar_control::PoseError;
        let error = match error {
            "subtractive" => PoseError::Subtractive,
            "invariant" => PoseError::Invariant,
            other => {
                return Err(TrocarError::new_err(format!(
                    "error = {other:?}: \"subtractive\" or \"invariant\""
                )));
            }
        };
        let inv = self::inverse(inverse, damping, (alpha_max2, beta2, threshold))?;
        let c = trocar_control::PoseController::new(robot.chain.clone(), error, gain, inv)
            .map_err(|e| refused(&e))?;
        Ok(Self {
            state: Mutex::new((c, None)),
        })
    }

    /// The joint velocity the law asks for at `q` toward the pose `xd` (no
    /// limits applied).
    fn velocity<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
        xd: &Dq,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        use trocar_control::Controller;
        let (q, xd) = q_and_pose(&q, xd)?;
        let mut out = vec![0.0; q.len()];
        let mut st = lock(&self.state)?;
        let r = st.0.velocity(q, &xd, &mut out).map_err(|e| refused(&e))?;
        st.1 = Some(r);
        Ok(to_array1(py, &out))
    }

    /// One step `θ + T θ̇`, the step scaled as a whole to the joints'
    /// velocity and position limits.
    #[pyo3(signature = (q, xd, period = 1.0))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
        xd: &Dq,
        period: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        use trocar_control::Controller;
        let (q, xd) = q_and_pose(&q, xd)?;
        let mut out = vec![0.0; q.len()];
        let mut st = lock(&self.state)?;
        let r =
            st.0.step(q, &xd, period, &mut out)
                .map_err(|e| refused(&e))?;
        st.1 = Some(r);
        Ok(to_array1(py, &out))
    }

    /// What the last call did: `error`, `sigma_min`, `kappa`,
    /// `damping_active`, `peak_velocity`, `limit_scale`; None before one.
    #[getter]
    fn last<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let st = lock(&self.state)?;
        let Some(r) = &st.1 else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("error", r.error_norm)?;
        d.set_item("sigma_min", r.sigma_min)?;
        d.set_item("kappa", r.kappa)?;
        d.set_item("damping_active", r.damping_active)?;
        d.set_item("peak_velocity", r.peak_velocity)?;
        d.set_item("limit_scale", r.limit_scale)?;
        Ok(Some(d))
    }
}

/// The constrained camera controller ([docs/qp.md](../docs/qp.md)): each
/// step solves a QP for the joint velocity toward a pose, with the RCM as
/// a vector-field inequality (the shaft within `rcm_radius` of the trocar
/// point) and the joint limits.
#[pyclass(name = "QpCameraController", module = "trocar", frozen)]
pub struct QpCameraController {
    state: Mutex<(trocar_control::qp::QpController, Option<QpLast>)>,
}

/// What the last QP step did.
struct QpLast {
    error: f64,
    rcm_error: f64,
    solution: Vec<f64>,
    iterations: u32,
    step_scale: f64,
    fault: Option<String>,
}

#[pymethods]
impl QpCameraController {
    /// `QpCameraController(robot, q0, gain=30.0, damping=1e-4, period=0.01,
    /// rcm_radius=5e-4, vfi_gain=10.0, objective="invariant", solver=
    /// "active-set", rcm_point=None, max_offset=0.002)`; the trocar is the
    /// effector origin at `q0` (or `rcm_point`). `objective="pose"` is DQ
    /// Robotics' `DQ_ClassicQPController` program; `solver="clarabel"`
    /// solves every step with Clarabel.
    #[new]
    #[pyo3(signature = (
        robot, q0, gain = 30.0, damping = 1e-4, period = 0.01, rcm_radius = 5e-4,
        vfi_gain = 10.0, objective = "invariant", solver = "active-set",
        rcm_point = None, max_offset = 0.002
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        robot: &Robot,
        q0: PyArrayLike1<'_, f64, AllowTypeChange>,
        gain: f64,
        damping: f64,
        period: f64,
        rcm_radius: f64,
        vfi_gain: f64,
        objective: &str,
        solver: &str,
        rcm_point: Option<[f64; 3]>,
        max_offset: f64,
    ) -> PyResult<Self> {
        use trocar_control::qp::{QpConfig, QpController, QpObjective, QpSolver};
        let objective = match objective {
            "invariant" => QpObjective::Invariant,
            "pose" => QpObjective::Pose,
            other => {
                return Err(TrocarError::new_err(format!(
                    "objective = {other:?}: \"invariant\" or \"pose\""
                )));
            }
        };
        let solver = match solver {
            "active-set" => QpSolver::ActiveSet,
            "clarabel" => QpSolver::Clarabel,
            other => {
                return Err(TrocarError::new_err(format!(
                    "solver = {other:?}: \"active-set\" or \"clarabel\""
                )));
            }
        };
        let config = QpConfig {
            objective,
            solver,
            gain,
            damping,
            period,
            rcm_radius,
            vfi_gain,
            ..QpConfig::default()
        };
        let q0 = numbers(&q0, "q0")?;
        let mut c = QpController::new(robot.chain.clone(), q0, config).map_err(|e| refused(&e))?;
        if let Some(p) = rcm_point {
            c = c.with_rcm_point(p, max_offset).map_err(|e| refused(&e))?;
        }
        Ok(Self {
            state: Mutex::new((c, None)),
        })
    }

    /// One step from `q` toward the pose `xd`: the next joint values. When
    /// the constraints admit no motion the arm holds (`q` back, `fault`
    /// set in `last`).
    fn step<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLike1<'_, f64, AllowTypeChange>,
        xd: &Dq,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, xd) = q_and_pose(&q, xd)?;
        let mut next = vec![0.0; q.len()];
        let mut st = lock(&self.state)?;
        match st.0.step(q, &xd, &mut next) {
            Ok(s) => {
                st.1 = Some(QpLast {
                    error: s.error,
                    rcm_error: s.rcm_error,
                    solution: s.solution,
                    iterations: s.iterations,
                    step_scale: s.step_scale,
                    fault: None,
                });
            }
            Err(e @ trocar_control::Error::Infeasible { .. }) => {
                st.1 = Some(QpLast {
                    error: f64::NAN,
                    rcm_error: f64::NAN,
                    solution: Vec::new(),
                    iterations: 0,
                    step_scale: 0.0,
                    fault: Some(e.to_string()),
                });
            }
            Err(e) => return Err(refused(&e)),
        }
        Ok(to_array1(py, &next))
    }

    /// The trocar point, m.
    #[getter]
    fn rcm_point(&self) -> PyResult<[f64; 3]> {
        let st = lock(&self.state)?;
        Ok(st.0.rcm_point())
    }

    /// What the last step did: `error`, `rcm_error` (m), `solution` (the
    /// program's q̇ before the exact check), `iterations` (Clarabel's; 0 for
    /// the active-set solver), `step_scale`, `fault`; None before one.
    #[getter]
    fn last<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let st = lock(&self.state)?;
        let Some(l) = &st.1 else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("error", l.error)?;
        d.set_item("rcm_error", l.rcm_error)?;
        d.set_item("solution", to_array1(py, &l.solution))?;
        d.set_item("iterations", l.iterations)?;
        d.set_item("step_scale", l.step_scale)?;
        d.set_item("fault", l.fault.clone())?;
        Ok(Some(d))
    }
}

/// `e(k) = ‖vec8(1 − x* x_d)‖` (Eq. 3.2's error, on the nearest cover).
#[pyfunction]
fn camera_error(x: &Dq, xd: &Dq) -> PyResult<f64> {
    Ok(trocar_control::rcm::camera_error(
        &pose(x, "x")?,
        &pose(xd, "xd")?,
    ))
}

/// The distance from the point `p` (m) to the effector's z axis (the
/// shaft) of the pose `x`: the RCM error.
#[pyfunction]
fn rcm_error(x: &Dq, p: [f64; 3]) -> PyResult<f64> {
    Ok(trocar_control::rcm::rcm_error(&pose(x, "x")?, p))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RcmCameraController>()?;
    m.add_class::<PoseController>()?;
    m.add_class::<QpCameraController>()?;
    m.add_function(wrap_pyfunction!(camera_error, m)?)?;
    m.add_function(wrap_pyfunction!(rcm_error, m)?)?;
    Ok(())
}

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
        self.state.lock().map_err(|_| {
            TrocarError::new_err("the controller failed in another thread; make a new one")
        })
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
        let q = numbers(&q, "q")?;
        let xd = pose(xd, "xd")?;
        let mut out = vec![0.0; q.len()];
        let mut st = self
            .state
            .lock()
            .map_err(|_| TrocarError::new_err("poisoned"))?;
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
        let q = numbers(&q, "q")?;
        let xd = pose(xd, "xd")?;
        let mut out = vec![0.0; q.len()];
        let mut st = self
            .state
            .lock()
            .map_err(|_| TrocarError::new_err("poisoned"))?;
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
        let st = self
            .state
            .lock()
            .map_err(|_| TrocarError::new_err("poisoned"))?;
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

/// Options of one experiment, taken from `kwargs` by name; any other
/// name is an error listing the ones there are.
struct Options<'a, 'py> {
    experiment: &'a str,
    given: Option<&'a Bound<'py, PyDict>>,
    known: &'a [&'a str],
}

impl<'py> Options<'_, 'py> {
    fn check(&self) -> PyResult<()> {
        let Some(d) = self.given else { return Ok(()) };
        for k in d.keys() {
            let k: String = k.extract()?;
            if !self.known.contains(&k.as_str()) {
                return Err(TrocarError::new_err(format!(
                    "experiment {:?} has no option {k:?} (its options: {:?})",
                    self.experiment, self.known
                )));
            }
        }
        Ok(())
    }

    fn get<T: pyo3::conversion::FromPyObjectOwned<'py>>(
        &self,
        name: &str,
        default: T,
    ) -> PyResult<T> {
        match self.given.map(|d| d.get_item(name)).transpose()?.flatten() {
            Some(v) => v.extract::<T>().map_err(|e| {
                let e: PyErr = e.into();
                TrocarError::new_err(format!("{}: option {name}: {e}", self.experiment))
            }),
            None => Ok(default),
        }
    }

    fn positive(&self, name: &str, default: f64, min: f64) -> PyResult<f64> {
        let v: f64 = self.get(name, default)?;
        if v.is_finite() && v >= min {
            Ok(v)
        } else {
            Err(TrocarError::new_err(format!(
                "{}: {name} = {v}: a finite number ≥ {min}",
                self.experiment
            )))
        }
    }
}

fn evasion(gain: f64, numeric: bool) -> Option<trocar_control::Evasion> {
    (gain > 0.0).then_some(trocar_control::Evasion {
        measure: trocar_control::Measure::InverseKappa,
        gradient: if numeric {
            trocar_control::Gradient::Numeric
        } else {
            trocar_control::Gradient::Analytic
        },
        desired: 1.0,
        gain,
    })
}

/// The thesis experiments, with the data `trocar experiment NAME --json`
/// prints, as dicts and lists, and the same defaults. Robot files come from
/// `robots_dir` (run from the repository's root, or give it).
///
/// - `"controllers"` (§2.5): `robot`, `target` ("printed"/"stretched"),
///   `limits`, `max_time`;
/// - `"rcm-interpolation"` (§3.3): `robot`, `n` (the N values);
/// - `"helix"` (§3.4): `gain`, `evasion`, `numeric_gradient`,
///   `singularity_threshold`;
/// - `"target-task"` (§3.5): `gain`, `evasion`, `numeric_gradient`, `rate`,
///   `seed`, `start`;
/// - `"rcm-qp"`: no options.
#[pyfunction]
#[pyo3(signature = (name, robots_dir = std::path::PathBuf::from("workspaces/robots"), **options))]
fn experiment<'py>(
    py: Python<'py>,
    name: &str,
    robots_dir: std::path::PathBuf,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    use trocar_experiments::{controllers, qp, rcm, target_task};
    let load = |file: &str| {
        let p = robots_dir.join(file);
        trocar_kinematics::load_robot(&p, None, None).map_err(|e| {
            TrocarError::new_err(format!(
                "{e} (run from the repository's root, or give robots_dir=…)"
            ))
        })
    };
    let opts = |known: &'static [&'static str]| Options {
        experiment: name,
        given: options,
        known,
    };
    let robot_or = |o: &Options<'_, 'py>, file: &str| -> PyResult<trocar_kinematics::SerialChain> {
        match o.given.map(|d| d.get_item("robot")).transpose()?.flatten() {
            Some(r) => Ok(r.cast::<Robot>()?.get().chain.clone()),
            None => load(file),
        }
    };
    let json = match name {
        "controllers" => {
            let o = opts(&["robot", "target", "limits", "max_time"]);
            o.check()?;
            let chain = robot_or(&o, "schunk-lwa3.toml")?;
            let target = match o.get("target", "printed".to_string())?.as_str() {
                "printed" => controllers::Target::Printed,
                "stretched" => controllers::Target::Stretched,
                other => {
                    return Err(TrocarError::new_err(format!(
                        "controllers: target = {other:?}: \"printed\" or \"stretched\""
                    )));
                }
            };
            let setup = controllers::Options {
                target,
                limits: o.get("limits", true)?,
                max_time: o.positive("max_time", 60.0, f64::MIN_POSITIVE)?,
            };
            serde_json::to_string(&controllers::run(&chain, &setup).map_err(|e| refused(&e))?)
        }
        "rcm-interpolation" => {
            let o = opts(&["robot", "n"]);
            o.check()?;
            let chain = robot_or(&o, "schunk-lwa3-endoscope.toml")?;
            let ns: Vec<usize> = o.get("n", rcm::SECTION_3_3_N.to_vec())?;
            let outcome = rcm::interpolation(&chain, &rcm::LWA3_START, &ns, 200_000)
                .map_err(|e| refused(&e))?;
            serde_json::to_string(&outcome)
        }
        "helix" => {
            let o = opts(&["gain", "evasion", "numeric_gradient", "singularity_threshold"]);
            o.check()?;
            let settings = rcm::HelixSettings {
                gain: o.positive("gain", 0.3, f64::MIN_POSITIVE)?,
                evasion: evasion(o.positive("evasion", 0.0, 0.0)?, o.get("numeric_gradient", false)?),
                singularity_threshold: o.positive("singularity_threshold", 1e-3, 0.0)?,
            };
            let lwa3 = load("schunk-lwa3-endoscope.toml")?;
            let panda = load("franka-panda-endoscope.toml")?;
            serde_json::to_string(
                &rcm::helix_outcome(&lwa3, &panda, &settings).map_err(|e| refused(&e))?,
            )
        }
        "target-task" => {
            let o = opts(&["gain", "evasion", "numeric_gradient", "rate", "seed", "start"]);
            o.check()?;
            let d = target_task::Setup::default();
            let setup = target_task::Setup {
                gain: o.positive("gain", d.gain, f64::MIN_POSITIVE)?,
                evasion_gain: o.positive("evasion", d.evasion_gain, 0.0)?,
                numeric_gradient: o.get("numeric_gradient", d.numeric_gradient)?,
                rate_hz: o.positive("rate", d.rate_hz, f64::MIN_POSITIVE)?,
                seed: o.get("seed", d.seed)?,
                ..d
            };
            let chain = load("schunk-lwa3-endoscope.toml")?;
            let start: Vec<f64> = o.get("start", target_task::START.to_vec())?;
            chain
                .check_within_limits(&start)
                .map_err(|e| TrocarError::new_err(format!("target-task: start: {e}")))?;
            serde_json::to_string(
                &target_task::run(&chain, &start, &setup).map_err(|e| refused(&e))?,
            )
        }
        "rcm-qp" => {
            opts(&[]).check()?;
            let lwa3 = load("schunk-lwa3-endoscope.toml")?;
            let panda = load("franka-panda-endoscope.toml")?;
            serde_json::to_string(&qp::outcome(&lwa3, &panda).map_err(|e| refused(&e))?)
        }
        other => {
            return Err(TrocarError::new_err(format!(
                "no experiment {other:?}: \"controllers\", \"rcm-interpolation\", \"helix\", \"target-task\" or \"rcm-qp\""
            )));
        }
    }
    .map_err(|e| refused(&e))?;
    py.import("json")?.call_method1("loads", (json,))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RcmCameraController>()?;
    m.add_class::<PoseController>()?;
    m.add_function(wrap_pyfunction!(camera_error, m)?)?;
    m.add_function(wrap_pyfunction!(rcm_error, m)?)?;
    m.add_function(wrap_pyfunction!(experiment, m)?)?;
    Ok(())
}

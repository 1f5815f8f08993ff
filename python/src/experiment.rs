//! `trocar.experiment`: the thesis experiments with the data and the
//! defaults of `trocar experiment NAME --json`.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::TrocarError;
use crate::robot::Robot;

fn refused(e: &impl std::fmt::Display) -> PyErr {
    TrocarError::new_err(e.to_string())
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
            let o = opts(&["robot", "n", "switch", "reading"]);
            o.check()?;
            let chain = robot_or(&o, "schunk-lwa3-endoscope.toml")?;
            let ns: Vec<usize> = o.get("n", rcm::SECTION_3_3_N.to_vec())?;
            let switch = match o.get("switch", "same".to_string())?.as_str() {
                "same" => trocar_control::rcm::ReferenceSwitch::Same,
                "next" => trocar_control::rcm::ReferenceSwitch::Next,
                other => {
                    return Err(TrocarError::new_err(format!(
                        "rcm-interpolation: switch = {other:?}: \"same\" or \"next\""
                    )));
                }
            };
            let reading = match o.get("reading", "printed".to_string())?.as_str() {
                "printed" => rcm::Reading::Printed,
                "swapped" => rcm::Reading::Swapped,
                "both-y" => rcm::Reading::BothY,
                other => {
                    return Err(TrocarError::new_err(format!(
                        "rcm-interpolation: reading = {other:?}: \"printed\", \"swapped\" or \"both-y\""
                    )));
                }
            };
            let outcome =
                rcm::interpolation_variant(&chain, &rcm::LWA3_START, &ns, 200_000, switch, reading)
                    .map_err(|e| refused(&e))?;
            serde_json::to_string(&outcome)
        }
        "helix" => {
            let o = opts(&["gain", "evasion", "numeric_gradient", "singularity_threshold", "lwa3_start"]);
            o.check()?;
            let start: Vec<f64> = o.get("lwa3_start", rcm::LWA3_START.to_vec())?;
            let settings = rcm::HelixSettings {
                gain: o.positive("gain", 0.3, f64::MIN_POSITIVE)?,
                evasion: evasion(o.positive("evasion", 0.0, 0.0)?, o.get("numeric_gradient", false)?),
                singularity_threshold: o.positive("singularity_threshold", 1e-3, 0.0)?,
            };
            let lwa3 = load("schunk-lwa3-endoscope.toml")?;
            let panda = load("franka-panda-endoscope.toml")?;
            serde_json::to_string(
                &rcm::helix_outcome_from(&lwa3, &panda, &settings, &start)
                    .map_err(|e| refused(&e))?,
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
    m.add_function(wrap_pyfunction!(experiment, m)?)
}

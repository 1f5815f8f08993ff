//! `trocar.Workspace`: a workspace run in this process on its own clock,
//! stepped from Python — the same plugins, supervisors and loop as
//! `trocar run` ([`trocar_runtime::Session`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pyo3::exceptions::PyFileNotFoundError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use trocar_runtime::{RunOptions, RunReport, Session};

use crate::TrocarError;

fn refused(e: impl std::fmt::Display) -> PyErr {
    TrocarError::new_err(e.to_string())
}

/// The messages of one recorded key: the publication count last seen and
/// each new message as JSON text.
#[derive(Default)]
struct Recorded {
    seen: u64,
    messages: Vec<String>,
}

/// A workspace file loaded, checked and created in this process, on the
/// simulated clock (or the wall clock if the file says so), stepped by
/// Python. Use it as a context manager, or `close()` it: that ends the
/// run as `trocar run` ends it (every sink closes its files).
#[pyclass(name = "Workspace", module = "trocar", unsendable)]
pub struct Workspace {
    session: Option<Session>,
    report: Option<RunReport>,
    name: String,
    run_dir: PathBuf,
    recorded: BTreeMap<String, Recorded>,
}

impl Workspace {
    fn session(&mut self) -> PyResult<&mut Session> {
        self.session
            .as_mut()
            .ok_or_else(|| TrocarError::new_err("the workspace is closed"))
    }

    /// `port` as a full bus key: `instance/port` in this workspace, or a
    /// key given whole (`trocar/<workspace>/…`).
    fn key(&self, port: &str) -> String {
        if port.starts_with("trocar/") {
            port.to_string()
        } else {
            format!("trocar/{}/{port}", self.name)
        }
    }

    fn record(&mut self) {
        let Some(s) = &self.session else { return };
        for (key, r) in &mut self.recorded {
            if let Some((bytes, seq)) = s.latest(key)
                && seq != r.seen
            {
                r.seen = seq;
                if let Ok(v) = trocar_msg::json::to_json(bytes) {
                    r.messages.push(v.to_string());
                }
            }
        }
    }

    fn unknown_key(&self, s: &Session, key: &str) -> PyErr {
        let near: Vec<String> = s
            .keys()
            .into_iter()
            .filter(|k| {
                k.rsplit('/').next() == key.rsplit('/').next()
                    || k.split('/').nth(2) == key.split('/').nth(2)
            })
            .collect();
        TrocarError::new_err(format!(
            "no key {key} in workspace {} (similar: {near:?}; all: Workspace.keys())",
            self.name
        ))
    }
}

fn run_dir_for(runs: &Path, name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut dir = runs.join(format!("{name}-py-{secs}"));
    let mut k = 1;
    while dir.exists() {
        dir = runs.join(format!("{name}-py-{secs}-{k}"));
        k += 1;
    }
    dir
}

fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

#[pymethods]
impl Workspace {
    /// `Workspace(path, drive=(), duration=None, runs_dir="runs",
    /// plugin_dirs=(), record=())`: loads and checks the file as `trocar
    /// run` does and creates every instance; nothing is stepped yet.
    ///
    /// `drive` names instances Python speaks for: they are created but not
    /// stepped, and `publish` sends their messages, which the supervisors
    /// take as from the source the workspace binds. `record` names keys
    /// (`instance/port`) whose every message `history` returns. Plugins are
    /// found in `plugin_dirs`, the file's `plugin_dirs` and
    /// `$TROCAR_PLUGIN_PATH` (`cargo build --release` puts them in
    /// `target/release`).
    #[new]
    #[pyo3(signature = (path, drive = Vec::new(), duration = None, runs_dir = PathBuf::from("runs"), plugin_dirs = Vec::new(), record = Vec::new()))]
    fn py_new(
        path: PathBuf,
        drive: Vec<String>,
        duration: Option<f64>,
        runs_dir: PathBuf,
        plugin_dirs: Vec<PathBuf>,
        record: Vec<String>,
    ) -> PyResult<Self> {
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "no workspace file at {}",
                path.display()
            )));
        }
        if let Some(d) = duration
            && !(d.is_finite() && d > 0.0 && d <= 1e7)
        {
            return Err(TrocarError::new_err(format!(
                "duration = {d}: a positive number of seconds, at most 1e7"
            )));
        }
        let mut ws = trocar_runtime::Workspace::load(&path).map_err(refused)?;
        ws.plugin_dirs.extend(plugin_dirs);
        if duration.is_some() {
            ws.duration_s = duration;
        }
        for d in &drive {
            if !ws.instances.iter().any(|i| &i.name == d) {
                let names: Vec<&str> = ws.instances.iter().map(|i| i.name.as_str()).collect();
                return Err(TrocarError::new_err(format!(
                    "drive: no instance `{d}` in {} (its instances: {names:?})",
                    path.display()
                )));
            }
        }
        let name = ws.name.clone();
        let checked = trocar_runtime::check(ws).map_err(refused)?;
        let run_dir = run_dir_for(&runs_dir, &name);
        let prepared = trocar_runtime::prepare(checked, &run_dir).map_err(refused)?;
        let mut opts = RunOptions::new(run_dir.clone());
        opts.duration_s = duration;
        opts.replay = drive.into_iter().map(|d| (d, Vec::new())).collect();
        let session = prepared.start(&opts);
        let mut me = Self {
            session: Some(session),
            report: None,
            name,
            run_dir,
            recorded: BTreeMap::new(),
        };
        for port in record {
            let key = me.key(&port);
            if let Some(s) = &me.session
                && s.latest(&key).is_none()
            {
                return Err(me.unknown_key(s, &key));
            }
            me.recorded.insert(key, Recorded::default());
        }
        Ok(me)
    }

    /// The workspace's name.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// Where the run's logs go.
    #[getter]
    fn run_dir(&self) -> PathBuf {
        self.run_dir.clone()
    }

    /// Cycles run so far.
    #[getter]
    fn cycle(&mut self) -> PyResult<u64> {
        Ok(self.session()?.cycles())
    }

    /// The run's length in cycles.
    #[getter]
    fn total_cycles(&mut self) -> PyResult<u64> {
        Ok(self.session()?.total_cycles())
    }

    /// The run's time: cycles run × the period, s.
    #[getter]
    fn time(&mut self) -> PyResult<f64> {
        let s = self.session()?;
        #[allow(clippy::cast_precision_loss)]
        Ok((s.cycles() * s.period_ns()) as f64 * 1e-9)
    }

    /// Whether the run has reached its length.
    #[getter]
    fn done(&mut self) -> PyResult<bool> {
        let s = self.session()?;
        Ok(s.cycles() >= s.total_cycles())
    }

    /// Runs `n` cycles (fewer at the run's end); returns how many ran.
    #[pyo3(signature = (n = 1))]
    fn step(&mut self, n: u64) -> PyResult<u64> {
        let mut ran = 0;
        for _ in 0..n {
            if !self.session()?.step(&mut |_| {}) {
                break;
            }
            ran += 1;
            self.record();
        }
        Ok(ran)
    }

    /// Runs for `duration` seconds of run time, or to the run's end.
    #[pyo3(signature = (duration = None))]
    fn run(&mut self, duration: Option<f64>) -> PyResult<u64> {
        let s = self.session()?;
        let n = match duration {
            None => s.total_cycles(),
            Some(d) if d.is_finite() && d >= 0.0 => {
                #[allow(
                    clippy::cast_possible_truncation,
                    clippy::cast_sign_loss,
                    clippy::cast_precision_loss
                )]
                let n = (d * 1e9 / s.period_ns() as f64).round() as u64;
                n
            }
            Some(d) => {
                return Err(TrocarError::new_err(format!(
                    "run(duration = {d}): a number of seconds ≥ 0"
                )));
            }
        };
        self.step(n)
    }

    /// Every key of the workspace's bus.
    fn keys(&mut self) -> PyResult<Vec<String>> {
        Ok(self.session()?.keys())
    }

    /// The latest message on `port` (`instance/port`, e.g.
    /// `"tracker/metrics"`) as a dict, or None before the first.
    fn latest<'py>(&mut self, py: Python<'py>, port: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        let key = self.key(port);
        let s = self
            .session
            .as_ref()
            .ok_or_else(|| TrocarError::new_err("the workspace is closed"))?;
        let Some((bytes, seq)) = s.latest(&key) else {
            return Err(self.unknown_key(s, &key));
        };
        if seq == 0 {
            return Ok(None);
        }
        let v = trocar_msg::json::to_json(bytes).map_err(refused)?;
        json_loads(py, &v.to_string()).map(Some)
    }

    /// Every message on a key named in `record`, in order, as dicts.
    fn history<'py>(&self, py: Python<'py>, port: &str) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let key = self.key(port);
        let r = self.recorded.get(&key).ok_or_else(|| {
            TrocarError::new_err(format!(
                "{key} is not recorded; name it in Workspace(..., record=[\"{port}\"])"
            ))
        })?;
        r.messages.iter().map(|m| json_loads(py, m)).collect()
    }

    /// Publishes `message` (a dict as `latest` returns them; `time_ns`
    /// defaults to the next cycle's time) on `port` (`instance/port`) of an
    /// instance named in `drive`, in its place of the next cycle.
    fn publish(&mut self, py: Python<'_>, port: &str, message: &Bound<'_, PyDict>) -> PyResult<()> {
        let (instance, out) = port.split_once('/').ok_or_else(|| {
            TrocarError::new_err(format!("publish({port:?}): write instance/port"))
        })?;
        let s = self.session()?;
        let Some(t) = s.output_type(instance, out) else {
            return Err(TrocarError::new_err(format!(
                "publish: `{instance}` has no output `{out}`"
            )));
        };
        let text: String = py
            .import("json")?
            .call_method1("dumps", (message,))?
            .extract()?;
        let mut v: serde_json::Value = serde_json::from_str(&text).map_err(refused)?;
        if v.get("time_ns").is_none()
            && let Some(o) = v.as_object_mut()
        {
            o.insert("time_ns".into(), (s.cycles() * s.period_ns()).into());
        }
        let bytes = trocar_msg::json::from_json(t, &v).map_err(|e| {
            TrocarError::new_err(format!(
                "publish({port:?}): not a {}: {e}",
                trocar_msg::type_name(t)
            ))
        })?;
        s.inject(instance, out, bytes).map_err(refused)
    }

    /// Each robot's supervisor state (`"ENGAGED"`, `"HOLD"`, …), by robot.
    fn states(&mut self) -> PyResult<BTreeMap<String, String>> {
        Ok(self
            .session()?
            .safety_states()
            .into_iter()
            .map(|(r, s)| (r, s.name().to_string()))
            .collect())
    }

    /// One robot's supervisor state.
    fn state(&mut self, robot: &str) -> PyResult<String> {
        let states = self.states()?;
        states.get(robot).cloned().ok_or_else(|| {
            TrocarError::new_err(format!(
                "no robot `{robot}` (the workspace's: {:?})",
                states.keys().collect::<Vec<_>>()
            ))
        })
    }

    /// Ends the run (as `trocar run` ends it) and returns its summary:
    /// `cycles`, `time_s`, `run_dir`, `metrics` (the last Metrics of each
    /// key), `safety` (robot → final state), `faults`. Closing twice
    /// returns the same summary.
    fn close<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        if let Some(s) = self.session.take() {
            self.report = Some(s.finish());
        }
        let r = self
            .report
            .as_ref()
            .ok_or_else(|| TrocarError::new_err("the workspace was never run"))?;
        let d = PyDict::new(py);
        d.set_item("cycles", r.cycles)?;
        d.set_item("time_s", r.time_s)?;
        d.set_item("run_dir", r.run_dir.clone())?;
        let metrics = PyDict::new(py);
        for (k, values) in &r.metrics {
            let m = PyDict::new(py);
            for (name, v) in values {
                m.set_item(name, v)?;
            }
            metrics.set_item(k, m)?;
        }
        d.set_item("metrics", metrics)?;
        let safety = PyDict::new(py);
        for s in &r.safety {
            safety.set_item(&s.robot, s.state.name())?;
        }
        d.set_item("safety", safety)?;
        let faults: Vec<(String, f64, String)> = r
            .faults
            .iter()
            .map(|f| (f.instance.clone(), f.time_s, f.reason.clone()))
            .collect();
        d.set_item("faults", faults)?;
        Ok(d)
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(
        &mut self,
        py: Python<'_>,
        _args: &Bound<'_, pyo3::types::PyTuple>,
    ) -> PyResult<bool> {
        self.close(py)?;
        Ok(false)
    }

    fn __repr__(&self) -> String {
        match &self.session {
            Some(s) => format!(
                "Workspace({:?}, cycle {} of {})",
                self.name,
                s.cycles(),
                s.total_cycles()
            ),
            None => format!("Workspace({:?}, closed)", self.name),
        }
    }
}

impl Drop for Workspace {
    fn drop(&mut self) {
        // An unclosed workspace still ends its run: sinks close their files.
        if let Some(s) = self.session.take() {
            let _ = s.finish();
        }
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Workspace>()
}

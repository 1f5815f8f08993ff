#![doc = include_str!("../README.md")]

#[expect(
    unsafe_code,
    reason = "the fmi2* C entry points; every block has a SAFETY line"
)]
#[allow(non_snake_case, reason = "the FMI standard's function names")]
pub mod ffi;

use std::path::{Path, PathBuf};

use serde::Deserialize;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController};
use trocar_fmi::package::camera_rcm::{Layout, REAL_PARAMETERS, SETTINGS_FILE};
use trocar_kinematics::SerialChain;

/// `resources/trocar-camera-rcm.toml`, written by `trocar fmu export`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SettingsFile {
    guid: String,
    robot: String,
    base_link: Option<String>,
    tip_link: Option<String>,
    initial_joints: Vec<f64>,
    gain: f64,
    period: f64,
    interpolation_points: u32,
    interpolation_threshold: f64,
    step_tolerance: f64,
    singularity_threshold: f64,
}

/// Where the instance is in the FMI 2.0 state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Step,
    Terminated,
    Failed,
}

/// One instance of the exported controller.
#[derive(Debug)]
pub struct Controller {
    chain: SerialChain,
    layout: Layout,
    reals: Vec<f64>,
    interpolation_points: i32,
    ctrl: Option<RcmController>,
    phase: Phase,
    next: Vec<f64>,
    /// The communication point reached (FMI 3.0's `time`).
    time: f64,
}

/// Turns `file:///a%20b/` into `/a b/`.
fn uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let rest = uri
        .strip_prefix("file://")
        .ok_or_else(|| format!("resource location {uri:?} is not a file:// URI"))?;
    // "file://localhost/x" and "file:///x" both name /x.
    let rest = rest.strip_prefix("localhost").unwrap_or(rest);
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).unwrap_or("");
            if let Ok(b) = u8::from_str_radix(hex, 16) {
                out.push(b);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8(out)
        .map(PathBuf::from)
        .map_err(|_| format!("resource location {uri:?} is not UTF-8 once decoded"))
}

impl Controller {
    /// Reads the settings and the robot from `resources`, checking the guid.
    fn new(guid: &str, resources: &Path) -> Result<Self, String> {
        let file = resources.join(SETTINGS_FILE);
        let text = std::fs::read_to_string(&file).map_err(|e| {
            format!(
                "{}: {e} (was this FMU made by `trocar fmu export`?)",
                file.display()
            )
        })?;
        let s: SettingsFile =
            toml::from_str(&text).map_err(|e| format!("{}: {e}", file.display()))?;
        if s.guid != guid {
            return Err(format!(
                "guid {guid} is not this FMU's ({}): the modelDescription.xml belongs to another export",
                s.guid
            ));
        }
        let chain = trocar_kinematics::load_robot(
            &resources.join(&s.robot),
            s.base_link.as_deref(),
            s.tip_link.as_deref(),
        )
        .map_err(|e| e.to_string())?;
        let n = u32::try_from(chain.dof()).map_err(|_| "too many joints".to_string())?;
        if s.initial_joints.len() != chain.dof() {
            return Err(format!(
                "{} initial joints for a {}-joint robot",
                s.initial_joints.len(),
                chain.dof()
            ));
        }
        let layout = Layout { joints: n };
        let mut reals = vec![0.0; layout.reals() as usize];
        for (i, q) in (0..n).zip(&s.initial_joints) {
            reals[layout.q(i) as usize] = *q;
            reals[layout.q_cmd(i) as usize] = *q;
        }
        let params = [
            s.gain,
            s.period,
            s.interpolation_threshold,
            s.step_tolerance,
            s.singularity_threshold,
        ];
        for (k, v) in (0u32..).zip(params) {
            reals[layout.real_parameter(k) as usize] = v;
        }
        Ok(Self {
            next: vec![0.0; chain.dof()],
            chain,
            layout,
            reals,
            interpolation_points: i32::try_from(s.interpolation_points).unwrap_or(i32::MAX),
            ctrl: None,
            phase: Phase::Instantiated,
            time: 0.0,
        })
    }

    fn param(&self, k: u32) -> f64 {
        self.reals[self.layout.real_parameter(k) as usize]
    }

    fn joints(&self) -> Vec<f64> {
        (0..self.layout.joints)
            .map(|i| self.reals[self.layout.q(i) as usize])
            .collect()
    }

    /// Leaves initialisation: the controller is built at the joint inputs
    /// (x_rcm = x(q)), with the parameters as set.
    fn exit_initialization(&mut self) -> Result<(), String> {
        let config = RcmConfig {
            gain: self.param(0),
            period: self.param(1),
            interpolation_points: usize::try_from(self.interpolation_points).map_err(|_| {
                format!(
                    "interpolation_points = {}: must be ≥ 0",
                    self.interpolation_points
                )
            })?,
            interpolation_threshold: self.param(2),
            step_tolerance: self.param(3),
            singularity_threshold: self.param(4),
            ..RcmConfig::default()
        };
        let q = self.joints();
        let ctrl = RcmController::new(self.chain.clone(), &q, config).map_err(|e| e.to_string())?;
        for (i, v) in (0..self.layout.joints).zip(&q) {
            self.reals[self.layout.q_cmd(i) as usize] = *v;
        }
        self.reals[self.layout.rcm_error() as usize] = 0.0;
        self.ctrl = Some(ctrl);
        self.phase = Phase::Step;
        Ok(())
    }

    /// One controller step from the inputs at `t` to the outputs at `t + h`.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        let period = self.param(1);
        if (h - period).abs() > 1e-9 * period.max(1e-9) {
            return Err(format!(
                "communication step {h} s: this controller runs at its period {period} s; step with h = period (or export with --period {h})"
            ));
        }
        let l = self.layout;
        let u = CameraCommand {
            u_alpha: self.reals[0],
            u_beta: self.reals[1],
            u_gamma: self.reals[2],
            u_z: self.reals[3],
        };
        let q = self.joints();
        let ctrl = self
            .ctrl
            .as_mut()
            .ok_or("doStep before initialisation ended")?;
        let step = ctrl
            .step(&q, &u, &mut self.next)
            .map_err(|e| e.to_string())?;
        for (i, v) in (0..l.joints).zip(&self.next) {
            self.reals[l.q_cmd(i) as usize] = *v;
        }
        self.reals[l.rcm_error() as usize] = step.rcm_error;
        self.reals[l.task_error() as usize] = step.report.error_norm;
        self.reals[l.halted() as usize] = if step.fault.is_some() { 1.0 } else { 0.0 };
        self.time = t + h;
        Ok(())
    }

    /// Reads reals by value reference into `out` (FMI 3.0 passes the
    /// reference of `time`).
    fn get_reals(&self, vr: &[u32], out: &mut [f64], time_vr: Option<u32>) -> Result<(), String> {
        if out.len() < vr.len() {
            return Err("fewer values than value references".into());
        }
        for (r, o) in vr.iter().zip(out.iter_mut()) {
            *o = if Some(*r) == time_vr {
                self.time
            } else {
                *self
                    .reals
                    .get(*r as usize)
                    .ok_or_else(|| format!("no real variable with value reference {r}"))?
            };
        }
        Ok(())
    }

    /// Sets reals by value reference. `Ok(Some(message))` when a value is
    /// not finite: it and the ones after it are refused (FMI Discard), so a
    /// NaN joint or command changes nothing.
    fn set_reals(&mut self, vr: &[u32], vals: &[f64]) -> Result<Option<String>, String> {
        if vals.len() < vr.len() {
            return Err("fewer values than value references".into());
        }
        for (r, v) in vr.iter().zip(vals) {
            self.settable(*r)?;
            if !v.is_finite() {
                return Ok(Some(format!(
                    "value reference {r}: {v} is not finite; refused"
                )));
            }
            self.reals[*r as usize] = *v;
        }
        Ok(None)
    }

    /// Reads `interpolation_points`, whose value reference is `own_vr`.
    fn get_integers(&self, vr: &[u32], out: &mut [i32], own_vr: u32) -> Result<(), String> {
        for (r, o) in vr.iter().zip(out.iter_mut()) {
            if *r != own_vr {
                return Err(format!("no integer variable with value reference {r}"));
            }
            *o = self.interpolation_points;
        }
        Ok(())
    }

    /// Sets `interpolation_points` (before initialisation ends).
    fn set_integers(&mut self, vr: &[u32], vals: &[i32], own_vr: u32) -> Result<(), String> {
        for (r, v) in vr.iter().zip(vals) {
            if *r != own_vr {
                return Err(format!("no integer variable with value reference {r}"));
            }
            if !matches!(self.phase, Phase::Instantiated | Phase::Initialization) {
                return Err(
                    "interpolation_points is a fixed parameter: set it before initialisation ends"
                        .into(),
                );
            }
            self.interpolation_points = *v;
        }
        Ok(())
    }

    /// Whether value reference `vr` may be set now.
    fn settable(&self, vr: u32) -> Result<(), String> {
        let l = self.layout;
        let is_param = vr >= l.real_parameter(0) && vr < l.reals();
        let is_input = vr < l.q_cmd(0);
        if vr >= l.reals() {
            return Err(format!("no Real variable with value reference {vr}"));
        }
        if is_input {
            return Ok(());
        }
        if is_param {
            return if matches!(self.phase, Phase::Instantiated | Phase::Initialization) {
                Ok(())
            } else {
                Err(format!(
                    "{} is a fixed parameter: set it before initialisation ends",
                    REAL_PARAMETERS[(vr - l.real_parameter(0)) as usize].0
                ))
            };
        }
        Err(format!(
            "value reference {vr} is an output: it cannot be set"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_decode() {
        assert_eq!(
            uri_to_path("file:///tmp/a%20b/res").unwrap(),
            PathBuf::from("/tmp/a b/res")
        );
        assert_eq!(
            uri_to_path("file://localhost/x").unwrap(),
            PathBuf::from("/x")
        );
        assert!(uri_to_path("/plain/path").is_err());
    }
}

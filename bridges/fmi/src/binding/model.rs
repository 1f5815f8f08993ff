//! A generic `fmu` instance: any FMU (co-simulation or model exchange) fed from message
//! fields, its outputs published as Metrics.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::*;

/// Where an FMU input of a generic `fmu` instance comes from: a field of
/// the latest message on one of its input ports.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSpec {
    /// The input port, `in0` … `in3`.
    pub port: String,
    /// The field: `position[i]` / `velocity[i]` of a JointState,
    /// `values[i]` of a JointCommand, `u_alpha` … `u_z` of a
    /// CameraCommand, or a value name of a Metrics message.
    pub field: String,
    /// The FMU input it sets.
    pub variable: String,
}

/// The `config` table of a generic `fmu` instance: any co-simulation FMU
/// fed from message fields, its outputs published as Metrics.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelBinding {
    /// The `.fmu` file, relative to the workspace file's directory.
    pub fmu: PathBuf,
    /// The communication step (s) (default: the run period).
    pub step: Option<f64>,
    /// The inputs, each from a message field.
    #[serde(default)]
    pub inputs: Vec<InputSpec>,
    /// The outputs to publish (default: every numeric output).
    pub outputs: Option<Vec<String>>,
    /// Start values by variable name.
    #[serde(default)]
    pub parameters: toml::Table,
    /// The interface to run (default: co-simulation if the FMU has it).
    pub interface: Option<InterfaceKey>,
    /// Model exchange: the solver (default adaptive).
    pub solver: Option<crate::simulate::Solver>,
    /// Model exchange, adaptive solver: the relative tolerance.
    pub tolerance: Option<f64>,
}

/// A message field, parsed.
#[derive(Debug, Clone, PartialEq)]
pub enum Field {
    /// `position[i]` of a JointState.
    Position(usize),
    /// `velocity[i]` of a JointState.
    Velocity(usize),
    /// `values[i]` of a JointCommand.
    Values(usize),
    /// `u_alpha`, `u_beta`, `u_gamma`, `u_z` of a CameraCommand (0–3).
    Camera(usize),
    /// A value of a Metrics message.
    Metric(String),
}

impl std::fmt::Display for Field {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Position(i) => write!(f, "position[{i}]"),
            Self::Velocity(i) => write!(f, "velocity[{i}]"),
            Self::Values(i) => write!(f, "values[{i}]"),
            Self::Camera(k) => f.write_str(["u_alpha", "u_beta", "u_gamma", "u_z"][*k]),
            Self::Metric(n) => write!(f, "{n:?}"),
        }
    }
}

impl Field {
    /// Parses a field name.
    #[must_use]
    pub fn parse(s: &str) -> Self {
        let index = |prefix: &str| {
            s.strip_prefix(prefix)
                .and_then(|r| r.strip_suffix(']'))
                .and_then(|i| i.trim().parse::<usize>().ok())
        };
        if let Some(i) = index("position[") {
            Self::Position(i)
        } else if let Some(i) = index("velocity[") {
            Self::Velocity(i)
        } else if let Some(i) = index("values[") {
            Self::Values(i)
        } else if let Some(k) = ["u_alpha", "u_beta", "u_gamma", "u_z"]
            .iter()
            .position(|n| *n == s)
        {
            Self::Camera(k)
        } else {
            Self::Metric(s.to_string())
        }
    }
}

/// A checked generic binding, with the FMU loaded.
#[derive(Debug)]
pub struct Model {
    loaded: Loaded,
    /// `(port index, field, variable)`.
    inputs: Vec<(usize, Field, Variable)>,
    outputs: Vec<Variable>,
}

/// Input ports of the generic `fmu` plugin.
pub const MODEL_PORTS: [&str; 4] = ["in0", "in1", "in2", "in3"];

impl ModelBinding {
    /// Opens and loads the FMU and checks the binding; nothing runs.
    ///
    /// # Errors
    /// A message naming the setting and what to write instead.
    pub fn resolve(&self, base: &Path, period: f64) -> Result<Model, String> {
        let (fmu, me) =
            super::integration::open(base, &self.fmu, self.interface, self.solver, self.tolerance)?;
        let md = &fmu.model;
        let mut inputs = Vec::new();
        for (k, i) in self.inputs.iter().enumerate() {
            let port = MODEL_PORTS
                .iter()
                .position(|p| *p == i.port)
                .ok_or_else(|| {
                    format!(
                        "inputs[{k}].port = {:?}: the ports are in0, in1, in2, in3",
                        i.port
                    )
                })?;
            let v = md
                .require(&i.variable)
                .map_err(|e| format!("inputs[{k}]: {e}"))?;
            if v.causality != Causality::Input {
                return Err(format!(
                    "inputs[{k}]: \"{}\" is not an input (causality {:?})",
                    v.name, v.causality
                ));
            }
            if !matches!(v.ty, VarType::Real | VarType::Integer | VarType::Boolean) {
                return Err(format!(
                    "inputs[{k}]: \"{}\" is {}; message fields are numbers",
                    v.name,
                    v.ty.name(md.fmi_version)
                ));
            }
            inputs.push((port, Field::parse(&i.field), v.clone()));
        }
        let numeric =
            |v: &Variable| matches!(v.ty, VarType::Real | VarType::Integer | VarType::Boolean);
        let outputs = match &self.outputs {
            Some(names) => names
                .iter()
                .map(|n| {
                    let v = md.require(n).map_err(|e| format!("outputs: {e}"))?;
                    if numeric(v) {
                        Ok(v.clone())
                    } else {
                        Err(format!(
                            "outputs: \"{n}\" is {}; Metrics carry numbers",
                            v.ty.name(md.fmi_version)
                        ))
                    }
                })
                .collect::<Result<Vec<_>, _>>()?,
            None => md
                .variables
                .iter()
                .filter(|v| v.causality == Causality::Output && numeric(v))
                .cloned()
                .collect(),
        };
        let starts = parameters(md, &self.parameters)?;
        let (h, substeps) = steps_per_cycle(self.step, period)?;
        Ok(Model {
            loaded: Loaded {
                fmu,
                starts,
                h,
                substeps,
                me,
            },
            inputs,
            outputs,
        })
    }
}

/// A running generic FMU instance.
#[derive(Debug)]
pub struct RunningModel {
    lock: Lockstep,
    inputs: Vec<(usize, Field, Variable)>,
    outputs: Vec<Variable>,
}

impl Model {
    /// The loaded FMU, its start values and steps.
    #[must_use]
    pub fn loaded(&self) -> &Loaded {
        &self.loaded
    }

    /// Instantiates, sets the start values, initialises at t = 0.
    ///
    /// # Errors
    /// The FMU's refusal, with what it logged.
    pub fn start(self, name: &str) -> Result<RunningModel, Error> {
        Ok(RunningModel {
            lock: self.loaded.start(name)?,
            inputs: self.inputs,
            outputs: self.outputs,
        })
    }
}

impl RunningModel {
    /// The inputs: `(port index, field, variable)`.
    #[must_use]
    pub fn inputs(&self) -> &[(usize, Field, Variable)] {
        &self.inputs
    }

    /// Sets input `k` (of [`RunningModel::inputs`]) to `x`, converted to the
    /// variable's type.
    ///
    /// # Errors
    /// The FMU's status.
    pub fn set_input(&mut self, k: usize, x: f64) -> Result<(), String> {
        let v = &self.inputs[k].2;
        #[allow(
            clippy::cast_possible_truncation,
            reason = "a message field given for an integer input"
        )]
        let value = match v.ty {
            VarType::Integer => Value::Integer(x.round() as i64),
            VarType::Boolean => Value::Boolean(x != 0.0),
            _ => Value::Real(x),
        };
        self.lock.inst.set(v, &value).map_err(|e| e.to_string())
    }

    /// The cycle's steps.
    ///
    /// # Errors
    /// As [`Lockstep::cycle`].
    pub fn cycle(&mut self) -> Result<(), String> {
        self.lock.cycle()
    }

    /// The outputs by name (Booleans as 0/1).
    ///
    /// # Errors
    /// The FMU's status.
    pub fn outputs(&mut self) -> Result<Vec<(String, f64)>, String> {
        let inst = &mut self.lock.inst;
        self.outputs
            .iter()
            .map(|v| {
                inst.get_real(v)
                    .map(|x| (v.name.clone(), x))
                    .map_err(|e| e.to_string())
            })
            .collect()
    }

    /// The FMU time now.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.lock.time()
    }
}

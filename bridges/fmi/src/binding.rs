//! An FMU as a trocar robot driver: the binding of its variables to the
//! driver's ports (joint commands in, joint states out), checked against the
//! model description before anything is stepped, and the lock-step run.
//!
//! ```toml
//! [instances.config]
//! fmu = "fmus/joint_servo.fmu"    # relative to the workspace file
//! step = 0.001                    # communication step [s] (default: the run period)
//! commands = ["q_cmd_1", …]       # JointCommand values → these inputs
//! positions = ["q_1", …]          # these outputs → JointState.position
//! velocities = ["qd_1", …]        # optional → JointState.velocity
//! initial = ["q0_1", …]           # optional: set to the robot's initial_joints
//! parameters = { omega = 40.0 }   # optional start values by name
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::model::{Causality, Value, VarType, Variability, Variable};
use crate::{Error, Fmu, Instance, StepOutcome};

/// The `config` table of a `driver-fmu` instance.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverBinding {
    /// The `.fmu` file, relative to the workspace file's directory.
    pub fmu: PathBuf,
    /// The communication step [s]; the run period must be a whole number
    /// of steps. Default: one step per cycle.
    pub step: Option<f64>,
    /// One input per joint, set from the joint command.
    pub commands: Vec<String>,
    /// One output per joint, read into the joint state's positions.
    pub positions: Vec<String>,
    /// One output per joint for the velocities (default: the positions'
    /// difference over the period).
    pub velocities: Option<Vec<String>>,
    /// One parameter (or input) per joint set to the robot's
    /// `initial_joints` before initialisation.
    pub initial: Option<Vec<String>>,
    /// Start values by variable name.
    #[serde(default)]
    pub parameters: toml::Table,
}

/// A checked binding, with the FMU loaded.
#[derive(Debug)]
pub struct Driver {
    fmu: Fmu,
    commands: Vec<Variable>,
    positions: Vec<Variable>,
    velocities: Option<Vec<Variable>>,
    starts: Vec<(Variable, Value)>,
    h: f64,
    substeps: u64,
}

fn value_of(var: &Variable, v: &toml::Value) -> Result<Value, String> {
    let bad = || format!("parameters.{}: {v} is not a {:?} value", var.name, var.ty);
    Ok(match (var.ty, v) {
        (VarType::Real, toml::Value::Float(x)) => Value::Real(*x),
        #[allow(
            clippy::cast_precision_loss,
            reason = "a TOML integer given for a real"
        )]
        (VarType::Real, toml::Value::Integer(x)) => Value::Real(*x as f64),
        (VarType::Integer | VarType::Int64, toml::Value::Integer(x)) => Value::Integer(*x),
        (VarType::Boolean, toml::Value::Boolean(b)) => Value::Boolean(*b),
        (VarType::String, toml::Value::String(s)) => Value::String(s.clone()),
        _ => return Err(bad()),
    })
}

impl DriverBinding {
    /// Opens and loads the FMU and checks every name of the binding: that
    /// it exists, is a real of the right causality, that there is one per
    /// joint, and that the period is a whole number of steps. Nothing of
    /// the FMU runs (instantiation comes with [`Driver::start`]).
    ///
    /// # Errors
    /// A message naming the setting and what to write instead.
    pub fn resolve(
        &self,
        base: &Path,
        joints: usize,
        period: f64,
        initial: &[f64],
    ) -> Result<Driver, String> {
        let path = base.join(&self.fmu);
        let fmu = Fmu::open_and_load(&path)
            .map_err(|e| format!("fmu = {:?}: {e}", self.fmu.display().to_string()))?;
        let md = &fmu.model;
        let pick =
            |key: &str, names: &[String], want: &[Causality]| -> Result<Vec<Variable>, String> {
                if names.len() != joints {
                    return Err(format!(
                        "{key}: {} names for the robot's {joints} joints",
                        names.len()
                    ));
                }
                names
                    .iter()
                    .map(|n| {
                        let v = md.require(n).map_err(|e| format!("{key}: {e}"))?;
                        if v.ty != VarType::Real {
                            return Err(format!(
                                "{key}: \"{n}\" is {}, not a real",
                                v.ty.name(md.fmi_version)
                            ));
                        }
                        if !want.contains(&v.causality) {
                            return Err(format!(
                                "{key}: \"{n}\" has causality {:?}; expected {}",
                                v.causality,
                                want.iter()
                                    .map(|c| format!("{c:?}"))
                                    .collect::<Vec<_>>()
                                    .join(" or ")
                            ));
                        }
                        Ok(v.clone())
                    })
                    .collect()
            };
        let commands = pick("commands", &self.commands, &[Causality::Input])?;
        let positions = pick(
            "positions",
            &self.positions,
            &[Causality::Output, Causality::Local],
        )?;
        let velocities = self
            .velocities
            .as_ref()
            .map(|v| pick("velocities", v, &[Causality::Output, Causality::Local]))
            .transpose()?;
        let mut starts = Vec::new();
        if let Some(init) = &self.initial {
            let vars = pick("initial", init, &[Causality::Parameter, Causality::Input])?;
            if initial.len() != joints {
                return Err(format!(
                    "the robot has {} initial joints for {joints} joints",
                    initial.len()
                ));
            }
            for (v, q) in vars.into_iter().zip(initial) {
                starts.push((v, Value::Real(*q)));
            }
        }
        // Hold the arm where it starts until the first command.
        for (v, q) in commands.iter().zip(initial) {
            starts.push((v.clone(), Value::Real(*q)));
        }
        for (name, value) in &self.parameters {
            let v = md.require(name).map_err(|e| format!("parameters: {e}"))?;
            if v.variability == Variability::Constant
                || !matches!(v.causality, Causality::Parameter | Causality::Input)
            {
                return Err(format!(
                    "parameters.{name}: a {:?} {:?} variable cannot be set; only parameters and inputs",
                    v.variability, v.causality
                ));
            }
            starts.push((v.clone(), value_of(v, value)?));
        }
        let h = self.step.unwrap_or(period);
        if !(h.is_finite() && h > 0.0) {
            return Err(format!("step = {h}: must be a positive number of seconds"));
        }
        let ratio = period / h;
        let substeps = ratio.round();
        if substeps < 1.0 || (ratio - substeps).abs() > 1e-9 * ratio {
            return Err(format!(
                "step = {h} s: the run period {period} s must be a whole number of FMU steps (e.g. step = {})",
                period / ratio.ceil().max(1.0)
            ));
        }
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "a positive whole number"
        )]
        let substeps = substeps as u64;
        Ok(Driver {
            fmu,
            commands,
            positions,
            velocities,
            starts,
            h,
            substeps,
        })
    }
}

/// A running FMU driver.
#[derive(Debug)]
pub struct Running {
    inst: Instance,
    n: u64,
    ended: Option<f64>,
    /// The binding.
    pub driver: DriverSpec,
}

/// The resolved variables of a running driver.
#[derive(Debug)]
pub struct DriverSpec {
    commands: Vec<Variable>,
    positions: Vec<Variable>,
    velocities: Option<Vec<Variable>>,
    h: f64,
    substeps: u64,
}

impl Driver {
    /// The FMU.
    #[must_use]
    pub fn fmu(&self) -> &Fmu {
        &self.fmu
    }

    /// FMU steps per cycle.
    #[must_use]
    pub fn substeps(&self) -> u64 {
        self.substeps
    }

    /// Instantiates, sets the start values, initialises at t = 0.
    ///
    /// # Errors
    /// The FMU's refusal (wrong guid, missing resources, a start value it
    /// rejects), with what it logged.
    pub fn start(self, name: &str) -> Result<Running, Error> {
        let mut inst = self.fmu.instantiate(name)?;
        for (v, x) in self
            .starts
            .iter()
            .filter(|(v, _)| v.settable_in_instantiated())
        {
            inst.set(v, x)?;
        }
        inst.enter_initialization(None, 0.0, None)?;
        for (v, x) in self
            .starts
            .iter()
            .filter(|(v, _)| !v.settable_in_instantiated())
        {
            inst.set(v, x)?;
        }
        inst.exit_initialization()?;
        Ok(Running {
            inst,
            n: 0,
            ended: None,
            driver: DriverSpec {
                commands: self.commands,
                positions: self.positions,
                velocities: self.velocities,
                h: self.h,
                substeps: self.substeps,
            },
        })
    }
}

impl Running {
    /// Reads the joint positions and, if bound, velocities.
    ///
    /// # Errors
    /// The FMU's status.
    pub fn read(&mut self) -> Result<(Vec<f64>, Option<Vec<f64>>), Error> {
        let q = self
            .driver
            .positions
            .iter()
            .map(|v| self.inst.get_real(v))
            .collect::<Result<Vec<_>, _>>()?;
        let qd = match &self.driver.velocities {
            Some(vs) => Some(
                vs.iter()
                    .map(|v| self.inst.get_real(v))
                    .collect::<Result<Vec<_>, _>>()?,
            ),
            None => None,
        };
        Ok((q, qd))
    }

    /// One cycle: sets the commanded positions and makes the cycle's FMU
    /// steps, each from `t_n = n·h` (counted, never accumulated).
    ///
    /// # Errors
    /// The FMU failed or ended its run (a driver whose model stopped is a
    /// fault: the arm's state is no longer known).
    pub fn cycle(&mut self, target: &[f64]) -> Result<(), String> {
        if let Some(t) = self.ended {
            return Err(format!("the FMU ended its run at t = {t}"));
        }
        for (v, x) in self.driver.commands.iter().zip(target) {
            self.inst
                .set(v, &Value::Real(*x))
                .map_err(|e| e.to_string())?;
        }
        for _ in 0..self.driver.substeps {
            #[allow(
                clippy::cast_precision_loss,
                reason = "step counts stay far below 2^52"
            )]
            let t = self.n as f64 * self.driver.h;
            match self
                .inst
                .do_step(t, self.driver.h)
                .map_err(|e| e.to_string())?
            {
                StepOutcome::Completed => self.n += 1,
                StepOutcome::Terminated {
                    last_successful_time,
                } => {
                    self.ended = Some(last_successful_time);
                    return Err(format!(
                        "the FMU ended its run at t = {last_successful_time}"
                    ));
                }
            }
        }
        Ok(())
    }

    /// The FMU time now.
    #[must_use]
    pub fn time(&self) -> f64 {
        #[allow(
            clippy::cast_precision_loss,
            reason = "step counts stay far below 2^52"
        )]
        let t = self.n as f64 * self.driver.h;
        t
    }
}

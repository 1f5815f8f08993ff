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
//! interface = "model-exchange"    # optional: default co-simulation if the FMU has it
//! solver = "adaptive"             # model exchange: "adaptive" (default) or "euler"
//! tolerance = 1e-6                # model exchange, adaptive: relative tolerance
//! ```
//!
//! A model-exchange FMU is integrated by trocar from one communication
//! point to the next, its time, state and step events handled on the way
//! (the same solvers as `trocar fmu simulate`).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::model::{Causality, Value, VarType, Variability, Variable};
use crate::{Error, Fmu, Instance, StepOutcome};

mod integration;
mod model;
pub use integration::{InterfaceKey, MeSettings};
pub use model::*;

/// The `config` table of a `driver-fmu` instance.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverBinding {
    /// The `.fmu` file, relative to the workspace file's directory.
    pub fmu: PathBuf,
    /// The communication step (s); the run period must be a whole number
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
    /// The interface to run (default: co-simulation if the FMU has it).
    pub interface: Option<InterfaceKey>,
    /// Model exchange: the solver (default adaptive).
    pub solver: Option<crate::simulate::Solver>,
    /// Model exchange, adaptive solver: the relative tolerance (default:
    /// the default experiment's, else 1e-5).
    pub tolerance: Option<f64>,
}

/// An FMU loaded for a workspace instance, with its start values and its
/// steps per cycle: what the driver and the generic binding share.
#[derive(Debug)]
pub struct Loaded {
    fmu: Fmu,
    starts: Vec<(Variable, Value)>,
    h: f64,
    substeps: u64,
    me: Option<MeSettings>,
}

impl Loaded {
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

    /// Model exchange: how it is integrated; `None` for co-simulation.
    #[must_use]
    pub fn model_exchange(&self) -> Option<MeSettings> {
        self.me
    }

    /// Instantiates, sets the start values, initialises at t = 0 (and for
    /// model exchange runs the initial event iteration).
    fn start(&self, name: &str) -> Result<Lockstep, Error> {
        let mut inst = start(&self.fmu, name, &self.starts)?;
        let me = match (self.me, &self.fmu.model.model_exchange) {
            (Some(s), Some(md)) => Some(crate::simulate::Continuous::start(
                &mut inst, md, s.solver, s.rtol, self.h,
            )?),
            _ => None,
        };
        Ok(Lockstep {
            inst,
            me,
            n: 0,
            h: self.h,
            substeps: self.substeps,
            ended: None,
        })
    }
}

/// A checked driver binding, with the FMU loaded.
#[derive(Debug)]
pub struct Driver {
    loaded: Loaded,
    commands: Vec<Variable>,
    positions: Vec<Variable>,
    velocities: Option<Vec<Variable>>,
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

/// Start values from a `parameters` table, each checked against the
/// description (exists, settable, the right type).
fn parameters(
    md: &crate::ModelDescription,
    table: &toml::Table,
) -> Result<Vec<(Variable, Value)>, String> {
    let mut starts = Vec::new();
    for (name, value) in table {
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
    Ok(starts)
}

/// The communication step and the whole number of steps per cycle.
fn steps_per_cycle(step: Option<f64>, period: f64) -> Result<(f64, u64), String> {
    let h = step.unwrap_or(period);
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
    Ok((h, substeps as u64))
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
        let (fmu, me) =
            integration::open(base, &self.fmu, self.interface, self.solver, self.tolerance)?;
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
        starts.extend(parameters(md, &self.parameters)?);
        let (h, substeps) = steps_per_cycle(self.step, period)?;
        Ok(Driver {
            loaded: Loaded {
                fmu,
                starts,
                h,
                substeps,
                me,
            },
            commands,
            positions,
            velocities,
        })
    }
}

fn vrs(vars: &[Variable]) -> Vec<u32> {
    vars.iter().map(|v| v.value_reference).collect()
}

/// Instantiates `fmu`, sets the start values at the moments FMPy would,
/// and initialises at t = 0.
fn start(fmu: &Fmu, name: &str, starts: &[(Variable, Value)]) -> Result<Instance, Error> {
    let mut inst = fmu.instantiate(name)?;
    for (v, x) in starts.iter().filter(|(v, _)| v.settable_in_instantiated()) {
        inst.set(v, x)?;
    }
    inst.enter_initialization(None, 0.0, None)?;
    for (v, x) in starts.iter().filter(|(v, _)| !v.settable_in_instantiated()) {
        inst.set(v, x)?;
    }
    inst.exit_initialization()?;
    Ok(inst)
}

/// An initialised instance stepped in lock-step with the loop: each cycle
/// `substeps` steps of `h` from `t_n = n·h` (counted, never accumulated).
#[derive(Debug)]
pub struct Lockstep {
    inst: Instance,
    /// Model exchange: the integrator between the steps.
    me: Option<crate::simulate::Continuous>,
    n: u64,
    h: f64,
    substeps: u64,
    ended: Option<f64>,
}

impl Lockstep {
    /// The instance, to set inputs and read outputs between cycles.
    pub fn instance(&mut self) -> &mut Instance {
        &mut self.inst
    }

    /// One cycle's steps.
    ///
    /// # Errors
    /// The FMU failed or ended its run (a model that stopped is a fault of
    /// its instance).
    pub fn cycle(&mut self) -> Result<(), String> {
        if let Some(t) = self.ended {
            return Err(format!("the FMU ended its run at t = {t}"));
        }
        for _ in 0..self.substeps {
            let t = self.time();
            if let Some(me) = &mut self.me {
                #[allow(
                    clippy::cast_precision_loss,
                    reason = "step counts stay far below 2^52"
                )]
                let t_end = (self.n + 1) as f64 * self.h;
                if let Some(te) = me
                    .advance(&mut self.inst, t, t_end)
                    .map_err(|e| e.to_string())?
                {
                    self.ended = Some(te);
                    return Err(format!("the FMU ended its run at t = {te}"));
                }
                self.n += 1;
                continue;
            }
            match self.inst.do_step(t, self.h).map_err(|e| e.to_string())? {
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
        let t = self.n as f64 * self.h;
        t
    }
}

/// A running FMU driver.
#[derive(Debug)]
pub struct Running {
    lock: Lockstep,
    /// Value references (all reals) of the commands, positions, velocities.
    commands: Vec<u32>,
    positions: Vec<u32>,
    velocities: Option<Vec<u32>>,
}

impl Driver {
    /// The loaded FMU, its start values and steps.
    #[must_use]
    pub fn loaded(&self) -> &Loaded {
        &self.loaded
    }

    /// Instantiates, sets the start values, initialises at t = 0.
    ///
    /// # Errors
    /// The FMU's refusal (wrong guid, missing resources, a start value it
    /// rejects), with what it logged.
    pub fn start(self, name: &str) -> Result<Running, Error> {
        Ok(Running {
            lock: self.loaded.start(name)?,
            commands: vrs(&self.commands),
            positions: vrs(&self.positions),
            velocities: self.velocities.as_deref().map(vrs),
        })
    }
}

impl Running {
    /// Reads the joint positions and, if bound, velocities.
    ///
    /// # Errors
    /// The FMU's status.
    pub fn read(&mut self) -> Result<(Vec<f64>, Option<Vec<f64>>), Error> {
        let inst = &mut self.lock.inst;
        let mut q = vec![0.0; self.positions.len()];
        inst.get_reals(&self.positions, &mut q)?;
        let qd = match &self.velocities {
            Some(vs) => {
                let mut qd = vec![0.0; vs.len()];
                inst.get_reals(vs, &mut qd)?;
                Some(qd)
            }
            None => None,
        };
        Ok((q, qd))
    }

    /// Checks that the FMU starts where the robot does (the controllers
    /// take the trocar at the workspace's `initial_joints`; an arm model
    /// that starts elsewhere would put it somewhere else).
    ///
    /// # Errors
    /// The largest difference and what to bind.
    pub fn check_start(&mut self, initial: &[f64]) -> Result<(), String> {
        let (q, _) = self.read().map_err(|e| e.to_string())?;
        let (worst, joint) = q
            .iter()
            .zip(initial)
            .map(|(a, b)| (a - b).abs())
            .enumerate()
            .fold(
                (0.0f64, 0),
                |(w, j), (i, d)| if d > w { (d, i) } else { (w, j) },
            );
        if worst > 1e-6 || q.iter().any(|x| !x.is_finite()) {
            return Err(format!(
                "the FMU starts at {q:?}, not at the robot's initial_joints {initial:?} (joint {} differs by {worst:.3e}); bind `initial` to the FMU's start parameters or set them in `parameters`",
                joint + 1
            ));
        }
        Ok(())
    }

    /// One cycle: sets the commanded positions and makes the cycle's FMU
    /// steps.
    ///
    /// # Errors
    /// The FMU failed or ended its run (a driver whose model stopped is a
    /// fault: the arm's state is no longer known).
    pub fn cycle(&mut self, target: &[f64]) -> Result<(), String> {
        self.lock
            .inst
            .set_reals(&self.commands, target)
            .map_err(|e| e.to_string())?;
        self.lock.cycle()
    }

    /// The FMU time now.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.lock.time()
    }
}

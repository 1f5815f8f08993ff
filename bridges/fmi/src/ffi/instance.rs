//! Driving one co-simulation instance through its life: initialise,
//! step, get and set, terminate, free — the library kept loaded until
//! after free ([`super::fmu`] opens the FMU and instantiates it).

use std::ffi::{CString, c_char, c_void};
use std::sync::Arc;

use crate::ffi::{self, Api, Binary, LogSink};
use crate::model::{FmiVersion, Value, VarType, Variable};
use crate::{Error, Result};

pub use super::fmu::Fmu;
pub(crate) use super::fmu::TempDir;

/// How a step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepOutcome {
    /// The step was done; the FMU is at `t + h`.
    Completed,
    /// The FMU ended its run (FMI 2.0 Discard with `fmi2Terminated`, FMI
    /// 3.0 `terminateSimulation`); it is valid up to `last_successful_time`.
    Terminated {
        /// The last time the FMU reached.
        last_successful_time: f64,
    },
}

/// One FMU instance (co-simulation or model exchange). Freed (and then its library released) when
/// dropped.
#[derive(Debug)]
pub struct Instance {
    pub(super) binary: Arc<Binary>,
    pub(super) raw: *mut c_void,
    pub(super) name: String,
    pub(super) log: Box<LogSink>,
    pub(super) env2: Option<Box<ffi::Fmi2LogEnv>>,
    pub(super) callbacks2: Option<Box<ffi::Fmi2CallbackFunctions>>,
    pub(super) interface: crate::model::Interface,
    pub(super) failed: Option<String>,
    pub(super) fatal: bool,
    pub(super) _dir: Arc<TempDir>,
}

// SAFETY: an FMI instance may be used from any one thread at a time (the
// standard forbids only concurrent calls on the same instance); `Instance`
// is not Sync and its methods take &mut self.
unsafe impl Send for Instance {}

fn status_name(s: i32) -> &'static str {
    match s {
        0 => "OK",
        1 => "Warning",
        2 => "Discard",
        3 => "Error",
        4 => "Fatal",
        5 => "Pending",
        _ => "an unknown status",
    }
}

impl Instance {
    /// The instance name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The interface it was instantiated for.
    #[must_use]
    pub fn interface(&self) -> crate::model::Interface {
        self.interface
    }

    pub(crate) fn alive(&self) -> Result<()> {
        match &self.failed {
            Some(cause) => Err(Error::Failed {
                instance: self.name.clone(),
                cause: cause.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Turns a status into a result: Warning is logged, Discard/Error/Fatal
    /// fail the instance (Fatal also stops any further call, even free).
    pub(crate) fn check(
        &mut self,
        function: &'static str,
        status: i32,
        at: Option<f64>,
    ) -> Result<()> {
        match status {
            0 => Ok(()),
            1 => {
                tracing::warn!("{}: {function} returned Warning", self.name);
                Ok(())
            }
            s => {
                let e = Error::Status {
                    instance: self.name.clone(),
                    function,
                    status: status_name(s),
                    at,
                    messages: self.log.take_recent(),
                };
                self.failed = Some(e.to_string());
                self.fatal = s == ffi::FMI2_FATAL;
                Err(e)
            }
        }
    }

    /// FMI 2.0 `fmi2SetupExperiment` + `fmi2EnterInitializationMode`, FMI
    /// 3.0 `fmi3EnterInitializationMode`.
    ///
    /// # Errors
    /// The FMU's status.
    pub fn enter_initialization(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Result<()> {
        self.alive()?;
        match self.binary.api {
            Api::V2(a) => {
                // SAFETY: a live instance of this binary (alive() above).
                let s = unsafe {
                    (a.setup_experiment)(
                        self.raw,
                        i32::from(tolerance.is_some()),
                        tolerance.unwrap_or(0.0),
                        start,
                        i32::from(stop.is_some()),
                        stop.unwrap_or(0.0),
                    )
                };
                self.check("fmi2SetupExperiment", s, None)?;
                // SAFETY: as above.
                let s = unsafe { (a.enter_initialization_mode)(self.raw) };
                self.check("fmi2EnterInitializationMode", s, None)
            }
            Api::V3(a) => {
                // SAFETY: a live instance of this binary.
                let s = unsafe {
                    (a.enter_initialization_mode)(
                        self.raw,
                        tolerance.is_some(),
                        tolerance.unwrap_or(0.0),
                        start,
                        stop.is_some(),
                        stop.unwrap_or(0.0),
                    )
                };
                self.check("fmi3EnterInitializationMode", s, None)
            }
        }
    }

    /// Leaves initialization mode (into step mode).
    ///
    /// # Errors
    /// The FMU's status.
    pub fn exit_initialization(&mut self) -> Result<()> {
        self.alive()?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance of this binary.
            Api::V2(a) => (
                unsafe { (a.exit_initialization_mode)(self.raw) },
                "fmi2ExitInitializationMode",
            ),
            // SAFETY: as above.
            Api::V3(a) => (
                unsafe { (a.exit_initialization_mode)(self.raw) },
                "fmi3ExitInitializationMode",
            ),
        };
        self.check(f, s, None)
    }

    /// Ends the run (`fmi2Terminate` / `fmi3Terminate`).
    ///
    /// # Errors
    /// The FMU's status.
    pub fn terminate(&mut self) -> Result<()> {
        self.alive()?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance of this binary.
            Api::V2(a) => (unsafe { (a.terminate)(self.raw) }, "fmi2Terminate"),
            // SAFETY: as above.
            Api::V3(a) => (unsafe { (a.terminate)(self.raw) }, "fmi3Terminate"),
        };
        self.check(f, s, None)
    }

    /// One communication step from `t` of length `h`.
    ///
    /// # Errors
    /// Error/Fatal (or a Discard that is not an end of run): the instance
    /// is failed and not called again.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<StepOutcome> {
        self.alive()?;
        let not_cs = || {
            Error::Value(format!(
                "{}: doStep needs a co-simulation instance; this one is model exchange",
                self.name
            ))
        };
        match self.binary.api {
            Api::V2(a) => {
                let a = a.cs.ok_or_else(not_cs)?;
                // SAFETY: a live instance of this binary.
                let s = unsafe { (a.do_step)(self.raw, t, h, ffi::FMI2_TRUE) };
                if s == ffi::FMI2_DISCARD {
                    let mut terminated = ffi::FMI2_FALSE;
                    let mut last = t;
                    // SAFETY: valid out-pointers; status queries are allowed
                    // after a Discard.
                    let (s1, s2) = unsafe {
                        (
                            (a.get_boolean_status)(
                                self.raw,
                                ffi::FMI2_TERMINATED,
                                &raw mut terminated,
                            ),
                            (a.get_real_status)(
                                self.raw,
                                ffi::FMI2_LAST_SUCCESSFUL_TIME,
                                &raw mut last,
                            ),
                        )
                    };
                    if s1 <= ffi::FMI2_WARNING && terminated == ffi::FMI2_TRUE {
                        if s2 > ffi::FMI2_WARNING {
                            last = t;
                        }
                        tracing::info!("{}: the FMU ended its run at t = {last}", self.name);
                        return Ok(StepOutcome::Terminated {
                            last_successful_time: last,
                        });
                    }
                }
                self.check("fmi2DoStep", s, Some(t))?;
                Ok(StepOutcome::Completed)
            }
            Api::V3(a) => {
                let a = a.cs.ok_or_else(not_cs)?;
                let (mut event, mut terminate, mut early) = (false, false, false);
                let mut last = t + h;
                // SAFETY: a live instance; valid out-pointers.
                let s = unsafe {
                    (a.do_step)(
                        self.raw,
                        t,
                        h,
                        true,
                        &raw mut event,
                        &raw mut terminate,
                        &raw mut early,
                        &raw mut last,
                    )
                };
                if s == ffi::FMI3_DISCARD || (s <= ffi::FMI3_WARNING && terminate) {
                    if s == ffi::FMI3_WARNING {
                        tracing::warn!("{}: fmi3DoStep returned Warning", self.name);
                    }
                    let last = if early || s == ffi::FMI3_DISCARD {
                        last
                    } else {
                        t + h
                    };
                    tracing::info!("{}: the FMU ended its run at t = {last}", self.name);
                    return Ok(StepOutcome::Terminated {
                        last_successful_time: last,
                    });
                }
                self.check("fmi3DoStep", s, Some(t))?;
                Ok(StepOutcome::Completed)
            }
        }
    }

    /// Sets one variable.
    ///
    /// # Errors
    /// A value of another type than the variable's, an unsupported type,
    /// or the FMU's status.
    pub fn set(&mut self, var: &Variable, value: &Value) -> Result<()> {
        self.alive()?;
        let vr = [var.value_reference];
        let mismatch = || {
            Error::Value(format!(
                "{}: variable \"{}\" is {}, not {value:?}",
                self.name,
                var.name,
                var.ty.name(self.version())
            ))
        };
        let (s, f) = match (self.binary.api, var.ty, value) {
            // SAFETY (each arm): a live instance, one value reference and
            // one value of the variable's type, valid for the call.
            (Api::V2(a), VarType::Real, Value::Real(v)) => (
                unsafe { (a.set_real)(self.raw, vr.as_ptr(), 1, v) },
                "fmi2SetReal",
            ),
            (Api::V2(a), VarType::Integer, Value::Integer(v)) => {
                let v = i32::try_from(*v).map_err(|_| mismatch())?;
                // SAFETY: as above.
                (
                    unsafe { (a.set_integer)(self.raw, vr.as_ptr(), 1, &v) },
                    "fmi2SetInteger",
                )
            }
            (Api::V2(a), VarType::Boolean, Value::Boolean(v)) => {
                let v = i32::from(*v);
                // SAFETY: as above.
                (
                    unsafe { (a.set_boolean)(self.raw, vr.as_ptr(), 1, &v) },
                    "fmi2SetBoolean",
                )
            }
            (Api::V2(a), VarType::String, Value::String(v)) => {
                let c = CString::new(v.as_str()).map_err(|_| mismatch())?;
                let p: *const c_char = c.as_ptr();
                // SAFETY: as above; the FMU copies the string during the call.
                (
                    unsafe { (a.set_string)(self.raw, vr.as_ptr(), 1, &p) },
                    "fmi2SetString",
                )
            }
            // SAFETY: as above.
            (Api::V3(a), VarType::Real, Value::Real(v)) => (
                unsafe { (a.set_float64)(self.raw, vr.as_ptr(), 1, v, 1) },
                "fmi3SetFloat64",
            ),
            (Api::V3(a), VarType::Integer, Value::Integer(v)) => {
                let v = i32::try_from(*v).map_err(|_| mismatch())?;
                // SAFETY: as above.
                (
                    unsafe { (a.set_int32)(self.raw, vr.as_ptr(), 1, &v, 1) },
                    "fmi3SetInt32",
                )
            }
            // SAFETY: as above.
            (Api::V3(a), VarType::Int64, Value::Integer(v)) => (
                unsafe { (a.set_int64)(self.raw, vr.as_ptr(), 1, v, 1) },
                "fmi3SetInt64",
            ),
            // SAFETY: as above.
            (Api::V3(a), VarType::Boolean, Value::Boolean(v)) => (
                unsafe { (a.set_boolean)(self.raw, vr.as_ptr(), 1, v, 1) },
                "fmi3SetBoolean",
            ),
            (Api::V3(a), VarType::String, Value::String(v)) => {
                let c = CString::new(v.as_str()).map_err(|_| mismatch())?;
                let p: *const c_char = c.as_ptr();
                // SAFETY: as above; the FMU copies the string during the call.
                (
                    unsafe { (a.set_string)(self.raw, vr.as_ptr(), 1, &p, 1) },
                    "fmi3SetString",
                )
            }
            _ => return Err(mismatch()),
        };
        self.check(f, s, None)
    }

    /// Reads one variable.
    ///
    /// # Errors
    /// An unsupported type, or the FMU's status.
    pub fn get(&mut self, var: &Variable) -> Result<Value> {
        self.alive()?;
        let vr = [var.value_reference];
        let unsupported = || {
            Error::Value(format!(
                "{}: variable \"{}\" is of type {}, which trocar does not exchange",
                self.name,
                var.name,
                var.ty.name(self.version())
            ))
        };
        let (s, f, v) = match (self.binary.api, var.ty) {
            (Api::V2(a), VarType::Real) => {
                let mut v = 0.0;
                // SAFETY (each arm): a live instance, one reference, one
                // writable value of the variable's type.
                let s = unsafe { (a.get_real)(self.raw, vr.as_ptr(), 1, &raw mut v) };
                (s, "fmi2GetReal", Value::Real(v))
            }
            (Api::V2(a), VarType::Integer) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_integer)(self.raw, vr.as_ptr(), 1, &raw mut v) };
                (s, "fmi2GetInteger", Value::Integer(i64::from(v)))
            }
            (Api::V2(a), VarType::Boolean) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_boolean)(self.raw, vr.as_ptr(), 1, &raw mut v) };
                (s, "fmi2GetBoolean", Value::Boolean(v != 0))
            }
            (Api::V2(a), VarType::String) => {
                let mut p: *const c_char = std::ptr::null();
                // SAFETY: as above; the string is copied before the next call.
                let s = unsafe { (a.get_string)(self.raw, vr.as_ptr(), 1, &raw mut p) };
                // SAFETY: null or the FMU's NUL-terminated string, valid until its next call.
                (
                    s,
                    "fmi2GetString",
                    Value::String(unsafe { ffi::c_string(p) }),
                )
            }
            (Api::V3(a), VarType::Real) => {
                let mut v = 0.0;
                // SAFETY: as above.
                let s = unsafe { (a.get_float64)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetFloat64", Value::Real(v))
            }
            (Api::V3(a), VarType::Integer) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_int32)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetInt32", Value::Integer(i64::from(v)))
            }
            (Api::V3(a), VarType::Int64) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_int64)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetInt64", Value::Integer(v))
            }
            (Api::V3(a), VarType::Boolean) => {
                let mut v = false;
                // SAFETY: as above.
                let s = unsafe { (a.get_boolean)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetBoolean", Value::Boolean(v))
            }
            (Api::V3(a), VarType::String) => {
                let mut p: *const c_char = std::ptr::null();
                // SAFETY: as above.
                let s = unsafe { (a.get_string)(self.raw, vr.as_ptr(), 1, &raw mut p, 1) };
                // SAFETY: null or the FMU's NUL-terminated string.
                (
                    s,
                    "fmi3GetString",
                    Value::String(unsafe { ffi::c_string(p) }),
                )
            }
            _ => return Err(unsupported()),
        };
        self.check(f, s, None)?;
        Ok(v)
    }

    fn same_length(&self, vrs: usize, values: usize) -> Result<()> {
        if vrs == values {
            Ok(())
        } else {
            Err(Error::Value(format!(
                "{}: {vrs} value references for {values} values",
                self.name
            )))
        }
    }

    /// Sets several real variables in one call (`fmi2SetReal` /
    /// `fmi3SetFloat64` with arrays), by value reference.
    ///
    /// # Errors
    /// Lengths that differ, or the FMU's status.
    pub fn set_reals(&mut self, vrs: &[u32], values: &[f64]) -> Result<()> {
        self.alive()?;
        self.same_length(vrs.len(), values.len())?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance; both arrays hold vrs.len() elements.
            Api::V2(a) => (
                unsafe { (a.set_real)(self.raw, vrs.as_ptr(), vrs.len(), values.as_ptr()) },
                "fmi2SetReal",
            ),
            // SAFETY: as above.
            Api::V3(a) => (
                unsafe {
                    (a.set_float64)(
                        self.raw,
                        vrs.as_ptr(),
                        vrs.len(),
                        values.as_ptr(),
                        values.len(),
                    )
                },
                "fmi3SetFloat64",
            ),
        };
        self.check(f, s, None)
    }

    /// Reads several real variables in one call, by value reference.
    ///
    /// # Errors
    /// Lengths that differ, or the FMU's status.
    pub fn get_reals(&mut self, vrs: &[u32], values: &mut [f64]) -> Result<()> {
        self.alive()?;
        self.same_length(vrs.len(), values.len())?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance; both arrays hold vrs.len() elements.
            Api::V2(a) => (
                unsafe { (a.get_real)(self.raw, vrs.as_ptr(), vrs.len(), values.as_mut_ptr()) },
                "fmi2GetReal",
            ),
            // SAFETY: as above.
            Api::V3(a) => (
                unsafe {
                    (a.get_float64)(
                        self.raw,
                        vrs.as_ptr(),
                        vrs.len(),
                        values.as_mut_ptr(),
                        values.len(),
                    )
                },
                "fmi3GetFloat64",
            ),
        };
        self.check(f, s, None)
    }

    /// A real variable's value (a shortcut of [`Instance::get`]).
    ///
    /// # Errors
    /// Not a real variable, or the FMU's status.
    pub fn get_real(&mut self, var: &Variable) -> Result<f64> {
        match self.get(var)? {
            Value::Real(v) => Ok(v),
            Value::Integer(v) =>
            {
                #[allow(
                    clippy::cast_precision_loss,
                    reason = "integers as joint values are small"
                )]
                Ok(v as f64)
            }
            Value::Boolean(b) => Ok(if b { 1.0 } else { 0.0 }),
            Value::String(_) => Err(Error::Value(format!(
                "{}: \"{}\" is a String, not a number",
                self.name, var.name
            ))),
        }
    }

    /// The FMI version of the instance's binary.
    pub(crate) fn version(&self) -> FmiVersion {
        match self.binary.api {
            Api::V2(_) => FmiVersion::V2,
            Api::V3(_) => FmiVersion::V3,
        }
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.raw.is_null() || self.fatal {
            // After Fatal the standard allows no call at all, not even free.
            return;
        }
        match self.binary.api {
            // SAFETY: a live instance of this binary, freed exactly once;
            // the callbacks and the log sink are still alive (fields).
            Api::V2(a) => unsafe { (a.free_instance)(self.raw) },
            // SAFETY: as above.
            Api::V3(a) => unsafe { (a.free_instance)(self.raw) },
        }
        self.raw = std::ptr::null_mut();
        // The environment and callbacks drop after this (field order does
        // not matter any more: the FMU is gone); then the Arc<Binary>.
        let _ = (&self.env2, &self.callbacks2);
    }
}

//! FMI 2.0 and 3.0 model exchange: the functions' types as the standard
//! declares them, their tables, and the calls an integrator makes on an
//! [`Instance`] (time, states, derivatives, event indicators, event mode).

use std::ffi::{c_char, c_int, c_void};
use std::path::Path;

use super::{Api, Fmi2Boolean, Fmi2Component, Fmi2Status, Fmi3Instance, Fmi3Status, symbol};
use crate::{Error, Instance, Result};

/// `fmi2ModelExchange` (of `fmi2Type`).
pub const FMI2_MODEL_EXCHANGE: c_int = 0;

/// `fmi2EventInfo`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct Fmi2EventInfo {
    /// `newDiscreteStatesNeeded`.
    pub new_discrete_states_needed: Fmi2Boolean,
    /// `terminateSimulation`.
    pub terminate_simulation: Fmi2Boolean,
    /// `nominalsOfContinuousStatesChanged`.
    pub nominals_changed: Fmi2Boolean,
    /// `valuesOfContinuousStatesChanged`.
    pub values_changed: Fmi2Boolean,
    /// `nextEventTimeDefined`.
    pub next_event_time_defined: Fmi2Boolean,
    /// `nextEventTime`.
    pub next_event_time: f64,
}

/// `fmi2SetTime`.
pub type Fmi2SetTimeFn = unsafe extern "C" fn(c: Fmi2Component, time: f64) -> Fmi2Status;
/// `fmi2SetContinuousStates`.
pub type Fmi2SetStatesFn =
    unsafe extern "C" fn(c: Fmi2Component, x: *const f64, nx: usize) -> Fmi2Status;
/// `fmi2GetContinuousStates`, `fmi2GetDerivatives`, `fmi2GetEventIndicators`,
/// `fmi2GetNominalsOfContinuousStates`.
pub type Fmi2GetVectorFn =
    unsafe extern "C" fn(c: Fmi2Component, x: *mut f64, nx: usize) -> Fmi2Status;
/// `fmi2EnterEventMode`, `fmi2EnterContinuousTimeMode`.
pub type Fmi2ModeFn = unsafe extern "C" fn(c: Fmi2Component) -> Fmi2Status;
/// `fmi2NewDiscreteStates`.
pub type Fmi2NewDiscreteStatesFn =
    unsafe extern "C" fn(c: Fmi2Component, info: *mut Fmi2EventInfo) -> Fmi2Status;
/// `fmi2CompletedIntegratorStep`.
pub type Fmi2CompletedIntegratorStepFn = unsafe extern "C" fn(
    c: Fmi2Component,
    no_set_fmu_state_prior: Fmi2Boolean,
    enter_event_mode: *mut Fmi2Boolean,
    terminate_simulation: *mut Fmi2Boolean,
) -> Fmi2Status;

/// `fmi3InstantiateModelExchange`.
pub type Fmi3InstantiateModelExchangeFn = unsafe extern "C" fn(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    visible: bool,
    logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<super::Fmi3LogMessageCallback>,
) -> Fmi3Instance;
/// `fmi3SetTime`.
pub type Fmi3SetTimeFn = unsafe extern "C" fn(c: Fmi3Instance, time: f64) -> Fmi3Status;
/// `fmi3SetContinuousStates`.
pub type Fmi3SetStatesFn =
    unsafe extern "C" fn(c: Fmi3Instance, x: *const f64, nx: usize) -> Fmi3Status;
/// `fmi3GetContinuousStates`, `fmi3GetContinuousStateDerivatives`,
/// `fmi3GetEventIndicators`, `fmi3GetNominalsOfContinuousStates`.
pub type Fmi3GetVectorFn =
    unsafe extern "C" fn(c: Fmi3Instance, x: *mut f64, nx: usize) -> Fmi3Status;
/// `fmi3EnterEventMode`, `fmi3EnterContinuousTimeMode`.
pub type Fmi3ModeFn = unsafe extern "C" fn(c: Fmi3Instance) -> Fmi3Status;
/// `fmi3UpdateDiscreteStates`.
pub type Fmi3UpdateDiscreteStatesFn = unsafe extern "C" fn(
    c: Fmi3Instance,
    discrete_states_need_update: *mut bool,
    terminate_simulation: *mut bool,
    nominals_changed: *mut bool,
    values_changed: *mut bool,
    next_event_time_defined: *mut bool,
    next_event_time: *mut f64,
) -> Fmi3Status;
/// `fmi3CompletedIntegratorStep`.
pub type Fmi3CompletedIntegratorStepFn = unsafe extern "C" fn(
    c: Fmi3Instance,
    no_set_fmu_state_prior: bool,
    enter_event_mode: *mut bool,
    terminate_simulation: *mut bool,
) -> Fmi3Status;

/// The FMI 2.0 model-exchange functions trocar calls.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fmi2MeApi {
    pub(crate) set_time: Fmi2SetTimeFn,
    pub(crate) set_continuous_states: Fmi2SetStatesFn,
    pub(crate) get_continuous_states: Fmi2GetVectorFn,
    pub(crate) get_derivatives: Fmi2GetVectorFn,
    pub(crate) get_event_indicators: Fmi2GetVectorFn,
    pub(crate) get_nominals: Fmi2GetVectorFn,
    pub(crate) enter_event_mode: Fmi2ModeFn,
    pub(crate) new_discrete_states: Fmi2NewDiscreteStatesFn,
    pub(crate) enter_continuous_time_mode: Fmi2ModeFn,
    pub(crate) completed_integrator_step: Fmi2CompletedIntegratorStepFn,
}

impl Fmi2MeApi {
    pub(crate) fn load(lib: &libloading::Library, path: &Path) -> Result<Self> {
        // SAFETY (every call): each type is the standard's signature of
        // the function of that name.
        unsafe {
            Ok(Self {
                set_time: symbol(lib, path, "fmi2SetTime")?,
                set_continuous_states: symbol(lib, path, "fmi2SetContinuousStates")?,
                get_continuous_states: symbol(lib, path, "fmi2GetContinuousStates")?,
                get_derivatives: symbol(lib, path, "fmi2GetDerivatives")?,
                get_event_indicators: symbol(lib, path, "fmi2GetEventIndicators")?,
                get_nominals: symbol(lib, path, "fmi2GetNominalsOfContinuousStates")?,
                enter_event_mode: symbol(lib, path, "fmi2EnterEventMode")?,
                new_discrete_states: symbol(lib, path, "fmi2NewDiscreteStates")?,
                enter_continuous_time_mode: symbol(lib, path, "fmi2EnterContinuousTimeMode")?,
                completed_integrator_step: symbol(lib, path, "fmi2CompletedIntegratorStep")?,
            })
        }
    }
}

/// The FMI 3.0 model-exchange functions trocar calls.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fmi3MeApi {
    pub(crate) instantiate: Fmi3InstantiateModelExchangeFn,
    pub(crate) set_time: Fmi3SetTimeFn,
    pub(crate) set_continuous_states: Fmi3SetStatesFn,
    pub(crate) get_continuous_states: Fmi3GetVectorFn,
    pub(crate) get_derivatives: Fmi3GetVectorFn,
    pub(crate) get_event_indicators: Fmi3GetVectorFn,
    pub(crate) get_nominals: Fmi3GetVectorFn,
    pub(crate) enter_event_mode: Fmi3ModeFn,
    pub(crate) update_discrete_states: Fmi3UpdateDiscreteStatesFn,
    pub(crate) enter_continuous_time_mode: Fmi3ModeFn,
    pub(crate) completed_integrator_step: Fmi3CompletedIntegratorStepFn,
}

impl Fmi3MeApi {
    pub(crate) fn load(lib: &libloading::Library, path: &Path) -> Result<Self> {
        // SAFETY (every call): each type is the standard's signature of
        // the function of that name.
        unsafe {
            Ok(Self {
                instantiate: symbol(lib, path, "fmi3InstantiateModelExchange")?,
                set_time: symbol(lib, path, "fmi3SetTime")?,
                set_continuous_states: symbol(lib, path, "fmi3SetContinuousStates")?,
                get_continuous_states: symbol(lib, path, "fmi3GetContinuousStates")?,
                get_derivatives: symbol(lib, path, "fmi3GetContinuousStateDerivatives")?,
                get_event_indicators: symbol(lib, path, "fmi3GetEventIndicators")?,
                get_nominals: symbol(lib, path, "fmi3GetNominalsOfContinuousStates")?,
                enter_event_mode: symbol(lib, path, "fmi3EnterEventMode")?,
                update_discrete_states: symbol(lib, path, "fmi3UpdateDiscreteStates")?,
                enter_continuous_time_mode: symbol(lib, path, "fmi3EnterContinuousTimeMode")?,
                completed_integrator_step: symbol(lib, path, "fmi3CompletedIntegratorStep")?,
            })
        }
    }
}

/// What an event update (`fmi2NewDiscreteStates` /
/// `fmi3UpdateDiscreteStates`) reported.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EventUpdate {
    /// Call the update again.
    pub again: bool,
    /// The model asks to end the run.
    pub terminate: bool,
    /// The states' nominal values changed.
    pub nominals_changed: bool,
    /// The continuous states were re-initialised.
    pub values_changed: bool,
    /// The next time event, if one is announced.
    pub next_event_time: Option<f64>,
}

/// Which vector a getter reads.
#[derive(Debug, Clone, Copy)]
enum Vector {
    States,
    Derivatives,
    Indicators,
    Nominals,
}

enum Me {
    V2(Fmi2MeApi),
    V3(Fmi3MeApi),
}

impl Instance {
    fn me(&self, function: &'static str) -> Result<Me> {
        self.alive()?;
        match self.binary.api {
            Api::V2(a) => a.me.map(Me::V2),
            Api::V3(a) => a.me.map(Me::V3),
        }
        .ok_or_else(|| {
            Error::Value(format!(
                "{}: {function} needs a model-exchange instance; this one is co-simulation",
                self.name
            ))
        })
    }

    /// `fmi2SetTime` / `fmi3SetTime`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn set_time(&mut self, t: f64) -> Result<()> {
        let (s, f) = match self.me("setTime")? {
            // SAFETY: a live model-exchange instance of this binary.
            Me::V2(a) => (unsafe { (a.set_time)(self.raw, t) }, "fmi2SetTime"),
            // SAFETY: as above.
            Me::V3(a) => (unsafe { (a.set_time)(self.raw, t) }, "fmi3SetTime"),
        };
        self.check(f, s, Some(t))
    }

    /// Sets the continuous states.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Result<()> {
        let (s, f) = match self.me("setContinuousStates")? {
            // SAFETY: a live instance; x is valid for x.len() reads.
            Me::V2(a) => (
                unsafe { (a.set_continuous_states)(self.raw, x.as_ptr(), x.len()) },
                "fmi2SetContinuousStates",
            ),
            // SAFETY: as above.
            Me::V3(a) => (
                unsafe { (a.set_continuous_states)(self.raw, x.as_ptr(), x.len()) },
                "fmi3SetContinuousStates",
            ),
        };
        self.check(f, s, None)
    }

    fn get_vector(&mut self, which: Vector, out: &mut [f64]) -> Result<()> {
        let me = self.me("a model-exchange getter")?;
        let (p, n) = (out.as_mut_ptr(), out.len());
        let (s, f) = match (me, which) {
            // SAFETY (every arm): a live instance; out is valid for n writes.
            (Me::V2(a), Vector::States) => (
                unsafe { (a.get_continuous_states)(self.raw, p, n) },
                "fmi2GetContinuousStates",
            ),
            (Me::V2(a), Vector::Derivatives) => (
                unsafe { (a.get_derivatives)(self.raw, p, n) },
                "fmi2GetDerivatives",
            ),
            (Me::V2(a), Vector::Indicators) => (
                unsafe { (a.get_event_indicators)(self.raw, p, n) },
                "fmi2GetEventIndicators",
            ),
            (Me::V2(a), Vector::Nominals) => (
                unsafe { (a.get_nominals)(self.raw, p, n) },
                "fmi2GetNominalsOfContinuousStates",
            ),
            (Me::V3(a), Vector::States) => (
                unsafe { (a.get_continuous_states)(self.raw, p, n) },
                "fmi3GetContinuousStates",
            ),
            (Me::V3(a), Vector::Derivatives) => (
                unsafe { (a.get_derivatives)(self.raw, p, n) },
                "fmi3GetContinuousStateDerivatives",
            ),
            (Me::V3(a), Vector::Indicators) => (
                unsafe { (a.get_event_indicators)(self.raw, p, n) },
                "fmi3GetEventIndicators",
            ),
            (Me::V3(a), Vector::Nominals) => (
                unsafe { (a.get_nominals)(self.raw, p, n) },
                "fmi3GetNominalsOfContinuousStates",
            ),
        };
        self.check(f, s, None)
    }

    /// Reads the continuous states into `x`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()> {
        self.get_vector(Vector::States, x)
    }

    /// Reads the states' derivatives into `dx`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()> {
        self.get_vector(Vector::Derivatives, dx)
    }

    /// Reads the event indicators into `z`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<()> {
        if z.is_empty() {
            return Ok(());
        }
        self.get_vector(Vector::Indicators, z)
    }

    /// Reads the states' nominal values into `n`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn get_nominals(&mut self, n: &mut [f64]) -> Result<()> {
        self.get_vector(Vector::Nominals, n)
    }

    /// Enters event mode.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn enter_event_mode(&mut self) -> Result<()> {
        let (s, f) = match self.me("enterEventMode")? {
            // SAFETY: a live model-exchange instance.
            Me::V2(a) => (
                unsafe { (a.enter_event_mode)(self.raw) },
                "fmi2EnterEventMode",
            ),
            // SAFETY: as above.
            Me::V3(a) => (
                unsafe { (a.enter_event_mode)(self.raw) },
                "fmi3EnterEventMode",
            ),
        };
        self.check(f, s, None)
    }

    /// Enters continuous-time mode.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn enter_continuous_time_mode(&mut self) -> Result<()> {
        let (s, f) = match self.me("enterContinuousTimeMode")? {
            // SAFETY: a live model-exchange instance.
            Me::V2(a) => (
                unsafe { (a.enter_continuous_time_mode)(self.raw) },
                "fmi2EnterContinuousTimeMode",
            ),
            // SAFETY: as above.
            Me::V3(a) => (
                unsafe { (a.enter_continuous_time_mode)(self.raw) },
                "fmi3EnterContinuousTimeMode",
            ),
        };
        self.check(f, s, None)
    }

    /// One event update: `fmi2NewDiscreteStates` / `fmi3UpdateDiscreteStates`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn update_discrete_states(&mut self) -> Result<EventUpdate> {
        match self.me("updateDiscreteStates")? {
            Me::V2(a) => {
                let mut info = Fmi2EventInfo::default();
                // SAFETY: a live instance; info is a valid out-pointer.
                let s = unsafe { (a.new_discrete_states)(self.raw, &raw mut info) };
                self.check("fmi2NewDiscreteStates", s, None)?;
                Ok(EventUpdate {
                    again: info.new_discrete_states_needed != 0,
                    terminate: info.terminate_simulation != 0,
                    nominals_changed: info.nominals_changed != 0,
                    values_changed: info.values_changed != 0,
                    next_event_time: (info.next_event_time_defined != 0)
                        .then_some(info.next_event_time),
                })
            }
            Me::V3(a) => {
                let (mut again, mut term, mut nom, mut val, mut def) =
                    (false, false, false, false, false);
                let mut next = 0.0;
                // SAFETY: a live instance; valid out-pointers.
                let s = unsafe {
                    (a.update_discrete_states)(
                        self.raw,
                        &raw mut again,
                        &raw mut term,
                        &raw mut nom,
                        &raw mut val,
                        &raw mut def,
                        &raw mut next,
                    )
                };
                self.check("fmi3UpdateDiscreteStates", s, None)?;
                Ok(EventUpdate {
                    again,
                    terminate: term,
                    nominals_changed: nom,
                    values_changed: val,
                    next_event_time: def.then_some(next),
                })
            }
        }
    }

    /// `completedIntegratorStep`: `(enter event mode, terminate)`.
    ///
    /// # Errors
    /// Not a model-exchange instance, or the FMU's status.
    pub fn completed_integrator_step(&mut self) -> Result<(bool, bool)> {
        match self.me("completedIntegratorStep")? {
            Me::V2(a) => {
                let (mut event, mut term) = (0, 0);
                // SAFETY: a live instance; valid out-pointers.
                let s = unsafe {
                    (a.completed_integrator_step)(
                        self.raw,
                        super::FMI2_TRUE,
                        &raw mut event,
                        &raw mut term,
                    )
                };
                self.check("fmi2CompletedIntegratorStep", s, None)?;
                Ok((event != 0, term != 0))
            }
            Me::V3(a) => {
                let (mut event, mut term) = (false, false);
                // SAFETY: a live instance; valid out-pointers.
                let s = unsafe {
                    (a.completed_integrator_step)(self.raw, true, &raw mut event, &raw mut term)
                };
                self.check("fmi3CompletedIntegratorStep", s, None)?;
                Ok((event, term))
            }
        }
    }
}

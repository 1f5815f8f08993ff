//! The `fmi3*` entry points (FMI 3.0 co-simulation, no event mode): the
//! same controller behind the same helpers as FMI 2.0. Value references are
//! unique across types in 3.0: the reals as in 2.0, then
//! `interpolation_points` (Int32) and `time`.

use std::ffi::{CStr, CString, c_char, c_void};
use std::panic::catch_unwind;

use trocar_fmi::ffi::{
    FMI3_ERROR, FMI3_OK, Fmi3Instance, Fmi3InstanceEnvironment, Fmi3IntermediateUpdateCallback,
    Fmi3LogMessageCallback, Fmi3Status, Fmi3String, Fmi3ValueReference,
};

use super::{Component, Logger, slice, slice_mut, with};
use crate::{Controller, Phase};

/// Logs through an FMI 3.0 logger (not variadic).
pub(super) fn log_to(
    logger: Option<Fmi3LogMessageCallback>,
    env: *mut c_void,
    status: Fmi3Status,
    category: &str,
    message: &str,
) {
    let Some(logger) = logger else { return };
    let cat = CString::new(category).unwrap_or_default();
    let msg = CString::new(message.replace('\0', " ")).unwrap_or_default();
    // SAFETY: the importer's callback with valid NUL-terminated strings.
    unsafe { logger(env, status, cat.as_ptr(), msg.as_ptr()) };
}

/// `fmi3GetVersion`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3InstantiateCoSimulation`.
///
/// # Safety
/// The FMI 3.0 contract: valid strings (null is refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: Fmi3String,
    instantiation_token: Fmi3String,
    resource_path: Fmi3String,
    _visible: bool,
    _logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const Fmi3ValueReference,
    _n_required_intermediate_variables: usize,
    instance_environment: Fmi3InstanceEnvironment,
    log_message: Option<Fmi3LogMessageCallback>,
    _intermediate_update: Option<Fmi3IntermediateUpdateCallback>,
) -> Fmi3Instance {
    let cstr = |p: Fmi3String| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the importer's NUL-terminated string.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let refuse = |m: &str| {
        log_to(
            log_message,
            instance_environment,
            FMI3_ERROR,
            "logStatusError",
            m,
        );
        std::ptr::null_mut()
    };
    if event_mode_used {
        return refuse("this FMU has no event mode (hasEventMode=\"false\")");
    }
    let resources = std::path::PathBuf::from(cstr(resource_path));
    if resources.as_os_str().is_empty() {
        return refuse("no resource path: the controller reads its robot from resources/");
    }
    let token = cstr(instantiation_token);
    let name = CString::new(cstr(instance_name)).unwrap_or_default();
    match catch_unwind(|| Controller::new(&token, &resources)) {
        Ok(Ok(ctrl)) => Box::into_raw(Box::new(Component {
            name,
            logger: Logger::V3(log_message),
            env: instance_environment,
            ctrl,
        }))
        .cast(),
        Ok(Err(e)) => refuse(&e),
        Err(_) => refuse("internal error (panic) while instantiating"),
    }
}

/// `fmi3FreeInstance`.
///
/// # Safety
/// `instance` from `fmi3InstantiateCoSimulation`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(instance: Fmi3Instance) {
    if !instance.is_null() {
        // SAFETY: the Box leaked at instantiation, freed exactly once.
        drop(unsafe { Box::from_raw(instance.cast::<Component>()) });
    }
}

/// `fmi3SetDebugLogging`: accepted; this FMU logs errors only.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetDebugLogging(
    instance: Fmi3Instance,
    _on: bool,
    _n: usize,
    _categories: *const Fmi3String,
) -> Fmi3Status {
    with(instance, |_| FMI3_OK)
}

/// `fmi3EnterInitializationMode`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterInitializationMode(
    instance: Fmi3Instance,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> Fmi3Status {
    with(instance, |comp| {
        comp.ctrl.phase = Phase::Initialization;
        comp.ctrl.time = start_time;
        FMI3_OK
    })
}

/// `fmi3ExitInitializationMode`: builds the controller at the joint inputs
/// and enters step mode.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3ExitInitializationMode(instance: Fmi3Instance) -> Fmi3Status {
    with(instance, |comp| match comp.ctrl.exit_initialization() {
        Ok(()) => FMI3_OK,
        Err(e) => comp.fail(&e),
    })
}

/// `fmi3Terminate`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3Terminate(instance: Fmi3Instance) -> Fmi3Status {
    with(instance, |comp| {
        comp.ctrl.phase = Phase::Terminated;
        FMI3_OK
    })
}

/// `fmi3GetFloat64`: the reals, and `time`.
///
/// # Safety
/// Arrays of `n_vr` references and `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: Fmi3Instance,
    vr: *const Fmi3ValueReference,
    n_vr: usize,
    values: *mut f64,
    n_values: usize,
) -> Fmi3Status {
    with(instance, |comp| {
        // SAFETY: the caller's arrays.
        let (Some(vr), Some(out)) = (unsafe { slice(vr, n_vr) }, unsafe {
            slice_mut(values, n_values)
        }) else {
            return comp.fail("fmi3GetFloat64: null array");
        };
        let time = Some(comp.ctrl.layout.time_v3());
        match comp.ctrl.get_reals(vr, out, time) {
            Ok(()) => FMI3_OK,
            Err(e) => comp.fail(&format!("fmi3GetFloat64: {e}")),
        }
    })
}

/// `fmi3SetFloat64`.
///
/// # Safety
/// Arrays of `n_vr` references and `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: Fmi3Instance,
    vr: *const Fmi3ValueReference,
    n_vr: usize,
    values: *const f64,
    n_values: usize,
) -> Fmi3Status {
    with(instance, |comp| {
        // SAFETY: the caller's arrays.
        let (Some(vr), Some(vals)) = (unsafe { slice(vr, n_vr) }, unsafe {
            slice(values, n_values)
        }) else {
            return comp.fail("fmi3SetFloat64: null array");
        };
        let r = comp.ctrl.set_reals(vr, vals);
        comp.set_status(r, "fmi3SetFloat64")
    })
}

/// `fmi3GetInt32`: `interpolation_points`.
///
/// # Safety
/// Arrays of `n_vr` references and `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt32(
    instance: Fmi3Instance,
    vr: *const Fmi3ValueReference,
    n_vr: usize,
    values: *mut i32,
    n_values: usize,
) -> Fmi3Status {
    with(instance, |comp| {
        // SAFETY: the caller's arrays.
        let (Some(vr), Some(out)) = (unsafe { slice(vr, n_vr) }, unsafe {
            slice_mut(values, n_values)
        }) else {
            return comp.fail("fmi3GetInt32: null array");
        };
        let own = comp.ctrl.layout.interpolation_points_v3();
        match comp.ctrl.get_integers(vr, out, own) {
            Ok(()) => FMI3_OK,
            Err(e) => comp.fail(&format!("fmi3GetInt32: {e}")),
        }
    })
}

/// `fmi3SetInt32`: `interpolation_points`, before initialisation ends.
///
/// # Safety
/// Arrays of `n_vr` references and `n_values` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt32(
    instance: Fmi3Instance,
    vr: *const Fmi3ValueReference,
    n_vr: usize,
    values: *const i32,
    n_values: usize,
) -> Fmi3Status {
    with(instance, |comp| {
        // SAFETY: the caller's arrays.
        let (Some(vr), Some(vals)) = (unsafe { slice(vr, n_vr) }, unsafe {
            slice(values, n_values)
        }) else {
            return comp.fail("fmi3SetInt32: null array");
        };
        let own = comp.ctrl.layout.interpolation_points_v3();
        match comp.ctrl.set_integers(vr, vals, own) {
            Ok(()) => FMI3_OK,
            Err(e) => comp.fail(&format!("fmi3SetInt32: {e}")),
        }
    })
}

/// `fmi3DoStep`: one controller step; never ends the run on its own.
///
/// # Safety
/// Valid out-pointers (null ones are skipped).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    instance: Fmi3Instance,
    t: f64,
    h: f64,
    _no_set_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Fmi3Status {
    with(instance, |comp| {
        let status = if comp.ctrl.phase == Phase::Step {
            match comp.ctrl.do_step(t, h) {
                Ok(()) => FMI3_OK,
                Err(e) => comp.fail(&e),
            }
        } else {
            comp.fail("fmi3DoStep outside step mode (call fmi3ExitInitializationMode first)")
        };
        // SAFETY: the importer's out-pointers, each checked for null.
        unsafe {
            for p in [event_handling_needed, terminate_simulation, early_return] {
                if !p.is_null() {
                    *p = false;
                }
            }
            if !last_successful_time.is_null() {
                *last_successful_time = comp.ctrl.time;
            }
        }
        status
    })
}

/// Functions of the FMI 3.0 API this FMU does not provide (its capability
/// flags say so): each logs and returns fmi3Error. FMPy binds every name.
macro_rules! unsupported3 {
    ($($name:ident),* $(,)?) => {$(
        #[doc = concat!("`", stringify!($name), "`: not supported by this FMU.")]
        #[unsafe(no_mangle)]
        pub extern "C" fn $name(instance: Fmi3Instance) -> Fmi3Status {
            with(instance, |comp| {
                comp.log(FMI3_ERROR, "logStatusError", concat!(stringify!($name), " is not supported by this FMU"));
                FMI3_ERROR
            })
        }
    )*};
}

unsupported3!(
    fmi3Reset,
    fmi3EnterConfigurationMode,
    fmi3ExitConfigurationMode,
    fmi3EnterEventMode,
    fmi3EnterStepMode,
    fmi3EnterContinuousTimeMode,
    fmi3CompletedIntegratorStep,
    fmi3UpdateDiscreteStates,
    fmi3EvaluateDiscreteStates,
    fmi3ActivateModelPartition,
    fmi3GetFloat32,
    fmi3SetFloat32,
    fmi3GetInt8,
    fmi3SetInt8,
    fmi3GetUInt8,
    fmi3SetUInt8,
    fmi3GetInt16,
    fmi3SetInt16,
    fmi3GetUInt16,
    fmi3SetUInt16,
    fmi3GetUInt32,
    fmi3SetUInt32,
    fmi3GetInt64,
    fmi3SetInt64,
    fmi3GetUInt64,
    fmi3SetUInt64,
    fmi3GetBoolean,
    fmi3SetBoolean,
    fmi3GetString,
    fmi3SetString,
    fmi3GetBinary,
    fmi3SetBinary,
    fmi3GetClock,
    fmi3SetClock,
    fmi3GetIntervalDecimal,
    fmi3GetIntervalFraction,
    fmi3SetIntervalDecimal,
    fmi3SetIntervalFraction,
    fmi3GetShiftDecimal,
    fmi3GetShiftFraction,
    fmi3SetShiftDecimal,
    fmi3SetShiftFraction,
    fmi3GetFMUState,
    fmi3SetFMUState,
    fmi3FreeFMUState,
    fmi3SerializedFMUStateSize,
    fmi3SerializeFMUState,
    fmi3DeserializeFMUState,
    fmi3GetDirectionalDerivative,
    fmi3GetAdjointDerivative,
    fmi3GetOutputDerivatives,
    fmi3GetNumberOfVariableDependencies,
    fmi3GetVariableDependencies,
    fmi3SetTime,
    fmi3SetContinuousStates,
    fmi3GetContinuousStates,
    fmi3GetContinuousStateDerivatives,
    fmi3GetEventIndicators,
    fmi3GetNominalsOfContinuousStates,
    fmi3GetNumberOfContinuousStates,
    fmi3GetNumberOfEventIndicators,
);

/// `fmi3InstantiateModelExchange`: this FMU is co-simulation only.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3InstantiateModelExchange() -> Fmi3Instance {
    std::ptr::null_mut()
}

/// `fmi3InstantiateScheduledExecution`: this FMU is co-simulation only.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3InstantiateScheduledExecution() -> Fmi3Instance {
    std::ptr::null_mut()
}

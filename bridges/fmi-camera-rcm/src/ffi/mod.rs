//! The `fmi2*` entry points. Each one checks its pointers, catches panics
//! (an unwind must not cross into the importer) and works on the
//! [`Controller`] behind the component pointer.

use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};

use trocar_fmi::ffi::{
    FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL, FMI2_OK, Fmi2Boolean, Fmi2CallbackFunctions,
    Fmi2CallbackLogger, Fmi2Component, Fmi2ComponentEnvironment, Fmi2Real, Fmi2Status, Fmi2String,
    Fmi2ValueReference, Fmi3LogMessageCallback,
};

pub mod fmi3;

use crate::{Controller, Phase, uri_to_path};

/// The importer's logger, of the FMI version it instantiated us with.
#[derive(Clone, Copy)]
pub(crate) enum Logger {
    V2(Option<Fmi2CallbackLogger>),
    V3(Option<Fmi3LogMessageCallback>),
}

/// What the importer handed us, plus the controller. FMI 2.0 and 3.0
/// statuses have the same numbers (OK 0 … Fatal 4), so the helpers serve
/// both.
pub(crate) struct Component {
    name: CString,
    logger: Logger,
    env: Fmi2ComponentEnvironment,
    ctrl: Controller,
}

impl Component {
    fn log(&self, status: Fmi2Status, category: &str, message: &str) {
        match self.logger {
            Logger::V2(l) => log_to(l, self.env, &self.name, status, category, message),
            Logger::V3(l) => fmi3::log_to(l, self.env, status, category, message),
        }
    }

    /// The status of a set: OK, Discard (a non-finite value, logged), or
    /// Error.
    fn set_status(&mut self, r: Result<Option<String>, String>, function: &str) -> Fmi2Status {
        match r {
            Ok(None) => FMI2_OK,
            Ok(Some(m)) => {
                self.log(
                    FMI2_DISCARD,
                    "logStatusDiscard",
                    &format!("{function}: {m}"),
                );
                FMI2_DISCARD
            }
            Err(e) => self.fail(&format!("{function}: {e}")),
        }
    }

    fn fail(&mut self, message: &str) -> Fmi2Status {
        self.log(FMI2_ERROR, "logStatusError", message);
        self.ctrl.phase = Phase::Failed;
        FMI2_ERROR
    }
}

fn log_to(
    logger: Option<Fmi2CallbackLogger>,
    env: Fmi2ComponentEnvironment,
    name: &CStr,
    status: Fmi2Status,
    category: &str,
    message: &str,
) {
    let Some(logger) = logger else { return };
    let cat = CString::new(category).unwrap_or_default();
    let msg = CString::new(message.replace('\0', " ")).unwrap_or_default();
    // SAFETY: the importer's logger, called with valid NUL-terminated
    // strings; the message goes in as an argument of "%s", never as the
    // format, so a '%' in it cannot be misread.
    unsafe {
        logger(
            env,
            name.as_ptr(),
            status,
            cat.as_ptr(),
            c"%s".as_ptr(),
            msg.as_ptr(),
        )
    };
}

/// Runs `f` on the component, catching panics and refusing a null or
/// failed instance.
pub(crate) fn with(c: Fmi2Component, f: impl FnOnce(&mut Component) -> Fmi2Status) -> Fmi2Status {
    if c.is_null() {
        return FMI2_ERROR;
    }
    // SAFETY: c came from fmi2Instantiate (a leaked Box<Component>) and the
    // importer does not call one instance from two threads at once.
    let comp = unsafe { &mut *c.cast::<Component>() };
    if comp.ctrl.phase == Phase::Failed {
        return FMI2_ERROR;
    }
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(s) => s,
        Err(_) => {
            comp.log(
                FMI2_FATAL,
                "logStatusFatal",
                "internal error (panic) in the controller",
            );
            comp.ctrl.phase = Phase::Failed;
            FMI2_FATAL
        }
    }
}

/// # Safety
/// A valid array of `n` elements, or n = 0.
pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the caller's contract.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// # Safety
/// A valid writable array of `n` elements, or n = 0.
pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the caller's contract.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// `fmi2GetTypesPlatform`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2Instantiate`.
///
/// # Safety
/// The FMI 2.0 contract: valid strings and callbacks (null is refused).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: Fmi2String,
    fmu_type: c_int,
    guid: Fmi2String,
    resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    _logging_on: Fmi2Boolean,
) -> Fmi2Component {
    if functions.is_null() {
        return std::ptr::null_mut();
    }
    // SAFETY: non-null, and the standard says it stays valid for the
    // instance's life; we copy what we need.
    let cb = unsafe { *functions };
    let cstr = |p: Fmi2String| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the importer's NUL-terminated string.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let name = CString::new(cstr(instance_name)).unwrap_or_default();
    let refuse = |m: &str| {
        log_to(
            cb.logger,
            cb.component_environment,
            &name,
            FMI2_ERROR,
            "logStatusError",
            m,
        );
        std::ptr::null_mut()
    };
    if fmu_type != trocar_fmi::ffi::FMI2_COSIMULATION {
        return refuse("this FMU has co-simulation only (fmuType must be fmi2CoSimulation)");
    }
    let resources = match uri_to_path(&cstr(resource_location)) {
        Ok(p) => p,
        Err(e) => return refuse(&e),
    };
    let guid = cstr(guid);
    match catch_unwind(|| Controller::new(&guid, &resources)) {
        Ok(Ok(ctrl)) => Box::into_raw(Box::new(Component {
            name,
            logger: Logger::V2(cb.logger),
            env: cb.component_environment,
            ctrl,
        }))
        .cast(),
        Ok(Err(e)) => refuse(&e),
        Err(_) => refuse("internal error (panic) while instantiating"),
    }
}

/// `fmi2FreeInstance`.
///
/// # Safety
/// `c` from `fmi2Instantiate`, freed once.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if !c.is_null() {
        // SAFETY: the Box leaked by fmi2Instantiate, freed exactly once.
        drop(unsafe { Box::from_raw(c.cast::<Component>()) });
    }
}

/// `fmi2SetDebugLogging`: accepted; this FMU logs errors only.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    _on: Fmi2Boolean,
    _n: usize,
    _categories: *const Fmi2String,
) -> Fmi2Status {
    with(c, |_| FMI2_OK)
}

/// `fmi2SetupExperiment`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tol_defined: Fmi2Boolean,
    _tol: Fmi2Real,
    _start: Fmi2Real,
    _stop_defined: Fmi2Boolean,
    _stop: Fmi2Real,
) -> Fmi2Status {
    with(c, |_| FMI2_OK)
}

/// `fmi2EnterInitializationMode`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| {
        comp.ctrl.phase = Phase::Initialization;
        FMI2_OK
    })
}

/// `fmi2ExitInitializationMode`: builds the controller at the joint inputs.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| match comp.ctrl.exit_initialization() {
        Ok(()) => FMI2_OK,
        Err(e) => comp.fail(&e),
    })
}

/// `fmi2Terminate`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| {
        comp.ctrl.phase = Phase::Terminated;
        FMI2_OK
    })
}

/// `fmi2Reset`: not supported (instantiate again).
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    with(c, |comp| {
        comp.log(
            FMI2_ERROR,
            "logStatusError",
            "fmi2Reset is not supported: free and instantiate again",
        );
        FMI2_ERROR
    })
}

/// `fmi2GetReal`.
///
/// # Safety
/// Arrays of `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    with(c, |comp| {
        // SAFETY: the caller's arrays of nvr elements.
        let (Some(vr), Some(out)) = (unsafe { slice(vr, nvr) }, unsafe { slice_mut(value, nvr) })
        else {
            return comp.fail("fmi2GetReal: null array");
        };
        match comp.ctrl.get_reals(vr, out, None) {
            Ok(()) => FMI2_OK,
            Err(e) => comp.fail(&format!("fmi2GetReal: {e}")),
        }
    })
}

/// `fmi2SetReal`.
///
/// # Safety
/// Arrays of `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Real,
) -> Fmi2Status {
    with(c, |comp| {
        // SAFETY: the caller's arrays of nvr elements.
        let (Some(vr), Some(vals)) = (unsafe { slice(vr, nvr) }, unsafe { slice(value, nvr) })
        else {
            return comp.fail("fmi2SetReal: null array");
        };
        {
            let r = comp.ctrl.set_reals(vr, vals);
            comp.set_status(r, "fmi2SetReal")
        }
    })
}

/// `fmi2GetInteger`: `interpolation_points` (value reference 0).
///
/// # Safety
/// Arrays of `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut c_int,
) -> Fmi2Status {
    with(c, |comp| {
        // SAFETY: the caller's arrays of nvr elements.
        let (Some(vr), Some(out)) = (unsafe { slice(vr, nvr) }, unsafe { slice_mut(value, nvr) })
        else {
            return comp.fail("fmi2GetInteger: null array");
        };
        match comp.ctrl.get_integers(vr, out, 0) {
            Ok(()) => FMI2_OK,
            Err(e) => comp.fail(&format!("fmi2GetInteger: {e}")),
        }
    })
}

/// `fmi2SetInteger`: `interpolation_points`, before initialisation ends.
///
/// # Safety
/// Arrays of `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const c_int,
) -> Fmi2Status {
    with(c, |comp| {
        // SAFETY: the caller's arrays of nvr elements.
        let (Some(vr), Some(vals)) = (unsafe { slice(vr, nvr) }, unsafe { slice(value, nvr) })
        else {
            return comp.fail("fmi2SetInteger: null array");
        };
        match comp.ctrl.set_integers(vr, vals, 0) {
            Ok(()) => FMI2_OK,
            Err(e) => comp.fail(&format!("fmi2SetInteger: {e}")),
        }
    })
}

/// `fmi2GetBoolean` / `fmi2SetBoolean` / strings: this FMU has none, so
/// any value reference is an error (an empty request is fine).
fn no_variables(c: Fmi2Component, nvr: usize, what: &str) -> Fmi2Status {
    with(c, |comp| {
        if nvr == 0 {
            FMI2_OK
        } else {
            comp.fail(&format!("{what}: this FMU has no variables of that type"))
        }
    })
}

/// `fmi2GetBoolean`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetBoolean(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _v: *mut Fmi2Boolean,
) -> Fmi2Status {
    no_variables(c, nvr, "fmi2GetBoolean")
}

/// `fmi2SetBoolean`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetBoolean(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _v: *const Fmi2Boolean,
) -> Fmi2Status {
    no_variables(c, nvr, "fmi2SetBoolean")
}

/// `fmi2GetString`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetString(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _v: *mut Fmi2String,
) -> Fmi2Status {
    no_variables(c, nvr, "fmi2GetString")
}

/// `fmi2SetString`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetString(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    nvr: usize,
    _v: *const Fmi2String,
) -> Fmi2Status {
    no_variables(c, nvr, "fmi2SetString")
}

/// `fmi2DoStep`: one controller step.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    t: Fmi2Real,
    h: Fmi2Real,
    _no_set_prior: Fmi2Boolean,
) -> Fmi2Status {
    with(c, |comp| {
        if comp.ctrl.phase != Phase::Step {
            return comp
                .fail("fmi2DoStep outside step mode (call fmi2ExitInitializationMode first)");
        }
        match comp.ctrl.do_step(t, h) {
            Ok(()) => FMI2_OK,
            Err(e) => comp.fail(&e),
        }
    })
}

/// `fmi2GetRealStatus`: the controller never ends a run on its own.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetRealStatus(
    c: Fmi2Component,
    _kind: c_int,
    _v: *mut Fmi2Real,
) -> Fmi2Status {
    with(c, |_| FMI2_DISCARD)
}

/// `fmi2GetBooleanStatus`: `fmi2Terminated` is always false.
///
/// # Safety
/// A valid `v`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Fmi2Component,
    kind: c_int,
    v: *mut Fmi2Boolean,
) -> Fmi2Status {
    with(c, |_| {
        if kind == trocar_fmi::ffi::FMI2_TERMINATED && !v.is_null() {
            // SAFETY: non-null out-pointer from the importer.
            unsafe { *v = trocar_fmi::ffi::FMI2_FALSE };
            FMI2_OK
        } else {
            FMI2_DISCARD
        }
    })
}

/// Functions this FMU does not provide (its capability flags say so):
/// each logs and returns fmi2Error.
macro_rules! unsupported {
    ($($name:ident),* $(,)?) => {$(
        #[doc = concat!("`", stringify!($name), "`: not supported by this FMU.")]
        #[unsafe(no_mangle)]
        pub extern "C" fn $name(c: Fmi2Component) -> Fmi2Status {
            with(c, |comp| {
                comp.log(FMI2_ERROR, "logStatusError", concat!(stringify!($name), " is not supported by this FMU"));
                FMI2_ERROR
            })
        }
    )*};
}

unsupported!(
    fmi2GetFMUstate,
    fmi2SetFMUstate,
    fmi2FreeFMUstate,
    fmi2SerializedFMUstateSize,
    fmi2SerializeFMUstate,
    fmi2DeSerializeFMUstate,
    fmi2GetDirectionalDerivative,
    fmi2SetRealInputDerivatives,
    fmi2GetRealOutputDerivatives,
    fmi2CancelStep,
    fmi2GetStatus,
    fmi2GetIntegerStatus,
    fmi2GetStringStatus,
);

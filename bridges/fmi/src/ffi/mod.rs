//! The FMI C interface: the types of FMI 2.0 and 3.0 co-simulation as the
//! standard's headers declare them, written out by hand (no bindgen, so no
//! libclang at build time), and the tables of function pointers the
//! importer loads from an FMU's binary. The exporter
//! (`trocar-fmu-camera-rcm`) implements the same signatures, so importer
//! and exporter share this one module.
//!
//! All `unsafe` of the importer is in this module: loading the library,
//! looking the symbols up, the logger callbacks, and (in [`instance`]) the
//! calls through the function table.

use std::ffi::{CStr, c_char, c_int, c_uint, c_void};
use std::path::Path;

use crate::Error;

pub mod exchange;
pub mod fmu;
pub mod instance;
mod log;

pub(crate) use log::{
    Fmi2LogEnv, LogSink, fmi2_calloc, fmi2_free, fmi3_logger, trocar_fmi2_logger,
};

// ---------------------------------------------------------------- FMI 2.0

/// `fmi2Component`: the FMU's instance.
pub type Fmi2Component = *mut c_void;
/// `fmi2ComponentEnvironment`: the importer's pointer, passed back to the logger.
pub type Fmi2ComponentEnvironment = *mut c_void;
/// `fmi2ValueReference`.
pub type Fmi2ValueReference = c_uint;
/// `fmi2Real`.
pub type Fmi2Real = f64;
/// `fmi2Integer`.
pub type Fmi2Integer = c_int;
/// `fmi2Boolean` (an `int`: 0 false, 1 true).
pub type Fmi2Boolean = c_int;
/// `fmi2String`.
pub type Fmi2String = *const c_char;
/// `fmi2Status`.
pub type Fmi2Status = c_int;

/// `fmi2OK`.
pub const FMI2_OK: Fmi2Status = 0;
/// `fmi2Warning`.
pub const FMI2_WARNING: Fmi2Status = 1;
/// `fmi2Discard`.
pub const FMI2_DISCARD: Fmi2Status = 2;
/// `fmi2Error`.
pub const FMI2_ERROR: Fmi2Status = 3;
/// `fmi2Fatal`.
pub const FMI2_FATAL: Fmi2Status = 4;
/// `fmi2Pending`.
pub const FMI2_PENDING: Fmi2Status = 5;
/// `fmi2True`.
pub const FMI2_TRUE: Fmi2Boolean = 1;
/// `fmi2False`.
pub const FMI2_FALSE: Fmi2Boolean = 0;
/// `fmi2CoSimulation` (of `fmi2Type`).
pub const FMI2_COSIMULATION: c_int = 1;
/// `fmi2LastSuccessfulTime` (of `fmi2StatusKind`).
pub const FMI2_LAST_SUCCESSFUL_TIME: c_int = 2;
/// `fmi2Terminated` (of `fmi2StatusKind`).
pub const FMI2_TERMINATED: c_int = 3;

/// `fmi2CallbackLogger`: variadic, `printf`-like.
pub type Fmi2CallbackLogger = unsafe extern "C" fn(
    env: Fmi2ComponentEnvironment,
    instance_name: Fmi2String,
    status: Fmi2Status,
    category: Fmi2String,
    message: Fmi2String,
    ...
);
/// `fmi2CallbackAllocateMemory`.
pub type Fmi2CallbackAllocateMemory = unsafe extern "C" fn(nobj: usize, size: usize) -> *mut c_void;
/// `fmi2CallbackFreeMemory`.
pub type Fmi2CallbackFreeMemory = unsafe extern "C" fn(obj: *mut c_void);
/// `fmi2StepFinished`.
pub type Fmi2StepFinished = unsafe extern "C" fn(env: Fmi2ComponentEnvironment, status: Fmi2Status);

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Fmi2CallbackFunctions {
    /// The logger (never null when trocar instantiates).
    pub logger: Option<Fmi2CallbackLogger>,
    /// `calloc`-like.
    pub allocate_memory: Option<Fmi2CallbackAllocateMemory>,
    /// `free`-like.
    pub free_memory: Option<Fmi2CallbackFreeMemory>,
    /// For asynchronous steps; trocar passes null.
    pub step_finished: Option<Fmi2StepFinished>,
    /// Passed back to `logger`.
    pub component_environment: Fmi2ComponentEnvironment,
}

/// `fmi2Instantiate`.
pub type Fmi2InstantiateFn = unsafe extern "C" fn(
    instance_name: Fmi2String,
    fmu_type: c_int,
    guid: Fmi2String,
    resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component;
/// `fmi2FreeInstance`.
pub type Fmi2FreeInstanceFn = unsafe extern "C" fn(c: Fmi2Component);
/// `fmi2SetupExperiment`.
pub type Fmi2SetupExperimentFn = unsafe extern "C" fn(
    c: Fmi2Component,
    tolerance_defined: Fmi2Boolean,
    tolerance: Fmi2Real,
    start_time: Fmi2Real,
    stop_time_defined: Fmi2Boolean,
    stop_time: Fmi2Real,
) -> Fmi2Status;
/// `fmi2EnterInitializationMode`, `fmi2ExitInitializationMode`, `fmi2Terminate`, `fmi2Reset`.
pub type Fmi2ComponentFn = unsafe extern "C" fn(c: Fmi2Component) -> Fmi2Status;
/// `fmi2GetReal`.
pub type Fmi2GetRealFn = unsafe extern "C" fn(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Real,
) -> Fmi2Status;
/// `fmi2GetInteger` and `fmi2GetBoolean` (both `int`).
pub type Fmi2GetIntFn = unsafe extern "C" fn(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut c_int,
) -> Fmi2Status;
/// `fmi2GetString`.
pub type Fmi2GetStringFn = unsafe extern "C" fn(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2String,
) -> Fmi2Status;
/// `fmi2SetReal`.
pub type Fmi2SetRealFn = unsafe extern "C" fn(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Real,
) -> Fmi2Status;
/// `fmi2SetInteger` and `fmi2SetBoolean`.
pub type Fmi2SetIntFn = unsafe extern "C" fn(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const c_int,
) -> Fmi2Status;
/// `fmi2SetString`.
pub type Fmi2SetStringFn = unsafe extern "C" fn(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2String,
) -> Fmi2Status;
/// `fmi2DoStep`.
pub type Fmi2DoStepFn = unsafe extern "C" fn(
    c: Fmi2Component,
    current_communication_point: Fmi2Real,
    communication_step_size: Fmi2Real,
    no_set_fmu_state_prior: Fmi2Boolean,
) -> Fmi2Status;
/// `fmi2GetRealStatus`.
pub type Fmi2GetRealStatusFn =
    unsafe extern "C" fn(c: Fmi2Component, kind: c_int, value: *mut Fmi2Real) -> Fmi2Status;
/// `fmi2GetBooleanStatus`.
pub type Fmi2GetBooleanStatusFn =
    unsafe extern "C" fn(c: Fmi2Component, kind: c_int, value: *mut Fmi2Boolean) -> Fmi2Status;
/// `fmi2GetVersion`, `fmi2GetTypesPlatform`.
pub type Fmi2GetVersionFn = unsafe extern "C" fn() -> *const c_char;

// ---------------------------------------------------------------- FMI 3.0

/// `fmi3Instance`.
pub type Fmi3Instance = *mut c_void;
/// `fmi3InstanceEnvironment`.
pub type Fmi3InstanceEnvironment = *mut c_void;
/// `fmi3ValueReference`.
pub type Fmi3ValueReference = u32;
/// `fmi3Status`.
pub type Fmi3Status = c_int;
/// `fmi3String`.
pub type Fmi3String = *const c_char;

/// `fmi3OK`.
pub const FMI3_OK: Fmi3Status = 0;
/// `fmi3Warning`.
pub const FMI3_WARNING: Fmi3Status = 1;
/// `fmi3Discard`.
pub const FMI3_DISCARD: Fmi3Status = 2;
/// `fmi3Error`.
pub const FMI3_ERROR: Fmi3Status = 3;
/// `fmi3Fatal`.
pub const FMI3_FATAL: Fmi3Status = 4;

/// `fmi3LogMessageCallback` (not variadic).
pub type Fmi3LogMessageCallback = unsafe extern "C" fn(
    env: Fmi3InstanceEnvironment,
    status: Fmi3Status,
    category: Fmi3String,
    message: Fmi3String,
);
/// `fmi3IntermediateUpdateCallback`.
pub type Fmi3IntermediateUpdateCallback = unsafe extern "C" fn(
    env: Fmi3InstanceEnvironment,
    intermediate_update_time: f64,
    intermediate_variable_set_requested: bool,
    intermediate_variable_get_allowed: bool,
    intermediate_step_finished: bool,
    can_return_early: bool,
    early_return_requested: *mut bool,
    early_return_time: *mut f64,
);
/// `fmi3InstantiateCoSimulation`.
pub type Fmi3InstantiateCoSimulationFn = unsafe extern "C" fn(
    instance_name: Fmi3String,
    instantiation_token: Fmi3String,
    resource_path: Fmi3String,
    visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    early_return_allowed: bool,
    required_intermediate_variables: *const Fmi3ValueReference,
    n_required_intermediate_variables: usize,
    instance_environment: Fmi3InstanceEnvironment,
    log_message: Option<Fmi3LogMessageCallback>,
    intermediate_update: Option<Fmi3IntermediateUpdateCallback>,
) -> Fmi3Instance;
/// `fmi3FreeInstance`.
pub type Fmi3FreeInstanceFn = unsafe extern "C" fn(instance: Fmi3Instance);
/// `fmi3EnterInitializationMode`.
pub type Fmi3EnterInitializationModeFn = unsafe extern "C" fn(
    instance: Fmi3Instance,
    tolerance_defined: bool,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> Fmi3Status;
/// `fmi3ExitInitializationMode`, `fmi3Terminate`.
pub type Fmi3InstanceFn = unsafe extern "C" fn(instance: Fmi3Instance) -> Fmi3Status;
/// `fmi3GetFloat64` (and the other getters, with their value type `T`).
pub type Fmi3GetFn<T> = unsafe extern "C" fn(
    instance: Fmi3Instance,
    vr: *const Fmi3ValueReference,
    n_vr: usize,
    values: *mut T,
    n_values: usize,
) -> Fmi3Status;
/// `fmi3SetFloat64` (and the other setters).
pub type Fmi3SetFn<T> = unsafe extern "C" fn(
    instance: Fmi3Instance,
    vr: *const Fmi3ValueReference,
    n_vr: usize,
    values: *const T,
    n_values: usize,
) -> Fmi3Status;
/// `fmi3DoStep`.
pub type Fmi3DoStepFn = unsafe extern "C" fn(
    instance: Fmi3Instance,
    current_communication_point: f64,
    communication_step_size: f64,
    no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Fmi3Status;
/// `fmi3GetVersion`.
pub type Fmi3GetVersionFn = unsafe extern "C" fn() -> *const c_char;

// ---------------------------------------------------------------- loading

/// The FMI 2.0 co-simulation functions trocar calls.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fmi2Api {
    pub(crate) get_version: Fmi2GetVersionFn,
    pub(crate) instantiate: Fmi2InstantiateFn,
    pub(crate) free_instance: Fmi2FreeInstanceFn,
    pub(crate) setup_experiment: Fmi2SetupExperimentFn,
    pub(crate) enter_initialization_mode: Fmi2ComponentFn,
    pub(crate) exit_initialization_mode: Fmi2ComponentFn,
    pub(crate) terminate: Fmi2ComponentFn,
    pub(crate) get_real: Fmi2GetRealFn,
    pub(crate) get_integer: Fmi2GetIntFn,
    pub(crate) get_boolean: Fmi2GetIntFn,
    pub(crate) get_string: Fmi2GetStringFn,
    pub(crate) set_real: Fmi2SetRealFn,
    pub(crate) set_integer: Fmi2SetIntFn,
    pub(crate) set_boolean: Fmi2SetIntFn,
    pub(crate) set_string: Fmi2SetStringFn,
    /// The co-simulation functions, if this binary was loaded for them.
    pub(crate) cs: Option<Fmi2CsApi>,
    /// The model-exchange functions, if this binary was loaded for them.
    pub(crate) me: Option<exchange::Fmi2MeApi>,
}

/// FMI 2.0's co-simulation functions.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fmi2CsApi {
    pub(crate) do_step: Fmi2DoStepFn,
    pub(crate) get_real_status: Fmi2GetRealStatusFn,
    pub(crate) get_boolean_status: Fmi2GetBooleanStatusFn,
}

/// The FMI 3.0 co-simulation functions trocar calls.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fmi3Api {
    pub(crate) get_version: Fmi3GetVersionFn,
    pub(crate) free_instance: Fmi3FreeInstanceFn,
    pub(crate) enter_initialization_mode: Fmi3EnterInitializationModeFn,
    pub(crate) exit_initialization_mode: Fmi3InstanceFn,
    pub(crate) terminate: Fmi3InstanceFn,
    pub(crate) get_float64: Fmi3GetFn<f64>,
    pub(crate) get_int32: Fmi3GetFn<i32>,
    pub(crate) get_int64: Fmi3GetFn<i64>,
    pub(crate) get_boolean: Fmi3GetFn<bool>,
    pub(crate) get_string: Fmi3GetFn<Fmi3String>,
    pub(crate) set_float64: Fmi3SetFn<f64>,
    pub(crate) set_int32: Fmi3SetFn<i32>,
    pub(crate) set_int64: Fmi3SetFn<i64>,
    pub(crate) set_boolean: Fmi3SetFn<bool>,
    pub(crate) set_string: Fmi3SetFn<Fmi3String>,
    /// The co-simulation functions, if this binary was loaded for them.
    pub(crate) cs: Option<Fmi3CsApi>,
    /// The model-exchange functions, if this binary was loaded for them.
    pub(crate) me: Option<exchange::Fmi3MeApi>,
}

/// FMI 3.0's co-simulation functions.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fmi3CsApi {
    pub(crate) instantiate: Fmi3InstantiateCoSimulationFn,
    pub(crate) do_step: Fmi3DoStepFn,
}

/// A loaded FMU binary: the library (kept loaded as long as this lives)
/// and the functions of its FMI version.
#[derive(Debug)]
pub(crate) struct Binary {
    pub(crate) api: Api,
    // Declared last so that it is dropped after everything above; instances
    // hold an `Arc<Binary>` and free themselves before releasing it.
    _lib: libloading::Library,
}

/// The function table of one FMI version.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Api {
    /// FMI 2.0.
    V2(Fmi2Api),
    /// FMI 3.0.
    V3(Fmi3Api),
}

/// Copies one symbol out of `lib` as a function pointer of type `T`.
///
/// # Safety
/// `T` must be the function-pointer type the symbol really has (the FMI
/// standard's signature for that name).
pub(crate) unsafe fn symbol<T: Copy>(
    lib: &libloading::Library,
    path: &Path,
    name: &str,
) -> Result<T, Error> {
    let mut cname = name.as_bytes().to_vec();
    cname.push(0);
    // SAFETY: the caller guarantees T is the symbol's type; the pointer is
    // copied out and only used while `lib` stays loaded (Binary keeps it).
    let s = unsafe { lib.get::<T>(cname.as_slice()) }.map_err(|_| Error::MissingSymbol {
        library: path.to_path_buf(),
        symbol: name.to_string(),
    })?;
    Ok(*s)
}

impl Binary {
    /// Loads `path` and looks up every function trocar calls for `version`
    /// (2 or 3) and `interface`. A missing one is an error naming it;
    /// nothing is called.
    pub(crate) fn load(
        path: &Path,
        version: u8,
        interface: crate::model::Interface,
    ) -> Result<Self, Error> {
        let cs = interface == crate::model::Interface::CoSimulation;
        // SAFETY: loading a shared library runs its initialisers; an FMU's
        // binary is code the user chose to run, like a plugin. The file's
        // platform was checked (ELF, this architecture) by the caller.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| Error::Load {
            library: path.to_path_buf(),
            message: e.to_string(),
        })?;
        // SAFETY (all `symbol` calls below): each type is the standard's
        // signature of that function, as declared in this module.
        let api = unsafe {
            if version == 2 {
                Api::V2(Fmi2Api {
                    get_version: symbol(&lib, path, "fmi2GetVersion")?,
                    instantiate: symbol(&lib, path, "fmi2Instantiate")?,
                    free_instance: symbol(&lib, path, "fmi2FreeInstance")?,
                    setup_experiment: symbol(&lib, path, "fmi2SetupExperiment")?,
                    enter_initialization_mode: symbol(&lib, path, "fmi2EnterInitializationMode")?,
                    exit_initialization_mode: symbol(&lib, path, "fmi2ExitInitializationMode")?,
                    terminate: symbol(&lib, path, "fmi2Terminate")?,
                    get_real: symbol(&lib, path, "fmi2GetReal")?,
                    get_integer: symbol(&lib, path, "fmi2GetInteger")?,
                    get_boolean: symbol(&lib, path, "fmi2GetBoolean")?,
                    get_string: symbol(&lib, path, "fmi2GetString")?,
                    set_real: symbol(&lib, path, "fmi2SetReal")?,
                    set_integer: symbol(&lib, path, "fmi2SetInteger")?,
                    set_boolean: symbol(&lib, path, "fmi2SetBoolean")?,
                    set_string: symbol(&lib, path, "fmi2SetString")?,
                    cs: if cs {
                        Some(Fmi2CsApi {
                            do_step: symbol(&lib, path, "fmi2DoStep")?,
                            get_real_status: symbol(&lib, path, "fmi2GetRealStatus")?,
                            get_boolean_status: symbol(&lib, path, "fmi2GetBooleanStatus")?,
                        })
                    } else {
                        None
                    },
                    me: if cs {
                        None
                    } else {
                        Some(exchange::Fmi2MeApi::load(&lib, path)?)
                    },
                })
            } else {
                Api::V3(Fmi3Api {
                    get_version: symbol(&lib, path, "fmi3GetVersion")?,
                    free_instance: symbol(&lib, path, "fmi3FreeInstance")?,
                    enter_initialization_mode: symbol(&lib, path, "fmi3EnterInitializationMode")?,
                    exit_initialization_mode: symbol(&lib, path, "fmi3ExitInitializationMode")?,
                    terminate: symbol(&lib, path, "fmi3Terminate")?,
                    get_float64: symbol(&lib, path, "fmi3GetFloat64")?,
                    get_int32: symbol(&lib, path, "fmi3GetInt32")?,
                    get_int64: symbol(&lib, path, "fmi3GetInt64")?,
                    get_boolean: symbol(&lib, path, "fmi3GetBoolean")?,
                    get_string: symbol(&lib, path, "fmi3GetString")?,
                    set_float64: symbol(&lib, path, "fmi3SetFloat64")?,
                    set_int32: symbol(&lib, path, "fmi3SetInt32")?,
                    set_int64: symbol(&lib, path, "fmi3SetInt64")?,
                    set_boolean: symbol(&lib, path, "fmi3SetBoolean")?,
                    set_string: symbol(&lib, path, "fmi3SetString")?,
                    cs: if cs {
                        Some(Fmi3CsApi {
                            instantiate: symbol(&lib, path, "fmi3InstantiateCoSimulation")?,
                            do_step: symbol(&lib, path, "fmi3DoStep")?,
                        })
                    } else {
                        None
                    },
                    me: if cs {
                        None
                    } else {
                        Some(exchange::Fmi3MeApi::load(&lib, path)?)
                    },
                })
            }
        };
        Ok(Self { api, _lib: lib })
    }

    /// The version string the binary reports (`fmi2GetVersion` /
    /// `fmi3GetVersion`).
    pub(crate) fn version_string(&self) -> String {
        // SAFETY: both functions take no arguments and return a pointer to
        // a static NUL-terminated string (or null, handled).
        let p = unsafe {
            match self.api {
                Api::V2(a) => (a.get_version)(),
                Api::V3(a) => (a.get_version)(),
            }
        };
        // SAFETY: non-null p points to a NUL-terminated string of the FMU.
        unsafe { c_string(p) }
    }
}

/// A C string from the FMU as an owned `String` (lossy UTF-8); null is "".
///
/// # Safety
/// `p` is null or points to a NUL-terminated string valid for this call.
pub(crate) unsafe fn c_string(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: see the function's contract.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

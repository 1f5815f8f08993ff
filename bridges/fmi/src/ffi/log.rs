//! The loggers trocar gives an FMU (FMI 2.0's variadic one through the C
//! shim of `csrc/fmi2_logger.c`, FMI 3.0's in Rust) and the memory
//! callbacks of FMI 2.0.

use std::ffi::{c_char, c_int, c_void};

use super::{
    FMI2_DISCARD, FMI2_OK, FMI2_WARNING, Fmi2ComponentEnvironment, Fmi2Status, Fmi2String,
    Fmi3InstanceEnvironment, Fmi3Status, Fmi3String, c_string,
};

/// What an instance's logger callbacks need: its name for the log, and a
/// place to keep the last messages so that a failing call's error can say
/// what the FMU said.
#[derive(Debug, Default)]
pub(crate) struct LogSink {
    pub(crate) instance: String,
    pub(crate) recent: std::sync::Mutex<Vec<String>>,
}

impl LogSink {
    fn record(&self, status: c_int, category: &str, message: &str) {
        let inst = &self.instance;
        match status {
            FMI2_OK => tracing::info!(target: "trocar_fmi::fmu", "{inst} [{category}] {message}"),
            FMI2_WARNING => {
                tracing::warn!(target: "trocar_fmi::fmu", "{inst} [{category}] {message}")
            }
            FMI2_DISCARD => {
                tracing::warn!(target: "trocar_fmi::fmu", "{inst} [{category}] discard: {message}")
            }
            _ => tracing::error!(target: "trocar_fmi::fmu", "{inst} [{category}] {message}"),
        }
        if status >= FMI2_WARNING
            && let Ok(mut r) = self.recent.lock()
        {
            if r.len() >= 8 {
                r.remove(0);
            }
            r.push(message.to_string());
        }
    }

    /// The messages of warning level and above since the last call.
    pub(crate) fn take_recent(&self) -> Vec<String> {
        self.recent
            .lock()
            .map(|mut r| std::mem::take(&mut *r))
            .unwrap_or_default()
    }
}

/// The environment the FMI 2.0 logger shim gets back from the FMU
/// (`struct trocar_fmi2_log_env` in `csrc/fmi2_logger.c`).
#[repr(C)]
#[derive(Debug)]
pub(crate) struct Fmi2LogEnv {
    sink: unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char),
    ctx: *mut c_void,
}

impl Fmi2LogEnv {
    /// An environment that routes to `sink`, which must outlive it.
    pub(crate) fn new(sink: &LogSink) -> Self {
        Self {
            sink: fmi2_sink,
            ctx: std::ptr::from_ref(sink).cast_mut().cast(),
        }
    }
}

unsafe extern "C" {
    /// The variadic FMI 2.0 logger of `csrc/fmi2_logger.c`: formats the
    /// message and calls the environment's sink.
    pub(crate) fn trocar_fmi2_logger(
        env: Fmi2ComponentEnvironment,
        instance_name: Fmi2String,
        status: Fmi2Status,
        category: Fmi2String,
        message: Fmi2String,
        ...
    );
}

/// The Rust end of the FMI 2.0 logger: the message is already formatted.
unsafe extern "C" fn fmi2_sink(
    ctx: *mut c_void,
    _instance: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    if ctx.is_null() {
        return;
    }
    // SAFETY: ctx is the `&LogSink` given to `Fmi2LogEnv::new`, which the
    // instance keeps alive until after fmi2FreeInstance; the strings are
    // NUL-terminated for the duration of the call (C shim or FMU owned).
    let (sink, category, message) = unsafe {
        (
            &*ctx.cast::<LogSink>(),
            c_string(category),
            c_string(message),
        )
    };
    sink.record(status, &category, &message);
}

/// The FMI 3.0 logger (not variadic, so plain Rust).
pub(crate) unsafe extern "C" fn fmi3_logger(
    env: Fmi3InstanceEnvironment,
    status: Fmi3Status,
    category: Fmi3String,
    message: Fmi3String,
) {
    if env.is_null() {
        return;
    }
    // SAFETY: env is the `&LogSink` the instance passed to
    // fmi3InstantiateCoSimulation and keeps alive until after
    // fmi3FreeInstance; the strings are valid for the call.
    let (sink, category, message) = unsafe {
        (
            &*env.cast::<LogSink>(),
            c_string(category),
            c_string(message),
        )
    };
    sink.record(status, &category, &message);
}

/// `calloc` for FMI 2.0 FMUs.
pub(crate) unsafe extern "C" fn fmi2_calloc(nobj: usize, size: usize) -> *mut c_void {
    // SAFETY: libc's calloc, which the standard's callback mirrors.
    unsafe { calloc(nobj, size) }
}

/// `free` for FMI 2.0 FMUs.
pub(crate) unsafe extern "C" fn fmi2_free(obj: *mut c_void) {
    // SAFETY: obj came from fmi2_calloc (or is null).
    unsafe { free(obj) }
}

unsafe extern "C" {
    fn calloc(nobj: usize, size: usize) -> *mut c_void;
    fn free(obj: *mut c_void);
}

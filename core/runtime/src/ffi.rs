//! The host side of the plugin ABI: loading libraries, checking the ABI
//! version before any call, the callbacks instances get, and instance
//! lifetimes (`destroy` exactly once, the library kept loaded while any
//! instance of it lives).

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use trocar_plugin_api::raw::{self, HostApi, PluginDescriptor};

use crate::bus::Ports;
use crate::error::Error as LoadError;

pub use trocar_plugin_api::describe::PortInfo;

/// What a plugin library says about itself.
#[derive(Debug, Clone)]
pub struct PluginInfo {
    /// Its name.
    pub name: String,
    /// Its version.
    pub version: String,
    /// Its kind byte.
    pub kind: u8,
    /// ABI `major.minor` it was built with.
    pub abi: (u16, u16),
    /// Its ports, in order.
    pub ports: Vec<PortInfo>,
    /// Its declared configuration keys (ABI 1.2), `None` when it declares
    /// none (and checks its configuration itself).
    pub config: Option<Vec<trocar_plugin_api::declared::ConfigKey>>,
    /// The library file.
    pub path: PathBuf,
}

/// A loaded plugin library.
#[derive(Debug)]
pub struct PluginLibrary {
    info: PluginInfo,
    descriptor: PluginDescriptor,
    // Dropped last: instances hold an Arc to this struct.
    _lib: libloading::Library,
}

// SAFETY: the descriptor is immutable data and function pointers of a
// library that stays loaded for the life of this value; plugin functions
// are called from one thread at a time per instance.
unsafe impl Send for PluginLibrary {}
// SAFETY: as above; nothing in the descriptor is mutated after load.
unsafe impl Sync for PluginLibrary {}

impl PluginLibrary {
    /// Loads `path` and reads its descriptor, checking the ABI major first.
    ///
    /// # Errors
    /// [`LoadError`].
    pub fn load(path: &Path) -> Result<Arc<Self>, LoadError> {
        // SAFETY: loading a library runs its initialisers; trocar loads only
        // files the workspace or the user names, which is the trust model of
        // every plugin host.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| LoadError::Open {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        // SAFETY: we ask for the address of a static; the type only says how
        // we will read it, and nothing is called.
        let sym = unsafe { lib.get::<*const PluginDescriptor>(raw::DESCRIPTOR_SYMBOL) }.map_err(
            |_| LoadError::NoEntry {
                path: path.to_path_buf(),
            },
        )?;
        let ptr: *const PluginDescriptor = *sym;
        if ptr.is_null() {
            return Err(LoadError::NoEntry {
                path: path.to_path_buf(),
            });
        }
        // SAFETY: the exported static of a library that stays loaded as long
        // as the descriptor copy (both live in the returned value).
        let (d, descriptor) =
            unsafe { trocar_plugin_api::describe::describe(ptr) }.map_err(|e| match e {
                trocar_plugin_api::Error::AbiMismatch { major, minor } => LoadError::AbiMismatch {
                    path: path.to_path_buf(),
                    plugin_major: major,
                    plugin_minor: minor,
                    host_major: raw::ABI_MAJOR,
                    host_minor: raw::ABI_MINOR,
                },
                trocar_plugin_api::Error::Malformed(reason) => LoadError::Malformed {
                    path: path.to_path_buf(),
                    reason,
                },
                other => LoadError::Malformed {
                    path: path.to_path_buf(),
                    reason: other.to_string(),
                },
            })?;
        Ok(Arc::new(Self {
            info: PluginInfo {
                name: d.name,
                version: d.version,
                kind: d.kind,
                abi: d.abi,
                ports: d.ports,
                config: d.config,
                path: path.to_path_buf(),
            },
            descriptor,
            _lib: lib,
        }))
    }

    /// What the library says about itself.
    #[must_use]
    pub fn info(&self) -> &PluginInfo {
        &self.info
    }
}

/// Host callbacks' context: an instance's ports and the clock. Boxed so its
/// address is stable for the plugin.
#[derive(Debug)]
pub(crate) struct HostCtx {
    pub(crate) ports: Ports,
    pub(crate) now_ns: u64,
    pub(crate) instance: String,
    pub(crate) log: Vec<(u8, String)>,
}

unsafe extern "C" fn cb_read(
    ctx: *mut c_void,
    port: u32,
    data: *mut *const u8,
    len: *mut usize,
) -> i32 {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: ctx is the HostCtx the host passed with this HostApi, alive
        // and not otherwise borrowed during the plugin call.
        let ctx = unsafe { &mut *ctx.cast::<HostCtx>() };
        let (code, bytes) = ctx.ports.read(port as usize);
        if !data.is_null() && !len.is_null() {
            // SAFETY: out-pointers given by the plugin for this call.
            unsafe {
                *data = bytes.map_or(std::ptr::null(), <[u8]>::as_ptr);
                *len = bytes.map_or(0, <[u8]>::len);
            }
        }
        code
    }));
    r.unwrap_or(raw::ERR_BAD_PORT)
}

unsafe extern "C" fn cb_write(ctx: *mut c_void, port: u32, data: *const u8, len: usize) -> i32 {
    let r = catch_unwind(AssertUnwindSafe(|| {
        if data.is_null() && len > 0 {
            return raw::ERR_BAD_MESSAGE;
        }
        // SAFETY: as in cb_read.
        let ctx = unsafe { &mut *ctx.cast::<HostCtx>() };
        let bytes = if len == 0 {
            &[][..]
        } else {
            // SAFETY: the plugin promises `data` is valid for `len` bytes.
            unsafe { std::slice::from_raw_parts(data, len) }
        };
        ctx.ports.write(port as usize, bytes)
    }));
    r.unwrap_or(raw::ERR_BAD_MESSAGE)
}

unsafe extern "C" fn cb_log(ctx: *mut c_void, level: u8, msg: *const u8, len: usize) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        if msg.is_null() {
            return;
        }
        // SAFETY: as in cb_read.
        let ctx = unsafe { &mut *ctx.cast::<HostCtx>() };
        // SAFETY: the plugin promises `msg` is valid for `len` bytes.
        let text =
            String::from_utf8_lossy(unsafe { std::slice::from_raw_parts(msg, len) }).into_owned();
        match level {
            raw::LOG_ERROR | raw::LOG_FAULT => {
                tracing::error!(target: "plugin", instance = %ctx.instance, "{text}");
            }
            raw::LOG_WARN => tracing::warn!(target: "plugin", instance = %ctx.instance, "{text}"),
            raw::LOG_INFO => tracing::info!(target: "plugin", instance = %ctx.instance, "{text}"),
            _ => tracing::debug!(target: "plugin", instance = %ctx.instance, "{text}"),
        }
        ctx.log.push((level, text));
    }));
}

unsafe extern "C" fn cb_now(ctx: *mut c_void) -> u64 {
    // SAFETY: as in cb_read; reading a u64 cannot panic.
    unsafe { (*ctx.cast::<HostCtx>()).now_ns }
}

/// A live plugin instance. Dropping it calls `destroy` exactly once, then
/// releases its hold on the library.
#[derive(Debug)]
pub struct PluginInstance {
    handle: *mut c_void,
    ctx: Box<HostCtx>,
    lib: Arc<PluginLibrary>,
}

// SAFETY: an instance is used by one thread at a time (the scheduler's); the
// ABI does not promise plugins are thread-safe, only that calls are serial.
unsafe impl Send for PluginInstance {}

impl PluginInstance {
    fn host_api(ctx: &mut HostCtx) -> HostApi {
        HostApi {
            ctx: std::ptr::from_mut(ctx).cast(),
            read: cb_read,
            write: cb_write,
            log: cb_log,
            now_ns: cb_now,
        }
    }

    /// Creates an instance with its configuration text.
    ///
    /// # Errors
    /// The plugin's own reason when `create` returns null.
    pub(crate) fn create(
        lib: &Arc<PluginLibrary>,
        ports: Ports,
        name: &str,
        config: &str,
    ) -> Result<Self, String> {
        let mut ctx = Box::new(HostCtx {
            ports,
            now_ns: 0,
            instance: name.to_string(),
            log: Vec::new(),
        });
        let api = Self::host_api(&mut ctx);
        let mut err = vec![0u8; 1024];
        // SAFETY: the descriptor's create of a checked library; the HostApi
        // and its ctx outlive the call; config and err are valid buffers of
        // the lengths passed.
        let handle = unsafe {
            (lib.descriptor.create)(
                &api,
                config.as_ptr(),
                config.len(),
                err.as_mut_ptr(),
                err.len(),
            )
        };
        if handle.is_null() {
            let end = err.iter().position(|b| *b == 0).unwrap_or(err.len());
            let reason = String::from_utf8_lossy(&err[..end]).into_owned();
            return Err(if reason.is_empty() {
                "create failed without a reason".into()
            } else {
                reason
            });
        }
        Ok(Self {
            handle,
            ctx,
            lib: Arc::clone(lib),
        })
    }

    /// An instance outside any workspace (for benchmarks and tools): its
    /// inputs unbound, its outputs published on a private bus slot each.
    ///
    /// # Errors
    /// The plugin's reason when `create` fails.
    pub fn create_unbound(
        lib: &Arc<PluginLibrary>,
        name: &str,
        config: &str,
    ) -> Result<Self, LoadError> {
        let mut ports = Ports::default();
        for (i, p) in lib.info().ports.iter().enumerate() {
            if p.input {
                ports.add_input(&p.name, None);
            } else {
                ports.add_output(&p.name, i, p.msg_type);
            }
        }
        Self::create(lib, ports, name, config).map_err(|reason| LoadError::Create {
            instance: name.to_string(),
            reason,
        })
    }

    /// Runs one step at time `now_ns`; returns the plugin's code
    /// (`raw::STEP_OK` or a negative fault code). Writes of the step are
    /// kept for the host to publish.
    pub fn step(&mut self, now_ns: u64) -> i32 {
        self.ctx.now_ns = now_ns;
        let api = Self::host_api(&mut self.ctx);
        // SAFETY: a live handle from this library's create; api/ctx outlive the call.
        unsafe { (self.lib.descriptor.step)(self.handle, &api) }
    }

    pub(crate) fn ports_mut(&mut self) -> &mut Ports {
        &mut self.ctx.ports
    }

    pub(crate) fn take_log(&mut self) -> Vec<(u8, String)> {
        std::mem::take(&mut self.ctx.log)
    }

    /// Why the step that returned `code` failed, in words: the reason the
    /// plugin gave (`LOG_FAULT`, else its last error line), else what the
    /// code means.
    pub(crate) fn fault_reason(log: &[(u8, String)], code: i32) -> String {
        trocar_plugin_api::fault_reason(log.iter().map(|(l, t)| (*l, t.as_str())), code)
    }
}

impl Drop for PluginInstance {
    fn drop(&mut self) {
        // SAFETY: the handle came from create and is destroyed only here,
        // once; the library is still loaded (we hold an Arc to it).
        unsafe { (self.lib.descriptor.destroy)(self.handle) };
    }
}

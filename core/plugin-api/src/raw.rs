//! The C ABI, exactly as `include/trocar_plugin.h` declares it.
//!
//! Only `#[repr(C)]` data and `extern "C"` function pointers cross the
//! boundary. A plugin exports one static, [`DESCRIPTOR_SYMBOL`], of type
//! [`PluginDescriptor`]. The host reads its first two fields (the ABI major
//! and minor version) before anything else and refuses a different major
//! version without calling any of the plugin's functions.

use core::ffi::{c_char, c_void};

/// The ABI major version: a plugin built against another major is refused.
pub const ABI_MAJOR: u16 = 1;
/// The ABI minor version: additions that keep older plugins working.
///
/// - 1.1: port flags ([`PORT_FEEDBACK`], in a byte that was reserved and
///   zero) and the fault reason ([`LOG_FAULT`], a log level older hosts
///   file under debug). A 1.0 plugin loads unchanged; a 1.1 plugin on a 1.0
///   host loses only the two additions.
/// - 1.2: declared configuration ([`ConfigKeyDesc`]), three fields appended
///   to the descriptor after `destroy`. A host reads them only from a
///   plugin whose minor is ≥ 2 and whose `descriptor_size` covers them, so
///   1.0 and 1.1 plugins load unchanged; a 1.1 host reads the descriptor's
///   first [`DESCRIPTOR_SIZE_1_1`] bytes and never sees the table.
pub const ABI_MINOR: u16 = 2;

/// The name of the exported descriptor symbol (NUL-terminated).
pub const DESCRIPTOR_SYMBOL: &[u8] = b"trocar_plugin_descriptor\0";

/// Port direction: the plugin reads it.
pub const PORT_INPUT: u8 = 0;
/// Port direction: the plugin writes it.
pub const PORT_OUTPUT: u8 = 1;

/// Port flag (ABI 1.1, in `PortDesc::reserved[0]`) of an input: it reads the previous cycle's message
/// (a feedback edge of the runtime graph, e.g. a controller's joint state
/// from its driver). The scheduler orders instances along every other edge
/// and breaks cycles only at feedback edges (`docs/workspace.md`).
pub const PORT_FEEDBACK: u8 = 1;

/// A port's `msg_type` that accepts every message type (loggers, monitors):
/// the plugin peeks the header to tell them apart.
pub const MSG_ANY: u8 = 0;

/// Plugin kinds.
pub const KIND_INPUT: u8 = 0;
/// A controller: commands in, joint commands out.
pub const KIND_CONTROLLER: u8 = 1;
/// A robot driver: joint commands in, joint states out.
pub const KIND_DRIVER: u8 = 2;
/// A sink: logs, trackers, monitors.
pub const KIND_SINK: u8 = 3;

/// `read`: a message arrived since the last step.
pub const READ_NEW: i32 = 1;
/// `read`: the latest message is the one already seen.
pub const READ_SAME: i32 = 0;
/// `read`: nothing has arrived on this port yet.
pub const READ_NONE: i32 = -1;
/// `read`/`write`: no such port, or the wrong direction.
pub const ERR_BAD_PORT: i32 = -2;
/// `write`: the bytes are not a valid message of the port's type.
pub const ERR_BAD_MESSAGE: i32 = -3;

/// `step` succeeded.
pub const STEP_OK: i32 = 0;
/// `step` failed; the plugin logged why. The instance is faulted.
pub const STEP_FAULT: i32 = -1;
/// `step` panicked (caught in the plugin). The instance is faulted.
pub const STEP_PANIC: i32 = -2;

/// Log level (ABI 1.1) of the reason for the fault `step` is about to
/// return: the host reports it as the instance's fault, in words. A 1.0
/// host files it under debug.
pub const LOG_FAULT: u8 = 0;
/// Config value type (ABI 1.2): a number (TOML float or integer).
pub const CONFIG_FLOAT: u8 = 1;
/// An integer.
pub const CONFIG_INT: u8 = 2;
/// `true` or `false`.
pub const CONFIG_BOOL: u8 = 3;
/// A string.
pub const CONFIG_STRING: u8 = 4;
/// A file path (a string; relative paths are relative to the workspace file).
pub const CONFIG_PATH: u8 = 5;
/// An array of numbers.
pub const CONFIG_FLOATS: u8 = 6;
/// An array of strings.
pub const CONFIG_STRINGS: u8 = 7;
/// A table (its keys are the plugin's to check).
pub const CONFIG_TABLE: u8 = 8;
/// Any TOML value (an array of tables, a value of several shapes).
pub const CONFIG_ANY: u8 = 9;

/// Config key flag (ABI 1.2): the key must be given (it has no default).
pub const CONFIG_REQUIRED: u8 = 1;

/// `PluginDescriptor::config_flags` bit (ABI 1.2): the plugin declares its
/// configuration, every key of it; the host refuses any other key. Without
/// it the table is not read and every key is passed through unchecked.
pub const CONFIG_DECLARED: u32 = 1;

/// Log levels.
pub const LOG_ERROR: u8 = 1;
/// Warnings.
pub const LOG_WARN: u8 = 2;
/// Information.
pub const LOG_INFO: u8 = 3;
/// Debugging.
pub const LOG_DEBUG: u8 = 4;

/// One port of a plugin.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PortDesc {
    /// NUL-terminated port name.
    pub name: *const c_char,
    /// [`PORT_INPUT`] or [`PORT_OUTPUT`].
    pub direction: u8,
    /// The message type id (`trocar_msg::Message::TYPE_ID`), or [`MSG_ANY`].
    pub msg_type: u8,
    /// `[0]`: `PORT_*` flags (ABI 1.1; zero in 1.0), [`PORT_FEEDBACK`];
    /// the rest zero. (A byte of the reserved space, so that C sources
    /// written against 1.0 compile unchanged.)
    pub reserved: [u8; 6],
}

/// One configuration key a plugin declares (ABI 1.2): a top-level key of
/// its instance's `config` table.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct ConfigKeyDesc {
    /// NUL-terminated key name.
    pub name: *const c_char,
    /// One of the `CONFIG_*` value types.
    pub value_type: u8,
    /// [`CONFIG_REQUIRED`] or zero.
    pub flags: u8,
    /// Zero.
    pub reserved: [u8; 6],
    /// NUL-terminated TOML text of the default value (`"0.5"`, `"\"a.txt\""`,
    /// `"[0.0, 1.0]"`), or null for none. The host gives the default to a
    /// plugin whose instance leaves the key out.
    pub default_value: *const c_char,
    /// NUL-terminated unit (`"rad/s"`), or null or empty for none.
    pub unit: *const c_char,
    /// NUL-terminated one-line description.
    pub doc: *const c_char,
}

/// Callbacks the host gives a plugin instance. Valid for the duration of
/// the call they are passed to.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HostApi {
    /// Opaque; passed back to every callback.
    pub ctx: *mut c_void,
    /// Latest message on input port `port`: sets `*data`, `*len` (valid
    /// until the step returns) and returns [`READ_NEW`], [`READ_SAME`],
    /// [`READ_NONE`] or [`ERR_BAD_PORT`].
    pub read: unsafe extern "C" fn(
        ctx: *mut c_void,
        port: u32,
        data: *mut *const u8,
        len: *mut usize,
    ) -> i32,
    /// Publishes an encoded message on output port `port`; 0 or an error.
    pub write:
        unsafe extern "C" fn(ctx: *mut c_void, port: u32, data: *const u8, len: usize) -> i32,
    /// Logs `len` bytes of UTF-8 at a level.
    pub log: unsafe extern "C" fn(ctx: *mut c_void, level: u8, msg: *const u8, len: usize),
    /// The run's clock, ns (simulated or wall).
    pub now_ns: unsafe extern "C" fn(ctx: *mut c_void) -> u64,
}

/// The plugin's exported description.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PluginDescriptor {
    /// [`ABI_MAJOR`] the plugin was built with. Must be the first field.
    pub abi_major: u16,
    /// [`ABI_MINOR`] the plugin was built with.
    pub abi_minor: u16,
    /// `sizeof(PluginDescriptor)` as the plugin knows it.
    pub descriptor_size: u32,
    /// NUL-terminated plugin name (e.g. `driver-sim`).
    pub name: *const c_char,
    /// NUL-terminated plugin version.
    pub version: *const c_char,
    /// One of the `KIND_*` constants.
    pub kind: u8,
    /// Zero.
    pub reserved: [u8; 7],
    /// The ports, `port_count` of them.
    pub ports: *const PortDesc,
    /// Number of ports.
    pub port_count: u32,
    /// Zero.
    pub reserved2: u32,
    /// Creates an instance from its configuration (TOML text, not
    /// NUL-terminated). On failure returns null and writes a NUL-terminated
    /// reason of at most `err_cap` bytes into `err`.
    pub create: unsafe extern "C" fn(
        host: *const HostApi,
        config: *const u8,
        config_len: usize,
        err: *mut u8,
        err_cap: usize,
    ) -> *mut c_void,
    /// Runs one cycle; [`STEP_OK`], or a negative fault code.
    pub step: unsafe extern "C" fn(instance: *mut c_void, host: *const HostApi) -> i32,
    /// Destroys an instance. Called exactly once per created instance.
    pub destroy: unsafe extern "C" fn(instance: *mut c_void),
    /// (ABI 1.2) The declared configuration keys, `config_count` of them
    /// (null when there are none).
    pub config: *const ConfigKeyDesc,
    /// (ABI 1.2) Number of declared keys.
    pub config_count: u32,
    /// (ABI 1.2) [`CONFIG_DECLARED`] when the table is the whole
    /// configuration; zero when the plugin declares nothing.
    pub config_flags: u32,
}

/// The size of a 1.0/1.1 descriptor: everything up to `destroy`. A host
/// accepts any descriptor at least this large and reads the 1.2 fields
/// only when `descriptor_size` covers them.
pub const DESCRIPTOR_SIZE_1_1: usize = core::mem::offset_of!(PluginDescriptor, config);

/// The exported static: a descriptor whose pointers all point to `'static`
/// data of the plugin's own image.
#[repr(transparent)]
#[derive(Debug)]
pub struct ExportedDescriptor(pub PluginDescriptor);

// SAFETY: the descriptor is immutable and every pointer in it refers to
// 'static, immutable data (string literals, a const port table) or to
// functions, so sharing it between threads cannot race.
#[allow(
    unsafe_code,
    reason = "a static of raw pointers needs Sync; see SAFETY"
)]
unsafe impl Sync for ExportedDescriptor {}

#![doc = include_str!("../README.md")]

pub mod config;
pub mod declared;
#[expect(
    unsafe_code,
    reason = "reading a plugin's descriptor; every block has a SAFETY line"
)]
pub mod describe;
#[expect(
    unsafe_code,
    reason = "the extern \"C\" shims of the ABI; every block has a SAFETY line"
)]
#[doc(hidden)]
pub mod glue;
mod ports;
pub mod raw;
#[expect(
    unsafe_code,
    reason = "the host side of the ABI for tests; every block has a SAFETY line"
)]
pub mod testing;

pub use ports::{Any, Input, Output};
pub use trocar_msg as msg;
use trocar_msg::Message;

/// What can go wrong reading a plugin's descriptor or driving it from a
/// test harness.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Built against another ABI major version: nothing of it was called.
    #[error(
        "built for plugin ABI {major}.{minor}; this host speaks {}.{} (rebuild the plugin against this trocar)",
        raw::ABI_MAJOR,
        raw::ABI_MINOR
    )]
    AbiMismatch {
        /// The plugin's major version.
        major: u16,
        /// The plugin's minor version.
        minor: u16,
    },
    /// The descriptor breaks the ABI's rules.
    #[error("malformed descriptor: {0}")]
    Malformed(String),
    /// A library that does not load or exports no descriptor (harness).
    #[error("cannot load the plugin: {0}")]
    Load(String),
    /// A configuration that is not TOML or breaks the declared keys
    /// (harness).
    #[error("configuration: {0}")]
    Config(String),
    /// The plugin's `create` refused its configuration (harness).
    #[error("create refused: {0}")]
    Create(String),
}

/// Why a step that returned `code` failed, in words, from the lines the
/// plugin logged during it (level, text): the reason it gave at
/// [`raw::LOG_FAULT`], else its last error line, else what the code means.
/// What a host (and the test harness) reports as the instance's fault.
pub fn fault_reason<'a>(
    lines: impl DoubleEndedIterator<Item = (u8, &'a str)> + Clone,
    code: i32,
) -> String {
    let last = |level: u8| lines.clone().rev().find(|(l, _)| *l == level);
    if let Some((_, t)) = last(raw::LOG_FAULT).or_else(|| last(raw::LOG_ERROR)) {
        return t.to_string();
    }
    match code {
        raw::STEP_FAULT => "step failed without giving a reason (a C plugin gives one with trocar_fail(host, reason))".into(),
        raw::STEP_PANIC => "step panicked".into(),
        c => format!("step returned {c}, which is not a TROCAR_STEP_* code"),
    }
}

/// What a plugin is for (the `kind` of its descriptor).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Produces commands from a person or a script (haptic device, joystick, voice).
    Input = raw::KIND_INPUT,
    /// Turns commands and states into joint commands.
    Controller = raw::KIND_CONTROLLER,
    /// Drives a robot (or its simulation): joint commands in, states out.
    Driver = raw::KIND_DRIVER,
    /// Consumes: loggers, trackers, monitors.
    Sink = raw::KIND_SINK,
}

impl Kind {
    /// From the descriptor's byte.
    #[must_use]
    pub fn from_raw(k: u8) -> Option<Self> {
        match k {
            raw::KIND_INPUT => Some(Self::Input),
            raw::KIND_CONTROLLER => Some(Self::Controller),
            raw::KIND_DRIVER => Some(Self::Driver),
            raw::KIND_SINK => Some(Self::Sink),
            _ => None,
        }
    }

    /// The lowercase name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Input => "input",
            Self::Controller => "controller",
            Self::Driver => "driver",
            Self::Sink => "sink",
        }
    }
}

/// The latest message on an input port.
#[derive(Debug, Clone, PartialEq)]
pub enum Received<M> {
    /// Nothing has arrived yet.
    Nothing,
    /// The message already seen in an earlier step.
    Same(M),
    /// A message that arrived since the last step.
    New(M),
}

impl<M> Received<M> {
    /// The message if it is new.
    pub fn fresh(self) -> Option<M> {
        match self {
            Self::New(m) => Some(m),
            _ => None,
        }
    }

    /// The latest message, new or not.
    pub fn latest(self) -> Option<M> {
        match self {
            Self::New(m) | Self::Same(m) => Some(m),
            Self::Nothing => None,
        }
    }
}

/// What a plugin instance can do during `create` and `step`: read its
/// inputs, write its outputs, log, read the clock. Ports are numbered in the
/// order the plugin declares them.
#[derive(Debug)]
pub struct Context<'a> {
    host: &'a raw::HostApi,
}

impl<'a> Context<'a> {
    pub(crate) fn new(host: &'a raw::HostApi) -> Self {
        Self { host }
    }

    /// The latest message on input `port`, decoded as the port's type.
    ///
    /// # Errors
    /// A message that does not decode (NaN…) or a port the host does not
    /// know, as text for the instance's fault.
    pub fn read<M: Message>(&self, port: Input<M>) -> Result<Received<M>, String> {
        self.read_at(port.index())
    }

    /// The latest message on input port number `port`, decoded as `M`
    /// (the raw index API; [`Context::read`] with the handles
    /// [`export_plugin!`] generates cannot get the type wrong).
    ///
    /// # Errors
    /// A message that does not decode (wrong type, NaN…) or a bad port, as
    /// text for the instance's fault.
    pub fn read_at<M: Message>(&self, port: u32) -> Result<Received<M>, String> {
        let (code, bytes) = glue::host_read(self.host, port);
        match code {
            raw::READ_NONE => Ok(Received::Nothing),
            raw::READ_NEW | raw::READ_SAME => {
                let m = M::decode(bytes).map_err(|e| format!("input port {port}: {e}"))?;
                Ok(if code == raw::READ_NEW {
                    Received::New(m)
                } else {
                    Received::Same(m)
                })
            }
            c => Err(format!(
                "input port {port}: the host refused the read (code {c})"
            )),
        }
    }

    /// The raw bytes of the latest message on an input port of any type
    /// (ports declared with `msg_type` [`raw::MSG_ANY`]); `None` before the
    /// first message, and whether it is new.
    ///
    /// # Errors
    /// A bad port.
    pub fn read_bytes(&self, port: impl Into<u32>) -> Result<Option<(&'a [u8], bool)>, String> {
        let port = port.into();
        let (code, bytes) = glue::host_read(self.host, port);
        match code {
            raw::READ_NONE => Ok(None),
            raw::READ_NEW | raw::READ_SAME => Ok(Some((bytes, code == raw::READ_NEW))),
            c => Err(format!(
                "input port {port}: the host refused the read (code {c})"
            )),
        }
    }

    /// Publishes `m` on output `port`.
    ///
    /// # Errors
    /// When the host refuses it.
    pub fn write<M: Message>(&self, port: Output<M>, m: &M) -> Result<(), String> {
        self.write_at(port.index(), m)
    }

    /// Publishes `m` on output port number `port` (the raw index API).
    ///
    /// # Errors
    /// When the host refuses it (no such output, wrong type).
    pub fn write_at<M: Message>(&self, port: u32, m: &M) -> Result<(), String> {
        thread_local! {
            static BUF: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        // Encode into a reused buffer: no allocation per message once warm.
        let code = BUF.with(|b| {
            let mut b = b.borrow_mut();
            m.encode_into(&mut b);
            glue::host_write(self.host, port, &b)
        });
        match code {
            0 => Ok(()),
            c => Err(format!(
                "output port {port}: the host refused the {} message (code {c})",
                msg::type_name(M::TYPE_ID)
            )),
        }
    }

    /// Logs at one of the `raw::LOG_*` levels.
    pub fn log(&self, level: u8, message: &str) {
        glue::host_log(self.host, level, message);
    }

    /// Logs at info level.
    pub fn info(&self, message: &str) {
        self.log(raw::LOG_INFO, message);
    }

    /// Logs a warning.
    pub fn warn(&self, message: &str) {
        self.log(raw::LOG_WARN, message);
    }

    /// The run's clock, ns since the start (simulated or wall).
    #[must_use]
    pub fn now_ns(&self) -> u64 {
        glue::host_now(self.host)
    }
}

/// A plugin, written safely; [`export_plugin!`] makes it a shared library.
pub trait Plugin: Sized + Send + 'static {
    /// Creates an instance from its configuration (the TOML text of the
    /// instance's `config` table, with the host's `[robot]` and `[run]`
    /// tables added; see `docs/workspace.md`).
    ///
    /// # Errors
    /// A reason the host prints with the instance's name: what is wrong and
    /// what to write instead.
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String>;

    /// Runs one cycle.
    ///
    /// # Errors
    /// A reason; the instance is faulted and not stepped again.
    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String>;
}

/// Exports a [`Plugin`] as the shared library's descriptor, with a typed
/// handle per port and (optionally) its declared configuration.
///
/// ```ignore
/// export_plugin! {
///     plugin: MyController,
///     name: "controller-mine",
///     kind: Controller,
///     ports: [
///         input camera_command: CameraCommandMsg,
///         input(feedback) joint_state: JointState,
///         output joint_command: JointCommand,
///     ],
///     config: [
///         gain: float = 0.5, "proportional gain of the tip error", unit "1/s";
///         script: required path, "the command script";
///         rate_hz: float, "publish rate (default: every cycle)", unit "Hz";
///     ],
/// }
/// ```
///
/// **Ports** are numbered from 0 in the order given. Each becomes a
/// constant of a generated `ports` module, `ports::joint_state:
/// Input<JointState>`, which [`Context::read`] and [`Context::write`] take:
/// reading or writing a port as another type does not compile. A port
/// named by a string literal (`input "in0": Any`) gets no handle (the raw
/// index API, [`Context::read_at`]). `Any` declares a port of every type
/// ([`Context::read_bytes`]). `input(feedback) joint_state: JointState`
/// declares an input that reads the previous cycle's message (a driver's
/// state read by a controller): the runtime orders instances along every
/// other binding and breaks cycles only at feedback inputs.
///
/// **Config** (ABI 1.2): one entry per top-level key, `;`-separated:
/// `name: type = default, "doc"`, `name: required type, "doc"` or
/// `name: type, "doc"` (optional, no default), each optionally followed by
/// `, unit "…"`. Types: `float`, `int`, `bool`, `string`, `path`,
/// `floats`, `strings`, `table`, `any`. With a `config` list, the host
/// refuses every other key (`trocar check` names it, at its line, with the
/// nearest declared name) and passes the defaults of keys left out;
/// without one, the plugin checks its configuration itself. `config: []`
/// declares that it takes no keys at all.
///
/// The version is the crate's (`CARGO_PKG_VERSION`). The descriptor is
/// the public static `trocar_plugin_descriptor`, which
/// `testing::Harness::new` takes in a unit test.
#[macro_export]
macro_rules! export_plugin {
    (
        plugin: $ty:ty,
        name: $name:literal,
        kind: $kind:ident,
        ports: [ $($ports:tt)* ]
        $(, config: [ $($cfg:tt)* ] )? $(,)?
    ) => {
        /// The plugin's ports as typed handles, numbered in declaration order.
        #[allow(non_upper_case_globals, unused_imports, dead_code)]
        pub mod ports {
            use super::*;
            $crate::__port_handles!(0; $($ports)*);
        }

        /// The plugin's descriptor, the one symbol the host looks up.
        #[allow(unsafe_code, non_upper_case_globals, reason = "the one exported symbol the host looks up")]
        #[unsafe(no_mangle)]
        #[used]
        pub static trocar_plugin_descriptor: $crate::raw::ExportedDescriptor = {
            const PORTS: &[$crate::raw::PortDesc] = $crate::__port_descs!([] $($ports)*);
            const CONFIG: (&[$crate::raw::ConfigKeyDesc], u32) =
                $crate::__config!($( @declared $($cfg)* )?);
            $crate::raw::ExportedDescriptor($crate::raw::PluginDescriptor {
                abi_major: $crate::raw::ABI_MAJOR,
                abi_minor: $crate::raw::ABI_MINOR,
                descriptor_size: ::core::mem::size_of::<$crate::raw::PluginDescriptor>() as u32,
                name: concat!($name, "\0").as_ptr().cast(),
                version: concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast(),
                kind: $crate::Kind::$kind as u8,
                reserved: [0; 7],
                ports: PORTS.as_ptr(),
                port_count: PORTS.len() as u32,
                reserved2: 0,
                create: $crate::glue::create::<$ty>,
                step: $crate::glue::step::<$ty>,
                destroy: $crate::glue::destroy::<$ty>,
                config: CONFIG.0.as_ptr(),
                config_count: CONFIG.0.len() as u32,
                config_flags: CONFIG.1,
            })
        };
    };
}

/// Internal: the typed handles of a port list, numbered from `$n`.
#[doc(hidden)]
#[macro_export]
macro_rules! __port_handles {
    ($n:expr; $(,)?) => {};
    ($n:expr; $dir:ident ( $flag:ident ) $pname:ident : $msg:ident $(, $($rest:tt)*)?) => {
        $crate::__port_handles!($n; $dir $pname : $msg $(, $($rest)*)?);
    };
    ($n:expr; $dir:ident ( $flag:ident ) $pname:literal : $msg:ident $(, $($rest:tt)*)?) => {
        $crate::__port_handles!($n + 1; $($($rest)*)?);
    };
    ($n:expr; $dir:ident $pname:ident : $msg:ident $(, $($rest:tt)*)?) => {
        #[doc = concat!(
            "Port ", stringify!($n), ": `", stringify!($pname), "`, ",
            stringify!($dir), " of ", stringify!($msg), "."
        )]
        pub const $pname: $crate::__handle_type!($dir, $msg) = $crate::__handle_type!(@new $dir, $n);
        $crate::__port_handles!($n + 1; $($($rest)*)?);
    };
    ($n:expr; $dir:ident $pname:literal : $msg:ident $(, $($rest:tt)*)?) => {
        $crate::__port_handles!($n + 1; $($($rest)*)?);
    };
}

/// Internal: the `PortDesc` table of a port list, one entry at a time.
#[doc(hidden)]
#[macro_export]
macro_rules! __port_descs {
    ([$($acc:expr,)*] $(,)?) => {
        &[$($acc,)*]
    };
    ([$($acc:expr,)*] $dir:ident ( $flag:ident ) $pname:tt : $msg:ident $(, $($rest:tt)*)?) => {
        $crate::__port_descs!(
            [$($acc,)* $crate::__port_desc!($dir, $crate::__port_flag!($flag), $pname, $msg),]
            $($($rest)*)?
        )
    };
    ([$($acc:expr,)*] $dir:ident $pname:tt : $msg:ident $(, $($rest:tt)*)?) => {
        $crate::__port_descs!(
            [$($acc,)* $crate::__port_desc!($dir, 0, $pname, $msg),]
            $($($rest)*)?
        )
    };
}

/// Internal: one `PortDesc`.
#[doc(hidden)]
#[macro_export]
macro_rules! __port_desc {
    ($dir:ident, $flags:expr, $pname:tt, $msg:ident) => {
        $crate::raw::PortDesc {
            name: concat!($crate::__name!($pname), "\0").as_ptr().cast(),
            direction: $crate::__port_direction!($dir),
            msg_type: $crate::__msg_type!($msg),
            reserved: [$flags, 0, 0, 0, 0, 0],
        }
    };
}

/// Internal: a port's handle type, and its constructor.
#[doc(hidden)]
#[macro_export]
macro_rules! __handle_type {
    (input, Any) => { $crate::Input<$crate::Any> };
    (output, Any) => { $crate::Output<$crate::Any> };
    (input, $msg:ident) => { $crate::Input<$msg> };
    (output, $msg:ident) => { $crate::Output<$msg> };
    (@new input, $n:expr) => { $crate::Input::new($n) };
    (@new output, $n:expr) => { $crate::Output::new($n) };
}

/// Internal: a name given as an identifier or a string literal, as a literal.
#[doc(hidden)]
#[macro_export]
macro_rules! __name {
    ($n:ident) => {
        stringify!($n)
    };
    ($n:literal) => {
        $n
    };
}

/// Internal: the declared configuration of `export_plugin!` as
/// `(keys, config_flags)`; no list → not declared.
#[doc(hidden)]
#[macro_export]
macro_rules! __config {
    () => {
        (&[], 0)
    };
    (@declared) => {
        (&[], $crate::raw::CONFIG_DECLARED)
    };
    (@declared $($cfg:tt)+) => {
        ($crate::__config_keys!([] $($cfg)+), $crate::raw::CONFIG_DECLARED)
    };
}

/// Internal: config entries, one at a time.
#[doc(hidden)]
#[macro_export]
macro_rules! __config_keys {
    ([$($acc:expr,)*] $(;)?) => {
        &[$($acc,)*]
    };
    ([$($acc:expr,)*] $k:tt : required $t:ident, $doc:literal $(, unit $u:literal)? $(; $($rest:tt)*)?) => {
        $crate::__config_keys!(
            [$($acc,)* $crate::__config_key!($k, $t, $crate::raw::CONFIG_REQUIRED, ::core::ptr::null(), $doc, $($u)?),]
            $($($rest)*)?
        )
    };
    ([$($acc:expr,)*] $k:tt : $t:ident = $d:expr, $doc:literal $(, unit $u:literal)? $(; $($rest:tt)*)?) => {
        $crate::__config_keys!(
            [$($acc,)* $crate::__config_key!($k, $t, 0, concat!(stringify!($d), "\0").as_ptr().cast(), $doc, $($u)?),]
            $($($rest)*)?
        )
    };
    ([$($acc:expr,)*] $k:tt : $t:ident, $doc:literal $(, unit $u:literal)? $(; $($rest:tt)*)?) => {
        $crate::__config_keys!(
            [$($acc,)* $crate::__config_key!($k, $t, 0, ::core::ptr::null(), $doc, $($u)?),]
            $($($rest)*)?
        )
    };
}

/// Internal: one `ConfigKeyDesc`.
#[doc(hidden)]
#[macro_export]
macro_rules! __config_key {
    ($k:tt, $t:ident, $flags:expr, $default:expr, $doc:literal, $($u:literal)?) => {
        $crate::raw::ConfigKeyDesc {
            name: concat!($crate::__name!($k), "\0").as_ptr().cast(),
            value_type: $crate::__config_type!($t),
            flags: $flags,
            reserved: [0; 6],
            default_value: $default,
            unit: concat!($($u,)? "\0").as_ptr().cast(),
            doc: concat!($doc, "\0").as_ptr().cast(),
        }
    };
}

/// Internal: a config type's name → its `CONFIG_*` byte.
#[doc(hidden)]
#[macro_export]
macro_rules! __config_type {
    (float) => {
        $crate::raw::CONFIG_FLOAT
    };
    (int) => {
        $crate::raw::CONFIG_INT
    };
    (bool) => {
        $crate::raw::CONFIG_BOOL
    };
    (string) => {
        $crate::raw::CONFIG_STRING
    };
    (path) => {
        $crate::raw::CONFIG_PATH
    };
    (floats) => {
        $crate::raw::CONFIG_FLOATS
    };
    (strings) => {
        $crate::raw::CONFIG_STRINGS
    };
    (table) => {
        $crate::raw::CONFIG_TABLE
    };
    (any) => {
        $crate::raw::CONFIG_ANY
    };
}

/// Internal: a message type → its id; `Any` → [`raw::MSG_ANY`].
#[doc(hidden)]
#[macro_export]
macro_rules! __msg_type {
    (Any) => {
        $crate::raw::MSG_ANY
    };
    ($msg:ty) => {
        <$msg as $crate::msg::Message>::TYPE_ID
    };
}

/// Internal: a port flag's name → its bit (`feedback` → [`raw::PORT_FEEDBACK`]).
#[doc(hidden)]
#[macro_export]
macro_rules! __port_flag {
    (feedback) => {
        $crate::raw::PORT_FEEDBACK
    };
}

/// Internal: `input`/`output` → the raw direction.
#[doc(hidden)]
#[macro_export]
macro_rules! __port_direction {
    (input) => {
        $crate::raw::PORT_INPUT
    };
    (output) => {
        $crate::raw::PORT_OUTPUT
    };
}

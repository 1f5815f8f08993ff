#![doc = include_str!("../README.md")]

pub mod config;
#[expect(
    unsafe_code,
    reason = "the extern \"C\" shims of the ABI; every block has a SAFETY line"
)]
#[doc(hidden)]
pub mod glue;
pub mod raw;

pub use trocar_msg as msg;
use trocar_msg::Message;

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

    /// The latest message on input port `port`, decoded.
    ///
    /// # Errors
    /// A message that does not decode (wrong type, NaN…) or a bad port, as
    /// text for the instance's fault.
    pub fn read<M: Message>(&self, port: u32) -> Result<Received<M>, String> {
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
    pub fn read_bytes(&self, port: u32) -> Result<Option<(&'a [u8], bool)>, String> {
        let (code, bytes) = glue::host_read(self.host, port);
        match code {
            raw::READ_NONE => Ok(None),
            raw::READ_NEW | raw::READ_SAME => Ok(Some((bytes, code == raw::READ_NEW))),
            c => Err(format!(
                "input port {port}: the host refused the read (code {c})"
            )),
        }
    }

    /// Publishes `m` on output port `port`.
    ///
    /// # Errors
    /// When the host refuses it (no such output, wrong type).
    pub fn write<M: Message>(&self, port: u32, m: &M) -> Result<(), String> {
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

/// Exports a [`Plugin`] as the shared library's descriptor.
///
/// ```ignore
/// export_plugin! {
///     plugin: MyDriver,
///     name: "driver-mine",
///     kind: Driver,
///     ports: [input "joint_command": JointCommand, output "joint_state": JointState],
/// }
/// ```
/// The version is the crate's (`CARGO_PKG_VERSION`). Ports are numbered
/// from 0 in the order given. `input(feedback) "joint_state": JointState`
/// declares an input that reads the previous cycle's message (a driver's
/// state read by a controller): the runtime orders instances along every
/// other binding and breaks cycles only at feedback inputs.
#[macro_export]
macro_rules! export_plugin {
    (
        plugin: $ty:ty,
        name: $name:literal,
        kind: $kind:ident,
        ports: [ $( $dir:ident $( ( $flag:ident ) )? $pname:literal : $msg:ident ),* $(,)? ] $(,)?
    ) => {
        const _: () = {
            const PORTS: &[$crate::raw::PortDesc] = &[
                $( $crate::raw::PortDesc {
                    name: concat!($pname, "\0").as_ptr().cast(),
                    direction: $crate::__port_direction!($dir),
                    msg_type: $crate::__msg_type!($msg),
                    reserved: [0 $( | $crate::__port_flag!($flag) )?, 0, 0, 0, 0, 0],
                } ),*
            ];
            #[allow(unsafe_code, reason = "the one exported symbol the host looks up")]
            #[unsafe(no_mangle)]
            #[used]
            static trocar_plugin_descriptor: $crate::raw::ExportedDescriptor =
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
                });
        };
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

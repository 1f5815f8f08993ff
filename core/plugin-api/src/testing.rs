//! A test harness: one plugin instance driven without a workspace, through
//! the same C ABI the host uses, on a simulated clock.
//!
//! ```ignore
//! use trocar_plugin_api::testing::Harness;
//!
//! #[test]
//! fn moves_toward_the_target() {
//!     let mut h = Harness::setup(&crate::trocar_plugin_descriptor)
//!         .config("target = [1.0]\nspeed = 0.5")
//!         .rate_hz(100.0)
//!         .create()
//!         .unwrap();
//!     h.feed(crate::ports::joint_state, &JointState { time_ns: 0, position: vec![0.0], velocity: vec![0.0] });
//!     h.step().unwrap();
//!     let cmd = h.output(crate::ports::joint_command).unwrap();
//!     assert!((cmd.values[0] - 0.005).abs() < 1e-12);
//! }
//! ```
//!
//! The harness plays the host's part exactly: the configuration is checked
//! against the declared keys (ABI 1.2) and gets their defaults and a `[run]`
//! table; a write is refused unless it is a valid message of its port's
//! type; a fault ends the instance; `destroy` runs once, on drop. A shared
//! library is loaded with [`Setup::load`] (feature `dylib`).

use std::ffi::c_void;
use std::path::PathBuf;

use crate::declared::{self, ConfigKey};
use crate::describe::{Description, describe};
use crate::raw::{self, ExportedDescriptor, PluginDescriptor};
use crate::{Error, Input, Output, msg::Message};

mod host;

use host::{Host, host_api};
pub use host::{LogLine, Refusal};

/// How to create the instance: its configuration, the rate, a robot.
#[derive(Debug)]
pub struct Setup {
    descriptor: PluginDescriptor,
    description: Description,
    config: String,
    rate_hz: f64,
    robot: Option<toml::Table>,
    others: Vec<toml::Table>,
    dir: Option<PathBuf>,
    raw: Option<Vec<u8>>,
    unchecked: bool,
    #[cfg(feature = "dylib")]
    library: Option<libloading::Library>,
}

/// A created instance.
#[derive(Debug)]
pub struct Harness {
    descriptor: PluginDescriptor,
    description: Description,
    instance: *mut c_void,
    host: Box<Host>,
    period_ns: u64,
    steps: u64,
    fault: Option<String>,
    // Dropped after `instance` is destroyed (see Drop).
    #[cfg(feature = "dylib")]
    _library: Option<libloading::Library>,
}

impl Setup {
    fn from_descriptor(ptr: *const PluginDescriptor) -> Result<Self, Error> {
        // SAFETY: `ptr` is a plugin's exported descriptor: a `'static` of
        // this program or of a library `Setup` keeps loaded.
        let (description, descriptor) = unsafe { describe(ptr)? };
        Ok(Self {
            descriptor,
            description,
            config: String::new(),
            rate_hz: 100.0,
            robot: None,
            others: Vec::new(),
            dir: None,
            raw: None,
            unchecked: false,
            #[cfg(feature = "dylib")]
            library: None,
        })
    }

    /// Loads a plugin shared library (`.so`, `.dylib`, `.dll`) to test it.
    ///
    /// # Errors
    /// [`Error::Load`] when the file does not load or exports no
    /// descriptor; the descriptor's own errors.
    #[cfg(feature = "dylib")]
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, Error> {
        let path = path.as_ref();
        // SAFETY: loading a library runs its initialisers; a test loads the
        // plugin it means to test.
        let lib = unsafe { libloading::Library::new(path) }
            .map_err(|e| Error::Load(format!("{}: {e}", path.display())))?;
        // SAFETY: the address of a static; nothing is called.
        let ptr = unsafe { lib.get::<*const PluginDescriptor>(raw::DESCRIPTOR_SYMBOL) }
            .map(|s| *s)
            .map_err(|_| {
                Error::Load(format!(
                    "{}: exports no trocar_plugin_descriptor",
                    path.display()
                ))
            })?;
        let mut s = Self::from_descriptor(ptr)?;
        s.library = Some(lib);
        Ok(s)
    }

    /// The instance's own `config` table, as TOML text.
    #[must_use]
    pub fn config(mut self, toml_text: &str) -> Self {
        self.config = toml_text.to_string();
        self
    }

    /// Bytes passed to `create` exactly as given, not even checked as TOML
    /// and without `[run]` (what a validator feeds a plugin to see that it
    /// refuses garbage instead of crashing).
    #[must_use]
    pub fn raw_config(mut self, bytes: &[u8]) -> Self {
        self.raw = Some(bytes.to_vec());
        self
    }

    /// Passes keys the plugin does not declare on to its `create` (to test
    /// the plugin's own checks; the host never does this).
    #[must_use]
    pub fn unchecked(mut self) -> Self {
        self.unchecked = true;
        self
    }

    /// The control rate (default 100 Hz): the clock advances by one period
    /// per step.
    #[must_use]
    pub fn rate_hz(mut self, rate_hz: f64) -> Self {
        self.rate_hz = rate_hz;
        self
    }

    /// The `[robot]` table the instance gets: its name, model file and
    /// joint values at start (see `config::RobotConfig`).
    #[must_use]
    pub fn robot(mut self, name: &str, model: impl Into<PathBuf>, initial_joints: &[f64]) -> Self {
        self.robot = Some(robot_table(name, model.into(), initial_joints));
        self
    }

    /// Another robot of the room, in `[run.robots]` only (for a plugin
    /// that follows another arm, e.g. a tool controller and its camera).
    #[must_use]
    pub fn other_robot(
        mut self,
        name: &str,
        model: impl Into<PathBuf>,
        initial_joints: &[f64],
    ) -> Self {
        self.others
            .push(robot_table(name, model.into(), initial_joints));
        self
    }

    /// The run directory the instance may write in (default: the system's
    /// temporary directory).
    #[must_use]
    pub fn dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.dir = Some(dir.into());
        self
    }

    /// What the descriptor says (name, ports, declared keys).
    #[must_use]
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// Checks the configuration as `trocar check` does and creates the
    /// instance.
    ///
    /// # Errors
    /// [`Error::Config`]: the configuration is not TOML or breaks the
    /// declared keys; [`Error::Create`]: the plugin's `create` refused it.
    pub fn create(self) -> Result<Harness, Error> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(Error::Config(format!(
                "rate_hz = {}: give a positive rate",
                self.rate_hz
            )));
        }
        let text = match &self.raw {
            Some(bytes) => bytes.clone(),
            None => self.config_text()?.into_bytes(),
        };
        let ports = self.description.ports.clone();
        let mut host = Box::new(Host {
            inputs: vec![None; ports.len()],
            outputs: vec![None; ports.len()],
            ports,
            ..Host::default()
        });
        let api = host_api(&mut host);
        let mut err = vec![0u8; 1024];
        // SAFETY: the descriptor's create; api, its ctx and both buffers
        // outlive the call.
        let instance = unsafe {
            (self.descriptor.create)(&api, text.as_ptr(), text.len(), err.as_mut_ptr(), err.len())
        };
        if instance.is_null() {
            let end = err.iter().position(|b| *b == 0).unwrap_or(err.len());
            let reason = String::from_utf8_lossy(&err[..end]).into_owned();
            return Err(Error::Create(if reason.is_empty() {
                "create failed without a reason".into()
            } else {
                reason
            }));
        }
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "a positive, finite rate; sub-ns periods are not meaningful"
        )]
        let period_ns = (1e9 / self.rate_hz).round().max(1.0) as u64;
        Ok(Harness {
            descriptor: self.descriptor,
            description: self.description,
            instance,
            host,
            period_ns,
            steps: 0,
            fault: None,
            #[cfg(feature = "dylib")]
            _library: self.library,
        })
    }
}

impl Setup {
    /// The text `create` gets: the configuration checked against the
    /// declared keys, their defaults, `[robot]` and `[run]`.
    fn config_text(&self) -> Result<String, Error> {
        let mut table: toml::Table = toml::from_str(&self.config).map_err(|e| {
            Error::Config(format!("the configuration is not TOML: {}", e.message()))
        })?;
        if let Some(keys) = &self.description.config {
            if !self.unchecked {
                check_declared(&self.description.name, keys, &table)?;
            }
            declared::fill_defaults(keys, &mut table);
        }
        let dir = self.dir.clone().unwrap_or_else(std::env::temp_dir);
        let mut run = toml::Table::new();
        run.insert("workspace".into(), "harness".into());
        run.insert("instance".into(), self.description.name.clone().into());
        run.insert("rate_hz".into(), self.rate_hz.into());
        run.insert("clock".into(), "simulated".into());
        run.insert("dir".into(), dir.display().to_string().into());
        run.insert("workspace_dir".into(), dir.display().to_string().into());
        run.insert("inputs".into(), toml::Value::Table(toml::Table::new()));
        if let Some(r) = &self.robot {
            table.insert("robot".into(), toml::Value::Table(r.clone()));
        }
        let mut robots = toml::Table::new();
        for r in self.robot.iter().chain(&self.others) {
            if let Some(name) = r.get("name").and_then(toml::Value::as_str) {
                robots.insert(name.to_string(), toml::Value::Table(r.clone()));
            }
        }
        run.insert("robots".into(), toml::Value::Table(robots));
        table.insert("run".into(), toml::Value::Table(run));
        toml::to_string(&table).map_err(|e| Error::Config(e.to_string()))
    }
}

fn robot_table(name: &str, model: PathBuf, initial_joints: &[f64]) -> toml::Table {
    let mut r = toml::Table::new();
    r.insert("name".into(), name.into());
    r.insert("model".into(), model.display().to_string().into());
    r.insert(
        "initial_joints".into(),
        toml::Value::Array(
            initial_joints
                .iter()
                .map(|v| toml::Value::Float(*v))
                .collect(),
        ),
    );
    r
}

fn check_declared(plugin: &str, keys: &[ConfigKey], table: &toml::Table) -> Result<(), Error> {
    let problems = declared::validate(plugin, keys, table);
    if problems.is_empty() {
        Ok(())
    } else {
        Err(Error::Config(
            problems
                .into_iter()
                .map(|p| p.message)
                .collect::<Vec<_>>()
                .join("; "),
        ))
    }
}

impl Harness {
    /// Starts setting up an instance of the plugin `descriptor` describes:
    /// in a plugin's own unit tests, `&crate::trocar_plugin_descriptor`
    /// (what [`export_plugin!`](crate::export_plugin) exports).
    ///
    /// # Panics
    /// Never: a descriptor made by the macro is well formed; a malformed
    /// one is reported by [`Setup::create`]'s caller through
    /// [`Harness::try_setup`].
    #[must_use]
    pub fn setup(descriptor: &'static ExportedDescriptor) -> Setup {
        match Self::try_setup(descriptor) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        }
    }

    /// [`Harness::setup`] for a descriptor that may be malformed.
    ///
    /// # Errors
    /// The descriptor's errors.
    pub fn try_setup(descriptor: &'static ExportedDescriptor) -> Result<Setup, Error> {
        Setup::from_descriptor(&descriptor.0)
    }

    /// What the descriptor says.
    #[must_use]
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// Puts `m` on input `port`: the next step reads it as new.
    pub fn feed<M: Message>(&mut self, port: Input<M>, m: &M) {
        self.feed_bytes(port.index(), m.encode());
    }

    /// Puts raw bytes on input port number `port` (for C plugins, and to
    /// test what a plugin does with a malformed message).
    ///
    /// # Panics
    /// When `port` is not one of the plugin's inputs: a mistake in the test.
    pub fn feed_bytes(&mut self, port: u32, bytes: Vec<u8>) {
        let i = port as usize;
        assert!(
            self.host.ports.get(i).is_some_and(|p| p.input),
            "{}: port {port} is not an input",
            self.description.name
        );
        self.host.inputs[i] = Some((bytes, true));
    }

    /// The input port number of `name`, if the plugin has one.
    #[must_use]
    pub fn input_index(&self, name: &str) -> Option<u32> {
        self.index(name, true)
    }

    /// The output port number of `name`, if the plugin has one.
    #[must_use]
    pub fn output_index(&self, name: &str) -> Option<u32> {
        self.index(name, false)
    }

    fn index(&self, name: &str, input: bool) -> Option<u32> {
        self.host
            .ports
            .iter()
            .position(|p| p.name == name && p.input == input)
            .and_then(|i| u32::try_from(i).ok())
    }

    /// Runs one step at the next tick of the clock (the first at t = 0).
    ///
    /// # Errors
    /// The fault's reason when the step fails (or failed before: a faulted
    /// instance is not stepped again).
    pub fn step(&mut self) -> Result<(), String> {
        if let Some(f) = &self.fault {
            return Err(format!("faulted earlier: {f}"));
        }
        self.host.now_ns = self.steps * self.period_ns;
        self.steps += 1;
        for o in &mut self.host.outputs {
            *o = None;
        }
        let first_log = self.host.log.len();
        let api = host_api(&mut self.host);
        // SAFETY: a live instance of this descriptor; api and its ctx
        // outlive the call.
        let code = unsafe { (self.descriptor.step)(self.instance, &api) };
        for slot in self.host.inputs.iter_mut().flatten() {
            slot.1 = false;
        }
        if code == raw::STEP_OK {
            return Ok(());
        }
        let reason = crate::fault_reason(
            self.host.log[first_log..]
                .iter()
                .map(|l| (l.level, l.text.as_str())),
            code,
        );
        self.fault = Some(reason.clone());
        Err(reason)
    }

    /// Steps until the clock reaches `t_ns` (inclusive).
    ///
    /// # Errors
    /// The first fault.
    pub fn run_until(&mut self, t_ns: u64) -> Result<(), String> {
        while self.steps * self.period_ns <= t_ns {
            self.step()?;
        }
        Ok(())
    }

    /// The message written on output `port` in the last step, decoded.
    #[must_use]
    pub fn output<M: Message>(&self, port: Output<M>) -> Option<M> {
        self.output_bytes(port.index())
            .and_then(|b| M::decode(b).ok())
    }

    /// The bytes written on output port number `port` in the last step.
    #[must_use]
    pub fn output_bytes(&self, port: u32) -> Option<&[u8]> {
        self.host
            .outputs
            .get(port as usize)
            .and_then(|o| o.as_deref())
    }

    /// Every line logged so far.
    #[must_use]
    pub fn log(&self) -> &[LogLine] {
        &self.host.log
    }

    /// Every write refused so far.
    #[must_use]
    pub fn refusals(&self) -> &[Refusal] {
        &self.host.refusals
    }

    /// The fault's reason, once the instance has faulted.
    #[must_use]
    pub fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }

    /// The time of the last step, ns.
    #[must_use]
    pub fn now_ns(&self) -> u64 {
        self.host.now_ns
    }
}

impl Drop for Harness {
    fn drop(&mut self) {
        // SAFETY: created by this descriptor's create, destroyed once, here;
        // the library (if any) is still loaded: it is dropped after this.
        unsafe { (self.descriptor.destroy)(self.instance) };
    }
}

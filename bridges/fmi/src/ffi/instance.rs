//! Opening an FMU (unzip, description, platform binary) and driving one
//! co-simulation instance through its life: instantiate, initialise, step,
//! terminate, free — the library kept loaded until after free.

use std::ffi::{CString, c_char, c_void};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::ffi::{self, Api, Binary, LogSink};
use crate::model::{FmiVersion, ModelDescription, Value, VarType, Variable};
use crate::{Error, Result};

/// A directory removed (with everything in it) when dropped.
#[derive(Debug)]
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The platform directory inside `binaries/` for this machine.
fn platform_dir(version: FmiVersion) -> &'static str {
    match (version, std::env::consts::ARCH) {
        (FmiVersion::V2, "x86_64") => "linux64",
        (FmiVersion::V2, "x86") => "linux32",
        (FmiVersion::V3, "x86_64") => "x86_64-linux",
        (FmiVersion::V3, "x86") => "x86-linux",
        (_, "aarch64") => "aarch64-linux",
        _ => "unsupported-platform",
    }
}

/// The ELF machine number of this architecture.
fn elf_machine() -> Option<u16> {
    match std::env::consts::ARCH {
        "x86_64" => Some(62),
        "x86" => Some(3),
        "aarch64" => Some(183),
        _ => None,
    }
}

/// Checks that `path` is an ELF shared library for this machine before the
/// dynamic loader sees it (a Windows DLL or an ARM binary gets a clear
/// message instead of the loader's).
fn check_platform(path: &Path) -> Result<()> {
    let mut head = [0u8; 20];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| Error::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let wrong = |what: String| Error::WrongPlatform {
        path: path.to_path_buf(),
        what,
    };
    if n < 20 || &head[..4] != b"\x7fELF" {
        if head.starts_with(b"MZ") {
            return Err(wrong("it is a Windows DLL".into()));
        }
        if head.starts_with(&[0xcf, 0xfa, 0xed, 0xfe]) {
            return Err(wrong("it is a macOS Mach-O library".into()));
        }
        return Err(wrong("it is not an ELF file".into()));
    }
    let bits64 = head[4] == 2;
    let machine = u16::from_le_bytes([head[18], head[19]]);
    if Some(machine) != elf_machine() || bits64 != cfg!(target_pointer_width = "64") {
        return Err(wrong(format!(
            "ELF machine {machine}, {}-bit; this machine is {} ({}-bit)",
            if bits64 { 64 } else { 32 },
            std::env::consts::ARCH,
            if cfg!(target_pointer_width = "64") {
                64
            } else {
                32
            }
        )));
    }
    Ok(())
}

/// An unpacked FMU: its description and where its files are.
#[derive(Debug)]
pub struct Fmu {
    /// The `.fmu` file.
    pub path: PathBuf,
    /// Its `modelDescription.xml`.
    pub model: ModelDescription,
    /// The platforms under `binaries/`.
    pub platforms: Vec<String>,
    dir: Arc<TempDir>,
    binary: Option<Arc<Binary>>,
}

static UNPACKED: AtomicU64 = AtomicU64::new(0);

impl Fmu {
    /// Unpacks `path` into a private temporary directory and reads its
    /// description, without loading any code.
    ///
    /// # Errors
    /// Not a zip, no `modelDescription.xml`, a description that does not
    /// parse, no co-simulation interface.
    pub fn open(path: &Path) -> Result<Self> {
        let io = |e: std::io::Error| Error::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let mut magic = [0u8; 4];
        let n = file.read(&mut magic).map_err(io)?;
        if n < 4 || magic != *b"PK\x03\x04" {
            return Err(Error::NotZip {
                path: path.to_path_buf(),
                magic: magic[..n]
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect::<Vec<_>>()
                    .join(" "),
            });
        }
        let file = std::fs::File::open(path).map_err(io)?;
        let mut zip = zip::ZipArchive::new(file).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            message: format!("not a readable zip archive: {e}"),
        })?;
        let dir = TempDir(std::env::temp_dir().join(format!(
            "trocar-fmu-{}-{}",
            std::process::id(),
            UNPACKED.fetch_add(1, Ordering::Relaxed)
        )));
        let _ = std::fs::remove_dir_all(&dir.0);
        std::fs::create_dir_all(&dir.0).map_err(io)?;
        // A corrupt or hostile archive must not fill the disk.
        const LIMIT: u64 = 4 << 30;
        let mut total: u64 = 0;
        for i in 0..zip.len() {
            total = total.saturating_add(zip.by_index_raw(i).map(|e| e.size()).unwrap_or(0));
        }
        if total > LIMIT {
            return Err(Error::Io {
                path: path.to_path_buf(),
                message: format!(
                    "the archive unpacks to {:.1} GiB, more than trocar's limit of 4 GiB; refusing it",
                    total as f64 / f64::from(1u32 << 30)
                ),
            });
        }
        let mut names = Vec::new();
        for i in 0..zip.len() {
            let mut entry = zip.by_index(i).map_err(|e| Error::Io {
                path: path.to_path_buf(),
                message: format!("zip entry {i}: {e}"),
            })?;
            // An entry that would land outside the directory ("../x",
            // absolute paths) is skipped, never written.
            let Some(rel) = entry.enclosed_name() else {
                continue;
            };
            names.push(rel.display().to_string());
            let out = dir.0.join(&rel);
            if entry.is_dir() {
                std::fs::create_dir_all(&out).map_err(io)?;
                continue;
            }
            if let Some(parent) = out.parent() {
                std::fs::create_dir_all(parent).map_err(io)?;
            }
            let mut f = std::fs::File::create(&out).map_err(io)?;
            std::io::copy(&mut entry, &mut f).map_err(io)?;
        }
        let md_path = dir.0.join("modelDescription.xml");
        let xml = match std::fs::read_to_string(&md_path) {
            Ok(x) => x,
            Err(_) => {
                return Err(Error::NoModelDescription {
                    path: path.to_path_buf(),
                    found: names.iter().take(6).cloned().collect::<Vec<_>>().join(", "),
                });
            }
        };
        let model = ModelDescription::parse(&xml).map_err(|e| match e {
            Error::ModelDescription(m) => {
                Error::ModelDescription(format!("{}: {m}", path.display()))
            }
            e => e,
        })?;
        if model.co_simulation.is_none() {
            return Err(Error::NoCoSimulation {
                model: model.model_name.clone(),
                me: model.model_exchange.is_some(),
            });
        }
        let mut platforms: Vec<String> = std::fs::read_dir(dir.0.join("binaries"))
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .filter(|e| e.path().is_dir())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        platforms.sort();
        Ok(Self {
            path: path.to_path_buf(),
            model,
            platforms,
            dir: Arc::new(dir),
            binary: None,
        })
    }

    /// Opens and loads: [`Fmu::open`] then [`Fmu::load`].
    ///
    /// # Errors
    /// Those of both.
    pub fn open_and_load(path: &Path) -> Result<Self> {
        let mut f = Self::open(path)?;
        f.load()?;
        Ok(f)
    }

    /// The binary's path for this platform, inside the unpacked FMU.
    #[must_use]
    pub fn binary_path(&self) -> PathBuf {
        let id = self
            .model
            .co_simulation
            .as_ref()
            .map_or("", |c| c.model_identifier.as_str());
        self.dir
            .0
            .join("binaries")
            .join(platform_dir(self.model.fmi_version))
            .join(format!("{id}{}", std::env::consts::DLL_SUFFIX))
    }

    /// The unpacked `resources/` directory (it may not exist).
    #[must_use]
    pub fn resources(&self) -> PathBuf {
        self.dir.0.join("resources")
    }

    /// Loads the binary for this platform and checks that it exports every
    /// function trocar calls. Nothing of the FMU runs but the library's
    /// initialisers.
    ///
    /// # Errors
    /// No binary for this platform, a binary of another platform, the
    /// loader's refusal, a missing function.
    pub fn load(&mut self) -> Result<()> {
        if self.binary.is_some() {
            return Ok(());
        }
        let bin = self.binary_path();
        if !bin.is_file() {
            let inside = bin
                .strip_prefix(&self.dir.0)
                .unwrap_or(&bin)
                .display()
                .to_string();
            return Err(Error::NoBinary {
                model: self.model.model_name.clone(),
                expected: inside,
                found: self.platforms.join(", "),
            });
        }
        check_platform(&bin)?;
        let version = match self.model.fmi_version {
            FmiVersion::V2 => 2,
            FmiVersion::V3 => 3,
        };
        self.binary = Some(Arc::new(Binary::load(&bin, version)?));
        Ok(())
    }

    /// The version string the loaded binary reports ("2.0", "3.0"), or
    /// `None` before [`Fmu::load`].
    #[must_use]
    pub fn binary_version(&self) -> Option<String> {
        self.binary.as_ref().map(|b| b.version_string())
    }

    /// Instantiates the co-simulation interface with trocar's logger.
    ///
    /// # Errors
    /// Not loaded yet, or the FMU returned null (its messages included).
    pub fn instantiate(&self, name: &str) -> Result<Instance> {
        let binary = self.binary.clone().ok_or_else(|| Error::Failed {
            instance: name.to_string(),
            cause: "the binary is not loaded (call Fmu::load)".into(),
        })?;
        let cname = CString::new(name)
            .map_err(|_| Error::Value(format!("instance name {name:?} contains NUL")))?;
        let guid = CString::new(self.model.guid.as_str())
            .map_err(|_| Error::ModelDescription("the guid contains NUL".into()))?;
        let log = Box::new(LogSink {
            instance: name.to_string(),
            ..LogSink::default()
        });
        let resources = self.resources();
        let mut inst = Instance {
            binary,
            raw: std::ptr::null_mut(),
            name: name.to_string(),
            log,
            env2: None,
            callbacks2: None,
            failed: None,
            fatal: false,
            _dir: Arc::clone(&self.dir),
        };
        match inst.binary.api {
            Api::V2(a) => {
                let uri = CString::new(file_uri(&resources))
                    .map_err(|_| Error::Value("the resource path contains NUL".into()))?;
                let env = Box::new(ffi::Fmi2LogEnv::new(&inst.log));
                let callbacks = Box::new(ffi::Fmi2CallbackFunctions {
                    logger: Some(ffi::trocar_fmi2_logger),
                    allocate_memory: Some(ffi::fmi2_calloc),
                    free_memory: Some(ffi::fmi2_free),
                    step_finished: None,
                    component_environment: std::ptr::from_ref(env.as_ref()).cast_mut().cast(),
                });
                // SAFETY: every pointer is valid for the call; the
                // callbacks struct and its environment are boxed and kept
                // in the instance until after fmi2FreeInstance (FMUs may
                // keep the pointer).
                inst.raw = unsafe {
                    (a.instantiate)(
                        cname.as_ptr(),
                        ffi::FMI2_COSIMULATION,
                        guid.as_ptr(),
                        uri.as_ptr(),
                        std::ptr::from_ref(callbacks.as_ref()),
                        ffi::FMI2_FALSE,
                        ffi::FMI2_TRUE,
                    )
                };
                inst.env2 = Some(env);
                inst.callbacks2 = Some(callbacks);
            }
            Api::V3(a) => {
                let mut dir = resources.display().to_string();
                if !dir.ends_with('/') {
                    dir.push('/');
                }
                let dir = CString::new(dir)
                    .map_err(|_| Error::Value("the resource path contains NUL".into()))?;
                // SAFETY: valid strings for the call; the environment is
                // the boxed LogSink the instance keeps until after free.
                inst.raw = unsafe {
                    (a.instantiate)(
                        cname.as_ptr(),
                        guid.as_ptr(),
                        dir.as_ptr(),
                        false,
                        true,
                        false,
                        false,
                        std::ptr::null(),
                        0,
                        std::ptr::from_ref(inst.log.as_ref()).cast_mut().cast(),
                        Some(ffi::fmi3_logger),
                        None,
                    )
                };
            }
        }
        if inst.raw.is_null() {
            return Err(Error::Instantiate {
                instance: name.to_string(),
                messages: inst.log.take_recent(),
            });
        }
        Ok(inst)
    }
}

/// `file://` URI of a directory, percent-encoded (RFC 3986 path characters
/// kept).
fn file_uri(p: &Path) -> String {
    let mut s = String::from("file://");
    for b in p.display().to_string().bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~!$&'()*+,;=:@".contains(&b) {
            s.push(char::from(b));
        } else {
            s.push_str(&format!("%{b:02X}"));
        }
    }
    s
}

/// How a step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepOutcome {
    /// The step was done; the FMU is at `t + h`.
    Completed,
    /// The FMU ended its run (FMI 2.0 Discard with `fmi2Terminated`, FMI
    /// 3.0 `terminateSimulation`); it is valid up to `last_successful_time`.
    Terminated {
        /// The last time the FMU reached.
        last_successful_time: f64,
    },
}

/// One co-simulation instance. Freed (and then its library released) when
/// dropped.
#[derive(Debug)]
pub struct Instance {
    binary: Arc<Binary>,
    raw: *mut c_void,
    name: String,
    log: Box<LogSink>,
    env2: Option<Box<ffi::Fmi2LogEnv>>,
    callbacks2: Option<Box<ffi::Fmi2CallbackFunctions>>,
    failed: Option<String>,
    fatal: bool,
    _dir: Arc<TempDir>,
}

// SAFETY: an FMI instance may be used from any one thread at a time (the
// standard forbids only concurrent calls on the same instance); `Instance`
// is not Sync and its methods take &mut self.
unsafe impl Send for Instance {}

fn status_name(s: i32) -> &'static str {
    match s {
        0 => "OK",
        1 => "Warning",
        2 => "Discard",
        3 => "Error",
        4 => "Fatal",
        5 => "Pending",
        _ => "an unknown status",
    }
}

impl Instance {
    /// The instance name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    fn alive(&self) -> Result<()> {
        match &self.failed {
            Some(cause) => Err(Error::Failed {
                instance: self.name.clone(),
                cause: cause.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Turns a status into a result: Warning is logged, Discard/Error/Fatal
    /// fail the instance (Fatal also stops any further call, even free).
    fn check(&mut self, function: &'static str, status: i32, at: Option<f64>) -> Result<()> {
        match status {
            0 => Ok(()),
            1 => {
                tracing::warn!("{}: {function} returned Warning", self.name);
                Ok(())
            }
            s => {
                let e = Error::Status {
                    instance: self.name.clone(),
                    function,
                    status: status_name(s),
                    at,
                    messages: self.log.take_recent(),
                };
                self.failed = Some(e.to_string());
                self.fatal = s == ffi::FMI2_FATAL;
                Err(e)
            }
        }
    }

    /// FMI 2.0 `fmi2SetupExperiment` + `fmi2EnterInitializationMode`, FMI
    /// 3.0 `fmi3EnterInitializationMode`.
    ///
    /// # Errors
    /// The FMU's status.
    pub fn enter_initialization(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Result<()> {
        self.alive()?;
        match self.binary.api {
            Api::V2(a) => {
                // SAFETY: a live instance of this binary (alive() above).
                let s = unsafe {
                    (a.setup_experiment)(
                        self.raw,
                        i32::from(tolerance.is_some()),
                        tolerance.unwrap_or(0.0),
                        start,
                        i32::from(stop.is_some()),
                        stop.unwrap_or(0.0),
                    )
                };
                self.check("fmi2SetupExperiment", s, None)?;
                // SAFETY: as above.
                let s = unsafe { (a.enter_initialization_mode)(self.raw) };
                self.check("fmi2EnterInitializationMode", s, None)
            }
            Api::V3(a) => {
                // SAFETY: a live instance of this binary.
                let s = unsafe {
                    (a.enter_initialization_mode)(
                        self.raw,
                        tolerance.is_some(),
                        tolerance.unwrap_or(0.0),
                        start,
                        stop.is_some(),
                        stop.unwrap_or(0.0),
                    )
                };
                self.check("fmi3EnterInitializationMode", s, None)
            }
        }
    }

    /// Leaves initialization mode (into step mode).
    ///
    /// # Errors
    /// The FMU's status.
    pub fn exit_initialization(&mut self) -> Result<()> {
        self.alive()?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance of this binary.
            Api::V2(a) => (
                unsafe { (a.exit_initialization_mode)(self.raw) },
                "fmi2ExitInitializationMode",
            ),
            // SAFETY: as above.
            Api::V3(a) => (
                unsafe { (a.exit_initialization_mode)(self.raw) },
                "fmi3ExitInitializationMode",
            ),
        };
        self.check(f, s, None)
    }

    /// Ends the run (`fmi2Terminate` / `fmi3Terminate`).
    ///
    /// # Errors
    /// The FMU's status.
    pub fn terminate(&mut self) -> Result<()> {
        self.alive()?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance of this binary.
            Api::V2(a) => (unsafe { (a.terminate)(self.raw) }, "fmi2Terminate"),
            // SAFETY: as above.
            Api::V3(a) => (unsafe { (a.terminate)(self.raw) }, "fmi3Terminate"),
        };
        self.check(f, s, None)
    }

    /// One communication step from `t` of length `h`.
    ///
    /// # Errors
    /// Error/Fatal (or a Discard that is not an end of run): the instance
    /// is failed and not called again.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<StepOutcome> {
        self.alive()?;
        match self.binary.api {
            Api::V2(a) => {
                // SAFETY: a live instance of this binary.
                let s = unsafe { (a.do_step)(self.raw, t, h, ffi::FMI2_TRUE) };
                if s == ffi::FMI2_DISCARD {
                    let mut terminated = ffi::FMI2_FALSE;
                    let mut last = t;
                    // SAFETY: valid out-pointers; status queries are allowed
                    // after a Discard.
                    let (s1, s2) = unsafe {
                        (
                            (a.get_boolean_status)(
                                self.raw,
                                ffi::FMI2_TERMINATED,
                                &raw mut terminated,
                            ),
                            (a.get_real_status)(
                                self.raw,
                                ffi::FMI2_LAST_SUCCESSFUL_TIME,
                                &raw mut last,
                            ),
                        )
                    };
                    if s1 <= ffi::FMI2_WARNING && terminated == ffi::FMI2_TRUE {
                        if s2 > ffi::FMI2_WARNING {
                            last = t;
                        }
                        tracing::info!("{}: the FMU ended its run at t = {last}", self.name);
                        return Ok(StepOutcome::Terminated {
                            last_successful_time: last,
                        });
                    }
                }
                self.check("fmi2DoStep", s, Some(t))?;
                Ok(StepOutcome::Completed)
            }
            Api::V3(a) => {
                let (mut event, mut terminate, mut early) = (false, false, false);
                let mut last = t + h;
                // SAFETY: a live instance; valid out-pointers.
                let s = unsafe {
                    (a.do_step)(
                        self.raw,
                        t,
                        h,
                        true,
                        &raw mut event,
                        &raw mut terminate,
                        &raw mut early,
                        &raw mut last,
                    )
                };
                if s == ffi::FMI3_DISCARD || (s <= ffi::FMI3_WARNING && terminate) {
                    if s == ffi::FMI3_WARNING {
                        tracing::warn!("{}: fmi3DoStep returned Warning", self.name);
                    }
                    let last = if early || s == ffi::FMI3_DISCARD {
                        last
                    } else {
                        t + h
                    };
                    tracing::info!("{}: the FMU ended its run at t = {last}", self.name);
                    return Ok(StepOutcome::Terminated {
                        last_successful_time: last,
                    });
                }
                self.check("fmi3DoStep", s, Some(t))?;
                Ok(StepOutcome::Completed)
            }
        }
    }

    /// Sets one variable.
    ///
    /// # Errors
    /// A value of another type than the variable's, an unsupported type,
    /// or the FMU's status.
    pub fn set(&mut self, var: &Variable, value: &Value) -> Result<()> {
        self.alive()?;
        let vr = [var.value_reference];
        let mismatch = || {
            Error::Value(format!(
                "{}: variable \"{}\" is {}, not {value:?}",
                self.name,
                var.name,
                var.ty.name(self.version())
            ))
        };
        let (s, f) = match (self.binary.api, var.ty, value) {
            // SAFETY (each arm): a live instance, one value reference and
            // one value of the variable's type, valid for the call.
            (Api::V2(a), VarType::Real, Value::Real(v)) => (
                unsafe { (a.set_real)(self.raw, vr.as_ptr(), 1, v) },
                "fmi2SetReal",
            ),
            (Api::V2(a), VarType::Integer, Value::Integer(v)) => {
                let v = i32::try_from(*v).map_err(|_| mismatch())?;
                // SAFETY: as above.
                (
                    unsafe { (a.set_integer)(self.raw, vr.as_ptr(), 1, &v) },
                    "fmi2SetInteger",
                )
            }
            (Api::V2(a), VarType::Boolean, Value::Boolean(v)) => {
                let v = i32::from(*v);
                // SAFETY: as above.
                (
                    unsafe { (a.set_boolean)(self.raw, vr.as_ptr(), 1, &v) },
                    "fmi2SetBoolean",
                )
            }
            (Api::V2(a), VarType::String, Value::String(v)) => {
                let c = CString::new(v.as_str()).map_err(|_| mismatch())?;
                let p: *const c_char = c.as_ptr();
                // SAFETY: as above; the FMU copies the string during the call.
                (
                    unsafe { (a.set_string)(self.raw, vr.as_ptr(), 1, &p) },
                    "fmi2SetString",
                )
            }
            // SAFETY: as above.
            (Api::V3(a), VarType::Real, Value::Real(v)) => (
                unsafe { (a.set_float64)(self.raw, vr.as_ptr(), 1, v, 1) },
                "fmi3SetFloat64",
            ),
            (Api::V3(a), VarType::Integer, Value::Integer(v)) => {
                let v = i32::try_from(*v).map_err(|_| mismatch())?;
                // SAFETY: as above.
                (
                    unsafe { (a.set_int32)(self.raw, vr.as_ptr(), 1, &v, 1) },
                    "fmi3SetInt32",
                )
            }
            // SAFETY: as above.
            (Api::V3(a), VarType::Int64, Value::Integer(v)) => (
                unsafe { (a.set_int64)(self.raw, vr.as_ptr(), 1, v, 1) },
                "fmi3SetInt64",
            ),
            // SAFETY: as above.
            (Api::V3(a), VarType::Boolean, Value::Boolean(v)) => (
                unsafe { (a.set_boolean)(self.raw, vr.as_ptr(), 1, v, 1) },
                "fmi3SetBoolean",
            ),
            (Api::V3(a), VarType::String, Value::String(v)) => {
                let c = CString::new(v.as_str()).map_err(|_| mismatch())?;
                let p: *const c_char = c.as_ptr();
                // SAFETY: as above; the FMU copies the string during the call.
                (
                    unsafe { (a.set_string)(self.raw, vr.as_ptr(), 1, &p, 1) },
                    "fmi3SetString",
                )
            }
            _ => return Err(mismatch()),
        };
        self.check(f, s, None)
    }

    /// Reads one variable.
    ///
    /// # Errors
    /// An unsupported type, or the FMU's status.
    pub fn get(&mut self, var: &Variable) -> Result<Value> {
        self.alive()?;
        let vr = [var.value_reference];
        let unsupported = || {
            Error::Value(format!(
                "{}: variable \"{}\" is of type {}, which trocar does not exchange",
                self.name,
                var.name,
                var.ty.name(self.version())
            ))
        };
        let (s, f, v) = match (self.binary.api, var.ty) {
            (Api::V2(a), VarType::Real) => {
                let mut v = 0.0;
                // SAFETY (each arm): a live instance, one reference, one
                // writable value of the variable's type.
                let s = unsafe { (a.get_real)(self.raw, vr.as_ptr(), 1, &raw mut v) };
                (s, "fmi2GetReal", Value::Real(v))
            }
            (Api::V2(a), VarType::Integer) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_integer)(self.raw, vr.as_ptr(), 1, &raw mut v) };
                (s, "fmi2GetInteger", Value::Integer(i64::from(v)))
            }
            (Api::V2(a), VarType::Boolean) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_boolean)(self.raw, vr.as_ptr(), 1, &raw mut v) };
                (s, "fmi2GetBoolean", Value::Boolean(v != 0))
            }
            (Api::V2(a), VarType::String) => {
                let mut p: *const c_char = std::ptr::null();
                // SAFETY: as above; the string is copied before the next call.
                let s = unsafe { (a.get_string)(self.raw, vr.as_ptr(), 1, &raw mut p) };
                // SAFETY: null or the FMU's NUL-terminated string, valid until its next call.
                (
                    s,
                    "fmi2GetString",
                    Value::String(unsafe { ffi::c_string(p) }),
                )
            }
            (Api::V3(a), VarType::Real) => {
                let mut v = 0.0;
                // SAFETY: as above.
                let s = unsafe { (a.get_float64)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetFloat64", Value::Real(v))
            }
            (Api::V3(a), VarType::Integer) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_int32)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetInt32", Value::Integer(i64::from(v)))
            }
            (Api::V3(a), VarType::Int64) => {
                let mut v = 0;
                // SAFETY: as above.
                let s = unsafe { (a.get_int64)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetInt64", Value::Integer(v))
            }
            (Api::V3(a), VarType::Boolean) => {
                let mut v = false;
                // SAFETY: as above.
                let s = unsafe { (a.get_boolean)(self.raw, vr.as_ptr(), 1, &raw mut v, 1) };
                (s, "fmi3GetBoolean", Value::Boolean(v))
            }
            (Api::V3(a), VarType::String) => {
                let mut p: *const c_char = std::ptr::null();
                // SAFETY: as above.
                let s = unsafe { (a.get_string)(self.raw, vr.as_ptr(), 1, &raw mut p, 1) };
                // SAFETY: null or the FMU's NUL-terminated string.
                (
                    s,
                    "fmi3GetString",
                    Value::String(unsafe { ffi::c_string(p) }),
                )
            }
            _ => return Err(unsupported()),
        };
        self.check(f, s, None)?;
        Ok(v)
    }

    fn same_length(&self, vrs: usize, values: usize) -> Result<()> {
        if vrs == values {
            Ok(())
        } else {
            Err(Error::Value(format!(
                "{}: {vrs} value references for {values} values",
                self.name
            )))
        }
    }

    /// Sets several real variables in one call (`fmi2SetReal` /
    /// `fmi3SetFloat64` with arrays), by value reference.
    ///
    /// # Errors
    /// Lengths that differ, or the FMU's status.
    pub fn set_reals(&mut self, vrs: &[u32], values: &[f64]) -> Result<()> {
        self.alive()?;
        self.same_length(vrs.len(), values.len())?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance; both arrays hold vrs.len() elements.
            Api::V2(a) => (
                unsafe { (a.set_real)(self.raw, vrs.as_ptr(), vrs.len(), values.as_ptr()) },
                "fmi2SetReal",
            ),
            // SAFETY: as above.
            Api::V3(a) => (
                unsafe {
                    (a.set_float64)(
                        self.raw,
                        vrs.as_ptr(),
                        vrs.len(),
                        values.as_ptr(),
                        values.len(),
                    )
                },
                "fmi3SetFloat64",
            ),
        };
        self.check(f, s, None)
    }

    /// Reads several real variables in one call, by value reference.
    ///
    /// # Errors
    /// Lengths that differ, or the FMU's status.
    pub fn get_reals(&mut self, vrs: &[u32], values: &mut [f64]) -> Result<()> {
        self.alive()?;
        self.same_length(vrs.len(), values.len())?;
        let (s, f) = match self.binary.api {
            // SAFETY: a live instance; both arrays hold vrs.len() elements.
            Api::V2(a) => (
                unsafe { (a.get_real)(self.raw, vrs.as_ptr(), vrs.len(), values.as_mut_ptr()) },
                "fmi2GetReal",
            ),
            // SAFETY: as above.
            Api::V3(a) => (
                unsafe {
                    (a.get_float64)(
                        self.raw,
                        vrs.as_ptr(),
                        vrs.len(),
                        values.as_mut_ptr(),
                        values.len(),
                    )
                },
                "fmi3GetFloat64",
            ),
        };
        self.check(f, s, None)
    }

    /// A real variable's value (a shortcut of [`Instance::get`]).
    ///
    /// # Errors
    /// Not a real variable, or the FMU's status.
    pub fn get_real(&mut self, var: &Variable) -> Result<f64> {
        match self.get(var)? {
            Value::Real(v) => Ok(v),
            Value::Integer(v) =>
            {
                #[allow(
                    clippy::cast_precision_loss,
                    reason = "integers as joint values are small"
                )]
                Ok(v as f64)
            }
            Value::Boolean(b) => Ok(if b { 1.0 } else { 0.0 }),
            Value::String(_) => Err(Error::Value(format!(
                "{}: \"{}\" is a String, not a number",
                self.name, var.name
            ))),
        }
    }

    fn version(&self) -> FmiVersion {
        match self.binary.api {
            Api::V2(_) => FmiVersion::V2,
            Api::V3(_) => FmiVersion::V3,
        }
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.raw.is_null() || self.fatal {
            // After Fatal the standard allows no call at all, not even free.
            return;
        }
        match self.binary.api {
            // SAFETY: a live instance of this binary, freed exactly once;
            // the callbacks and the log sink are still alive (fields).
            Api::V2(a) => unsafe { (a.free_instance)(self.raw) },
            // SAFETY: as above.
            Api::V3(a) => unsafe { (a.free_instance)(self.raw) },
        }
        self.raw = std::ptr::null_mut();
        // The environment and callbacks drop after this (field order does
        // not matter any more: the FMU is gone); then the Arc<Binary>.
        let _ = (&self.env2, &self.callbacks2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_uris_are_percent_encoded() {
        assert_eq!(
            file_uri(Path::new("/tmp/a b/r%s")),
            "file:///tmp/a%20b/r%25s"
        );
        assert_eq!(
            file_uri(Path::new("/x/résumé")),
            "file:///x/r%C3%A9sum%C3%A9"
        );
    }
}

//! MuJoCo's C library, loaded at run time: the dozen functions trocar
//! calls, and a simulation ([`Sim`]) that owns an `mjModel` and its
//! `mjData`.
//!
//! trocar never reads MuJoCo's structs: positions, velocities, controls and
//! time go through `mj_getState`/`mj_setState` (flat arrays selected by
//! `mjtState` bits), so no struct layout is assumed and a newer library
//! works as long as its `mjtState` bits stay those of MuJoCo 4.

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::{Error, Result};

type LoadXml =
    unsafe extern "C" fn(*const c_char, *const c_void, *mut c_char, c_int) -> *mut c_void;
type MakeData = unsafe extern "C" fn(*const c_void) -> *mut c_void;
type Delete = unsafe extern "C" fn(*mut c_void);
type Step = unsafe extern "C" fn(*const c_void, *mut c_void);
type ResetKey = unsafe extern "C" fn(*const c_void, *mut c_void, c_int);
type StateSize = unsafe extern "C" fn(*const c_void, c_int) -> c_int;
type GetState = unsafe extern "C" fn(*const c_void, *const c_void, *mut f64, c_int);
type SetState = unsafe extern "C" fn(*const c_void, *mut c_void, *const f64, c_int);
type Name2Id = unsafe extern "C" fn(*const c_void, c_int, *const c_char) -> c_int;
type Version = unsafe extern "C" fn() -> c_int;
type VersionString = unsafe extern "C" fn() -> *const c_char;

/// `mjSTATE_TIME`.
pub const STATE_TIME: c_int = 1 << 0;
/// `mjSTATE_QPOS`.
pub const STATE_QPOS: c_int = 1 << 1;
/// `mjSTATE_QVEL`.
pub const STATE_QVEL: c_int = 1 << 2;
/// `mjSTATE_CTRL` (MuJoCo 4; 3.x had it one bit lower).
pub const STATE_CTRL: c_int = 1 << 6;
/// `mjOBJ_KEY`, for `mj_name2id`.
const OBJ_KEY: c_int = 24;

/// The oldest library trocar accepts (`mj_version` encoding of 4.0.0).
pub const MIN_VERSION: c_int = 4_000_000;

/// The library and its functions.
#[derive(Debug)]
pub struct Library {
    path: PathBuf,
    version: String,
    load_xml: LoadXml,
    make_data: MakeData,
    delete_data: Delete,
    delete_model: Delete,
    step: Step,
    forward: Step,
    reset_key: ResetKey,
    state_size: StateSize,
    get_state: GetState,
    set_state: SetState,
    name2id: Name2Id,
    // Keeps the code the pointers above point into loaded; dropped last.
    _lib: libloading::Library,
}

impl Library {
    /// The library at `path`, loaded once per process: every later call
    /// with the same path shares it (MuJoCo keeps process-wide state, and
    /// a library unloaded and loaded again per driver would leak it).
    ///
    /// # Errors
    /// [`Error::Library`] when it cannot be opened, lacks a function, or is
    /// older than MuJoCo 4.
    pub fn open(path: &Path) -> Result<Arc<Self>> {
        static LOADED: Mutex<Vec<Arc<Library>>> = Mutex::new(Vec::new());
        let mut loaded = LOADED
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(l) = loaded.iter().find(|l| l.path == path) {
            return Ok(l.clone());
        }
        let lib = Self::load(path)?;
        loaded.push(lib.clone());
        Ok(lib)
    }

    fn load(path: &Path) -> Result<Arc<Self>> {
        let fail = |message: String| Error::Library {
            path: path.to_path_buf(),
            message,
        };
        // SAFETY: loading runs the library's initialisers; MuJoCo's are
        // plain static set-up, and the file is the one the user named or
        // the installed `mujoco` package's own.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| fail(e.to_string()))?;
        macro_rules! sym {
            ($name:literal, $ty:ty) => {{
                // SAFETY: the symbol is MuJoCo's public C function of that
                // name, whose signature (mujoco.h) is `$ty`; the pointer is
                // used only while `_lib` keeps the library loaded.
                let s: libloading::Symbol<'_, $ty> = unsafe { lib.get($name) }.map_err(|e| {
                    fail(format!(
                        "not MuJoCo's library (no {}): {e}",
                        String::from_utf8_lossy(&$name[..$name.len() - 1])
                    ))
                })?;
                *s
            }};
        }
        let version: Version = sym!(b"mj_version\0", Version);
        let version_string: VersionString = sym!(b"mj_versionString\0", VersionString);
        // SAFETY: both take nothing; the string is static in the library.
        let (number, text) = unsafe {
            let v = version();
            let s = version_string();
            let text = if s.is_null() {
                v.to_string()
            } else {
                CStr::from_ptr(s).to_string_lossy().into_owned()
            };
            (v, text)
        };
        if number < MIN_VERSION {
            return Err(fail(format!(
                "MuJoCo {text}: trocar needs MuJoCo 4 or newer (its state layout); install it with `pip install 'mujoco>=4'`"
            )));
        }
        Ok(Arc::new(Self {
            path: path.to_path_buf(),
            version: text,
            load_xml: sym!(b"mj_loadXML\0", LoadXml),
            make_data: sym!(b"mj_makeData\0", MakeData),
            delete_data: sym!(b"mj_deleteData\0", Delete),
            delete_model: sym!(b"mj_deleteModel\0", Delete),
            step: sym!(b"mj_step\0", Step),
            forward: sym!(b"mj_forward\0", Step),
            reset_key: sym!(b"mj_resetDataKeyframe\0", ResetKey),
            state_size: sym!(b"mj_stateSize\0", StateSize),
            get_state: sym!(b"mj_getState\0", GetState),
            set_state: sym!(b"mj_setState\0", SetState),
            name2id: sym!(b"mj_name2id\0", Name2Id),
            _lib: lib,
        }))
    }

    /// The file it was loaded from.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// MuJoCo's version, as it says it (`mj_versionString`).
    #[must_use]
    pub fn version(&self) -> &str {
        &self.version
    }
}

/// A model and its data, stepped by one owner.
#[derive(Debug)]
pub struct Sim {
    lib: Arc<Library>,
    model: *mut c_void,
    data: *mut c_void,
    nq: usize,
    nv: usize,
    nu: usize,
    buf: Vec<f64>,
}

// SAFETY: `mjModel` and `mjData` are plain heap memory with no thread
// affinity; a `Sim` is used by one thread at a time (`&mut self` for every
// call that writes), as MuJoCo requires of one `mjData`.
#[expect(unsafe_code, reason = "see the SAFETY line")]
unsafe impl Send for Sim {}

impl Sim {
    /// Compiles the MJCF (or URDF) file at `path`, makes its data and
    /// resets it to the keyframe `key` when given.
    ///
    /// # Errors
    /// [`Error::Compile`] with MuJoCo's own message; [`Error::Model`] for a
    /// missing keyframe.
    pub fn load(lib: &Arc<Library>, path: &Path, key: Option<&str>) -> Result<Self> {
        let c_path = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| Error::Model(format!("{}: a path with a NUL byte", path.display())))?;
        let mut err = vec![0 as c_char; 1000];
        // SAFETY: a NUL-terminated path, no VFS, and an error buffer of the
        // stated size that MuJoCo NUL-terminates.
        let model = unsafe {
            (lib.load_xml)(
                c_path.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr(),
                err.len() as c_int,
            )
        };
        if model.is_null() {
            // SAFETY: MuJoCo wrote a NUL-terminated message into `err`
            // (zeroed, so terminated in any case).
            let message = unsafe { CStr::from_ptr(err.as_ptr()) }
                .to_string_lossy()
                .into_owned();
            return Err(Error::Compile {
                path: path.to_path_buf(),
                message,
            });
        }
        // SAFETY: `model` is a valid model just compiled.
        let data = unsafe { (lib.make_data)(model) };
        if data.is_null() {
            // SAFETY: the model is ours and used by nothing else.
            unsafe { (lib.delete_model)(model) };
            return Err(Error::Model("mj_makeData failed (out of memory)".into()));
        }
        // SAFETY: a valid model; the sizes are non-negative counts.
        let size = |sig| unsafe { (lib.state_size)(model, sig) }.max(0) as usize;
        let mut sim = Self {
            lib: lib.clone(),
            model,
            data,
            nq: size(STATE_QPOS),
            nv: size(STATE_QVEL),
            nu: size(STATE_CTRL),
            buf: Vec::new(),
        };
        if let Some(k) = key {
            let name =
                CString::new(k).map_err(|_| Error::Model("a keyframe name with NUL".into()))?;
            // SAFETY: valid model, NUL-terminated name.
            let id = unsafe { (lib.name2id)(model, OBJ_KEY, name.as_ptr()) };
            if id < 0 {
                return Err(Error::Model(format!(
                    "{}: no keyframe named `{k}`",
                    path.display()
                )));
            }
            // SAFETY: valid model and data, a keyframe id the model has.
            unsafe { (lib.reset_key)(model, data, id) };
        }
        sim.forward();
        Ok(sim)
    }

    /// The library.
    #[must_use]
    pub fn library(&self) -> &Arc<Library> {
        &self.lib
    }

    /// Position coordinates (`nq`).
    #[must_use]
    pub fn nq(&self) -> usize {
        self.nq
    }

    /// Degrees of freedom (`nv`).
    #[must_use]
    pub fn nv(&self) -> usize {
        self.nv
    }

    /// Actuators (`nu`).
    #[must_use]
    pub fn nu(&self) -> usize {
        self.nu
    }

    fn get(&mut self, sig: c_int, n: usize) -> &[f64] {
        self.buf.resize(n, 0.0);
        // SAFETY: the buffer holds `mj_stateSize(sig)` = n doubles.
        unsafe { (self.lib.get_state)(self.model, self.data, self.buf.as_mut_ptr(), sig) };
        &self.buf
    }

    /// Simulated time, s.
    pub fn time(&mut self) -> f64 {
        self.get(STATE_TIME, 1)[0]
    }

    /// `qpos`, copied into `out` (resized to `nq`).
    pub fn qpos_into(&mut self, out: &mut Vec<f64>) {
        let n = self.nq;
        out.clear();
        out.extend_from_slice(self.get(STATE_QPOS, n));
    }

    /// `qvel`, copied into `out` (resized to `nv`).
    pub fn qvel_into(&mut self, out: &mut Vec<f64>) {
        let n = self.nv;
        out.clear();
        out.extend_from_slice(self.get(STATE_QVEL, n));
    }

    /// Sets the controls.
    ///
    /// # Errors
    /// [`Error::Model`] when `ctrl` does not have `nu` values.
    pub fn set_ctrl(&mut self, ctrl: &[f64]) -> Result<()> {
        if ctrl.len() != self.nu {
            return Err(Error::Model(format!(
                "{} controls for a model with {} actuators",
                ctrl.len(),
                self.nu
            )));
        }
        // SAFETY: `ctrl` holds `mj_stateSize(CTRL)` = nu doubles.
        unsafe { (self.lib.set_state)(self.model, self.data, ctrl.as_ptr(), STATE_CTRL) };
        Ok(())
    }

    /// One physics step (`mj_step`).
    pub fn step(&mut self) {
        // SAFETY: valid model and data, owned by `self`.
        unsafe { (self.lib.step)(self.model, self.data) };
    }

    /// Recomputes the derived quantities (`mj_forward`).
    pub fn forward(&mut self) {
        // SAFETY: valid model and data, owned by `self`.
        unsafe { (self.lib.forward)(self.model, self.data) };
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        // SAFETY: both were made by this library for this `Sim` alone and
        // are freed once, data first.
        unsafe {
            (self.lib.delete_data)(self.data);
            (self.lib.delete_model)(self.model);
        }
    }
}

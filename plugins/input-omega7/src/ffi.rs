//! The Force Dimension SDK's C API, loaded at run time. All of the crate's
//! `unsafe` is here, behind [`Dhd`]'s safe methods.
#![expect(
    unsafe_code,
    reason = "loads libdhd with libloading and calls its C functions"
)]

use std::os::raw::{c_char, c_double, c_int, c_uchar, c_uint};
use std::path::{Path, PathBuf};

type Open = unsafe extern "C" fn() -> c_int;
type OpenId = unsafe extern "C" fn(c_char) -> c_int;
type Close = unsafe extern "C" fn(c_char) -> c_int;
type EnableForce = unsafe extern "C" fn(c_uchar, c_char) -> c_int;
type GetPosition =
    unsafe extern "C" fn(*mut c_double, *mut c_double, *mut c_double, c_char) -> c_int;
type GetGripper = unsafe extern "C" fn(*mut c_double, c_char) -> c_int;
type GetButtons = unsafe extern "C" fn(c_char) -> c_uint;
type SetForce = unsafe extern "C" fn(
    c_double,
    c_double,
    c_double,
    c_double,
    c_double,
    c_double,
    c_double,
    c_char,
) -> c_int;
type ErrorGetLast = unsafe extern "C" fn() -> c_int;

/// The environment variable naming the SDK library.
pub const ENV: &str = "TROCAR_DHD";

/// The SDK, with every symbol the plugin needs resolved.
pub struct Dhd {
    open: Open,
    open_id: OpenId,
    close: Close,
    enable_force: EnableForce,
    get_position: GetPosition,
    get_gripper: GetGripper,
    get_buttons: GetButtons,
    set_force: SetForce,
    error_get_last: ErrorGetLast,
    /// Where it was loaded from.
    pub path: PathBuf,
    // Keeps the code behind the function pointers mapped; dropped last.
    _lib: libloading::Library,
}

impl std::fmt::Debug for Dhd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dhd")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Dhd {
    /// Loads the SDK: `configured`, then `$TROCAR_DHD`, then `libdhd.so.3`,
    /// then `libdhd.so` (the last two through the system's search path),
    /// then `fallback` (a test double, say).
    ///
    /// # Errors
    /// "SDK not found" with every place tried and why, or the first symbol
    /// that is missing.
    pub fn load(configured: Option<&Path>, fallback: Option<&Path>) -> Result<Self, String> {
        let mut tried = Vec::new();
        let mut candidates: Vec<PathBuf> = Vec::new();
        candidates.extend(configured.map(Path::to_path_buf));
        candidates.extend(std::env::var_os(ENV).map(PathBuf::from));
        candidates.push("libdhd.so.3".into());
        candidates.push("libdhd.so".into());
        candidates.extend(fallback.map(Path::to_path_buf));
        for c in candidates {
            // SAFETY: loading runs the library's initialisers; libdhd's (or
            // the double's) have no preconditions. We only load a library
            // the operator named or the SDK's own soname.
            match unsafe { libloading::Library::new(&c) } {
                Ok(lib) => return Self::resolve(lib, c),
                Err(e) => tried.push(format!("{}: {e}", c.display())),
            }
        }
        Err(format!(
            "Force Dimension SDK not found (tried {}); install the SDK, or set `sdk_path` in the instance's configuration or ${ENV}",
            tried.join("; ")
        ))
    }

    fn resolve(lib: libloading::Library, path: PathBuf) -> Result<Self, String> {
        macro_rules! sym {
            ($name:literal, $t:ty) => {{
                // SAFETY: the type is the SDK's documented C signature of
                // this symbol (dhdc.h); the pointer is used only while
                // `_lib` keeps the library loaded.
                let s: Result<libloading::Symbol<'_, $t>, _> = unsafe { lib.get($name) };
                *s.map_err(|e| {
                    format!(
                        "{}: symbol {} missing ({e}): not a Force Dimension SDK?",
                        path.display(),
                        String::from_utf8_lossy(&$name[..$name.len() - 1])
                    )
                })?
            }};
        }
        Ok(Self {
            open: sym!(b"dhdOpen\0", Open),
            open_id: sym!(b"dhdOpenID\0", OpenId),
            close: sym!(b"dhdClose\0", Close),
            enable_force: sym!(b"dhdEnableForce\0", EnableForce),
            get_position: sym!(b"dhdGetPosition\0", GetPosition),
            get_gripper: sym!(b"dhdGetGripperAngleRad\0", GetGripper),
            get_buttons: sym!(b"dhdGetButtonMask\0", GetButtons),
            set_force: sym!(b"dhdSetForceAndTorqueAndGripperForce\0", SetForce),
            error_get_last: sym!(b"dhdErrorGetLast\0", ErrorGetLast),
            path,
            _lib: lib,
        })
    }

    /// Opens the first device, or device `id`; the device ID.
    ///
    /// # Errors
    /// "no device", with the SDK's error code.
    pub fn open(&self, id: Option<i8>) -> Result<c_char, String> {
        // SAFETY: both take no pointers; the SDK is loaded.
        let r = unsafe {
            match id {
                None => (self.open)(),
                Some(i) => (self.open_id)(c_char::from_ne_bytes(i.to_ne_bytes())),
            }
        };
        if r < 0 {
            return Err(format!(
                "no device: dhdOpen returned {r} (SDK error {}); is the Omega 7 connected and powered?",
                self.last_error()
            ));
        }
        let id = i8::try_from(r).map_err(|_| format!("dhdOpen returned device ID {r}"))?;
        Ok(c_char::from_ne_bytes(id.to_ne_bytes()))
    }

    /// The SDK's last error code.
    #[must_use]
    pub fn last_error(&self) -> i32 {
        // SAFETY: no arguments.
        unsafe { (self.error_get_last)() }
    }

    /// Enables or disables force output; the return code.
    pub fn enable_force(&self, on: bool, id: c_char) -> i32 {
        // SAFETY: plain values.
        unsafe { (self.enable_force)(c_uchar::from(on), id) }
    }

    /// Position (m), gripper angle (rad), button mask; `Err(code)` when a
    /// call returns a negative code.
    ///
    /// # Errors
    /// The negative return code.
    pub fn read(&self, id: c_char) -> Result<([f64; 3], f64, u32), i32> {
        let (mut x, mut y, mut z, mut g) = (0.0, 0.0, 0.0, 0.0);
        // SAFETY: four valid, distinct, writable doubles on our stack.
        let r = unsafe { (self.get_position)(&raw mut x, &raw mut y, &raw mut z, id) };
        if r < 0 {
            return Err(r);
        }
        // SAFETY: a valid writable double.
        let r = unsafe { (self.get_gripper)(&raw mut g, id) };
        if r < 0 {
            return Err(r);
        }
        // SAFETY: plain value.
        let b = unsafe { (self.get_buttons)(id) };
        Ok(([x, y, z], g, b))
    }

    /// Sends a translational force (N), zero torque and gripper force; the
    /// return code.
    pub fn set_force(&self, f: [f64; 3], id: c_char) -> i32 {
        // SAFETY: plain values.
        unsafe { (self.set_force)(f[0], f[1], f[2], 0.0, 0.0, 0.0, 0.0, id) }
    }

    /// Closes the device; the return code.
    pub fn close(&self, id: c_char) -> i32 {
        // SAFETY: plain value.
        unsafe { (self.close)(id) }
    }
}

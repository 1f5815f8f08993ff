//! Reading a plugin's descriptor, for hosts and test harnesses: the ABI
//! version first, then names, ports and (ABI 1.2) the declared
//! configuration, every pointer checked for null and every string for
//! UTF-8.

use std::ffi::{CStr, c_char};

use crate::Error;
use crate::declared::{ConfigKey, ConfigType};
use crate::raw::{self, PluginDescriptor};

/// A port as a plugin declares it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortInfo {
    /// Its name.
    pub name: String,
    /// True for an input.
    pub input: bool,
    /// Message type id, or [`raw::MSG_ANY`].
    pub msg_type: u8,
    /// An input declared [`raw::PORT_FEEDBACK`]: it reads the previous
    /// cycle's message (ABI 1.1).
    pub feedback: bool,
}

/// What a descriptor says.
#[derive(Debug, Clone)]
pub struct Description {
    /// The plugin's name.
    pub name: String,
    /// Its version.
    pub version: String,
    /// Its kind byte (`raw::KIND_*`).
    pub kind: u8,
    /// ABI `major.minor` it was built with.
    pub abi: (u16, u16),
    /// Its ports, in order.
    pub ports: Vec<PortInfo>,
    /// Its declared configuration keys (ABI 1.2), or `None` when it
    /// declares none and takes any key.
    pub config: Option<Vec<ConfigKey>>,
}

/// Reads a C string of the plugin's image.
///
/// # Safety
/// `p` must be null or point to a NUL-terminated string that outlives the call.
unsafe fn c_str(p: *const c_char, what: &str) -> Result<String, Error> {
    if p.is_null() {
        return Err(Error::Malformed(format!("{what} is null")));
    }
    // SAFETY: non-null and, per the ABI, NUL-terminated static data.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(str::to_string)
        .map_err(|_| Error::Malformed(format!("{what} is not UTF-8")))
}

/// A C string that may be null (null → empty).
///
/// # Safety
/// As [`c_str`].
unsafe fn c_str_or_empty(p: *const c_char, what: &str) -> Result<String, Error> {
    if p.is_null() {
        Ok(String::new())
    } else {
        // SAFETY: as promised by the caller.
        unsafe { c_str(p, what) }
    }
}

/// Reads the descriptor at `ptr`: its two version fields alone first (a
/// descriptor of another major version may have any layout after them),
/// then its size, then the rest. Returns what it says and a copy of it
/// whose 1.2 fields are zero when the plugin predates them.
///
/// # Errors
/// [`Error::AbiMismatch`] for another major version (nothing else is
/// read), [`Error::Malformed`] for a descriptor that is too small, null
/// where it may not be, or not UTF-8.
///
/// # Safety
/// `ptr` must be null or point to a plugin's exported descriptor, whose
/// strings and tables stay valid for as long as the returned copy is used
/// (the library stays loaded).
pub unsafe fn describe(
    ptr: *const PluginDescriptor,
) -> Result<(Description, PluginDescriptor), Error> {
    if ptr.is_null() {
        return Err(Error::Malformed("the descriptor is null".into()));
    }
    // SAFETY: every version of the ABI starts with two u16s; `ptr` points
    // to the exported static, which is at least that large.
    let (major, minor) = unsafe {
        let p = ptr.cast::<u16>();
        (p.read_unaligned(), p.add(1).read_unaligned())
    };
    if major != raw::ABI_MAJOR {
        return Err(Error::AbiMismatch { major, minor });
    }
    // SAFETY: same major version: the first fields have this layout.
    let size = unsafe { (*ptr).descriptor_size } as usize;
    if size < raw::DESCRIPTOR_SIZE_1_1 {
        return Err(Error::Malformed(format!(
            "descriptor_size {size} is smaller than {} bytes",
            raw::DESCRIPTOR_SIZE_1_1
        )));
    }
    let full = std::mem::size_of::<PluginDescriptor>();
    let mut copy = std::mem::MaybeUninit::<PluginDescriptor>::zeroed();
    // SAFETY: the plugin's static is at least `size` bytes; we copy at most
    // `full` of them into our zeroed copy. The function pointers lie in the
    // first DESCRIPTOR_SIZE_1_1 bytes, which are always copied; the 1.2
    // fields are a pointer and integers, for which zero is valid.
    let d = unsafe {
        std::ptr::copy_nonoverlapping(
            ptr.cast::<u8>(),
            copy.as_mut_ptr().cast::<u8>(),
            size.min(full),
        );
        copy.assume_init()
    };
    let mut d = d;
    if minor < 2 || size < full {
        d.config = std::ptr::null();
        d.config_count = 0;
        d.config_flags = 0;
    }
    // SAFETY: strings of the descriptor are NUL-terminated statics.
    let name = unsafe { c_str(d.name, "name")? };
    // SAFETY: as above.
    let version = unsafe { c_str(d.version, "version")? };
    if d.port_count > 0 && d.ports.is_null() {
        return Err(Error::Malformed("ports is null".into()));
    }
    let mut ports = Vec::with_capacity(d.port_count as usize);
    for i in 0..d.port_count as usize {
        // SAFETY: the ABI promises `port_count` PortDesc at `ports`.
        let p = unsafe { *d.ports.add(i) };
        // SAFETY: port names are NUL-terminated statics.
        let pname = unsafe { c_str(p.name, "port name")? };
        if p.direction > raw::PORT_OUTPUT {
            return Err(Error::Malformed(format!(
                "port {pname} has direction {}",
                p.direction
            )));
        }
        ports.push(PortInfo {
            name: pname,
            input: p.direction == raw::PORT_INPUT,
            msg_type: p.msg_type,
            // Flags are read from plugins of ABI 1.1 on; the byte was
            // reserved (zero) before.
            feedback: minor >= 1
                && p.direction == raw::PORT_INPUT
                && p.reserved[0] & raw::PORT_FEEDBACK != 0,
        });
    }
    // SAFETY: the 1.2 fields are zero unless the plugin has them.
    let config = unsafe { read_config(&d)? };
    Ok((
        Description {
            name,
            version,
            kind: d.kind,
            abi: (major, minor),
            ports,
            config,
        },
        d,
    ))
}

/// The declared keys of a 1.2 descriptor (`None` when it declares none).
///
/// # Safety
/// `d.config` must be null or point to `d.config_count` key descriptions
/// whose strings are NUL-terminated statics.
unsafe fn read_config(d: &PluginDescriptor) -> Result<Option<Vec<ConfigKey>>, Error> {
    if d.config_flags & raw::CONFIG_DECLARED == 0 {
        return Ok(None);
    }
    if d.config_count > 0 && d.config.is_null() {
        return Err(Error::Malformed("config is null".into()));
    }
    let mut keys: Vec<ConfigKey> = Vec::with_capacity(d.config_count as usize);
    for i in 0..d.config_count as usize {
        // SAFETY: the ABI promises `config_count` ConfigKeyDesc at `config`.
        let k = unsafe { *d.config.add(i) };
        // SAFETY: NUL-terminated statics (or null where allowed).
        let (name, default, unit, doc) = unsafe {
            (
                c_str(k.name, "config key name")?,
                if k.default_value.is_null() {
                    None
                } else {
                    Some(c_str(k.default_value, "config default")?)
                },
                c_str_or_empty(k.unit, "config unit")?,
                c_str_or_empty(k.doc, "config doc")?,
            )
        };
        let value_type = ConfigType::from_raw(k.value_type).ok_or_else(|| {
            Error::Malformed(format!(
                "config key `{name}` has value type {}, not a CONFIG_* type",
                k.value_type
            ))
        })?;
        if name.is_empty() || name == "run" || name == "robot" {
            return Err(Error::Malformed(format!(
                "config key `{name}`: the name is empty or one the host gives (run, robot)"
            )));
        }
        if keys.iter().any(|o| o.name == name) {
            return Err(Error::Malformed(format!(
                "config key `{name}` is declared twice"
            )));
        }
        let key = ConfigKey {
            name,
            value_type,
            required: k.flags & raw::CONFIG_REQUIRED != 0,
            default,
            unit,
            doc,
        };
        key.check_default().map_err(Error::Malformed)?;
        keys.push(key);
    }
    Ok(Some(keys))
}

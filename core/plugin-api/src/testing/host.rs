//! The harness's side of the ABI: what the plugin's callbacks see (its
//! ports, the clock, what it logged and what was refused), and the
//! `extern "C"` callbacks themselves.

use std::ffi::c_void;

use crate::raw::{self, HostApi};

/// One line a plugin logged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine {
    /// The time of the step (ns).
    pub time_ns: u64,
    /// `raw::LOG_*`.
    pub level: u8,
    /// The text.
    pub text: String,
}

/// A write the harness refused, as the host would.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The time of the step (ns).
    pub time_ns: u64,
    /// The port number written.
    pub port: u32,
    /// Why.
    pub reason: String,
}

/// The host side: what the callbacks see. Boxed for a stable address.
#[derive(Debug, Default)]
pub(super) struct Host {
    pub(super) ports: Vec<crate::describe::PortInfo>,
    /// Per input port: the latest bytes and whether they are new.
    pub(super) inputs: Vec<Option<(Vec<u8>, bool)>>,
    /// Per output port: the bytes written in the last step.
    pub(super) outputs: Vec<Option<Vec<u8>>>,
    pub(super) now_ns: u64,
    pub(super) log: Vec<LogLine>,
    pub(super) refusals: Vec<Refusal>,
}

pub(super) fn host_api(host: &mut Host) -> HostApi {
    HostApi {
        ctx: std::ptr::from_mut(host).cast(),
        read: cb_read,
        write: cb_write,
        log: cb_log,
        now_ns: cb_now,
    }
}

// The callbacks catch panics: none may unwind into the plugin.

unsafe extern "C" fn cb_read(
    ctx: *mut c_void,
    port: u32,
    data: *mut *const u8,
    len: *mut usize,
) -> i32 {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: ctx is the harness's Host, alive and not otherwise
        // borrowed during the plugin's call.
        let host = unsafe { &*ctx.cast::<Host>() };
        let i = port as usize;
        if !host.ports.get(i).is_some_and(|p| p.input) {
            return raw::ERR_BAD_PORT;
        }
        let Some((bytes, new)) = &host.inputs[i] else {
            return raw::READ_NONE;
        };
        if !data.is_null() && !len.is_null() {
            // SAFETY: out-pointers the plugin gave for this call; the
            // bytes live until the step returns.
            unsafe {
                *data = bytes.as_ptr();
                *len = bytes.len();
            }
        }
        if *new { raw::READ_NEW } else { raw::READ_SAME }
    }))
    .unwrap_or(raw::ERR_BAD_PORT)
}

unsafe extern "C" fn cb_write(ctx: *mut c_void, port: u32, data: *const u8, len: usize) -> i32 {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // SAFETY: as in cb_read, mutably: the plugin holds no other borrow.
        let host = unsafe { &mut *ctx.cast::<Host>() };
        let bytes = if len == 0 || data.is_null() {
            Vec::new()
        } else {
            // SAFETY: the plugin promises `data` is valid for `len` bytes.
            unsafe { std::slice::from_raw_parts(data, len) }.to_vec()
        };
        let now = host.now_ns;
        let i = port as usize;
        let refuse = |host: &mut Host, code: i32, reason: String| {
            host.refusals.push(Refusal {
                time_ns: now,
                port,
                reason,
            });
            code
        };
        let Some(p) = host.ports.get(i).filter(|p| !p.input).cloned() else {
            return refuse(host, raw::ERR_BAD_PORT, format!("no output port {port}"));
        };
        match crate::msg::validate(&bytes) {
            Ok(t) if p.msg_type == raw::MSG_ANY || t == p.msg_type => {
                host.outputs[i] = Some(bytes);
                0
            }
            Ok(t) => refuse(
                host,
                raw::ERR_BAD_MESSAGE,
                format!(
                    "output `{}` takes {}, not {}",
                    p.name,
                    crate::msg::type_name(p.msg_type),
                    crate::msg::type_name(t)
                ),
            ),
            Err(e) => refuse(
                host,
                raw::ERR_BAD_MESSAGE,
                format!("output `{}`: not a valid message: {e}", p.name),
            ),
        }
    }))
    .unwrap_or(raw::ERR_BAD_MESSAGE)
}

unsafe extern "C" fn cb_log(ctx: *mut c_void, level: u8, msg: *const u8, len: usize) {
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        if msg.is_null() {
            return;
        }
        // SAFETY: as in cb_write.
        let host = unsafe { &mut *ctx.cast::<Host>() };
        // SAFETY: the plugin promises `msg` is valid for `len` bytes.
        let text = String::from_utf8_lossy(unsafe { std::slice::from_raw_parts(msg, len) });
        host.log.push(LogLine {
            time_ns: host.now_ns,
            level,
            text: text.into_owned(),
        });
    }));
}

unsafe extern "C" fn cb_now(ctx: *mut c_void) -> u64 {
    // SAFETY: as in cb_read; reading a u64 cannot panic.
    unsafe { (*ctx.cast::<Host>()).now_ns }
}

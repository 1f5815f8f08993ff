//! The `extern "C"` shims that turn a safe [`Plugin`] into the raw ABI.
//! Every entry catches panics: a panic becomes a fault of the instance (or a
//! failed create), never an unwind across the boundary.

use core::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::raw::{self, HostApi};
use crate::{Context, Plugin};

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic with a non-string payload".to_string()
    }
}

/// Writes `msg` NUL-terminated into `err[..cap]`, truncated at a char
/// boundary.
///
/// # Safety
/// `err` must be null or valid for `cap` bytes of writes.
unsafe fn write_error(err: *mut u8, cap: usize, msg: &str) {
    if err.is_null() || cap == 0 {
        return;
    }
    let mut n = msg.len().min(cap - 1);
    while !msg.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: the caller guarantees `err` is valid for `cap` bytes; we write
    // n + 1 ≤ cap bytes, and `msg` does not overlap the host's buffer.
    unsafe {
        core::ptr::copy_nonoverlapping(msg.as_ptr(), err, n);
        *err.add(n) = 0;
    }
}

/// The ABI's `create` for plugin type `P`.
///
/// # Safety
/// Called by the host with a valid `host` (or null), `config` valid for
/// `config_len` bytes, and `err` valid for `err_cap` bytes (or null).
pub unsafe extern "C" fn create<P: Plugin>(
    host: *const HostApi,
    config: *const u8,
    config_len: usize,
    err: *mut u8,
    err_cap: usize,
) -> *mut c_void {
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the host passes a HostApi that lives for this call.
        let host =
            unsafe { host.as_ref() }.ok_or_else(|| "the host passed no callbacks".to_string())?;
        let bytes = if config.is_null() || config_len == 0 {
            &[][..]
        } else {
            // SAFETY: the host guarantees `config` is valid for `config_len` bytes.
            unsafe { core::slice::from_raw_parts(config, config_len) }
        };
        let text =
            std::str::from_utf8(bytes).map_err(|_| "the configuration is not UTF-8".to_string())?;
        let mut ctx = Context::new(host);
        P::create(&mut ctx, text)
    }));
    let message = match result {
        Ok(Ok(instance)) => return Box::into_raw(Box::new(instance)).cast::<c_void>(),
        Ok(Err(reason)) => reason,
        Err(panic) => format!("panicked in create: {}", panic_text(panic.as_ref())),
    };
    // SAFETY: as promised by the host for `err`/`err_cap`.
    unsafe { write_error(err, err_cap, &message) };
    core::ptr::null_mut()
}

/// The ABI's `step` for plugin type `P`.
///
/// # Safety
/// `instance` must come from [`create::<P>`] and not be destroyed; `host`
/// must be valid for the call.
pub unsafe extern "C" fn step<P: Plugin>(instance: *mut c_void, host: *const HostApi) -> i32 {
    if instance.is_null() || host.is_null() {
        return raw::STEP_FAULT;
    }
    // SAFETY: non-null, created by `create::<P>` as a Box<P>, and the host
    // calls step on one thread at a time per instance.
    let plugin = unsafe { &mut *instance.cast::<P>() };
    // SAFETY: non-null and valid for this call.
    let host = unsafe { &*host };
    let result = catch_unwind(AssertUnwindSafe(|| {
        let mut ctx = Context::new(host);
        let r = plugin.step(&mut ctx);
        (r, ctx)
    }));
    match result {
        Ok((Ok(()), _)) => raw::STEP_OK,
        Ok((Err(reason), ctx)) => {
            ctx.log(raw::LOG_FAULT, &reason);
            raw::STEP_FAULT
        }
        Err(panic) => {
            Context::new(host).log(
                raw::LOG_FAULT,
                &format!("panicked in step: {}", panic_text(panic.as_ref())),
            );
            raw::STEP_PANIC
        }
    }
}

/// The ABI's `destroy` for plugin type `P`.
///
/// # Safety
/// `instance` must come from [`create::<P>`] and be destroyed only once.
pub unsafe extern "C" fn destroy<P: Plugin>(instance: *mut c_void) {
    if instance.is_null() {
        return;
    }
    // A panicking Drop must not unwind into the host either.
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: created by Box::into_raw in `create::<P>`, destroyed once.
        drop(unsafe { Box::from_raw(instance.cast::<P>()) });
    }));
}

/// The host side of [`Context::read`]: the bytes of the latest message.
pub(crate) fn host_read(host: &HostApi, port: u32) -> (i32, &[u8]) {
    let mut data: *const u8 = core::ptr::null();
    let mut len: usize = 0;
    // SAFETY: the callbacks are the host's, valid for the current call; the
    // out-pointers are valid locals.
    let code = unsafe { (host.read)(host.ctx, port, &mut data, &mut len) };
    if code < raw::READ_SAME || data.is_null() {
        return (code, &[]);
    }
    // SAFETY: the host promises `data` is valid for `len` bytes until the
    // current call returns; the returned slice borrows `host`, which lives
    // no longer than that call.
    (code, unsafe { core::slice::from_raw_parts(data, len) })
}

/// The host side of [`Context::write`].
pub(crate) fn host_write(host: &HostApi, port: u32, bytes: &[u8]) -> i32 {
    // SAFETY: host callback, valid for this call; `bytes` is valid for its length.
    unsafe { (host.write)(host.ctx, port, bytes.as_ptr(), bytes.len()) }
}

/// The host side of [`Context::log`].
pub(crate) fn host_log(host: &HostApi, level: u8, msg: &str) {
    // SAFETY: host callback, valid for this call; `msg` is valid UTF-8.
    unsafe { (host.log)(host.ctx, level, msg.as_ptr(), msg.len()) }
}

/// The host side of [`Context::now_ns`].
pub(crate) fn host_now(host: &HostApi) -> u64 {
    // SAFETY: host callback, valid for this call.
    unsafe { (host.now_ns)(host.ctx) }
}

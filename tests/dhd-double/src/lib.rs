//! A test double of the Force Dimension SDK (`libdhd.so`): the symbols
//! `input-omega7` uses, with the SDK's C signatures, playing a scripted
//! hand and recording the forces it is sent.
//!
//! It has two devices, IDs 0 and 1 (`dhdOpen` opens 0). At
//! `dhdOpen`/`dhdOpenID(id)` it reads the file named by
//! `TROCAR_DHD_SCRIPT_<id>`, else `TROCAR_DHD_SCRIPT`:
//! one line per `dhdGetPosition` call, `x y z gripper buttons [fault]` (m,
//! rad, button mask), `#` comments; the last line repeats. `fault` is `err`
//! (that call returns −1), `nan` (the position is NaN), `stuck` (the
//! previous position again) or `lost` (this and every later call return
//! −1: the device is gone). With `TROCAR_DHD_SCRIPT` unset it plays a
//! built-in demo (clutch held, the hand draws a slow 1 cm circle and moves
//! 1 cm forward; device 1 mirrored left–right) and says so on stderr; a script that cannot be read or
//! parsed is "no device" (`dhdOpen` returns −1). Every force call appends
//! `call fx fy fz gripper_force enabled` to the file named by
//! `TROCAR_DHD_FORCES` (device 0) or `TROCAR_DHD_FORCES_<id>`, if set;
//! `call` is the number of position reads so far.
#![expect(
    unsafe_code,
    reason = "exports C symbols and writes through the caller's pointers"
)]

use std::io::Write;
use std::os::raw::{c_char, c_double, c_int, c_uchar, c_uint};
use std::sync::Mutex;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    None,
    Err,
    Nan,
    Stuck,
    Lost,
}

#[derive(Debug, Clone, Copy)]
struct Line {
    p: [f64; 3],
    grip: f64,
    buttons: u32,
    fault: Fault,
}

struct State {
    lines: Vec<Line>,
    reads: usize,
    current: Line,
    last_p: [f64; 3],
    lost: bool,
    enabled: bool,
    error: c_int,
    forces: Option<std::fs::File>,
}

/// How many devices the double has.
const DEVICES: usize = 2;

static STATE: Mutex<[Option<State>; DEVICES]> = Mutex::new([None, None]);

const ERROR_COM: c_int = 4;
const ERROR_NO_DEVICE: c_int = 13;

fn parse(text: &str) -> Option<Vec<Line>> {
    let mut out = Vec::new();
    for l in text.lines() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        let n = |i: usize| f.get(i)?.parse::<f64>().ok();
        out.push(Line {
            p: [n(0)?, n(1)?, n(2)?],
            grip: n(3)?,
            buttons: f.get(4)?.parse().ok()?,
            fault: match f.get(5).copied() {
                None => Fault::None,
                Some("err") => Fault::Err,
                Some("nan") => Fault::Nan,
                Some("stuck") => Fault::Stuck,
                Some("lost") => Fault::Lost,
                Some(_) => return None,
            },
        });
    }
    (!out.is_empty()).then_some(out)
}

/// 10 s at 100 reads per second: still for 1 s, then a 1 cm circle in
/// the y–z plane while moving 1 cm forward (−x), gripper opening slowly.
fn demo(mirror: bool) -> Vec<Line> {
    let side = if mirror { -1.0 } else { 1.0 };
    (0..1000)
        .map(|k| {
            let t = (f64::from(k) / 100.0 - 1.0).max(0.0);
            let w = std::f64::consts::TAU * t / 9.0;
            Line {
                p: [
                    -0.01 * t / 9.0,
                    side * 0.01 * w.sin(),
                    0.01 * (1.0 - w.cos()),
                ],
                grip: 0.2 * t / 9.0,
                buttons: 1,
                fault: Fault::None,
            }
        })
        .collect()
}

fn with<T>(id: c_char, f: impl FnOnce(&mut State) -> T) -> Option<T> {
    let mut g = STATE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let i = usize::try_from(id).ok()?;
    g.get_mut(i)?.as_mut().map(f)
}

fn env_for(name: &str, id: usize) -> Option<std::ffi::OsString> {
    std::env::var_os(format!("{name}_{id}")).or_else(|| {
        if name == "TROCAR_DHD_FORCES" && id > 0 {
            None
        } else {
            std::env::var_os(name)
        }
    })
}

/// Opens device 0; its ID, or −1.
#[unsafe(no_mangle)]
pub extern "C" fn dhdOpen() -> c_int {
    dhdOpenID(0)
}

/// Opens device `id` (0 or 1); `id`, or −1.
#[unsafe(no_mangle)]
pub extern "C" fn dhdOpenID(id: c_char) -> c_int {
    let Some(i) = usize::try_from(id).ok().filter(|i| *i < DEVICES) else {
        return -1;
    };
    let lines = match env_for("TROCAR_DHD_SCRIPT", i) {
        Some(p) => std::fs::read_to_string(p).ok().and_then(|t| parse(&t)),
        None => {
            eprintln!(
                "libdhd test double: no TROCAR_DHD_SCRIPT, device {i} plays the built-in hand demo"
            );
            Some(demo(i % 2 == 1))
        }
    };
    let Some(lines) = lines else {
        return -1;
    };
    let forces = env_for("TROCAR_DHD_FORCES", i).and_then(|p| {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(p)
            .ok()
    });
    let first = lines[0];
    STATE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)[i] = Some(State {
        lines,
        reads: 0,
        current: first,
        last_p: first.p,
        lost: false,
        enabled: false,
        error: 0,
        forces,
    });
    c_int::from(id)
}

/// Closes the device.
#[unsafe(no_mangle)]
pub extern "C" fn dhdClose(id: c_char) -> c_int {
    with(id, |s| s.enabled = false).map_or(-1, |()| 0)
}

/// Enables or disables forces.
#[unsafe(no_mangle)]
pub extern "C" fn dhdEnableForce(val: c_uchar, id: c_char) -> c_int {
    with(id, |s| {
        if s.lost {
            s.error = ERROR_NO_DEVICE;
            return -1;
        }
        s.enabled = val != 0;
        0
    })
    .unwrap_or(-1)
}

/// The next scripted hand position.
///
/// # Safety
/// The pointers are valid for writes of one `double` each.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dhdGetPosition(
    px: *mut c_double,
    py: *mut c_double,
    pz: *mut c_double,
    id: c_char,
) -> c_int {
    let r = with(id, |s| {
        let line = s.lines[s.reads.min(s.lines.len() - 1)];
        s.reads += 1;
        if line.fault == Fault::Lost {
            s.lost = true;
        }
        if s.lost || line.fault == Fault::Err {
            s.error = if s.lost { ERROR_NO_DEVICE } else { ERROR_COM };
            return None;
        }
        let p = match line.fault {
            Fault::Nan => [f64::NAN; 3],
            Fault::Stuck => s.last_p,
            _ => line.p,
        };
        s.current = line;
        s.last_p = p;
        Some(p)
    })
    .flatten();
    match r {
        Some(p) => {
            // SAFETY: the caller passes three valid `double` pointers (the
            // SDK's contract, documented above).
            unsafe {
                *px = p[0];
                *py = p[1];
                *pz = p[2];
            }
            0
        }
        None => -1,
    }
}

/// The gripper opening of the current sample.
///
/// # Safety
/// `a` is valid for a write of one `double`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn dhdGetGripperAngleRad(a: *mut c_double, id: c_char) -> c_int {
    match with(id, |s| (!s.lost).then_some(s.current.grip)).flatten() {
        Some(g) => {
            // SAFETY: the caller passes a valid `double` pointer.
            unsafe { *a = g };
            0
        }
        None => -1,
    }
}

/// The button mask of the current sample.
#[unsafe(no_mangle)]
pub extern "C" fn dhdGetButtonMask(id: c_char) -> c_uint {
    with(id, |s| if s.lost { 0 } else { s.current.buttons }).unwrap_or(0)
}

/// Records a force (torques are ignored: the Omega 7 has none).
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub extern "C" fn dhdSetForceAndTorqueAndGripperForce(
    fx: c_double,
    fy: c_double,
    fz: c_double,
    _tx: c_double,
    _ty: c_double,
    _tz: c_double,
    fg: c_double,
    id: c_char,
) -> c_int {
    with(id, |s| {
        let reads = s.reads;
        let enabled = s.enabled;
        if let Some(f) = &mut s.forces {
            let _ = writeln!(
                f,
                "{reads} {fx:e} {fy:e} {fz:e} {fg:e} {}",
                u8::from(enabled)
            );
        }
        if s.lost {
            s.error = ERROR_NO_DEVICE;
            -1
        } else {
            0
        }
    })
    .unwrap_or(-1)
}

/// The last error code.
#[unsafe(no_mangle)]
pub extern "C" fn dhdErrorGetLast() -> c_int {
    // The SDK's last error is per thread, not per device: the double
    // reports the first device's that has one.
    let g = STATE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let open: Vec<&State> = g.iter().flatten().collect();
    if open.is_empty() {
        return ERROR_NO_DEVICE;
    }
    open.iter().map(|s| s.error).find(|e| *e != 0).unwrap_or(0)
}

//! `input-joystick`: camera commands from a Linux joystick through the
//! kernel's joystick API (`/dev/input/js*`, see [`js`]).
//!
//! **Rate mapping.** Each of the four camera commands follows one stick
//! axis: the deflection `d ∈ [−1, 1]` (raw value / 32767) past a deadband
//! `δ` becomes a rate `ṡ = scale · sign(d)·(|d| − δ)/(1 − δ)` (continuous at
//! the deadband's edge, full scale at full deflection), low-pass filtered
//! with time constant `tau`, and integrated into `u` while the engage
//! button is held. `u = 0` at start; releasing the engage button stops `u`
//! where it is (the clutch: no jump, the robot holds); pressing it again
//! continues from there. `u_α`, `u_β`, `u_γ` stay within ±`max_angle`,
//! `u_z` within [0, `max_depth`] (the same convention as `input-voice`).
//!
//! **Unplug.** When the device goes away (a read error, or the end of a
//! recording or a pipe) the command becomes neutral at once — the rates
//! drop to zero, `u` holds — and a `Fault` event is written. When the
//! device comes back the plugin stays disengaged until the engage button
//! is *pressed again* (a release then a press seen after the reconnect):
//! a button already held at reconnect (or at start-up, as the driver's INIT
//! events report it) does not count.
//!
//! **Sources.** `device = "/dev/input/js0"` reads the device (or a FIFO) on
//! a reader thread, so `step` never blocks; after an unplug it retries
//! opening every 0.5 s. `recording = "file"` (relative to the workspace)
//! replays a byte stream captured with `cat /dev/input/js0 > file`, each
//! event at its driver time relative to the first one; its end is an
//! unplug. Malformed records (an unknown type, a trailing partial record)
//! are counted and skipped, never fatal.
//!
//! **Configuration** (all optional): `axis_alpha` (default 1: left stick
//! vertical), `axis_beta` (0), `axis_gamma` (3), `axis_z` (4);
//! `engage_button` (0; a negative value means always engaged);
//! `angular_rate` (rad/s at full deflection, default 20°/s), `linear_rate`
//! (m/s, 0.02); `invert_alpha`, `invert_beta`, `invert_gamma`, `invert_z`
//! (false); `deadband` (fraction of full deflection, 0.1); `tau` (s, 0.05;
//! 0 = no filter); `max_angle` (rad, 60°); `max_depth` (m, 0.15).

pub mod js;

use std::io::Read;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CameraCommandMsg, Event, EventKind};
use trocar_plugin_api::{Context, Plugin, export_plugin};

use js::{JsEvent, JsKind};

/// The mapping from the stick to the camera commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mapping {
    /// Stick axis number for u_α, u_β, u_γ, u_z.
    pub axes: [u8; 4],
    /// Sign of each command's rate (+1 or −1).
    pub signs: [f64; 4],
    /// The engage button; `None` = always engaged.
    pub engage_button: Option<u8>,
    /// Rate of u_α, u_β, u_γ at full deflection, rad/s.
    pub angular_rate: f64,
    /// Rate of u_z at full deflection, m/s.
    pub linear_rate: f64,
    /// Deadband, as a fraction of full deflection, in [0, 1).
    pub deadband: f64,
    /// Low-pass time constant of the rates, s (0 = none).
    pub tau: f64,
    /// |u_α|, |u_β|, |u_γ| bound, rad.
    pub max_angle: f64,
    /// u_z bound, m.
    pub max_depth: f64,
}

impl Default for Mapping {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            axes: [1, 0, 3, 4],
            signs: [1.0; 4],
            engage_button: Some(0),
            angular_rate: 20.0 * deg,
            linear_rate: 0.02,
            deadband: 0.1,
            tau: 0.05,
            max_angle: 60.0 * deg,
            max_depth: 0.15,
        }
    }
}

/// The deadband-rescaled deflection of a raw axis value, in [−1, 1].
#[must_use]
pub fn shaped(raw: i16, deadband: f64) -> f64 {
    let d = (f64::from(raw) / 32767.0).clamp(-1.0, 1.0);
    if d.abs() <= deadband {
        0.0
    } else {
        d.signum() * (d.abs() - deadband) / (1.0 - deadband)
    }
}

/// What the device did, as seen by the command layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// An event.
    Event(JsEvent),
    /// The device went away.
    Unplugged,
    /// The device is back.
    Reconnected,
}

/// The command layer: axis state, engage, filter and integration.
#[derive(Debug, Clone)]
pub struct Joystick {
    m: Mapping,
    raw: [i16; 256],
    button_down: bool,
    /// Engage needs a fresh press (after start-up or a reconnect).
    needs_release: bool,
    plugged: bool,
    rate: [f64; 4],
    u: [f64; 4],
}

impl Joystick {
    /// A layer at `u = 0`, disengaged.
    #[must_use]
    pub fn new(m: Mapping) -> Self {
        Self {
            m,
            raw: [0; 256],
            button_down: false,
            needs_release: false,
            plugged: true,
            rate: [0.0; 4],
            u: [0.0; 4],
        }
    }

    /// The commands now.
    #[must_use]
    pub fn u(&self) -> [f64; 4] {
        self.u
    }

    /// Whether the stick moves the camera now.
    #[must_use]
    pub fn engaged(&self) -> bool {
        self.plugged
            && match self.m.engage_button {
                None => true,
                Some(_) => self.button_down && !self.needs_release,
            }
    }

    /// Takes one input; returns a message for the event log when the
    /// device went away or came back.
    pub fn feed(&mut self, input: Input) -> Option<(EventKind, String)> {
        match input {
            Input::Event(e) => {
                match e.kind {
                    JsKind::Axis => self.raw[usize::from(e.number)] = e.value,
                    JsKind::Button if Some(e.number) == self.m.engage_button => {
                        self.button_down = e.value != 0;
                        if !self.button_down {
                            self.needs_release = false;
                        } else if e.init {
                            // Held when the device opened: stuck, or held
                            // through a reconnect. Wait for a fresh press.
                            self.needs_release = true;
                        }
                    }
                    JsKind::Button => {}
                }
                None
            }
            Input::Unplugged => {
                let was = self.plugged;
                self.plugged = false;
                self.rate = [0.0; 4];
                self.raw = [0; 256];
                self.button_down = false;
                was.then(|| {
                    (
                        EventKind::Fault,
                        "joystick unplugged: command neutral, the camera holds".to_string(),
                    )
                })
            }
            Input::Reconnected => {
                self.plugged = true;
                self.needs_release = true;
                Some((
                    EventKind::Info,
                    "joystick back: press the engage button again to move".to_string(),
                ))
            }
        }
    }

    /// Advances by `dt` seconds and returns the commands.
    pub fn tick(&mut self, dt: f64) -> [f64; 4] {
        let engaged = self.engaged();
        let alpha = if self.m.tau > 0.0 {
            dt / (self.m.tau + dt)
        } else {
            1.0
        };
        for i in 0..4 {
            let target = if engaged {
                let full = if i == 3 {
                    self.m.linear_rate
                } else {
                    self.m.angular_rate
                };
                self.m.signs[i]
                    * full
                    * shaped(self.raw[usize::from(self.m.axes[i])], self.m.deadband)
            } else {
                // Disengaged or unplugged: neutral at once, no decay.
                0.0
            };
            self.rate[i] = if engaged {
                self.rate[i] + alpha * (target - self.rate[i])
            } else {
                0.0
            };
            let (lo, hi) = if i == 3 {
                (0.0, self.m.max_depth)
            } else {
                (-self.m.max_angle, self.m.max_angle)
            };
            self.u[i] = (self.u[i] + self.rate[i] * dt).clamp(lo, hi);
        }
        self.u
    }
}

/// Where events come from.
enum Source {
    /// A reader thread on a device or FIFO.
    Device(Receiver<Input>, Arc<AtomicBool>),
    /// A recording: events with their times (ns from the first), then an
    /// unplug at the end.
    Recording {
        events: Vec<JsEvent>,
        next: usize,
        ended: bool,
    },
}

/// Reads `path` until `stop` is set (checked between records and between
/// reopen attempts; a read blocked on a silent device ends at its next
/// event or at process exit).
fn reader(path: std::path::PathBuf, tx: &Sender<Input>, stop: &AtomicBool) {
    let mut first = true;
    while !stop.load(Ordering::Relaxed) {
        match std::fs::File::open(&path) {
            Ok(mut f) => {
                if !first && tx.send(Input::Reconnected).is_err() {
                    return;
                }
                first = false;
                let mut b = [0u8; js::EVENT_LEN];
                while !stop.load(Ordering::Relaxed) && f.read_exact(&mut b).is_ok() {
                    if let Some(e) = js::decode(&b)
                        && tx.send(Input::Event(e)).is_err()
                    {
                        return;
                    }
                }
                if tx.send(Input::Unplugged).is_err() {
                    return;
                }
            }
            Err(_) if first => {
                first = false;
                if tx.send(Input::Unplugged).is_err() {
                    return;
                }
            }
            Err(_) => {}
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    device: Option<String>,
    recording: Option<String>,
    axis_alpha: Option<u8>,
    axis_beta: Option<u8>,
    axis_gamma: Option<u8>,
    axis_z: Option<u8>,
    engage_button: Option<i32>,
    angular_rate: Option<f64>,
    linear_rate: Option<f64>,
    #[serde(default)]
    invert_alpha: bool,
    #[serde(default)]
    invert_beta: bool,
    #[serde(default)]
    invert_gamma: bool,
    #[serde(default)]
    invert_z: bool,
    deadband: Option<f64>,
    tau: Option<f64>,
    max_angle: Option<f64>,
    max_depth: Option<f64>,
}

fn mapping(c: &Config) -> Result<Mapping, String> {
    let d = Mapping::default();
    let sign = |inv: bool| if inv { -1.0 } else { 1.0 };
    let engage_button = match c.engage_button {
        None => d.engage_button,
        Some(b) if b < 0 => None,
        Some(b) => {
            Some(u8::try_from(b).map_err(|_| format!("engage_button = {b}: buttons are 0…255"))?)
        }
    };
    let m = Mapping {
        axes: [
            c.axis_alpha.unwrap_or(d.axes[0]),
            c.axis_beta.unwrap_or(d.axes[1]),
            c.axis_gamma.unwrap_or(d.axes[2]),
            c.axis_z.unwrap_or(d.axes[3]),
        ],
        signs: [
            sign(c.invert_alpha),
            sign(c.invert_beta),
            sign(c.invert_gamma),
            sign(c.invert_z),
        ],
        engage_button,
        angular_rate: c.angular_rate.unwrap_or(d.angular_rate),
        linear_rate: c.linear_rate.unwrap_or(d.linear_rate),
        deadband: c.deadband.unwrap_or(d.deadband),
        tau: c.tau.unwrap_or(d.tau),
        max_angle: c.max_angle.unwrap_or(d.max_angle),
        max_depth: c.max_depth.unwrap_or(d.max_depth),
    };
    for (k, v) in [
        ("angular_rate", m.angular_rate),
        ("linear_rate", m.linear_rate),
        ("max_angle", m.max_angle),
        ("max_depth", m.max_depth),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{k} = {v}: must be a positive number"));
        }
    }
    if !(0.0..1.0).contains(&m.deadband) {
        return Err(format!(
            "deadband = {}: must be in [0, 1) (a fraction of full deflection)",
            m.deadband
        ));
    }
    if !(m.tau.is_finite() && m.tau >= 0.0) {
        return Err(format!("tau = {}: must be ≥ 0 seconds", m.tau));
    }
    Ok(m)
}

/// The plugin.
pub struct JoystickPlugin {
    stick: Joystick,
    source: Source,
    period: f64,
    start_ns: Option<u64>,
}

impl std::fmt::Debug for JoystickPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JoystickPlugin")
            .field("stick", &self.stick)
            .finish_non_exhaustive()
    }
}

impl Plugin for JoystickPlugin {
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let m = mapping(&c)?;
        let source = match (&c.device, &c.recording) {
            (Some(_), Some(_)) => {
                return Err("give either `device` or `recording`, not both".into());
            }
            (None, None) => {
                return Err(
                    "no source: give `device = \"/dev/input/js0\"` or `recording = \"<file>\"`"
                        .into(),
                );
            }
            (Some(d), None) => {
                let path = std::path::PathBuf::from(d);
                let (tx, rx) = std::sync::mpsc::channel();
                let stop = Arc::new(AtomicBool::new(false));
                let flag = Arc::clone(&stop);
                std::thread::spawn(move || reader(path, &tx, &flag));
                Source::Device(rx, stop)
            }
            (None, Some(r)) => {
                let path = c.run.workspace_dir.join(r);
                let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                let (events, unknown, rest) = js::decode_stream(&bytes);
                if unknown > 0 || rest > 0 {
                    ctx.warn(&format!(
                        "{}: skipped {unknown} record(s) of unknown type and {rest} trailing byte(s)",
                        path.display()
                    ));
                }
                Source::Recording {
                    events,
                    next: 0,
                    ended: false,
                }
            }
        };
        Ok(Self {
            stick: Joystick::new(m),
            source,
            period: c.run.period(),
            start_ns: None,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        let start = *self.start_ns.get_or_insert(now);
        let mut inputs = Vec::new();
        match &mut self.source {
            Source::Device(rx, _) => inputs.extend(rx.try_iter()),
            Source::Recording {
                events,
                next,
                ended,
            } => {
                let t0 = events.first().map_or(0, |e| e.time_ms);
                let elapsed = now - start;
                while *next < events.len()
                    && u64::from(events[*next].time_ms.wrapping_sub(t0)) * 1_000_000 <= elapsed
                {
                    inputs.push(Input::Event(events[*next]));
                    *next += 1;
                }
                if *next == events.len() && !*ended {
                    *ended = true;
                    inputs.push(Input::Unplugged);
                }
            }
        }
        for i in inputs {
            if let Some((kind, text)) = self.stick.feed(i) {
                if kind == EventKind::Fault {
                    ctx.warn(&text);
                }
                ctx.write(
                    ports::events,
                    &Event {
                        time_ns: now,
                        kind,
                        source: "joystick".into(),
                        text,
                    },
                )?;
            }
        }
        let u = self.stick.tick(self.period);
        ctx.write(
            ports::camera_command,
            &CameraCommandMsg::from_u(now, u, u32::from(self.stick.engaged())),
        )
    }
}

impl Drop for JoystickPlugin {
    fn drop(&mut self) {
        if let Source::Device(_, stop) = &self.source {
            stop.store(true, Ordering::Relaxed);
        }
    }
}

export_plugin! {
    plugin: JoystickPlugin,
    name: "input-joystick",
    kind: Input,
    ports: [output camera_command: CameraCommandMsg, output events: Event],
    config: [
        device: string, "joystick device (e.g. /dev/input/js0)";
        recording: path, "a file of raw js_event bytes to play instead of a device";
        axis_alpha: int, "axis of u_α (default 1)";
        axis_beta: int, "axis of u_β (default 0)";
        axis_gamma: int, "axis of u_γ (default 3)";
        axis_z: int, "axis of u_z (default 4)";
        engage_button: int, "button that engages while held (default 0; -1 = always)";
        angular_rate: float, "angular rate at full deflection", unit "rad/s";
        linear_rate: float, "insertion rate at full deflection", unit "m/s";
        invert_alpha: bool = false, "invert the u_α axis";
        invert_beta: bool = false, "invert the u_β axis";
        invert_gamma: bool = false, "invert the u_γ axis";
        invert_z: bool = false, "invert the u_z axis";
        deadband: float, "deflection below which an axis reads zero (default 0.1)";
        tau: float, "time constant of the axis filter (default 0.05)", unit "s";
        max_angle: float, "largest commanded angle", unit "rad";
        max_depth: float, "largest commanded depth", unit "m";
    ],
}

#[cfg(test)]
mod tests;

//! `input-voice`: camera commands from spoken (here: written) sentences —
//! a stub recogniser in front of a real command layer. See
//! [`grammar`] for what is understood.
//!
//! Each motion sentence moves the commanded `u` of one axis by the spoken
//! amount, as a bounded ramp (never a jump); "stop" and "hold" act at once
//! (the command stays where it is; "hold" also refuses motion until
//! "resume"); a sentence not understood is rejected with a message and
//! moves nothing. With `confirm = true` a motion waits for "go"/"confirm"
//! ("cancel" drops it). `u = 0` at start.
//!
//! Sentences come from a file (`file = "…"`, relative to the workspace;
//! lines `@<seconds> <sentence>`, `#` comments), from standard input
//! (`stdin = true`, one sentence per line), or from the `text` input port
//! (the text of Event messages). Configuration: `angular_speed` (rad/s,
//! default 10°/s), `linear_speed` (m/s, 0.01), `default_angle` (rad, 5°),
//! `default_length` (m, 0.005), `max_angle` (rad, 60°), `max_depth` (m,
//! 0.15), `confirm` (false).

pub mod grammar;

use std::sync::mpsc::Receiver;

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CameraCommandMsg, Event, EventKind, Message};
use trocar_plugin_api::{Context, Plugin, export_plugin};

use grammar::{Axis, Command};

/// Limits and speeds of the command layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Ramp speed of u_α, u_β, u_γ, rad/s.
    pub angular_speed: f64,
    /// Ramp speed of u_z, m/s.
    pub linear_speed: f64,
    /// The step of a motion without a number, rad.
    pub default_angle: f64,
    /// The step of an in/out without a number, m.
    pub default_length: f64,
    /// |u_α|, |u_β|, |u_γ| stay within this, rad.
    pub max_angle: f64,
    /// u_z stays within [0, this], m.
    pub max_depth: f64,
    /// Motions wait for "go".
    pub confirm: bool,
}

impl Default for Settings {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            angular_speed: 10.0 * deg,
            linear_speed: 0.01,
            default_angle: 5.0 * deg,
            default_length: 0.005,
            max_angle: 60.0 * deg,
            max_depth: 0.15,
            confirm: false,
        }
    }
}

/// What a sentence did.
#[derive(Debug, Clone, PartialEq)]
pub enum Heard {
    /// Accepted; the reply for the log.
    Accepted(String),
    /// Rejected, with the reason; nothing moves.
    Rejected(String),
}

/// The command layer: targets, ramps, hold and confirmation.
#[derive(Debug, Clone)]
pub struct Voice {
    settings: Settings,
    u: [f64; 4],
    target: [f64; 4],
    held: bool,
    pending: Option<(Axis, f64)>,
}

fn index(a: Axis) -> usize {
    match a {
        Axis::Alpha => 0,
        Axis::Beta => 1,
        Axis::Gamma => 2,
        Axis::Z => 3,
    }
}

impl Voice {
    /// A layer at `u = 0`.
    #[must_use]
    pub fn new(settings: Settings) -> Self {
        Self {
            settings,
            u: [0.0; 4],
            target: [0.0; 4],
            held: false,
            pending: None,
        }
    }

    /// The commands now.
    #[must_use]
    pub fn u(&self) -> [f64; 4] {
        self.u
    }

    /// Hears one sentence.
    pub fn hear(&mut self, sentence: &str) -> Heard {
        let s = self.settings;
        match grammar::parse(sentence, s.default_angle, s.default_length) {
            Err(e) => Heard::Rejected(e),
            Ok(Command::Stop) => {
                self.target = self.u;
                self.pending = None;
                Heard::Accepted("stopped".into())
            }
            Ok(Command::Hold) => {
                self.target = self.u;
                self.pending = None;
                self.held = true;
                Heard::Accepted("holding; say \"resume\" to move again".into())
            }
            Ok(Command::Resume) => {
                self.held = false;
                Heard::Accepted("resumed".into())
            }
            Ok(Command::Cancel) => {
                let had = self.pending.take().is_some();
                Heard::Accepted(if had {
                    "cancelled".into()
                } else {
                    "nothing to cancel".into()
                })
            }
            Ok(Command::Confirm) => match self.pending.take() {
                Some((axis, delta)) => self.apply(axis, delta),
                None => Heard::Rejected("nothing to confirm".into()),
            },
            Ok(Command::Move { axis, delta }) => {
                if self.held {
                    return Heard::Rejected("holding: say \"resume\" first".into());
                }
                if s.confirm {
                    self.pending = Some((axis, delta));
                    return Heard::Accepted("say \"go\" to confirm".into());
                }
                self.apply(axis, delta)
            }
        }
    }

    fn apply(&mut self, axis: Axis, delta: f64) -> Heard {
        let i = index(axis);
        let t = self.target[i] + delta;
        let (lo, hi) = if axis == Axis::Z {
            (0.0, self.settings.max_depth)
        } else {
            (-self.settings.max_angle, self.settings.max_angle)
        };
        if t < lo || t > hi {
            return Heard::Rejected(format!(
                "that would go to {t:.4}, outside [{lo:.4}, {hi:.4}]"
            ));
        }
        self.target[i] = t;
        Heard::Accepted(format!("moving to {t:.4}"))
    }

    /// Advances the ramps by `dt` seconds and returns the commands.
    pub fn tick(&mut self, dt: f64) -> [f64; 4] {
        for i in 0..4 {
            let v = if i == 3 {
                self.settings.linear_speed
            } else {
                self.settings.angular_speed
            };
            let step = v * dt;
            self.u[i] += (self.target[i] - self.u[i]).clamp(-step, step);
        }
        self.u
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    file: Option<String>,
    #[serde(default)]
    stdin: bool,
    angular_speed: Option<f64>,
    linear_speed: Option<f64>,
    default_angle: Option<f64>,
    default_length: Option<f64>,
    max_angle: Option<f64>,
    max_depth: Option<f64>,
    #[serde(default)]
    confirm: bool,
}

/// The plugin.
#[derive(Debug)]
pub struct VoicePlugin {
    voice: Voice,
    script: Vec<(u64, String)>,
    next: usize,
    stdin: Option<Receiver<String>>,
    period: f64,
}

/// Parses a file of `@<seconds> <sentence>` lines.
///
/// # Errors
/// The line that is not of that form.
pub fn parse_script(text: &str) -> Result<Vec<(u64, String)>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (t, sentence) = line
            .strip_prefix('@')
            .and_then(|r| r.split_once(char::is_whitespace))
            .ok_or_else(|| format!("line {}: write \"@<seconds> <sentence>\"", n + 1))?;
        let t: f64 = t
            .parse()
            .map_err(|_| format!("line {}: `{t}` is not a time in seconds", n + 1))?;
        if !(t.is_finite() && t >= 0.0) {
            return Err(format!("line {}: the time must be ≥ 0", n + 1));
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        out.push(((t * 1e9).round() as u64, sentence.trim().to_string()));
    }
    out.sort_by_key(|(t, _)| *t);
    Ok(out)
}

impl Plugin for VoicePlugin {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let d = Settings::default();
        let settings = Settings {
            angular_speed: c.angular_speed.unwrap_or(d.angular_speed),
            linear_speed: c.linear_speed.unwrap_or(d.linear_speed),
            default_angle: c.default_angle.unwrap_or(d.default_angle),
            default_length: c.default_length.unwrap_or(d.default_length),
            max_angle: c.max_angle.unwrap_or(d.max_angle),
            max_depth: c.max_depth.unwrap_or(d.max_depth),
            confirm: c.confirm,
        };
        for (k, v) in [
            ("angular_speed", settings.angular_speed),
            ("linear_speed", settings.linear_speed),
            ("default_angle", settings.default_angle),
            ("default_length", settings.default_length),
            ("max_angle", settings.max_angle),
            ("max_depth", settings.max_depth),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{k} = {v}: must be a positive number"));
            }
        }
        let script = match &c.file {
            Some(f) => {
                let path = c.run.workspace_dir.join(f);
                let text = std::fs::read_to_string(&path)
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                parse_script(&text).map_err(|e| format!("{}: {e}", path.display()))?
            }
            None => Vec::new(),
        };
        let stdin = c.stdin.then(|| {
            let (tx, rx) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                for line in std::io::stdin().lines().map_while(Result::ok) {
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            });
            rx
        });
        Ok(Self {
            voice: Voice::new(settings),
            script,
            next: 0,
            stdin,
            period: c.run.period(),
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        let mut heard: Vec<String> = Vec::new();
        while self.next < self.script.len() && self.script[self.next].0 <= now {
            heard.push(self.script[self.next].1.clone());
            self.next += 1;
        }
        if let Some(rx) = &self.stdin {
            while let Ok(l) = rx.try_recv() {
                heard.push(l);
            }
        }
        if let Some((bytes, true)) = ctx.read_bytes(ports::text)?
            && let Ok(e) = Event::decode(bytes)
        {
            heard.push(e.text);
        }
        for sentence in heard {
            let (kind, text) = match self.voice.hear(&sentence) {
                Heard::Accepted(r) => (EventKind::Info, format!("\"{sentence}\": {r}")),
                Heard::Rejected(r) => {
                    ctx.warn(&format!("\"{sentence}\": {r}"));
                    (EventKind::Info, format!("rejected \"{sentence}\": {r}"))
                }
            };
            ctx.write(
                ports::events,
                &Event {
                    time_ns: now,
                    kind,
                    source: "voice".into(),
                    text,
                },
            )?;
        }
        let u = self.voice.tick(self.period);
        ctx.write(ports::camera_command, &CameraCommandMsg::from_u(now, u, 0))
    }
}

export_plugin! {
    plugin: VoicePlugin,
    name: "input-voice",
    kind: Input,
    ports: [input text: Any, output camera_command: CameraCommandMsg, output events: Event],
    config: [
        file: path, "a file of `@<s> <sentence>` lines";
        stdin: bool = false, "read sentences from standard input";
        angular_speed: float, "speed of a rotation", unit "rad/s";
        linear_speed: float, "speed of an insertion", unit "m/s";
        default_angle: float, "angle of a rotation that names none", unit "rad";
        default_length: float, "length of an insertion that names none", unit "m";
        max_angle: float, "largest commanded angle", unit "rad";
        max_depth: float, "largest commanded depth", unit "m";
        confirm: bool = false, "ask before each motion";
    ],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_are_bounded_and_stop_acts_at_once() {
        let mut v = Voice::new(Settings::default());
        assert_eq!(v.u(), [0.0; 4], "u = 0 at start");
        assert!(matches!(v.hear("left 10 degrees"), Heard::Accepted(_)));
        let dt = 0.01;
        let mut prev = v.u();
        for _ in 0..50 {
            let u = v.tick(dt);
            assert!(
                (u[1] - prev[1]).abs() <= 10f64.to_radians() * dt + 1e-15,
                "bounded ramp, never a jump"
            );
            prev = u;
        }
        let mid = v.u()[1];
        assert!(mid > 0.0 && mid < 10f64.to_radians(), "half way: {mid}");
        assert!(matches!(v.hear("stop"), Heard::Accepted(_)));
        let after = v.tick(dt);
        assert_eq!(after[1], mid, "stop holds within one cycle");
        // Not understood: nothing moves.
        assert!(matches!(v.hear("fly to the moon"), Heard::Rejected(_)));
        assert_eq!(v.tick(dt), after);
        // Hold refuses motion until resume.
        assert!(matches!(v.hear("hold"), Heard::Accepted(_)));
        assert!(matches!(v.hear("up 5"), Heard::Rejected(_)));
        assert!(matches!(v.hear("resume"), Heard::Accepted(_)));
        assert!(matches!(v.hear("zoom in 2 cm"), Heard::Accepted(_)));
        for _ in 0..300 {
            v.tick(dt);
        }
        assert!((v.u()[3] - 0.02).abs() < 1e-12, "reached: {}", v.u()[3]);
        // Out of range: rejected, nothing moves.
        assert!(matches!(v.hear("zoom out 5 cm"), Heard::Rejected(_)));
    }

    #[test]
    fn confirmation() {
        let mut v = Voice::new(Settings {
            confirm: true,
            ..Settings::default()
        });
        assert!(matches!(v.hear("up 5"), Heard::Accepted(_)));
        for _ in 0..100 {
            v.tick(0.01);
        }
        assert_eq!(v.u(), [0.0; 4], "nothing moves before \"go\"");
        assert!(matches!(v.hear("go"), Heard::Accepted(_)));
        v.tick(0.01);
        assert!(v.u()[0] < 0.0, "up is negative u_α");
        assert!(
            matches!(v.hear("go"), Heard::Rejected(_)),
            "nothing pending"
        );
        assert!(matches!(v.hear("left 5"), Heard::Accepted(_)));
        assert!(matches!(v.hear("cancel"), Heard::Accepted(_)));
        for _ in 0..100 {
            v.tick(0.01);
        }
        assert_eq!(v.u()[1], 0.0);
    }

    #[test]
    fn scripts() {
        let s = parse_script("# a comment\n@0.5 up 5\n\n@0.1 left 2 degrees\n").unwrap();
        assert_eq!(
            s,
            vec![
                (100_000_000, "left 2 degrees".to_string()),
                (500_000_000, "up 5".to_string())
            ]
        );
        assert!(parse_script("up 5").is_err());
        assert!(parse_script("@x up").is_err());
        assert!(parse_script("@-1 up").is_err());
    }
}

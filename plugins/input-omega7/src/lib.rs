//! `input-omega7`: camera commands from a Force Dimension Omega 7 haptic
//! device, with a viscous force that damps tremor (thesis §3.2.1, §3.5).
//!
//! The SDK is proprietary, so it is loaded at run time ([`ffi`]): from
//! `sdk_path` in the configuration, then `$TROCAR_DHD`, then `libdhd.so.3`,
//! then `libdhd.so`, then `sdk_fallback` (for a workspace that should run
//! against the repository's SDK double when no SDK is installed — the
//! plugin then says so); every symbol is resolved at start-up, and a missing
//! library or device is a clear error at `create`.
//!
//! **Mapping** (device frame: x towards the user, y right, z up). While the
//! clutch button is held, the hand's deviation `d = p − p₀` from where it
//! was at engage, past a per-axis deadband (rescaled so it is continuous)
//! and low-pass filtered (`tau`), gives
//! `u_α = −k_α d_z` (hand up → camera up, negative u_α as in `input-voice`),
//! `u_β = −k_β d_y` (hand right → camera right), `u_z = −k_z d_x` (hand
//! forward, away from the user → in), and `u_γ = k_γ (g − g₀)` from the
//! gripper opening. `u = 0` at the first engage; releasing the clutch holds
//! `u`, and engaging again continues from there (`p₀` is taken anew): no
//! jump. `u_α`, `u_β`, `u_γ` stay within ±`max_angle`, `u_z` within
//! [0, `max_depth`].
//!
//! **Force.** While engaged, `F = −b v` (v: hand velocity from successive
//! samples), capped at `max_force` in norm; zero when disengaged, on any
//! error or NaN (which also disengages, raises a Fault event and requires
//! a fresh press of the clutch), and at shutdown (forces then disabled,
//! device closed).
//!
//! **Instruments.** The output `tool_command` carries the hand itself every
//! cycle (ToolCommand: position in the device frame, the gripper opening
//! as 0 … 1 of `grip_range`, bit 0 set while engaged) for
//! `controller-tool-rcm`, which maps it into the endoscope image; bind
//! whichever output the workspace needs.
//!
//! **Configuration** (all optional): `sdk_path`, `sdk_fallback`, `device_id` (−128…127;
//! default: the first device), `clutch_button` (0), `k_alpha`, `k_beta`
//! (rad/m, default 10: 1 cm → 0.1 rad), `k_gamma` (rad/rad, 1), `k_z` (m/m,
//! 1), `deadband` (m, 0.002), `deadband_gripper` (rad, 0.02), `tau` (s,
//! 0.01), `viscosity` (N·s/m, 5), `max_force` (N, 3), `max_angle` (rad,
//! 60°), `max_depth` (m, 0.15), `grip_range` (rad of gripper opening that
//! reads as fully open, 0.5).

pub mod ffi;

use std::os::raw::c_char;

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CameraCommandMsg, Event, EventKind, ToolCommand};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// The hand-to-camera mapping and the force law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mapping {
    /// Clutch button (bit of the button mask).
    pub clutch_button: u8,
    /// Gains: rad/m (α, β), rad/rad (γ), m/m (z).
    pub k: [f64; 4],
    /// Translational deadband, m.
    pub deadband: f64,
    /// Gripper deadband, rad.
    pub deadband_gripper: f64,
    /// Low-pass time constant, s (0 = none).
    pub tau: f64,
    /// Viscosity b, N·s/m.
    pub viscosity: f64,
    /// Force cap, N.
    pub max_force: f64,
    /// |u_α|, |u_β|, |u_γ| bound, rad.
    pub max_angle: f64,
    /// u_z bound, m.
    pub max_depth: f64,
}

impl Default for Mapping {
    fn default() -> Self {
        Self {
            clutch_button: 0,
            k: [10.0, 10.0, 1.0, 1.0],
            deadband: 0.002,
            deadband_gripper: 0.02,
            tau: 0.01,
            viscosity: 5.0,
            max_force: 3.0,
            max_angle: 60f64.to_radians(),
            max_depth: 0.15,
        }
    }
}

/// One reading of the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Hand position, m.
    pub p: [f64; 3],
    /// Gripper opening, rad.
    pub grip: f64,
    /// Button mask.
    pub buttons: u32,
}

fn dead(x: f64, band: f64) -> f64 {
    if x.abs() <= band {
        0.0
    } else {
        x - band * x.signum()
    }
}

/// The command layer: engage/clutch, mapping, filter, force.
#[derive(Debug, Clone)]
pub struct Hand {
    m: Mapping,
    engaged: bool,
    needs_release: bool,
    /// Position and gripper at engage.
    origin: ([f64; 3], f64),
    /// u when the clutch was last released.
    held: [f64; 4],
    /// Filtered deviation contribution.
    filtered: [f64; 4],
    prev_p: Option<[f64; 3]>,
    u: [f64; 4],
}

impl Hand {
    /// A layer at `u = 0`, disengaged.
    #[must_use]
    pub fn new(m: Mapping) -> Self {
        Self {
            m,
            engaged: false,
            needs_release: false,
            origin: ([0.0; 3], 0.0),
            held: [0.0; 4],
            filtered: [0.0; 4],
            prev_p: None,
            u: [0.0; 4],
        }
    }

    /// The commands now.
    #[must_use]
    pub fn u(&self) -> [f64; 4] {
        self.u
    }

    /// Whether the hand moves the camera now.
    #[must_use]
    pub fn engaged(&self) -> bool {
        self.engaged
    }

    /// A read failed or gave NaN: disengage, hold u; the force is zero.
    /// Returns the fault text the first time.
    pub fn fault(&mut self, why: &str) -> Option<String> {
        let was = self.engaged || !self.needs_release;
        self.engaged = false;
        self.needs_release = true;
        self.held = self.u;
        self.filtered = [0.0; 4];
        self.prev_p = None;
        was.then(|| {
            format!("{why}: disengaged, zero force, the camera holds; press the clutch again")
        })
    }

    /// Takes one sample; returns the commands and the force to send.
    pub fn step(&mut self, s: &Sample, dt: f64) -> ([f64; 4], [f64; 3]) {
        if !(s.p.iter().all(|v| v.is_finite()) && s.grip.is_finite()) {
            self.fault("the device sent NaN");
            return (self.u, [0.0; 3]);
        }
        let down = s.buttons & (1 << self.m.clutch_button.min(31)) != 0;
        if !down {
            self.needs_release = false;
            if self.engaged {
                self.engaged = false;
                self.held = self.u;
            }
        } else if !self.engaged && !self.needs_release {
            self.engaged = true;
            self.origin = (s.p, s.grip);
            self.filtered = [0.0; 4];
            self.prev_p = None;
        }
        let mut force = [0.0; 3];
        if self.engaged {
            let (p0, g0) = self.origin;
            let d = [
                -self.m.k[0] * dead(s.p[2] - p0[2], self.m.deadband),
                -self.m.k[1] * dead(s.p[1] - p0[1], self.m.deadband),
                self.m.k[2] * dead(s.grip - g0, self.m.deadband_gripper),
                -self.m.k[3] * dead(s.p[0] - p0[0], self.m.deadband),
            ];
            let a = if self.m.tau > 0.0 {
                dt / (self.m.tau + dt)
            } else {
                1.0
            };
            for (i, di) in d.iter().enumerate() {
                self.filtered[i] += a * (di - self.filtered[i]);
                let (lo, hi) = if i == 3 {
                    (0.0, self.m.max_depth)
                } else {
                    (-self.m.max_angle, self.m.max_angle)
                };
                self.u[i] = (self.held[i] + self.filtered[i]).clamp(lo, hi);
            }
            if let Some(q) = self.prev_p
                && dt > 0.0
            {
                for ((f, p), q) in force.iter_mut().zip(s.p).zip(q) {
                    *f = -self.m.viscosity * (p - q) / dt;
                }
                let n = force.iter().map(|f| f * f).sum::<f64>().sqrt();
                if n > self.m.max_force {
                    for f in &mut force {
                        *f *= self.m.max_force / n;
                    }
                }
            }
            self.prev_p = Some(s.p);
        }
        (self.u, force)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    sdk_path: Option<String>,
    sdk_fallback: Option<String>,
    device_id: Option<i8>,
    clutch_button: Option<u8>,
    k_alpha: Option<f64>,
    k_beta: Option<f64>,
    k_gamma: Option<f64>,
    k_z: Option<f64>,
    deadband: Option<f64>,
    deadband_gripper: Option<f64>,
    tau: Option<f64>,
    viscosity: Option<f64>,
    max_force: Option<f64>,
    max_angle: Option<f64>,
    max_depth: Option<f64>,
    grip_range: Option<f64>,
}

fn mapping(c: &Config) -> Result<Mapping, String> {
    let d = Mapping::default();
    let m = Mapping {
        clutch_button: c.clutch_button.unwrap_or(d.clutch_button),
        k: [
            c.k_alpha.unwrap_or(d.k[0]),
            c.k_beta.unwrap_or(d.k[1]),
            c.k_gamma.unwrap_or(d.k[2]),
            c.k_z.unwrap_or(d.k[3]),
        ],
        deadband: c.deadband.unwrap_or(d.deadband),
        deadband_gripper: c.deadband_gripper.unwrap_or(d.deadband_gripper),
        tau: c.tau.unwrap_or(d.tau),
        viscosity: c.viscosity.unwrap_or(d.viscosity),
        max_force: c.max_force.unwrap_or(d.max_force),
        max_angle: c.max_angle.unwrap_or(d.max_angle),
        max_depth: c.max_depth.unwrap_or(d.max_depth),
    };
    if m.clutch_button > 31 {
        return Err(format!(
            "clutch_button = {}: the button mask has bits 0…31",
            m.clutch_button
        ));
    }
    for (k, v) in [
        ("k_alpha", m.k[0]),
        ("k_beta", m.k[1]),
        ("k_gamma", m.k[2]),
        ("k_z", m.k[3]),
        ("max_angle", m.max_angle),
        ("max_depth", m.max_depth),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("{k} = {v}: must be a positive number"));
        }
    }
    for (k, v) in [
        ("deadband", m.deadband),
        ("deadband_gripper", m.deadband_gripper),
        ("tau", m.tau),
        ("viscosity", m.viscosity),
        ("max_force", m.max_force),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("{k} = {v}: must be ≥ 0"));
        }
    }
    Ok(m)
}

/// The plugin.
#[derive(Debug)]
pub struct Omega7Plugin {
    dhd: ffi::Dhd,
    id: c_char,
    hand: Hand,
    period: f64,
    /// The last good sample (position, gripper), for `tool_command`.
    last: ([f64; 3], f64),
    grip_range: f64,
}

impl Omega7Plugin {
    fn fault(&mut self, ctx: &Context<'_>, why: &str) -> Result<(), String> {
        // Zero force first, whatever else fails.
        let _ = self.dhd.set_force([0.0; 3], self.id);
        if let Some(text) = self.hand.fault(why) {
            ctx.warn(&text);
            ctx.write(
                ports::events,
                &Event {
                    time_ns: ctx.now_ns(),
                    kind: EventKind::Fault,
                    source: "omega7".into(),
                    text,
                },
            )?;
        }
        Ok(())
    }
}

impl Plugin for Omega7Plugin {
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let m = mapping(&c)?;
        let sdk = c.sdk_path.as_ref().map(|p| c.run.workspace_dir.join(p));
        let fallback = c.sdk_fallback.as_ref().map(|p| c.run.workspace_dir.join(p));
        let dhd = ffi::Dhd::load(sdk.as_deref(), fallback.as_deref())?;
        if fallback.as_deref() == Some(dhd.path.as_path()) {
            ctx.warn(&format!(
                "no Force Dimension SDK found: using the fallback {} (the repository's test double, not a real device)",
                dhd.path.display()
            ));
        }
        let id = dhd.open(c.device_id)?;
        let r = dhd.set_force([0.0; 3], id);
        let e = dhd.enable_force(true, id);
        if r < 0 || e < 0 {
            dhd.close(id);
            return Err(format!(
                "the device refused forces (dhdSetForce… {r}, dhdEnableForce {e}, SDK error {})",
                dhd.last_error()
            ));
        }
        let grip_range = c.grip_range.unwrap_or(0.5);
        if !(grip_range.is_finite() && grip_range > 0.0) {
            dhd.close(id);
            return Err(format!(
                "grip_range = {grip_range}: must be a positive number of rad"
            ));
        }
        ctx.info(&format!("Omega 7 SDK {}", dhd.path.display()));
        Ok(Self {
            dhd,
            id,
            hand: Hand::new(m),
            period: c.run.period(),
            last: ([0.0; 3], 0.0),
            grip_range,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        match self.dhd.read(self.id) {
            Err(code) => {
                let why = format!(
                    "Omega 7 read failed ({code}, SDK error {})",
                    self.dhd.last_error()
                );
                self.fault(ctx, &why)?;
            }
            Ok((p, grip, buttons)) => {
                let s = Sample { p, grip, buttons };
                if !(s.p.iter().all(|v| v.is_finite()) && s.grip.is_finite()) {
                    self.fault(ctx, "the Omega 7 sent NaN")?;
                } else {
                    self.last = (s.p, s.grip);
                    let (_, force) = self.hand.step(&s, self.period);
                    if self.dhd.set_force(force, self.id) < 0 {
                        let why = format!(
                            "Omega 7 force output failed (SDK error {})",
                            self.dhd.last_error()
                        );
                        self.fault(ctx, &why)?;
                    }
                }
            }
        }
        let u = self.hand.u();
        let engaged = u32::from(self.hand.engaged());
        ctx.write(
            ports::tool_command,
            &ToolCommand {
                time_ns: now,
                position: self.last.0,
                roll: 0.0,
                grip: (self.last.1 / self.grip_range).clamp(0.0, 1.0),
                buttons: engaged,
            },
        )?;
        ctx.write(
            ports::camera_command,
            &CameraCommandMsg::from_u(now, u, engaged),
        )
    }
}

impl Drop for Omega7Plugin {
    fn drop(&mut self) {
        // Zero force, forces off, device closed — on every way out.
        let _ = self.dhd.set_force([0.0; 3], self.id);
        let _ = self.dhd.enable_force(false, self.id);
        let _ = self.dhd.close(self.id);
    }
}

export_plugin! {
    plugin: Omega7Plugin,
    name: "input-omega7",
    kind: Input,
    ports: [
        output camera_command: CameraCommandMsg,
        output events: Event,
        output tool_command: ToolCommand,
    ],
    config: [
        sdk_path: path, "the Force Dimension SDK library (libdhd)";
        sdk_fallback: path, "the library tried last";
        device_id: int, "the device's id (default: the first)";
        clutch_button: int, "button that engages while held (default 0)";
        k_alpha: float, "hand motion to u_α (default 10)", unit "rad/m";
        k_beta: float, "hand motion to u_β (default 10)", unit "rad/m";
        k_gamma: float, "wrist roll to u_γ (default 1)";
        k_z: float, "hand motion to u_z (default 1)", unit "m/m";
        deadband: float, "hand motion below which nothing moves (default 0.002)", unit "m";
        deadband_gripper: float, "gripper motion below which nothing moves (default 0.02)", unit "rad";
        tau: float, "time constant of the filter (default 0.01)", unit "s";
        viscosity: float, "damping force of the handle (default 5)", unit "N·s/m";
        max_force: float, "largest force on the handle (default 3)", unit "N";
        max_angle: float, "largest commanded angle", unit "rad";
        max_depth: float, "largest commanded depth", unit "m";
        grip_range: float = 0.5, "gripper angle of a fully open jaw", unit "rad";
    ],
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(p: [f64; 3], grip: f64, clutch: bool) -> Sample {
        Sample {
            p,
            grip,
            buttons: u32::from(clutch),
        }
    }

    fn plain() -> Mapping {
        Mapping {
            tau: 0.0,
            ..Mapping::default()
        }
    }

    #[test]
    fn u_is_zero_at_engage_and_the_mapping_has_its_documented_sign_and_scale() {
        let mut h = Hand::new(plain());
        let base = [0.01, -0.02, 0.03];
        let (u, f) = h.step(&at(base, 0.1, true), 0.001);
        assert_eq!((u, f), ([0.0; 4], [0.0; 3]), "u = 0 and no force at engage");
        // +1 cm up (z): u_α = −k (1 cm − deadband) = −10 · 0.008.
        let (u, _) = h.step(&at([0.01, -0.02, 0.04], 0.1, true), 0.001);
        assert!((u[0] + 0.08).abs() < 1e-12, "{u:?}");
        // +1 cm right (y) → u_β = −0.08; −1 cm (forward) in x → u_z = +0.008.
        let (u, _) = h.step(&at([0.0, -0.01, 0.03], 0.1, true), 0.001);
        assert!(
            (u[1] + 0.08).abs() < 1e-12 && (u[3] - 0.008).abs() < 1e-12,
            "{u:?}"
        );
        // Gripper +0.1 rad → u_γ = 0.1 − 0.02.
        let (u, _) = h.step(&at(base, 0.2, true), 0.001);
        assert!((u[2] - 0.08).abs() < 1e-12, "{u:?}");
        // Inside the deadband: nothing.
        let (u, _) = h.step(&at([0.011, -0.019, 0.031], 0.11, true), 0.001);
        assert_eq!(u, [0.0; 4]);
    }

    #[test]
    fn clutch_holds_and_re_engages_without_a_jump() {
        let mut h = Hand::new(plain());
        h.step(&at([0.0; 3], 0.0, true), 0.001);
        let (u1, _) = h.step(&at([0.0, 0.0, 0.02], 0.0, true), 0.001);
        let (u2, f) = h.step(&at([0.0, 0.0, 0.05], 0.0, false), 0.001);
        assert_eq!((u2, f), (u1, [0.0; 3]), "released: holds, no force");
        // Engage again far away: continues from u1.
        let (u3, _) = h.step(&at([0.0, 0.0, 0.05], 0.0, true), 0.001);
        assert_eq!(u3, u1);
        let (u4, _) = h.step(&at([0.0, 0.0, 0.06], 0.0, true), 0.001);
        assert!((u4[0] - (u1[0] - 0.08)).abs() < 1e-12);
    }

    #[test]
    fn the_filter_smooths_steps() {
        let mut h = Hand::new(Mapping::default());
        h.step(&at([0.0; 3], 0.0, true), 0.001);
        let (u, _) = h.step(&at([0.0, 0.0, 0.012], 0.0, true), 0.001);
        let full = -0.1;
        let a = 0.001 / (0.01 + 0.001);
        assert!((u[0] - a * full).abs() < 1e-12, "one filter step: {u:?}");
        for _ in 0..200 {
            h.step(&at([0.0, 0.0, 0.012], 0.0, true), 0.001);
        }
        assert!((h.u()[0] - full).abs() < 1e-9);
    }

    #[test]
    fn viscosity_opposes_the_hand_and_is_capped() {
        let mut h = Hand::new(plain());
        let dt = 0.001;
        h.step(&at([0.0; 3], 0.0, true), dt);
        // 0.1 m/s up: F = −5 · 0.1 = −0.5 N in z.
        let (_, f) = h.step(&at([0.0, 0.0, 0.0001], 0.0, true), dt);
        assert!(
            (f[2] + 0.5).abs() < 1e-9 && f[0] == 0.0 && f[1] == 0.0,
            "{f:?}"
        );
        // 2 m/s: 10 N, capped to 3 N along the same direction.
        let (_, f) = h.step(&at([0.002, 0.0, 0.0001], 0.0, true), dt);
        assert!((f[0] + 3.0).abs() < 1e-9, "{f:?}");
    }

    #[test]
    fn nan_disengages_and_needs_a_fresh_press() {
        let mut h = Hand::new(plain());
        h.step(&at([0.0; 3], 0.0, true), 0.001);
        let (u, _) = h.step(&at([0.0, 0.0, 0.02], 0.0, true), 0.001);
        let (u2, f) = h.step(&at([f64::NAN; 3], 0.0, true), 0.001);
        assert_eq!((u2, f), (u, [0.0; 3]));
        assert!(!h.engaged());
        assert!(h.fault("again").is_none(), "one fault event");
        let (u3, f) = h.step(&at([0.0, 0.0, 0.04], 0.0, true), 0.001);
        assert_eq!((u3, f), (u, [0.0; 3]), "clutch still held: not re-engaged");
        h.step(&at([0.0, 0.0, 0.04], 0.0, false), 0.001);
        h.step(&at([0.0, 0.0, 0.04], 0.0, true), 0.001);
        assert!(h.engaged());
        assert_eq!(h.u(), u, "re-engaged without a jump");
    }
}

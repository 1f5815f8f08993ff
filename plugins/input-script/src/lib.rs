//! `input-script`: camera commands from a script — steps and ramps between
//! keyframes — for demos, tests and the thesis' §3.3 step.
//!
//! Configuration: `keys = [{ t = 0.0, u = [u_α, u_β, u_γ, u_z], ramp = false }, …]`
//! inline, or `script = "file.toml"` (relative to the workspace file) holding
//! the same `keys`. Before the first key the command is 0. A key with
//! `ramp = true` is reached linearly from the previous key; otherwise the
//! command jumps to it at its time. Output `camera_command` every cycle.
//!
//! For safety tests and demos: `silent = [{ from = 2.0, to = 3.0 }, …]`
//! makes the script publish nothing in those intervals (a stalled or lost
//! input device), and `orders = [{ t = 4.0, action = "engage", robot =
//! "camera_arm" }, …]` publishes safety-supervisor orders (`engage`,
//! `hold`, `reset`, `estop`; `robot` empty or left out: every robot) on the
//! output `safety_command`, each once, at the first cycle at or after `t`.
//!
//! For instruments: `tool_keys = [{ t = 0.0, hand = [x, y, z], roll = 0.0,
//! grip = 0.0, clutch = true, ramp = false }, …]` publishes a ToolCommand
//! (a hand in the haptic device frame, m) every cycle on `tool_command`,
//! stepping or ramping between keys like `keys` (the clutch and the grip
//! follow the key reached).

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CameraCommandMsg, SafetyAction, SafetyCommand, ToolCommand};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// One keyframe.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Key {
    /// Time, s.
    pub t: f64,
    /// `[u_α, u_β, u_γ, u_z]`.
    pub u: [f64; 4],
    /// Reach it linearly from the previous key.
    #[serde(default)]
    pub ramp: bool,
}

/// An interval without publications, s.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Silent {
    /// Start (inclusive).
    pub from: f64,
    /// End (exclusive).
    pub to: f64,
}

/// A safety order at a time.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Order {
    /// Time, s.
    pub t: f64,
    /// `engage`, `hold`, `reset` or `estop`.
    pub action: String,
    /// The robot (empty: every robot).
    #[serde(default)]
    pub robot: String,
}

/// One hand keyframe for an instrument.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolKey {
    /// Time, s.
    pub t: f64,
    /// Hand position, device frame, m.
    pub hand: [f64; 3],
    /// Wrist roll, rad.
    #[serde(default)]
    pub roll: f64,
    /// Gripper, 0 … 1.
    #[serde(default)]
    pub grip: f64,
    /// Clutch held.
    #[serde(default = "yes")]
    pub clutch: bool,
    /// Reach it linearly from the previous key.
    #[serde(default)]
    pub ramp: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    keys: Option<Vec<Key>>,
    script: Option<String>,
    #[serde(default)]
    silent: Vec<Silent>,
    #[serde(default)]
    orders: Vec<Order>,
    #[serde(default)]
    tool_keys: Vec<ToolKey>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptFile {
    keys: Vec<Key>,
}

/// The script plugin.
#[derive(Debug)]
pub struct Script {
    keys: Vec<Key>,
    silent: Vec<Silent>,
    orders: Vec<(f64, SafetyAction, String)>,
    next_order: usize,
    name: String,
    tool: Vec<ToolKey>,
}

impl Script {
    /// A script from keys (checked: finite, times increasing).
    ///
    /// # Errors
    /// A reason naming the key at fault.
    pub fn new(keys: Vec<Key>) -> Result<Self, String> {
        for (i, k) in keys.iter().enumerate() {
            if !k.t.is_finite() || k.u.iter().any(|v| !v.is_finite()) {
                return Err(format!("keys[{i}]: t and u must be finite numbers"));
            }
            if i > 0 && k.t < keys[i - 1].t {
                return Err(format!(
                    "keys[{i}]: t = {} comes before the previous key's {}",
                    k.t,
                    keys[i - 1].t
                ));
            }
        }
        Ok(Self {
            keys,
            silent: Vec::new(),
            orders: Vec::new(),
            next_order: 0,
            name: String::new(),
            tool: Vec::new(),
        })
    }

    /// Adds silent intervals and safety orders (checked: finite, ordered).
    ///
    /// # Errors
    /// A reason naming the entry at fault.
    pub fn with_safety(mut self, silent: Vec<Silent>, orders: Vec<Order>) -> Result<Self, String> {
        for (i, s) in silent.iter().enumerate() {
            if !(s.from.is_finite() && s.to.is_finite() && s.from < s.to) {
                return Err(format!("silent[{i}]: need finite from < to"));
            }
        }
        let mut out = Vec::new();
        for (i, o) in orders.iter().enumerate() {
            let Some(a) = SafetyAction::from_name(&o.action) else {
                return Err(format!(
                    "orders[{i}]: action `{}`: write engage, hold, reset or estop",
                    o.action
                ));
            };
            if !o.t.is_finite() || out.last().is_some_and(|(t, _, _)| *t > o.t) {
                return Err(format!(
                    "orders[{i}]: t must be finite and not before the previous order"
                ));
            }
            out.push((o.t, a, o.robot.clone()));
        }
        self.silent = silent;
        self.orders = out;
        Ok(self)
    }

    /// Adds hand keyframes (checked: finite, times increasing).
    ///
    /// # Errors
    /// A reason naming the key at fault.
    pub fn with_tool(mut self, keys: Vec<ToolKey>) -> Result<Self, String> {
        for (i, k) in keys.iter().enumerate() {
            let finite = k.t.is_finite()
                && k.hand.iter().all(|v| v.is_finite())
                && k.roll.is_finite()
                && k.grip.is_finite();
            if !finite {
                return Err(format!(
                    "tool_keys[{i}]: t, hand, roll and grip must be finite"
                ));
            }
            if i > 0 && k.t < keys[i - 1].t {
                return Err(format!("tool_keys[{i}]: t comes before the previous key's"));
            }
        }
        self.tool = keys;
        Ok(self)
    }

    /// The hand at `t` (`None` without tool keys).
    #[must_use]
    pub fn tool_at(&self, t: f64) -> Option<ToolCommand> {
        let first = self.tool.first()?;
        let mut prev = (0.0, [0.0; 5], first.clutch && t >= first.t);
        let mut out = None;
        for k in &self.tool {
            let v = [k.hand[0], k.hand[1], k.hand[2], k.roll, k.grip];
            if t < k.t {
                let vals = if k.ramp && k.t > prev.0 && t >= prev.0 {
                    let s = (t - prev.0) / (k.t - prev.0);
                    std::array::from_fn(|i| prev.1[i] + s * (v[i] - prev.1[i]))
                } else {
                    prev.1
                };
                out = Some((vals, prev.2));
                break;
            }
            prev = (k.t, v, k.clutch);
        }
        let (v, clutch) = out.unwrap_or((prev.1, prev.2));
        Some(ToolCommand {
            time_ns: 0,
            position: [v[0], v[1], v[2]],
            roll: v[3],
            grip: v[4],
            buttons: u32::from(clutch),
        })
    }

    /// Whether the script is silent at `t`.
    #[must_use]
    pub fn silent_at(&self, t: f64) -> bool {
        self.silent.iter().any(|s| s.from <= t && t < s.to)
    }

    /// The command at time `t`.
    #[must_use]
    pub fn at(&self, t: f64) -> [f64; 4] {
        let mut prev: (f64, [f64; 4]) = (0.0, [0.0; 4]);
        for k in &self.keys {
            if t < k.t {
                if k.ramp && k.t > prev.0 {
                    let s = (t - prev.0) / (k.t - prev.0);
                    return std::array::from_fn(|i| prev.1[i] + s * (k.u[i] - prev.1[i]));
                }
                return prev.1;
            }
            prev = (k.t, k.u);
        }
        prev.1
    }
}

impl Plugin for Script {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let keys = match (c.keys, c.script) {
            (Some(k), None) => k,
            (None, Some(file)) => {
                let path = c.run.workspace_dir.join(&file);
                let text = std::fs::read_to_string(&path).map_err(|e| format!("script {}: {e}", path.display()))?;
                toml::from_str::<ScriptFile>(&text)
                    .map_err(|e| format!("script {}: {}", path.display(), e.message()))?
                    .keys
            }
            (Some(_), Some(_)) => return Err("give either `keys` or `script`, not both".into()),
            (None, None) if !c.tool_keys.is_empty() => Vec::new(),
            (None, None) => return Err("no commands: add `keys = [{ t = 0.0, u = [0, 0, 0, 0] }]`, `script = \"file.toml\"` or `tool_keys = [...]`".into()),
        };
        let mut s = Self::new(keys)?
            .with_safety(c.silent, c.orders)?
            .with_tool(c.tool_keys)?;
        s.name = c.run.instance;
        Ok(s)
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        #[allow(clippy::cast_precision_loss)]
        let t = now as f64 * 1e-9;
        if let Some((_, action, robot)) = self
            .orders
            .get(self.next_order)
            .filter(|(at, _, _)| *at <= t + 1e-12)
            .cloned()
        {
            self.next_order += 1;
            ctx.write(
                ports::safety_command,
                &SafetyCommand {
                    time_ns: now,
                    action,
                    robot,
                    source: self.name.clone(),
                },
            )?;
        }
        if self.silent_at(t) {
            return Ok(());
        }
        if let Some(mut h) = self.tool_at(t) {
            h.time_ns = now;
            ctx.write(ports::tool_command, &h)?;
        }
        let u = self.at(t);
        ctx.write(ports::camera_command, &CameraCommandMsg::from_u(now, u, 0))
    }
}

export_plugin! {
    plugin: Script,
    name: "input-script",
    kind: Input,
    ports: [
        output camera_command: CameraCommandMsg,
        output safety_command: SafetyCommand,
        output tool_command: ToolCommand,
    ],
    config: [
        keys: any, "key frames [{ t, u = [u_α, u_β, u_γ, u_z], ramp = false }, …]";
        script: path, "a TOML file of key frames (instead of keys)";
        silent: any, "windows [{ from, to }, …] in which nothing is published";
        orders: any, "safety orders [{ t, action, robot }, …]";
        tool_keys: any, "hand key frames for an instrument [{ t, hand, roll, grip, clutch, ramp }, …]";
    ],
}

#[cfg(test)]
mod tests {
    use super::{Key, Script};

    #[test]
    fn steps_and_ramps() {
        let s = Script::new(vec![
            Key {
                t: 1.0,
                u: [0.1, 0.0, 0.0, 0.0],
                ramp: false,
            },
            Key {
                t: 3.0,
                u: [0.3, 0.2, 0.0, 0.04],
                ramp: true,
            },
            Key {
                t: 4.0,
                u: [0.0; 4],
                ramp: false,
            },
        ])
        .unwrap();
        assert_eq!(s.at(0.5), [0.0; 4], "zero before the first key");
        assert_eq!(s.at(1.0), [0.1, 0.0, 0.0, 0.0], "a step at its time");
        let mid = s.at(2.0);
        assert!(
            (mid[0] - 0.2).abs() < 1e-15
                && (mid[1] - 0.1).abs() < 1e-15
                && (mid[3] - 0.02).abs() < 1e-15
        );
        assert_eq!(s.at(3.5), [0.3, 0.2, 0.0, 0.04]);
        assert_eq!(s.at(10.0), [0.0; 4]);
        assert!(
            Script::new(vec![
                Key {
                    t: 2.0,
                    u: [0.0; 4],
                    ramp: false
                },
                Key {
                    t: 1.0,
                    u: [0.0; 4],
                    ramp: false
                }
            ])
            .is_err()
        );
        assert!(
            Script::new(vec![Key {
                t: 0.0,
                u: [f64::NAN, 0.0, 0.0, 0.0],
                ramp: false
            }])
            .is_err()
        );
    }
}

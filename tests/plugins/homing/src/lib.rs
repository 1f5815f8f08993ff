//! A test plugin: a controller that moves a robot's joints toward a
//! configured target at a limited speed (the commander of the driver tests).
//!
//! Workspace use:
//!
//! ```toml
//! [[instances]]
//! name = "homing"
//! plugin = "test-homing"
//! [instances.config]
//! target = [0.0, 0.5, 0.0, 1.0, 0.0, 1.0, 0.0]
//! speed = 0.2        # rad/s
//! ```

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CommandMode, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// The configuration: `[run]` (added by the host) and your own keys.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    target: Vec<f64>,
    speed: f64,
}

/// The plugin's state, created once per instance.
#[derive(Debug)]
pub struct Homing {
    target: Vec<f64>,
    step: f64,
}

impl Plugin for Homing {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        if !(c.speed.is_finite() && c.speed > 0.0) {
            return Err(format!(
                "speed = {}: must be a positive number of rad/s",
                c.speed
            ));
        }
        if c.target.iter().any(|v| !v.is_finite()) {
            return Err("target: every value must be a finite number".into());
        }
        Ok(Self {
            target: c.target,
            step: c.speed * c.run.period(),
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let Some(state) = ctx.read(ports::joint_state)?.latest() else {
            return Ok(()); // no robot yet
        };
        if state.position.len() != self.target.len() {
            return Err(format!(
                "target has {} values, the robot {} joints",
                self.target.len(),
                state.position.len()
            ));
        }
        let values = state
            .position
            .iter()
            .zip(&self.target)
            .map(|(q, t)| q + (t - q).clamp(-self.step, self.step))
            .collect();
        ctx.write(
            ports::joint_command,
            &JointCommand {
                time_ns: ctx.now_ns(),
                mode: CommandMode::Position,
                values,
            },
        )
    }
}

export_plugin! {
    plugin: Homing,
    name: "test-homing",
    kind: Controller,
    ports: [input(feedback) joint_state: JointState, output joint_command: JointCommand],
    config: [
        target: required floats, "the joint values to move to", unit "rad";
        speed: required float, "the largest joint speed", unit "rad/s";
    ],
}

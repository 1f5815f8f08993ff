//! `{{name}}`: a controller that moves its robot's joints toward a
//! configured target at a limited speed. Replace the logic, keep the shape:
//! declared ports and configuration, `create` that refuses bad values with
//! a reason, `step` that reads, computes and writes.

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CommandMode, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// The configuration: `[run]` (added by the host) and the declared keys
/// (checked by the host, with their defaults filled in).
#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    target: Vec<f64>,
    speed: f64,
}

/// One instance's state.
#[derive(Debug)]
pub struct {{Type}} {
    target: Vec<f64>,
    step: f64,
}

impl Plugin for {{Type}} {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        if !(c.speed.is_finite() && c.speed > 0.0) {
            return Err(format!("speed = {}: give a positive number of rad/s", c.speed));
        }
        if c.target.iter().any(|v| !v.is_finite()) {
            return Err("target: every value must be a finite number of rad".into());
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
    plugin: {{Type}},
    name: "{{name}}",
    kind: Controller,
    ports: [input(feedback) joint_state: JointState, output joint_command: JointCommand],
    config: [
        target: required floats, "the joint values to move to", unit "rad";
        speed: float = 0.2, "the largest joint speed", unit "rad/s";
    ],
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_plugin_api::testing::Harness;

    #[test]
    fn steps_toward_the_target_at_the_speed_limit() -> Result<(), Box<dyn std::error::Error>> {
        let mut h = Harness::setup(&trocar_plugin_descriptor)
            .config("target = [1.0, -1.0]\nspeed = 0.5")
            .rate_hz(100.0)
            .create()?;
        h.feed(
            ports::joint_state,
            &JointState { time_ns: 0, position: vec![0.0, 0.0], velocity: vec![0.0, 0.0] },
        );
        h.step()?;
        let cmd = h.output(ports::joint_command).ok_or("no joint command")?;
        assert!((cmd.values[0] - 0.005).abs() < 1e-12, "{:?}", cmd.values);
        assert!((cmd.values[1] + 0.005).abs() < 1e-12, "{:?}", cmd.values);
        Ok(())
    }

    #[test]
    fn a_bad_speed_is_refused_with_a_reason() {
        let e = Harness::setup(&trocar_plugin_descriptor)
            .config("target = [1.0]\nspeed = -1.0")
            .create()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("positive number"), "{e}");
    }
}

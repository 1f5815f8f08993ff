//! `{{name}}`: a driver — a simulated robot whose joints follow their
//! position command with a first-order lag (time constant `tau`). Replace
//! the logic with your robot's interface; keep publishing a JointState
//! every cycle (the supervisor holds a silent driver).

use serde::Deserialize;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{CommandMode, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// The configuration: `[run]`, `[robot]` (added by the host) and the
/// declared keys.
#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    tau: f64,
}

/// One instance's state.
#[derive(Debug)]
pub struct {{Type}} {
    position: Vec<f64>,
    target: Vec<f64>,
    alpha: f64,
    period: f64,
}

impl Plugin for {{Type}} {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "{{name}}")?;
        if !(c.tau.is_finite() && c.tau >= 0.0) {
            return Err(format!("tau = {}: give zero or more seconds", c.tau));
        }
        let period = c.run.period();
        Ok(Self {
            position: robot.initial_joints.clone(),
            target: robot.initial_joints,
            alpha: if c.tau == 0.0 { 1.0 } else { (period / c.tau).min(1.0) },
            period,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        if let Some(cmd) = ctx.read(ports::joint_command)?.fresh() {
            if cmd.mode != CommandMode::Position || cmd.values.len() != self.target.len() {
                return Err(format!(
                    "a {:?} command of {} values for a {}-joint robot",
                    cmd.mode,
                    cmd.values.len(),
                    self.target.len()
                ));
            }
            self.target = cmd.values;
        }
        let mut velocity = Vec::with_capacity(self.position.len());
        for (q, t) in self.position.iter_mut().zip(&self.target) {
            let dq = (t - *q) * self.alpha;
            *q += dq;
            velocity.push(dq / self.period);
        }
        ctx.write(
            ports::joint_state,
            &JointState { time_ns: ctx.now_ns(), position: self.position.clone(), velocity },
        )
    }
}

export_plugin! {
    plugin: {{Type}},
    name: "{{name}}",
    kind: Driver,
    ports: [input joint_command: JointCommand, output joint_state: JointState],
    config: [
        tau: float = 0.05, "time constant of the joints' lag (0 = none)", unit "s";
    ],
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_plugin_api::testing::Harness;

    #[test]
    fn follows_a_command_with_its_lag() -> Result<(), Box<dyn std::error::Error>> {
        let mut h = Harness::setup(&trocar_plugin_descriptor)
            .config("tau = 0.1")
            .rate_hz(100.0)
            .robot("arm", "arm.toml", &[0.0, 0.0])
            .create()?;
        h.step()?;
        assert_eq!(h.output(ports::joint_state).ok_or("no state")?.position, vec![0.0, 0.0]);
        h.feed(
            ports::joint_command,
            &JointCommand { time_ns: 0, mode: CommandMode::Position, values: vec![1.0, 0.0] },
        );
        h.step()?;
        let q = h.output(ports::joint_state).ok_or("no state")?.position;
        assert!((q[0] - 0.1).abs() < 1e-12, "{q:?}"); // period / tau of the way
        Ok(())
    }

    #[test]
    fn a_command_of_the_wrong_length_faults_with_a_reason() -> Result<(), Box<dyn std::error::Error>> {
        let mut h = Harness::setup(&trocar_plugin_descriptor).robot("arm", "arm.toml", &[0.0, 0.0]).create()?;
        h.feed(
            ports::joint_command,
            &JointCommand { time_ns: 0, mode: CommandMode::Position, values: vec![1.0] },
        );
        let e = h.step().err().unwrap_or_default();
        assert!(e.contains("for a 2-joint robot"), "{e}");
        Ok(())
    }
}

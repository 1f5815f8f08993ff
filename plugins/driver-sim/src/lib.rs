//! `driver-sim`: a kinematic twin of a robot. It integrates joint commands
//! (position targets, held until replaced; or velocities, applied for one cycle) within the model's velocity and position
//! limits, with an optional latency (in cycles) and encoder quantization,
//! and publishes the JointState every cycle. With no command it holds.
//!
//! Configuration: `latency_cycles = 0`, `quantization = 0.0` (rad or m; 0
//! is off); the robot comes from `[robot]`.

use std::collections::VecDeque;

use serde::Deserialize;
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{CommandMode, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    #[serde(default)]
    latency_cycles: usize,
    #[serde(default)]
    quantization: f64,
}

/// The simulated driver.
#[derive(Debug)]
pub struct SimDriver {
    chain: SerialChain,
    q: Vec<f64>,
    qdot: Vec<f64>,
    period: f64,
    delay: VecDeque<Option<JointCommand>>,
    quantization: f64,
    active: Option<JointCommand>,
}

impl Plugin for SimDriver {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "driver-sim")?;
        let chain = trocar_kinematics::load_robot_in_room(
            &robot.model,
            robot.base_link.as_deref(),
            robot.tip_link.as_deref(),
            robot.base.as_ref(),
        )
        .map_err(|e| e.to_string())?;
        chain
            .check_within_limits(&robot.initial_joints)
            .map_err(|e| format!("initial_joints: {e}"))?;
        if !(c.quantization.is_finite() && c.quantization >= 0.0) {
            return Err(format!("quantization = {}: must be ≥ 0", c.quantization));
        }
        let n = chain.dof();
        Ok(Self {
            q: robot.initial_joints,
            qdot: vec![0.0; n],
            period: c.run.period(),
            delay: (0..c.latency_cycles).map(|_| None).collect(),
            quantization: c.quantization,
            active: None,
            chain,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let incoming = ctx.read::<JointCommand>(0)?.fresh();
        if let Some(cmd) = &incoming
            && cmd.values.len() != self.q.len()
        {
            return Err(format!(
                "joint command with {} values for a {}-joint robot",
                cmd.values.len(),
                self.q.len()
            ));
        }
        self.delay.push_back(incoming);
        if let Some(Some(cmd)) = self.delay.pop_front() {
            self.active = Some(cmd);
        }
        let prev = self.q.clone();
        if let Some(cmd) = &self.active {
            for (i, j) in self.chain.joints().iter().enumerate() {
                let vmax = j.limits.velocity * self.period;
                let dq = match cmd.mode {
                    CommandMode::Position => cmd.values[i] - self.q[i],
                    CommandMode::Velocity => cmd.values[i] * self.period,
                };
                self.q[i] =
                    (self.q[i] + dq.clamp(-vmax, vmax)).clamp(j.limits.lower, j.limits.upper);
            }
            // A position target stays until reached or replaced; a velocity
            // acts for one cycle only, so a silent controller means a
            // standing robot, never one that keeps moving.
            if cmd.mode == CommandMode::Velocity {
                self.active = None;
            }
        }
        for ((v, q), p) in self.qdot.iter_mut().zip(&self.q).zip(&prev) {
            *v = (q - p) / self.period;
        }
        let measured: Vec<f64> = if self.quantization > 0.0 {
            self.q
                .iter()
                .map(|v| (v / self.quantization).round() * self.quantization)
                .collect()
        } else {
            self.q.clone()
        };
        ctx.write(
            1,
            &JointState {
                time_ns: ctx.now_ns(),
                position: measured,
                velocity: self.qdot.clone(),
            },
        )
    }
}

export_plugin! {
    plugin: SimDriver,
    name: "driver-sim",
    kind: Driver,
    ports: [input "joint_command": JointCommand, output "joint_state": JointState],
}

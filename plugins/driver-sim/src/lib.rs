//! `driver-sim`: a kinematic twin of a robot. It integrates joint commands
//! (position targets, held until replaced; or velocities, applied for one cycle) within the model's velocity and position
//! limits, with an optional latency (in cycles) and encoder quantization,
//! and publishes the JointState every cycle. With no command it holds.
//!
//! Configuration: `latency_cycles = 0`, `quantization = 0.0` (rad or m; 0
//! is off), `gripper_speed = 2.0` (opening fraction per second); the robot
//! comes from `[robot]`.
//!
//! An instrument's gripper: the optional input `gripper` takes a
//! GripperCommand (opening 0 closed … 1 open, and a speed; from its robot's
//! supervisor, which passes `controller-tool-rcm`'s commands); the
//! simulated jaw moves toward the opening at the smaller of the command's
//! speed and `gripper_speed` (speed 0: it stands) and is reported on
//! `gripper_state` (GripperState) every cycle once commanded.

use std::collections::VecDeque;

use serde::Deserialize;
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{CommandMode, GripperCommand, GripperState, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    #[serde(default)]
    latency_cycles: usize,
    #[serde(default)]
    quantization: f64,
    gripper_speed: Option<f64>,
}

/// The longest simulated command latency, cycles.
pub const MAX_LATENCY_CYCLES: usize = 10_000;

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
    jaw: trocar_plugin_support::SimJaw,
}

impl Plugin for SimDriver {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "driver-sim")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        chain
            .check_within_limits(&robot.initial_joints)
            .map_err(|e| format!("initial_joints: {e}"))?;
        if !(c.quantization.is_finite() && c.quantization >= 0.0) {
            return Err(format!("quantization = {}: must be ≥ 0", c.quantization));
        }
        // A delay line is allocated up front: bound it (10 000 cycles is
        // 100 s at 100 Hz, far beyond any link worth simulating).
        if c.latency_cycles > MAX_LATENCY_CYCLES {
            return Err(format!(
                "latency_cycles = {}: at most {MAX_LATENCY_CYCLES} cycles",
                c.latency_cycles
            ));
        }
        let jaw = trocar_plugin_support::SimJaw::new(c.gripper_speed)?;
        let n = chain.dof();
        Ok(Self {
            jaw,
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
        let incoming = ctx.read(ports::joint_command)?.fresh();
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
        if let Some(g) = ctx.read(ports::gripper)?.fresh() {
            self.jaw.command(&g);
        }
        if let Some(s) = self.jaw.step(self.period, ctx.now_ns()) {
            ctx.write(ports::gripper_state, &s)?;
        }
        ctx.write(
            ports::joint_state,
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
    ports: [
        input joint_command: JointCommand,
        output joint_state: JointState,
        input gripper: GripperCommand,
        output gripper_state: GripperState,
    ],
    config: [
        latency_cycles: int = 0, "cycles between a command and the motion (at most 10000)";
        quantization: float = 0.0, "joint encoder resolution (0 = off)", unit "rad";
        gripper_speed: float = 2.0, "jaw opening speed", unit "1/s";
    ],
}

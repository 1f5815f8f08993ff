//! `controller-camera-rcm`: the RCM camera controller of thesis §3.2
//! (`trocar_control::rcm`) as a plugin. A thin adapter: camera commands and
//! the robot's joint state in, joint position commands out.
//!
//! The RCM pose is the effector pose at the robot's `initial_joints` of the
//! workspace (`x_rcm = x(q0)`, where the arm starts), not at the first joint
//! state received: a controller restarted mid-run (its node lost and
//! started again) keeps the same trocar instead of taking wherever the arm
//! stands as a new one. Configuration, with defaults: `gain` (K per second;
//! default 0.3 per iteration, i.e. 0.3 × rate), `interpolation_points` (5),
//! `interpolation_threshold` (0.01), `step_tolerance` (0.001),
//! `singularity_threshold` (0.001), `evasion_gain` (0: off), and the robot
//! from `[robot]`. Outputs: `joint_command`, and `metrics` (e(k), σ_min(N),
//! path position, fault).

use serde::Deserialize;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController};
use trocar_control::{Evasion, Gradient, Measure};
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{CameraCommandMsg, JointCommand, JointState, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    gain: Option<f64>,
    interpolation_points: Option<usize>,
    interpolation_threshold: Option<f64>,
    step_tolerance: Option<f64>,
    singularity_threshold: Option<f64>,
    evasion_gain: Option<f64>,
}

/// The plugin.
#[derive(Debug)]
pub struct CameraRcm {
    chain: SerialChain,
    config: RcmConfig,
    ctrl: Option<RcmController>,
    /// A registered trocar point and its bound, if the workspace gives one.
    trocar: Option<([f64; 3], f64)>,
    initial: Vec<f64>,
    next: Vec<f64>,
    reported_fault: bool,
    /// The metrics message, refilled every cycle.
    metrics: Metrics,
}

impl Plugin for CameraRcm {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "controller-camera-rcm")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let config = RcmConfig {
            evasion: c.evasion_gain.filter(|g| *g > 0.0).map(|gain| Evasion {
                measure: Measure::InverseKappa,
                gradient: Gradient::Analytic,
                desired: 1.0,
                gain,
            }),
            ..trocar_plugin_support::RcmSettings {
                gain: c.gain,
                interpolation_points: c.interpolation_points,
                interpolation_threshold: c.interpolation_threshold,
                step_tolerance: c.step_tolerance,
                singularity_threshold: c.singularity_threshold,
            }
            .config(&c.run)
        };
        let trocar = trocar_plugin_support::registered_trocar(&robot)?;
        // Validate the parameters now, at the initial joints, so that a bad
        // configuration (or a trocar the arm is not at) fails at create,
        // before anything moves.
        let probe = RcmController::new(chain.clone(), &robot.initial_joints, config)
            .map_err(|e| e.to_string())?;
        if let Some((p, max)) = trocar {
            probe.with_rcm_point(p, max).map_err(|e| e.to_string())?;
        }
        Ok(Self {
            metrics: Metrics::default(),
            trocar,
            next: vec![0.0; chain.dof()],
            initial: robot.initial_joints,
            chain,
            config,
            ctrl: None,
            reported_fault: false,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let Some(state) = ctx.read(ports::joint_state)?.latest() else {
            return Ok(()); // No robot yet: nothing to command.
        };
        trocar_plugin_support::check_joint_count(&state, self.chain.dof())?;
        let ctrl = match &mut self.ctrl {
            Some(c) => c,
            None => {
                let mut c = RcmController::new(self.chain.clone(), &self.initial, self.config)
                    .map_err(|e| e.to_string())?;
                if let Some((p, max)) = self.trocar {
                    c = c.with_rcm_point(p, max).map_err(|e| e.to_string())?;
                }
                self.ctrl.insert(c)
            }
        };
        let Some(cmd) = ctx.read(ports::camera_command)?.latest() else {
            return Ok(()); // No surgeon input yet: hold.
        };
        let u = CameraCommand {
            u_alpha: cmd.u_alpha,
            u_beta: cmd.u_beta,
            u_gamma: cmd.u_gamma,
            u_z: cmd.u_z,
        };
        let step = ctrl
            .step(&state.position, &u, &mut self.next)
            .map_err(|e| e.to_string())?;
        let now = ctx.now_ns();
        if let Some(f) = &step.fault {
            if !self.reported_fault {
                ctx.warn(&format!("holding: {f}"));
                self.reported_fault = true;
            }
        } else {
            self.reported_fault = false;
        }
        trocar_plugin_support::send_positions(ctx, ports::joint_command, now, &self.next)?;
        let (m, of) = step.path_position.unwrap_or((0, 0));
        #[allow(clippy::cast_precision_loss)]
        let mut metrics = self.metrics.refill(now);
        metrics.push("error", step.report.error_norm);
        metrics.push("error_to_commanded", step.error_to_commanded);
        metrics.push("sigma_min_n", step.report.sigma_min);
        metrics.push("path_position", m as f64);
        metrics.push("path_length", of as f64);
        metrics.push("halted", if step.fault.is_some() { 1.0 } else { 0.0 });
        drop(metrics);
        ctx.write(ports::metrics, &self.metrics)
    }
}

export_plugin! {
    plugin: CameraRcm,
    name: "controller-camera-rcm",
    kind: Controller,
    ports: [
        input camera_command: CameraCommandMsg,
        input(feedback) joint_state: JointState,
        output joint_command: JointCommand,
        output metrics: Metrics,
    ],
    config: [
        gain: float, "gain K of the pose error (default 0.3 × rate_hz)", unit "1/s";
        interpolation_points: int, "interpolation points N between the current and the new pose (default 5)";
        interpolation_threshold: float, "error e_a below which the next interpolated reference is taken (default 0.01)";
        step_tolerance: float, "error below which a step is done (default 0.001)";
        singularity_threshold: float, "σ_min of N below which the controller holds (default 0.001)";
        evasion_gain: float = 0.0, "singularity evasion in the nullspace, gain of ∇(1/κ) (0 = off)";
    ],
}

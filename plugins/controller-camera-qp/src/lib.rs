//! `controller-camera-qp`: the constrained camera controller
//! (`trocar_control::qp`) as a plugin, with the same ports as
//! `controller-camera-rcm` so a workspace can swap one for the other.
//!
//! The RCM is the effector pose at the robot's `initial_joints` (so that a
//! restarted controller keeps the same trocar). Configuration,
//! with defaults: `gain` (η, 1/s; 30), `damping` (λ; 1e-4), `rcm_radius`
//! (m; 5e-4), `vfi_gain` (η_d, 1/s; 10). When the QP is infeasible the arm
//! holds (the last command is repeated) and `metrics.halted` is 1.

use serde::Deserialize;
use trocar_control::qp::{QpConfig, QpController};
use trocar_control::rcm::CameraCommand;
use trocar_dq::UnitDualQuaternion;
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
    damping: Option<f64>,
    rcm_radius: Option<f64>,
    vfi_gain: Option<f64>,
}

/// The plugin.
#[derive(Debug)]
pub struct CameraQp {
    chain: SerialChain,
    config: QpConfig,
    ctrl: Option<(QpController, UnitDualQuaternion)>,
    initial: Vec<f64>,
    /// The registered trocar and its largest offset from the start pose.
    trocar: Option<([f64; 3], f64)>,
    next: Vec<f64>,
    warned: bool,
}

impl Plugin for CameraQp {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "controller-camera-qp")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let d = QpConfig::default();
        let config = QpConfig {
            objective: d.objective,
            solver: d.solver,
            gain: c.gain.unwrap_or(d.gain),
            damping: c.damping.unwrap_or(d.damping),
            period: c.run.period(),
            rcm_radius: c.rcm_radius.unwrap_or(d.rcm_radius),
            vfi_gain: c.vfi_gain.unwrap_or(d.vfi_gain),
            tip_regions: Vec::new(),
            clearances: Vec::new(),
        };
        // Validate now, before anything moves (a trocar the arm is not at
        // too).
        let trocar = trocar_plugin_support::registered_trocar(&robot)?;
        let probe = QpController::new(chain.clone(), &robot.initial_joints, config.clone())
            .map_err(|e| e.to_string())?;
        if let Some((p, max)) = trocar {
            probe.with_rcm_point(p, max).map_err(|e| e.to_string())?;
        }
        Ok(Self {
            trocar,
            next: vec![0.0; chain.dof()],
            initial: robot.initial_joints,
            chain,
            config,
            ctrl: None,
            warned: false,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let Some(state) = ctx.read(ports::joint_state)?.latest() else {
            return Ok(());
        };
        trocar_plugin_support::check_joint_count(&state, self.chain.dof())?;
        let (ctrl, x_rcm) = match &mut self.ctrl {
            Some(c) => c,
            None => {
                let mut x_rcm = self.chain.fkm(&self.initial).map_err(|e| e.to_string())?;
                let mut c =
                    QpController::new(self.chain.clone(), &self.initial, self.config.clone())
                        .map_err(|e| e.to_string())?;
                // A registered trocar: the start orientation about it.
                if let Some((p, max)) = self.trocar {
                    c = c.with_rcm_point(p, max).map_err(|e| e.to_string())?;
                    x_rcm = UnitDualQuaternion::from_rotation_translation(x_rcm.rotation(), p);
                }
                self.ctrl.insert((c, x_rcm))
            }
        };
        let Some(cmd) = ctx.read(ports::camera_command)?.latest() else {
            return Ok(());
        };
        let u = CameraCommand {
            u_alpha: cmd.u_alpha,
            u_beta: cmd.u_beta,
            u_gamma: cmd.u_gamma,
            u_z: cmd.u_z,
        };
        let xd = (*x_rcm * u.motion()).renormalize();
        let (halted, error) = match ctrl.step(&state.position, &xd, &mut self.next) {
            Ok(s) => {
                self.warned = false;
                (0.0, s.error)
            }
            Err(e) => {
                if !self.warned {
                    ctx.warn(&e.to_string());
                    self.warned = true;
                }
                self.next.copy_from_slice(&state.position);
                (1.0, f64::NAN)
            }
        };
        let now = ctx.now_ns();
        trocar_plugin_support::send_positions(ctx, ports::joint_command, now, &self.next)?;
        let mut values = vec![("halted".to_string(), halted)];
        if error.is_finite() {
            values.push(("error".into(), error));
        }
        ctx.write(
            ports::metrics,
            &Metrics {
                time_ns: now,
                values,
            },
        )
    }
}

export_plugin! {
    plugin: CameraQp,
    name: "controller-camera-qp",
    kind: Controller,
    ports: [
        input camera_command: CameraCommandMsg,
        input(feedback) joint_state: JointState,
        output joint_command: JointCommand,
        output metrics: Metrics,
    ],
    config: [
        gain: float, "η, gain of the pose error (default 30)", unit "1/s";
        damping: float, "damping of the joint velocities in the QP (default 1e-4)";
        rcm_radius: float, "radius of the RCM's vector-field inequality (default 5e-4)", unit "m";
        vfi_gain: float, "η_d, gain of the vector-field inequality (default 10)", unit "1/s";
    ],
}

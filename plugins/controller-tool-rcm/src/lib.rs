//! `controller-tool-rcm`: an instrument through its own trocar, teleoperated
//! in the endoscope image (`trocar_control::tool::ToolTeleop`) and driven by
//! the RCM controller of `trocar_control::rcm` (constrained interpolation,
//! control law 3.3).
//!
//! Ports: in `tool_command` (ToolCommand: the hand, clutch on bit 0), in
//! `joint_state` (its arm), in `camera_state` (the camera arm's JointState:
//! the image frame is the camera arm's effector); out `joint_command`, out
//! `metrics` (RCM error, tip target and tip error, engaged, grip), out
//! `gripper` (GripperCommand: the hand's grip, 0 closed … 1 open, at
//! `gripper_speed`; bind it to the driver's `gripper` input — an actuator
//! command, so it goes through the robot's supervisor like the joints).
//!
//! Configuration, with defaults: `camera` (the camera robot's name,
//! required), `scale` (0.3 tip m per hand m), `insertion` (m past the
//! trocar the tip goes to at start; 0.05), `min_depth` (0.01), `max_depth`
//! (0.25), `max_tilt` (1.0 rad), `device_to_image` (3×3, the Omega 7's by
//! default), `gain` (K per second; 0.3 × rate), `interpolation_points` (5),
//! `interpolation_threshold` (0.01), `step_tolerance` (0.001),
//! `gripper_speed` (opening fraction per second, 2.0). The
//! trocar is the arm's effector at its `initial_joints` (as for the
//! camera), in the room frame of the robot's `base`.

use serde::Deserialize;
use trocar_control::rcm::{RcmController, rcm_error};
use trocar_control::tool::{Hand, ToolMapping, ToolTeleop};
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{GripperCommand, JointCommand, JointState, Metrics, ToolCommand};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    camera: Option<String>,
    scale: Option<f64>,
    insertion: Option<f64>,
    min_depth: Option<f64>,
    max_depth: Option<f64>,
    max_tilt: Option<f64>,
    device_to_image: Option<[[f64; 3]; 3]>,
    gain: Option<f64>,
    interpolation_points: Option<usize>,
    interpolation_threshold: Option<f64>,
    step_tolerance: Option<f64>,
    gripper_speed: Option<f64>,
}

/// The plugin.
#[derive(Debug)]
pub struct ToolRcm {
    chain: SerialChain,
    camera: SerialChain,
    ctrl: RcmController,
    teleop: ToolTeleop,
    next: Vec<f64>,
    p_rcm: [f64; 3],
    rcm_max: f64,
    tip_max: f64,
    gripper_speed: f64,
}

impl Plugin for ToolRcm {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "controller-tool-rcm")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let camera_name = c.camera.ok_or_else(|| {
            "controller-tool-rcm needs `camera = \"<robot>\"`: the robot holding the endoscope whose image the surgeon sees".to_string()
        })?;
        let cam = c.run.robots.get(&camera_name).ok_or_else(|| {
            format!(
                "camera = \"{camera_name}\": no such robot (robots: {})",
                c.run.robots.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })?;
        if camera_name == robot.name {
            return Err("camera: the instrument's own arm cannot be the camera".into());
        }
        let camera = trocar_plugin_support::load_chain(cam)?;
        let config = trocar_plugin_support::RcmSettings {
            gain: c.gain,
            interpolation_points: c.interpolation_points,
            interpolation_threshold: c.interpolation_threshold,
            step_tolerance: c.step_tolerance,
            singularity_threshold: None,
        }
        .config(&c.run);
        let mut ctrl = RcmController::new(chain.clone(), &robot.initial_joints, config)
            .map_err(|e| e.to_string())?;
        // A registered trocar is the RCM (and the teleoperation's pivot)
        // instead of the start pose; refused if the arm does not start at it.
        if let Some((p, max)) = trocar_plugin_support::registered_trocar(&robot)? {
            ctrl = ctrl.with_rcm_point(p, max).map_err(|e| e.to_string())?;
        }
        let dm = ToolMapping::default();
        let mapping = ToolMapping {
            scale: c.scale.unwrap_or(dm.scale),
            device_to_image: c.device_to_image.unwrap_or(dm.device_to_image),
            min_depth: c.min_depth.unwrap_or(dm.min_depth),
            max_depth: c.max_depth.unwrap_or(dm.max_depth),
            max_tilt: c.max_tilt.unwrap_or(dm.max_tilt),
        };
        let x_rcm = ctrl.rcm_pose();
        let teleop = ToolTeleop::new(mapping, x_rcm, c.insertion.unwrap_or(0.05))
            .map_err(|e| e.to_string())?;
        let gripper_speed = c.gripper_speed.unwrap_or(2.0);
        if !(gripper_speed.is_finite() && gripper_speed >= 0.0) {
            return Err(format!(
                "gripper_speed = {gripper_speed}: must be ≥ 0 (opening fraction per second)"
            ));
        }
        Ok(Self {
            gripper_speed,
            next: vec![0.0; chain.dof()],
            p_rcm: x_rcm.translation(),
            rcm_max: 0.0,
            tip_max: 0.0,
            chain,
            camera,
            ctrl,
            teleop,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let Some(state) = ctx.read(ports::joint_state)?.latest() else {
            return Ok(()); // No arm yet.
        };
        let Some(cam) = ctx.read(ports::camera_state)?.latest() else {
            return Ok(()); // No camera yet: no image frame to move in.
        };
        if state.position.len() != self.chain.dof() || cam.position.len() != self.camera.dof() {
            return Err(format!(
                "joint states with {} and {} joints for a {}-joint arm and a {}-joint camera arm",
                state.position.len(),
                cam.position.len(),
                self.chain.dof(),
                self.camera.dof()
            ));
        }
        let x_cam = self.camera.fkm(&cam.position).map_err(|e| e.to_string())?;
        let hand = ctx
            .read(ports::tool_command)?
            .latest()
            .map(|t| Hand {
                position: t.position,
                roll: t.roll,
                grip: t.grip,
                clutch: t.buttons & 1 == 1,
            })
            .unwrap_or_default();
        let u = self.teleop.step(&hand, &x_cam).map_err(|e| e.to_string())?;
        let step = self
            .ctrl
            .step(&state.position, &u, &mut self.next)
            .map_err(|e| e.to_string())?;
        let now = ctx.now_ns();
        trocar_plugin_support::send_positions(ctx, ports::joint_command, now, &self.next)?;
        let x = self.chain.fkm(&state.position).map_err(|e| e.to_string())?;
        let tip = x.translation();
        let want = self.teleop.tip_target();
        let tip_error =
            ((tip[0] - want[0]).powi(2) + (tip[1] - want[1]).powi(2) + (tip[2] - want[2]).powi(2))
                .sqrt();
        let rcm = rcm_error(&x, self.p_rcm);
        self.rcm_max = self.rcm_max.max(rcm);
        self.tip_max = self.tip_max.max(tip_error);
        ctx.write(
            ports::metrics,
            &Metrics {
                time_ns: now,
                values: vec![
                    ("rcm_error_m".into(), rcm),
                    ("rcm_error_max_m".into(), self.rcm_max),
                    ("tip_error_m".into(), tip_error),
                    ("tip_error_max_m".into(), self.tip_max),
                    ("tip_target_x_m".into(), want[0]),
                    ("tip_target_y_m".into(), want[1]),
                    ("tip_target_z_m".into(), want[2]),
                    (
                        "engaged".into(),
                        if self.teleop.engaged() { 1.0 } else { 0.0 },
                    ),
                    ("grip".into(), self.teleop.grip()),
                    (
                        "halted".into(),
                        if step.fault.is_some() { 1.0 } else { 0.0 },
                    ),
                ],
            },
        )?;
        ctx.write(
            ports::gripper,
            &GripperCommand {
                time_ns: now,
                opening: self.teleop.grip(),
                speed: self.gripper_speed,
            },
        )
    }
}

export_plugin! {
    plugin: ToolRcm,
    name: "controller-tool-rcm",
    kind: Controller,
    ports: [
        input tool_command: ToolCommand,
        input(feedback) joint_state: JointState,
        input camera_state: JointState,
        output joint_command: JointCommand,
        output metrics: Metrics,
        output gripper: GripperCommand,
    ],
    config: [
        camera: required string, "the camera robot whose image frame the hand moves in";
        scale: float, "hand motion to tip motion (default 0.3)";
        insertion: float = 0.05, "depth the tip is inserted to first", unit "m";
        min_depth: float, "shallowest tip depth past the trocar (default 0.01)", unit "m";
        max_depth: float, "deepest tip depth past the trocar (default 0.25)", unit "m";
        max_tilt: float, "largest angle of the shaft from the trocar frame's axis (default 1.0)", unit "rad";
        device_to_image: any, "3×3 rotation from the hand device's axes to the image's";
        gain: float, "gain K of the pose error (default 0.3 × rate_hz)", unit "1/s";
        interpolation_points: int, "interpolation points N (default 5)";
        interpolation_threshold: float, "error e_a below which the next reference is taken (default 0.01)";
        step_tolerance: float, "error below which a step is done (default 0.001)";
        singularity_threshold: float, "σ_min of N below which the controller holds (default 0.001)";
        gripper_speed: float = 2.0, "jaw opening speed", unit "1/s";
    ],
}

#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

use serde::Deserialize;
use trocar_control::rcm::RcmConfig;
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig};

/// The robot of a `[robot]` table as a chain, placed in the room by its
/// `base`.
///
/// # Errors
/// The model's or the base's error, as text for the instance's `create`.
pub fn load_chain(robot: &RobotConfig) -> Result<SerialChain, String> {
    trocar_kinematics::load_robot_in_room(
        &robot.model,
        robot.base_link.as_deref(),
        robot.tip_link.as_deref(),
        robot.base.as_ref(),
    )
    .map_err(|e| e.to_string())
}

/// The registered trocar point of a robot (`trocar = { point = [x, y, z] }`
/// in the workspace, metres, the room's frame, as `trocar register trocar
/// --write` stores it) and how far from the start pose it may be, metres;
/// read by [`trocar_kinematics::registered_trocar`], as the supervisor reads
/// it.
///
/// # Errors
/// A `point` that is not three finite numbers, a bad `max_offset_mm`.
pub fn registered_trocar(robot: &RobotConfig) -> Result<Option<([f64; 3], f64)>, String> {
    trocar_kinematics::registered_trocar(robot.trocar.as_ref())
        .map(|t| t.map(|t| (t.point, t.max_offset_m)))
        .map_err(|e| format!("robot `{}`: {e}", robot.name))
}

/// Publishes `values` as a position JointCommand stamped `time_ns` on
/// output `port` (what every controller plugin sends its driver).
///
/// # Errors
/// The host's refusal, as text for the instance's fault.
pub fn send_positions(
    ctx: &trocar_plugin_api::Context<'_>,
    port: trocar_plugin_api::Output<trocar_plugin_api::msg::JointCommand>,
    time_ns: u64,
    values: &[f64],
) -> Result<(), String> {
    ctx.write(
        port,
        &trocar_plugin_api::msg::JointCommand {
            time_ns,
            mode: trocar_plugin_api::msg::CommandMode::Position,
            values: values.to_vec(),
        },
    )
}

/// Refuses a joint state whose length is not the robot's.
///
/// # Errors
/// "joint state with n joints for a m-joint robot", for the instance's fault.
pub fn check_joint_count(
    state: &trocar_plugin_api::msg::JointState,
    dof: usize,
) -> Result<(), String> {
    if state.position.len() == dof {
        Ok(())
    } else {
        Err(format!(
            "joint state with {} joints for a {dof}-joint robot",
            state.position.len()
        ))
    }
}

/// The RCM controller's settings as a plugin's configuration gives them;
/// flatten it into the plugin's `Config` (`#[serde(flatten)]`).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
pub struct RcmSettings {
    /// K per second (default 0.3 per iteration, i.e. 0.3 × rate).
    pub gain: Option<f64>,
    /// Interpolation points N (5).
    pub interpolation_points: Option<usize>,
    /// Interpolation threshold e_a (0.01).
    pub interpolation_threshold: Option<f64>,
    /// Step tolerance (0.001).
    pub step_tolerance: Option<f64>,
    /// Singularity threshold (0.001).
    pub singularity_threshold: Option<f64>,
}

impl RcmSettings {
    /// The controller configuration at the run's rate, defaults filled in
    /// (no singularity evasion).
    #[must_use]
    pub fn config(&self, run: &RunConfig) -> RcmConfig {
        self.config_at(run.period())
    }

    /// The controller configuration at control period `period` (s),
    /// defaults filled in (no singularity evasion): what
    /// [`RcmSettings::config`] gives a plugin, for tools that read a
    /// workspace without running it (`trocar plan`).
    #[must_use]
    pub fn config_at(&self, period: f64) -> RcmConfig {
        let d = RcmConfig::default();
        RcmConfig {
            gain: self.gain.unwrap_or(0.3 / period),
            period,
            interpolation_points: self.interpolation_points.unwrap_or(d.interpolation_points),
            interpolation_threshold: self
                .interpolation_threshold
                .unwrap_or(d.interpolation_threshold),
            step_tolerance: self.step_tolerance.unwrap_or(d.step_tolerance),
            singularity_threshold: self
                .singularity_threshold
                .unwrap_or(d.singularity_threshold),
            ..d
        }
    }
}

/// A simulated instrument jaw, for drivers that have no jaw model of their
/// own (`driver-sim`, `driver-mujoco`): it moves toward the commanded
/// opening (0 closed … 1 open) at the smaller of the command's speed and
/// its own fastest speed; speed 0 stands it where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct SimJaw {
    /// (commanded opening, speed, actual opening), once commanded.
    grip: Option<(f64, f64, f64)>,
    max_speed: f64,
}

impl SimJaw {
    /// A jaw whose fastest speed is `max_speed` (opening fraction per
    /// second; the `gripper_speed` of a driver's config, default 2).
    ///
    /// # Errors
    /// A speed that is not a positive number.
    pub fn new(max_speed: Option<f64>) -> Result<Self, String> {
        let max_speed = max_speed.unwrap_or(2.0);
        if !(max_speed.is_finite() && max_speed > 0.0) {
            return Err(format!("gripper_speed = {max_speed}: must be > 0"));
        }
        Ok(Self {
            grip: None,
            max_speed,
        })
    }

    /// Takes a (supervised) jaw command.
    pub fn command(&mut self, g: &trocar_plugin_api::msg::GripperCommand) {
        let actual = self.grip.map_or(0.0, |(_, _, a)| a);
        let speed = g.speed.clamp(0.0, self.max_speed);
        self.grip = Some((g.opening.clamp(0.0, 1.0), speed, actual));
    }

    /// One period of `period` s: the jaw's state stamped `time_ns`, once
    /// it has been commanded.
    pub fn step(
        &mut self,
        period: f64,
        time_ns: u64,
    ) -> Option<trocar_plugin_api::msg::GripperState> {
        let (want, speed, actual) = self.grip.as_mut()?;
        let step = *speed * period;
        let moved = (*want - *actual).clamp(-step, step);
        *actual += moved;
        Some(trocar_plugin_api::msg::GripperState {
            time_ns,
            opening: *actual,
            velocity: moved / period,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::SimJaw;
    use trocar_plugin_api::msg::GripperCommand;

    fn cmd(opening: f64, speed: f64) -> GripperCommand {
        GripperCommand {
            time_ns: 0,
            opening,
            speed,
        }
    }

    #[test]
    fn a_jaw_moves_at_most_at_its_speed_stands_at_zero_and_refuses_a_bad_one() {
        let mut jaw = SimJaw::new(Some(1.0)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(jaw.step(0.1, 0), None, "nothing before the first command");
        // Commanded faster than it may: 1 /s, so 0.1 per 0.1 s step.
        jaw.command(&cmd(1.0, 5.0));
        let s = jaw.step(0.1, 7).unwrap_or_else(|| panic!("commanded"));
        assert!((s.opening - 0.1).abs() < 1e-12 && (s.velocity - 1.0).abs() < 1e-12);
        assert_eq!(s.time_ns, 7);
        // Speed 0: it stands where it is.
        jaw.command(&cmd(0.0, 0.0));
        let s = jaw.step(0.1, 8).unwrap_or_else(|| panic!("commanded"));
        assert!((s.opening - 0.1).abs() < 1e-12 && s.velocity == 0.0);
        // Openings outside 0 … 1 are clamped.
        jaw.command(&cmd(-3.0, 1.0));
        for _ in 0..5 {
            let _ = jaw.step(0.1, 9);
        }
        let s = jaw.step(0.1, 9).unwrap_or_else(|| panic!("commanded"));
        assert!(s.opening.abs() < 1e-12, "{}", s.opening);
        assert!(SimJaw::new(Some(0.0)).is_err() && SimJaw::new(Some(f64::NAN)).is_err());
    }
}

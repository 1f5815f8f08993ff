//! The tables the host adds to every instance's configuration (see
//! `docs/workspace.md`): `[run]` always, `[robot]` when the instance works
//! on a robot. Plugins read them with [`parse`].

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;
use serde::de::DeserializeOwned;

/// `[run]`: facts about the run.
#[derive(Debug, Clone, Deserialize)]
pub struct RunConfig {
    /// Workspace name.
    pub workspace: String,
    /// This instance's name.
    pub instance: String,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// The run's log directory.
    pub dir: PathBuf,
    /// The workspace file's directory (relative paths in a configuration
    /// are relative to it).
    pub workspace_dir: PathBuf,
    /// Input port → the key it is bound to.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// The workspace file (absolute), for logs that describe their run.
    #[serde(default)]
    pub workspace_file: Option<PathBuf>,
    /// Every robot model file of the workspace (absolute).
    #[serde(default)]
    pub robot_models: Vec<PathBuf>,
    /// `"simulated"` or `"wall"`: a sink may wait for its writer on the
    /// simulated clock (nothing real is waiting), never on the wall clock.
    #[serde(default)]
    pub clock: Option<String>,
    /// Every robot of the workspace by name (for plugins that use another
    /// robot's pose, e.g. a tool controller following the camera).
    #[serde(default)]
    pub robots: BTreeMap<String, RobotConfig>,
    /// The run's planned length, s (`--duration`, else the workspace's
    /// `duration_s`, else 10 s); a run may still end earlier (a signal,
    /// a stop). For estimates such as a logger's CSV size.
    #[serde(default)]
    pub duration_s: Option<f64>,
}

impl RunConfig {
    /// Whether the run is on the simulated clock.
    #[must_use]
    pub fn simulated(&self) -> bool {
        self.clock.as_deref() != Some("wall")
    }
}

impl RunConfig {
    /// The control period, s.
    #[must_use]
    pub fn period(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// `[robot]`: the robot the instance works on.
#[derive(Debug, Clone, Deserialize)]
pub struct RobotConfig {
    /// Robot name.
    pub name: String,
    /// Model file (absolute).
    pub model: PathBuf,
    /// URDF base link.
    pub base_link: Option<String>,
    /// URDF tip link.
    pub tip_link: Option<String>,
    /// Joint values at start.
    pub initial_joints: Vec<f64>,
    /// Where the robot stands in the room (a frame table:
    /// `translation`, `rpy` or `axis` + `angle`); see
    /// `trocar_kinematics::load_robot_in_room`.
    pub base: Option<toml::Table>,
    /// Its trocar, as the workspace gives it.
    pub trocar: Option<toml::Table>,
}

impl RobotConfig {
    /// The robot an instance of `plugin` needs, or the error that tells the
    /// user how to give it one.
    ///
    /// # Errors
    /// When the instance has no `robot`.
    pub fn required(robot: Option<Self>, plugin: &str) -> Result<Self, String> {
        robot.ok_or_else(|| {
            format!("{plugin} needs a robot: set `robot = \"<name>\"` on the instance")
        })
    }
}

/// Parses an instance's configuration text into `T` (which typically has a
/// `run: RunConfig` and maybe a `robot: RobotConfig` field, plus its own).
///
/// # Errors
/// The TOML error, with the offending key where TOML names it.
pub fn parse<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    toml::from_str(text).map_err(|e| format!("configuration: {}", e.message()))
}

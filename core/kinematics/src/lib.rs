#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod chain;
pub mod distance;
mod error;
mod jacobian;
mod manipulability;
mod model_file;
mod robot_file;
mod tool;
mod trocar;
mod urdf;

use std::path::Path;

pub use chain::{DEFAULT_RESOLUTION, Joint, JointKind, JointLimits, SerialChain};
pub use error::{Error, Result};
pub use jacobian::{
    Matrix6xX, Matrix8xX, frame_invariant_jacobian, frame_invariant_jacobian_into,
    rotation_jacobian, translation_jacobian, translation_jacobian_into,
};
pub use manipulability::Manipulability;
pub use model_file::{MAX_MODEL_BYTES, read_model};
pub use robot_file::{frame_from_table, load_robot_file, parse_robot_file};
pub use tool::{Tool, ToolKind, load_tool};
pub use trocar::{RegisteredTrocar, TROCAR_MAX_OFFSET_MM, registered_trocar};
pub use urdf::{UrdfSource, load_urdf, origin as urdf_origin, parse_urdf, urdf_source};

/// [`load_robot`], then places the robot in the room: `room_base` (a frame
/// table, see [`frame_from_table`]) goes before the model's own base.
///
/// # Errors
/// As [`load_robot`], and [`Error::RobotFile`] for a bad `room_base`.
pub fn load_robot_in_room(
    path: &Path,
    base: Option<&str>,
    tip: Option<&str>,
    room_base: Option<&toml::Table>,
) -> Result<SerialChain> {
    let mut chain = load_robot(path, base, tip)?;
    if let Some(t) = room_base {
        let room = frame_from_table(Path::new("the robot's base in the workspace"), t)?;
        chain.set_base(room * chain.base());
    }
    Ok(chain)
}

/// Loads a robot model by its file name: a `.urdf` (or `.xml`) file with the
/// optional `base`/`tip` links, or a trocar robot file (`.toml`, see
/// `docs/robot-files.md`), which names its own links.
///
/// # Errors
/// The errors of [`load_urdf`] or [`load_robot_file`]; a robot file with
/// `base`/`tip` given from outside is refused with [`Error::RobotFile`]
/// unless it is a URDF robot, because a DH chain has no links to name.
pub fn load_robot(path: &Path, base: Option<&str>, tip: Option<&str>) -> Result<SerialChain> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("urdf" | "xml") => load_urdf(path, base, tip),
        _ => {
            if base.is_some() || tip.is_some() {
                return Err(Error::RobotFile {
                    path: path.to_path_buf(),
                    line: 1,
                    column: 1,
                    message: "--base/--tip pick links of a URDF; a trocar robot file sets \
                              `base_link`/`tip_link` itself"
                        .into(),
                });
            }
            load_robot_file(path)
        }
    }
}

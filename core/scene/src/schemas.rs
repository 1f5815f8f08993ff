//! Foxglove's published JSON Schemas (`foxglove-schemas/`, MIT, from
//! `@foxglove/schemas` 2.1.0), for the channels of the messages trocar
//! writes: a log's readers then use Foxglove's own definitions.

/// `foxglove.FrameTransforms`.
pub const FRAME_TRANSFORMS: &str =
    include_str!("../foxglove-schemas/foxglove.FrameTransforms.json");
/// `foxglove.SceneUpdate`.
pub const SCENE_UPDATE: &str = include_str!("../foxglove-schemas/foxglove.SceneUpdate.json");
/// `foxglove.Log`.
pub const LOG: &str = include_str!("../foxglove-schemas/foxglove.Log.json");
/// `foxglove.JointStates`.
pub const JOINT_STATES: &str = include_str!("../foxglove-schemas/foxglove.JointStates.json");
/// `foxglove.RawImage`.
pub const RAW_IMAGE: &str = include_str!("../foxglove-schemas/foxglove.RawImage.json");
/// `foxglove.CompressedImage`.
pub const COMPRESSED_IMAGE: &str =
    include_str!("../foxglove-schemas/foxglove.CompressedImage.json");
/// `foxglove.CameraCalibration`.
pub const CAMERA_CALIBRATION: &str =
    include_str!("../foxglove-schemas/foxglove.CameraCalibration.json");

//! The robot as Foxglove draws it: for each joint state, a
//! `foxglove.FrameTransforms` message with the base, every link frame, the
//! effector (the endoscope's trocar mark) and the RCM pose (the effector pose
//! at the first joint state), all children of `world`.

use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::RobotConfig;
use trocar_plugin_api::msg::{JointState, Message};

/// The schema name Foxglove recognises.
pub const SCHEMA_NAME: &str = "foxglove.FrameTransforms";

/// The JSON Schema of `foxglove.FrameTransforms` (its fields as Foxglove
/// documents them: timestamp, parent/child frame ids, translation, rotation
/// as a quaternion x, y, z, w).
pub const SCHEMA: &str = r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#;

/// Link frames of one robot.
#[derive(Debug)]
pub struct Frames {
    /// The topic index whose JointState messages drive the frames.
    pub source: u32,
    chain: SerialChain,
    name: String,
    rcm: Option<UnitDualQuaternion>,
}

impl Frames {
    /// Frames of `robot`, from the JointState messages of `source`.
    ///
    /// # Errors
    /// When the robot model does not load.
    pub fn new(robot: &RobotConfig, source: u32) -> Result<Self, String> {
        let chain = trocar_plugin_support::load_chain(robot)?;
        Ok(Self {
            source,
            chain,
            name: robot.name.clone(),
            rcm: None,
        })
    }

    /// The FrameTransforms JSON for an encoded JointState, or `None` for
    /// anything else.
    pub fn transforms(&mut self, bytes: &[u8]) -> Option<String> {
        let s = JointState::decode(bytes).ok()?;
        let links = self.chain.link_frames(&s.position).ok()?;
        let effector = self.chain.fkm(&s.position).ok()?;
        let rcm = *self.rcm.get_or_insert(effector);
        let (sec, nsec) = (s.time_ns / 1_000_000_000, s.time_ns % 1_000_000_000);
        let mut buf = ryu::Buffer::new();
        let mut tf = |child: String, x: &UnitDualQuaternion| {
            let t = x.translation();
            let r = x.rotation();
            let mut f = |v: f64| buf.format_finite(v).to_string();
            format!(
                r#"{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"parent_frame_id":"world","child_frame_id":"{child}","translation":{{"x":{},"y":{},"z":{}}},"rotation":{{"x":{},"y":{},"z":{},"w":{}}}}}"#,
                f(t[0]),
                f(t[1]),
                f(t[2]),
                f(r.x),
                f(r.y),
                f(r.z),
                f(r.w)
            )
        };
        let mut items = vec![tf(format!("{}/base", self.name), &self.chain.base())];
        items.extend(
            links
                .iter()
                .enumerate()
                .map(|(i, x)| tf(format!("{}/link{}", self.name, i + 1), x)),
        );
        items.push(tf(format!("{}/effector", self.name), &effector));
        items.push(tf(format!("{}/rcm", self.name), &rcm));
        Some(format!(r#"{{"transforms":[{}]}}"#, items.join(",")))
    }
}

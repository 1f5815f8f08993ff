//! The robot as Foxglove draws it: for each joint state, a
//! `foxglove.FrameTransforms` message with the frame tree of the arm — the
//! base placed in `world` by its base pose, each link frame a child of the
//! one before (`base` → `link1` → … → `linkN` → `effector`, the endoscope's
//! trocar mark), so that Foxglove's 3D panel draws the skeleton — and the
//! RCM pose (the effector pose at the first joint state: the trocar point in
//! the room), a child of `world`.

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
        let mut tf = |parent: &str, child: &str, x: &UnitDualQuaternion| {
            let t = x.translation();
            let r = x.rotation();
            let mut f = |v: f64| buf.format_finite(v).to_string();
            format!(
                r#"{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"parent_frame_id":"{parent}","child_frame_id":"{child}","translation":{{"x":{},"y":{},"z":{}}},"rotation":{{"x":{},"y":{},"z":{},"w":{}}}}}"#,
                f(t[0]),
                f(t[1]),
                f(t[2]),
                f(r.x),
                f(r.y),
                f(r.z),
                f(r.w)
            )
        };
        // Each frame relative to its parent: parent⁻¹ · frame (world poses
        // from the chain).
        let base = self.chain.base();
        let mut parent = (format!("{}/base", self.name), base);
        let mut items = vec![tf("world", &parent.0, &base)];
        for (i, x) in links.iter().enumerate() {
            let name = format!("{}/link{}", self.name, i + 1);
            items.push(tf(&parent.0, &name, &(parent.1.inverse() * *x)));
            parent = (name, *x);
        }
        items.push(tf(
            &parent.0,
            &format!("{}/effector", self.name),
            &(parent.1.inverse() * effector),
        ));
        items.push(tf("world", &format!("{}/rcm", self.name), &rcm));
        Some(format!(r#"{{"transforms":[{}]}}"#, items.join(",")))
    }
}

//! The robots as Foxglove draws them, derived in the writer thread from
//! each drawn robot's JointState messages:
//!
//! - `/tf` (`foxglove.FrameTransforms`): the frame tree of the arm — the
//!   base placed in `world` by its base pose, each link frame a child of
//!   the one before (`base` → `link1` → … → `linkN` → `effector`, the
//!   endoscope's trocar mark) — and the RCM pose (the effector pose at the
//!   first joint state: the trocar point in the room), a child of `world`;
//!   for an endoscope, its camera (`<robot>/camera`, x right, y down, z
//!   forward: the frame of its images), a child of the effector;
//! - `/scene` (`foxglove.SceneUpdate`): the robot's body (trocar-scene's
//!   links, housings, shaft, and the abdominal wall at the trocar), fixed
//!   in those frames, sent at the first joint state and then once a second
//!   of run time (so that a player that seeks finds it), and at every joint
//!   state the shaft's RCM error as a line in `world`;
//! - `/<robot>/joint_states` (`foxglove.JointStates`): the joint values
//!   with the model's joint names (the wire's JointState carries none: the
//!   names cost nothing here, off the control loop).

use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::RobotConfig;
use trocar_plugin_api::msg::{JointState, Message};
use trocar_scene::body::{Dims, Part, Role, robot_body};
use trocar_scene::urdf_body::{Mesh, urdf_body};
use trocar_scene::{foxglove, schemas};

/// One derived message: its topic name, schema and JSON.
#[derive(Debug)]
pub struct Derived {
    /// The MCAP topic.
    pub topic: Topic,
    /// Schema name (`foxglove.…`).
    pub schema: &'static str,
    /// Its JSON Schema.
    pub schema_json: &'static str,
    /// The message.
    pub text: String,
}

/// Where a derived message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `/tf`.
    Tf,
    /// `/scene`.
    Scene,
    /// `/<robot>/joint_states` of the drawn robot with this index.
    Joints(u32),
}

/// How often the body is sent again, ns of run time.
const BODY_EVERY_NS: u64 = 1_000_000_000;

/// The body drawn for `robot`: a URDF robot's own visuals when it has
/// some and every mesh of them is found (else, with a warning naming the
/// first missing mesh, the generated body), a DH robot's generated body;
/// and either way the tool's shaft and tip and the wall at the trocar.
fn body(
    robot: &RobotConfig,
    chain: &SerialChain,
    tool: Option<&trocar_kinematics::Tool>,
) -> Result<(Vec<Part>, Vec<Mesh>), String> {
    let generated = robot_body(chain, tool, &Dims::default());
    let source = trocar_kinematics::urdf_source(
        &robot.model,
        robot.base_link.as_deref(),
        robot.tip_link.as_deref(),
    )
    .map_err(|e| e.to_string())?;
    let Some(source) = source else {
        return Ok((generated, Vec::new()));
    };
    let visuals = urdf_body(&source, chain).map_err(|e| e.to_string())?;
    if visuals.parts.is_empty() && visuals.missing.is_empty() {
        return Ok((generated, Vec::new()));
    }
    if let Some(first) = visuals.missing.first() {
        eprintln!(
            "sink-logger: {}: {} of the URDF's meshes cannot be drawn ({first}{}); drawing the generated body instead — set TROCAR_PACKAGE_PATH to the directory that holds the meshes' package",
            robot.name,
            visuals.missing.len(),
            if visuals.missing.len() > 1 {
                ", …"
            } else {
                ""
            }
        );
        return Ok((generated, Vec::new()));
    }
    let mut parts = visuals.parts;
    parts.extend(
        generated
            .into_iter()
            .filter(|p| matches!(p.role, Role::Shaft | Role::Tip | Role::Wall | Role::Port)),
    );
    Ok((parts, visuals.meshes))
}

/// One drawn robot.
#[derive(Debug)]
pub struct Frames {
    /// The topic index whose JointState messages drive the frames.
    pub source: u32,
    /// This robot's index among the drawn ones.
    pub index: u32,
    chain: SerialChain,
    /// The robot's name (its frames' prefix).
    pub name: String,
    names: Vec<String>,
    parts: Vec<Part>,
    /// The meshes of a URDF robot's visuals.
    meshes: Vec<Mesh>,
    /// How often the body is sent again, ns.
    body_every_ns: u64,
    rcm: Option<UnitDualQuaternion>,
    /// Whether the RCM error line is drawn (a robot holding a tool: its
    /// trocar is the effector's place at the start, the shaft along z).
    rcm_line: bool,
    /// An endoscope's camera on the shaft (`<robot>/camera`, a child of
    /// the effector: the frame of its images).
    camera: Option<UnitDualQuaternion>,
    body_sent_ns: Option<u64>,
}

impl Frames {
    /// Frames of `robot`, from the JointState messages of `source`.
    ///
    /// # Errors
    /// When the robot model (or its `[tool]`) does not load.
    pub fn new(robot: &RobotConfig, source: u32, index: u32) -> Result<Self, String> {
        let chain = trocar_plugin_support::load_chain(robot)?;
        let tool = trocar_kinematics::load_tool(&robot.model).map_err(|e| e.to_string())?;
        let (parts, meshes) = body(robot, &chain, tool.as_ref())?;
        Ok(Self {
            // Meshes weigh: the body goes again every 10 s instead of 1 s.
            body_every_ns: if meshes.is_empty() {
                BODY_EVERY_NS
            } else {
                10 * BODY_EVERY_NS
            },
            meshes,
            source,
            index,
            names: chain.joints().iter().map(|j| j.name.clone()).collect(),
            rcm_line: tool.is_some(),
            camera: tool
                .filter(|t| t.kind == trocar_kinematics::ToolKind::Endoscope)
                .map(|t| trocar_scene::camera::camera_on_shaft(&t)),
            chain,
            name: robot.name.clone(),
            parts,
            rcm: None,
            body_sent_ns: None,
        })
    }

    /// The messages derived from an encoded JointState (none for anything
    /// else, or a state of the wrong size), stamped `epoch_ns` after its
    /// time (the run's start on the wall clock, else 0).
    pub fn derive(&mut self, bytes: &[u8], epoch_ns: u64) -> Vec<Derived> {
        let Ok(mut s) = JointState::decode(bytes) else {
            return Vec::new();
        };
        s.time_ns = s.time_ns.saturating_add(epoch_ns);
        let Ok(links) = self.chain.link_frames(&s.position) else {
            return Vec::new();
        };
        let Ok(effector) = self.chain.fkm(&s.position) else {
            return Vec::new();
        };
        let rcm = *self.rcm.get_or_insert(effector);
        let mut out = vec![Derived {
            topic: Topic::Tf,
            schema: "foxglove.FrameTransforms",
            schema_json: schemas::FRAME_TRANSFORMS,
            text: self.transforms(s.time_ns, &links, &effector, &rcm),
        }];
        let due = self
            .body_sent_ns
            .is_none_or(|t| s.time_ns >= t.saturating_add(self.body_every_ns));
        if due {
            self.body_sent_ns = Some(s.time_ns);
            out.push(Derived {
                topic: Topic::Scene,
                schema: foxglove::SCENE_UPDATE,
                schema_json: schemas::SCENE_UPDATE,
                text: foxglove::body_update(&self.name, &self.parts, &self.meshes, s.time_ns),
            });
        }
        if self.rcm_line {
            out.push(Derived {
                topic: Topic::Scene,
                schema: foxglove::SCENE_UPDATE,
                schema_json: schemas::SCENE_UPDATE,
                text: foxglove::rcm_error_update(
                    &self.name,
                    rcm.translation(),
                    &effector,
                    s.time_ns,
                ),
            });
        }
        out.push(Derived {
            topic: Topic::Joints(self.index),
            schema: foxglove::JOINT_STATES,
            schema_json: schemas::JOINT_STATES,
            text: foxglove::joint_states(&self.names, &s.position, &s.velocity, s.time_ns),
        });
        out
    }

    /// The FrameTransforms JSON (written with `format!`: this one is sent
    /// at every joint state and is the largest; ryu's shortest forms).
    fn transforms(
        &self,
        time_ns: u64,
        links: &[UnitDualQuaternion],
        effector: &UnitDualQuaternion,
        rcm: &UnitDualQuaternion,
    ) -> String {
        let (sec, nsec) = (time_ns / 1_000_000_000, time_ns % 1_000_000_000);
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
            &(parent.1.inverse() * *effector),
        ));
        if let Some(c) = &self.camera {
            items.push(tf(
                &format!("{}/effector", self.name),
                &format!("{}/camera", self.name),
                c,
            ));
        }
        items.push(tf("world", &format!("{}/rcm", self.name), rcm));
        format!(r#"{{"transforms":[{}]}}"#, items.join(","))
    }
}

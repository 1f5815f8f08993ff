//! Foxglove's scene messages as JSON: `foxglove.SceneUpdate` with the
//! robot's body ([`crate::body`]) and the shaft's RCM error, and
//! `foxglove.JointStates` with the model's joint names. Field names and
//! required fields follow Foxglove's published schemas
//! (`foxglove-schemas/`, the same files the tests validate against); the
//! messages are built with serde, not by hand.

use serde::Serialize;
use trocar_dq::{Quaternion, UnitDualQuaternion};

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;

use crate::body::{Frame, Part, Role, Shape};
use crate::urdf_body::Mesh;

/// A time as Foxglove writes it.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds, below 10⁹.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds.
    #[must_use]
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: u32::try_from(ns % 1_000_000_000).unwrap_or(0),
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from(v: [f64; 3]) -> Self {
        Self {
            x: v[0],
            y: v[1],
            z: v[2],
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Orientation {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

impl From<Quaternion> for Orientation {
    fn from(q: Quaternion) -> Self {
        Self {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Pose {
    position: Vector3,
    orientation: Orientation,
}

impl From<&UnitDualQuaternion> for Pose {
    fn from(x: &UnitDualQuaternion) -> Self {
        Self {
            position: x.translation().into(),
            orientation: x.rotation().into(),
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

impl From<[f64; 4]> for Color {
    fn from(c: [f64; 4]) -> Self {
        Self {
            r: c[0],
            g: c[1],
            b: c[2],
            a: c[3],
        }
    }
}

#[derive(Debug, Serialize)]
struct Cylinder {
    pose: Pose,
    size: Vector3,
    bottom_scale: f64,
    top_scale: f64,
    color: Color,
}

#[derive(Debug, Serialize)]
struct Sphere {
    pose: Pose,
    size: Vector3,
    color: Color,
}

#[derive(Debug, Serialize)]
struct Cube {
    pose: Pose,
    size: Vector3,
    color: Color,
}

#[derive(Debug, Serialize)]
struct Model {
    pose: Pose,
    scale: Vector3,
    color: Color,
    override_color: bool,
    url: String,
    media_type: String,
    /// The file's bytes, base64 (JSON's form of `bytes`).
    data: String,
}

#[derive(Debug, Serialize)]
struct Line {
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vector3>,
    color: Color,
    colors: Vec<Color>,
    indices: Vec<u32>,
}

#[derive(Debug, Serialize)]
struct Text {
    pose: Pose,
    billboard: bool,
    font_size: f64,
    scale_invariant: bool,
    color: Color,
    text: String,
}

#[derive(Debug, Serialize)]
struct KeyValue {
    key: String,
    value: String,
}

/// Primitive lists Foxglove requires and trocar leaves empty.
type None_ = Vec<serde_json::Value>;

#[derive(Debug, Serialize)]
struct Entity {
    timestamp: Time,
    frame_id: String,
    id: String,
    lifetime: Time,
    frame_locked: bool,
    metadata: Vec<KeyValue>,
    arrows: None_,
    cubes: Vec<Cube>,
    spheres: Vec<Sphere>,
    cylinders: Vec<Cylinder>,
    lines: Vec<Line>,
    triangles: None_,
    texts: Vec<Text>,
    models: Vec<Model>,
}

impl Entity {
    fn new(timestamp: Time, frame_id: String, id: String) -> Self {
        Self {
            timestamp,
            frame_id,
            id,
            lifetime: Time { sec: 0, nsec: 0 },
            frame_locked: true,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

#[derive(Debug, Serialize)]
struct SceneUpdate {
    deletions: None_,
    entities: Vec<Entity>,
}

/// The schema name of [`body_update`] and [`rcm_error_update`].
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";

/// The schema name of [`joint_states`].
pub const JOINT_STATES: &str = "foxglove.JointStates";

/// A `foxglove.SceneUpdate` with the body of `robot`: one entity per frame
/// that has parts (id `<robot>/<frame>`, fixed in that frame, so Foxglove
/// moves it with `/tf`; lifetime 0: it stays until replaced). `meshes` are
/// those the parts' [`Shape::Mesh`] index (embedded, base64).
#[must_use]
pub fn body_update(robot: &str, parts: &[Part], meshes: &[Mesh], time_ns: u64) -> String {
    let time = Time::from_ns(time_ns);
    let mut entities: Vec<(Frame, Entity)> = Vec::new();
    for p in parts {
        let i = match entities.iter().position(|(f, _)| *f == p.frame) {
            Some(i) => i,
            None => {
                let id = p.frame.id(robot);
                let mut e = Entity::new(time, id.clone(), format!("{id}/body"));
                e.metadata.push(KeyValue {
                    key: "robot".into(),
                    value: robot.into(),
                });
                entities.push((p.frame, e));
                entities.len() - 1
            }
        };
        let e = &mut entities[i].1;
        let color = Color::from(p.role.color());
        match p.shape {
            Shape::Cylinder {
                pose,
                length,
                diameter,
            } => e.cylinders.push(Cylinder {
                pose: (&pose).into(),
                size: [diameter, diameter, length].into(),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            }),
            Shape::Sphere { center, diameter } => e.spheres.push(Sphere {
                pose: (&UnitDualQuaternion::from_translation(center)).into(),
                size: [diameter; 3].into(),
                color,
            }),
            Shape::Cuboid { pose, size } => e.cubes.push(Cube {
                pose: (&pose).into(),
                size: size.into(),
                color,
            }),
            Shape::Mesh { pose, scale, mesh } => {
                if let Some(m) = meshes.get(mesh) {
                    e.models.push(Model {
                        pose: (&pose).into(),
                        scale: scale.into(),
                        color,
                        // The mesh's own materials win; one without any
                        // (an STL) takes `color`.
                        override_color: false,
                        url: String::new(),
                        media_type: m.media_type.to_string(),
                        data: BASE64.encode(&m.data),
                    });
                }
            }
        }
        if matches!(p.role, Role::Wall) {
            e.metadata.push(KeyValue {
                key: "what".into(),
                value: "abdominal wall at the trocar".into(),
            });
        }
    }
    to_json(&SceneUpdate {
        deletions: Vec::new(),
        entities: entities.into_iter().map(|(_, e)| e).collect(),
    })
}

/// A `foxglove.SceneUpdate` with the shaft's RCM error: a line in `world`
/// from the trocar point to the nearest point of the shaft's axis (through
/// the effector origin along its z), and its length in mm as a label.
/// Entity id `<robot>/rcm_error`, replaced by the next.
#[must_use]
pub fn rcm_error_update(
    robot: &str,
    trocar: [f64; 3],
    effector: &UnitDualQuaternion,
    time_ns: u64,
) -> String {
    let e = effector.translation();
    let d = effector.rotation().rotate([0.0, 0.0, 1.0]);
    let s = (0..3).map(|k| (trocar[k] - e[k]) * d[k]).sum::<f64>();
    let near = [e[0] + s * d[0], e[1] + s * d[1], e[2] + s * d[2]];
    let err = (0..3)
        .map(|k| (trocar[k] - near[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    let time = Time::from_ns(time_ns);
    let mut ent = Entity::new(time, "world".into(), format!("{robot}/rcm_error"));
    ent.frame_locked = false;
    let color = Color::from([1.0, 0.2, 0.1, 1.0]);
    ent.lines.push(Line {
        kind: 2, // LINE_LIST
        pose: (&UnitDualQuaternion::IDENTITY).into(),
        thickness: 4.0,
        scale_invariant: true,
        points: vec![trocar.into(), near.into()],
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    });
    let label = UnitDualQuaternion::from_translation([trocar[0], trocar[1], trocar[2] + 0.03]);
    ent.texts.push(Text {
        pose: (&label).into(),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color,
        text: format!("{robot}: RCM error {:.3} mm", err * 1e3),
    });
    ent.metadata.push(KeyValue {
        key: "rcm_error_m".into(),
        value: format!("{err:e}"),
    });
    to_json(&SceneUpdate {
        deletions: Vec::new(),
        entities: vec![ent],
    })
}

#[derive(Debug, Serialize)]
struct JointStateJson<'a> {
    name: &'a str,
    position: f64,
    velocity: f64,
}

#[derive(Debug, Serialize)]
struct JointStatesJson<'a> {
    timestamp: Time,
    joints: Vec<JointStateJson<'a>>,
}

/// A `foxglove.JointStates` naming each joint as the model does.
#[must_use]
pub fn joint_states(names: &[String], position: &[f64], velocity: &[f64], time_ns: u64) -> String {
    to_json(&JointStatesJson {
        timestamp: Time::from_ns(time_ns),
        joints: names
            .iter()
            .zip(position)
            .enumerate()
            .map(|(i, (name, &position))| JointStateJson {
                name,
                position,
                velocity: velocity.get(i).copied().unwrap_or(0.0),
            })
            .collect(),
    })
}

fn to_json<T: Serialize>(v: &T) -> String {
    // Serialising these structs cannot fail: no maps with non-string keys,
    // no custom serialisers; non-finite numbers become null, which the
    // schema check would report.
    serde_json::to_string(v).unwrap_or_default()
}

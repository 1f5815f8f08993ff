//! A URDF robot drawn with its own `<visual>`s: boxes, cylinders, spheres
//! (capsules as cylinders) and meshes, each fixed in the `/tf` frame of the
//! chain link it hangs from — the link itself when it is a movable joint's
//! child, else the nearest such link (or the base) above it through fixed
//! joints. Links off the chain (a hand's fingers) are drawn at their
//! joints' zero.
//!
//! Meshes are embedded in the scene (Foxglove's `ModelPrimitive` with the
//! file's bytes: the log stays whole when copied), found as ROS finds
//! them: a relative file name from the URDF's directory, `file://` as is,
//! and `package://<pkg>/<path>` in the directories of `TROCAR_PACKAGE_PATH`
//! and then `ROS_PACKAGE_PATH` (each a `:`-separated list; a directory
//! either is `<pkg>` or holds it), then the URDF's directory and its
//! parents. STL, COLLADA (`.dae`), glTF binary (`.glb`) and OBJ are
//! embedded; a mesh not found (or of another format) is reported in
//! [`UrdfBody::missing`], and the caller draws the generated body instead
//! (a robot with half its meshes would mislead more than a plain one).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{SerialChain, UrdfSource, urdf_origin};

use crate::Error;
use crate::body::{Frame, Part, Role, Shape};

/// A mesh file's contents, embedded in the scene.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mesh {
    /// Its media type (`model/stl`, `model/vnd.collada+xml`,
    /// `model/gltf-binary`, `model/obj`).
    pub media_type: &'static str,
    /// The file's bytes.
    pub data: Vec<u8>,
    /// The file name as the URDF gives it.
    pub source: String,
}

/// A URDF robot's body from its visuals.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UrdfBody {
    /// The parts (`Role::Visual`, in the URDF's colours).
    pub parts: Vec<Part>,
    /// The meshes the parts' `Shape::Mesh` index.
    pub meshes: Vec<Mesh>,
    /// Mesh files that could not be found or embedded, with why.
    pub missing: Vec<String>,
}

/// The most mesh bytes embedded for one robot (beyond, the generated body
/// is drawn: a scene is sent again every few seconds).
pub const MESH_BYTES_MAX: usize = 32 << 20;

fn media_type(path: &Path) -> Option<&'static str> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("stl") => Some("model/stl"),
        Some("dae") => Some("model/vnd.collada+xml"),
        Some("glb") => Some("model/gltf-binary"),
        Some("obj") => Some("model/obj"),
        _ => None,
    }
}

/// The directories `package://` names are looked up in.
#[must_use]
pub fn package_dirs(urdf: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for var in ["TROCAR_PACKAGE_PATH", "ROS_PACKAGE_PATH"] {
        if let Some(v) = std::env::var_os(var) {
            out.extend(std::env::split_paths(&v).filter(|p| !p.as_os_str().is_empty()));
        }
    }
    out.extend(
        urdf.parent()
            .into_iter()
            .flat_map(Path::ancestors)
            .map(Path::to_path_buf),
    );
    out
}

/// Where the mesh `name` of the URDF at `urdf` is, if it exists.
#[must_use]
pub fn resolve(name: &str, urdf: &Path, dirs: &[PathBuf]) -> Option<PathBuf> {
    if let Some(rest) = name.strip_prefix("package://") {
        let (pkg, rel) = rest.split_once('/')?;
        return dirs.iter().find_map(|d| {
            let inside = d.join(pkg).join(rel);
            let is_pkg = (d.file_name().and_then(|f| f.to_str()) == Some(pkg)).then(|| d.join(rel));
            [Some(inside), is_pkg]
                .into_iter()
                .flatten()
                .find(|p| p.is_file())
        });
    }
    let p = match name.strip_prefix("file://") {
        Some(abs) => PathBuf::from(abs),
        None => urdf.parent().unwrap_or(Path::new(".")).join(name),
    };
    p.is_file().then_some(p)
}

fn rgba(v: &urdf_rs::Visual, named: &HashMap<String, [f64; 4]>) -> [u8; 4] {
    let c = v.material.as_ref().and_then(|m| {
        m.color
            .as_ref()
            .map(|c| *c.rgba)
            .or_else(|| named.get(&m.name).copied())
    });
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "clamped to 0…255"
    )]
    c.unwrap_or([0.78, 0.80, 0.83, 1.0])
        .map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// The body of the URDF robot `src` whose chain is `chain` (loaded from
/// the same file: its joints are matched by name), its meshes looked up in
/// [`package_dirs`]. `Ok` with no parts when the URDF has no visuals.
///
/// # Errors
/// [`Error::Urdf`] when the URDF cannot be read.
pub fn urdf_body(src: &UrdfSource, chain: &SerialChain) -> Result<UrdfBody, Error> {
    urdf_body_in(src, chain, &package_dirs(&src.path))
}

/// [`urdf_body`] with `package://` looked up in `dirs` only.
///
/// # Errors
/// [`Error::Urdf`] when the URDF cannot be read.
pub fn urdf_body_in(
    src: &UrdfSource,
    chain: &SerialChain,
    dirs: &[PathBuf],
) -> Result<UrdfBody, Error> {
    let text = std::fs::read_to_string(&src.path)
        .map_err(|e| Error::Urdf(format!("{}: {e}", src.path.display())))?;
    let robot = urdf_rs::read_from_string(&text)
        .map_err(|e| Error::Urdf(format!("{}: {e}", src.path.display())))?;
    let by_child: HashMap<&str, &urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    let base = match &src.base_link {
        Some(b) => b.clone(),
        None => robot
            .links
            .iter()
            .find(|l| !by_child.contains_key(l.name.as_str()))
            .map(|l| l.name.clone())
            .unwrap_or_default(),
    };
    // A chain joint's child link is that link frame (`after` is the
    // identity for URDF chains).
    let chain_link: HashMap<&str, usize> = chain
        .joints()
        .iter()
        .enumerate()
        .filter_map(|(i, j)| {
            robot
                .joints
                .iter()
                .find(|u| u.name == j.name)
                .map(|u| (u.child.link.as_str(), i))
        })
        .collect();
    // Each link's frame and its pose in it, up through its parents.
    let anchor = |link: &str| -> Option<(Frame, UnitDualQuaternion)> {
        let mut offset = UnitDualQuaternion::IDENTITY;
        let mut l = link;
        for _ in 0..robot.joints.len() + 1 {
            if l == base {
                return Some((Frame::Base, offset));
            }
            if let Some(i) = chain_link.get(l) {
                return Some((Frame::Link(i + 1), offset));
            }
            let j = by_child.get(l)?;
            offset = urdf_origin(&j.origin) * offset;
            l = j.parent.link.as_str();
        }
        None
    };
    let named: HashMap<String, [f64; 4]> = robot
        .materials
        .iter()
        .filter_map(|m| m.color.as_ref().map(|c| (m.name.clone(), *c.rgba)))
        .collect();
    let mut body = UrdfBody::default();
    let mut bytes = 0usize;
    for link in &robot.links {
        let Some((frame, offset)) = anchor(&link.name) else {
            continue;
        };
        for v in &link.visual {
            let pose = offset * urdf_origin(&v.origin);
            let role = Role::Visual {
                rgba: rgba(v, &named),
            };
            let shape = match &v.geometry {
                urdf_rs::Geometry::Box { size } => Shape::Cuboid { pose, size: **size },
                urdf_rs::Geometry::Cylinder { radius, length }
                | urdf_rs::Geometry::Capsule { radius, length } => Shape::Cylinder {
                    pose,
                    length: *length,
                    diameter: 2.0 * radius,
                },
                urdf_rs::Geometry::Sphere { radius } => Shape::Sphere {
                    center: pose.translation(),
                    diameter: 2.0 * radius,
                },
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let Some(path) = resolve(filename, &src.path, dirs) else {
                        body.missing.push(format!("{filename}: not found"));
                        continue;
                    };
                    let Some(media_type) = media_type(&path) else {
                        body.missing
                            .push(format!("{filename}: not STL, COLLADA, glTF binary or OBJ"));
                        continue;
                    };
                    let data = match std::fs::read(&path) {
                        Ok(d) => d,
                        Err(e) => {
                            body.missing.push(format!("{}: {e}", path.display()));
                            continue;
                        }
                    };
                    bytes += data.len();
                    if bytes > MESH_BYTES_MAX {
                        body.missing.push(format!(
                            "{filename}: the meshes pass {} MiB",
                            MESH_BYTES_MAX >> 20
                        ));
                        continue;
                    }
                    body.meshes.push(Mesh {
                        media_type,
                        data,
                        source: filename.clone(),
                    });
                    Shape::Mesh {
                        pose,
                        scale: scale.map_or([1.0; 3], |s| *s),
                        mesh: body.meshes.len() - 1,
                    }
                }
            };
            body.parts.push(Part { frame, shape, role });
        }
    }
    Ok(body)
}

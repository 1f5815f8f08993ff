//! Any robot as a URDF (`trocar urdf`), so that RViz, Foxglove's URDF layer
//! and every URDF tool can show a DH robot too. The XML is written by
//! `urdf-rs` (quick-xml underneath: names with `"`, `&` or `<` are escaped),
//! not by hand.
//!
//! URDF has no "after" transform: a URDF child link is the joint frame
//! moved by the joint. So link `i` of the URDF is trocar's moved joint
//! frame, and the fixed part after joint `i` (`after[i]`, a DH row's
//! `Tz(d) Tx(a) Rx(α)`) goes into the next joint's `<origin>`; the effector
//! is a last link on a fixed joint. At q = 0 and at any q, the URDF's
//! effector link is where trocar's FKM puts it (tested).

use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{JointKind, SerialChain, Tool};

use crate::Error;
use crate::body::{Dims, Frame, Part, Shape, robot_body};

/// Roll, pitch, yaw (URDF's fixed-axis x-y-z: `R = Rz(y) Ry(p) Rx(r)`) of
/// a rotation.
#[must_use]
pub fn rpy(x: &UnitDualQuaternion) -> [f64; 3] {
    let m = x.rotation().to_rotation_matrix();
    let pitch = (-m[(2, 0)]).atan2(m[(2, 1)].hypot(m[(2, 2)]));
    if m[(2, 1)].hypot(m[(2, 2)]) < 1e-12 {
        // Gimbal lock: put all of the yaw into roll.
        return [(-m[(0, 1)]).atan2(m[(1, 1)]), pitch, 0.0];
    }
    [
        m[(2, 1)].atan2(m[(2, 2)]),
        pitch,
        m[(1, 0)].atan2(m[(0, 0)]),
    ]
}

/// Rounding noise (1e-17 from a π/2 turn) written as 0, and −0 as 0: the
/// file stays readable and the values are exact to far below a micrometre.
fn clean(v: [f64; 3]) -> [f64; 3] {
    v.map(|c| if c.abs() < 1e-14 { 0.0 } else { c + 0.0 })
}

fn pose(x: &UnitDualQuaternion) -> urdf_rs::Pose {
    urdf_rs::Pose {
        xyz: urdf_rs::Vec3(clean(x.translation())),
        rpy: urdf_rs::Vec3(clean(rpy(x))),
    }
}

fn visual(part: &Part, to_link: &UnitDualQuaternion) -> Option<urdf_rs::Visual> {
    let (origin, geometry) = match part.shape {
        Shape::Cylinder {
            pose,
            length,
            diameter,
        } => (
            *to_link * pose,
            urdf_rs::Geometry::Cylinder {
                radius: diameter / 2.0,
                length,
            },
        ),
        Shape::Sphere { center, diameter } => (
            *to_link * UnitDualQuaternion::from_translation(center),
            urdf_rs::Geometry::Sphere {
                radius: diameter / 2.0,
            },
        ),
        Shape::Cuboid { pose, size } => (
            *to_link * pose,
            urdf_rs::Geometry::Box {
                size: urdf_rs::Vec3(size),
            },
        ),
        // The generated body has no meshes.
        Shape::Mesh { .. } => return None,
    };
    let c = part.role.color();
    Some(urdf_rs::Visual {
        name: None,
        origin: pose(&origin),
        geometry,
        material: Some(urdf_rs::Material {
            name: format!("trocar_{:?}", part.role).to_lowercase(),
            color: Some(urdf_rs::Color {
                rgba: urdf_rs::Vec4(c),
            }),
            texture: None,
        }),
    })
}

fn link(name: String, visual: Vec<urdf_rs::Visual>) -> urdf_rs::Link {
    urdf_rs::Link {
        name,
        inertial: urdf_rs::Inertial::default(),
        visual,
        collision: Vec::new(),
    }
}

/// The URDF of `chain` holding `tool`, with the drawn body ([`robot_body`])
/// as visuals. Links are `<robot>_base`, `<robot>_link1`…, and
/// `<robot>_effector`; joints keep the model's names. No inertials (mass 0):
/// the file is for drawing, not for dynamics.
///
/// # Errors
/// [`Error::Urdf`] when the XML cannot be written.
pub fn to_urdf(chain: &SerialChain, tool: Option<&Tool>) -> Result<String, Error> {
    let parts = robot_body(chain, tool, &Dims::default());
    let name = chain.name();
    let joints = chain.joints();
    let visuals = |frame: Frame, to_link: &UnitDualQuaternion| -> Vec<urdf_rs::Visual> {
        parts
            .iter()
            .filter(|p| p.frame == frame)
            .filter_map(|p| visual(p, to_link))
            .collect()
    };
    let link_name = |i: usize| format!("{name}_link{i}");
    let mut links = vec![link(
        format!("{name}_base"),
        visuals(Frame::Base, &chain.base()),
    )];
    let mut out_joints = Vec::new();
    let mut parent = format!("{name}_base");
    // From the parent URDF link to this joint's frame.
    let mut origin = chain.base();
    for (i, j) in joints.iter().enumerate() {
        let child = link_name(i + 1);
        origin = origin * j.before;
        // trocar's link frame is the URDF link times `after`: the parts,
        // given in trocar's frame, are moved by it.
        links.push(link(child.clone(), visuals(Frame::Link(i + 1), &j.after)));
        let unlimited = !j.limits.lower.is_finite() && !j.limits.upper.is_finite();
        let joint_type = match (j.kind, unlimited) {
            (JointKind::Revolute, true) => urdf_rs::JointType::Continuous,
            (JointKind::Revolute, false) => urdf_rs::JointType::Revolute,
            (JointKind::Prismatic, _) => urdf_rs::JointType::Prismatic,
        };
        out_joints.push(urdf_rs::Joint {
            name: j.name.clone(),
            joint_type,
            origin: pose(&origin),
            parent: urdf_rs::LinkName {
                link: parent.clone(),
            },
            child: urdf_rs::LinkName {
                link: child.clone(),
            },
            axis: urdf_rs::Axis {
                xyz: urdf_rs::Vec3(j.axis),
            },
            limit: urdf_rs::JointLimit {
                lower: j.limits.lower,
                upper: j.limits.upper,
                velocity: j.limits.velocity,
                ..urdf_rs::JointLimit::default()
            },
            calibration: None,
            dynamics: None,
            mimic: None,
            safety_controller: None,
        });
        parent = child;
        origin = j.after;
    }
    let effector = format!("{name}_effector");
    links.push(link(
        effector.clone(),
        visuals(Frame::Effector, &UnitDualQuaternion::IDENTITY),
    ));
    out_joints.push(urdf_rs::Joint {
        name: format!("{name}_effector_joint"),
        joint_type: urdf_rs::JointType::Fixed,
        origin: pose(&(origin * chain.effector())),
        parent: urdf_rs::LinkName { link: parent },
        child: urdf_rs::LinkName { link: effector },
        axis: urdf_rs::Axis {
            xyz: urdf_rs::Vec3([1.0, 0.0, 0.0]),
        },
        limit: urdf_rs::JointLimit::default(),
        calibration: None,
        dynamics: None,
        mimic: None,
        safety_controller: None,
    });
    let robot = urdf_rs::Robot {
        name: name.to_string(),
        version: None,
        links,
        joints: out_joints,
        materials: Vec::new(),
    };
    urdf_rs::write_to_string(&robot).map_err(|e| Error::Urdf(e.to_string()))
}

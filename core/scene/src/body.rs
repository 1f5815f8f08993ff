//! A robot's body as simple solids, each fixed in one of the frames the
//! logger's `/tf` publishes, so that Foxglove (or the renderer) moves it
//! with the arm: a cylinder per link along its offsets (for a DH link, along
//! `d` then along `a`: the link's L shape), a housing at every joint along
//! its axis, a pedestal at the base, and the held tool's shaft and tip at
//! the effector. At the trocar (the `rcm` frame) the abdominal wall is a
//! thin disc and the port a short sleeve.
//!
//! The same construction serves DH, MDH and URDF chains: it needs only the
//! joint frames, the axes and the offsets between them. It is a picture,
//! not a collision model: the dimensions are [`Dims`].

use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{SerialChain, Tool, ToolKind};

/// A frame a part is fixed in, named as the logger's `/tf` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// `<robot>/base`: the chain's base frame.
    Base,
    /// `<robot>/link<i>`, from 1: the link frame after joint `i`.
    Link(usize),
    /// `<robot>/effector`: the effector frame (an endoscope's trocar mark).
    Effector,
    /// `<robot>/rcm`: the trocar point, fixed in the room.
    Rcm,
}

impl Frame {
    /// The frame's id in `/tf` for robot `robot`.
    #[must_use]
    pub fn id(self, robot: &str) -> String {
        match self {
            Self::Base => format!("{robot}/base"),
            Self::Link(i) => format!("{robot}/link{i}"),
            Self::Effector => format!("{robot}/effector"),
            Self::Rcm => format!("{robot}/rcm"),
        }
    }
}

/// A solid, in its frame's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A cylinder: `pose` places its centre and turns its local z (the
    /// axis) into place.
    Cylinder {
        /// Centre and orientation.
        pose: UnitDualQuaternion,
        /// Length along its axis, m.
        length: f64,
        /// Diameter, m.
        diameter: f64,
    },
    /// A sphere.
    Sphere {
        /// Centre, m.
        center: [f64; 3],
        /// Diameter, m.
        diameter: f64,
    },
    /// A box: `pose` places its centre and turns its axes into place.
    Cuboid {
        /// Centre and orientation.
        pose: UnitDualQuaternion,
        /// Side lengths along its x, y, z, m.
        size: [f64; 3],
    },
    /// A mesh of the model (a URDF visual's, see
    /// [`crate::urdf_body::Mesh`]): `pose` places its origin.
    Mesh {
        /// Origin and orientation.
        pose: UnitDualQuaternion,
        /// Scale along its x, y, z.
        scale: [f64; 3],
        /// Which of the body's meshes.
        mesh: usize,
    },
}

/// What a part is (colours, and what the renderer shows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The pedestal.
    Base,
    /// A link.
    Link,
    /// A joint's housing.
    Housing,
    /// The tool's shaft.
    Shaft,
    /// The endoscope's lens or the instrument's jaws.
    Tip,
    /// The abdominal wall at the trocar.
    Wall,
    /// The trocar port in the wall.
    Port,
    /// A visual of the model's own (a URDF `<visual>`), in its colour
    /// (sRGB and opacity).
    Visual {
        /// Red, green, blue, alpha.
        rgba: [u8; 4],
    },
}

impl Role {
    /// The colour, RGBA in 0…1.
    #[must_use]
    pub fn color(self) -> [f64; 4] {
        match self {
            Self::Base => [0.25, 0.27, 0.30, 1.0],
            Self::Link => [0.78, 0.80, 0.83, 1.0],
            Self::Housing => [0.20, 0.36, 0.62, 1.0],
            Self::Shaft => [0.55, 0.57, 0.60, 1.0],
            Self::Tip => [0.10, 0.10, 0.12, 1.0],
            Self::Wall => [0.93, 0.62, 0.60, 0.45],
            Self::Port => [0.15, 0.15, 0.15, 1.0],
            Self::Visual { rgba } => rgba.map(|c| f64::from(c) / 255.0),
        }
    }
}

/// One solid of a robot's body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// The frame it is fixed in.
    pub frame: Frame,
    /// The solid.
    pub shape: Shape,
    /// What it is.
    pub role: Role,
}

/// The dimensions of the drawn body, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dims {
    /// Link diameter.
    pub link: f64,
    /// Joint housing diameter.
    pub housing: f64,
    /// Joint housing length along the axis.
    pub housing_length: f64,
    /// Abdominal wall disc diameter.
    pub wall: f64,
}

impl Default for Dims {
    /// Sized like a Schunk LWA3's 7 cm modules.
    fn default() -> Self {
        Self {
            link: 0.07,
            housing: 0.09,
            housing_length: 0.11,
            wall: 0.16,
        }
    }
}

/// The rotation that turns z into the unit direction `d`.
#[must_use]
pub fn z_to(d: [f64; 3]) -> Quaternion {
    let n = norm(d);
    if n < 1e-12 {
        return Quaternion::ONE;
    }
    let d = [d[0] / n, d[1] / n, d[2] / n];
    // The half-way quaternion: (1 + z·d, z × d), normalised; for d = −z any
    // half turn about a horizontal axis.
    let w = 1.0 + d[2];
    if w < 1e-12 {
        return Quaternion::new(0.0, 1.0, 0.0, 0.0);
    }
    Quaternion::new(w, -d[1], d[0], 0.0)
        .try_normalize()
        .unwrap_or(Quaternion::ONE)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A cylinder from `a` to `b`, or `None` when they (nearly) coincide.
#[must_use]
pub fn segment(a: [f64; 3], b: [f64; 3], diameter: f64) -> Option<Shape> {
    let d = sub(b, a);
    let length = norm(d);
    (length > 1e-4).then(|| Shape::Cylinder {
        pose: UnitDualQuaternion::from_rotation_translation(
            z_to(d),
            [
                (a[0] + b[0]) / 2.0,
                (a[1] + b[1]) / 2.0,
                (a[2] + b[2]) / 2.0,
            ],
        ),
        length,
        diameter,
    })
}

/// The body of `chain` holding `tool` (see the module docs).
#[must_use]
pub fn robot_body(chain: &SerialChain, tool: Option<&Tool>, dims: &Dims) -> Vec<Part> {
    let mut parts = Vec::new();
    let joints = chain.joints();
    let origin = [0.0; 3];
    parts.push(Part {
        frame: Frame::Base,
        shape: Shape::Cylinder {
            pose: UnitDualQuaternion::from_translation([0.0, 0.0, 0.02]),
            length: 0.04,
            diameter: dims.housing * 1.8,
        },
        role: Role::Base,
    });
    // From the base to the first joint (a URDF's link0; nothing for DH).
    if let Some(j) = joints.first() {
        let p = j.before.transform_point(origin);
        parts.extend(segment(origin, p, dims.link).map(|shape| Part {
            frame: Frame::Base,
            shape,
            role: Role::Link,
        }));
    }
    for (i, j) in joints.iter().enumerate() {
        let frame = Frame::Link(i + 1);
        // In link i+1's coordinates: joint i's axis passes through the
        // moved joint frame's origin, which `after` takes to the link frame.
        let back = j.after.inverse();
        let o = back.transform_point(origin);
        let u = back.rotation().rotate(j.axis);
        parts.push(Part {
            frame,
            shape: Shape::Cylinder {
                pose: UnitDualQuaternion::from_rotation_translation(z_to(u), o),
                length: dims.housing_length,
                diameter: dims.housing,
            },
            role: Role::Housing,
        });
        // To the next joint's axis (or the flange): along this joint's axis
        // first (DH's d), then across (DH's a).
        let p = joints
            .get(i + 1)
            .map_or(origin, |next| next.before.transform_point(origin));
        let along = dot(sub(p, o), u);
        let elbow = [
            o[0] + along * u[0],
            o[1] + along * u[1],
            o[2] + along * u[2],
        ];
        for (a, b) in [(o, elbow), (elbow, p)] {
            parts.extend(segment(a, b, dims.link).map(|shape| Part {
                frame,
                shape,
                role: Role::Link,
            }));
        }
    }
    if let Some(t) = tool {
        let (z0, z1) = t.shaft_z();
        parts.push(Part {
            frame: Frame::Effector,
            shape: Shape::Cylinder {
                pose: UnitDualQuaternion::from_translation([0.0, 0.0, (z0 + z1) / 2.0]),
                length: t.length,
                diameter: t.diameter,
            },
            role: Role::Shaft,
        });
        let tip = match t.kind {
            ToolKind::Endoscope => Shape::Cylinder {
                pose: UnitDualQuaternion::from_translation([0.0, 0.0, z1 - 0.002]),
                length: 0.004,
                diameter: t.diameter * 1.02,
            },
            ToolKind::Instrument => Shape::Sphere {
                center: [0.0, 0.0, z1],
                diameter: t.diameter * 1.6,
            },
        };
        parts.push(Part {
            frame: Frame::Effector,
            shape: tip,
            role: Role::Tip,
        });
        // The trocar is the effector's place at the start (the `rcm` frame,
        // its z the shaft's direction then), for endoscopes and instruments
        // alike: the wall is a disc across the shaft there.
        {
            parts.push(Part {
                frame: Frame::Rcm,
                shape: Shape::Cylinder {
                    pose: UnitDualQuaternion::IDENTITY,
                    length: 0.004,
                    diameter: dims.wall,
                },
                role: Role::Wall,
            });
            parts.push(Part {
                frame: Frame::Rcm,
                shape: Shape::Cylinder {
                    pose: UnitDualQuaternion::IDENTITY,
                    length: 0.03,
                    diameter: t.diameter * 1.8,
                },
                role: Role::Port,
            });
        }
    }
    parts
}

/// A part's pose and shape in the room, given the poses of the frames at
/// a configuration: `links` from [`SerialChain::link_frames`], `effector`
/// from [`SerialChain::fkm`], `rcm` the trocar point's pose.
#[must_use]
pub fn in_room(
    part: &Part,
    base: &UnitDualQuaternion,
    links: &[UnitDualQuaternion],
    effector: &UnitDualQuaternion,
    rcm: &UnitDualQuaternion,
) -> Shape {
    let frame = match part.frame {
        Frame::Base => *base,
        Frame::Link(i) => links.get(i - 1).copied().unwrap_or(*base),
        Frame::Effector => *effector,
        Frame::Rcm => *rcm,
    };
    match part.shape {
        Shape::Cylinder {
            pose,
            length,
            diameter,
        } => Shape::Cylinder {
            pose: frame * pose,
            length,
            diameter,
        },
        Shape::Sphere { center, diameter } => Shape::Sphere {
            center: frame.transform_point(center),
            diameter,
        },
        Shape::Cuboid { pose, size } => Shape::Cuboid {
            pose: frame * pose,
            size,
        },
        Shape::Mesh { pose, scale, mesh } => Shape::Mesh {
            pose: frame * pose,
            scale,
            mesh,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_to_turns_z_onto_the_direction() {
        for d in [
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, -1.0],
            [0.3, -0.4, 0.866],
        ] {
            let r = z_to(d);
            let z = r.rotate([0.0, 0.0, 1.0]);
            let n = norm(d);
            for k in 0..3 {
                assert!((z[k] - d[k] / n).abs() < 1e-12, "{d:?} → {z:?}");
            }
        }
    }
}

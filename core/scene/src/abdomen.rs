//! The synthetic abdomen the simulated endoscope looks into, placed by the
//! trocar (the RCM frame: z into the patient): a textured floor of tissue
//! with a few organ bulges, the §3.5 task's four target spheres and its
//! obstacle, and the instruments' shafts and jaws from the other robots'
//! bodies.

use trocar_dq::UnitDualQuaternion;

use crate::body::{Part, Role, Shape};
use crate::render::{Material, Solid};

/// The scene, in the RCM frame (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Abdomen {
    /// Depth of the tissue floor below the trocar, along the RCM's z.
    pub floor_depth: f64,
    /// Target sphere centres.
    pub targets: Vec<[f64; 3]>,
    /// Target radius.
    pub target_radius: f64,
    /// The obstacle sphere: centre and radius.
    pub obstacle: Option<([f64; 3], f64)>,
}

impl Default for Abdomen {
    /// The §3.5 task as trocar-experiments sets it (thesis §3.5): four
    /// targets at the corners of a 5 × 5 cm square 0.07 m below the
    /// trocar, the 8 mm obstacle between targets 2 and 3 on the straight
    /// path; the floor 0.12 m down.
    fn default() -> Self {
        let (z, h) = (0.07, 0.025);
        Self {
            floor_depth: 0.12,
            targets: vec![[-h, h, z], [h, h, z], [h, -h, z], [-h, -h, z]],
            target_radius: 0.004,
            obstacle: Some(([h, 0.0, z], 0.008)),
        }
    }
}

impl Abdomen {
    /// The tissue's texture for a trocar at `rcm`: 0.5 m square, 0.4 mm
    /// texels, 18 MB (painted once, some 100 ms).
    #[must_use]
    pub fn texture(&self, rcm: &UnitDualQuaternion) -> crate::render::Texture {
        crate::render::Texture::paint(rcm, 0.25, 1250)
    }

    /// The solids in the room, for a trocar at `rcm`: the floor and its
    /// bulges, then the targets, then the obstacle.
    #[must_use]
    pub fn solids(&self, rcm: &UnitDualQuaternion) -> Vec<Solid> {
        let n = rcm.rotation().rotate([0.0, 0.0, 1.0]);
        let at = |p: [f64; 3]| rcm.transform_point(p);
        let floor_point = at([0.0, 0.0, self.floor_depth]);
        let mut out = vec![Solid::Floor {
            normal: n,
            offset: n[0] * floor_point[0] + n[1] * floor_point[1] + n[2] * floor_point[2],
        }];
        // Organ bulges: large spheres whose caps rise 1–3 cm off the floor.
        for (x, y, r, rise) in [
            (0.07, 0.05, 0.12, 0.025),
            (-0.08, -0.02, 0.10, 0.02),
            (0.01, -0.09, 0.14, 0.015),
        ] {
            out.push(Solid::Sphere {
                center: at([x, y, self.floor_depth - rise + r]),
                radius: r,
                material: Material::Tissue,
            });
        }
        for t in &self.targets {
            out.push(Solid::Sphere {
                center: at(*t),
                radius: self.target_radius,
                material: Material::Target,
            });
        }
        if let Some((c, r)) = self.obstacle {
            out.push(Solid::Sphere {
                center: at(c),
                radius: r,
                material: Material::Obstacle,
            });
        }
        out
    }
}

/// The solids of an instrument in the room: its shaft as a capsule and its
/// jaws as a sphere, from its body's parts posed in the room
/// ([`crate::body::in_room`]).
#[must_use]
pub fn instrument(parts: &[(Part, Shape)]) -> Vec<Solid> {
    let mut out = Vec::new();
    for (p, shape) in parts {
        match (p.role, shape) {
            (
                Role::Shaft,
                Shape::Cylinder {
                    pose,
                    length,
                    diameter,
                },
            ) => out.push(Solid::Capsule {
                a: pose.transform_point([0.0, 0.0, -length / 2.0]),
                b: pose.transform_point([0.0, 0.0, length / 2.0]),
                radius: diameter / 2.0,
                material: Material::Steel,
            }),
            (Role::Tip, Shape::Sphere { center, diameter }) => out.push(Solid::Sphere {
                center: *center,
                radius: diameter / 2.0,
                material: Material::Black,
            }),
            _ => {}
        }
    }
    out
}

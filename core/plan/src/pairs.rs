//! Clearance between two arms: their bodies as capsules, and their shafts
//! as the supervisor checks them.
//!
//! The capsules are the solids trocar draws a robot with
//! (`trocar_scene::body`: a cylinder per link along its offsets, a housing
//! per joint, the pedestal, the held tool's shaft), each taken as the
//! points within its radius of its axis segment. They are an approximation
//! of the arm's outside, sized like 7 cm modules, not its CAD.

use serde::Serialize;
use trocar_control::geometry::{Segment, segment_distance};
use trocar_dq::UnitDualQuaternion;
use trocar_scene::body::{Dims, Part, Role, Shape, in_room, robot_body};

use crate::arm::Arm;

/// A capsule in the room: the points within `radius` of segment `a`–`b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// The axis.
    pub axis: Segment,
    /// Radius, m.
    pub radius: f64,
    /// What it is (link, housing, base, shaft).
    pub role: Role,
}

/// An arm's body as capsules, placed at configurations.
#[derive(Debug, Clone)]
pub struct Body {
    parts: Vec<Part>,
}

impl Body {
    /// The body of `arm` (see the module docs).
    #[must_use]
    pub fn of(arm: &Arm) -> Self {
        let parts = robot_body(&arm.chain, arm.tool.as_ref(), &Dims::default())
            .into_iter()
            .filter(|p| {
                matches!(
                    p.role,
                    Role::Base | Role::Link | Role::Housing | Role::Shaft
                )
            })
            .collect();
        Self { parts }
    }

    /// The capsules at `q` (empty for a `q` the chain refuses).
    #[must_use]
    pub fn at(&self, arm: &Arm, q: &[f64]) -> Vec<Capsule> {
        let (Ok(links), Ok(eff)) = (arm.chain.link_frames(q), arm.chain.fkm(q)) else {
            return Vec::new();
        };
        let base = arm.chain.base();
        self.parts
            .iter()
            .filter_map(|p| capsule(p, &base, &links, &eff, &arm.trocar))
            .collect()
    }
}

fn capsule(
    part: &Part,
    base: &UnitDualQuaternion,
    links: &[UnitDualQuaternion],
    eff: &UnitDualQuaternion,
    rcm: &UnitDualQuaternion,
) -> Option<Capsule> {
    match in_room(part, base, links, eff, rcm) {
        Shape::Cylinder {
            pose,
            length,
            diameter,
        } => {
            let c = pose.translation();
            let z = pose.rotation().rotate([0.0, 0.0, 1.0]);
            let h = length / 2.0;
            Some(Capsule {
                axis: Segment {
                    a: [c[0] - h * z[0], c[1] - h * z[1], c[2] - h * z[2]],
                    b: [c[0] + h * z[0], c[1] + h * z[1], c[2] + h * z[2]],
                },
                radius: diameter / 2.0,
                role: part.role,
            })
        }
        Shape::Sphere { center, diameter } => Some(Capsule {
            axis: Segment {
                a: center,
                b: center,
            },
            radius: diameter / 2.0,
            role: part.role,
        }),
        Shape::Cuboid { .. } | Shape::Mesh { .. } => None,
    }
}

/// A part's kind as the plan names it.
#[must_use]
pub fn role_name(r: Role) -> &'static str {
    match r {
        Role::Base => "base",
        Role::Link => "link",
        Role::Housing => "joint housing",
        Role::Shaft => "shaft",
        Role::Tip => "tip",
        Role::Wall => "wall",
        Role::Port => "port",
        Role::Visual { .. } => "visual",
    }
}

/// The smallest surface distance between two capsule sets (negative when
/// they overlap), the closest points, and the two capsules' kinds.
#[must_use]
pub fn clearance(a: &[Capsule], b: &[Capsule]) -> (f64, [[f64; 3]; 2], [&'static str; 2]) {
    let mut best = (f64::INFINITY, [[0.0; 3]; 2], ["", ""]);
    for ca in a {
        for cb in b {
            let (d, pa, pb) = segment_distance(&ca.axis, &cb.axis);
            let d = d - ca.radius - cb.radius;
            if d < best.0 {
                best = (d, [pa, pb], [role_name(ca.role), role_name(cb.role)]);
            }
        }
    }
    best
}

/// The instrument shaft of `arm` at `q` as its supervisor takes it
/// (`shaft_length_mm` behind the tip).
#[must_use]
pub fn shaft(arm: &Arm, q: &[f64]) -> Option<Segment> {
    trocar_runtime::safety::shaft_of(&arm.chain, q, arm.safety.shaft_length_m)
}

/// Where a pair's distance was smallest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Closest {
    /// The distance, m (negative: the bodies overlap).
    pub distance_m: f64,
    /// The robot that was moving (the other at its start), or `None` with
    /// both at their starts.
    pub moving: Option<String>,
    /// The moving robot's sample index, when one moved.
    pub sample: Option<usize>,
    /// Both configurations, `a`'s then `b`'s.
    pub q: [Vec<f64>; 2],
    /// The closest points, on `a` and on `b` (on the capsules' axes).
    pub points: [[f64; 3]; 2],
    /// What comes closest, on `a` and on `b` ("link", "joint housing",
    /// "base", "shaft").
    pub parts: [&'static str; 2],
}

/// One pair's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pair {
    /// The first robot.
    pub a: String,
    /// The second robot.
    pub b: String,
    /// Bodies (links, housings, bases, shafts as capsules).
    pub bodies: Closest,
    /// Bodies with both arms at their starts (as set up), m.
    pub start_distance_m: f64,
    /// Shafts, as the supervisors' shaft-distance check measures them.
    pub shafts: Option<Closest>,
    /// The larger of the two supervisors' shaft margins, m.
    pub shaft_margin_m: f64,
}

/// The configurations one arm takes in the plan: its start, then every
/// sample's path, each tagged with the sample's index.
pub type Visits<'a> = (&'a [f64], Vec<(usize, &'a [f64])>);

/// The pair `a`–`b`: each arm moving through its samples with the other
/// at its start, and both at their starts (the set-up itself). Two arms
/// moving at once are the supervisors' business at run time (their shaft
/// check holds both); the plan checks that each arm's task fits the room.
#[must_use]
pub fn pair(arms: [&Arm; 2], bodies: [&Body; 2], visits: [&Visits<'_>; 2]) -> Pair {
    let [a, b] = arms;
    let [(start_a, path_a), (start_b, path_b)] = [visits[0], visits[1]];
    let body_a0 = bodies[0].at(a, start_a);
    let body_b0 = bodies[1].at(b, start_b);
    let shaft_a0 = shaft(a, start_a);
    let shaft_b0 = shaft(b, start_b);
    let (d, points, parts) = clearance(&body_a0, &body_b0);
    let start_distance_m = d;
    let mut best_body = Closest {
        distance_m: d,
        moving: None,
        sample: None,
        q: [start_a.to_vec(), start_b.to_vec()],
        points,
        parts,
    };
    let mut best_shaft = match (&shaft_a0, &shaft_b0) {
        (Some(sa), Some(sb)) => {
            let (d, pa, pb) = segment_distance(sa, sb);
            Some(Closest {
                distance_m: d,
                moving: None,
                sample: None,
                q: [start_a.to_vec(), start_b.to_vec()],
                points: [pa, pb],
                parts: ["shaft", "shaft"],
            })
        }
        _ => None,
    };
    let moves = path_a
        .iter()
        .map(|&(i, q)| (0usize, i, q))
        .chain(path_b.iter().map(|&(i, q)| (1usize, i, q)));
    for (who, i, q) in moves {
        let (mover, body, other, other_shaft) = if who == 0 {
            (a, bodies[0], &body_b0, &shaft_b0)
        } else {
            (b, bodies[1], &body_a0, &shaft_a0)
        };
        let qs = |q: &[f64]| {
            if who == 0 {
                [q.to_vec(), start_b.to_vec()]
            } else {
                [start_a.to_vec(), q.to_vec()]
            }
        };
        let caps = body.at(mover, q);
        let (d, [p_m, p_o], [r_m, r_o]) = clearance(&caps, other);
        if d < best_body.distance_m {
            best_body = Closest {
                distance_m: d,
                moving: Some(mover.name.clone()),
                sample: Some(i),
                q: qs(q),
                points: if who == 0 { [p_m, p_o] } else { [p_o, p_m] },
                parts: if who == 0 { [r_m, r_o] } else { [r_o, r_m] },
            };
        }
        if let (Some(best), Some(s), Some(o)) = (&mut best_shaft, shaft(mover, q), other_shaft) {
            let (d, p_m, p_o) = segment_distance(&s, o);
            if d < best.distance_m {
                *best = Closest {
                    distance_m: d,
                    moving: Some(mover.name.clone()),
                    sample: Some(i),
                    q: qs(q),
                    points: if who == 0 { [p_m, p_o] } else { [p_o, p_m] },
                    parts: ["shaft", "shaft"],
                };
            }
        }
    }
    Pair {
        a: a.name.clone(),
        b: b.name.clone(),
        bodies: best_body,
        start_distance_m,
        shafts: best_shaft,
        shaft_margin_m: a.safety.shaft_margin_m.max(b.safety.shaft_margin_m),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cap(a: [f64; 3], b: [f64; 3], radius: f64) -> Capsule {
        Capsule {
            axis: Segment { a, b },
            radius,
            role: Role::Link,
        }
    }

    #[test]
    fn clearance_is_the_surface_distance_and_negative_when_capsules_overlap() {
        let a = [cap([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05)];
        let apart = [cap([0.2, 0.0, 0.5], [0.2, 0.0, 2.0], 0.05)];
        let (d, [pa, pb], parts) = clearance(&a, &apart);
        assert!((d - 0.1).abs() < 1e-12, "{d}");
        assert!((pa[0] - 0.0).abs() < 1e-12 && (pb[0] - 0.2).abs() < 1e-12);
        assert_eq!(parts, ["link", "link"]);
        let touching = [cap([0.08, -1.0, 0.5], [0.08, 1.0, 0.5], 0.05)];
        let (d, _, _) = clearance(&a, &touching);
        assert!((d + 0.02).abs() < 1e-12, "{d}");
        // The nearest of several counts.
        let (d, _, _) = clearance(&a, &[apart[0], touching[0]]);
        assert!((d + 0.02).abs() < 1e-12, "{d}");
    }
}

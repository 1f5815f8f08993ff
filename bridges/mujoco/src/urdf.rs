//! A URDF robot's own inertials, per body of the generated model.
//!
//! Body `i` of the model is the frame of the chain's joint `i`, which for a
//! URDF chain is the joint's child link frame. Everything rigidly attached
//! to that link moves with it: the links below it through fixed joints,
//! and the links of side branches the chain does not drive (a hand's
//! fingers), taken at their zero position as Pinocchio's reduced models
//! take them. Their `<inertial>` elements are summed into one body
//! inertial (mass, centre of mass, the inertia tensor about it, by the
//! parallel-axis theorem). Links before the first movable joint stand
//! still and are left out.

use std::collections::HashMap;

use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{SerialChain, UrdfSource, urdf_origin};

use crate::{Error, Result};

/// A body's mass properties, in the body's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub com: [f64; 3],
    /// Inertia about the centre of mass, kg·m²: `[xx, yy, zz, xy, xz, yz]`
    /// (MJCF's `fullinertia` order).
    pub inertia: [f64; 6],
}

type M3 = [[f64; 3]; 3];

fn rotation_matrix(q: Quaternion) -> M3 {
    let cols = [
        q.rotate([1.0, 0.0, 0.0]),
        q.rotate([0.0, 1.0, 0.0]),
        q.rotate([0.0, 0.0, 1.0]),
    ];
    let mut r = [[0.0; 3]; 3];
    for (c, col) in cols.iter().enumerate() {
        for (row, v) in col.iter().enumerate() {
            r[row][c] = *v;
        }
    }
    r
}

/// `R I Rᵀ`.
fn rotate_tensor(r: &M3, i: &M3) -> M3 {
    let mut out = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            out[a][b] = (0..3)
                .flat_map(|k| (0..3).map(move |l| (k, l)))
                .map(|(k, l)| r[a][k] * i[k][l] * r[b][l])
                .sum();
        }
    }
    out
}

/// Sums point-mass-shifted inertias: `(mass, com, tensor about com)` each.
fn combine(parts: &[(f64, [f64; 3], M3)]) -> Option<Inertial> {
    let mass: f64 = parts.iter().map(|p| p.0).sum();
    if mass <= 0.0 {
        return None;
    }
    let mut com = [0.0; 3];
    for (m, c, _) in parts {
        for k in 0..3 {
            com[k] += m * c[k] / mass;
        }
    }
    let mut t = [[0.0; 3]; 3];
    for (m, c, i) in parts {
        let d = [c[0] - com[0], c[1] - com[1], c[2] - com[2]];
        let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        for a in 0..3 {
            for b in 0..3 {
                let delta = if a == b { 1.0 } else { 0.0 };
                t[a][b] += i[a][b] + m * (dd * delta - d[a] * d[b]);
            }
        }
    }
    Some(Inertial {
        mass,
        com,
        inertia: [t[0][0], t[1][1], t[2][2], t[0][1], t[0][2], t[1][2]],
    })
}

/// One inertial per joint of `chain` (built from `source`), `None` for a
/// body whose links carry no mass.
///
/// # Errors
/// [`Error::Model`] when the URDF cannot be read or a chain joint is not in
/// it (a chain not built from this file).
pub fn urdf_inertials(chain: &SerialChain, source: &UrdfSource) -> Result<Vec<Option<Inertial>>> {
    let text = trocar_kinematics::read_model(&source.path)
        .map_err(|e| Error::Model(format!("the URDF's inertials: {e}")))?;
    let robot = urdf_rs::read_from_string(&text).map_err(|e| {
        Error::Model(format!(
            "{}: the URDF's inertials: {e}",
            source.path.display()
        ))
    })?;
    let links: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let joints: HashMap<&str, &urdf_rs::Joint> =
        robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
    let mut below: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        below.entry(j.parent.link.as_str()).or_default().push(j);
    }
    let driven: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    let mut out = Vec::with_capacity(driven.len());
    for name in &driven {
        let j = joints.get(name).ok_or_else(|| {
            Error::Model(format!(
                "{}: joint `{name}` of the chain is not in the URDF",
                source.path.display()
            ))
        })?;
        // Every link rigidly attached to the joint's child, with its pose.
        let mut parts = Vec::new();
        let mut stack = vec![(j.child.link.as_str(), UnitDualQuaternion::IDENTITY)];
        while let Some((link, pose)) = stack.pop() {
            if let Some(l) = links.get(link) {
                let i = &l.inertial;
                if i.mass.value > 0.0 {
                    let at = pose * urdf_origin(&i.origin);
                    let r = rotation_matrix(at.rotation());
                    let t = &i.inertia;
                    let local = [
                        [t.ixx, t.ixy, t.ixz],
                        [t.ixy, t.iyy, t.iyz],
                        [t.ixz, t.iyz, t.izz],
                    ];
                    parts.push((i.mass.value, at.translation(), rotate_tensor(&r, &local)));
                }
            }
            for c in below.get(link).into_iter().flatten() {
                if driven.contains(&c.name.as_str()) {
                    continue;
                }
                stack.push((c.child.link.as_str(), pose * urdf_origin(&c.origin)));
            }
        }
        out.push(combine(&parts));
    }
    Ok(out)
}

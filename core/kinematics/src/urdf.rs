//! Serial chains from URDF files (through `urdf-rs`).
//!
//! The chain is the path from a base link to a tip link. Fixed joints on it
//! are folded into the next movable joint (or into the effector frame);
//! revolute, continuous and prismatic joints with any axis become joints,
//! with their `<origin>` (xyz, rpy) and `<limit>`. The chain's base frame is
//! the base link's frame and its effector frame is the tip link's frame.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use trocar_dq::{Quaternion, UnitDualQuaternion};

use crate::chain::{DEFAULT_RESOLUTION, Joint, JointKind, JointLimits, SerialChain};
use crate::{Error, Result};

/// A URDF `<origin>` (xyz, then rpy about fixed x, y, z) as a pose.
#[must_use]
pub fn origin(o: &urdf_rs::Pose) -> UnitDualQuaternion {
    let r = Quaternion::from_rpy(o.rpy[0], o.rpy[1], o.rpy[2]);
    UnitDualQuaternion::from_rotation_translation(r, *o.xyz)
}

fn list(names: &[&str]) -> String {
    let mut v: Vec<&str> = names.to_vec();
    v.sort_unstable();
    v.join(", ")
}

/// Where a model's URDF is, and the links its chain runs between.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UrdfSource {
    /// The URDF file.
    pub path: PathBuf,
    /// The base link (`None`: the URDF's root).
    pub base_link: Option<String>,
    /// The tip link (`None`: the one leaf).
    pub tip_link: Option<String>,
}

/// The URDF behind a model: the model itself when it is a `.urdf`/`.xml`
/// (with `base`/`tip` as given), a robot file's `urdf` with its own links
/// when it is a `convention = "urdf"` robot file, else `None` (a DH or MDH
/// robot has no URDF).
///
/// # Errors
/// [`Error::Io`] when a robot file cannot be read, [`Error::RobotFile`]
/// when it is not TOML.
pub fn urdf_source(
    model: &Path,
    base: Option<&str>,
    tip: Option<&str>,
) -> Result<Option<UrdfSource>> {
    let ext = model
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if matches!(ext.as_deref(), Some("urdf" | "xml")) {
        return Ok(Some(UrdfSource {
            path: model.to_path_buf(),
            base_link: base.map(str::to_string),
            tip_link: tip.map(str::to_string),
        }));
    }
    #[derive(serde::Deserialize)]
    struct Head {
        convention: Option<String>,
        urdf: Option<String>,
        base_link: Option<String>,
        tip_link: Option<String>,
    }
    let src = crate::read_model(model)?;
    let h: Head = toml::from_str(&src).map_err(|e| Error::RobotFile {
        path: model.to_path_buf(),
        line: 1,
        column: 1,
        message: e.message().to_string(),
    })?;
    Ok(match (h.convention.as_deref(), h.urdf) {
        (Some("urdf"), Some(u)) => Some(UrdfSource {
            path: model.parent().unwrap_or(Path::new(".")).join(u),
            base_link: h.base_link,
            tip_link: h.tip_link,
        }),
        _ => None,
    })
}

/// Reads the URDF at `path` and builds the chain from `base` to `tip`.
///
/// Without `base`, the URDF's root link is used; without `tip`, the one leaf
/// link below the base (a branched tree, such as a hand with two fingers,
/// needs `tip` to say which branch).
///
/// # Errors
/// [`Error::Io`], [`Error::UrdfParse`], [`Error::UrdfUnknownLink`],
/// [`Error::UrdfNoPath`], [`Error::UrdfAmbiguous`], [`Error::UrdfJointType`],
/// and [`Error::InvalidJoint`] for a zero axis or upside-down limits.
pub fn load_urdf(path: &Path, base: Option<&str>, tip: Option<&str>) -> Result<SerialChain> {
    let src = crate::read_model(path)?;
    parse_urdf(path, &src, base, tip)
}

/// `src` with every XML comment blanked (same length, same lines): xacro
/// left in a comment is harmless.
fn without_comments(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let mut rest = src;
    while let Some(open) = rest.find("<!--") {
        out.push_str(&rest[..open]);
        let body = &rest[open..];
        let close = body.find("-->").map_or(body.len(), |c| c + 3);
        // One blank per byte, so that offsets into `out` are offsets into
        // `src`.
        out.extend(
            body[..close].chars().flat_map(|c| {
                std::iter::repeat_n(if c == '\n' { '\n' } else { ' ' }, c.len_utf8())
            }),
        );
        rest = &body[close..];
    }
    out.push_str(rest);
    out
}

/// [`load_urdf`] from the URDF's text; `path` names it in errors.
///
/// # Errors
/// As [`load_urdf`], except [`Error::Io`].
pub fn parse_urdf(
    path: &Path,
    src: &str,
    base: Option<&str>,
    tip: Option<&str>,
) -> Result<SerialChain> {
    let code = without_comments(src);
    if let Some(at) = code.find("${").or_else(|| code.find("$(")) {
        let line = code[..at].matches('\n').count() + 1;
        let end = code[at..]
            .find('}')
            .map_or(at + 2, |e| at + e + 1)
            .min(at + 60);
        return Err(Error::UrdfInvalid {
            path: path.to_path_buf(),
            message: format!(
                "line {line}: `{}` is a xacro expression: expand the file first (`xacro robot.urdf.xacro > robot.urdf`, or `ros2 run xacro xacro …`)",
                code.get(at..end).unwrap_or("${")
            ),
        });
    }
    let robot = urdf_rs::read_from_string(src).map_err(|e| Error::UrdfParse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let links: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    // Every joint joins two links of the file: one that names a missing
    // link would cut the chain there without a word.
    for j in &robot.joints {
        for (end, l) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains(&l.as_str()) {
                return Err(Error::UrdfInvalid {
                    path: path.to_path_buf(),
                    message: format!(
                        "joint `{}`: its {end} link `{l}` is not in the file (links: {}); fix the name or add the link",
                        j.name,
                        list(&links)
                    ),
                });
            }
        }
    }
    let by_child: HashMap<&str, &urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    let mut children: HashMap<&str, Vec<&str>> = HashMap::new();
    for j in &robot.joints {
        children
            .entry(j.parent.link.as_str())
            .or_default()
            .push(j.child.link.as_str());
    }
    let known = |l: &str| -> Result<()> {
        if links.contains(&l) {
            Ok(())
        } else {
            Err(Error::UrdfUnknownLink {
                path: path.to_path_buf(),
                link: l.to_string(),
                known: list(&links),
            })
        }
    };
    let base: &str = match base {
        Some(b) => {
            known(b)?;
            b
        }
        None => {
            let roots: Vec<&str> = links
                .iter()
                .copied()
                .filter(|l| !by_child.contains_key(l))
                .collect();
            match roots.as_slice() {
                [r] => r,
                _ => {
                    return Err(Error::UrdfAmbiguous {
                        path: path.to_path_buf(),
                        message: format!(
                            "the URDF has {} root links ({}); name the base link (--base LINK / base_link)",
                            roots.len(),
                            list(&roots)
                        ),
                    });
                }
            }
        }
    };
    let tip: &str = match tip {
        Some(t) => {
            known(t)?;
            t
        }
        None => {
            let mut leaves = Vec::new();
            let mut stack = vec![base];
            while let Some(l) = stack.pop() {
                match children.get(l) {
                    Some(c) if !c.is_empty() => stack.extend(c.iter().copied()),
                    _ => leaves.push(l),
                }
            }
            match leaves.as_slice() {
                [t] => t,
                _ => {
                    return Err(Error::UrdfAmbiguous {
                        path: path.to_path_buf(),
                        message: format!(
                            "the tree below `{base}` branches into {} tips ({}); name the tip link (--tip LINK / tip_link)",
                            leaves.len(),
                            list(&leaves)
                        ),
                    });
                }
            }
        }
    };
    // Walk up from the tip to the base.
    let mut path_joints = Vec::new();
    let mut link = tip;
    while link != base {
        match by_child.get(link) {
            Some(j) => {
                path_joints.push(*j);
                link = j.parent.link.as_str();
            }
            None => {
                return Err(Error::UrdfNoPath {
                    path: path.to_path_buf(),
                    base: base.to_string(),
                    tip: tip.to_string(),
                });
            }
        }
    }
    path_joints.reverse();

    let mut joints = Vec::new();
    let mut pending = UnitDualQuaternion::IDENTITY;
    for j in path_joints {
        let o = origin(&j.origin);
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => {
                pending = pending * o;
                continue;
            }
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(Error::UrdfJointType {
                    path: path.to_path_buf(),
                    joint: j.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        };
        let continuous = j.joint_type == urdf_rs::JointType::Continuous;
        let l = &j.limit;
        // URDF requires `velocity`; a zero or missing value means "not given".
        let velocity = if l.velocity > 0.0 {
            l.velocity
        } else {
            f64::INFINITY
        };
        let limits = if continuous {
            JointLimits {
                velocity,
                ..JointLimits::NONE
            }
        } else {
            JointLimits {
                lower: l.lower,
                upper: l.upper,
                velocity,
            }
        };
        joints.push(Joint {
            name: j.name.clone(),
            kind,
            axis: *j.axis.xyz,
            before: pending * o,
            after: UnitDualQuaternion::IDENTITY,
            limits,
            resolution: DEFAULT_RESOLUTION,
        });
        pending = UnitDualQuaternion::IDENTITY;
    }
    let chain = SerialChain::new(robot.name.clone(), joints).map_err(|e| match e {
        Error::EmptyChain => Error::UrdfNoJoints {
            path: path.to_path_buf(),
            base: base.to_string(),
            tip: tip.to_string(),
        },
        other => other,
    })?;
    Ok(chain.with_effector(pending))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"<robot name="r">
  <link name="base"/><link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="PARENT"/><child link="l2"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

    #[test]
    fn a_joint_whose_parent_is_missing_is_an_error() {
        let p = Path::new("r.urdf");
        assert_eq!(
            parse_urdf(p, &TWO.replace("PARENT", "l1"), None, None)
                .unwrap()
                .dof(),
            2
        );
        let e = parse_urdf(p, &TWO.replace("PARENT", "l_typo"), None, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("joint `j2`: its parent link `l_typo` is not in the file"),
            "{e}"
        );
    }

    #[test]
    fn unexpanded_xacro_is_an_error_with_a_hint() {
        // In a comment it is harmless.
        let commented = TWO.replace("PARENT", "l1").replace(
            "<link name=\"base\"/>",
            "<!-- <link name=\"${prefix}é\"/> --><link name=\"base\"/>",
        );
        assert!(parse_urdf(Path::new("r.urdf"), &commented, None, None).is_ok());
        let src = TWO
            .replace("PARENT", "l1")
            .replace("\"l2\"", "\"${prefix}l2\"");
        let e = parse_urdf(Path::new("r.urdf"), &src, None, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`${prefix}` is a xacro expression"), "{e}");
        assert!(e.contains("xacro robot.urdf.xacro > robot.urdf"), "{e}");
        assert!(e.contains("line 2"), "{e}");
    }
}

//! A robot's MJCF model, generated from its kinematic chain, with the
//! abdominal wall at its trocar.
//!
//! Every joint of the chain becomes a body whose frame is the joint frame
//! (`after[i−1] · before[i]` from its parent; the base and `before[0]` for
//! the first), with a hinge or slide joint about the chain's axis. A link
//! is a capsule from its joint to the next one (a sphere where the two
//! coincide) of a stated mass, its inertia computed by MuJoCo from the
//! capsule: an approximation of the real arm, documented in
//! `docs/physics.md`. Collisions are off (the supervisor's shaft check
//! guards the arms; MuJoCo's contacts would only add a second, different
//! model of the same solids).
//!
//! **The wall.** The shaft carries a small body that slides along the
//! effector's z axis (the shaft); a body in the world at the trocar point
//! slides in the wall's plane (the two directions normal to the shaft at
//! the start) on springs of the wall's stiffness and damping; a `connect`
//! equality keeps the two points together. So the shaft may slide in and
//! out of the port and pivot about it freely, and a shaft that leaves the
//! RCM drags the wall sideways: the wall's two slide positions are the
//! displacement of the tissue and `k·d + c·ḋ` the force on it.

use std::io;

use quick_xml::Writer;
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{JointKind, SerialChain};

use crate::urdf::Inertial;
use crate::{Error, Result};

/// The joint that lets the shaft slide through the port.
pub const SHAFT_SLIDE: &str = "trocar_shaft_slide";
/// The wall's two slide joints (its plane's x and y).
pub const WALL_JOINTS: [&str; 2] = ["trocar_wall_x", "trocar_wall_y"];

/// Default abdominal wall stiffness, N/m (see `docs/physics.md`).
pub const DEFAULT_WALL_STIFFNESS: f64 = 1000.0;
/// Default abdominal wall damping, N·s/m.
pub const DEFAULT_WALL_DAMPING: f64 = 5.0;

/// The abdominal wall at the trocar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// The trocar point, in the chain's world frame, m.
    pub point: [f64; 3],
    /// Lateral stiffness, N/m.
    pub stiffness: f64,
    /// Lateral damping, N·s/m.
    pub damping: f64,
}

/// What the generated model is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelOptions {
    /// The physics time step, s.
    pub timestep: f64,
    /// Each link's mass, kg (one per joint).
    pub link_masses: Vec<f64>,
    /// The links' capsule radius, m.
    pub link_radius: f64,
    /// Position actuator stiffness per joint, N·m/rad (N/m for a prismatic joint).
    pub kp: Vec<f64>,
    /// Position actuator damping per joint, N·m·s/rad.
    pub kv: Vec<f64>,
    /// Reflected rotor inertia per joint, kg·m².
    pub armature: f64,
    /// Viscous joint friction, N·m·s/rad.
    pub joint_damping: f64,
    /// Gravity compensated on every link (as an arm's own controller does).
    pub gravity_compensation: bool,
    /// The abdominal wall, when the robot holds a shaft through a trocar.
    pub wall: Option<Wall>,
    /// The robot's own mass properties per link (a URDF's,
    /// [`crate::urdf::urdf_inertials`]), instead of the capsules' masses;
    /// a link without one keeps its capsule's.
    pub inertials: Option<Vec<Option<Inertial>>>,
}

impl ModelOptions {
    /// Defaults for a chain of `n` joints: 1 ms steps, 2 kg links of
    /// 4 cm radius, stiff servos (kp 50 000, kv 800, armature 0.5 kg·m²,
    /// as a harmonic drive reflects its rotor), damping 0.5, gravity
    /// compensated, no wall.
    #[must_use]
    pub fn defaults(n: usize) -> Self {
        Self {
            timestep: 0.001,
            link_masses: vec![2.0; n],
            link_radius: 0.04,
            kp: vec![50_000.0; n],
            kv: vec![800.0; n],
            armature: 0.5,
            joint_damping: 0.5,
            gravity_compensation: true,
            wall: None,
            inertials: None,
        }
    }

    fn check(&self, n: usize) -> Result<()> {
        let bad = |what: &str, why: String| Err(Error::Option(format!("{what}: {why}")));
        if !(self.timestep.is_finite() && self.timestep > 0.0 && self.timestep <= 0.01) {
            return bad(
                "timestep",
                format!("{} s: must be in (0, 0.01] s", self.timestep),
            );
        }
        for (name, v, positive) in [
            ("link_masses", &self.link_masses, true),
            ("kp", &self.kp, true),
            ("kv", &self.kv, false),
        ] {
            if v.len() != n {
                return bad(name, format!("{} values for a {n}-joint robot", v.len()));
            }
            if let Some(x) = v
                .iter()
                .find(|x| !(x.is_finite() && (**x > 0.0 || !positive && **x == 0.0)))
            {
                return bad(
                    name,
                    format!("{x}: must be {}", if positive { "> 0" } else { "≥ 0" }),
                );
            }
        }
        for (name, x) in [
            ("link_radius", self.link_radius),
            ("armature", self.armature),
            ("joint_damping", self.joint_damping),
        ] {
            if !(x.is_finite() && x >= 0.0) || name == "link_radius" && x == 0.0 {
                return bad(name, format!("{x}: must be a positive number"));
            }
        }
        if let Some(v) = &self.inertials
            && v.len() != n
        {
            return bad("inertials", format!("{} for a {n}-joint robot", v.len()));
        }
        if let Some(w) = &self.wall {
            if !(w.stiffness.is_finite() && w.stiffness > 0.0) {
                return bad(
                    "wall_stiffness",
                    format!("{} N/m: must be > 0", w.stiffness),
                );
            }
            if !(w.damping.is_finite() && w.damping >= 0.0) {
                return bad("wall_damping", format!("{} N·s/m: must be ≥ 0", w.damping));
            }
            if w.point.iter().any(|x| !x.is_finite()) {
                return bad("trocar point", format!("{:?}: not finite", w.point));
            }
        }
        Ok(())
    }
}

/// A generated model and where its extra joints sit in `qpos`.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    /// The MJCF text.
    pub xml: String,
    /// The robot's joints: `qpos[0..dof]`, in the chain's order; then, with
    /// a wall, the shaft slide and the wall's x and y.
    pub dof: usize,
    /// Whether the model has the wall.
    pub wall: bool,
}

fn num(x: f64) -> String {
    // Rust prints the shortest text that reads back as the same double: the
    // model MuJoCo compiles is the one computed here, bit for bit.
    let s = format!("{x}");
    if s == "-0" { "0".into() } else { s }
}

fn vec3(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

fn quat(q: Quaternion) -> String {
    format!("{} {} {} {}", num(q.w), num(q.x), num(q.y), num(q.z))
}

fn list(v: &[f64]) -> String {
    v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(" ")
}

struct Xml {
    w: Writer<Vec<u8>>,
}

impl Xml {
    fn open(&mut self, tag: &str, attrs: &[(&str, &str)]) -> io::Result<()> {
        let e = BytesStart::new(tag).with_attributes(attrs.iter().copied());
        self.w.write_event(Event::Start(e))
    }
    fn close(&mut self, tag: &str) -> io::Result<()> {
        self.w.write_event(Event::End(BytesEnd::new(tag)))
    }
    fn empty(&mut self, tag: &str, attrs: &[(&str, &str)]) -> io::Result<()> {
        let e = BytesStart::new(tag).with_attributes(attrs.iter().copied());
        self.w.write_event(Event::Empty(e))
    }
    /// An empty element with `attrs`, and `range = "lower upper"` of the
    /// joint's limits when both are finite.
    fn limited(
        &mut self,
        tag: &str,
        attrs: &[(&str, String)],
        range: &str,
        j: &trocar_kinematics::Joint,
    ) -> io::Result<()> {
        let limits = (j.limits.lower.is_finite() && j.limits.upper.is_finite())
            .then(|| format!("{} {}", num(j.limits.lower), num(j.limits.upper)));
        let mut a: Vec<(&str, &str)> = attrs.iter().map(|(k, v)| (*k, v.as_str())).collect();
        if let Some(l) = &limits {
            a.push((range, l));
        }
        self.empty(tag, &a)
    }

    fn pose(&mut self, name: &str, x: &UnitDualQuaternion, gravcomp: bool) -> io::Result<()> {
        let (p, q) = (vec3(x.translation()), quat(x.rotation()));
        let mut attrs = vec![("name", name), ("pos", p.as_str()), ("quat", q.as_str())];
        if gravcomp {
            attrs.push(("gravcomp", "1"));
        }
        self.open("body", &attrs)
    }
}

/// A frame whose z axis is `z` (unit): the wall's plane is its x–y plane.
fn frame_with_z(z: [f64; 3]) -> Quaternion {
    let (zx, zy, zz) = (z[0], z[1], z[2]);
    // The shortest rotation from (0, 0, 1) to z; for z = −(0, 0, 1) a half
    // turn about x.
    if zz < -1.0 + 1e-12 {
        return Quaternion::new(0.0, 1.0, 0.0, 0.0);
    }
    let w = 1.0 + zz;
    let q = Quaternion::new(w, -zy, zx, 0.0);
    q.try_normalize().unwrap_or(Quaternion::ONE)
}

/// The MJCF of `chain` standing at `initial` (its keyframe `initial`),
/// with `opts`.
///
/// # Errors
/// [`Error::Option`] for an option out of range or a list of the wrong
/// length; [`Error::Model`] when `initial` has the wrong length or the
/// chain refuses it.
pub fn generate(chain: &SerialChain, initial: &[f64], opts: &ModelOptions) -> Result<Generated> {
    let n = chain.dof();
    opts.check(n)?;
    if initial.len() != n {
        return Err(Error::Model(format!(
            "initial_joints has {} values for a {n}-joint robot",
            initial.len()
        )));
    }
    let tip = chain
        .fkm(initial)
        .map_err(|e| Error::Model(format!("initial_joints: {e}")))?;
    write(chain, initial, opts, &tip).map_err(|e| Error::Model(format!("writing the MJCF: {e}")))
}

fn write(
    chain: &SerialChain,
    initial: &[f64],
    opts: &ModelOptions,
    tip: &UnitDualQuaternion,
) -> io::Result<Generated> {
    let n = chain.dof();
    let joints = chain.joints();
    let mut x = Xml {
        w: Writer::new_with_indent(Vec::new(), b' ', 2),
    };
    x.w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)))?;
    x.w.write_event(Event::Comment(quick_xml::events::BytesText::new(&format!(
        " {}: generated by trocar {} from its kinematic chain; links are capsules of stated masses (docs/physics.md) ",
        chain.name(),
        env!("CARGO_PKG_VERSION")
    ))))?;
    x.open("mujoco", &[("model", chain.name())])?;
    x.empty("compiler", &[("angle", "radian"), ("autolimits", "true")])?;
    x.empty(
        "option",
        &[
            ("timestep", &num(opts.timestep)),
            ("integrator", "implicitfast"),
            ("gravity", "0 0 -9.81"),
        ],
    )?;
    x.open("default", &[])?;
    x.empty(
        "joint",
        &[
            ("armature", &num(opts.armature)),
            ("damping", &num(opts.joint_damping)),
        ],
    )?;
    x.empty(
        "geom",
        &[
            ("contype", "0"),
            ("conaffinity", "0"),
            ("rgba", "0.75 0.75 0.78 1"),
        ],
    )?;
    x.close("default")?;
    x.open("worldbody", &[])?;
    for (i, j) in joints.iter().enumerate() {
        let from = if i == 0 {
            chain.base() * j.before
        } else {
            joints[i - 1].after * j.before
        };
        // The body is named after the joint's link: link1, link2, ….
        x.pose(&format!("link{}", i + 1), &from, opts.gravity_compensation)?;
        let kind = match j.kind {
            JointKind::Revolute => "hinge",
            JointKind::Prismatic => "slide",
        };
        let attrs = [
            ("name", j.name.clone()),
            ("type", kind.into()),
            ("axis", vec3(j.axis)),
        ];
        x.limited("joint", &attrs, "range", j)?;
        // From this joint to the next one's frame (or the effector).
        let to = if i + 1 < n {
            j.after * joints[i + 1].before
        } else {
            j.after * chain.effector()
        };
        let end = to.translation();
        let own = opts.inertials.as_ref().and_then(|v| v[i].as_ref());
        if let Some(m) = own {
            // The link's own mass properties; the capsule is only drawn.
            let full = list(&m.inertia);
            x.empty(
                "inertial",
                &[
                    ("pos", &vec3(m.com)),
                    ("mass", &num(m.mass)),
                    ("fullinertia", &full),
                ],
            )?;
        }
        let mass = num(if own.is_some() {
            0.0
        } else {
            opts.link_masses[i]
        });
        let r = num(opts.link_radius);
        if end.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-6 {
            x.empty("geom", &[("type", "sphere"), ("size", &r), ("mass", &mass)])?;
        } else {
            let fromto = format!("0 0 0 {}", vec3(end));
            x.empty(
                "geom",
                &[
                    ("type", "capsule"),
                    ("fromto", &fromto),
                    ("size", &r),
                    ("mass", &mass),
                ],
            )?;
        }
        if i + 1 == n {
            x.empty(
                "site",
                &[
                    ("name", "effector"),
                    ("pos", &vec3(end)),
                    ("quat", &quat(to.rotation())),
                ],
            )?;
            if opts.wall.is_some() {
                x.pose("trocar_shaft", &to, opts.gravity_compensation)?;
                x.empty(
                    "joint",
                    &[
                        ("name", SHAFT_SLIDE),
                        ("type", "slide"),
                        ("axis", "0 0 1"),
                        ("armature", "0"),
                        ("damping", "0"),
                    ],
                )?;
                x.empty(
                    "geom",
                    &[("type", "sphere"), ("size", "0.004"), ("mass", "0.01")],
                )?;
                x.empty("site", &[("name", "shaft_at_wall")])?;
                x.close("body")?;
            }
        }
    }
    for _ in 0..n {
        x.close("body")?;
    }
    let mut key = initial.to_vec();
    if let Some(w) = &opts.wall {
        // The wall's frame: at the trocar, z along the shaft at the start.
        let r = tip.rotation();
        let z = r.rotate([0.0, 0.0, 1.0]);
        let qw = frame_with_z(z);
        let e = tip.translation();
        let d = [w.point[0] - e[0], w.point[1] - e[1], w.point[2] - e[2]];
        // Where the shaft meets the wall's plane, and how far the wall is
        // pushed there at the start (zero when the robot starts at its
        // trocar, as it should).
        let s0 = d[0] * z[0] + d[1] * z[1] + d[2] * z[2];
        let on = [e[0] + s0 * z[0], e[1] + s0 * z[1], e[2] + s0 * z[2]];
        let off = [on[0] - w.point[0], on[1] - w.point[1], on[2] - w.point[2]];
        let (ax, ay) = (qw.rotate([1.0, 0.0, 0.0]), qw.rotate([0.0, 1.0, 0.0]));
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        key.extend([s0, dot(off, ax), dot(off, ay)]);
        let wall_pose = UnitDualQuaternion::from_rotation_translation(qw, w.point);
        // The wall compensates its own (small, arbitrary) weight: gravity
        // would otherwise sag it on its springs.
        x.pose("abdominal_wall", &wall_pose, true)?;
        let (k, c) = (num(w.stiffness), num(w.damping));
        for (name, axis) in WALL_JOINTS.iter().zip(["1 0 0", "0 1 0"]) {
            x.empty(
                "joint",
                &[
                    ("name", name),
                    ("type", "slide"),
                    ("axis", axis),
                    ("stiffness", &k),
                    ("damping", &c),
                    ("armature", "0"),
                ],
            )?;
        }
        x.empty(
            "geom",
            &[
                ("type", "sphere"),
                ("size", "0.006"),
                ("mass", "0.01"),
                ("rgba", "0.9 0.4 0.4 1"),
            ],
        )?;
        x.empty("site", &[("name", "trocar_port")])?;
        x.close("body")?;
    }
    x.close("worldbody")?;
    if opts.wall.is_some() {
        x.open("equality", &[])?;
        // As stiff as MuJoCo's soft constraints stay stable: a time
        // constant of two steps, critically damped; the compliance the
        // wall has is its own springs'.
        let solref = format!("{} 1", num(2.0 * opts.timestep));
        x.empty(
            "connect",
            &[
                ("name", "trocar"),
                ("site1", "shaft_at_wall"),
                ("site2", "trocar_port"),
                ("solref", &solref),
                ("solimp", "0.95 0.99 0.001"),
            ],
        )?;
        x.close("equality")?;
    }
    x.open("actuator", &[])?;
    for (i, j) in joints.iter().enumerate() {
        let attrs = [
            ("name", format!("{}_position", j.name)),
            ("joint", j.name.clone()),
            ("kp", num(opts.kp[i])),
            ("kv", num(opts.kv[i])),
        ];
        x.limited("position", &attrs, "ctrlrange", j)?;
    }
    x.close("actuator")?;
    x.open("keyframe", &[])?;
    x.empty(
        "key",
        &[
            ("name", "initial"),
            ("qpos", &list(&key)),
            ("ctrl", &list(initial)),
        ],
    )?;
    x.close("keyframe")?;
    x.close("mujoco")?;
    let mut bytes = x.w.into_inner();
    bytes.push(b'\n');
    let xml = String::from_utf8(bytes).map_err(io::Error::other)?;
    Ok(Generated {
        xml,
        dof: n,
        wall: opts.wall.is_some(),
    })
}

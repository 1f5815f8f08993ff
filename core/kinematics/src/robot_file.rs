//! trocar robot files: a small TOML format for DH and MDH robots, or a URDF
//! with the links to use and an effector frame. The format is documented in
//! `docs/robot-files.md`.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};
use toml::Spanned;
use trocar_dq::{Quaternion, UnitDualQuaternion};

use crate::chain::{DEFAULT_RESOLUTION, Joint, JointKind, JointLimits, SerialChain};
use crate::{Error, Result, urdf};

/// A number in a robot file: a TOML number, or a string with a multiple of
/// π (`"pi/2"`, `"-pi/2"`, `"3*pi/4"`, `"2pi"`) or degrees (`"90deg"`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Num(pub(crate) f64);

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number, or a string such as \"pi/2\", \"-3*pi/4\" or \"90deg\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Num, E> {
                // Joint values are far below 2^53: the conversion is exact.
                #[allow(clippy::cast_precision_loss)]
                Ok(Num(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<Num, E> {
                parse_num(v).map(Num).ok_or_else(|| {
                    E::custom(format!(
                        "`{v}` is not a number; write e.g. 1.5707963267948966, \"pi/2\", \"-3*pi/4\" or \"90deg\""
                    ))
                })
            }
        }
        d.deserialize_any(V)
    }
}

/// Parses `[-]k`, `[-][k*]pi[/m]`, `[-][k]pi[/m]` and `[-]kdeg`.
fn parse_num(s: &str) -> Option<f64> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    if let Ok(v) = s.parse::<f64>() {
        return Some(v);
    }
    if let Some(deg) = s.strip_suffix("deg") {
        return deg.parse::<f64>().ok().map(f64::to_radians);
    }
    let (neg, body) = match s.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, s.strip_prefix('+').unwrap_or(&s)),
    };
    let (num, den) = match body.split_once('/') {
        Some((n, d)) => (n, Some(d.parse::<f64>().ok()?)),
        None => (body, None),
    };
    let k = num.strip_suffix("pi")?;
    let k = k.strip_suffix('*').unwrap_or(k);
    let k = if k.is_empty() {
        1.0
    } else {
        k.parse::<f64>().ok()?
    };
    let mut v = k * std::f64::consts::PI;
    if let Some(d) = den {
        if d == 0.0 {
            return None;
        }
        v /= d;
    }
    Some(if neg { -v } else { v })
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum Convention {
    Dh,
    Mdh,
    Urdf,
}

#[derive(Debug, Clone, Copy, Deserialize, Default, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum JointType {
    #[default]
    Revolute,
    Prismatic,
}

#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct DhRow {
    #[serde(default)]
    theta: Num,
    #[serde(default)]
    d: Num,
    #[serde(default)]
    a: Num,
    #[serde(default)]
    alpha: Num,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct FrameSpec {
    translation: Option<[Num; 3]>,
    rpy: Option<[Num; 3]>,
    axis: Option<[Num; 3]>,
    angle: Option<Num>,
    dh: Option<DhRow>,
    mdh: Option<DhRow>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointSpec {
    name: Option<String>,
    #[serde(rename = "type", default)]
    kind: JointType,
    #[serde(default)]
    theta: Num,
    #[serde(default)]
    d: Num,
    #[serde(default)]
    a: Num,
    #[serde(default)]
    alpha: Num,
    lower: Num,
    upper: Num,
    velocity: Num,
    resolution: Option<Num>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotSpec {
    name: String,
    #[allow(
        dead_code,
        reason = "free text for people; read so that typos are caught"
    )]
    description: Option<String>,
    #[allow(
        dead_code,
        reason = "free text for people; read so that typos are caught"
    )]
    source: Option<String>,
    convention: Spanned<Convention>,
    base: Option<Spanned<FrameSpec>>,
    effector: Option<Spanned<FrameSpec>>,
    #[serde(default)]
    joints: Vec<Spanned<JointSpec>>,
    urdf: Option<Spanned<String>>,
    base_link: Option<String>,
    tip_link: Option<String>,
    /// Checked here; read by [`crate::load_tool`].
    tool: Option<Spanned<crate::tool::ToolSpec>>,
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let upto = &src[..offset.min(src.len())];
    let line = upto.matches('\n').count() + 1;
    let col = upto.rfind('\n').map_or(upto.len(), |p| upto.len() - p - 1) + 1;
    (line, col)
}

struct Ctx<'a> {
    path: &'a Path,
    src: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, message: impl Into<String>) -> Error {
        let (line, column) = line_col(self.src, span.start);
        Error::RobotFile {
            path: self.path.to_path_buf(),
            line,
            column,
            message: message.into(),
        }
    }
}

fn dh(row: &DhRow) -> UnitDualQuaternion {
    rz(row.theta.0) * tz(row.d.0) * tx(row.a.0) * rx(row.alpha.0)
}

fn mdh(row: &DhRow) -> UnitDualQuaternion {
    rx(row.alpha.0) * tx(row.a.0) * rz(row.theta.0) * tz(row.d.0)
}

fn rz(a: f64) -> UnitDualQuaternion {
    UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle([0.0, 0.0, 1.0], a))
}

fn rx(a: f64) -> UnitDualQuaternion {
    UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle([1.0, 0.0, 0.0], a))
}

fn tz(d: f64) -> UnitDualQuaternion {
    UnitDualQuaternion::from_translation([0.0, 0.0, d])
}

fn tx(a: f64) -> UnitDualQuaternion {
    UnitDualQuaternion::from_translation([a, 0.0, 0.0])
}

fn frame(ctx: &Ctx<'_>, spec: &Spanned<FrameSpec>, what: &str) -> Result<UnitDualQuaternion> {
    let f = spec.get_ref();
    let has_pose =
        f.translation.is_some() || f.rpy.is_some() || f.axis.is_some() || f.angle.is_some();
    let conflict = |m: &str| ctx.err(spec.span(), format!("[{what}]: {m}"));
    match (&f.dh, &f.mdh) {
        (Some(_), Some(_)) => return Err(conflict("give either `dh` or `mdh`, not both")),
        (Some(_), None) | (None, Some(_)) if has_pose => {
            return Err(conflict(
                "a DH row (`dh`/`mdh`) cannot be combined with `translation`, `rpy`, `axis` or `angle`",
            ));
        }
        (Some(row), None) => return Ok(dh(row)),
        (None, Some(row)) => return Ok(mdh(row)),
        (None, None) => {}
    }
    let rotation = match (&f.rpy, &f.axis, &f.angle) {
        (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
            return Err(conflict(
                "give the rotation either as `rpy` or as `axis` + `angle`",
            ));
        }
        (Some(rpy), None, None) => Quaternion::from_rpy(rpy[0].0, rpy[1].0, rpy[2].0),
        (None, Some(axis), Some(angle)) => {
            let a = [axis[0].0, axis[1].0, axis[2].0];
            if a.iter().map(|v| v * v).sum::<f64>() < 1e-24 {
                return Err(conflict("`axis` must not be zero"));
            }
            Quaternion::from_axis_angle(a, angle.0)
        }
        (None, Some(_), None) => return Err(conflict("`axis` needs an `angle`")),
        (None, None, Some(_)) => return Err(conflict("`angle` needs an `axis`")),
        (None, None, None) => Quaternion::ONE,
    };
    let t = f.translation.map_or([0.0; 3], |t| [t[0].0, t[1].0, t[2].0]);
    Ok(UnitDualQuaternion::from_rotation_translation(rotation, t))
}

fn joint(
    ctx: &Ctx<'_>,
    convention: Convention,
    i: usize,
    spec: &Spanned<JointSpec>,
) -> Result<Joint> {
    let j = spec.get_ref();
    let name = j.name.clone().unwrap_or_else(|| format!("joint{}", i + 1));
    let at = |m: String| ctx.err(spec.span(), format!("joints[{i}] ({name}): {m}"));
    let values = [
        ("theta", j.theta.0),
        ("d", j.d.0),
        ("a", j.a.0),
        ("alpha", j.alpha.0),
        ("lower", j.lower.0),
        ("upper", j.upper.0),
        ("velocity", j.velocity.0),
    ];
    for (field, v) in values {
        if v.is_nan() || (v.is_infinite() && !matches!(field, "lower" | "upper")) {
            return Err(at(format!("`{field}` is {v}; it must be a finite number")));
        }
    }
    if j.lower.0 > j.upper.0 {
        return Err(at(format!(
            "`lower` ({}) is above `upper` ({})",
            j.lower.0, j.upper.0
        )));
    }
    if j.velocity.0 <= 0.0 {
        return Err(at(format!("`velocity` ({}) must be > 0", j.velocity.0)));
    }
    let resolution = j.resolution.map_or(DEFAULT_RESOLUTION, |r| r.0);
    if !(resolution.is_finite() && resolution > 0.0) {
        return Err(at(format!("`resolution` ({resolution}) must be > 0")));
    }
    let row = |theta: f64, d: f64| DhRow {
        theta: Num(theta),
        d: Num(d),
        a: j.a,
        alpha: j.alpha,
    };
    // Split each row into what comes before the joint's own motion and after.
    let (kind, before, after) = match (convention, j.kind) {
        // Standard DH: Rz(θ) Tz(d) Tx(a) Rx(α).
        (Convention::Dh, JointType::Revolute) => {
            (JointKind::Revolute, rz(j.theta.0), dh(&row(0.0, j.d.0)))
        }
        (Convention::Dh, JointType::Prismatic) => (
            JointKind::Prismatic,
            rz(j.theta.0) * tz(j.d.0),
            tx(j.a.0) * rx(j.alpha.0),
        ),
        // Modified DH (Craig): Rx(α) Tx(a) Rz(θ) Tz(d).
        (Convention::Mdh, JointType::Revolute) => (
            JointKind::Revolute,
            rx(j.alpha.0) * tx(j.a.0) * rz(j.theta.0),
            tz(j.d.0),
        ),
        (Convention::Mdh, JointType::Prismatic) => (
            JointKind::Prismatic,
            mdh(&row(j.theta.0, j.d.0)),
            UnitDualQuaternion::IDENTITY,
        ),
        (Convention::Urdf, _) => {
            return Err(at(
                "a `urdf` robot takes its joints from the URDF; remove [[joints]]".into(),
            ));
        }
    };
    Ok(Joint {
        name,
        kind,
        axis: [0.0, 0.0, 1.0],
        before,
        after,
        limits: JointLimits {
            lower: j.lower.0,
            upper: j.upper.0,
            velocity: j.velocity.0,
        },
        resolution,
    })
}

/// Parses a robot file from its text; `path` names it in errors and anchors
/// a relative `urdf` path.
///
/// # Errors
/// [`Error::RobotFile`] with the line and column of the problem, or the
/// errors of [`crate::load_urdf`] for a URDF robot.
pub fn parse_robot_file(path: &Path, src: &str) -> Result<SerialChain> {
    let ctx = Ctx { path, src };
    let spec: RobotSpec = toml::from_str(src).map_err(|e| {
        let span = e.span().unwrap_or(0..0);
        ctx.err(span, e.message().to_string())
    })?;
    let convention = *spec.convention.get_ref();
    if let Some(t) = &spec.tool {
        t.get_ref().tool().map_err(|m| ctx.err(t.span(), m))?;
    }
    let mut chain = if convention == Convention::Urdf {
        let Some(file) = &spec.urdf else {
            return Err(ctx.err(
                spec.convention.span(),
                "convention = \"urdf\" needs `urdf = \"path/to/robot.urdf\"` (relative to this file)",
            ));
        };
        if let Some(j) = spec.joints.first() {
            return Err(ctx.err(
                j.span(),
                "a `urdf` robot takes its joints from the URDF; remove [[joints]]",
            ));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let urdf_path: PathBuf = dir.join(file.get_ref());
        urdf::load_urdf(
            &urdf_path,
            spec.base_link.as_deref(),
            spec.tip_link.as_deref(),
        )?
    } else {
        if let Some(u) = &spec.urdf {
            return Err(ctx.err(u.span(), "`urdf` only goes with convention = \"urdf\""));
        }
        if spec.joints.is_empty() {
            return Err(ctx.err(
                spec.convention.span(),
                "the robot has no joints: add one [[joints]] table per joint",
            ));
        }
        let joints = spec
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| joint(&ctx, convention, i, j))
            .collect::<Result<Vec<_>>>()?;
        SerialChain::new(spec.name.clone(), joints)?
    };
    chain = chain.renamed(spec.name.clone());
    if let Some(b) = &spec.base {
        chain.set_base(frame(&ctx, b, "base")?);
    }
    if let Some(e) = &spec.effector {
        // The effector of a URDF robot goes after the frames the URDF gives.
        let e = frame(&ctx, e, "effector")?;
        let eff = chain.effector() * e;
        chain.set_effector(eff);
    }
    Ok(chain)
}

/// Reads and parses a robot file (see [`parse_robot_file`]).
///
/// # Errors
/// [`Error::Io`] when the file cannot be read; otherwise as
/// [`parse_robot_file`].
pub fn load_robot_file(path: &Path) -> Result<SerialChain> {
    let src = crate::read_model(path)?;
    parse_robot_file(path, &src)
}

/// A frame written as a TOML table (`translation = [x, y, z]` with `rpy =
/// [r, p, y]` or `axis` + `angle`; numbers or expressions like `"pi/2"`),
/// e.g. a robot's `base` in a workspace; `label` names it in errors.
///
/// # Errors
/// [`Error::RobotFile`] naming the field at fault.
pub fn frame_from_table(label: &Path, table: &toml::Table) -> Result<UnitDualQuaternion> {
    #[derive(Deserialize)]
    struct Wrap {
        frame: Spanned<FrameSpec>,
    }
    let mut outer = toml::Table::new();
    outer.insert("frame".into(), toml::Value::Table(table.clone()));
    let src = toml::to_string(&outer).unwrap_or_default();
    let ctx = Ctx {
        path: label,
        src: &src,
    };
    let w: Wrap = toml::from_str(&src)
        .map_err(|e| ctx.err(e.span().unwrap_or(0..0), e.message().to_string()))?;
    frame(&ctx, &w.frame, "base")
}

#[cfg(test)]
mod tests {
    use super::parse_num;
    use std::f64::consts::PI;

    #[test]
    fn numbers_with_pi_and_degrees() {
        assert_eq!(parse_num("pi/2"), Some(PI / 2.0));
        assert_eq!(parse_num("-pi/2"), Some(-PI / 2.0));
        assert_eq!(parse_num("3*pi/4"), Some(3.0 * PI / 4.0));
        assert_eq!(parse_num("2pi"), Some(2.0 * PI));
        assert_eq!(parse_num("90deg"), Some(PI / 2.0));
        assert_eq!(parse_num("0.25"), Some(0.25));
        assert_eq!(parse_num("pie"), None);
        assert_eq!(parse_num("pi/0"), None);
        assert_eq!(parse_num(""), None);
    }
}

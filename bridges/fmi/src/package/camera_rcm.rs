//! The exported RCM camera controller's interface: value references
//! shared with the exporter's binary, and its `modelDescription.xml`,
//! written with an XML writer (quick-xml), so names and descriptions are
//! escaped by construction, with a unit on every real variable.

use std::io;

use quick_xml::Writer;
use quick_xml::events::{BytesDecl, Event};

use crate::FmiVersion;

/// The binary's file name (without `lib` and extension) and the FMU's
/// model identifier.
pub const MODEL_IDENTIFIER: &str = "trocar_camera_rcm";
/// The library cargo builds (`libtrocar_fmu_camera_rcm.so`).
pub const LIBRARY: &str = "trocar_fmu_camera_rcm";
/// The settings file inside `resources/`.
pub const SETTINGS_FILE: &str = "trocar-camera-rcm.toml";
/// The four camera command inputs (thesis §3.2: α, β, γ, z).
pub const COMMANDS: [&str; 4] = ["u_alpha", "u_beta", "u_gamma", "u_z"];
/// The real parameters, in value-reference order after the outputs.
pub const REAL_PARAMETERS: [(&str, &str); 5] = [
    ("gain", "K, the control gain [1/s]"),
    (
        "period",
        "the controller period: every doStep must be this long [s]",
    ),
    (
        "interpolation_threshold",
        "e_a, the error above which the path is interpolated",
    ),
    (
        "step_tolerance",
        "the error at which an interpolated point counts as reached",
    ),
    (
        "singularity_threshold",
        "sigma_min below which the controller halts",
    ),
];

/// Value references for an `n`-joint robot. Reals: commands 0–3, joint
/// positions `q_i` 4…, joint commands `q_cmd_i`, then `rcm_error`,
/// `task_error`, `halted`, then the real parameters. Integers:
/// `interpolation_points` = 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Joints.
    pub joints: u32,
}

impl Layout {
    /// Joint position input `i` (0-based).
    #[must_use]
    pub fn q(self, i: u32) -> u32 {
        4 + i
    }
    /// Joint command output `i`.
    #[must_use]
    pub fn q_cmd(self, i: u32) -> u32 {
        4 + self.joints + i
    }
    /// The RCM error output (m).
    #[must_use]
    pub fn rcm_error(self) -> u32 {
        4 + 2 * self.joints
    }
    /// The task error ‖e(k)‖ output.
    #[must_use]
    pub fn task_error(self) -> u32 {
        self.rcm_error() + 1
    }
    /// 1 while the controller halts (singularity, bad input), else 0.
    #[must_use]
    pub fn halted(self) -> u32 {
        self.rcm_error() + 2
    }
    /// Real parameter `k` of [`REAL_PARAMETERS`].
    #[must_use]
    pub fn real_parameter(self, k: u32) -> u32 {
        self.rcm_error() + 3 + k
    }
    /// How many real value references there are.
    #[must_use]
    pub fn reals(self) -> u32 {
        self.real_parameter(5)
    }
    /// FMI 3.0: `interpolation_points` (Int32; value references are
    /// unique across types there, so it follows the reals).
    #[must_use]
    pub fn interpolation_points_v3(self) -> u32 {
        self.reals()
    }
    /// FMI 3.0: the independent variable `time`.
    #[must_use]
    pub fn time_v3(self) -> u32 {
        self.reals() + 1
    }
}

/// What the exported controller starts with.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Joint names (from the robot), for the descriptions.
    pub joint_names: Vec<String>,
    /// Start values of the joint inputs (x_rcm is the effector pose
    /// there, as in the plugin).
    pub initial_joints: Vec<f64>,
    /// K (1/s).
    pub gain: f64,
    /// The period (s).
    pub period: f64,
    /// N.
    pub interpolation_points: u32,
    /// e_a.
    pub interpolation_threshold: f64,
    /// Step tolerance.
    pub step_tolerance: f64,
    /// Singularity threshold.
    pub singularity_threshold: f64,
    /// Where the robot came from, for the description.
    pub robot_name: String,
    /// Per joint, whether it is prismatic (its position in m, else rad).
    pub prismatic: Vec<bool>,
}

fn real(v: f64) -> String {
    crate::simulate::python_float(v)
}

/// The FMI 2.0 `modelDescription.xml` of the exported controller.
#[must_use]
pub fn model_description(s: &Settings, guid: &str) -> String {
    description(s, guid, FmiVersion::V2)
}

/// One variable of the description.
struct Var {
    name: String,
    value_reference: u32,
    /// Integer (else real).
    integer: bool,
    causality: &'static str,
    variability: &'static str,
    initial: Option<&'static str>,
    start: Option<String>,
    /// The unit (a real's; declared in `UnitDefinitions`).
    unit: Option<&'static str>,
    description: String,
}

/// The units the variables use, with their SI base-unit exponents
/// (`m`, `s`) as `UnitDefinitions` declares them; "1" is dimensionless.
const UNITS: [(&str, i32, i32); 5] = [
    ("rad", 0, 0),
    ("m", 1, 0),
    ("s", 0, 1),
    ("1/s", 0, -1),
    ("1", 0, 0),
];

/// The variables of the controller for `s`, in description order.
fn variables(s: &Settings, v3: bool) -> Vec<Var> {
    let n = u32::try_from(s.joint_names.len()).unwrap_or(0);
    let l = Layout { joints: n };
    let real = |name: String, vr, causality, variability, initial, start, unit, d: String| Var {
        name,
        value_reference: vr,
        integer: false,
        causality,
        variability,
        initial,
        start,
        unit: Some(unit),
        description: d,
    };
    let what = [
        ("rotation about the image x axis", "rad"),
        ("rotation about the image y axis", "rad"),
        ("rotation about the optical axis", "rad"),
        ("insertion along the shaft", "m"),
    ];
    let mut vars = Vec::new();
    for (k, (c, (d, unit))) in (0u32..).zip(COMMANDS.iter().zip(what)) {
        vars.push(real(
            (*c).into(),
            k,
            "input",
            "continuous",
            None,
            Some("0.0".into()),
            unit,
            format!("camera command: {d}"),
        ));
    }
    let unit = |i: u32| {
        if s.prismatic.get(i as usize).copied().unwrap_or(false) {
            "m"
        } else {
            "rad"
        }
    };
    for (i, name) in (0..n).zip(&s.joint_names) {
        let q = s.initial_joints.get(i as usize).copied().unwrap_or(0.0);
        vars.push(real(
            format!("q_{}", i + 1),
            l.q(i),
            "input",
            "continuous",
            None,
            Some(crate::simulate::python_float(q)),
            unit(i),
            format!("measured position of joint {name}"),
        ));
    }
    for (i, name) in (0..n).zip(&s.joint_names) {
        vars.push(real(
            format!("q_cmd_{}", i + 1),
            l.q_cmd(i),
            "output",
            "discrete",
            Some("calculated"),
            None,
            unit(i),
            format!("position command for joint {name}"),
        ));
    }
    for (name, vr, unit, d) in [
        (
            "rcm_error",
            l.rcm_error(),
            "m",
            "distance of the trocar point from the shaft line at the joints the step started from",
        ),
        (
            "task_error",
            l.task_error(),
            "1",
            "norm of the controller's task error e(k)",
        ),
        (
            "halted",
            l.halted(),
            "1",
            "1 while the controller holds (singularity, invalid input), else 0",
        ),
    ] {
        vars.push(real(
            name.into(),
            vr,
            "output",
            "discrete",
            Some("calculated"),
            None,
            unit,
            d.into(),
        ));
    }
    let values = [
        (s.gain, "1/s"),
        (s.period, "s"),
        (s.interpolation_threshold, "1"),
        (s.step_tolerance, "1"),
        (s.singularity_threshold, "1"),
    ];
    for (k, ((name, d), (v, unit))) in (0u32..).zip(REAL_PARAMETERS.iter().zip(values)) {
        vars.push(real(
            (*name).into(),
            l.real_parameter(k),
            "parameter",
            "fixed",
            Some("exact"),
            Some(crate::simulate::python_float(v)),
            unit,
            (*d).into(),
        ));
    }
    vars.push(Var {
        name: "interpolation_points".into(),
        value_reference: if v3 { l.interpolation_points_v3() } else { 0 },
        integer: true,
        causality: "parameter",
        variability: "fixed",
        initial: Some("exact"),
        start: Some(s.interpolation_points.to_string()),
        unit: None,
        description: "N, points of the constrained interpolation".into(),
    });
    vars
}

/// The `modelDescription.xml` of the exported controller for FMI 2.0 or
/// 3.0 (the same variables; 3.0 adds `time` and numbers the integer
/// after the reals).
#[must_use]
pub fn description(s: &Settings, guid: &str, version: FmiVersion) -> String {
    // Writing into a Vec cannot fail, and every piece is a &str: the
    // bytes are UTF-8.
    write_description(s, guid, version)
        .ok()
        .and_then(|b| String::from_utf8(b).ok())
        .unwrap_or_default()
}

fn write_description(s: &Settings, guid: &str, version: FmiVersion) -> io::Result<Vec<u8>> {
    let v3 = version == FmiVersion::V3;
    let vars = variables(s, v3);
    let n = u32::try_from(s.joint_names.len()).unwrap_or(0);
    let time = v3.then(|| Layout { joints: n }.time_v3());
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)))?;
    let desc = format!(
        "trocar's RCM camera controller (thesis ch. 3) for {}: camera commands and joint positions in, joint position commands out",
        s.robot_name
    );
    let tool = concat!("trocar ", env!("CARGO_PKG_VERSION"));
    let period = real(s.period);
    let root = w.create_element("fmiModelDescription").with_attributes([
        ("fmiVersion", if v3 { "3.0" } else { "2.0" }),
        ("modelName", "trocar_camera_rcm"),
        (if v3 { "instantiationToken" } else { "guid" }, guid),
        ("description", desc.as_str()),
        ("generationTool", tool),
        ("variableNamingConvention", "flat"),
    ]);
    let root = if v3 {
        root
    } else {
        root.with_attribute(("numberOfEventIndicators", "0"))
    };
    root.write_inner_content(|w| {
        let cs = w
            .create_element("CoSimulation")
            .with_attribute(("modelIdentifier", MODEL_IDENTIFIER))
            .with_attribute(("canHandleVariableCommunicationStepSize", "false"));
        if v3 {
            cs.with_attributes([
                ("canGetAndSetFMUState", "false"),
                ("canSerializeFMUState", "false"),
                ("providesIntermediateUpdate", "false"),
                ("hasEventMode", "false"),
                ("canReturnEarlyAfterIntermediateUpdate", "false"),
                ("fixedInternalStepSize", period.as_str()),
            ])
            .write_empty()?;
        } else {
            cs.with_attributes([
                ("canBeInstantiatedOnlyOncePerProcess", "false"),
                ("canGetAndSetFMUstate", "false"),
                ("canSerializeFMUstate", "false"),
                ("canNotUseMemoryManagementFunctions", "true"),
            ])
            .write_empty()?;
        }
        w.create_element("UnitDefinitions")
            .write_inner_content(|w| {
                for (name, m, s) in UNITS {
                    let unit = w.create_element("Unit").with_attribute(("name", name));
                    let (m, s) = (m.to_string(), s.to_string());
                    let mut base = vec![];
                    if m != "0" {
                        base.push(("m", m.as_str()));
                    }
                    if s != "0" {
                        base.push(("s", s.as_str()));
                    }
                    // `rad` is dimensionless in SI, as FMI writes it.
                    if name == "rad" {
                        base.push(("rad", "1"));
                    }
                    unit.write_inner_content(|w| {
                        w.create_element("BaseUnit")
                            .with_attributes(base)
                            .write_empty()
                            .map(|_| ())
                    })?;
                }
                Ok(())
            })?;
        w.create_element("DefaultExperiment")
            .with_attributes([
                ("startTime", "0.0"),
                ("stopTime", real(100.0 * s.period).as_str()),
                ("stepSize", period.as_str()),
            ])
            .write_empty()?;
        w.create_element("ModelVariables")
            .write_inner_content(|w| write_variables(w, &vars, time))?;
        w.create_element("ModelStructure")
            .write_inner_content(|w| write_structure(w, &vars, v3))?;
        Ok(())
    })?;
    let mut bytes = w.into_inner();
    bytes.push(b'\n');
    Ok(bytes)
}

/// The variables; on FMI 3.0 (`time` is its value reference) the
/// independent variable first.
fn write_variables(w: &mut Writer<Vec<u8>>, vars: &[Var], time: Option<u32>) -> io::Result<()> {
    let v3 = time.is_some();
    if let Some(time) = time {
        let time = time.to_string();
        w.create_element("Float64")
            .with_attributes([
                ("name", "time"),
                ("valueReference", time.as_str()),
                ("causality", "independent"),
                ("variability", "continuous"),
                ("unit", "s"),
                ("description", "simulation time"),
            ])
            .write_empty()?;
    }
    for v in vars {
        let vr = v.value_reference.to_string();
        let mut attrs = vec![
            ("name", v.name.as_str()),
            ("valueReference", vr.as_str()),
            ("causality", v.causality),
            ("variability", v.variability),
        ];
        if let Some(i) = v.initial {
            attrs.push(("initial", i));
        }
        attrs.push(("description", v.description.as_str()));
        let mut typed: Vec<(&str, &str)> = Vec::new();
        if let Some(u) = v.unit {
            typed.push(("unit", u));
        }
        if let Some(s) = &v.start {
            typed.push(("start", s.as_str()));
        }
        if v3 {
            let tag = if v.integer { "Int32" } else { "Float64" };
            // 3.0: the type's attributes on the variable, unit before start.
            w.create_element(tag)
                .with_attributes(attrs.into_iter().chain(typed))
                .write_empty()?;
        } else {
            let tag = if v.integer { "Integer" } else { "Real" };
            w.create_element("ScalarVariable")
                .with_attributes(attrs)
                .write_inner_content(|w| {
                    w.create_element(tag)
                        .with_attributes(typed)
                        .write_empty()
                        .map(|_| ())
                })?;
        }
    }
    Ok(())
}

/// Outputs and initial unknowns: indices (2.0: 1-based in
/// ModelVariables) or value references (3.0).
fn write_structure(w: &mut Writer<Vec<u8>>, vars: &[Var], v3: bool) -> io::Result<()> {
    let outputs: Vec<(String, String)> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == "output")
        .map(|(k, v)| ((k + 1).to_string(), v.value_reference.to_string()))
        .collect();
    if v3 {
        for tag in ["Output", "InitialUnknown"] {
            for (_, vr) in &outputs {
                w.create_element(tag)
                    .with_attribute(("valueReference", vr.as_str()))
                    .write_empty()?;
            }
        }
    } else {
        for tag in ["Outputs", "InitialUnknowns"] {
            w.create_element(tag).write_inner_content(|w| {
                for (i, _) in &outputs {
                    w.create_element("Unknown")
                        .with_attribute(("index", i.as_str()))
                        .write_empty()?;
                }
                Ok(())
            })?;
        }
    }
    Ok(())
}

//! Writing FMUs: the zip layout, and the model description of trocar's
//! exported camera controller (shared with the exporter's binary, so the
//! value references it serves and the ones the description promises are
//! the same numbers).

use std::io::Write;
use std::path::Path;

use crate::{Error, Result};

/// A file of an FMU: its path inside the archive and its bytes.
pub type FmuFile = (String, Vec<u8>);

/// Writes an FMU: `modelDescription.xml` and `files` (path inside the FMU,
/// bytes), deflated. Written to a temporary name and renamed, so a failure
/// leaves no half-written FMU behind.
///
/// # Errors
/// The file system's.
pub fn write_fmu(out: &Path, model_description: &str, files: &[FmuFile]) -> Result<()> {
    let io = |e: &dyn std::fmt::Display| Error::Io {
        path: out.to_path_buf(),
        message: e.to_string(),
    };
    let tmp = out.with_extension("fmu.partial");
    let f = std::fs::File::create(&tmp).map_err(|e| io(&e))?;
    let mut z = zip::ZipWriter::new(f);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    let write = |z: &mut zip::ZipWriter<std::fs::File>, name: &str, bytes: &[u8]| -> Result<()> {
        z.start_file(name, opts).map_err(|e| io(&e))?;
        z.write_all(bytes).map_err(|e| io(&e))
    };
    let result = (|| {
        write(&mut z, "modelDescription.xml", model_description.as_bytes())?;
        for (name, bytes) in files {
            write(&mut z, name, bytes)?;
        }
        z.finish().map_err(|e| io(&e))?;
        std::fs::rename(&tmp, out).map_err(|e| io(&e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// FNV-1a, 64 bits, from `seed`.
fn fnv(bytes: &[u8], seed: u64) -> u64 {
    let mut h = seed;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A GUID-shaped digest of `content`: the same content gives the same
/// guid, any change a different one (not a cryptographic hash).
#[must_use]
pub fn content_guid(content: &[u8]) -> String {
    let a = fnv(content, 0xcbf2_9ce4_8422_2325);
    let b = fnv(content, 0x8422_2325_cbf2_9ce4);
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

/// The exported RCM camera controller (`trocar fmu export --controller
/// camera-rcm`): its variables and their value references.
pub mod camera_rcm {
    use std::fmt::Write as _;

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
    }

    fn real(v: f64) -> String {
        crate::simulate::python_float(v)
    }

    /// The FMI 2.0 `modelDescription.xml` of the exported controller.
    #[must_use]
    pub fn model_description(s: &Settings, guid: &str) -> String {
        description(s, guid, crate::FmiVersion::V2)
    }

    /// One variable: `(name, value reference, type (2.0 name), causality,
    /// variability, initial, start, description)`.
    type Var = (
        String,
        u32,
        &'static str,
        &'static str,
        &'static str,
        Option<&'static str>,
        Option<String>,
        String,
    );

    /// The `modelDescription.xml` of the exported controller for FMI 2.0 or
    /// 3.0 (the same variables; 3.0 adds `time` and numbers the integer
    /// after the reals).
    #[must_use]
    pub fn description(s: &Settings, guid: &str, version: crate::FmiVersion) -> String {
        let v3 = version == crate::FmiVersion::V3;
        let n = u32::try_from(s.joint_names.len()).unwrap_or(0);
        let l = Layout { joints: n };
        let what = [
            "rotation about the image x axis",
            "rotation about the image y axis",
            "rotation about the optical axis",
            "insertion along the shaft",
        ];
        let mut vars: Vec<Var> = Vec::new();
        for (k, c) in (0u32..).zip(COMMANDS) {
            vars.push((
                c.into(),
                k,
                "Real",
                "input",
                "continuous",
                None,
                Some("0.0".into()),
                format!("camera command: {}", what[k as usize]),
            ));
        }
        for (i, name) in (0..n).zip(&s.joint_names) {
            let q = s.initial_joints.get(i as usize).copied().unwrap_or(0.0);
            vars.push((
                format!("q_{}", i + 1),
                l.q(i),
                "Real",
                "input",
                "continuous",
                None,
                Some(real(q)),
                format!("measured position of {name}"),
            ));
        }
        for (i, name) in (0..n).zip(&s.joint_names) {
            vars.push((
                format!("q_cmd_{}", i + 1),
                l.q_cmd(i),
                "Real",
                "output",
                "discrete",
                Some("calculated"),
                None,
                format!("position command for {name}"),
            ));
        }
        for (name, vr, desc) in [
            (
                "rcm_error",
                l.rcm_error(),
                "distance of the trocar point from the shaft line at the joints the step started from [m]",
            ),
            (
                "task_error",
                l.task_error(),
                "norm of the controller's task error e(k)",
            ),
            (
                "halted",
                l.halted(),
                "1 while the controller holds (singularity, invalid input), else 0",
            ),
        ] {
            vars.push((
                name.into(),
                vr,
                "Real",
                "output",
                "discrete",
                Some("calculated"),
                None,
                desc.into(),
            ));
        }
        let values = [
            s.gain,
            s.period,
            s.interpolation_threshold,
            s.step_tolerance,
            s.singularity_threshold,
        ];
        for (k, ((name, desc), v)) in (0u32..).zip(REAL_PARAMETERS.iter().zip(values)) {
            vars.push((
                (*name).into(),
                l.real_parameter(k),
                "Real",
                "parameter",
                "fixed",
                Some("exact"),
                Some(real(v)),
                (*desc).into(),
            ));
        }
        vars.push((
            "interpolation_points".into(),
            if v3 { l.interpolation_points_v3() } else { 0 },
            "Integer",
            "parameter",
            "fixed",
            Some("exact"),
            Some(s.interpolation_points.to_string()),
            "N, points of the constrained interpolation".into(),
        ));
        let mut x = String::new();
        let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
        let desc = format!(
            "trocar's RCM camera controller (thesis ch. 3) for {}: camera commands and joint positions in, joint position commands out",
            s.robot_name.replace(['"', '<', '&'], "'")
        );
        let tool = concat!("trocar ", env!("CARGO_PKG_VERSION"));
        if v3 {
            let _ = writeln!(
                x,
                r#"<fmiModelDescription fmiVersion="3.0" modelName="trocar_camera_rcm" instantiationToken="{guid}" description="{desc}" generationTool="{tool}" variableNamingConvention="flat">"#
            );
            let _ = writeln!(
                x,
                r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false" hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false" fixedInternalStepSize="{}"/>"#,
                real(s.period)
            );
        } else {
            let _ = writeln!(
                x,
                r#"<fmiModelDescription fmiVersion="2.0" modelName="trocar_camera_rcm" guid="{guid}" description="{desc}" generationTool="{tool}" variableNamingConvention="flat" numberOfEventIndicators="0">"#
            );
            let _ = writeln!(
                x,
                r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" canNotUseMemoryManagementFunctions="true"/>"#
            );
        }
        let _ = writeln!(
            x,
            r#"  <DefaultExperiment startTime="0.0" stopTime="{}" stepSize="{}"/>"#,
            real(100.0 * s.period),
            real(s.period)
        );
        let _ = writeln!(x, "  <ModelVariables>");
        if v3 {
            let _ = writeln!(
                x,
                r#"    <Float64 name="time" valueReference="{}" causality="independent" variability="continuous" description="simulation time [s]"/>"#,
                l.time_v3()
            );
        }
        for (name, vr, ty, caus, var, init, start, d) in &vars {
            let init = init
                .map(|i| format!(r#" initial="{i}""#))
                .unwrap_or_default();
            let attrs = format!(
                r#"name="{name}" valueReference="{vr}" causality="{caus}" variability="{var}"{init} description="{d}""#
            );
            let start = start
                .as_ref()
                .map(|v| format!(r#" start="{v}""#))
                .unwrap_or_default();
            if v3 {
                let ty3 = if *ty == "Real" { "Float64" } else { "Int32" };
                let _ = writeln!(x, "    <{ty3} {attrs}{start}/>");
            } else {
                let _ = writeln!(
                    x,
                    "    <ScalarVariable {attrs}><{ty}{start}/></ScalarVariable>"
                );
            }
        }
        let _ = writeln!(x, "  </ModelVariables>");
        let _ = writeln!(x, "  <ModelStructure>");
        // Indices (2.0: 1-based in ModelVariables) or value references (3.0).
        let outputs: Vec<(usize, u32)> = vars
            .iter()
            .enumerate()
            .filter(|(_, v)| v.3 == "output")
            .map(|(k, v)| (k + 1, v.1))
            .collect();
        if v3 {
            for (_, vr) in &outputs {
                let _ = writeln!(x, r#"    <Output valueReference="{vr}"/>"#);
            }
            for (_, vr) in &outputs {
                let _ = writeln!(x, r#"    <InitialUnknown valueReference="{vr}"/>"#);
            }
        } else {
            for tag in ["Outputs", "InitialUnknowns"] {
                let _ = writeln!(x, "    <{tag}>");
                for (i, _) in &outputs {
                    let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
                }
                let _ = writeln!(x, "    </{tag}>");
            }
        }
        let _ = writeln!(x, "  </ModelStructure>");
        let _ = writeln!(x, "</fmiModelDescription>");
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guids_follow_content() {
        let a = content_guid(b"abc");
        assert_eq!(a, content_guid(b"abc"));
        assert_ne!(a, content_guid(b"abd"));
        assert_eq!(a.len(), 38);
    }

    #[test]
    fn the_exported_description_parses_with_its_layout() {
        let s = camera_rcm::Settings {
            joint_names: (1..=7).map(|i| format!("j{i}")).collect(),
            initial_joints: vec![0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0],
            gain: 0.3,
            period: 1.0,
            interpolation_points: 5,
            interpolation_threshold: 0.01,
            step_tolerance: 0.001,
            singularity_threshold: 0.001,
            robot_name: "lwa3".into(),
        };
        let md = crate::ModelDescription::parse(&camera_rcm::model_description(&s, "{g}")).unwrap();
        let l = camera_rcm::Layout { joints: 7 };
        assert_eq!(md.require("q_cmd_7").unwrap().value_reference, l.q_cmd(6));
        assert_eq!(
            md.require("q_2").unwrap().start,
            Some(crate::Value::Real(0.75))
        );
        assert_eq!(
            md.require("singularity_threshold").unwrap().value_reference,
            l.reals() - 1
        );
        assert_eq!(
            md.require("interpolation_points").unwrap().start,
            Some(crate::Value::Integer(5))
        );
        let v3 = crate::ModelDescription::parse(&camera_rcm::description(
            &s,
            "{g}",
            crate::FmiVersion::V3,
        ))
        .unwrap();
        assert_eq!(v3.fmi_version, crate::FmiVersion::V3);
        assert_eq!(
            v3.require("time").unwrap().causality,
            crate::Causality::Independent
        );
        assert_eq!(
            v3.require("interpolation_points").unwrap().value_reference,
            l.interpolation_points_v3()
        );
        assert_eq!(v3.require("q_cmd_7").unwrap().value_reference, l.q_cmd(6));
        let mut vrs: Vec<u32> = v3.variables.iter().map(|v| v.value_reference).collect();
        vrs.sort_unstable();
        vrs.dedup();
        assert_eq!(
            vrs.len(),
            v3.variables.len(),
            "FMI 3.0 value references are unique"
        );
    }
}

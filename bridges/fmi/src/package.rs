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
pub mod camera_rcm;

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
            prismatic: vec![false; 7],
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

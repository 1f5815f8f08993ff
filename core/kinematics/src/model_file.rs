//! Reading a robot model file without trusting it: only a regular file
//! (not `/dev/zero`, a FIFO or a directory), and not over a size no robot
//! description reaches.

use std::io::Read as _;
use std::path::Path;

use crate::error::{Error, Result};

/// The largest model file read, bytes (64 MiB: the largest URDF we know of
/// without meshes is under 1 MiB).
pub const MAX_MODEL_BYTES: u64 = 64 << 20;

/// The text of the model file at `path`.
///
/// # Errors
/// [`Error::Io`] when it cannot be read; [`Error::ModelFile`] when it is not
/// a regular file, is larger than [`MAX_MODEL_BYTES`], or is not UTF-8.
pub fn read_model(path: &Path) -> Result<String> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let bad = |message: String| Error::ModelFile {
        path: path.to_path_buf(),
        message,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(bad(
            "not a regular file (a device, FIFO or directory); name the robot's URDF or robot file"
                .into(),
        ));
    }
    if meta.len() > MAX_MODEL_BYTES {
        return Err(bad(format!(
            "{} bytes: larger than any robot description ({MAX_MODEL_BYTES} bytes at most); is this the right file?",
            meta.len()
        )));
    }
    // Read at most the limit even if the file grows meanwhile.
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_MODEL_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_MODEL_BYTES {
        return Err(bad(format!(
            "grew past {MAX_MODEL_BYTES} bytes while being read"
        )));
    }
    String::from_utf8(bytes).map_err(|e| {
        bad(format!(
            "not UTF-8 text (byte {}); a URDF or robot file is text",
            e.utf8_error().valid_up_to()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_devices_directories_and_missing_files() {
        let dev = read_model(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(dev.contains("not a regular file"), "{dev}");
        let dir = read_model(Path::new("/")).unwrap_err().to_string();
        assert!(dir.contains("not a regular file"), "{dir}");
        assert!(matches!(
            read_model(Path::new("/nonexistent/robot.urdf")),
            Err(Error::Io { .. })
        ));
    }

    #[test]
    fn refuses_files_over_the_limit_and_binary_ones() {
        let d = std::env::temp_dir().join(format!("trocar-model-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let big = d.join("big.urdf");
        let f = std::fs::File::create(&big).unwrap();
        f.set_len(MAX_MODEL_BYTES + 1).unwrap();
        let e = read_model(&big).unwrap_err().to_string();
        assert!(e.contains("larger than any robot description"), "{e}");
        let bin = d.join("bin.urdf");
        std::fs::write(&bin, [0x3c, 0xff, 0xfe]).unwrap();
        assert!(
            read_model(&bin)
                .unwrap_err()
                .to_string()
                .contains("not UTF-8")
        );
        let ok = d.join("ok.toml");
        std::fs::write(&ok, "name = 'x'").unwrap();
        assert_eq!(read_model(&ok).unwrap(), "name = 'x'");
        std::fs::remove_dir_all(&d).unwrap();
    }
}

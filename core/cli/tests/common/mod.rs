//! Helpers of the `trocar` binary's tests: run it, find the repository,
//! the Python interpreter, one clear error line.
#![allow(
    dead_code,
    clippy::expect_used,
    reason = "each test file uses some of these; a panic is a failed test"
)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs `trocar ARGS` in the repository root.
pub(crate) fn trocar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("the binary runs")
}

/// The repository root.
pub(crate) fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Python interpreter: `$TROCAR_PYTHON`, else `python3`.
pub(crate) fn python() -> String {
    std::env::var("TROCAR_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Runs a command that must fail and returns its one error line.
pub(crate) fn error_line(args: &[&str]) -> String {
    let out = trocar(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{args:?} succeeded");
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    assert!(
        out.stdout.is_empty(),
        "{args:?} printed results despite the error"
    );
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: one error line, got {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    lines[0].to_string()
}

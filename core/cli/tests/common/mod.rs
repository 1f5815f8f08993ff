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

/// Runs tests/python/mcap_check.py (the PyPI `mcap` reader) on a file.
pub(crate) fn mcap_check(file: &std::path::Path, mode: &str) -> serde_json::Value {
    let out = Command::new(python())
        .arg(repo().join("tests/python/mcap_check.py"))
        .arg(file)
        .arg(mode)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "mcap reader failed on {}: {}\n(install: python3 -m pip install -r tests/requirements.txt)",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

/// Runs the main workspace into a fresh `trocar-<tag>-runs-<pid>` directory;
/// that directory and the run's MCAP.
pub(crate) fn run_main_quietly(tag: &str) -> (PathBuf, PathBuf) {
    let runs = std::env::temp_dir().join(format!("trocar-{tag}-runs-{}", std::process::id()));
    let mcap = run_quietly("workspaces/lwa3-camera.toml", &runs, &[]);
    (runs, mcap)
}

/// Runs workspace `ws` (with `extra` arguments) into `runs`, which must
/// end up holding one run; its MCAP.
pub(crate) fn run_quietly(ws: &str, runs: &std::path::Path, extra: &[&str]) -> PathBuf {
    let mut args = vec!["run", ws, "-q", "--runs-dir", runs.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = trocar(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    only_run_dir(runs).join("run.mcap")
}

pub(crate) fn only_run_dir(runs: &std::path::Path) -> PathBuf {
    let dirs: Vec<PathBuf> = std::fs::read_dir(runs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs[0].clone()
}

/// A shipped workspace (`workspaces/<name>`) written into `dir` as
/// `<tag>.toml` with its robot models found from there, its text changed by
/// `edit` and `extra` appended (instances and bindings); its path.
pub(crate) fn workspace_copy(
    dir: &std::path::Path,
    name: &str,
    tag: &str,
    edit: &dyn Fn(String) -> String,
    extra: &str,
) -> PathBuf {
    std::fs::create_dir_all(dir).expect("a temporary directory");
    let root = repo();
    let text = std::fs::read_to_string(root.join("workspaces").join(name))
        .expect("a shipped workspace")
        .replace(
            "model = \"robots/",
            &format!("model = \"{}/workspaces/robots/", root.display()),
        );
    let ws = dir.join(format!("{tag}.toml"));
    std::fs::write(&ws, edit(text) + extra).expect("the workspace is written");
    ws
}

/// An endoscope on the main workspaces' camera arm (`config` its
/// configuration lines), its image bound to `logger_input`.
pub(crate) fn endoscope_on(logger_input: &str, config: &str) -> String {
    format!(
        r#"
[[instances]]
name = "endoscope"
plugin = "sensor-endoscope"
robot = "camera_arm"
[instances.config]
{config}

[[bindings]]
from = "camera_arm_driver/joint_state"
to = "endoscope/joint_state"
[[bindings]]
from = "endoscope/image"
to = "{logger_input}"
"#
    )
}

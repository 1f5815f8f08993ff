//! Helpers shared by the integration tests: where the repository's files
//! are, and how to ask a Python reference implementation for numbers.
#![forbid(unsafe_code)]
#![allow(
    clippy::missing_panics_doc,
    clippy::expect_used,
    reason = "test support: a panic is a failed test"
)]

#[path = "plugins_support.rs"]
pub mod plugins;

#[path = "nodes_support.rs"]
pub mod nodes;

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

/// The repository root.
#[must_use]
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `workspaces/robots/<name>`.
#[must_use]
pub fn robot_file(name: &str) -> PathBuf {
    repo_root().join("workspaces/robots").join(name)
}

/// The Python interpreter: `$TROCAR_PYTHON`, else `python3`.
#[must_use]
pub fn python() -> String {
    std::env::var("TROCAR_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Runs `tests/python/<script>` with `input` as JSON on stdin and returns its
/// JSON output. Fails the test, with the install command, when Python or the
/// reference package is missing: a cross-check that silently skips proves
/// nothing.
#[must_use]
pub fn run_python(script: &str, input: &serde_json::Value) -> serde_json::Value {
    let path = repo_root().join("tests/python").join(script);
    let mut child = Command::new(python())
        .arg(&path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!(
                "cannot start {} ({e}); install Python 3 or set TROCAR_PYTHON",
                python()
            )
        });
    child
        .stdin
        .take()
        .expect("stdin is piped")
        .write_all(input.to_string().as_bytes())
        .expect("python reads its input");
    let out = child.wait_with_output().expect("python runs");
    assert!(
        out.status.success(),
        "{} failed:\n{}\nInstall the reference implementations with:\n  python3 -m pip install --pre -r tests/requirements.txt",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

/// `n` configurations of `chain` drawn uniformly within its joint limits
/// (each clamped to `±bound` for joints without finite ones), from `seed`.
#[must_use]
pub fn random_configurations(
    chain: &trocar_kinematics::SerialChain,
    n: usize,
    seed: u64,
    bound: f64,
) -> Vec<Vec<f64>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            chain
                .joints()
                .iter()
                .map(|j| rng.random_range(j.limits.lower.max(-bound)..=j.limits.upper.min(bound)))
                .collect()
        })
        .collect()
}

/// Reads a JSON array of numbers.
#[must_use]
pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

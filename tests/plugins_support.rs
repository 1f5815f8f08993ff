//! Building the C test plugins and writing test workspaces.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::repo_root;

/// A TCP port on loopback that was free a moment ago (for a test's Zenoh
/// endpoints): `trocar_zenoh::free_loopback_port`, below the ephemeral range.
#[must_use]
pub fn free_port() -> u16 {
    trocar_zenoh::free_loopback_port()
}

/// A fresh temporary directory for one test.
#[must_use]
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trocar-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Compiles C source `src` into the plugin library `libtrocar_plugin_<name>.so`
/// in `dir`, with the shipped header. Returns its path.
pub fn build_c_plugin(src: &Path, name: &str, dir: &Path) -> PathBuf {
    build_c_plugin_with(src, name, dir, &[])
}

/// [`build_c_plugin`] with extra compiler arguments (e.g. `-DNAME=value`).
pub fn build_c_plugin_with(src: &Path, name: &str, dir: &Path, extra: &[String]) -> PathBuf {
    let out = dir.join(format!("libtrocar_plugin_{}.so", name.replace('-', "_")));
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(cc)
        .args(["-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-I"])
        .arg(repo_root().join("core/plugin-api/include"))
        .args(extra)
        .arg(src)
        .arg("-o")
        .arg(&out)
        .arg("-lm")
        .status()
        .expect("a C compiler (cc) is installed");
    assert!(status.success(), "{} compiles", src.display());
    out
}

/// The directory the shipped plugins are built into (the test binary's
/// profile directory). Fails with the build command when they are missing.
#[must_use]
pub fn built_plugins_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf();
    assert!(
        dir.join("libtrocar_plugin_driver_sim.so").is_file(),
        "the plugins are not built in {}: run `cargo build --release --workspace` first (scripts/test does)",
        dir.display()
    );
    dir
}

/// Writes `text` as a workspace file in `dir`, with `@ROBOTS@` replaced by
/// the absolute path of `workspaces/robots`.
#[must_use]
pub fn write_workspace(dir: &Path, name: &str, text: &str) -> PathBuf {
    let robots = repo_root().join("workspaces/robots");
    let p = dir.join(name);
    std::fs::write(&p, text.replace("@ROBOTS@", &robots.display().to_string()))
        .expect("write workspace");
    p
}

/// Loads, checks (panicking with the problems) and prepares the workspace
/// file `ws` into `run`, then runs it on its own clock for `duration_s`
/// (its own `duration_s` when `None`).
#[must_use]
pub fn run_workspace(ws: &Path, run: &Path, duration_s: Option<f64>) -> trocar_runtime::RunReport {
    use trocar_runtime::{RunOptions, Workspace, check, prepare};
    let ws = Workspace::load(ws).unwrap_or_else(|p| panic!("{p}"));
    let prepared =
        prepare(check(ws).unwrap_or_else(|p| panic!("{p}")), run).unwrap_or_else(|p| panic!("{p}"));
    let mut opts = RunOptions::new(run.to_path_buf());
    opts.duration_s = duration_s;
    prepared.run(&opts, |_| {})
}

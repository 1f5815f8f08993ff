//! The Omega 7 plugin through the real plugin path and the SDK test double
//! (`libdhd.so` built from tests/dhd-double): each scenario is a `trocar
//! run` in its own process, with the double's script and force log in its
//! environment.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::{Path, PathBuf};
use std::process::Command;

use trocar_integration_tests::plugins::{built_plugins_dir, temp_dir, write_workspace};

const WORKSPACE: &str = r#"
name = "omega7-test"
[clock]
mode = "simulated"
rate_hz = 100.0
duration_s = 0.8

[[robots]]
name = "camera_arm"
model = "@ROBOTS@/schunk-lwa3-endoscope.toml"
initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]

[[instances]]
name = "surgeon"
plugin = "input-omega7"
[instances.config]
sdk_path = "@SDK@"
tau = 0.0

[[instances]]
name = "camera_controller"
plugin = "controller-camera-rcm"
robot = "camera_arm"
[instances.config]
gain = 30.0

[[instances]]
name = "camera_arm_driver"
plugin = "driver-sim"
robot = "camera_arm"

[[instances]]
name = "logger"
plugin = "sink-logger"

[[bindings]]
from = "surgeon/camera_command"
to = "camera_controller/camera_command"

[[bindings]]
from = "surgeon/camera_command"
to = "logger/in0"

[[bindings]]
from = "camera_arm_driver/joint_state"
to = "logger/in1"

[[bindings]]
from = "camera_arm_driver/joint_state"
to = "camera_controller/joint_state"

[[bindings]]
from = "camera_controller/joint_command"
to = "camera_arm_driver/joint_command"
"#;

/// A hand script: still for 10 reads, up at 0.1 m/s (1 mm per 10 ms read)
/// for 20, still at 2 cm; `fault` on read 40 (index), then the hand moves
/// on to 3 cm with the clutch still held.
fn script(fault: &str) -> String {
    script_to(fault, 0.03)
}

/// The same, the hand ending at `end` m from read 40 on.
fn script_to(fault: &str, end: f64) -> String {
    let mut s = String::from("# x y z gripper buttons [fault]\n");
    for k in 0..80 {
        let z = match k {
            0..10 => 0.0,
            10..30 => f64::from(k - 9) * 0.001,
            30..40 => 0.02,
            _ => end,
        };
        let f = if k == 40 { fault } else { "" };
        s.push_str(&format!("0 0 {z} 0 1 {f}\n"));
    }
    s
}

struct Run {
    ok: bool,
    stderr: String,
    /// camera_command rows: time, u_α, u_β, u_γ, u_z, engaged.
    u: Vec<Vec<f64>>,
    /// joint state rows.
    q: Vec<Vec<f64>>,
    /// forces: reads, fx, fy, fz, fg, enabled.
    forces: Vec<Vec<f64>>,
}

fn csv(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn run(name: &str, sdk: &str, script_text: Option<&str>, cmd: &str) -> Run {
    let bin = built_plugins_dir();
    let dir = temp_dir(name);
    let ws = write_workspace(&dir, "omega7.toml", &WORKSPACE.replace("@SDK@", sdk));
    let forces = dir.join("forces.txt");
    let mut c = Command::new(bin.join("trocar"));
    c.arg(cmd);
    if cmd == "run" {
        c.args(["-q", "--runs-dir"]).arg(dir.join("runs"));
    }
    c.arg(&ws)
        .env_remove("LD_LIBRARY_PATH")
        .env_remove("TROCAR_DHD")
        .env("TROCAR_DHD_FORCES", &forces);
    match script_text {
        Some(t) => {
            let p = dir.join("hand.txt");
            std::fs::write(&p, t).unwrap();
            c.env("TROCAR_DHD_SCRIPT", p);
        }
        None => {
            c.env("TROCAR_DHD_SCRIPT", dir.join("absent.txt"));
        }
    }
    let out = c.output().expect("run trocar");
    let run_dir: Option<PathBuf> = std::fs::read_dir(dir.join("runs"))
        .ok()
        .and_then(|mut d| d.next())
        .map(|e| e.unwrap().path());
    let read = |f: &str| {
        run_dir
            .as_ref()
            .map(|d| csv(&d.join(f)))
            .unwrap_or_default()
    };
    Run {
        ok: out.status.success(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        u: read("surgeon.camera_command.csv"),
        q: read("camera_arm_driver.joint_state.csv"),
        forces: std::fs::read_to_string(&forces)
            .unwrap_or_default()
            .lines()
            .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
            .collect(),
    }
}

fn double() -> String {
    built_plugins_dir().join("libdhd.so").display().to_string()
}

fn check_fault_run(r: &Run, what: &str) {
    assert!(r.ok, "{what}: {}", r.stderr);
    assert_eq!(r.u.len(), 80, "{what}");
    assert_eq!(r.u[0][1..5], [0.0; 4], "u = 0 at engage");
    // 2 cm up, past the 2 mm deadband, at 10 rad/m: u_α = −0.18.
    assert!((r.u[39][1] + 0.18).abs() < 1e-12, "{what}: {:?}", r.u[39]);
    assert_eq!(r.u[39][5], 1.0, "engaged before the fault");
    for row in &r.u[40..] {
        assert_eq!(row[1..5], r.u[39][1..5], "{what}: u holds after the fault");
        assert_eq!(row[5], 0.0, "{what}: disengaged");
    }
    // The viscous force while the hand moves at 0.1 m/s: −b v = −0.5 N in z.
    let moving: Vec<&Vec<f64>> = r
        .forces
        .iter()
        .filter(|f| (12.0..=30.0).contains(&f[0]))
        .collect();
    assert_eq!(moving.len(), 19, "{what}: one force per cycle");
    for f in moving {
        assert!(
            (f[3] + 0.5).abs() < 1e-9 && f[1] == 0.0 && f[2] == 0.0,
            "{what}: {f:?}"
        );
    }
    // From the fault's cycle on, and at shutdown, zero force.
    let after: Vec<&Vec<f64>> = r.forces.iter().filter(|f| f[0] >= 41.0).collect();
    assert!(
        after.len() >= 40,
        "{what}: {} forces after the fault",
        after.len()
    );
    for f in &after {
        assert_eq!(
            f[1..5],
            [0.0; 4],
            "{what}: zero force after the fault: {f:?}"
        );
    }
    assert!(
        r.stderr.contains("disengaged, zero force"),
        "{what}: {}",
        r.stderr
    );
    // The robot holds: it moves exactly as if the hand had stopped at 2 cm
    // (it finishes the motion already commanded, and nothing more).
    let still = run(
        &format!("omega-still-{what}"),
        &double(),
        Some(&script_to("", 0.02)),
        "run",
    );
    assert!(still.ok, "{}", still.stderr);
    assert_eq!(r.q.len(), still.q.len());
    for (a, b) in r.q.iter().zip(&still.q) {
        let d = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            d < 1e-12,
            "{what}: the arm differs from the held command by {d}"
        );
    }
    // And the hand moving on to 3 cm would have moved it.
    let moved = run(
        &format!("omega-moved-{what}"),
        &double(),
        Some(&script("")),
        "run",
    );
    assert!(moved.ok, "{}", moved.stderr);
    let d = moved.q.last().unwrap()[1..]
        .iter()
        .zip(&r.q.last().unwrap()[1..])
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(d > 1e-3, "{what}: without the fault the arm goes on ({d})");
}

#[test]
fn a_read_error_mid_run_zeroes_the_force_and_holds() {
    check_fault_run(
        &run("omega-err", &double(), Some(&script("err")), "run"),
        "err",
    );
}

#[test]
fn nan_mid_run_zeroes_the_force_and_holds() {
    check_fault_run(
        &run("omega-nan", &double(), Some(&script("nan")), "run"),
        "nan",
    );
}

#[test]
fn a_lost_device_zeroes_the_force_and_holds() {
    let r = run("omega-lost", &double(), Some(&script("lost")), "run");
    check_fault_run(&r, "lost");
    assert_eq!(
        r.stderr.matches("disengaged, zero force").count(),
        1,
        "one fault event, not one per cycle: {}",
        r.stderr
    );
}

#[test]
fn a_missing_sdk_is_a_clear_error_and_the_workspace_still_validates() {
    let missing = "/nonexistent/libdhd.so";
    let c = run("omega-check", missing, None, "check");
    assert!(c.ok, "check does not need the SDK: {}", c.stderr);
    let r = run("omega-missing", missing, None, "run");
    assert!(!r.ok);
    assert!(
        r.stderr.contains("Force Dimension SDK not found") && r.stderr.contains(missing),
        "{}",
        r.stderr
    );
    assert!(r.q.is_empty(), "nothing ran");
    // The SDK is there but no device answers.
    let r = run("omega-nodevice", &double(), None, "run");
    assert!(!r.ok);
    assert!(r.stderr.contains("no device"), "{}", r.stderr);
}

#[test]
fn the_shipped_workspace_runs_on_the_double_and_says_so() {
    let bin = built_plugins_dir();
    let dir = temp_dir("omega-shipped");
    let ws = trocar_integration_tests::repo_root().join("workspaces/lwa3-camera-omega7.toml");
    let out = Command::new(bin.join("trocar"))
        .args(["run", "-q", "--runs-dir"])
        .arg(&dir)
        .arg(&ws)
        .env_remove("LD_LIBRARY_PATH")
        .env_remove("TROCAR_DHD")
        .env_remove("TROCAR_DHD_SCRIPT")
        .env_remove("TROCAR_DHD_FORCES")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("no Force Dimension SDK found") && stderr.contains("test double"),
        "{stderr}"
    );
    let run = std::fs::read_dir(&dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let u = csv(&run.join("surgeon.camera_command.csv"));
    assert_eq!(u[0][1..5], [0.0; 4], "u = 0 at engage");
    // The demo moves the hand 1 cm forward over 9 s: u_z = 1 cm − 2 mm
    // deadband, approached through the filter.
    assert!(
        (u.last().unwrap()[4] - 0.008).abs() < 1e-4,
        "{:?}",
        u.last()
    );
}

//! The main workspace through the real plugins: deterministic, and the
//! same numbers as the library experiment.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::Path;

use trocar_experiments::rcm::{LWA3_START, interpolation};
use trocar_integration_tests::plugins::{built_plugins_dir, temp_dir};
use trocar_integration_tests::{repo_root, robot_file};
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare};

fn run_main(dir: &Path) -> RunReport {
    let _ = built_plugins_dir();
    let ws = Workspace::load(&repo_root().join("workspaces/lwa3-camera.toml")).unwrap();
    let prepared =
        prepare(check(ws).unwrap_or_else(|p| panic!("{p}")), dir).unwrap_or_else(|p| panic!("{p}"));
    prepared.run(
        &RunOptions {
            duration_s: None,
            realtime: false,
            run_dir: dir.to_path_buf(),
        },
        |_| {},
    )
}

fn metric(r: &RunReport, key: &str, name: &str) -> f64 {
    r.metrics[key]
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("{key}: no {name}"))
        .1
}

#[test]
fn the_plugin_path_reproduces_the_library_experiment() {
    let dir = temp_dir("main-repro");
    let report = run_main(&dir);
    assert!(report.faults.is_empty(), "{:?}", report.faults);
    let chain =
        trocar_kinematics::load_robot(&robot_file("schunk-lwa3-endoscope.toml"), None, None)
            .unwrap();
    let lib = interpolation(&chain, &LWA3_START, &[5], 100_000).unwrap();
    let lib_max = lib.rows[0].max_rcm_error_mm * 1e-3;
    let run_max = metric(
        &report,
        "trocar/lwa3-camera/tracker/metrics",
        "rcm_error_max_m",
    );
    assert!(
        (lib_max - run_max).abs() < 1e-9,
        "library {lib_max} m vs plugins {run_max} m"
    );
    // And the run finished the motion: the controller reached the last pose.
    let ctrl = "trocar/lwa3-camera/camera_controller/metrics";
    assert_eq!(metric(&report, ctrl, "path_position"), 6.0);
    assert!(metric(&report, ctrl, "error_to_commanded") < 1e-3);
}

#[test]
fn two_simulated_runs_write_identical_logs() {
    let (a, b) = (temp_dir("det-a"), temp_dir("det-b"));
    run_main(&a);
    run_main(&b);
    let mut files: Vec<_> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    files.sort();
    assert!(files.len() >= 6, "{files:?}");
    for f in files {
        let x = std::fs::read(a.join(&f)).unwrap();
        let y = std::fs::read(b.join(&f)).unwrap();
        assert!(!x.is_empty(), "{f:?} is empty");
        assert!(x == y, "{f:?} differs between two runs");
    }
}

//! The `trocar` binary: output formats and one clear error line on bad input.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

mod common;
use common::{error_line, repo, trocar};

const LWA3: &str = "workspaces/robots/schunk-lwa3.toml";
const Q0: &str = "0,0.75,0,0.75,0,1.5,0";

#[test]
fn json_output_has_the_documented_shape() {
    let out = trocar(&["kinematics", "--robot", LWA3, "--q", Q0, "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["pose"].as_array().map(Vec::len), Some(8));
    assert_eq!(v["translation"].as_array().map(Vec::len), Some(3));
    let j = v["jacobian"].as_array().expect("jacobian");
    assert_eq!(j.len(), 8);
    assert!(j.iter().all(|r| r.as_array().map(Vec::len) == Some(7)));
    assert_eq!(v["sigma"].as_array().map(Vec::len), Some(7));
    // The LWA3 at θ = 0 stands straight up: 0.3 + 0.328 + 0.2765 + 0.1793 m.
    let out = trocar(&[
        "kinematics",
        "--robot",
        LWA3,
        "--q",
        "0,0,0,0,0,0,0",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let z = v["translation"][2].as_f64().expect("number");
    assert!((z - 1.0838).abs() < 1e-12, "z = {z}");
}

#[test]
fn negative_joint_values_and_urdf_links() {
    let out = trocar(&[
        "kinematics",
        "--robot",
        "workspaces/robots/panda/panda.urdf",
        "--base",
        "panda_link0",
        "--tip",
        "panda_hand",
        "--q",
        "-0.3,0.2,0.1,-1.5,0.0,1.6,0.7",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("pose Jacobian J (8×7)"), "{stdout}");
}

#[test]
fn syntax_error_names_file_and_line() {
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/syntax-error.toml",
        "--q",
        "0",
    ]);
    assert!(e.contains("syntax-error.toml:6:"), "{e}");
}

#[test]
fn missing_field_names_file_and_line() {
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/missing-limit.toml",
        "--q",
        "0,0",
    ]);
    assert!(e.contains("missing-limit.toml:10:"), "{e}");
    assert!(e.contains("upper"), "{e}");
}

#[test]
fn unknown_joint_type_is_refused() {
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/unknown-joint-type.toml",
        "--q",
        "0,0",
    ]);
    assert!(e.contains("unknown-joint-type.toml:11:"), "{e}");
    assert!(e.contains("spherical") && e.contains("revolute"), "{e}");
}

#[test]
fn misspelt_field_and_unknown_convention_are_refused() {
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/misspelt-field.toml",
        "--q",
        "0",
    ]);
    assert!(
        e.contains("misspelt-field.toml:6:") && e.contains("alhpa"),
        "{e}"
    );
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/unknown-convention.toml",
        "--q",
        "0",
    ]);
    assert!(
        e.contains("unknown-convention.toml:2:") && e.contains("screw"),
        "{e}"
    );
}

#[test]
fn upside_down_limits_are_refused() {
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/limits-upside-down.toml",
        "--q",
        "0",
    ]);
    assert!(
        e.contains("limits-upside-down.toml:4:") && e.contains("lower"),
        "{e}"
    );
}

#[test]
fn urdf_without_path_between_links() {
    let f = "tests/fixtures/robots/two-arms.urdf";
    let e = error_line(&[
        "kinematics",
        "--robot",
        f,
        "--base",
        "left_upper",
        "--tip",
        "right_hand",
        "--q",
        "0",
    ]);
    assert!(
        e.contains("two-arms.urdf") && e.contains("no serial path"),
        "{e}"
    );
    // Without --tip, the branch must be resolved by the user.
    let e = error_line(&["kinematics", "--robot", f, "--q", "0"]);
    assert!(
        e.contains("left_hand") && e.contains("right_hand") && e.contains("--tip"),
        "{e}"
    );
    let e = error_line(&["kinematics", "--robot", f, "--tip", "nowhere", "--q", "0"]);
    assert!(e.contains("no link named `nowhere`"), "{e}");
    let e = error_line(&[
        "kinematics",
        "--robot",
        f,
        "--tip",
        "right_hand",
        "--q",
        "0,0",
    ]);
    assert!(e.contains("right_elbow") && e.contains("planar"), "{e}");
    // The good branch works.
    let out = trocar(&[
        "kinematics",
        "--robot",
        f,
        "--tip",
        "left_hand",
        "--q",
        "0.1,0.2",
        "--json",
    ]);
    assert!(out.status.success());
}

#[test]
fn malformed_urdf_and_missing_file() {
    let e = error_line(&[
        "kinematics",
        "--robot",
        "tests/fixtures/robots/not-xml.urdf",
        "--q",
        "0",
    ]);
    assert!(
        e.contains("not-xml.urdf") && e.contains("not a valid URDF"),
        "{e}"
    );
    let e = error_line(&[
        "kinematics",
        "--robot",
        "workspaces/robots/nope.toml",
        "--q",
        "0",
    ]);
    assert!(e.contains("nope.toml"), "{e}");
}

#[test]
fn wrong_q_is_refused() {
    let e = error_line(&["kinematics", "--robot", LWA3, "--q", "0,0.75,0"]);
    assert!(
        e.contains("expected 7 joint values, got 3") && e.contains("schunk-lwa3.toml"),
        "{e}"
    );
    let e = error_line(&[
        "kinematics",
        "--robot",
        LWA3,
        "--q",
        "0,0.75,NaN,0.75,0,1.5,0",
    ]);
    assert!(e.contains("lwa3_joint3") && e.contains("NaN"), "{e}");
    let e = error_line(&[
        "kinematics",
        "--robot",
        LWA3,
        "--q",
        "0,0.75,inf,0.75,0,1.5,0",
    ]);
    assert!(e.contains("inf"), "{e}");
    let e = error_line(&["kinematics", "--robot", LWA3, "--q", "0,zero,0,0,0,0,0"]);
    assert!(e.contains("value 2") && e.contains("zero"), "{e}");
    let e = error_line(&["kinematics", "--robot", LWA3, "--base", "x", "--q", Q0]);
    assert!(e.contains("URDF"), "{e}");
}

#[test]
fn experiment_controllers_json_and_plots() {
    let dir = std::env::temp_dir().join(format!("trocar-plots-{}", std::process::id()));
    let out = trocar(&[
        "experiment",
        "controllers",
        "--json",
        "--plot",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["experiment"], "controllers");
    assert_eq!(v["robot"], "schunk-lwa3");
    assert!(v["target_reachable"].is_boolean());
    let names: Vec<&str> = v["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["pinv", "damped", "filtered", "priority"]);
    for c in v["controllers"].as_array().unwrap() {
        assert!(c["converged"].is_boolean());
        assert!(c["time_s"].is_null() || c["time_s"].is_number());
        assert!(c["iterations"].is_u64());
        assert!(c["peak_joint_velocity"].is_number() && c["final_error"].is_number());
    }
    for f in ["controllers-velocities.png", "controllers-error.png"] {
        let bytes = std::fs::read(dir.join(f)).expect("the plot was written");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is a PNG");
    }
    let _ = std::fs::remove_dir_all(&dir);
    let e = error_line(&["experiment", "controllers", "--max-time", "-1"]);
    assert!(e.contains("--max-time"), "{e}");
}

/// Bad workspace files: `trocar check` and `trocar run` name the file and
/// line and exit non-zero before anything runs.
#[test]
fn bad_workspaces_are_refused_with_their_location() {
    let cases = [
        ("syntax-error", "syntax-error.toml:3:", "invalid float"),
        (
            "unknown-plugin",
            "unknown-plugin.toml:15:",
            "plugin `driver-teleport` not found",
        ),
        (
            "unbound-input",
            "unbound-input.toml:13:",
            "input driver/joint_command (JointCommand) is not bound",
        ),
        (
            "type-mismatch",
            "type-mismatch.toml:26:",
            "carries CameraCommand but ctrl/joint_state takes JointState",
        ),
        (
            "missing-robot",
            "missing-robot.toml:4:",
            "no-such-robot.toml",
        ),
        ("bound-twice", "bound-twice.toml:32:", "bound twice"),
    ];
    let runs = std::env::temp_dir().join(format!("trocar-bad-runs-{}", std::process::id()));
    for (name, at, what) in cases {
        let file = format!("tests/fixtures/workspaces/{name}.toml");
        let e = error_line(&["check", &file]);
        assert!(e.contains(at) && e.contains(what), "check {name}: {e}");
        let e = error_line(&["run", &file, "--runs-dir", runs.to_str().unwrap()]);
        assert!(e.contains(at) && e.contains(what), "run {name}: {e}");
        assert!(!runs.exists(), "{name}: nothing ran, no run directory");
    }
    let out = trocar(&["check", "tests/fixtures/workspaces/good.toml"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn main_workspace_runs_and_reports() {
    let runs = std::env::temp_dir().join(format!("trocar-main-runs-{}", std::process::id()));
    let out = trocar(&[
        "run",
        "workspaces/lwa3-camera.toml",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("rcm_error_max") && stdout.contains("0.130"),
        "{stdout}"
    );
    assert!(stdout.contains("logs: "), "{stdout}");
    let dirs: Vec<_> = std::fs::read_dir(&runs).unwrap().collect();
    assert_eq!(dirs.len(), 1);
    let _ = std::fs::remove_dir_all(&runs);
    // The plugins listing shows the shipped ones with their ports.
    let out = trocar(&["plugins"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    for p in [
        "input-script",
        "controller-camera-rcm",
        "driver-sim",
        "sink-tracker",
        "sink-logger",
    ] {
        assert!(stdout.contains(p), "{p} listed: {stdout}");
    }
}

#[test]
fn a_faulting_run_exits_non_zero() {
    let dir = std::env::temp_dir().join(format!("trocar-fault-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(repo().join("tests/fixtures/workspaces/good.toml"))
        .unwrap()
        .replace(
            "../../../workspaces/robots",
            &repo().join("workspaces/robots").display().to_string(),
        )
        .replace(
            "plugin = \"controller-camera-rcm\"",
            "plugin = \"test-panic-in-step\"\n[instances.config]\npanic_at_cycle = 5",
        );
    let ws = dir.join("ws.toml");
    std::fs::write(&ws, text).unwrap();
    let out = trocar(&[
        "run",
        ws.to_str().unwrap(),
        "--duration",
        "0.2",
        "--runs-dir",
        dir.join("runs").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("ctrl faulted at t = 0.040 s") && stderr.contains("deliberate panic"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_json_has_every_figure() {
    let out = trocar(&["bench", "--json", "--quick"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let names: Vec<&str> = v["figures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    for want in [
        "dual quaternion product",
        "FKM + pose Jacobian, 7-DOF DH (LWA3)",
        "FKM + pose Jacobian, 7-DOF URDF (Panda)",
        "RCM step with interpolation (N = 5)",
        "plugin step through the C ABI (no-op step)",
        "in-process bus hop (publish → deliver)",
        "endoscope frame 640×480, render on 1 thread(s)",
        "endoscope frame 640×480, JPEG encoding (q 85)",
    ] {
        assert!(names.contains(&want), "{want} missing: {names:?}");
    }
    let loops = v["loops"].as_array().expect("loops");
    assert_eq!(loops.len(), 4, "{loops:?}");
    for l in &loops[..2] {
        assert_eq!(l["rate_hz"].as_f64(), Some(4000.0), "{l}");
        assert_eq!(l["cycles"].as_u64(), Some(1000), "0.25 s at 4 kHz: {l}");
        assert!(l["period_mean_us"].as_f64().unwrap() > 0.0, "{l}");
    }
    // The 100 Hz workspace without and with the camera and the live
    // server: 1 s each.
    for l in &loops[2..] {
        assert_eq!(l["rate_hz"].as_f64(), Some(100.0), "{l}");
        assert_eq!(l["cycles"].as_u64(), Some(100), "1 s at 100 Hz: {l}");
    }
    assert!(loops[3]["name"].as_str().unwrap().contains("endoscope"));
    assert!(loops[1]["name"].as_str().unwrap().contains("Omega 7"));
    for f in v["figures"].as_array().unwrap() {
        let (m, p) = (
            f["median_ns"].as_f64().unwrap(),
            f["p99_ns"].as_f64().unwrap(),
        );
        assert!(m > 0.0 && p >= m, "{f}");
    }
    assert!(v["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(v["main_workspace_cycles_per_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn rcm_qp_experiment_json() {
    let out = trocar(&["experiment", "rcm-qp", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["experiment"], "rcm-qp");
    let radius = v["qp_rcm_radius_mm"].as_f64().unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    for r in rows {
        for k in [
            "max_rcm_error_mm",
            "rms_rcm_error_mm",
            "tip_error",
            "time_per_step_us",
        ] {
            assert!(r[k].is_number(), "{k}");
        }
        if r["controller"] == "qp" {
            assert!(
                r["max_rcm_error_mm"].as_f64().unwrap() <= radius + 1e-9,
                "{r}"
            );
            assert!(r["fault"].is_null(), "{r}");
        }
    }
}

#[test]
fn the_help_the_readme_and_docs_cli_name_the_same_commands() {
    let out = trocar(&["--help"]);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout).to_string();
    // The commands `trocar --help` lists, between "Commands:" and the
    // next blank line.
    let commands: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 15, "{help}");
    assert!(
        !help.contains("later"),
        "the help promises what exists: {help}"
    );
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let cli = std::fs::read_to_string(repo().join("docs/cli.md")).unwrap();
    for c in &commands {
        assert!(mentions(&readme, c), "README.md does not show `trocar {c}`");
        assert!(mentions(&cli, c), "docs/cli.md does not show `trocar {c}`");
    }
    // And the other way round: every command the README's list shows exists.
    let list: String = readme
        .split("## Commands")
        .nth(1)
        .and_then(|s| s.split("```").nth(1))
        .unwrap()
        .to_string();
    for line in list.lines() {
        if let Some(c) = line.trim_start().strip_prefix("trocar ") {
            let c = c.split_whitespace().next().unwrap();
            assert!(
                commands.contains(&c),
                "README lists `trocar {c}`, which is not a command"
            );
        }
    }
}

/// Whether `text` shows `trocar COMMAND` as a whole word (`trocar plugin`
/// is not shown by `trocar plugins`).
fn mentions(text: &str, command: &str) -> bool {
    let used = format!("trocar {command}");
    text.match_indices(&used).any(|(at, _)| {
        text[at + used.len()..]
            .chars()
            .next()
            .is_none_or(|c| !c.is_alphanumeric() && c != '-')
    })
}

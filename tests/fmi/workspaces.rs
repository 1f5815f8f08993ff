//! Workspaces with FMUs in them: an FMU driver, a failing one, a generic
//! FMU instance fed from message fields, `trocar fmu info`, and export's
//! refusals.

use super::*;

fn workspace_with(dir: &Path, name: &str, fmu_path: &Path, extra: &str) -> PathBuf {
    let src = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera-fmu.toml"))
        .expect("workspace");
    let robots = repo_root().join("workspaces/robots");
    let text = src
        .replace(
            "\"../target/fmus/fmi2/joint_servo.fmu\"",
            &format!("{:?}", fmu_path.display().to_string()),
        )
        .replace("\"robots/", &format!("\"{}/", robots.display()))
        .replace(
            "parameters = { omega = 100.0, zeta = 1.0 }",
            &format!("parameters = {{ omega = 100.0, zeta = 1.0{extra} }}"),
        );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("write workspace");
    p
}

/// The tracker's summary value `name` from `trocar run`'s output.
fn figure(out: &str, name: &str) -> f64 {
    out.lines()
        .find_map(|l| {
            let mut it = l.split_whitespace();
            (it.next() == Some(name))
                .then(|| it.next().and_then(|v| v.parse().ok()))
                .flatten()
        })
        .unwrap_or_else(|| panic!("no {name} in:\n{out}"))
}

#[test]
fn a_workspace_with_an_fmu_driver_runs_and_reports_its_rcm_error() {
    let dir = temp_dir("fmi-workspace");
    let _ = fmus();
    // The shipped workspace as is.
    let ws = repo_root().join("workspaces/lwa3-camera-fmu.toml");
    let o = run(Command::new(trocar()).arg("check").arg(&ws));
    assert!(
        o.status.success() && text(&o).contains("instantiated and initialised, bindings match"),
        "{}",
        text(&o)
    );
    let mut results = Vec::new();
    for version in [2u8, 3] {
        let w = workspace_with(
            &dir,
            &format!("fmi{version}"),
            &fmu(version, "joint_servo"),
            "",
        );
        let runs = dir.join(format!("runs{version}"));
        let o = trocar_run(&w, &runs);
        let out = text(&o);
        assert!(o.status.success(), "{out}");
        let rcm = figure(&out, "rcm_error_max");
        let tip = figure(&out, "tip_error_max");
        let samples = figure(&out, "samples");
        println!(
            "fmu_driver_run fmi{version} rcm_error_max={rcm} mm tip_error_max={tip} mm samples={samples}"
        );
        assert_eq!(samples, 3000.0, "30 s at 100 Hz");
        assert!(
            rcm < 0.05,
            "RCM error {rcm} mm through the FMU's servo dynamics"
        );
        assert!(out.contains("ENGAGED at the end"), "{out}");
        results.push((rcm, tip));
    }
    // The same C model in both FMI versions: the same run.
    assert_eq!(results[0], results[1], "FMI 2.0 and 3.0 runs agree");
}

#[test]
fn a_failing_fmu_faults_its_driver_and_a_bad_one_stops_check() {
    let dir = temp_dir("fmi-fault");
    // Mid-run failure: the driver instance faults, the supervisor faults
    // the robot (its driver is silent), the run goes on without it.
    let w = workspace_with(&dir, "fails", &fmu(2, "joint_servo"), ", fail_at = 2.0");
    let runs = dir.join("runs");
    let o = trocar_run(&w, &runs);
    let out = text(&o);
    assert!(
        out.contains("simulated servo failure"),
        "the FMU's message is reported:\n{out}"
    );
    assert!(out.contains("FAULT"), "the robot is faulted:\n{out}");
    let samples = figure(&out, "samples");
    println!("fmu_fault samples_before_fault={samples} (fail_at = 2.0 s at 100 Hz)");
    assert!((190.0..=201.0).contains(&samples), "{samples}");

    // A wrong guid and a name the FMU lacks: `trocar check` says so with
    // the instance's line, and `trocar run` starts nothing.
    let servo = fmu(2, "joint_servo");
    let wrong_guid = fmus().join("bad/joint-servo-wrong-guid.fmu");
    /// (case, FMU, extra parameters, an edit of the workspace text, what
    /// the error says)
    type Case<'a> = (&'a str, &'a Path, &'a str, (&'a str, &'a str), &'a str);
    let cases: [Case<'_>; 4] = [
        ("guid", &wrong_guid, "", ("", ""), "wrong guid"),
        (
            "name",
            &servo,
            ", omegaa = 3.0",
            ("", ""),
            "no variable \"omegaa\"",
        ),
        (
            "step",
            &servo,
            "",
            ("step = 0.001", "step = 0.003"),
            "whole number of FMU steps",
        ),
        (
            "start",
            &servo,
            "",
            ("initial = [\"q0_1\"", "# initial = [\"q0_1\""),
            "not at the robot's initial_joints",
        ),
    ];
    for (name, fmu_file, extra, (from, to), says) in cases {
        let ws = workspace_with(&dir, name, fmu_file, extra);
        if !from.is_empty() {
            let t = std::fs::read_to_string(&ws).expect("ws");
            assert!(t.contains(from), "{name}: the edit applies");
            std::fs::write(&ws, t.replace(from, to)).expect("ws");
        }
        let o = run(Command::new(trocar()).arg("check").arg(&ws));
        assert!(!o.status.success(), "{name}: check fails");
        let t = text(&o);
        assert!(
            t.contains(says) && t.contains(&format!("{}:", ws.display())),
            "{name}: {t}"
        );
        let runs = dir.join(format!("runs-{name}"));
        let o = trocar_run(&ws, &runs);
        assert!(
            !o.status.success() && text(&o).contains(says),
            "{name}: {}",
            text(&o)
        );
        let logged = std::fs::read_dir(&runs).map(|d| d.count()).unwrap_or(0);
        assert_eq!(logged, 0, "{name}: no run started");
        println!("fmu_check {name}: {}", t.lines().next().unwrap_or(""));
    }
}

/// The main workspace with a generic `fmu` instance: the lag FMU fed the
/// surgeon's insertion command `u_z`, its state logged.
fn lag_workspace(dir: &Path, name: &str, field: &str) -> PathBuf {
    let src = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera.toml"))
        .expect("workspace");
    let robots = repo_root().join("workspaces/robots");
    let text = format!(
        r#"{}
[[instances]]
name = "lag_model"
plugin = "fmu"
[instances.config]
fmu = {:?}
step = 0.1
inputs = [{{ port = "in0", field = "{field}", variable = "u" }}]
parameters = {{ T = 50.0, x0 = 0.0 }}

[[bindings]]
from = "surgeon/camera_command"
to = "lag_model/in0"

[[bindings]]
from = "lag_model/metrics"
to = "logger/in7"
"#,
        src.replace("\"robots/", &format!("\"{}/", robots.display())),
        fmu(2, "lag").display().to_string()
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("write workspace");
    p
}

#[test]
fn a_generic_fmu_instance_is_fed_from_message_fields() {
    let dir = temp_dir("fmi-generic");
    let ws = lag_workspace(&dir, "lag", "u_z");
    let o = run(Command::new(trocar()).arg("check").arg(&ws));
    assert!(o.status.success(), "{}", text(&o));
    let runs = dir.join("runs");
    let o = trocar_run(&ws, &runs);
    assert!(o.status.success(), "{}", text(&o));
    let run_dir = std::fs::read_dir(&runs)
        .expect("runs")
        .next()
        .expect("a run")
        .expect("entry")
        .path();
    let (header, rows) = read_csv(&run_dir.join("lag_model.metrics.csv"));
    assert!(header.contains('x'), "{header}");
    // u_z = 0.05 from the first cycle: x = 0.05 (1 - e^{-(t - d)/T})
    // exactly, ten 0.1 s steps per cycle. A row stamped t holds the state at
    // the end of that cycle, so d = -1 s: the input applies from FMU time 0.
    let t_x: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r[0].parse().expect("t"), r[1].parse().expect("x")))
        .collect();
    let first = t_x.iter().find(|(_, x)| *x > 0.0).expect("the lag moves").0;
    let d = first - 1.0;
    let mut max = 0.0f64;
    for (t, x) in &t_x {
        let expected = if *t < first {
            0.0
        } else {
            0.05 * (1.0 - (-(t - d) / 50.0).exp())
        };
        max = max.max((x - expected).abs());
    }
    println!(
        "generic_fmu_lag rows={} offset_s={d} x_final={:.12} max_error_vs_analytic={max:e}",
        t_x.len(),
        t_x.last().expect("rows").1
    );
    assert!(t_x.len() >= 99, "{}", t_x.len());
    assert_eq!(d, -1.0, "the command of cycle 0 reaches the FMU in cycle 0");
    assert!(max < 1e-12, "{max}");

    // A field the message does not have faults the instance, and says so.
    let bad = lag_workspace(&dir, "bad-field", "u_q");
    let o = trocar_run(&bad, &dir.join("runs-bad"));
    assert!(
        text(&o).contains("a CameraCommand message has no field \"u_q\""),
        "{}",
        text(&o)
    );
    // A variable the FMU does not have is caught by check.
    let t = std::fs::read_to_string(&bad)
        .expect("ws")
        .replace("variable = \"u\"", "variable = \"uu\"");
    std::fs::write(&bad, t).expect("ws");
    let o = run(Command::new(trocar()).arg("check").arg(&bad));
    assert!(
        !o.status.success() && text(&o).contains("no variable \"uu\""),
        "{}",
        text(&o)
    );
}

#[test]
fn fmu_info_lists_interfaces_platforms_and_every_variable() {
    for version in [2u8, 3] {
        let o = run(Command::new(trocar())
            .args(["fmu", "info"])
            .arg(fmu(version, "feedthrough")));
        let t = text(&o);
        assert!(o.status.success(), "{t}");
        assert!(
            t.contains(&format!("FMI {version}.0 FMU \"feedthrough\"")),
            "{t}"
        );
        assert!(
            t.contains("co-simulation (feedthrough, variable step)"),
            "{t}"
        );
        assert!(
            t.contains(&format!("loads here (the binary reports FMI {version}.0)")),
            "{t}"
        );
        assert!(
            t.contains("default experiment  start 0, stop 1, step 0.1"),
            "{t}"
        );
        let (int, real) = if version == 2 {
            ("Integer", "Real")
        } else {
            ("Int32", "Float64")
        };
        for (name, ty) in [
            ("int_param", int),
            ("real_out", real),
            ("bool_in", "Boolean"),
            ("string_param", "String"),
        ] {
            let line = t
                .lines()
                .find(|l| l.trim_start().starts_with(name))
                .unwrap_or_else(|| panic!("{name} listed:\n{t}"));
            assert!(line.contains(ty), "{line}");
        }
        // FMI 3.0 lists its independent variable too.
        let expected = if version == 2 { 12 } else { 13 };
        assert!(t.contains(&format!("{expected} variables:")), "{t}");
    }
    let o = run(Command::new(trocar())
        .args(["fmu", "info"])
        .arg(fmus().join("bad/windows-only.fmu")));
    let t = text(&o);
    assert!(
        o.status.success() && t.contains("win64") && t.contains("does not load here"),
        "{t}"
    );
}

#[test]
fn export_refuses_bad_requests_and_takes_urdf_robots() {
    let dir = temp_dir("fmi-export-bad");
    let out = dir.join("x.fmu");
    let export = |args: &[&str], robot: &str| {
        run(Command::new(trocar())
            .args(["fmu", "export", "--robot"])
            .arg(robot_file(robot))
            .args(args)
            .arg("-o")
            .arg(&out))
    };
    for (args, says) in [
        (
            vec!["--controller", "tool-rcm"],
            "the controller that can be exported is camera-rcm",
        ),
        (
            vec!["--controller", "camera-rcm", "--initial-joints", "1,2"],
            "2 values for the 7-joint robot",
        ),
        (
            vec![
                "--controller",
                "camera-rcm",
                "--initial-joints",
                "0,0.75,0,0.75,0,1.5,9",
            ],
            "outside its limits",
        ),
        (
            vec!["--controller", "camera-rcm", "--fmi-version", "4"],
            "fmi-version",
        ),
    ] {
        let o = export(&args, "schunk-lwa3-endoscope.toml");
        assert!(
            !o.status.success() && text(&o).contains(says),
            "{args:?}: {}",
            text(&o)
        );
        assert!(!out.exists(), "{args:?}: nothing written");
    }
    // A URDF robot: the FMU carries the URDF and runs.
    let o = export(
        &[
            "--controller",
            "camera-rcm",
            "--initial-joints",
            "0,-0.3,0,-2.0,0,1.8,0.8",
        ],
        "franka-panda-urdf.toml",
    );
    assert!(o.status.success(), "{}", text(&o));
    let v = run(Command::new(python())
        .args(["-m", "fmpy.cli", "validate"])
        .arg(&out));
    assert!(text(&v).contains("No problems found"), "{}", text(&v));
    let csv = dir.join("panda.csv");
    let o = simulate(&out, &["--stop", "3", "--set", "u_beta=0.1"], &csv);
    assert!(o.status.success(), "{}", text(&o));
    let (_, rows) = read_csv(&csv);
    let q1: f64 = rows[3][1].parse().expect("q_cmd_1");
    assert!(
        q1.abs() > 1e-6,
        "the Panda moves for u_beta: q_cmd_1 = {q1}"
    );
}

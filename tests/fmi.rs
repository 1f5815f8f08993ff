//! The FMI bridge, checked against FMPy (PyPI `fmpy`): the test FMUs of
//! `tests/fmus/` (C, compiled here at test time, FMI 2.0 and 3.0) simulated
//! by `trocar fmu simulate` and by FMPy on the same options give the same
//! CSV; `fmpy validate` accepts them and the exported controller; the
//! exported controller in FMPy's hands follows the native controller's
//! joint trajectory; a workspace whose driver is an FMU runs; broken FMUs
//! are refused with a clear error and nothing stepped.

#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "test helpers outside #[test] fns; small step counts as f64"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController};
use trocar_integration_tests::plugins::{built_plugins_dir, temp_dir};
use trocar_integration_tests::{python, repo_root, robot_file};

fn trocar() -> PathBuf {
    let p = built_plugins_dir().join("trocar");
    assert!(
        p.is_file(),
        "build the CLI first: cargo build --release --workspace"
    );
    p
}

/// The test FMUs, built once per test binary into `target/fmus` (where
/// `workspaces/lwa3-camera-fmu.toml` looks for its FMU).
fn fmus() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = repo_root().join("target/fmus");
        let out = Command::new(python())
            .arg(repo_root().join("tests/fmus/build.py"))
            .arg(&dir)
            .output()
            .expect("python3 runs");
        assert!(
            out.status.success(),
            "building the test FMUs failed (needs python3 and cc):\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        dir
    })
}

fn fmu(version: u8, name: &str) -> PathBuf {
    fmus().join(format!("fmi{version}/{name}.fmu"))
}

fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("the command runs")
}

/// `trocar run WS --quiet --runs-dir RUNS`.
fn trocar_run(ws: &Path, runs: &Path) -> Output {
    run(Command::new(trocar())
        .arg("run")
        .arg(ws)
        .arg("--quiet")
        .arg("--runs-dir")
        .arg(runs))
}

/// `trocar fmu simulate FMU ARGS… -o OUT`.
fn simulate(fmu: &Path, args: &[&str], out: &Path) -> Output {
    run(Command::new(trocar())
        .args(["fmu", "simulate"])
        .arg(fmu)
        .args(args)
        .arg("-o")
        .arg(out))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A CSV as header + rows of cells.
fn read_csv(p: &Path) -> (String, Vec<Vec<String>>) {
    let t = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut lines = t.lines();
    let header = lines.next().unwrap_or_default().to_string();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// Same header, same rows; numbers within `tol`, other cells equal.
/// Returns the largest difference.
fn compare(a: &Path, b: &Path, tol: f64) -> f64 {
    let (ha, ra) = read_csv(a);
    let (hb, rb) = read_csv(b);
    assert_eq!(ha, hb, "headers of {} and {}", a.display(), b.display());
    assert_eq!(
        ra.len(),
        rb.len(),
        "rows of {} and {}",
        a.display(),
        b.display()
    );
    let mut max = 0.0f64;
    for (i, (x, y)) in ra.iter().zip(&rb).enumerate() {
        assert_eq!(x.len(), y.len(), "row {i}");
        for (p, q) in x.iter().zip(y) {
            match (p.parse::<f64>(), q.parse::<f64>()) {
                (Ok(p), Ok(q)) => {
                    let d = (p - q).abs();
                    assert!(d <= tol, "row {i}: {p} vs {q} (difference {d:e} > {tol:e})");
                    max = max.max(d);
                }
                _ => assert_eq!(p, q, "row {i}"),
            }
        }
    }
    max
}

/// `trocar fmu simulate` and FMPy on the same FMU and options.
fn both(fmu: &Path, args: &[&str], dir: &Path, tag: &str) -> (Output, Output, PathBuf, PathBuf) {
    let ours = dir.join(format!("{tag}-trocar.csv"));
    let theirs = dir.join(format!("{tag}-fmpy.csv"));
    let o = simulate(fmu, args, &ours);
    let f = run(Command::new(python())
        .arg(repo_root().join("tests/python/fmpy_run.py"))
        .arg(fmu)
        .arg(&theirs)
        .args(args));
    (o, f, ours, theirs)
}

#[test]
fn trocar_and_fmpy_simulate_every_test_fmu_alike() {
    let dir = temp_dir("fmi-crosscheck");
    let input = dir.join("inputs.csv");
    // A ramp with an event at 0.5 (a repeated time) and discrete steps.
    std::fs::write(
        &input,
        "\"time\",\"u\",\"real_in\",\"int_in\",\"bool_in\"\n0.0,1.0,0.0,0,0\n0.25,0.2,1.0,2,1\n0.5,2.0,2.0,2,1\n0.5,-1.0,-1.0,5,0\n1.0,3.0,3.0,-3,1\n2.0,0.0,0.5,4,1\n",
    )
    .expect("write inputs");
    let inp = input.display().to_string();
    // Joint commands for the servo: a step on joint 1, a ramp on joint 2.
    let servo_input = dir.join("servo-inputs.csv");
    std::fs::write(
        &servo_input,
        "time,q_cmd_1,q_cmd_2\n0.0,0.0,0.75\n0.05,0.3,0.75\n0.2,0.3,0.9\n",
    )
    .expect("write servo inputs");
    let servo_inp = servo_input.display().to_string();
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("lag", vec![]),
        (
            "lag",
            vec![
                "--set", "T=0.25", "--set", "x0=0.5", "--input", &inp, "--step", "0.02", "--stop",
                "1.5",
            ],
        ),
        ("lag", vec!["--step", "0.03", "--stop", "1.0"]), // last step cut to the stop time
        ("vanderpol", vec![]),
        (
            "vanderpol",
            vec!["--set", "mu=2.5", "--stop", "20", "--step", "0.02"],
        ),
        ("stopper", vec![]),
        (
            "feedthrough",
            vec![
                "--input",
                &inp,
                "--step",
                "0.1",
                "--set",
                "real_param=2",
                "--set",
                "int_param=1",
                "--set",
                "bool_param=false",
            ],
        ),
        ("resource", vec![]),
        (
            "joint_servo",
            vec![
                "--stop",
                "0.2",
                "--set",
                "q0_2=0.75",
                "--set",
                "omega=60",
                "--input",
                &servo_inp,
            ],
        ),
    ];
    for version in [2u8, 3] {
        for (k, (model, args)) in cases.iter().enumerate() {
            let tag = format!("fmi{version}-{model}-{k}");
            let (o, f, ours, theirs) = both(&fmu(version, model), args, &dir, &tag);
            assert!(o.status.success(), "{tag}: trocar failed: {}", text(&o));
            assert!(f.status.success(), "{tag}: fmpy failed: {}", text(&f));
            let d = compare(&ours, &theirs, 1e-12);
            let rows = read_csv(&ours).1.len();
            println!("fmpy_crosscheck {tag} rows={rows} max_diff={d:e}");
            if *model == "stopper" {
                assert!(text(&o).contains("ended its run"), "{}", text(&o));
                let last: f64 = read_csv(&ours).1.last().expect("rows")[0]
                    .parse()
                    .expect("time");
                // FMI 2.0: Discard + fmi2LastSuccessfulTime = t_end = 0.45;
                // FMI 3.0: the step completes, then the run ends (0.5).
                assert_eq!(last, if version == 2 { 0.45 } else { 0.5 }, "{tag}");
            }
        }
        // An FMU that fails mid-run: both stop at the same step with the
        // same rows; trocar says what the FMU said.
        let tag = format!("fmi{version}-failer");
        let (o, f, ours, theirs) = both(&fmu(version, "failer"), &[], &dir, &tag);
        assert!(
            !o.status.success() && !f.status.success(),
            "{tag}: both fail"
        );
        assert!(
            text(&o).contains("returned Error") && text(&o).contains("simulated failure"),
            "{}",
            text(&o)
        );
        let d = compare(&ours, &theirs, 1e-12);
        println!(
            "fmpy_crosscheck {tag} rows={} (until the Error) max_diff={d:e}",
            read_csv(&ours).1.len()
        );
    }
}

#[test]
fn the_lag_follows_its_analytic_solution() {
    let dir = temp_dir("fmi-lag");
    for version in [2u8, 3] {
        let out = dir.join(format!("lag{version}.csv"));
        let png = dir.join(format!("lag{version}.png"));
        let png_arg = png.display().to_string();
        let o = simulate(
            &fmu(version, "lag"),
            &["--set", "T=0.5", "--set", "x0=0.0", "--plot", &png_arg],
            &out,
        );
        assert!(o.status.success(), "{}", text(&o));
        let head = std::fs::read(&png).expect("the plot is written");
        assert!(
            head.starts_with(b"\x89PNG") && head.len() > 10_000,
            "a real PNG"
        );
        let (_, rows) = read_csv(&out);
        assert_eq!(rows.len(), 201, "t = 0, 0.01, …, 2");
        let mut max = 0.0f64;
        for (n, r) in rows.iter().enumerate() {
            let t: f64 = r[0].parse().expect("time");
            // t_n = t_0 + n h, computed, not accumulated.
            assert_eq!(t, n as f64 * 0.01, "row {n}");
            let x: f64 = r[1].parse().expect("x");
            max = max.max((x - (1.0 - (-t / 0.5).exp())).abs());
        }
        println!("lag_fmi{version} max_error_vs_analytic={max:e}");
        assert!(max < 1e-12, "{max}");
    }
}

#[test]
fn fmpy_validates_the_test_fmus_and_the_export() {
    let dir = temp_dir("fmi-validate");
    let exported = [export_camera(&dir, 2), export_camera(&dir, 3)];
    let mut files: Vec<PathBuf> = [
        "lag",
        "vanderpol",
        "stopper",
        "failer",
        "feedthrough",
        "resource",
        "joint_servo",
    ]
    .iter()
    .flat_map(|m| [fmu(2, m), fmu(3, m)])
    .collect();
    files.extend(exported);
    for f in &files {
        let o = run(Command::new(python())
            .args(["-m", "fmpy.cli", "validate"])
            .arg(f));
        assert!(
            o.status.success() && text(&o).contains("No problems found"),
            "fmpy validate {}: {}",
            f.display(),
            text(&o)
        );
    }
    println!("fmpy_validate fmus={} problems=0", files.len());
}

#[test]
fn strings_and_every_type_round_trip_through_the_importer() {
    use trocar_fmi::{Fmu, Value};
    for version in [2u8, 3] {
        let f = Fmu::open_and_load(&fmu(version, "feedthrough")).expect("opens");
        let md = f.model.clone();
        let var = |n: &str| md.require(n).expect("variable").clone();
        let mut inst = f.instantiate("ft").expect("instantiates");
        inst.set(&var("string_param"), &Value::String("p".into()))
            .expect("set before init");
        inst.enter_initialization(None, 0.0, Some(1.0))
            .expect("init");
        inst.exit_initialization().expect("exit init");
        inst.set(&var("string_in"), &Value::String("héllo".into()))
            .expect("string");
        inst.set(&var("int_in"), &Value::Integer(-41)).expect("int");
        inst.set(&var("bool_in"), &Value::Boolean(true))
            .expect("bool");
        inst.set(&var("real_in"), &Value::Real(0.25)).expect("real");
        inst.do_step(0.0, 0.1).expect("step");
        assert_eq!(
            inst.get(&var("string_out")).expect("get"),
            Value::String("héllo/p".into())
        );
        assert_eq!(inst.get(&var("int_out")).expect("get"), Value::Integer(-34));
        assert_eq!(
            inst.get(&var("bool_out")).expect("get"),
            Value::Boolean(false),
            "true xor true"
        );
        assert_eq!(inst.get(&var("real_out")).expect("get"), Value::Real(0.375));
        // A value of the wrong type is refused before any call.
        assert!(inst.set(&var("int_in"), &Value::Real(1.0)).is_err());
        inst.terminate().expect("terminate");
    }
}

#[test]
fn broken_fmus_are_refused_with_a_clear_error() {
    let dir = temp_dir("fmi-bad");
    let bad = fmus().join("bad");
    for (file, says) in [
        ("not-a-zip.fmu", "not an FMU: an FMU is a zip archive"),
        ("no-description.fmu", "no modelDescription.xml"),
        (
            "windows-only.fmu",
            "no binary for this platform: expected binaries/linux64/lag.so (the FMU has binaries for: win64)",
        ),
        ("wrong-platform.fmu", "it is a Windows DLL"),
        ("missing-symbols.fmu", "does not export fmi2Instantiate"),
        (
            "wrong-guid.fmu",
            "refused to instantiate; the FMU said: wrong guid {someone-else}",
        ),
        ("no-resources.fmu", "cannot open"),
    ] {
        let out = dir.join(format!("{file}.csv"));
        let o = simulate(&bad.join(file), &[], &out);
        assert!(!o.status.success(), "{file}: refused");
        assert!(
            text(&o).contains(says),
            "{file}: expected {says:?} in:\n{}",
            text(&o)
        );
        assert!(!out.exists(), "{file}: no CSV written");
        println!(
            "bad_fmu {file}: {}",
            text(&o)
                .lines()
                .find(|l| l.starts_with("error"))
                .unwrap_or("")
        );
    }
    // Options that name things the FMU does not have change nothing.
    let out = dir.join("unknown.csv");
    let o = simulate(&fmu(2, "lag"), &["--set", "Tau=1"], &out);
    assert!(
        !o.status.success() && text(&o).contains("no variable \"Tau\"") && text(&o).contains('T'),
        "{}",
        text(&o)
    );
    assert!(!out.exists());
    let o = simulate(&fmu(2, "lag"), &["--set", "x=3"], &out);
    assert!(
        !o.status.success() && text(&o).contains("cannot be set (it is continuous output"),
        "{}",
        text(&o)
    );
    assert!(!out.exists());
    let o = simulate(&fmu(2, "lag"), &["--set", "T=fast"], &out);
    assert!(
        !o.status.success() && text(&o).contains("not a real number"),
        "{}",
        text(&o)
    );
}

/// `trocar fmu export` of the camera controller for the LWA3 at the §3.3
/// start, period 1 s, K = 0.3 /s, N = 5 (the thesis' setup).
fn export_camera(dir: &Path, version: u8) -> PathBuf {
    let out = dir.join(format!("camera-rcm-fmi{version}.fmu"));
    let o = run(Command::new(trocar())
        .args(["fmu", "export", "--controller", "camera-rcm", "--robot"])
        .arg(robot_file("schunk-lwa3-endoscope.toml"))
        .args([
            "--initial-joints",
            "0,0.75,0,0.75,0,1.5,0",
            "--period",
            "1",
            "--gain",
            "0.3",
            "--fmi-version",
            &version.to_string(),
            "-o",
        ])
        .arg(&out));
    assert!(o.status.success(), "export: {}", text(&o));
    out
}

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];
const U: [f64; 4] = [0.0872, 0.61, 0.0, 0.05];

/// The native run: `core/control`'s controller, the arm following its
/// position commands exactly.
fn native(steps: usize) -> Vec<Vec<f64>> {
    let chain =
        trocar_kinematics::load_robot(&robot_file("schunk-lwa3-endoscope.toml"), None, None)
            .expect("robot");
    let config = RcmConfig {
        gain: 0.3,
        period: 1.0,
        interpolation_points: 5,
        interpolation_threshold: 0.01,
        step_tolerance: 0.001,
        singularity_threshold: 0.001,
        ..RcmConfig::default()
    };
    let mut c = RcmController::new(chain, &Q0, config).expect("controller");
    let u = CameraCommand {
        u_alpha: U[0],
        u_beta: U[1],
        u_gamma: U[2],
        u_z: U[3],
    };
    let mut q = Q0.to_vec();
    let mut next = vec![0.0; 7];
    let mut out = Vec::new();
    for _ in 0..steps {
        c.step(&q, &u, &mut next).expect("step");
        q.clone_from(&next);
        out.push(q.clone());
    }
    out
}

#[test]
fn the_exported_controller_follows_the_native_trajectory_in_fmpy() {
    let dir = temp_dir("fmi-export");
    for version in [2u8, 3] {
        exported_follows_native(&export_camera(&dir, version), &dir, version);
    }
}

fn exported_follows_native(f: &Path, dir: &Path, version: u8) {
    let steps = 100;
    let csv = dir.join(format!("closed-loop-{version}.csv"));
    let o = run(Command::new(python())
        .arg(repo_root().join("tests/python/fmpy_closed_loop.py"))
        .arg(f)
        .arg(steps.to_string())
        .args(U.map(|u| u.to_string()))
        .arg(&csv));
    assert!(o.status.success(), "fmpy closed loop: {}", text(&o));
    let (_, rows) = read_csv(&csv);
    assert_eq!(rows.len(), steps);
    let reference = native(steps);
    let mut max = 0.0f64;
    let mut max_rcm = 0.0f64;
    for (r, q) in rows.iter().zip(&reference) {
        for (cell, qn) in r[1..8].iter().zip(q) {
            max = max.max((cell.parse::<f64>().expect("number") - qn).abs());
        }
        max_rcm = max_rcm.max(r[8].parse().expect("rcm"));
    }
    let moved = reference
        .last()
        .expect("steps")
        .iter()
        .zip(Q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "exported_fmu_vs_native fmi{version} steps={steps} max_joint_diff={max:e} rad rcm_error_max={:.6} mm joints_moved_max={moved:.4} rad",
        max_rcm * 1e3
    );
    assert!(moved > 0.1, "the §3.3 step moves the arm");
    assert!(max <= 1e-9, "{max}");

    // trocar's own importer runs the exported FMU the same way.
    use trocar_fmi::{Fmu, Value};
    let fm = Fmu::open_and_load(f).expect("opens");
    let md = fm.model.clone();
    let v = |n: &str| md.require(n).expect("variable").clone();
    let mut inst = fm.instantiate("camera").expect("instantiates");
    inst.enter_initialization(None, 0.0, None).expect("init");
    inst.exit_initialization().expect("exit");
    for (k, name) in ["u_alpha", "u_beta", "u_gamma", "u_z"].iter().enumerate() {
        inst.set(&v(name), &Value::Real(U[k])).expect("set");
    }
    let mut q = Q0.to_vec();
    let mut max2 = 0.0f64;
    for (k, reference) in reference.iter().enumerate() {
        for (i, qi) in q.iter().enumerate() {
            inst.set(&v(&format!("q_{}", i + 1)), &Value::Real(*qi))
                .expect("set q");
        }
        inst.do_step(k as f64, 1.0).expect("step");
        for (i, qi) in q.iter_mut().enumerate() {
            *qi = inst.get_real(&v(&format!("q_cmd_{}", i + 1))).expect("get");
        }
        max2 = q
            .iter()
            .zip(reference)
            .map(|(a, b)| (a - b).abs())
            .fold(max2, f64::max);
    }
    println!("exported_fmu_in_trocar_vs_native fmi{version} max_joint_diff={max2:e}");
    assert!(max2 <= 1e-9, "{max2}");
    // A NaN joint is refused (Discard) by the FMU and changes nothing.
    let mut other = fm.instantiate("nan").expect("instantiates");
    other.enter_initialization(None, 0.0, None).expect("init");
    other.exit_initialization().expect("exit");
    let e = other
        .set(&v("q_1"), &Value::Real(f64::NAN))
        .expect_err("NaN refused");
    assert!(
        e.to_string().contains("Discard") && e.to_string().contains("not finite"),
        "{e}"
    );
    drop(other);
    // A step that is not the controller's period is an Error, said clearly.
    let e = inst.do_step(100.0, 0.5).expect_err("wrong step refused");
    assert!(e.to_string().contains("period"), "{e}");
}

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

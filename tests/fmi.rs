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
        // The model-exchange models through their co-simulation interface
        // (the FMU's own Euler with events).
        ("bouncing_ball", vec![]),
        ("timer", vec![]),
        ("quantizer", vec!["--input", &inp, "--step", "0.02"]),
        ("stiff", vec![]),
        // No DefaultExperiment (FMPy: stop 1 s, 2 ms steps), none with a
        // stepSize (stop 3 s, 5 ms), and one with an input.
        ("lag_no_experiment", vec![]),
        ("lag_no_step", vec![]),
        ("lag_no_step", vec!["--input", &inp, "--stop", "2.0"]),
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
fn the_default_step_is_fmpys_auto_interval_to_the_bit() {
    let spans = [
        1.0, 3.0, 10.0, 0.45, 2.0, 100.0, 7.5, 1e-3, 12_345.0, 0.07, 250.0,
    ];
    let list = spans.map(|t| format!("{t:?}")).join(",");
    let o = run(Command::new(python()).arg("-c").arg(format!(
        "from fmpy.util import auto_interval\nfor t in [{list}]: print(repr(float(auto_interval(t))))"
    )));
    assert!(o.status.success(), "{}", text(&o));
    let theirs: Vec<f64> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| l.parse().expect("a float"))
        .collect();
    assert_eq!(theirs.len(), spans.len());
    for (t, h) in spans.iter().zip(theirs) {
        let ours = trocar_fmi::simulate::auto_interval(*t);
        assert_eq!(
            ours.to_bits(),
            h.to_bits(),
            "span {t}: ours {ours}, FMPy {h}"
        );
    }
    // And the rows: a 1 s run without DefaultExperiment steps 2 ms.
    let dir = temp_dir("fmi-auto-interval");
    let out = dir.join("bare.csv");
    let o = simulate(&fmu(2, "lag_no_experiment"), &[], &out);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read_csv(&out).1.len(), 501);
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
        "lag_no_experiment",
        "lag_no_step",
        "bouncing_ball",
        "timer",
        "quantizer",
        "stiff",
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

#[path = "fmi/exchange.rs"]
mod exchange;
#[path = "fmi/export.rs"]
mod export;
use export::export_camera;
#[path = "fmi/workspaces.rs"]
mod workspaces;

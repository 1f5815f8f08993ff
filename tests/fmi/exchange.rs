//! Model exchange against FMPy: the test FMUs with states and events
//! (`tests/fmus/{bouncing_ball,timer,quantizer,stiff}.c`, FMI 2.0 and 3.0)
//! integrated by trocar with `--solver euler` give FMPy's `solver="Euler"`
//! CSV byte for byte; with the adaptive solver they agree with FMPy's
//! CVode within the tolerances stated below (and with the analytic
//! solutions more closely than CVode does).

use std::path::Path;

use std::process::Command;

use super::{both, fmu, read_csv, simulate, temp_dir, text};

/// Bounce times of the ball (g, e, h0, v_min as its defaults): the fall,
/// then one flight of 2v/g per bounce until v < v_min.
fn bounce_times() -> Vec<f64> {
    let (g, e) = (9.81f64, 0.7f64);
    let mut t = (2.0 / g).sqrt();
    let mut v = (2.0 * g).sqrt();
    let mut out = vec![t];
    loop {
        v *= e;
        if v < 0.1 {
            return out;
        }
        t += 2.0 * v / g;
        out.push(t);
    }
}

/// The times that appear twice in a result (an event's rows before and
/// after it).
fn event_times(csv: &Path) -> Vec<f64> {
    let rows = read_csv(csv).1;
    let t: Vec<f64> = rows.iter().map(|r| r[0].parse().expect("time")).collect();
    t.windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect()
}

#[test]
fn model_exchange_with_euler_is_fmpys_byte_for_byte() {
    let dir = temp_dir("fmi-me-euler");
    let input = dir.join("inputs.csv");
    // A repeated time (an input event at 0.5) and a ramp.
    std::fs::write(
        &input,
        "\"time\",\"u\"\n0.0,1.0\n0.25,0.2\n0.5,2.0\n0.5,-1.0\n1.0,3.0\n2.0,0.0\n",
    )
    .expect("write inputs");
    let inp = input.display().to_string();
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("bouncing_ball", vec![]),
        (
            "bouncing_ball",
            vec!["--set", "e=0.5", "--stop", "2", "--step", "0.005"],
        ),
        ("timer", vec![]),
        ("timer", vec!["--set", "period=0.1", "--step", "0.03"]),
        ("quantizer", vec![]),
        (
            "quantizer",
            vec!["--input", &inp, "--step", "0.02", "--set", "q=0.05"],
        ),
        ("stiff", vec![]),
        ("stiff", vec!["--set", "lambda=200", "--stop", "3"]),
    ];
    for version in [2u8, 3] {
        for (k, (model, args)) in cases.iter().enumerate() {
            let tag = format!("fmi{version}-{model}-{k}-euler");
            let mut a = vec!["--interface", "me", "--solver", "euler"];
            a.extend(args.iter().copied());
            let (o, f, ours, theirs) = both(&fmu(version, model), &a, &dir, &tag);
            assert!(o.status.success(), "{tag}: trocar failed: {}", text(&o));
            assert!(f.status.success(), "{tag}: fmpy failed: {}", text(&f));
            let (x, y) = (
                std::fs::read(&ours).expect("ours"),
                std::fs::read(&theirs).expect("theirs"),
            );
            let rows = read_csv(&ours).1.len();
            let events = event_times(&ours).len();
            println!(
                "fmpy_me_euler {tag} rows={rows} events={events} identical={}",
                x == y
            );
            assert!(
                x == y,
                "{tag}: not FMPy's bytes: diff {} {}",
                ours.display(),
                theirs.display()
            );
            assert!(rows > 30, "{tag}: {rows} rows");
        }
    }
}

/// The stated agreement with CVode (FMPy's default, relative tolerance
/// 1e-5 on both sides): (model, time, each real output) as the largest
/// absolute difference allowed. The ball's is wide because CVode's bounce
/// times drift from the analytic ones by up to 1.1 ms over 11 bounces
/// (ours stay within 1e-9 s, asserted below), and a velocity near a
/// bounce differs by g·Δt.
const CVODE_TOLERANCE: [(&str, f64, &[f64]); 4] = [
    ("bouncing_ball", 2e-3, &[1e-3, 2e-2]),
    ("timer", 1e-12, &[1e-12]),
    ("quantizer", 1e-12, &[2e-4]),
    ("stiff", 1e-12, &[2e-4, 2e-4]),
];

#[test]
fn model_exchange_adaptive_agrees_with_cvode_and_the_analytic_solutions() {
    let dir = temp_dir("fmi-me-adaptive");
    for version in [2u8, 3] {
        for (model, t_tol, tols) in CVODE_TOLERANCE {
            let tag = format!("fmi{version}-{model}-adaptive");
            let (o, f, ours, theirs) =
                both(&fmu(version, model), &["--interface", "me"], &dir, &tag);
            assert!(o.status.success(), "{tag}: trocar failed: {}", text(&o));
            assert!(f.status.success(), "{tag}: fmpy failed: {}", text(&f));
            let (ha, ra) = read_csv(&ours);
            let (hb, rb) = read_csv(&theirs);
            assert_eq!(ha, hb, "{tag}: columns");
            // The same events: the same rows (each event recorded twice).
            assert_eq!(ra.len(), rb.len(), "{tag}: rows (events) differ");
            let mut max = vec![0.0f64; tols.len() + 1];
            for (i, (x, y)) in ra.iter().zip(&rb).enumerate() {
                let mut real = 0;
                for (k, (p, q)) in x.iter().zip(y).enumerate() {
                    let is_real = k == 0 || p.contains('.') || p.contains('e');
                    match (p.parse::<f64>(), q.parse::<f64>()) {
                        (Ok(p), Ok(q)) if is_real => {
                            let (slot, tol) = if k == 0 {
                                (0, t_tol)
                            } else {
                                real += 1;
                                (real, tols[real - 1])
                            };
                            let d = (p - q).abs();
                            assert!(
                                d <= tol,
                                "{tag} row {i} column {k}: {p} vs CVode {q} ({d:e} > {tol:e})"
                            );
                            max[slot] = max[slot].max(d);
                        }
                        // Integers and Booleans: equal in every row.
                        _ => assert_eq!(p, q, "{tag} row {i} column {k}"),
                    }
                }
            }
            println!(
                "fmpy_me_cvode {tag} rows={} max_diff(time, reals…)={max:?}",
                ra.len()
            );
        }
        // Closer to the truth than CVode.
        let ours = dir.join(format!("fmi{version}-bouncing_ball-adaptive-trocar.csv"));
        let theirs = dir.join(format!("fmi{version}-bouncing_ball-adaptive-fmpy.csv"));
        let exact = bounce_times();
        let (a, c) = (event_times(&ours), event_times(&theirs));
        assert_eq!(a.len(), exact.len(), "fmi{version}: one event per bounce");
        let worst = |v: &[f64]| {
            v.iter()
                .zip(&exact)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        println!(
            "bounce_times fmi{version} bounces={} ours_max_error={:e} cvode_max_error={:e}",
            exact.len(),
            worst(&a),
            worst(&c)
        );
        assert!(worst(&a) < 1e-9, "{}", worst(&a));
        let stiff = dir.join(format!("fmi{version}-stiff-adaptive-trocar.csv"));
        let err = read_csv(&stiff)
            .1
            .iter()
            .map(|r| {
                let t: f64 = r[0].parse().expect("t");
                let x: f64 = r[1].parse().expect("x");
                (x - (t.cos() + (-1000.0 * t).exp())).abs()
            })
            .fold(0.0, f64::max);
        println!("stiff fmi{version} max_error_vs_analytic={err:e}");
        assert!(err < 2e-5, "{err}");
    }
}

#[test]
fn the_interface_is_chosen_and_a_missing_one_is_refused() {
    let dir = temp_dir("fmi-me-interface");
    // lag is co-simulation only.
    let out = dir.join("lag.csv");
    let o = simulate(&fmu(2, "lag"), &["--interface", "me"], &out);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("has no model exchange interface"),
        "{}",
        text(&o)
    );
    assert!(!out.exists(), "nothing written");
    // The ball offers both; without --interface it runs co-simulation
    // (FMPy's choice), which the FMU integrates itself: 301 rows.
    let o = simulate(&fmu(3, "bouncing_ball"), &[], &out);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read_csv(&out).1.len(), 301, "{}", text(&o));
    let o = simulate(&fmu(3, "bouncing_ball"), &["--interface", "me"], &out);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("model exchange with the adaptive solver in"),
        "{}",
        text(&o)
    );
}

/// The main camera workspace with a generic `fmu` instance running the
/// ball through model exchange (`extra` adds config keys).
fn ball_workspace(dir: &Path, name: &str, fmu_file: &Path, extra: &str) -> std::path::PathBuf {
    let root = trocar_integration_tests::repo_root();
    let src = std::fs::read_to_string(root.join("workspaces/lwa3-camera.toml")).expect("workspace");
    let robots = root.join("workspaces/robots");
    let text = format!(
        r#"{}
[[instances]]
name = "ball"
plugin = "fmu"
[instances.config]
fmu = {:?}
step = 0.01
{extra}

[[bindings]]
from = "ball/metrics"
to = "logger/in7"
"#,
        src.replace("\"robots/", &format!("\"{}/", robots.display())),
        fmu_file.display().to_string()
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("write workspace");
    p
}

#[test]
fn a_model_exchange_fmu_runs_in_a_workspace_with_its_events() {
    let dir = temp_dir("fmi-me-workspace");
    for version in [2u8, 3] {
        let ws = ball_workspace(
            &dir,
            &format!("ball{version}"),
            &fmu(version, "bouncing_ball"),
            "interface = \"model-exchange\"\nsolver = \"adaptive\"\ntolerance = 1e-8",
        );
        let o = super::run(Command::new(super::trocar()).arg("check").arg(&ws));
        assert!(o.status.success(), "{}", text(&o));
        let runs = dir.join(format!("runs{version}"));
        let o = super::trocar_run(&ws, &runs);
        assert!(o.status.success(), "{}", text(&o));
        let run_dir = std::fs::read_dir(&runs)
            .expect("runs")
            .next()
            .expect("a run")
            .expect("entry")
            .path();
        let (header, rows) = read_csv(&run_dir.join("ball.metrics.csv"));
        let col = |name: &str| {
            header
                .split(',')
                .position(|h| h.trim_matches('"') == name)
                .unwrap_or_else(|| panic!("no {name} in {header}"))
        };
        let (h, bounces, resting) = (col("h"), col("bounces"), col("resting"));
        // A row stamped t holds the FMU at t + 1 s (the cycle's steps done).
        let exact = bounce_times();
        let g = 9.81f64;
        let mut worst = 0.0f64;
        for r in &rows {
            let t = r[0].parse::<f64>().expect("t") + 1.0;
            let n = exact.iter().filter(|&&b| b <= t).count();
            let got: f64 = r[bounces].parse().expect("bounces");
            assert_eq!(got, n as f64, "fmi{version} bounces by t = {t}");
            // The height: in flight since the last bounce (or the fall).
            let expected = if n == exact.len() {
                0.0
            } else if n == 0 {
                1.0 - 0.5 * g * t * t
            } else {
                let v = (2.0 * g).sqrt() * 0.7f64.powi(i32::try_from(n).expect("small"));
                let s = t - exact[n - 1];
                v * s - 0.5 * g * s * s
            };
            let y: f64 = r[h].parse().expect("h");
            worst = worst.max((y - expected).abs());
            assert_eq!(
                r[resting].parse::<f64>().expect("resting") != 0.0,
                n == exact.len()
            );
        }
        println!(
            "me_workspace fmi{version} rows={} bounces={} max_height_error={worst:e}",
            rows.len(),
            exact.len()
        );
        assert!(rows.len() >= 10, "{}", rows.len());
        assert!(worst < 1e-9, "{worst}");
    }
    // Bad keys are refused by check, naming the key.
    let cs_only = ball_workspace(
        &dir,
        "lag-me",
        &fmu(2, "lag"),
        "interface = \"model-exchange\"",
    );
    let o = super::run(Command::new(super::trocar()).arg("check").arg(&cs_only));
    assert!(
        !o.status.success() && text(&o).contains("has no model exchange interface"),
        "{}",
        text(&o)
    );
    let bad_solver = ball_workspace(
        &dir,
        "rk4",
        &fmu(2, "bouncing_ball"),
        "interface = \"model-exchange\"\nsolver = \"rk4\"",
    );
    let o = super::run(Command::new(super::trocar()).arg("check").arg(&bad_solver));
    assert!(
        !o.status.success() && text(&o).contains("rk4") && text(&o).contains("adaptive"),
        "{}",
        text(&o)
    );
    let cs_solver = ball_workspace(
        &dir,
        "cs-solver",
        &fmu(2, "bouncing_ball"),
        "solver = \"euler\"",
    );
    let o = super::run(Command::new(super::trocar()).arg("check").arg(&cs_solver));
    assert!(
        !o.status.success() && text(&o).contains("runs as co-simulation"),
        "{}",
        text(&o)
    );
}

#[test]
fn fmu_info_describes_the_model_exchange_interface() {
    for version in [2u8, 3] {
        for (model, states, events, needs) in [
            ("bouncing_ball", 2, 1, false),
            ("quantizer", 1, 0, true),
            ("stiff", 2, 0, false),
        ] {
            let o = super::run(
                Command::new(super::trocar())
                    .args(["fmu", "info", "--json"])
                    .arg(fmu(version, model)),
            );
            assert!(o.status.success(), "{}", text(&o));
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
            let me = &v["model_exchange"];
            assert_eq!(me["model_identifier"], model, "fmi{version} {model}");
            assert_eq!(me["states"], states, "fmi{version} {model}");
            assert_eq!(me["event_indicators"], events, "fmi{version} {model}");
            assert_eq!(
                me["needs_completed_integrator_step"], needs,
                "fmi{version} {model}"
            );
            assert!(v["co_simulation"].is_object(), "and co-simulation");
        }
    }
}

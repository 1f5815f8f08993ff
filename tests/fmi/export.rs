//! The exported controller: `trocar fmu export` of the camera controller,
//! and that FMU in FMPy's hands following the native controller.

use super::*;

/// `trocar fmu export` of the camera controller for the LWA3 at the §3.3
/// start, period 1 s, K = 0.3 /s, N = 5 (the thesis' setup).
pub(crate) fn export_camera(dir: &Path, version: u8) -> PathBuf {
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

/// Names that break hand-built XML: quotes, ampersands, angle brackets.
const HOSTILE: [&str; 3] = [
    r#"shoulder "pan" & <lift>"#,
    "elbow's ]]> &amp;",
    "wrist ≥ 3° <",
];

#[test]
fn hostile_joint_names_export_a_valid_description_with_units() {
    let dir = temp_dir("fmi-export-hostile");
    // The LWA3 with its first three joints and the robot renamed.
    let mut robot =
        std::fs::read_to_string(robot_file("schunk-lwa3-endoscope.toml")).expect("robot file");
    for (k, name) in HOSTILE.iter().enumerate() {
        robot = robot.replace(
            &format!("name = \"lwa3_joint{}\"", k + 1),
            &format!("name = {}", toml_string(name)),
        );
    }
    robot = robot.replace(
        "name = \"schunk-lwa3-endoscope\"",
        "name = \"lwa3 <\\\"&'>\"",
    );
    let file = dir.join("hostile.toml");
    std::fs::write(&file, robot).expect("write");
    for version in [2u8, 3] {
        let out = dir.join(format!("hostile-{version}.fmu"));
        let o = run(Command::new(trocar())
            .args(["fmu", "export", "--controller", "camera-rcm", "--robot"])
            .arg(&file)
            .args(["--fmi-version", &version.to_string(), "-o"])
            .arg(&out));
        assert!(o.status.success(), "export: {}", text(&o));
        let o = run(Command::new(python())
            .args(["-m", "fmpy.cli", "validate"])
            .arg(&out));
        assert!(
            o.status.success() && text(&o).contains("No problems found"),
            "fmpy validate fmi{version}: {}",
            text(&o)
        );
        // FMPy reads back the names as written, and a unit on every real.
        let o = run(Command::new(python()).arg("-c").arg(READ_BACK).arg(&out));
        assert!(o.status.success(), "{}", text(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        for (k, name) in HOSTILE.iter().enumerate() {
            let d = v["descriptions"][format!("q_{}", k + 1)]
                .as_str()
                .unwrap_or("");
            assert!(d.ends_with(name), "fmi{version} q_{}: {d:?}", k + 1);
        }
        assert!(
            v["description"]
                .as_str()
                .unwrap_or("")
                .contains("lwa3 <\"&'>"),
            "{v}"
        );
        let units = v["units"].as_object().expect("units");
        for (name, unit) in units {
            assert!(!unit.is_null(), "fmi{version}: {name} has no unit");
        }
        assert_eq!(units["q_1"], "rad");
        assert_eq!(units["u_z"], "m");
        assert_eq!(units["rcm_error"], "m");
        assert_eq!(units["gain"], "1/s");
        assert_eq!(units["period"], "s");
        let declared = v["declared_units"].as_array().expect("declared");
        for unit in units.values() {
            assert!(declared.contains(unit), "{unit} not in UnitDefinitions");
        }
        println!(
            "hostile_export fmi{version}: fmpy validate: no problems; {} real variables with units",
            units.len()
        );
    }
}

/// A TOML basic string of `s` (a JSON string is one: the same escapes).
fn toml_string(s: &str) -> String {
    serde_json::Value::String(s.into()).to_string()
}

/// Prints an FMU's model description as FMPy reads it: the description,
/// each variable's description, each real's unit, the declared units.
const READ_BACK: &str = r#"
import json, sys
import fmpy
md = fmpy.read_model_description(sys.argv[1], validate=True)
reals = ("Real", "Float64")
print(json.dumps({
    "description": md.description,
    "descriptions": {v.name: v.description for v in md.modelVariables},
    "units": {v.name: v.unit for v in md.modelVariables if v.type in reals},
    "declared_units": [u.name for u in md.unitDefinitions],
}))
"#;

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

//! `trocar register trocar | robot` on synthetic tracker data, from CSV
//! files and live from pyigtl.

use std::process::Command;

use rand::{Rng, SeedableRng};

use super::{free_port, peer};

/// A JSON array of numbers.
pub(super) fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

pub(super) fn trocar_cli() -> std::path::PathBuf {
    trocar_integration_tests::plugins::built_plugins_dir().join("trocar")
}

/// Synthetic pivoting through `truth` (mm): 200 shaft poses, tracker noise
/// 0.1 mm and 0.03°, every tenth displaced 5–20 mm (an outlier).
pub(super) fn pivoting_csv(truth: [f64; 3], path: &std::path::Path) {
    use nalgebra::{Rotation3, UnitQuaternion, Vector3};
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let mut g = move || -> f64 {
        // Box–Muller.
        let (a, b): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let mut text = String::from("t,x_mm,y_mm,z_mm,qw,qx,qy,qz\n");
    for k in 0..200 {
        let (a, b) = (0.4 * (g() * 0.5).tanh(), 0.4 * (g() * 0.5).tanh());
        let r = Rotation3::from_euler_angles(a + 0.0005 * g(), b + 0.0005 * g(), 0.1 * g());
        // The tool origin 60–160 mm outside the point, on the shaft (z).
        let s = 60.0 + 100.0 * (0.5 + 0.5 * (g() * 0.5).tanh());
        let mut p = Vector3::from(truth) - r * Vector3::z() * s + Vector3::new(g(), g(), g()) * 0.1;
        if k % 10 == 4 {
            p +=
                Vector3::new(g(), g(), g()).normalize() * (5.0 + 15.0 * (0.5 + 0.5 * (g()).tanh()));
        }
        let q = UnitQuaternion::from_rotation_matrix(&r);
        text.push_str(&format!(
            "{k},{},{},{},{},{},{},{}\n",
            p.x, p.y, p.z, q.w, q.i, q.j, q.k
        ));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn register_trocar_finds_the_point_from_a_csv_and_live_from_pyigtl() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-register");
    let truth = [212.0, -35.5, 1450.25];
    let csv = dir.join("pivoting.csv");
    pivoting_csv(truth, &csv);
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--json", "--poses"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p = numbers(&v["point_m"]);
    let err_mm = ((p[0] * 1e3 - truth[0]).powi(2)
        + (p[1] * 1e3 - truth[1]).powi(2)
        + (p[2] * 1e3 - truth[2]).powi(2))
    .sqrt();
    println!(
        "register_trocar csv error_mm={err_mm:.4} rms_mm={:.4} rejected={} verdict={}",
        v["rms_mm"], v["rejected"], v["verdict"]
    );
    assert!(err_mm < 0.3, "{err_mm} mm");
    assert_eq!(v["samples"], 200);
    assert!(v["rejected"].as_u64().unwrap() >= 18, "{v}");
    assert_eq!(v["verdict"], "ok");
    // The same poses live: pyigtl serves them as TRANSFORMs of "Stylus".
    let port = free_port();
    let mut child = peer(&["pivot", &port.to_string(), csv.to_str().unwrap()]);
    let o = Command::new(trocar_cli())
        .args([
            "register",
            "trocar",
            "--json",
            "--samples",
            "200",
            "--device",
            "Stylus",
            "--timeout",
            "30",
            "--igtl",
        ])
        .arg(format!("127.0.0.1:{port}"))
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let live: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let q = numbers(&live["point_m"]);
    // float32 on the wire: within a few µm of the CSV's answer.
    let d = p
        .iter()
        .zip(&q)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "register_trocar igtl samples={} differs_from_csv_m={d:e}",
        live["samples"]
    );
    assert!(d < 2e-5, "{d}");
    // Bad input says what to do.
    std::fs::write(
        dir.join("few.csv"),
        "x_mm,y_mm,z_mm,qw,qx,qy,qz\n1,2,3,1,0,0,0\n",
    )
    .unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--poses"])
        .arg(dir.join("few.csv"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("at least 10"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::write(dir.join("cols.csv"), "x,y,z\n1,2,3\n").unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--poses"])
        .arg(dir.join("cols.csv"))
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no column x_mm"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn register_robot_finds_the_tracker_to_base_transform() {
    use nalgebra::{Rotation3, Vector3};
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-register-robot");
    let r = Rotation3::from_euler_angles(0.2, 0.9, -2.4);
    let t = Vector3::new(0.85, -0.4, 0.3); // m
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let mut text =
        String::from("tracker_x_mm,tracker_y_mm,tracker_z_mm,robot_x_m,robot_y_m,robot_z_m\n");
    let mut robot_points = Vec::new();
    for k in 0..40 {
        let b = Vector3::new(
            rng.random_range(0.3..0.7),
            rng.random_range(-0.3..0.3),
            rng.random_range(0.2..0.7),
        );
        let mut a = r.inverse() * (b - t) * 1000.0;
        a += Vector3::new(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
        );
        if k % 10 == 1 {
            a += Vector3::new(9.0, -7.0, 5.0);
        }
        text.push_str(&format!(
            "{},{},{},{},{},{}\n",
            a.x, a.y, a.z, b.x, b.y, b.z
        ));
        robot_points.push(b);
    }
    let csv = dir.join("pairs.csv");
    std::fs::write(&csv, text).unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "robot", "--json", "--pairs"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = numbers(&v["transform"]);
    assert_eq!(m.len(), 16);
    let worst = robot_points
        .iter()
        .map(|b| {
            let a = r.inverse() * (b - t);
            let y = Vector3::new(
                m[0] * a.x + m[1] * a.y + m[2] * a.z + m[3],
                m[4] * a.x + m[5] * a.y + m[6] * a.z + m[7],
                m[8] * a.x + m[9] * a.y + m[10] * a.z + m[11],
            );
            (y - b).norm() * 1000.0
        })
        .fold(0.0, f64::max);
    println!(
        "register_robot max_error_mm={worst:.4} rms_mm={} rejected={}",
        v["rms_mm"], v["rejected"]
    );
    assert!(worst < 0.5, "{worst}");
    assert_eq!(v["rejected"], 4);
    // And the trocar point in the robot's frame through it.
    let tf = dir.join("tf.json");
    std::fs::write(&tf, &o.stdout).unwrap();
    let truth_robot = Vector3::new(0.5, 0.05, 0.45);
    let truth_tracker = r.inverse() * (truth_robot - t) * 1000.0;
    let poses = dir.join("pivoting.csv");
    pivoting_csv([truth_tracker.x, truth_tracker.y, truth_tracker.z], &poses);
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--json", "--poses"])
        .arg(&poses)
        .arg("--to-robot")
        .arg(&tf)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["frame"], "robot base");
    let p = numbers(&v["point_m"]);
    let e = (Vector3::new(p[0], p[1], p[2]) - truth_robot).norm() * 1000.0;
    println!("register_trocar_in_robot_frame error_mm={e:.4}");
    assert!(e < 0.6, "{e}");
}

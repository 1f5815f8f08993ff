//! Every RCM controller takes the registered trocar: the QP camera
//! controller here (the RCM camera controller in `workspaces.rs`, the tool
//! controller in `or_three_arms.rs`).

use std::process::Command;

use trocar_control::rcm::rcm_error;
use trocar_integration_tests::repo_root;

use super::register::trocar_cli;

/// The largest RCM error about `p` over the joint states in `csv`, m.
fn rcm_max_about(
    csv: &std::path::Path,
    chain: &trocar_kinematics::SerialChain,
    p: [f64; 3],
) -> f64 {
    std::fs::read_to_string(csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            rcm_error(&chain.fkm(&v[1..8]).unwrap(), p)
        })
        .fold(0.0, f64::max)
}

/// Runs workspace text `text` for 30 s (simulated) in `dir`, and returns
/// its joint-state CSV.
fn run(dir: &std::path::Path, tag: &str, text: &str) -> std::path::PathBuf {
    let ws = dir.join(format!("{tag}.toml"));
    std::fs::write(&ws, text).unwrap();
    let runs = dir.join(format!("runs-{tag}"));
    let o = Command::new(trocar_cli())
        .args(["run", "-q", "--duration", "30", "--runs-dir"])
        .arg(&runs)
        .arg(&ws)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rd = std::fs::read_dir(&runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    rd.join("camera_arm_driver.joint_state.csv")
}

#[test]
fn the_qp_camera_controller_pivots_about_the_registered_trocar() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-qp");
    let robots = repo_root().join("workspaces/robots");
    let src = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera-qp.toml"))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()));
    let chain =
        trocar_kinematics::load_robot(&robots.join("schunk-lwa3-endoscope.toml"), None, None)
            .unwrap();
    let q0 = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];
    let h = chain.fkm(&q0).unwrap().to_homogeneous();
    // 1.5 mm along the shaft from the start pose: on the shaft's line, so
    // the start is within the RCM bound, but a controller pivoting about
    // the start would leave it as soon as the shaft tilts.
    let p: [f64; 3] = std::array::from_fn(|r| h[(r, 3)] + 0.0015 * h[(r, 2)]);
    let start = [h[(0, 3)], h[(1, 3)], h[(2, 3)]];
    let joints = "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n";
    assert!(src.contains(joints));
    let registered = src.replacen(
        joints,
        &format!(
            "{joints}trocar = {{ point = [{}, {}, {}] }}\n",
            p[0], p[1], p[2]
        ),
        1,
    );
    let original = run(&dir, "start", &src);
    let moved = run(&dir, "registered", &registered);
    let e_start = rcm_max_about(&original, &chain, start);
    let e_registered = rcm_max_about(&moved, &chain, p);
    let e_ignored = rcm_max_about(&original, &chain, p);
    println!(
        "qp_registered rcm_error_max_mm: start_pose={:.4} registered={:.4} (about the registered point had it been ignored: {:.4})",
        e_start * 1e3,
        e_registered * 1e3,
        e_ignored * 1e3
    );
    assert!(
        (e_registered - e_start).abs() < 5e-5,
        "{e_registered} vs {e_start}"
    );
    assert!(
        e_ignored > e_registered + 2e-4,
        "the test tells them apart: {e_ignored}"
    );
}

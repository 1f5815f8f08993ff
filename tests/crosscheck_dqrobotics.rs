//! trocar's FKM, intermediate frames and pose Jacobian against DQ Robotics
//! (PyPI `dqrobotics`), at 100+ random configurations of each robot DQ
//! Robotics can describe: agreement to 1e-12.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use serde_json::json;
use trocar_integration_tests::{floats, robot_file, run_python};
use trocar_kinematics::load_robot;

const TOL: f64 = 1e-12;

fn crosscheck(robot: &str) {
    let chain = load_robot(&robot_file(&format!("{robot}.toml")), None, None)
        .unwrap_or_else(|e| panic!("{e}"));
    let configurations =
        trocar_integration_tests::random_configurations(&chain, 120, 0xd0_0b07, f64::INFINITY);
    let reply = run_python(
        "dqrobotics_reference.py",
        &json!({"robot": robot, "configurations": configurations}),
    );
    let results = reply["results"].as_array().expect("results");
    assert_eq!(results.len(), configurations.len());
    let n = chain.dof();
    let mut worst = 0.0f64;
    for (q, r) in configurations.iter().zip(results) {
        let (x, j) = chain.pose_jacobian(q).expect("n values");
        let pose = floats(&r["pose"]);
        for (k, v) in x.to_array().iter().enumerate() {
            worst = worst.max((v - pose[k]).abs());
            assert!(
                (v - pose[k]).abs() < TOL,
                "{robot} q={q:?}: pose[{k}] {v} vs DQ Robotics {}",
                pose[k]
            );
        }
        let frames = chain.link_frames(q).expect("n values");
        for (i, f) in r["frames"].as_array().expect("frames").iter().enumerate() {
            let theirs = floats(f);
            // DQ Robotics adds the effector to the last frame only.
            let ours = if i + 1 == n { x } else { frames[i] };
            for (k, v) in ours.to_array().iter().enumerate() {
                assert!(
                    (v - theirs[k]).abs() < TOL,
                    "{robot} q={q:?}: frame {i}[{k}] {v} vs {}",
                    theirs[k]
                );
            }
        }
        let rows = r["jacobian"].as_array().expect("jacobian");
        assert_eq!(rows.len(), 8);
        for (row, theirs) in rows.iter().enumerate() {
            let theirs = floats(theirs);
            assert_eq!(theirs.len(), n);
            for (c, v) in theirs.iter().enumerate() {
                worst = worst.max((j[(row, c)] - v).abs());
                assert!(
                    (j[(row, c)] - v).abs() < TOL,
                    "{robot} q={q:?}: J[{row},{c}] {} vs {v}",
                    j[(row, c)]
                );
            }
        }
    }
    println!(
        "{robot}: {} configurations, largest difference {worst:e}",
        configurations.len()
    );
}

#[test]
fn schunk_lwa3_matches_dq_robotics() {
    crosscheck("schunk-lwa3");
}

#[test]
fn schunk_lwa3_endoscope_matches_dq_robotics() {
    crosscheck("schunk-lwa3-endoscope");
}

#[test]
fn kuka_lwr4_matches_dq_robotics() {
    crosscheck("kuka-lwr4");
}

#[test]
fn franka_panda_mdh_matches_dq_robotics() {
    crosscheck("franka-panda");
}

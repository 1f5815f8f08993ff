//! The Panda URDF through trocar against Pinocchio (PyPI `pin`): placement
//! of the hand frame and its Jacobian, agreement to 1e-10.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;
use trocar_dq::Quaternion;
use trocar_integration_tests::{floats, robot_file, run_python};
use trocar_kinematics::{load_robot, translation_jacobian};

const TOL: f64 = 1e-10;

fn crosscheck(tip: &str) {
    let urdf = robot_file("panda/panda.urdf");
    let chain = load_robot(&urdf, Some("panda_link0"), Some(tip)).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    let mut rng = StdRng::seed_from_u64(0x919);
    let configurations: Vec<Vec<f64>> = (0..100)
        .map(|_| {
            chain
                .joints()
                .iter()
                .map(|j| rng.random_range(j.limits.lower..=j.limits.upper))
                .collect()
        })
        .collect();
    let reply = run_python(
        "pinocchio_reference.py",
        &json!({"urdf": urdf, "frame": tip, "joints": names, "configurations": configurations}),
    );
    let results = reply["results"].as_array().expect("results");
    assert_eq!(results.len(), configurations.len());
    let mut worst = 0.0f64;
    let mut check = |what: String, ours: f64, theirs: f64| {
        worst = worst.max((ours - theirs).abs());
        assert!(
            (ours - theirs).abs() < TOL,
            "{tip}: {what}: trocar {ours} vs Pinocchio {theirs}"
        );
    };
    for (q, r) in configurations.iter().zip(results) {
        let (x, j) = chain.pose_jacobian(q).expect("n values");
        let m = x.to_homogeneous();
        for (row, v) in r["rotation"]
            .as_array()
            .expect("rotation")
            .iter()
            .enumerate()
        {
            for (c, theirs) in floats(v).iter().enumerate() {
                check(format!("q={q:?} R[{row},{c}]"), m[(row, c)], *theirs);
            }
        }
        for (k, theirs) in floats(&r["translation"]).iter().enumerate() {
            check(format!("q={q:?} t[{k}]"), x.translation()[k], *theirs);
        }
        // Convert the pose Jacobian to Pinocchio's LOCAL_WORLD_ALIGNED:
        // linear = translation Jacobian, angular ω = 2 vec3(ṙ r*).
        let jt = translation_jacobian(&j, &x);
        let rows = r["jacobian"].as_array().expect("jacobian");
        let rc = x.rotation().conjugate();
        for c in 0..chain.dof() {
            let rdot = Quaternion::new(j[(0, c)], j[(1, c)], j[(2, c)], j[(3, c)]);
            let w = (rdot * rc) * 2.0;
            let ours = [jt[(1, c)], jt[(2, c)], jt[(3, c)], w.x, w.y, w.z];
            for (row, o) in ours.iter().enumerate() {
                let theirs = floats(&rows[row])[c];
                check(format!("q={q:?} J[{row},{c}]"), *o, theirs);
            }
        }
    }
    println!(
        "panda.urdf → {tip}: {} configurations, largest difference {worst:e}",
        configurations.len()
    );
}

#[test]
fn panda_hand_matches_pinocchio() {
    crosscheck("panda_hand");
}

#[test]
fn panda_hand_tcp_matches_pinocchio() {
    crosscheck("panda_hand_tcp");
}

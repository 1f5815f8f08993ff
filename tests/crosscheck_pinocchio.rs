//! The Panda URDF through trocar against Pinocchio (PyPI `pin`): placement
//! of the hand frame and its Jacobian, agreement to 1e-10.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use serde_json::json;
use std::path::Path;
use trocar_dq::Quaternion;
use trocar_integration_tests::{floats, robot_file, run_python};

use trocar_kinematics::{SerialChain, load_robot, load_tool, translation_jacobian};

const TOL: f64 = 1e-10;

fn crosscheck(tip: &str) {
    let urdf = robot_file("panda/panda.urdf");
    let chain = load_robot(&urdf, Some("panda_link0"), Some(tip)).unwrap_or_else(|e| panic!("{e}"));
    compare(&chain, &urdf, tip, &format!("panda.urdf → {tip}"));
}

/// `chain`'s effector pose and Jacobian against Pinocchio's frame `frame`
/// of the URDF `urdf` at 100 random configurations within the limits.
fn compare(chain: &SerialChain, urdf: &Path, frame: &str, label: &str) {
    let tip = label;
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    let configurations = trocar_integration_tests::random_configurations(chain, 100, 0x919, 3.0);
    let reply = run_python(
        "pinocchio_reference.py",
        &json!({"urdf": urdf, "frame": frame, "joints": names, "configurations": configurations}),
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
        "{label}: {} configurations, largest difference {worst:e}",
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

/// `trocar urdf` (trocar_scene::to_urdf) of every shipped robot file, DH,
/// MDH and URDF-based alike, read by Pinocchio (urdfdom's parser): its
/// `<robot>_effector` frame is where trocar's FKM puts the effector, and
/// its Jacobian is trocar's. One robot's joint is renamed with `"`, `&` and
/// `<` so that the XML's escaping is checked by a real parser too.
#[test]
fn exported_urdfs_place_the_effector_where_trocar_does() {
    let dir = std::env::temp_dir().join(format!("trocar-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut files: Vec<_> = std::fs::read_dir(robot_file(""))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "{files:?}");
    for f in &files {
        let mut chain = load_robot(f, None, None).unwrap_or_else(|e| panic!("{e}"));
        let tool = load_tool(f).unwrap_or_else(|e| panic!("{e}"));
        if f.ends_with("schunk-lwa3-endoscope.toml") {
            let mut joints = chain.joints().to_vec();
            joints[0].name = r#"lwa3 "first" & <joint>"#.into();
            chain = SerialChain::new(chain.name(), joints)
                .unwrap()
                .with_base(chain.base())
                .with_effector(chain.effector());
        }
        let xml = trocar_scene::to_urdf(&chain, tool.as_ref()).unwrap();
        let out = dir.join(format!("{}.urdf", chain.name()));
        std::fs::write(&out, &xml).unwrap();
        let frame = format!("{}_effector", chain.name());
        compare(
            &chain,
            &out,
            &frame,
            &format!("trocar urdf {}", f.display()),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

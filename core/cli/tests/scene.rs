//! The operation as Foxglove shows it, read from real runs' logs: every
//! `foxglove.*` message validates against Foxglove's published JSON
//! Schemas (core/scene/foxglove-schemas, by the PyPI `jsonschema` package),
//! the frame tree is a chain per robot, the scene holds every robot's
//! body, trocar and shaft, and joint states carry the model's names.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

mod common;
use common::{mcap_check, run_main_quietly, run_quietly};

/// The parent of every frame in a `tf_parents` map: a chain from `world`
/// through `<robot>/base`, `link1`…`link<n>` to `effector`, and the RCM in
/// the room.
fn assert_chain(parents: &serde_json::Value, robot: &str, n: usize) {
    let p = |c: String| parents[&c].as_str().unwrap_or("(none)").to_string();
    assert_eq!(p(format!("{robot}/base")), "world");
    assert_eq!(p(format!("{robot}/rcm")), "world");
    assert_eq!(p(format!("{robot}/link1")), format!("{robot}/base"));
    for i in 2..=n {
        assert_eq!(
            p(format!("{robot}/link{i}")),
            format!("{robot}/link{}", i - 1)
        );
    }
    assert_eq!(p(format!("{robot}/effector")), format!("{robot}/link{n}"));
}

/// The body entities of `robot`: one per frame, each fixed in its frame.
fn assert_body(entities: &serde_json::Value, robot: &str, n: usize) {
    let frames = ["base".to_string(), "effector".into(), "rcm".into()]
        .into_iter()
        .chain((1..=n).map(|i| format!("link{i}")));
    for f in frames {
        let e = &entities[format!("{robot}/{f}/body")];
        assert_eq!(e["frame_id"], format!("{robot}/{f}"), "{robot}/{f}: {e}");
        assert!(e["cylinders"].as_u64().unwrap() >= 1, "{robot}/{f}: {e}");
        assert_eq!(e["metadata"]["robot"], robot);
    }
    // The effector holds the shaft and its tip; the trocar the wall (with
    // its note) and the port.
    let eff = &entities[format!("{robot}/effector/body")];
    assert!(
        eff["cylinders"].as_u64().unwrap() + eff["spheres"].as_u64().unwrap() >= 2,
        "{eff}"
    );
    let rcm = &entities[format!("{robot}/rcm/body")];
    assert_eq!(rcm["cylinders"], 2, "{rcm}");
    assert_eq!(rcm["metadata"]["what"], "abdominal wall at the trocar");
    // The shaft's RCM error as a line, in the room.
    let line = &entities[format!("{robot}/rcm_error")];
    assert_eq!(line["frame_id"], "world");
    assert_eq!(line["lines"], 1);
}

#[test]
fn every_foxglove_message_of_the_main_job_validates_against_foxglove_schemas() {
    let (runs, mcap) = run_main_quietly("scene");
    let v = mcap_check(&mcap, "foxglove");
    println!("checked against Foxglove's schemas: {}", v["checked"]);
    // 100 cycles: a FrameTransforms and a JointStates each; the body and
    // the RCM line each (the body once a second: every cycle at 1 Hz); the
    // supervisor's two transitions on /log.
    assert_eq!(v["checked"]["foxglove.FrameTransforms"], 100);
    assert_eq!(v["checked"]["foxglove.JointStates"], 100);
    assert_eq!(v["checked"]["foxglove.SceneUpdate"], 200);
    assert_eq!(v["checked"]["foxglove.Log"], 2);
    assert_chain(&v["tf_parents"], "camera_arm", 7);
    assert_body(&v["entities"], "camera_arm", 7);
    let names: Vec<String> = (1..=7).map(|i| format!("lwa3_joint{i}")).collect();
    assert_eq!(
        v["joint_names"]["/camera_arm/joint_states"],
        serde_json::json!(names)
    );
    // The line's length, computed by the scene from the logged frames, is
    // the tracker's RCM error (its own computation): the §3.3 N = 5 figure.
    let scene = v["rcm_error_max"]["camera_arm/rcm_error"].as_f64().unwrap();
    let tracker = mcap_check(&mcap, "valid")["last"]["trocar/lwa3-camera/tracker/metrics"]
        ["values"]["rcm_error_max_m"]
        .as_f64()
        .unwrap();
    println!("largest RCM error: scene line {scene:e} m, tracker {tracker:e} m");
    assert!((scene - tracker).abs() < 1e-9, "{scene} vs {tracker}");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn the_three_arm_room_draws_every_robot_trocar_and_shaft() {
    let runs = std::env::temp_dir().join(format!("trocar-scene3-runs-{}", std::process::id()));
    let mcap = run_quietly(
        "workspaces/or-three-arms.toml",
        &runs,
        &["--duration", "1.5"],
    );
    let v = mcap_check(&mcap, "foxglove");
    println!("checked against Foxglove's schemas: {}", v["checked"]);
    for robot in ["camera_arm", "tool_left", "tool_right"] {
        assert_chain(&v["tf_parents"], robot, 7);
        assert_body(&v["entities"], robot, 7);
        let names = v["joint_names"][format!("/{robot}/joint_states")]
            .as_array()
            .unwrap();
        assert_eq!(names.len(), 7, "{robot}: {names:?}");
        // Sent at the start and then once a second of run time.
        assert_eq!(v["entities"][format!("{robot}/base/body")]["count"], 2);
    }
    // The instruments' names are the xArm URDF's.
    assert_eq!(v["joint_names"]["/tool_left/joint_states"][0], "joint1");
    let _ = std::fs::remove_dir_all(&runs);
}

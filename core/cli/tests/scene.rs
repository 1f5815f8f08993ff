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
use common::{mcap_check, repo, run_main_quietly, run_quietly};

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
    assert_eq!(v["checked"]["foxglove.CompressedImage"], 100);
    assert_eq!(v["checked"]["foxglove.CameraCalibration"], 100);
    assert_eq!(v["tf_parents"]["camera_arm/camera"], "camera_arm/effector");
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

/// Targets in the camera's view from the port (the §3.5 square's corners
/// are at the image's edges there), in the trocar frame, m.
const TARGETS: [[f64; 3]; 3] = [
    [0.0, 0.0, 0.07],
    [0.012, -0.02, 0.075],
    [-0.02, 0.01, 0.065],
];

/// The pose of `frame` in `world`, composed along the `/tf` transforms.
fn world_pose(tf: &serde_json::Value, frame: &str) -> trocar_dq::UnitDualQuaternion {
    let all = tf.as_array().unwrap();
    let mut x = trocar_dq::UnitDualQuaternion::IDENTITY;
    let mut f = frame.to_string();
    while f != "world" {
        let t = all
            .iter()
            .find(|t| t["child_frame_id"] == f.as_str())
            .unwrap_or_else(|| panic!("no transform to {f}"));
        let g = |o: &str, k: &str| t[o][k].as_f64().unwrap();
        let step = trocar_dq::UnitDualQuaternion::from_rotation_translation(
            trocar_dq::Quaternion::new(
                g("rotation", "w"),
                g("rotation", "x"),
                g("rotation", "y"),
                g("rotation", "z"),
            ),
            [
                g("translation", "x"),
                g("translation", "y"),
                g("translation", "z"),
            ],
        );
        x = step * x;
        f = t["parent_frame_id"].as_str().unwrap().to_string();
    }
    x
}

#[test]
fn the_endoscope_logs_a_frame_per_period_with_the_targets_where_the_projection_says() {
    // The three-arm room with the camera at its defaults (640×480, 30 Hz),
    // raw RGB (no JPEG artefacts in the measurement), for 1 s of its 100 Hz
    // loop.
    let dir = std::env::temp_dir().join(format!("trocar-endo-{}", std::process::id()));
    let edit = |t: String| {
        let t = t.replace(
            "rate_hz = 10.0\nwidth = 320\nheight = 240\n",
            &format!("format = \"rgb8\"\ntargets = {:?}\n", TARGETS.concat()),
        );
        assert!(t.contains("format = \"rgb8\""));
        t
    };
    let ws = common::workspace_copy(&dir, "or-three-arms.toml", "or", &edit, "");
    let runs = dir.join("runs");
    let mcap = run_quietly(ws.to_str().unwrap(), &runs, &["--duration", "1.0"]);
    let v = mcap_check(&mcap, "endoscope");
    // 30 Hz for 1 s: frames at 0, 33.3, 66.7 … 966.7 ms, each on the first
    // cycle at or after its time (the loop's 10 ms grid).
    assert_eq!(v["images"], 30, "{}", v["times"]);
    let times: Vec<u64> = v["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    for (i, t) in times.iter().enumerate() {
        let due = (i as u64 * 1_000_000_000).div_ceil(30);
        let cycle = due.div_ceil(10_000_000) * 10_000_000;
        assert_eq!(*t, cycle, "frame {i}");
    }
    assert_eq!(v["frame_id"], "camera_arm/camera");
    // The targets where the pinhole model puts them, from the logged
    // frames and calibration alone.
    let k = &v["calibration"]["K"];
    let kf = |i: usize| k[i].as_f64().unwrap();
    let intrinsics = trocar_scene::camera::Intrinsics {
        width: 640,
        height: 480,
        fx: kf(0),
        fy: kf(4),
        cx: kf(2),
        cy: kf(5),
    };
    let camera = world_pose(&v["tf"], "camera_arm/camera");
    let rcm = world_pose(&v["tf"], "camera_arm/rcm");
    let blobs = v["blobs"].as_array().unwrap();
    let mut matched = 0;
    for t in TARGETS {
        let c = camera.inverse().transform_point(rcm.transform_point(t));
        let Some([u, v]) = trocar_scene::camera::sphere_image_center(&intrinsics, c, 0.004) else {
            continue;
        };
        // Only targets wholly in the image (a cut silhouette has another
        // centroid): a margin of its apparent radius, and some.
        let d = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        let m =
            1.5 * intrinsics.fx * 0.004 / (d * d - 0.004 * 0.004).sqrt() / (c[2] / d).powi(2) + 3.0;
        if !(m..640.0 - m).contains(&u) || !(m..480.0 - m).contains(&v) {
            println!("target {t:?}: at ({u:.1}, {v:.1}) px, not wholly in view");
            continue;
        }
        let near = blobs
            .iter()
            .map(|b| {
                let du = b["u"].as_f64().unwrap() - u;
                let dv = b["v"].as_f64().unwrap() - v;
                (du.hypot(dv), b["pixels"].as_u64().unwrap())
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        println!(
            "target {t:?}: expected at ({u:.2}, {v:.2}) px, found {:.3} px away ({} px)",
            near.0, near.1
        );
        assert!(near.0 < 1.0, "target {t:?}: {} px off", near.0);
        matched += 1;
    }
    assert_eq!(matched, TARGETS.len(), "{blobs:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn on_the_wall_clock_the_camera_drops_frames_instead_of_slowing_the_loop() {
    // The 100 Hz wall-clock workspace with a camera asking for 1000 frames
    // a second at 640×480 on one render thread: far more than it can draw.
    // Every cycle then has a frame due; each is drawn or dropped, never
    // waited for.
    let dir = std::env::temp_dir().join(format!("trocar-endo-wall-{}", std::process::id()));
    let extra = common::endoscope_on("logger/in14", "rate_hz = 1000.0\nthreads = 1")
        + "[[bindings]]\nfrom = \"endoscope/metrics\"\nto = \"logger/in15\"\n";
    let ws = common::workspace_copy(&dir, "lwa3-camera-live.toml", "live", &|t| t, &extra);
    let runs = dir.join("runs");
    let mcap = run_quietly(ws.to_str().unwrap(), &runs, &["--duration", "2.0"]);
    let v = mcap_check(&mcap, "valid");
    let m = &v["last"]["trocar/lwa3-camera-live/endoscope/metrics"]["values"];
    let frames = m["frames"].as_f64().unwrap();
    let dropped = m["frames_dropped"].as_f64().unwrap();
    let states = v["channels"]["trocar/lwa3-camera-live/camera_arm_driver/joint_state"]
        .as_f64()
        .unwrap();
    let logged = v["channels"]["trocar/lwa3-camera-live/endoscope/image"]
        .as_f64()
        .unwrap();
    println!(
        "wall clock, 1000 Hz asked: {frames} frames drawn, {dropped} dropped, {states} joint states, {logged} frames logged, last render {} ms",
        m["render_ms"]
    );
    assert!(frames >= 1.0 && dropped > frames, "{m}");
    // Each cycle's frame was drawn or dropped: none was waited for (the
    // last one or two may still be in hand when the run ends).
    assert!(
        (frames + dropped - states).abs() <= 2.0,
        "{frames} + {dropped} vs {states} cycles"
    );
    assert!(
        (logged - frames).abs() <= 1.0,
        "{logged} logged, {frames} drawn"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_urdf_robot_is_drawn_with_its_own_visuals_and_its_meshes_embedded() {
    let root = repo();
    let ws = root.join("tests/fixtures/workspaces/urdf-visuals.toml");
    let packages = root.join("tests/fixtures/robots/visuals/packages");
    let stl = std::fs::read(packages.join("trocar_fixture/meshes/tetra.stl")).unwrap();
    let run = |tag: &str, package_path: Option<&std::path::Path>| {
        let runs = std::env::temp_dir().join(format!("trocar-urdf-{tag}-{}", std::process::id()));
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_trocar"));
        cmd.args([
            "run",
            ws.to_str().unwrap(),
            "-q",
            "--runs-dir",
            runs.to_str().unwrap(),
        ]);
        cmd.env_remove("TROCAR_PACKAGE_PATH")
            .env_remove("ROS_PACKAGE_PATH");
        if let Some(p) = package_path {
            cmd.env("TROCAR_PACKAGE_PATH", p);
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v = mcap_check(&common::only_run_dir(&runs).join("run.mcap"), "foxglove");
        let _ = std::fs::remove_dir_all(&runs);
        (v, String::from_utf8_lossy(&out.stderr).into_owned())
    };
    // With the meshes' package found: the URDF's box, cylinder, sphere,
    // mesh and the fixed link's box, each in its link's entity; the mesh
    // embedded whole (base64 of the file); every message valid against
    // Foxglove's published schemas.
    let (v, _) = run("found", Some(&packages));
    let e = &v["entities"];
    assert_eq!(e["arm/base/body"]["cubes"], 1, "{e}");
    assert_eq!(e["arm/link1/body"]["cylinders"], 1, "{e}");
    let link2 = &e["arm/link2/body"];
    assert_eq!(link2["spheres"], 1, "{link2}");
    assert_eq!(link2["cubes"], 1, "{link2}");
    assert_eq!(link2["models"], serde_json::json!(["model/stl"]));
    assert_eq!(link2["model_bytes"][0], stl.len().div_ceil(3) * 4);
    assert!(v["checked"]["foxglove.SceneUpdate"].as_u64().unwrap() >= 1);
    // Without: the generated body, and the reason on stderr.
    let (v, stderr) = run("missing", None);
    let e = &v["entities"];
    assert!(
        e["arm/link1/body"]["cylinders"].as_u64().unwrap() >= 2,
        "{e}"
    );
    assert_eq!(e["arm/link2/body"]["models"], serde_json::json!([]));
    assert!(
        stderr.contains(
            "arm: 1 of the URDF's meshes cannot be drawn (package://trocar_fixture/meshes/tetra.stl: not found); drawing the generated body instead"
        ),
        "{stderr}"
    );
}

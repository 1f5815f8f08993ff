//! `sink-igtl` streams the endoscope's image (IMAGE) to pyigtl, placed
//! where the camera saw it, and the supervisor's state (STATUS).

use std::time::{Duration, Instant};

use base64::Engine as _;
use trocar_igtl::{Content, Limits, Server};
use trocar_integration_tests::repo_root;
use trocar_msg::{Image, ImageEncoding, JointState, Message as _};
use trocar_runtime::{RunOptions, Workspace, check, prepare};

use super::{free_port, peer, workspace_with};

#[test]
fn sink_igtl_streams_the_endoscope_image_and_the_supervisor_state() {
    let _ = trocar_integration_tests::plugins::built_plugins_dir();
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-image");
    let port = free_port();
    let child = peer(&["listen", &port.to_string(), "8"]);
    // STATUS is not in pyigtl: trocar's own server takes it.
    let server = Server::bind("127.0.0.1:0", Limits::default()).unwrap();
    let status_port = server.local_addr().unwrap().port();
    let statuses = std::thread::spawn(move || {
        let mut got = Vec::new();
        let Ok(mut c) = server.accept() else {
            return got;
        };
        let deadline = Instant::now() + Duration::from_secs(8);
        while Instant::now() < deadline {
            match c.receive() {
                Ok(Some(m)) => got.push(m),
                Ok(None) => {}
                Err(trocar_igtl::Error::Refused(_)) => {}
                Err(_) => break,
            }
        }
        got
    });
    let src = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera.toml")).unwrap();
    let robots = repo_root().join("workspaces/robots");
    // The frames raw (rgb8), so that what pyigtl receives can be compared
    // byte for byte with what the endoscope published.
    let text = src
        .replace("\"robots/", &format!("\"{}/", robots.display()))
        .replacen("height = 240\n", "height = 240\nformat = \"rgb8\"\n", 1)
        + &format!(
            r#"
[[instances]]
name = "navigation"
plugin = "sink-igtl"
robot = "camera_arm"
[instances.config]
connect = "127.0.0.1:{port}"
device = "Endoscope"

[[instances]]
name = "navigation_status"
plugin = "sink-igtl"
robot = "camera_arm"
[instances.config]
connect = "127.0.0.1:{status_port}"
device = "CameraArm"

[[bindings]]
from = "camera_arm_driver/joint_state"
to = "navigation/joint_state"
[[bindings]]
from = "endoscope/image"
to = "navigation/image"
[[bindings]]
from = "camera_arm_driver/joint_state"
to = "navigation_status/joint_state"
[[bindings]]
from = "supervisor/camera_arm_state"
to = "navigation_status/safety"
"#
        );
    let file = dir.join("image.toml");
    std::fs::write(&file, text).unwrap();
    let ws = Workspace::load(&file).unwrap_or_else(|p| panic!("{p}"));
    let prepared = prepare(
        check(ws.clone()).unwrap_or_else(|p| panic!("{p}")),
        &dir.join("run"),
    )
    .unwrap();
    let mut o = RunOptions::new(dir.join("run"));
    o.record = true;
    o.realtime = true;
    o.duration_s = Some(4.0);
    let report = prepared.run(&o, |_| {});
    assert!(report.faults.is_empty(), "{:?}", report.faults);
    let out = child.wait_with_output().unwrap();
    let got: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let images: Vec<&serde_json::Value> = got.iter().filter(|m| m["type"] == "IMAGE").collect();
    assert!(
        !images.is_empty(),
        "pyigtl received no IMAGE: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // What the endoscope published, and the arm's states, by time.
    let key = |inst: &str, port: &str| ws.key(inst, port);
    let frames: Vec<(u64, Image)> = report
        .recorded
        .iter()
        .filter(|(k, _, _)| *k == key("endoscope", "image"))
        .map(|(_, t, b)| (*t, Image::decode(b).unwrap()))
        .collect();
    let states: Vec<JointState> = report
        .recorded
        .iter()
        .filter(|(k, _, _)| *k == key("camera_arm_driver", "joint_state"))
        .map(|(_, _, b)| JointState::decode(b).unwrap())
        .collect();
    let model = repo_root().join("workspaces/robots/schunk-lwa3-endoscope.toml");
    let chain = trocar_kinematics::load_robot(&model, None, None).unwrap();
    let tool = trocar_kinematics::load_tool(&model).unwrap().unwrap();
    let mut worst_mm = 0.0f64;
    for m in &images {
        assert_eq!(m["device"], "Endoscope_image");
        let ts = m["timestamp"].as_f64().unwrap();
        let (_, frame) = frames
            .iter()
            .find(|(_, f)| (f.time_ns as f64 * 1e-9 - ts).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no frame published at t = {ts}"));
        assert_eq!(frame.encoding, ImageEncoding::Rgb8);
        // pyigtl's axes: (k, j, i, components).
        let shape: Vec<u64> = m["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(
            shape,
            vec![1, u64::from(frame.height), u64::from(frame.width), 3]
        );
        let pixels = base64::engine::general_purpose::STANDARD
            .decode(m["pixels"].as_str().unwrap())
            .unwrap();
        assert!(
            pixels == frame.data,
            "the pixels differ from the frame at t = {ts}"
        );
        // Pixel (u, v)'s voxel lies on the ray the camera saw it by, 50 mm
        // in front of the camera posed by the joint state of the frame.
        let q = &states
            .iter()
            .find(|s| s.time_ns == frame.time_ns)
            .expect("a joint state at the frame's time")
            .position;
        let cam = chain.fkm(q).unwrap() * trocar_scene::camera::camera_on_shaft(&tool);
        let h = cam.to_homogeneous();
        let m4 = &m["ijk_to_world"];
        for (u, v) in [
            (0u32, 0u32),
            (frame.width - 1, 0),
            (0, frame.height - 1),
            (frame.width / 2, frame.height / 3),
        ] {
            let ray = [
                (f64::from(u) + 0.5 - frame.cx) / frame.fx * 50.0,
                (f64::from(v) + 0.5 - frame.cy) / frame.fy * 50.0,
                50.0,
            ];
            for r in 0..3 {
                let want = h[(r, 3)] * 1e3 + (0..3).map(|c| h[(r, c)] * ray[c]).sum::<f64>();
                let have = m4[r][0].as_f64().unwrap() * f64::from(u)
                    + m4[r][1].as_f64().unwrap() * f64::from(v)
                    + m4[r][3].as_f64().unwrap();
                worst_mm = worst_mm.max((have - want).abs());
            }
        }
    }
    // STATUS: each change of the supervisor's state, the first one on
    // connecting, and the last one the final state.
    let st: Vec<(u16, i64, String, String)> = statuses
        .join()
        .unwrap()
        .into_iter()
        .filter_map(|m| match m.content {
            Content::Status {
                code,
                subcode,
                error_name,
                message,
            } => Some((code, subcode, error_name, message)),
            _ => None,
        })
        .collect();
    let last_state = report
        .safety
        .iter()
        .find(|s| s.robot == "camera_arm")
        .unwrap()
        .state;
    println!(
        "sink_igtl_image images={} frames_published={} max_voxel_off_ray_mm={worst_mm:e} statuses={:?}",
        images.len(),
        frames.len(),
        st.iter().map(|s| s.2.as_str()).collect::<Vec<_>>()
    );
    assert!(worst_mm < 1e-3, "{worst_mm} mm");
    assert!(!st.is_empty(), "no STATUS received");
    let (code, subcode, name, message) = st.last().unwrap();
    assert_eq!(name, last_state.name(), "{message}");
    assert_eq!(*subcode, i64::from(last_state.code()));
    // The specification's codes: 1 OK, 13 not ready, 14 manual mode, 2 error.
    let want = match name.as_str() {
        "READY" | "ENGAGED" => 1,
        "IDLE" => 13,
        "HOLD" => 14,
        _ => 2,
    };
    assert_eq!(*code, want, "{name}");
    assert!(message.starts_with("camera_arm: "), "{message}");
    assert!(st.iter().any(|s| s.2 == "ENGAGED" && s.0 == 1), "{st:?}");
}

/// `image` and `safety` take any type (they are optional, and an unbound
/// typed input is a workspace error): bound to the wrong messages — the
/// arm's JointState and the surgeon's CameraCommand — the sink sends no
/// IMAGE and no STATUS, counts every refused frame, and the run goes on
/// as without it.
#[test]
fn sink_igtl_refuses_and_counts_what_is_not_an_image_or_a_state() {
    let _ = trocar_integration_tests::plugins::built_plugins_dir();
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-wrong-types");
    // Nobody listens there: the sink keeps trying, the loop never waits.
    let wrong = workspace_with(
        &dir,
        "wrong",
        &format!(
            r#"
[[instances]]
name = "navigation"
plugin = "sink-igtl"
robot = "camera_arm"
[instances.config]
connect = "127.0.0.1:{}"

[[bindings]]
from = "camera_arm_driver/joint_state"
to = "navigation/joint_state"
[[bindings]]
from = "camera_arm_driver/joint_state"
to = "navigation/image"
[[bindings]]
from = "surgeon/camera_command"
to = "navigation/safety"
"#,
            free_port()
        ),
    );
    let plain = workspace_with(&dir, "plain", "");
    let run = |name: &str, file: &std::path::Path| {
        let ws = Workspace::load(file).unwrap_or_else(|p| panic!("{p}"));
        let run_dir = dir.join(name);
        prepare(check(ws).unwrap_or_else(|p| panic!("{p}")), &run_dir)
            .unwrap_or_else(|p| panic!("{p}"))
            .run(&RunOptions::new(run_dir), |_| {})
    };
    let with = run("wrong", &wrong);
    let without = run("plain", &plain);
    assert!(with.faults.is_empty(), "{:?}", with.faults);
    let m: std::collections::BTreeMap<&str, f64> =
        with.metrics["trocar/lwa3-camera/navigation/status"]
            .iter()
            .map(|(k, v)| (k.as_str(), *v))
            .collect();
    println!("sink_igtl_wrong_types {m:?} cycles={}", with.cycles);
    assert_eq!(m["images"], 0.0);
    assert_eq!(m["statuses"], 0.0);
    // Every cycle's JointState arrived on `image` and was refused.
    assert!(m["images_refused"] >= (with.cycles - 1) as f64, "{m:?}");
    let key = "trocar/lwa3-camera/tracker/metrics";
    assert_eq!(with.metrics[key], without.metrics[key], "the run changed");
    assert_eq!(with.safety[0].state, without.safety[0].state);
}

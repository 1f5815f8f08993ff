//! The `trocar` binary and its logs: the MCAP read back by the reference
//! reader, signals (SIGTERM closes the log, SIGKILL leaves it readable),
//! `trocar report`, `trocar replay`, and a 1 kHz loop's logger.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::process::Command;

mod common;
use common::{
    error_line, mcap_check, only_run_dir, python, repo, run_main_quietly, run_quietly, trocar,
};

#[test]
fn the_mcap_log_reads_back_with_the_reference_reader() {
    let runs = std::env::temp_dir().join(format!("trocar-mcap-runs-{}", std::process::id()));
    let out = trocar(&[
        "run",
        "workspaces/lwa3-camera.toml",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = mcap_check(&only_run_dir(&runs).join("run.mcap"), "valid");
    let ch = &v["channels"];
    let key = |i: &str, p: &str| format!("trocar/lwa3-camera/{i}/{p}");
    // One message per cycle for 100 cycles; the controller starts one cycle
    // late (it waits for the first joint state).
    assert_eq!(ch[key("camera_arm_driver", "joint_state")], 100);
    assert_eq!(ch[key("surgeon", "camera_command")], 100);
    assert_eq!(ch[key("tracker", "metrics")], 100);
    // What the driver got, from the supervisor (a controller's actuator
    // output feeds nothing but its supervisor).
    assert_eq!(ch[key("supervisor", "camera_arm_joint_command")], 99);
    assert_eq!(ch[key("camera_controller", "metrics")], 99);
    // The arm for Foxglove: one FrameTransforms and one named JointStates
    // per joint state; on /scene its body (once a second of run time: each
    // cycle at 1 Hz) and its RCM error line (each cycle).
    assert_eq!(ch["/tf"], 100);
    assert_eq!(ch["/camera_arm/joint_states"], 100);
    assert_eq!(ch["/scene"], 200);
    // The endoscope: a frame per cycle (its 30 Hz is faster than the 1 Hz
    // loop), each with its calibration.
    assert_eq!(ch[key("endoscope", "image")], 100);
    assert_eq!(
        ch[format!("{}/calibration", key("endoscope", "image"))],
        100
    );
    // Both transitions (IDLE → READY → ENGAGED in one cycle), and each on
    // /log for Foxglove's Log panel; no plugin logged a line.
    assert_eq!(ch[key("supervisor", "events")], 2);
    assert_eq!(ch["/log"], 2);
    assert_eq!(ch.as_object().unwrap().len(), 12);
    assert_eq!(v["encodings"], serde_json::json!(["json"]));
    assert_eq!(v["schema_encodings"], serde_json::json!(["jsonschema"]));
    assert_eq!(
        v["schemas"],
        serde_json::json!([
            "foxglove.CameraCalibration",
            "foxglove.CompressedImage",
            "foxglove.FrameTransforms",
            "foxglove.JointStates",
            "foxglove.Log",
            "foxglove.SceneUpdate",
            "trocar.CameraCommand",
            "trocar.Event",
            "trocar.JointCommand",
            "trocar.JointState",
            "trocar.Metrics"
        ])
    );
    let tf = v["last"]["/tf"]["transforms"].as_array().unwrap();
    let ids: Vec<&str> = tf
        .iter()
        .map(|t| t["child_frame_id"].as_str().unwrap())
        .collect();
    assert_eq!(
        ids.len(),
        7 + 4,
        "base, 7 links, effector, camera, rcm: {ids:?}"
    );
    assert!(ids.contains(&"camera_arm/rcm") && ids.contains(&"camera_arm/link7"));
    // The RCM frame is the effector's at the start: the trocar point.
    let rcm = tf
        .iter()
        .find(|t| t["child_frame_id"] == "camera_arm/rcm")
        .unwrap();
    assert!(
        (rcm["translation"]["x"].as_f64().unwrap() - 0.552_912).abs() < 1e-5,
        "{rcm}"
    );
    // A frame tree, not a fan: world → base → link1 → … → link7 →
    // effector, and the RCM in the room; composed along the tree, the
    // effector is where the kinematics put it for the last joint state.
    let parent = |c: &str| -> String {
        let t = tf.iter().find(|t| t["child_frame_id"] == c).unwrap();
        t["parent_frame_id"].as_str().unwrap().to_string()
    };
    assert_eq!(parent("camera_arm/base"), "world");
    assert_eq!(parent("camera_arm/rcm"), "world");
    assert_eq!(parent("camera_arm/link1"), "camera_arm/base");
    for i in 2..=7 {
        assert_eq!(
            parent(&format!("camera_arm/link{i}")),
            format!("camera_arm/link{}", i - 1)
        );
    }
    assert_eq!(parent("camera_arm/effector"), "camera_arm/link7");
    let pose = |t: &serde_json::Value| {
        let f = |o: &str, k: &str| t[o][k].as_f64().unwrap();
        trocar_dq::UnitDualQuaternion::from_rotation_translation(
            trocar_dq::Quaternion::new(
                f("rotation", "w"),
                f("rotation", "x"),
                f("rotation", "y"),
                f("rotation", "z"),
            ),
            [
                f("translation", "x"),
                f("translation", "y"),
                f("translation", "z"),
            ],
        )
    };
    let mut x = trocar_dq::UnitDualQuaternion::IDENTITY;
    let mut frame = "camera_arm/effector".to_string();
    while frame != "world" {
        let t = tf
            .iter()
            .find(|t| t["child_frame_id"] == frame.as_str())
            .unwrap();
        x = pose(t) * x;
        frame = parent(&frame);
    }
    let q: Vec<f64> = v["last"][key("camera_arm_driver", "joint_state")]["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_f64().unwrap())
        .collect();
    let chain = trocar_kinematics::load_robot(
        &repo().join("workspaces/robots/schunk-lwa3-endoscope.toml"),
        None,
        None,
    )
    .unwrap();
    let want = chain.fkm(&q).unwrap();
    let d: f64 = (0..3)
        .map(|i| (x.translation()[i] - want.translation()[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    println!("tf tree: composed effector {d:e} m from the kinematics' at the last state");
    assert!(d < 1e-9, "{d}");
    assert!(x.approx_eq_pose(&want, 1e-9));
    let att: Vec<String> = v["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap().to_string())
        .collect();
    assert!(
        att.iter().any(|a| a.ends_with("lwa3-camera.toml"))
            && att
                .iter()
                .any(|a| a.ends_with("schunk-lwa3-endoscope.toml")),
        "{att:?}"
    );
    assert_eq!(v["metadata"]["trocar.run"]["workspace"], "lwa3-camera");
    // The stored summary is the run's: the §3.3 N = 5 maximum RCM error.
    let rcm = v["last"][key("tracker", "metrics")]["values"]["rcm_error_max_m"]
        .as_f64()
        .unwrap();
    assert!((rcm - 1.3099e-4).abs() < 1e-8, "{rcm}");
    let _ = std::fs::remove_dir_all(&runs);
}

fn spawn_live(runs: &std::path::Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args([
            "run",
            "workspaces/lwa3-camera-live.toml",
            "--duration",
            "30",
            "--runs-dir",
        ])
        .arg(runs)
        .current_dir(repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("trocar starts")
}

#[test]
fn sigterm_closes_the_log_properly_and_sigkill_leaves_it_recoverable() {
    for (signal, runs) in [("-TERM", "term"), ("-KILL", "kill")] {
        let runs =
            std::env::temp_dir().join(format!("trocar-signal-{runs}-{}", std::process::id()));
        let child = spawn_live(&runs);
        std::thread::sleep(std::time::Duration::from_millis(1500));
        let status = Command::new("kill")
            .arg(signal)
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(status.success());
        let out = child.wait_with_output().unwrap();
        let file = only_run_dir(&runs).join("run.mcap");
        if signal == "-TERM" {
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success() && stdout.contains("stopped by a signal"),
                "{stdout}"
            );
            let v = mcap_check(&file, "valid");
            let n = v["channels"]["trocar/lwa3-camera-live/camera_arm_driver/joint_state"]
                .as_u64()
                .unwrap();
            assert!((50..3000).contains(&n), "about 1.5 s at 100 Hz: {n}");
        } else {
            assert!(!out.status.success());
            // The docs' reader recipe reads the killed run's messages, and
            // its CSV files hold as much (flushed every 25 cycles).
            let topic = "trocar/lwa3-camera-live/camera_arm_driver/joint_state";
            let r = Command::new(python())
                .arg(repo().join("examples/python/read_log.py"))
                .arg(&file)
                .arg(topic)
                .output()
                .unwrap();
            assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
            let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
            let in_mcap = v["topics"][topic].as_u64().unwrap_or(0);
            let csv = std::fs::read_to_string(
                only_run_dir(&runs).join("camera_arm_driver.joint_state.csv"),
            )
            .unwrap_or_default();
            let in_csv = csv.lines().count().saturating_sub(1) as u64;
            println!(
                "sigkill: read_log.py read {} messages ({in_mcap} joint states); the CSV has {in_csv} rows",
                v["messages"]
            );
            assert!(v["messages"].as_u64().unwrap() > 100, "{v}");
            assert!(in_csv + 25 >= in_mcap, "CSV {in_csv} rows, MCAP {in_mcap}");
        }
        let _ = std::fs::remove_dir_all(&runs);
    }
}

#[test]
fn report_draws_a_run_and_refuses_what_is_not_one() {
    let (runs, mcap) = run_main_quietly("report");
    let plots = runs.join("report");
    let out = trocar(&[
        "report",
        mcap.to_str().unwrap(),
        "-o",
        plots.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "rcm-and-tracking-error.png",
        "tip-path.png",
        "joints-camera_arm_driver.joint_state.png",
        "frames-endoscope.image.png",
        "room.png",
    ] {
        let b = std::fs::read(plots.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(&b[..4], b"\x89PNG", "{f}");
    }
    // Not an MCAP, a truncated one, a foreign one, a future one.
    let e = error_line(&["report", "Cargo.toml", "-o", plots.to_str().unwrap()]);
    assert!(
        e.contains("Cargo.toml") && e.contains("not a readable MCAP"),
        "{e}"
    );
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = runs.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = error_line(&[
        "report",
        cut.to_str().unwrap(),
        "-o",
        plots.to_str().unwrap(),
    ]);
    assert!(
        e.contains("cut.mcap") && e.contains("not a readable MCAP"),
        "{e}"
    );
    for (kind, what) in [
        ("foreign", "not a trocar log"),
        ("future", "this build reads logs of trocar 0.x"),
    ] {
        let f = runs.join(format!("{kind}.mcap"));
        let st = Command::new(python())
            .arg(repo().join("tests/python/mcap_make.py"))
            .arg(&f)
            .arg(kind)
            .status()
            .unwrap();
        assert!(st.success());
        let e = error_line(&["report", f.to_str().unwrap(), "-o", plots.to_str().unwrap()]);
        assert!(e.contains(what), "{kind}: {e}");
    }
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn replay_reproduces_a_run_bit_for_bit_and_a_changed_controller_differs() {
    let (runs, mcap) = run_main_quietly("replay");
    let m = mcap.to_str().unwrap();
    let out = trocar(&[
        "replay",
        m,
        "--strict",
        "--out",
        runs.join("r1").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        // 398 + the supervisor's two transitions, each logged (they go out
        // one a cycle, so that the logger sees both), + the endoscope's 100
        // frames, pixel for pixel.
        stdout.contains("500 messages compared, mismatches = 0"),
        "{stdout}"
    );
    let out = trocar(&[
        "replay",
        m,
        "--set",
        "camera_controller.interpolation_points=0",
        "--out",
        runs.join("r2").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let n: usize = stdout
        .rsplit("mismatches = ")
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(
        n > 100,
        "a different controller gives different outputs: {stdout}"
    );
    let out = trocar(&[
        "replay",
        m,
        "--strict",
        "--set",
        "camera_controller.gain=0.2",
        "--out",
        runs.join("r3").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "--strict fails on mismatches");
    assert!(String::from_utf8_lossy(&out.stderr).contains("differ from the log"));
    let e = error_line(&["replay", "Cargo.toml"]);
    assert!(e.contains("not a readable MCAP"), "{e}");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn the_logger_keeps_up_with_a_1khz_loop() {
    let dir = std::env::temp_dir().join(format!("trocar-1khz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(repo().join("workspaces/lwa3-camera-live.toml"))
        .unwrap()
        .replace(
            "model = \"robots/",
            &format!("model = \"{}/", repo().join("workspaces/robots").display()),
        )
        .replace("rate_hz = 100.0", "rate_hz = 1000.0")
        .replace("gain = 30.0", "gain = 300.0");
    let ws = dir.join("ws.toml");
    std::fs::write(&ws, text).unwrap();
    let out = trocar(&[
        "run",
        ws.to_str().unwrap(),
        "--duration",
        "2",
        "--runs-dir",
        dir.join("runs").to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 2000 cycles × 5 bound ports, none dropped.
    let v = mcap_check(&only_run_dir(&dir.join("runs")).join("run.mcap"), "valid");
    let total: u64 = v["channels"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert!(total >= 9990, "{total} messages logged");
    assert!(
        stdout.contains("mcap_dropped")
            && stdout.contains("mcap_dropped                   0.000000"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The MCAP's chunks are compressed (zstd): the main job's log, run long
/// enough for chunks to dominate (3000 cycles), is over 4× smaller than
/// with `compression = "none"`, and reads back with the same messages.
#[test]
fn the_compressed_log_is_4x_smaller_with_the_same_messages() {
    let dir = std::env::temp_dir().join(format!("trocar-zstd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let robots = repo().join("workspaces/robots");
    // The content of the log before the endoscope image: one frame only.
    let text = std::fs::read_to_string(repo().join("workspaces/lwa3-camera.toml"))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()))
        .replace("width = 320", "rate_hz = 0.0001\nwidth = 320");
    assert!(text.contains("rate_hz = 0.0001"));
    let plain = text.replace(
        "frames_from = \"in0\"",
        "frames_from = \"in0\"\ncompression = \"none\"",
    );
    assert_ne!(plain, text);
    let mut size = Vec::new();
    let mut read = Vec::new();
    for (tag, t) in [("zstd", &text), ("none", &plain)] {
        let ws = dir.join(format!("{tag}.toml"));
        std::fs::write(&ws, t).unwrap();
        let mcap = run_quietly(
            ws.to_str().unwrap(),
            &dir.join(tag),
            &["--duration", "3000"],
        );
        size.push(std::fs::metadata(&mcap).unwrap().len());
        read.push(mcap_check(&mcap, "valid"));
    }
    let ratio = size[1] as f64 / size[0] as f64;
    println!(
        "mcap size: zstd {} B, none {} B, ratio {ratio:.2}",
        size[0], size[1]
    );
    assert_eq!(
        read[0]["channels"], read[1]["channels"],
        "the same messages"
    );
    assert_eq!(read[0]["last"], read[1]["last"]);
    assert_eq!(
        read[0]["channels"]["trocar/lwa3-camera/camera_arm_driver/joint_state"],
        3000
    );
    assert!(ratio >= 4.0, "{ratio}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn info_tells_what_a_log_holds_as_the_reference_reader_reads_it() {
    let (runs, mcap) = run_main_quietly("info");
    let json = |file: &std::path::Path| -> serde_json::Value {
        let out = trocar(&["info", file.to_str().unwrap(), "--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("JSON")
    };
    // A closed log: from its summary, every channel counted as the PyPI
    // reader counts it; 100 cycles of the 1 Hz loop span 99 s.
    let i = json(&mcap);
    let reference = mcap_check(&mcap, "valid");
    assert_eq!(i["summary"], true);
    assert_eq!(i["profile"], "trocar");
    assert_eq!(i["metadata"]["trocar.run"]["workspace"], "lwa3-camera");
    assert_eq!(i["metadata"]["trocar.clock"]["clock"], "simulated");
    assert!(
        (i["duration_s"].as_f64().unwrap() - 99.0).abs() < 1e-9,
        "{i}"
    );
    assert!(
        i["compression"]
            .as_array()
            .unwrap()
            .contains(&"zstd".into())
    );
    assert!(i["compression_ratio"].as_f64().unwrap() > 2.0, "{i}");
    let channels = i["channels"].as_array().unwrap();
    let expected = reference["channels"].as_object().unwrap();
    assert_eq!(channels.len(), expected.len());
    let mut total = 0;
    for c in channels {
        let topic = c["topic"].as_str().unwrap();
        assert_eq!(c["messages"], expected[topic], "{topic}");
        total += c["messages"].as_u64().unwrap();
    }
    assert_eq!(i["messages"], total);
    let joints = channels
        .iter()
        .find(|c| c["topic"] == "/camera_arm/joint_states")
        .unwrap();
    assert_eq!(joints["schema"], "foxglove.JointStates");
    assert!((joints["rate_hz"].as_f64().unwrap() - 100.0 / 99.0).abs() < 1e-9);
    assert_eq!(
        i["attachments"].as_array().unwrap().len(),
        reference["attachments"].as_array().unwrap().len()
    );
    // The table names the workspace and every channel.
    let out = trocar(&["info", mcap.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("lwa3-camera") && text.contains("zstd"),
        "{text}"
    );
    for topic in expected.keys() {
        assert!(text.contains(topic.as_str()), "{topic} missing:\n{text}");
    }
    // A log cut short (a killed run): read through, as many messages as the
    // docs' reader recipe finds, and said so.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = runs.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let i = json(&cut);
    let r = Command::new(python())
        .arg(repo().join("examples/python/read_log.py"))
        .arg(&cut)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(i["summary"], false);
    assert_eq!(i["messages"], v["messages"], "{i}");
    assert!(i["messages"].as_u64().unwrap() < total);
    let out = trocar(&["info", cut.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("summary:      none"));
    // Not an MCAP: one error line, nothing printed.
    let e = error_line(&["info", "Cargo.toml"]);
    assert!(
        e.contains("Cargo.toml") && e.contains("not a readable MCAP"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&runs);
}

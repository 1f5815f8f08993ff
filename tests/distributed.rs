//! One workspace across real processes on loopback, over Zenoh: the same
//! results as one process, the robot holding when a node is killed, no jump
//! when a controller comes back, a Python `eclipse-zenoh` client commanding
//! the arm, and malformed network input dropped and counted. Each test
//! prints its figure on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::process::{Command, Stdio};
use std::time::Duration;

use trocar_integration_tests::plugins::{free_port, temp_dir};
use trocar_integration_tests::{python, repo_root};

use trocar_integration_tests::nodes::*;

/// The main camera workspace split over three processes (console;
/// controller; robot with driver, tracker and logger) gives the tracker
/// results of the single-process run within 1 µm.
#[test]
fn three_processes_give_the_single_process_results() {
    let _serial = serial();
    let dir = temp_dir("dist-three");
    let reference = single_process(&dir, &TRACKED);
    let (pr, pc) = (free_port(), free_port());
    let robot = node(&dir, "robot", &["robot"], Some(pr), &[], 4.0);
    let ctrl = node(&dir, "controller", &["controller"], Some(pc), &[pr], 4.0);
    let console = node(&dir, "console", &["console"], None, &[pr, pc], 4.0);
    let out = finish(robot, &dir, "robot");
    finish(ctrl, &dir, "controller");
    finish(console, &dir, "console");
    let got = tracker_last(&run_dir(&dir, "robot"), &TRACKED);
    let diff = reference
        .iter()
        .zip(&got)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "three_nodes_vs_single tracked={TRACKED:?} single={reference:?} distributed={got:?} max_diff_m={diff:.3e} tolerance_m=1e-6"
    );
    assert!(diff <= 1e-6, "{diff}\n{out}");
    assert!(out.contains("messages received"), "{out}");
}

/// kill -9 of the console mid-run: the robot holds within the stale period
/// plus one cycle of the last message it got from the console, never moves
/// afterwards, and its logs stay complete and readable.
#[test]
fn killing_the_console_holds_the_robot() {
    let _serial = serial();
    let dir = temp_dir("dist-kill-console");
    let (pr, pc) = (free_port(), free_port());
    let robot = node(&dir, "robot", &["robot"], Some(pr), &[], 5.0);
    let ctrl = node(&dir, "controller", &["controller"], Some(pc), &[pr], 5.0);
    let mut console = node(&dir, "console", &["console"], None, &[pr, pc], 5.0);
    wait_for_line(&dir, "robot", "every node is up");
    std::thread::sleep(Duration::from_millis(1500));
    console.kill().unwrap(); // SIGKILL
    let _ = console.wait();
    let out = finish(robot, &dir, "robot");
    finish(ctrl, &dir, "controller");
    let run = run_dir(&dir, "robot");
    let t = transitions(&run);
    let (t_hold, why) = t
        .iter()
        .find(|(_, r)| r.contains("ENGAGED → HOLD"))
        .unwrap_or_else(|| panic!("no hold: {t:?}\n{out}"))
        .clone();
    // "… surgeon is lost (…; its last message 21.3 ms ago)" or
    // "… no fresh …/surgeon/camera_command for 60 ms …"
    let ms: f64 = why
        .split_whitespace()
        .zip(why.split_whitespace().skip(1))
        .find(|(_, u)| u.starts_with("ms"))
        .map(|(n, _)| n.parse().unwrap())
        .unwrap();
    assert!(why.contains("surgeon"), "{why}");
    let states = joint_states(&run);
    let after = max_motion_after(&states, t_hold, f64::INFINITY);
    let before = max_motion_after(&states, 0.0, t_hold);
    println!(
        "console_kill_to_hold_ms={ms:.1} bound_ms=70 (stale 50 + one 20 ms cycle) cause=\"{}\" motion_after_hold_rad={after:e} states_logged={}",
        if why.contains("liveliness") {
            "liveliness"
        } else {
            "stale"
        },
        states.len()
    );
    assert!(before > 0.1, "the arm moved before the kill");
    assert!(ms <= 70.0, "{why}");
    assert_eq!(after, 0.0, "no motion after HOLD");
    // The logs are complete: one state per cycle, and the MCAP reads.
    assert!(states.len() >= 249, "{} states", states.len());
    let log = trocar_experiments::report::read_log(&run.join("run.mcap")).unwrap();
    assert!(log.topics.len() >= 5, "{:?}", log.topics.keys());
}

/// kill -9 of the controller, then a new controller process: the robot
/// holds, the new controller keeps the trocar of the workspace, and after
/// an explicit `trocar safety engage` the arm resumes without a jump.
#[test]
fn a_restarted_controller_resumes_without_a_jump_after_engage() {
    let _serial = serial();
    let dir = temp_dir("dist-restart");
    let (pr, pc, pc2) = (free_port(), free_port(), free_port());
    let robot = node(&dir, "robot", &["robot"], Some(pr), &[], 9.0);
    let console = node(&dir, "console", &["console"], None, &[pr, pc, pc2], 9.0);
    let mut ctrl = node(&dir, "controller", &["controller"], Some(pc), &[pr], 9.0);
    wait_for_line(&dir, "robot", "every node is up");
    // Kill the controller once the step is done (about 2 s; across the
    // network each command acts one cycle later than in one process).
    let waited = wait_until_still(&dir, "robot", Duration::from_secs(6));
    println!("controller_restart arm_still_after_s={waited:.2}");
    ctrl.kill().unwrap();
    let _ = ctrl.wait();
    std::thread::sleep(Duration::from_millis(1000));
    let ctrl2 = node(&dir, "controller2", &["controller"], Some(pc2), &[pr], 4.0);
    wait_for_line(&dir, "controller2", "every node is up");
    std::thread::sleep(Duration::from_millis(500));
    let engage = Command::new(trocar())
        .args([
            "safety",
            "engage",
            "--insecure",
            "--workspace",
            NAME,
            "--connect",
            &ep(pr),
        ])
        .output()
        .unwrap();
    assert!(
        engage.status.success(),
        "{}",
        String::from_utf8_lossy(&engage.stderr)
    );
    std::thread::sleep(Duration::from_millis(1000));
    let estop = Command::new(trocar())
        .args([
            "safety",
            "estop",
            "--insecure",
            "--workspace",
            NAME,
            "--connect",
            &ep(pr),
        ])
        .output()
        .unwrap();
    assert!(
        estop.status.success(),
        "{}",
        String::from_utf8_lossy(&estop.stderr)
    );
    let out = finish(robot, &dir, "robot");
    finish(console, &dir, "console");
    finish(ctrl2, &dir, "controller2");
    let run = run_dir(&dir, "robot");
    let t = transitions(&run);
    let hold = t
        .iter()
        .find(|(_, r)| r.contains("ENGAGED → HOLD"))
        .unwrap_or_else(|| panic!("{t:?}\n{out}"));
    let back = t
        .iter()
        .find(|(_, r)| r.contains("HOLD → ENGAGED") && r.contains("trocar safety"))
        .unwrap_or_else(|| panic!("no engage: {t:?}\n{out}"));
    assert!(hold.1.contains("camera_controller"), "{hold:?}");
    let states = joint_states(&run);
    let held = max_motion_after(&states, hold.0, back.0);
    let after = max_motion_after(&states, back.0, f64::INFINITY);
    let largest = largest_step(&states);
    println!(
        "controller_restart hold_at_s={:.3} engage_at_s={:.3} motion_while_held_rad={held:e} motion_after_engage_rad={after:.3e} largest_step_rad={largest:.4} speed_limit_step_rad=0.016",
        hold.0, back.0
    );
    let fault = t
        .iter()
        .find(|(_, r)| r.contains("ENGAGED → FAULT") && r.contains("e-stop from trocar safety"))
        .unwrap_or_else(|| panic!("no e-stop over the network: {t:?}"));
    let after_estop = max_motion_after(&states, fault.0, f64::INFINITY);
    println!(
        "network_estop fault_at_s={:.3} motion_after_rad={after_estop:e}",
        fault.0
    );
    assert_eq!(after_estop, 0.0);
    assert_eq!(held, 0.0);
    assert!(after < 1e-3, "resumed with a jump: {after}");
    assert!(largest <= 0.8 / 50.0 * (1.0 + 1e-9));
    assert!(out.contains(" 0 refused,"), "{out}");
}

/// A Python program with only the PyPI package `eclipse-zenoh` stands in for
/// the console: it decodes the arm's JointState, and its CameraCommand
/// moves the simulated arm to the single-process result; the malformed
/// messages it sends alongside are dropped and counted, never applied.
#[test]
fn a_python_zenoh_client_commands_the_arm_and_its_garbage_is_dropped() {
    let _serial = serial();
    let dir = temp_dir("dist-python");
    let reference = single_process(&dir, &TRACKED[1..]);
    let pr = free_port();
    let trocar_side = node(&dir, "robot", &["robot", "controller"], Some(pr), &[], 7.0);
    let client = Command::new(python())
        .arg(repo_root().join("examples/python/zenoh_client.py"))
        .args(["--connect", &ep(pr), "--seconds", "4", "--garbage"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert!(
        client.status.success(),
        "the client failed (pip install -r tests/requirements.txt installs eclipse-zenoh):\n{}",
        String::from_utf8_lossy(&client.stderr)
    );
    let out = finish(trocar_side, &dir, "robot");
    let v: serde_json::Value = serde_json::from_slice(&client.stdout).unwrap();
    let first: Vec<f64> = v["first"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let last: Vec<f64> = v["last"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(
        first,
        [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0],
        "decoded the initial JointState"
    );
    let moved = first
        .iter()
        .zip(&last)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let got = tracker_last(&run_dir(&dir, "robot"), &TRACKED[1..]);
    let diff = reference
        .iter()
        .zip(&got)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let garbage = v["garbage_sent"].as_u64().unwrap();
    let dropped: u64 = out
        .lines()
        .find(|l| l.contains("surgeon/camera_command:") && l.contains("dropped"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    println!(
        "python_client states_received={} moved_rad={moved:.3} tip_vs_single_max_diff_m={diff:.3e} garbage_sent={garbage} dropped={dropped}",
        v["states"]
    );
    assert!(moved > 0.3, "the command moved the arm");
    assert!(diff <= 1e-6, "{got:?} vs {reference:?}");
    assert!(garbage > 100);
    assert_eq!(
        dropped, garbage,
        "every malformed message dropped and counted:\n{out}"
    );
    assert!(out.contains(" 0 refused,"), "{out}");
}

/// A node that never appears is a clear, timed error, not a hang.
#[test]
fn a_missing_node_is_a_clear_error() {
    let _serial = serial();
    let dir = temp_dir("dist-missing");
    let out = Command::new(trocar())
        .arg("run")
        .arg(repo_root().join(WS))
        .args([
            "--bus",
            "zenoh",
            "--insecure",
            "--node",
            "robot",
            "--wait",
            "1",
            "--listen",
            &ep(free_port()),
            "--runs-dir",
        ])
        .arg(dir.join("r"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("nodes [\"console\", \"controller\"] did not appear within 1 s"),
        "{err}"
    );
    let out = Command::new(trocar())
        .arg("run")
        .arg(repo_root().join(WS))
        .args([
            "--bus",
            "zenoh",
            "--insecure",
            "--node",
            "operating-table",
            "--wait",
            "1",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "no instance is placed on node `operating-table` (nodes: console, controller, robot)"
        ),
        "{err}"
    );
}

/// `trocar topics` and `trocar echo` join a running three-node workspace
/// as a fourth process: the keys with their types and rates, and the
/// driver's joint states decoded; neither changes the run.
#[test]
fn topics_and_echo_look_at_a_running_workspace() {
    let _serial = serial();
    let dir = temp_dir("dist-introspect");
    let (pr, pc) = (free_port(), free_port());
    let robot = node(&dir, "robot", &["robot"], Some(pr), &[], 8.0);
    let ctrl = node(&dir, "controller", &["controller"], Some(pc), &[pr], 8.0);
    let console = node(&dir, "console", &["console"], None, &[pr, pc], 8.0);
    wait_for_line(&dir, "robot", "every node is up");
    let look = |args: &[&str]| {
        let out = Command::new(trocar())
            .args(args)
            .args([
                "--workspace",
                NAME,
                "--insecure",
                "--connect",
                &ep(pr),
                "--connect",
                &ep(pc),
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let topics: serde_json::Value =
        serde_json::from_str(&look(&["topics", "--duration", "1.5", "--json"])).unwrap();
    let keys = topics["keys"].as_array().unwrap();
    let key = |k: &str| {
        keys.iter()
            .find(|e| e["key"] == format!("trocar/{NAME}/{k}"))
            .unwrap_or_else(|| panic!("{k} not listed: {topics}"))
    };
    let js = key("camera_arm_driver/joint_state");
    assert_eq!(js["type"], "JointState");
    let rate = js["rate_hz"].as_f64().unwrap();
    // The workspace runs at 50 Hz on the wall clock: some messages came,
    // and never more than the loop makes (a loaded machine may make fewer).
    assert!(rate > 0.0 && rate <= 60.0, "{rate} Hz");
    assert_eq!(key("surgeon/camera_command")["type"], "CameraCommand");
    let lines = look(&[
        "echo",
        "camera_arm_driver/joint_state",
        "--count",
        "3",
        "--duration",
        "10",
        "--json",
    ]);
    let msgs: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(msgs.len(), 3, "{lines}");
    for m in &msgs {
        assert_eq!(m["type"], "JointState");
        assert_eq!(m["message"]["position"].as_array().unwrap().len(), 7, "{m}");
    }
    let t: Vec<u64> = msgs
        .iter()
        .map(|m| m["message"]["time_ns"].as_u64().unwrap())
        .collect();
    assert!(t[0] < t[1] && t[1] < t[2], "in order: {t:?}");
    println!(
        "introspect keys={} joint_state_rate_hz={rate:.1} echoed={}",
        keys.len(),
        msgs.len()
    );
    // Looking changed nothing: the run ends as it does unobserved.
    finish(robot, &dir, "robot");
    finish(ctrl, &dir, "controller");
    finish(console, &dir, "console");
    // A key of no workspace: nothing arrives, said so, exit 1.
    let out = Command::new(trocar())
        .args([
            "echo",
            "trocar/no-such-ws/x/y",
            "--duration",
            "0.5",
            "--insecure",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("nothing decodable on trocar/no-such-ws/x/y")
    );
}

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

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use trocar_integration_tests::plugins::{built_plugins_dir, free_port, temp_dir};
use trocar_integration_tests::{python, repo_root};

const WS: &str = "workspaces/lwa3-camera-3nodes.toml";

/// One multi-process test at a time: each starts three or more `trocar`
/// processes on the wall clock, and several at once on two cores starve
/// them into stale-command holds (the supervisor doing its job, but not
/// what these tests measure).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
const NAME: &str = "lwa3-camera-3nodes";

fn trocar() -> PathBuf {
    let p = built_plugins_dir().join("trocar");
    assert!(
        p.is_file(),
        "build the CLI first: cargo build --release --workspace"
    );
    p
}

fn ep(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Starts `trocar run WS --bus zenoh` for `nodes`, its output in `dir/<tag>.out`.
fn node(
    dir: &Path,
    tag: &str,
    nodes: &[&str],
    listen: Option<u16>,
    connect: &[u16],
    duration: f64,
) -> Child {
    let mut c = Command::new(trocar());
    c.arg("run")
        .arg(repo_root().join(WS))
        .args(["--bus", "zenoh", "-q", "--duration", &duration.to_string()])
        .arg("--runs-dir")
        .arg(dir.join(tag));
    for n in nodes {
        c.args(["--node", n]);
    }
    if let Some(p) = listen {
        c.args(["--listen", &ep(p)]);
    }
    for p in connect {
        c.args(["--connect", &ep(*p)]);
    }
    let out = std::fs::File::create(dir.join(format!("{tag}.out"))).unwrap();
    c.stdout(out.try_clone().unwrap()).stderr(out);
    c.spawn().unwrap()
}

/// Waits (up to 60 s) until `dir/<tag>.out` has a line containing `text`.
fn wait_for_line(dir: &Path, tag: &str, text: &str) {
    let start = std::time::Instant::now();
    loop {
        let out = std::fs::read_to_string(dir.join(format!("{tag}.out"))).unwrap_or_default();
        if out.contains(text) {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{tag} never printed {text:?}:\n{out}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn finish(mut c: Child, dir: &Path, tag: &str) -> String {
    let status = c.wait().unwrap();
    let out = std::fs::read_to_string(dir.join(format!("{tag}.out"))).unwrap();
    assert!(status.success(), "{tag} failed:\n{out}");
    out
}

/// The single run directory under `dir/<tag>`.
fn run_dir(dir: &Path, tag: &str) -> PathBuf {
    let mut d: Vec<PathBuf> = std::fs::read_dir(dir.join(tag))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(d.len(), 1, "{d:?}");
    d.pop().unwrap()
}

/// A logger CSV: header names and rows.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let head = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (
        head,
        lines
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect(),
    )
}

fn column(head: &[String], name: &str) -> usize {
    head.iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {head:?}"))
}

/// The tracker's last values of `names`, from a run directory.
fn tracker_last(dir: &Path, names: &[&str]) -> Vec<f64> {
    let (head, rows) = csv(&dir.join("tracker.metrics.csv"));
    let last = rows.last().unwrap();
    names
        .iter()
        .map(|n| last[column(&head, n)].parse().unwrap())
        .collect()
}

/// Joint positions from the driver's logged states: `(time s, q)`.
fn joint_states(dir: &Path) -> Vec<(f64, Vec<f64>)> {
    let (_, rows) = csv(&dir.join("camera_arm_driver.joint_state.csv"));
    rows.iter()
        .map(|r| {
            let v: Vec<f64> = r.iter().map(|x| x.parse().unwrap()).collect();
            (v[0], v[1..8].to_vec())
        })
        .collect()
}

/// The supervisor's transitions from a run's events.csv: `(time s, text)`.
fn transitions(dir: &Path) -> Vec<(f64, String)> {
    std::fs::read_to_string(dir.join("events.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.contains(",supervisor/"))
        .map(|l| {
            let (t, rest) = l.split_once(',').unwrap();
            (t.parse().unwrap(), rest.to_string())
        })
        .collect()
}

fn max_motion_after(states: &[(f64, Vec<f64>)], t0: f64, t1: f64) -> f64 {
    let window: Vec<&Vec<f64>> = states
        .iter()
        .filter(|(t, _)| *t >= t0 && *t < t1)
        .map(|(_, q)| q)
        .collect();
    let Some(base) = window.first() else {
        return 0.0;
    };
    window
        .iter()
        .flat_map(|q| q.iter().zip(base.iter()).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

fn largest_step(states: &[(f64, Vec<f64>)]) -> f64 {
    states
        .windows(2)
        .flat_map(|w| w[0].1.iter().zip(&w[1].1).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// The tracker's last `names` of the workspace run in one process (on the
/// in-process bus, simulated clock), in `dir/single`.
fn single_process(dir: &Path, names: &[&str]) -> Vec<f64> {
    let single = Command::new(trocar())
        .arg("run")
        .arg(repo_root().join(WS))
        .args(["-q", "--runs-dir"])
        .arg(dir.join("single"))
        .output()
        .unwrap();
    assert!(
        single.status.success(),
        "{}",
        String::from_utf8_lossy(&single.stderr)
    );
    tracker_last(&run_dir(dir, "single"), names)
}

const TRACKED: [&str; 4] = ["rcm_error_max_m", "tip_x_m", "tip_y_m", "tip_z_m"];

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
    std::thread::sleep(Duration::from_millis(2000));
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
        .args(["safety", "estop", "--workspace", NAME, "--connect", &ep(pr)])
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
        .args(["--bus", "zenoh", "--node", "operating-table", "--wait", "1"])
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

/// Runs the three nodes on TLS with the role certificates of
/// `scripts/make-test-certs.sh`, the robot with `robot_config`, while an
/// `intruder` certificate publishes joint commands on the controller's key.
/// Returns the robot's output and run directory, and how many it sent.
fn run_with_intruder(dir: &Path, certs: &Path, robot_config: &Path) -> (String, PathBuf, u64) {
    let (pr, pc, pk) = (free_port(), free_port(), free_port());
    let tls = |p: u16| format!("tls/localhost:{p}");
    let spawn =
        |tag: &str, node_name: &str, listen: Option<u16>, connect: &[u16], config: &Path| {
            let mut c = Command::new(trocar());
            c.arg("run")
                .arg(repo_root().join(WS))
                .args([
                    "--bus",
                    "zenoh",
                    "-q",
                    "--duration",
                    "6",
                    "--node",
                    node_name,
                ])
                .arg("--zenoh-config")
                .arg(config)
                .arg("--runs-dir")
                .arg(dir.join(tag));
            if let Some(p) = listen {
                c.args(["--listen", &tls(p)]);
            }
            for p in connect {
                c.args(["--connect", &tls(*p)]);
            }
            let out = std::fs::File::create(dir.join(format!("{tag}.out"))).unwrap();
            c.stdout(out.try_clone().unwrap()).stderr(out);
            c.spawn().unwrap()
        };
    let robot = spawn("robot", "robot", Some(pr), &[], robot_config);
    let ctrl = spawn(
        "controller",
        "controller",
        Some(pc),
        &[pr],
        &certs.join("controller.json5"),
    );
    // Every node listens on TLS only: a plain TCP listener anywhere would
    // let a link without a certificate in (see workspaces/zenoh/robot-acl.json5).
    let console = spawn(
        "console",
        "console",
        Some(pk),
        &[pr, pc],
        &certs.join("console.json5"),
    );
    wait_for_line(dir, "robot", "every node is up");
    std::thread::sleep(Duration::from_millis(1000));
    let intruder = Command::new(python())
        .arg(repo_root().join("tests/python/zenoh_intruder.py"))
        .arg("--config")
        .arg(certs.join("intruder.json5"))
        .args(["--connect", &tls(pr), "--seconds", "2"])
        .args([
            "--key",
            &format!("trocar/{NAME}/camera_controller/joint_command"),
        ])
        .output()
        .unwrap();
    assert!(
        intruder.status.success(),
        "{}",
        String::from_utf8_lossy(&intruder.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&intruder.stdout).unwrap();
    let out = finish(robot, dir, "robot");
    finish(ctrl, dir, "controller");
    finish(console, dir, "console");
    (out, run_dir(dir, "robot"), v["sent"].as_u64().unwrap())
}

/// With the access-control example, a peer whose certificate is not the
/// controller's cannot move the robot (the run is the undisturbed one),
/// while the controller's commands do; with the same certificates and no
/// access control, the same intruder reaches the supervisor (which refuses
/// its step and holds) — so the test can tell the two apart.
#[test]
fn access_control_keeps_an_intruder_from_commanding_the_robot() {
    let _serial = serial();
    let dir = temp_dir("dist-acl");
    let certs = dir.join("certs");
    let status = Command::new(repo_root().join("scripts/make-test-certs.sh"))
        .arg(&certs)
        .arg(NAME)
        .status()
        .expect("openssl and bash are installed");
    assert!(status.success());
    let reference = single_process(&dir, &TRACKED[1..]);

    let guarded = dir.join("acl");
    std::fs::create_dir_all(&guarded).unwrap();
    let (mut out, mut run, mut sent) =
        run_with_intruder(&guarded, &certs, &certs.join("robot.json5"));
    // When the intruder's session joins, Zenoh sometimes reports the
    // controller's liveliness token gone for one cycle; the supervisor then
    // holds the arm (the safe answer, but not the undisturbed run this test
    // compares with). Seen once in five runs; the run is repeated once, and
    // says so.
    if out.contains("camera_controller is lost") {
        println!(
            "acl: a liveliness flap of camera_controller held the arm; repeating the run once"
        );
        let again = dir.join("acl-again");
        std::fs::create_dir_all(&again).unwrap();
        (out, run, sent) = run_with_intruder(&again, &certs, &certs.join("robot.json5"));
    }
    let got = tracker_last(&run, &TRACKED[1..]);
    let diff = reference
        .iter()
        .zip(&got)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let moved = {
        let s = joint_states(&run);
        max_motion_after(&s, 0.0, f64::INFINITY)
    };
    assert!(sent > 50, "the intruder published {sent}");
    assert!(out.contains(" 0 refused,"), "{out}");
    assert!(
        diff <= 1e-6,
        "the intruder changed the run: {got:?} vs {reference:?}"
    );
    assert!(moved > 0.3, "the controller moved the arm: {moved}");

    // The same certificates, the robot without access control.
    let open_cfg = certs.join("robot-open.json5");
    let template =
        std::fs::read_to_string(repo_root().join("workspaces/zenoh/peer-tls.json5")).unwrap();
    std::fs::write(
        &open_cfg,
        template
            .replace("@DIR@", &certs.display().to_string())
            .replace("@ROLE@", "robot"),
    )
    .unwrap();
    let open = dir.join("open");
    std::fs::create_dir_all(&open).unwrap();
    let (out_open, _, sent_open) = run_with_intruder(&open, &certs, &open_cfg);
    let reached = !out_open.contains(" 0 refused,") || out_open.contains("RCM error would be");
    println!(
        "acl intruder_sent={sent} with_acl: refused=0 tip_vs_single_max_diff_m={diff:.3e} arm_moved_rad={moved:.3}; without_acl: intruder_sent={sent_open} reached_the_supervisor={reached}"
    );
    assert!(
        reached,
        "without access control the intruder must reach the robot:\n{out_open}"
    );
}

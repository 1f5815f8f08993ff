//! The main workspace through the real plugins: deterministic, and the
//! same numbers as the library experiment.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::Path;

use trocar_experiments::rcm::{LWA3_START, interpolation};
use trocar_integration_tests::plugins::{built_plugins_dir, run_workspace, temp_dir};
use trocar_integration_tests::{repo_root, robot_file};
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare};

/// The rows of a logger CSV, header skipped.
fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Runs a shipped input-device workspace without faults; its report, run
/// directory and the `surgeon`'s camera commands, which start at u = 0.
fn run_input_workspace(name: &str, tag: &str) -> (RunReport, std::path::PathBuf, Vec<Vec<f64>>) {
    let _ = built_plugins_dir();
    let dir = temp_dir(tag);
    let ws = Workspace::load(&repo_root().join(format!("workspaces/{name}.toml"))).unwrap();
    let p = prepare(check(ws).unwrap_or_else(|p| panic!("{p}")), &dir).unwrap();
    let r = p.run(&RunOptions::new(dir.clone()), |_| {});
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    let rows = csv_rows(&dir.join("surgeon.camera_command.csv"));
    assert_eq!(rows[0][1..5], [0.0; 4], "u = 0 at start");
    (r, dir, rows)
}

fn run_main(dir: &Path) -> RunReport {
    run_main_with(dir, false)
}

fn run_main_with(dir: &Path, profile: bool) -> RunReport {
    let _ = built_plugins_dir();
    let ws = Workspace::load(&repo_root().join("workspaces/lwa3-camera.toml")).unwrap();
    let prepared =
        prepare(check(ws).unwrap_or_else(|p| panic!("{p}")), dir).unwrap_or_else(|p| panic!("{p}"));
    prepared.run(
        &RunOptions {
            duration_s: None,
            realtime: false,
            run_dir: dir.to_path_buf(),
            stop: None,
            replay: Default::default(),
            record: false,
            profile,
        },
        |_| {},
    )
}

/// `--profile` times every node of the schedule and changes nothing the
/// run computes: the same metrics, the same CSV rows.
#[test]
fn profiling_times_every_node_and_changes_nothing() {
    let (a, b) = (temp_dir("main-plain"), temp_dir("main-profiled"));
    let plain = run_main_with(&a, false);
    let profiled = run_main_with(&b, true);
    assert!(plain.profile().is_empty() && plain.step_ns.is_empty());
    assert_eq!(plain.metrics, profiled.metrics);
    let csv = "camera_arm_driver.joint_state.csv";
    assert_eq!(
        std::fs::read(a.join(csv)).unwrap(),
        std::fs::read(b.join(csv)).unwrap()
    );
    let p = profiled.profile();
    let nodes: Vec<&str> = p.iter().map(|(n, _)| n.as_str()).collect();
    let mut want: Vec<&str> = profiled.order.iter().map(String::as_str).collect();
    want.push("(runtime)");
    assert_eq!(nodes, want);
    assert!(
        p.iter().take(want.len() - 1).all(|(_, ns)| *ns > 0.0),
        "{p:?}"
    );
    // The endoscope renders a frame a cycle: it must show as the costliest
    // node (the timings are attributed to the right nodes).
    let costliest = p
        .iter()
        .take(want.len() - 1)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(n, _)| n.as_str());
    assert_eq!(costliest, Some("endoscope"), "{p:?}");
    println!("profile (ns per cycle): {p:?}");
}

fn metric(r: &RunReport, key: &str, name: &str) -> f64 {
    r.metrics[key]
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("{key}: no {name}"))
        .1
}

#[test]
fn the_plugin_path_reproduces_the_library_experiment() {
    let dir = temp_dir("main-repro");
    let report = run_main(&dir);
    assert!(report.faults.is_empty(), "{:?}", report.faults);
    let chain =
        trocar_kinematics::load_robot(&robot_file("schunk-lwa3-endoscope.toml"), None, None)
            .unwrap();
    let lib = interpolation(&chain, &LWA3_START, &[5], 100_000).unwrap();
    let lib_max = lib.rows[0].max_rcm_error_mm * 1e-3;
    let run_max = metric(
        &report,
        "trocar/lwa3-camera/tracker/metrics",
        "rcm_error_max_m",
    );
    assert!(
        (lib_max - run_max).abs() < 1e-9,
        "library {lib_max} m vs plugins {run_max} m"
    );
    // And the run finished the motion: the controller reached the last pose.
    let ctrl = "trocar/lwa3-camera/camera_controller/metrics";
    assert_eq!(metric(&report, ctrl, "path_position"), 6.0);
    assert!(metric(&report, ctrl, "error_to_commanded") < 1e-3);
}

#[test]
fn two_simulated_runs_write_identical_logs() {
    let (a, b) = (temp_dir("det-a"), temp_dir("det-b"));
    run_main(&a);
    run_main(&b);
    let mut files: Vec<_> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    files.sort();
    assert!(files.len() >= 6, "{files:?}");
    for f in files {
        let x = std::fs::read(a.join(&f)).unwrap();
        let y = std::fs::read(b.join(&f)).unwrap();
        assert!(!x.is_empty(), "{f:?} is empty");
        assert!(x == y, "{f:?} differs between two runs");
    }
}

fn driver_workspace(driver_config: &str, clock: &str) -> String {
    format!(
        r#"name = "drv"
[clock]
{clock}
[[robots]]
name = "arm"
model = "@ROBOTS@/kuka-lwr4.toml"
initial_joints = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
[[instances]]
name = "homing"
plugin = "test-homing"
[instances.config]
target = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
speed = 1.0
[[instances]]
name = "driver"
plugin = "driver-sim"
robot = "arm"
[instances.config]
{driver_config}
[[instances]]
name = "logger"
plugin = "sink-logger"
[[bindings]]
from = "driver/joint_state"
to = "homing/joint_state"
[[bindings]]
from = "homing/joint_command"
to = "driver/joint_command"
[[bindings]]
from = "driver/joint_state"
to = "logger/in0"
"#
    )
}

fn first_joint(dir: &Path, driver_config: &str) -> Vec<f64> {
    let ws = trocar_integration_tests::plugins::write_workspace(
        dir,
        "ws.toml",
        &driver_workspace(driver_config, "rate_hz = 100.0\nduration_s = 0.3"),
    );
    let run = dir.join("run");
    let r = run_workspace(&ws, &run, None);
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    let csv = std::fs::read_to_string(run.join("driver.joint_state.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn driver_latency_and_quantization() {
    let _ = built_plugins_dir();
    let plain = first_joint(&temp_dir("drv-plain"), "");
    let late = first_joint(&temp_dir("drv-late"), "latency_cycles = 3");
    let coarse = first_joint(&temp_dir("drv-quant"), "quantization = 0.004");
    // 1 rad/s at 100 Hz: 0.01 rad per cycle, starting the cycle after the
    // first state (the controller runs before the driver each cycle).
    assert!(
        (plain[1] - 0.01).abs() < 1e-12 && (plain[5] - 0.05).abs() < 1e-12,
        "{plain:?}"
    );
    // Three cycles of command latency: the arm starts moving three samples later.
    let first_move = |v: &[f64]| v.iter().position(|x| *x != 0.0).unwrap();
    assert_eq!(first_move(&plain), 1);
    assert_eq!(first_move(&late), 4, "{late:?}");
    assert!((late[4] - 0.01).abs() < 1e-12);
    // Encoders report multiples of the resolution.
    for v in &coarse {
        let steps = v / 0.004;
        assert!((steps - steps.round()).abs() < 1e-9, "{v}");
    }
    assert!(coarse.iter().any(|v| *v > 0.0));
}

#[test]
fn the_wall_clock_paces_the_loop() {
    let _ = built_plugins_dir();
    let dir = temp_dir("wall");
    let ws = trocar_integration_tests::plugins::write_workspace(
        &dir,
        "ws.toml",
        &driver_workspace("", "mode = \"wall\"\nrate_hz = 100.0\nduration_s = 0.2"),
    );
    let run = dir.join("run");
    let p = prepare(check(Workspace::load(&ws).unwrap()).unwrap(), &run).unwrap();
    let r = p.run(
        &RunOptions {
            duration_s: None,
            realtime: false,
            run_dir: run,
            stop: None,
            replay: Default::default(),
            record: false,
            profile: false,
        },
        |_| {},
    );
    assert_eq!(r.cycles, 20);
    // Each cycle waits for its slot: the run cannot end before 0.2 s.
    assert!(r.wall_s >= 0.2 - 1e-3, "wall {} s", r.wall_s);
    assert!(r.overruns <= r.cycles);
}

#[test]
fn the_tracker_publishes_at_its_rate_and_times_the_wall_clock_loop() {
    let _ = built_plugins_dir();
    let text = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera.toml"))
        .unwrap()
        .replace(
            "model = \"robots/",
            &format!(
                "model = \"{}/",
                repo_root().join("workspaces/robots").display()
            ),
        )
        .replace(
            "plugin = \"sink-tracker\"\nrobot = \"camera_arm\"",
            "plugin = \"sink-tracker\"\nrobot = \"camera_arm\"\n[instances.config]\nrate_hz = 0.1",
        );
    let dir = temp_dir("tracker-rate");
    let ws = trocar_integration_tests::plugins::write_workspace(&dir, "ws.toml", &text);
    let r = run_workspace(&ws, &dir.join("run"), None);
    let n = r
        .published
        .iter()
        .find(|(k, _)| k.ends_with("tracker/metrics"))
        .unwrap()
        .1;
    assert_eq!(n, 10, "100 cycles at 1 Hz, published at 0.1 Hz");
    assert!(
        !r.metrics["trocar/lwa3-camera/tracker/metrics"]
            .iter()
            .any(|(k, _)| k.starts_with("loop_")),
        "no wall timing in simulated time"
    );

    let live = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera-live.toml"))
        .unwrap()
        .replace(
            "model = \"robots/",
            &format!(
                "model = \"{}/",
                repo_root().join("workspaces/robots").display()
            ),
        );
    let dir = temp_dir("tracker-wall");
    let ws = trocar_integration_tests::plugins::write_workspace(&dir, "ws.toml", &live);
    let p = prepare(
        check(Workspace::load(&ws).unwrap()).unwrap(),
        &dir.join("run"),
    )
    .unwrap();
    let mut opts = RunOptions::new(dir.join("run"));
    opts.duration_s = Some(0.3);
    let r = p.run(&opts, |_| {});
    let m = &r.metrics["trocar/lwa3-camera-live/tracker/metrics"];
    let get = |k: &str| {
        m.iter()
            .find(|(n, _)| n == k)
            .unwrap_or_else(|| panic!("no {k}"))
            .1
    };
    // The loop waits for each 10 ms slot: its mean period cannot be shorter.
    assert!(
        get("loop_period_mean_s") >= 0.0099,
        "{}",
        get("loop_period_mean_s")
    );
    assert!(get("loop_late_periods") <= 30.0 && get("loop_jitter_rms_s") >= 0.0);
}

#[test]
fn the_qp_workspace_keeps_the_rcm_within_its_radius() {
    let _ = built_plugins_dir();
    let dir = temp_dir("qp-ws");
    let ws = Workspace::load(&repo_root().join("workspaces/lwa3-camera-qp.toml")).unwrap();
    let p = prepare(check(ws).unwrap_or_else(|p| panic!("{p}")), &dir).unwrap();
    let mut opts = RunOptions::new(dir.clone());
    opts.duration_s = Some(45.0);
    let r = p.run(&opts, |_| {});
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    let m = &r.metrics["trocar/lwa3-camera-qp/tracker/metrics"];
    let get = |k: &str| m.iter().find(|(n, _)| n == k).unwrap().1;
    assert!(get("rcm_error_max_m") <= 5e-4, "{}", get("rcm_error_max_m"));
    assert!(
        get("tip_error_max_m") < 1e-3,
        "the ramps are followed: {}",
        get("tip_error_max_m")
    );
    let c = &r.metrics["trocar/lwa3-camera-qp/camera_controller/metrics"];
    assert_eq!(c.iter().find(|(n, _)| n == "halted").unwrap().1, 0.0);
}

#[test]
fn the_voice_workspace_moves_the_camera_as_told() {
    let (r, _, rows) = run_input_workspace("lwa3-camera-voice", "voice");
    let deg = std::f64::consts::PI / 180.0;
    let last = rows.last().unwrap();
    // up 5 → u_α = −5°; left 10 → u_β = +10°; clockwise 15 → u_γ = +15°;
    // zoom in 2 cm, stopped after 1 s at 1 cm/s → u_z = 1 cm.
    assert!(
        (last[1] + 5.0 * deg).abs() < 1e-12 && (last[2] - 10.0 * deg).abs() < 1e-12,
        "{last:?}"
    );
    assert!(
        (last[3] - 15.0 * deg).abs() < 1e-12 && (last[4] - 0.01).abs() < 1e-9,
        "{last:?}"
    );
    // Never a jump: at most 10°/s and 1 cm/s per 10 ms cycle.
    for w in rows.windows(2) {
        for (a, b) in w[1][1..4].iter().zip(&w[0][1..4]) {
            assert!((a - b).abs() <= 10.0 * deg * 0.01 + 1e-12);
        }
        assert!((w[1][4] - w[0][4]).abs() <= 0.01 * 0.01 + 1e-12);
    }
    let m = &r.metrics["trocar/lwa3-camera-voice/tracker/metrics"];
    assert!(m.iter().find(|(n, _)| n == "rcm_error_max_m").unwrap().1 < 1e-4);
}

#[test]
fn the_joystick_workspace_moves_then_holds_on_unplug() {
    let (r, dir, rows) = run_input_workspace("lwa3-camera-joystick", "joystick");
    let deg = std::f64::consts::PI / 180.0;
    // Axis 4 at full deflection for 1 s at 0.02 m/s (filtered, so the
    // area is the same once the filter settles): u_z = 2 cm.
    let last = rows.last().unwrap();
    assert!((last[4] - 0.02).abs() < 1e-6, "{last:?}");
    // Axis 0: a 0.5 s ramp then 1 s at full (20°/s): between 20° and 25°.
    assert!(last[2] > 20.0 * deg && last[2] < 25.0 * deg, "{last:?}");
    // Axis 3 at full from 4.0 s; the recording ends (the unplug) at 4.5 s:
    // less than 10°, and nothing moves from that cycle on.
    let at_unplug = rows.iter().position(|r| r[0] >= 4.5 - 1e-9).unwrap();
    let held = &rows[at_unplug];
    assert!(held[3] > 5.0 * deg && held[3] < 10.0 * deg, "{held:?}");
    for r in &rows[at_unplug..] {
        assert_eq!(r[1..5], held[1..5], "neutral within one cycle: {r:?}");
        assert_eq!(r[5], 0.0, "disengaged after the unplug");
    }
    // Never a jump: at most the full rate per 10 ms cycle.
    for w in rows.windows(2) {
        for (a, b) in w[1][1..4].iter().zip(&w[0][1..4]) {
            assert!((a - b).abs() <= 20.0 * deg * 0.01 + 1e-12);
        }
    }
    let events = std::fs::read_to_string(dir.join("surgeon.events.csv")).unwrap();
    let fault = events
        .lines()
        .find(|l| l.contains("unplugged"))
        .unwrap_or_else(|| panic!("no unplug event in {events}"));
    assert!(
        fault.starts_with("4.5,2,"),
        "a Fault event at 4.5 s: {fault}"
    );
    let m = &r.metrics["trocar/lwa3-camera-joystick/tracker/metrics"];
    assert!(m.iter().find(|(n, _)| n == "rcm_error_max_m").unwrap().1 < 1e-4);
}

/// A run stepped from outside ([`trocar_runtime::Session`], what the Python
/// package drives): `inject` speaks only for an instance the run replays,
/// on its declared outputs, in their types. Every refused injection —
/// for a stepped controller or surgeon, a missing instance, a wrong type,
/// garbage — changes nothing the robot does.
#[test]
fn a_session_speaks_only_for_replayed_instances_and_refusals_move_nothing() {
    use trocar_msg::{CameraCommandMsg, CommandMode, JointCommand, Message};
    use trocar_runtime::safety::State;
    let _ = built_plugins_dir();
    let load = || {
        let ws = Workspace::load(&repo_root().join("workspaces/lwa3-camera.toml")).unwrap();
        check(ws).unwrap_or_else(|p| panic!("{p}"))
    };
    let dir = temp_dir("session-inject");
    let reference = prepare(load(), &dir.join("ref"))
        .unwrap()
        .run(&RunOptions::new(dir.join("ref")), |_| {});
    let jump = JointCommand {
        time_ns: 0,
        mode: CommandMode::Position,
        values: vec![1.0; 7],
    }
    .encode();
    let mut s = prepare(load(), &dir.join("attacked"))
        .unwrap()
        .start(&RunOptions::new(dir.join("attacked")));
    let mut refused = 0;
    loop {
        for (who, port) in [
            ("camera_controller", "joint_command"),
            ("surgeon", "camera_command"),
        ] {
            let e = s.inject(who, port, jump.clone()).unwrap_err();
            assert!(e.contains("stepped by its plugin"), "{e}");
            refused += 1;
        }
        let e = s
            .inject("intruder", "joint_command", jump.clone())
            .unwrap_err();
        assert!(e.contains("no instance `intruder`"), "{e}");
        if !s.step(&mut |_| {}) {
            break;
        }
    }
    let attacked = s.finish();
    assert!(refused > 100);
    let key = "trocar/lwa3-camera/tracker/metrics";
    assert_eq!(attacked.metrics[key], reference.metrics[key]);
    let joints = "camera_arm_driver.joint_state.csv";
    assert_eq!(
        std::fs::read(dir.join("attacked").join(joints)).unwrap(),
        std::fs::read(dir.join("ref").join(joints)).unwrap(),
        "the robot moved differently"
    );

    // The surgeon handed over: only well-formed CameraCommands go out.
    let mut opts = RunOptions::new(dir.join("driven"));
    opts.replay.insert("surgeon".into(), Vec::new());
    let mut s = prepare(load(), &dir.join("driven")).unwrap().start(&opts);
    let e = s.inject("surgeon", "camera_command", jump).unwrap_err();
    assert!(e.contains("carries CameraCommand, not JointCommand"), "{e}");
    let e = s
        .inject("surgeon", "camera_command", vec![1, 2, 3])
        .unwrap_err();
    assert!(e.contains("not a message"), "{e}");
    let e = s.inject("surgeon", "pedal", vec![]).unwrap_err();
    assert!(e.contains("has no output `pedal`"), "{e}");
    for _ in 0..5 {
        assert!(s.step(&mut |_| {}));
    }
    assert_eq!(s.safety_states()[0].1, State::Ready, "nothing engaged it");
    let now = s.cycles() * s.period_ns();
    let u = CameraCommandMsg::from_u(now, [0.0, 0.0, 0.0, 0.01], 0).encode();
    s.inject("surgeon", "camera_command", u).unwrap();
    s.step(&mut |_| {});
    s.step(&mut |_| {});
    assert_eq!(
        s.safety_states()[0].1,
        State::Engaged,
        "the handed-over surgeon engages"
    );
    let _ = s.finish();
}

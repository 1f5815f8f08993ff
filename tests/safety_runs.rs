//! The safety supervisor in whole runs through the real plugins: stale
//! input, e-stop across robots, hold and re-engage, deterministic replay of
//! a fault sequence, and workspaces refused for missing limits. Each test
//! prints its figure on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::collections::BTreeMap;
use std::path::Path;

use trocar_integration_tests::plugins::{built_plugins_dir, temp_dir, write_workspace};
use trocar_msg::{JointState, Message};
use trocar_runtime::safety::State;
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare};

const RATE: f64 = 1000.0;

/// One camera arm: its robot, script, RCM controller and simulated driver.
/// `script` is the rest of the script's config table (silent, orders).
fn camera_arm(robot: &str, script: &str) -> String {
    format!(
        r#"
[[robots]]
name = "{robot}"
model = "@ROBOTS@/schunk-lwa3-endoscope.toml"
initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]

[[instances]]
name = "{robot}_surgeon"
plugin = "input-script"
[instances.config]
keys = [{{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }}, {{ t = 1.0, u = [0.1, 0.2, 0.0, 0.02], ramp = true }}]
{script}

[[instances]]
name = "{robot}_controller"
plugin = "controller-camera-rcm"
robot = "{robot}"

[[instances]]
name = "{robot}_driver"
plugin = "driver-sim"
robot = "{robot}"

[[bindings]]
from = "{robot}_surgeon/camera_command"
to = "{robot}_controller/camera_command"

[[bindings]]
from = "{robot}_driver/joint_state"
to = "{robot}_controller/joint_state"

[[bindings]]
from = "{robot}_controller/joint_command"
to = "{robot}_driver/joint_command"
"#
    )
}

fn header(name: &str, duration: f64) -> String {
    format!(
        "name = \"{name}\"\n[clock]\nmode = \"simulated\"\nrate_hz = {RATE}\nduration_s = {duration}\n"
    )
}

fn run(text: &str, tag: &str, opts: impl FnOnce(&mut RunOptions)) -> RunReport {
    let _ = built_plugins_dir();
    let dir = temp_dir(tag);
    let ws = write_workspace(&dir, "ws.toml", text);
    let ws = Workspace::load(&ws).unwrap_or_else(|p| panic!("{p}"));
    let prepared = prepare(
        check(ws).unwrap_or_else(|p| panic!("{p}")),
        &dir.join("run"),
    )
    .unwrap_or_else(|p| panic!("{p}"));
    let mut o = RunOptions::new(dir.join("run"));
    o.record = true;
    opts(&mut o);
    let r = prepared.run(&o, |_| {});
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    r
}

/// The joint states a driver published: `(time ns, positions)`.
fn states(r: &RunReport, key_end: &str) -> Vec<(u64, Vec<f64>)> {
    r.recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with(key_end))
        .map(|(_, t, b)| (*t, JointState::decode(b).unwrap().position))
        .collect()
}

/// The largest joint change between the state at `from_ns` and any later.
fn motion_after(states: &[(u64, Vec<f64>)], from_ns: u64) -> f64 {
    let base = &states.iter().find(|(t, _)| *t >= from_ns).unwrap().1;
    states
        .iter()
        .filter(|(t, _)| *t >= from_ns)
        .flat_map(|(_, q)| q.iter().zip(base).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

fn first(r: &RunReport, robot: &str, to: State) -> u64 {
    r.safety
        .iter()
        .find(|s| s.robot == robot)
        .unwrap()
        .transitions
        .iter()
        .find(|t| t.to == to && t.from != to)
        .unwrap_or_else(|| panic!("{robot} never went to {to:?}: {:#?}", r.safety))
        .time_ns
}

/// The surgeon's device stops publishing at 0.3 s while the controller
/// keeps computing from its last command: the supervisor holds the arm
/// within the stale period plus two cycles (its watched inputs are feedback
/// edges of the graph: it sees them as of the previous cycle), and nothing
/// moves afterwards.
#[test]
fn stale_input_holds_the_arm_and_nothing_moves_after() {
    let text = header("stale", 0.6) + &camera_arm("arm", "silent = [{ from = 0.3, to = 10.0 }]");
    let r = run(&text, "safety-stale", |_| {});
    let last_input = r
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("arm_surgeon/camera_command"))
        .map(|(_, t, _)| *t)
        .max()
        .unwrap();
    let hold = first(&r, "arm", State::Hold);
    let delay_ms = (hold - last_input) as f64 * 1e-6;
    let s = states(&r, "arm_driver/joint_state");
    let moving = motion_after(&s[..s.len() / 4], 100_000_000);
    let after = motion_after(&s, hold);
    println!(
        "stale_input_to_hold_ms={delay_ms:.3} period_ms=50 cycle_ms=1 motion_before_rad={moving:.3e} motion_after_hold_rad={after:e}"
    );
    assert!(moving > 1e-4, "the arm was moving before: {moving}");
    assert!(delay_ms > 50.0 && delay_ms <= 52.0 + 1e-9, "{delay_ms} ms");
    assert_eq!(after, 0.0, "no joint motion after HOLD");
    let sup = &r.safety[0];
    assert_eq!(sup.state, State::Hold);
    assert!(
        sup.transitions
            .iter()
            .any(|t| t.reason.contains("arm_surgeon/camera_command"))
    );
}

/// Two arms; a console (stepped after the drivers, the worst case) orders
/// an e-stop at 0.25 s: both arms are in FAULT by the next cycle and
/// neither moves after the cycle of the order.
#[test]
fn estop_from_any_instance_stops_every_robot_within_one_cycle() {
    let text = header("estop", 0.5)
        + &camera_arm("arm_a", "")
        + &camera_arm("arm_b", "")
        + r#"
[[instances]]
name = "console"
plugin = "input-script"
[instances.config]
keys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }]
orders = [{ t = 0.25, action = "estop" }]
"#;
    let r = run(&text, "safety-estop", |_| {});
    let order = 250_000_000u64;
    let mut worst_cycles: f64 = 0.0;
    for robot in ["arm_a", "arm_b"] {
        let f = first(&r, robot, State::Fault);
        let cycles = (f - order) as f64 * 1e-9 * RATE;
        worst_cycles = worst_cycles.max(cycles);
        let s = states(&r, &format!("{robot}_driver/joint_state"));
        let after = motion_after(&s, order);
        println!(
            "estop_to_fault robot={robot} cycles={cycles:.0} motion_after_order_rad={after:e}"
        );
        assert!(cycles <= 1.0, "{robot}: {cycles} cycles");
        assert_eq!(after, 0.0, "{robot} moved after the e-stop");
        let t = r.safety.iter().find(|s| s.robot == robot).unwrap();
        assert!(
            t.transitions
                .iter()
                .any(|t| t.reason == "e-stop from console")
        );
    }
    println!("estop_to_stop_cycles max={worst_cycles:.0}");
}

/// A hold order at 0.2 s stands the arm still; the explicit engage at
/// 0.4 s resumes from where it stands: the first step is within the speed
/// limit and the RCM bound holds through it.
#[test]
fn hold_then_engage_resumes_without_a_jump() {
    let text = header("resume", 0.6)
        + &camera_arm(
            "arm",
            r#"orders = [{ t = 0.2, action = "hold" }, { t = 0.4, action = "engage" }]"#,
        );
    let r = run(&text, "safety-resume", |_| {});
    let hold = first(&r, "arm", State::Hold);
    let s = states(&r, "arm_driver/joint_state");
    let during: Vec<_> = s
        .iter()
        .filter(|(t, _)| *t >= hold && *t < 400_000_000)
        .cloned()
        .collect();
    let still = motion_after(&during, hold);
    let at: BTreeMap<u64, &Vec<f64>> = s.iter().map(|(t, q)| (*t, q)).collect();
    let engage = r.safety[0]
        .transitions
        .iter()
        .rev()
        .find(|t| t.to == State::Engaged)
        .unwrap()
        .time_ns;
    assert!(engage >= 400_000_000);
    let first_step = at[&engage]
        .iter()
        .zip(at[&(engage - 1_000_000)])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let after = motion_after(&s, engage + 20_000_000);
    println!(
        "hold_engage motion_during_hold_rad={still:e} first_step_after_engage_rad={first_step:.3e} speed_limit_step_rad=8.0e-4 moved_after_engage_rad={after:.3e}"
    );
    assert_eq!(still, 0.0);
    assert!(first_step <= 0.8 / RATE * (1.0 + 1e-9));
    assert!(after > 1e-5, "motion resumed");
    assert_eq!(
        r.safety[0].counts.refused, 0,
        "no step refused: the RCM bound held"
    );
}

/// A recorded fault sequence — the device going silent (watchdog hold),
/// engage, e-stop, reset, engage — replayed from the recording of the
/// surgeon's device gives the very same transitions.
#[test]
fn a_recorded_fault_sequence_replays_to_the_same_transitions() {
    let text = header("replay", 0.8)
        + &camera_arm(
            "arm",
            r#"silent = [{ from = 0.2, to = 0.3 }]
orders = [{ t = 0.35, action = "engage" }, { t = 0.5, action = "estop" }, { t = 0.55, action = "reset" }, { t = 0.6, action = "engage" }]"#,
        );
    let first_run = run(&text, "safety-replay-1", |_| {});
    let recorded: Vec<(u64, String, Vec<u8>)> = first_run
        .recorded
        .iter()
        .filter_map(|(k, t, b)| {
            k.strip_prefix("trocar/replay/arm_surgeon/")
                .map(|port| (*t, port.to_string(), b.clone()))
        })
        .collect();
    assert!(!recorded.is_empty());
    let replayed = run(&text, "safety-replay-2", |o| {
        o.replay.insert("arm_surgeon".into(), recorded);
    });
    let key = |r: &RunReport| -> Vec<(u64, State, State, String)> {
        r.safety[0]
            .transitions
            .iter()
            .map(|t| (t.time_ns, t.from, t.to, t.reason.clone()))
            .collect()
    };
    let (a, b) = (key(&first_run), key(&replayed));
    let kinds: Vec<String> = a
        .iter()
        .map(|t| format!("{}@{:.3}", t.2.name(), t.0 as f64 * 1e-9))
        .collect();
    println!(
        "replay_transitions n={} identical={} sequence={}",
        a.len(),
        a == b,
        kinds.join(",")
    );
    assert_eq!(a, b);
    let states: Vec<State> = a.iter().map(|t| t.2).collect();
    assert_eq!(
        states,
        [
            State::Ready,
            State::Engaged,
            State::Hold,
            State::Engaged,
            State::Fault,
            State::Ready,
            State::Engaged
        ]
    );
    // The joint trajectory is the same too.
    assert_eq!(
        self::states(&first_run, "arm_driver/joint_state"),
        self::states(&replayed, "arm_driver/joint_state")
    );
}

fn problems(text: &str, tag: &str) -> String {
    let _ = built_plugins_dir();
    let dir = temp_dir(tag);
    let ws = write_workspace(&dir, "ws.toml", text);
    match Workspace::load(&ws) {
        Err(p) => p.to_string(),
        Ok(ws) => check(ws).map(|_| ()).unwrap_err().to_string(),
    }
}

/// A robot without a finite limit, a misspelt safety key, a bad value and
/// a driver without a robot are refused with their line.
#[test]
fn workspaces_without_limits_or_with_bad_safety_tables_are_refused() {
    let base = header("bad", 1.0) + &camera_arm("arm", "");
    let no_limit = base.replace(
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]",
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\nsafety = { velocity = [0.8, 0.8, inf, 0.8, 0.8, 0.8, 0.8] }",
    );
    let e = problems(&no_limit, "safety-nolimit");
    println!("refused: {e}");
    assert!(
        e.contains("ws.toml:")
            && e.contains("joint 3")
            && e.contains("robot without limits is refused"),
        "{e}"
    );
    let typo = base.replace(
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]",
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\nsafety = { stale_ms = 20 }",
    );
    let e = problems(&typo, "safety-typo");
    assert!(e.contains("unknown field `stale_ms`"), "{e}");
    let bad = base.replace(
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]",
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\nsafety = { rcm = \"somewhere\", rcm_bound_mm = 0 }",
    );
    let e = problems(&bad, "safety-bad");
    assert!(
        e.contains("safety.rcm = \"somewhere\"") && e.contains("rcm_bound_mm = 0"),
        "{e}"
    );
    let no_robot = base.replace(
        "plugin = \"driver-sim\"\nrobot = \"arm\"",
        "plugin = \"driver-sim\"",
    );
    // Limits only tighten: wider than the model is refused, joint and line
    // named; narrower is taken.
    let wide = base.replace(
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]",
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\nsafety = { upper = [2.9, 2.9, 2.9, 2.9, 2.9, 2.9, 100.0], velocity = [0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 100.0] }",
    );
    let line = wide
        .lines()
        .position(|l| l.starts_with("safety = {"))
        .unwrap()
        + 1;
    let e = problems(&wide, "safety-wide");
    println!("widened limits refused: {e}");
    assert!(
        e.contains(&format!("ws.toml:{line}:"))
            && e.contains("safety.upper: joint 7")
            && e.contains("= 100 is above the model's")
            && e.contains("safety.velocity: joint 7")
            && e.contains("never widen"),
        "{e}"
    );
    let narrow = base.replace(
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]",
        "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\nsafety = { velocity = [0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4] }",
    );
    let ws = write_workspace(&temp_dir("safety-narrow"), "ws.toml", &narrow);
    let c = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
    assert_eq!(c.safety["arm"].velocity, vec![0.4; 7]);
    let e = problems(&no_robot, "safety-norobot");
    assert!(
        e.contains("`arm_driver` takes actuator commands") && e.contains("has no robot"),
        "{e}"
    );
}

/// The supervisor's outputs can be logged like any port.
#[test]
fn supervisor_outputs_bind_to_a_logger() {
    let text = header("logged", 0.4)
        + &camera_arm("arm", "silent = [{ from = 0.2, to = 1.0 }]")
        + r#"
[[instances]]
name = "logger"
plugin = "sink-logger"
[instances.config]
mcap = false

[[bindings]]
from = "supervisor/events"
to = "logger/in0"

[[bindings]]
from = "supervisor/arm_state"
to = "logger/in1"

[[bindings]]
from = "supervisor/arm_joint_command"
to = "logger/in2"
"#;
    let r = run(&text, "safety-logged", |_| {});
    let dir = &r.run_dir;
    let events = std::fs::read_to_string(dir.join("supervisor.events.csv")).unwrap();
    assert!(events.contains("ENGAGED → HOLD"), "{events}");
    let state = std::fs::read_to_string(dir.join("supervisor.arm_state.csv")).unwrap();
    let last = state.lines().last().unwrap();
    let code: f64 = last.split(',').nth(1).unwrap().parse().unwrap();
    assert_eq!(code, 3.0, "state 3 = HOLD at the end: {last}");
    let all = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    assert!(all.contains("supervisor/arm,watchdog"), "{all}");
    let _ = Path::new(dir);
}

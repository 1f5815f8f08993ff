//! The runtime graph: supervisor nodes on every actuator, the schedule from
//! the graph (file order does not matter), loud faults, `safety = true`
//! watchdogs, the jaw under e-stop, and `check --create`. Each test prints
//! its figure on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use trocar_integration_tests::plugins::{
    build_c_plugin, build_c_plugin_with, built_plugins_dir, temp_dir, write_workspace,
};
use trocar_integration_tests::repo_root;
use trocar_msg::{GripperState, JointCommand, JointState, Message};
use trocar_runtime::safety::State;
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare};

fn trocar(args: &[&str]) -> Output {
    Command::new(built_plugins_dir().join("trocar"))
        .args(args)
        .env("TROCAR_LOG", "warn")
        .output()
        .expect("the trocar binary runs")
}

/// A shipped workspace's text with every robot model path made absolute.
fn shipped(name: &str) -> String {
    let robots = repo_root().join("workspaces/robots");
    std::fs::read_to_string(repo_root().join("workspaces").join(name))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()))
}

/// The text with its `[[instances]]` blocks reordered by `perm`.
fn permuted(text: &str, perm: impl Fn(usize) -> Vec<usize>) -> String {
    let first = text.find("[[instances]]").unwrap();
    let end = text.find("[[bindings]]").unwrap();
    let (head, body, tail) = (&text[..first], &text[first..end], &text[end..]);
    let blocks: Vec<&str> = body
        .match_indices("[[instances]]")
        .map(|(i, _)| i)
        .chain(std::iter::once(body.len()))
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| &body[w[0]..w[1]])
        .collect();
    let order = perm(blocks.len());
    assert_eq!(order.len(), blocks.len());
    let mut out = head.to_string();
    for i in order {
        out.push_str(blocks[i]);
        out.push('\n');
    }
    out + tail
}

fn run_text(dir: &Path, file: &str, text: &str, duration: Option<f64>) -> RunReport {
    let ws = write_workspace(dir, file, text);
    let checked = check(Workspace::load(&ws).unwrap_or_else(|p| panic!("{p}")))
        .unwrap_or_else(|p| panic!("{p}"));
    let run = dir.join(file.replace(".toml", ""));
    let prepared = prepare(checked, &run).unwrap_or_else(|p| panic!("{p}"));
    let mut opts = RunOptions::new(run);
    opts.duration_s = duration;
    opts.record = true;
    prepared.run(&opts, |_| {})
}

/// Every CSV file of a run directory, by name.
fn csv_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn or_three_arms_has_a_supervisor_node_on_every_actuator() {
    let dir = temp_dir("graph-json");
    let ws = write_workspace(&dir, "or.toml", &shipped("or-three-arms.toml"));
    let out = trocar(&["graph", ws.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let g: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let nodes = g["nodes"].as_array().unwrap();
    let kind = |name: &str| {
        nodes
            .iter()
            .find(|n| n["name"] == name)
            .map(|n| n["kind"].as_str().unwrap().to_string())
            .unwrap()
    };
    let sups: Vec<&str> = nodes
        .iter()
        .filter(|n| n["kind"] == "supervisor")
        .map(|n| n["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        sups,
        [
            "supervisor/camera_arm",
            "supervisor/tool_left",
            "supervisor/tool_right"
        ]
    );
    let mut into_drivers = 0;
    for e in g["edges"].as_array().unwrap() {
        let to_node = e["to"].as_str().unwrap().rsplit_once('/').unwrap().0;
        let ty = e["type"].as_str().unwrap();
        if (ty == "JointCommand" || ty == "GripperCommand") && kind(to_node) == "driver" {
            into_drivers += 1;
            assert!(
                e["from"].as_str().unwrap().starts_with("supervisor/"),
                "an actuator edge into a driver that skips the supervisor: {e}"
            );
        }
    }
    let order: Vec<&str> = g["order"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let pos = |n: &str| order.iter().position(|x| *x == n).unwrap();
    println!(
        "graph_or_three_arms nodes={} edges={} actuator_edges_into_drivers={into_drivers} order={}",
        nodes.len(),
        g["edges"].as_array().unwrap().len(),
        order.join(",")
    );
    assert_eq!(into_drivers, 5, "three joint inputs and two jaws");
    for (c, s, d) in [
        ("left_controller", "supervisor/tool_left", "left_driver"),
        (
            "camera_controller",
            "supervisor/camera_arm",
            "camera_driver",
        ),
    ] {
        assert!(
            pos(c) < pos(s) && pos(s) < pos(d),
            "{c} → {s} → {d} in one cycle"
        );
    }
    // DOT that Graphviz lays out, every node drawn (`dot -Tplain` lists
    // each node on a line of its own).
    let dot = trocar(&["graph", ws.to_str().unwrap(), "--dot"]);
    let file = dir.join("or.dot");
    std::fs::write(&file, &dot.stdout).unwrap();
    let plain = Command::new("dot")
        .arg("-Tplain")
        .arg(&file)
        .output()
        .expect("Graphviz (dot) is installed; scripts/test installs it");
    assert!(
        plain.status.success(),
        "{}",
        String::from_utf8_lossy(&plain.stderr)
    );
    let plain = String::from_utf8(plain.stdout).unwrap();
    for n in nodes {
        let name = n["name"].as_str().unwrap();
        // Graphviz quotes only names that need it (`supervisor/…`).
        assert!(
            plain.lines().any(|l| {
                l.starts_with(&format!("node {name} "))
                    || l.starts_with(&format!("node \"{name}\" "))
            }),
            "{name} drawn"
        );
    }
}

#[test]
fn an_untyped_gripper_binding_and_an_actuator_into_a_logger_are_refused_with_their_lines() {
    let dir = temp_dir("graph-refused");
    let text = shipped("or-three-arms.toml").replace(
        "from = \"left_controller/gripper\"\nto = \"left_driver/gripper\"",
        "from = \"left_controller/metrics\"\nto = \"left_driver/gripper\"",
    );
    let line = text
        .lines()
        .position(|l| l == "to = \"left_driver/gripper\"")
        .unwrap()
        + 1;
    let ws = write_workspace(&dir, "old.toml", &text);
    let out = trocar(&["check", ws.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    println!(
        "old_gripper_binding exit={:?} line={line}",
        out.status.code()
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains(&format!("old.toml:{line}:")) && err.contains("takes GripperCommand"),
        "{err}"
    );

    let text = shipped("or-three-arms.toml").replace(
        "from = \"left_driver/gripper_state\"\nto = \"logger/in10\"",
        "from = \"left_controller/gripper\"\nto = \"logger/in10\"",
    );
    let line = text
        .lines()
        .position(|l| l == "to = \"logger/in10\"")
        .unwrap()
        + 1;
    let ws = write_workspace(&dir, "bypass.toml", &text);
    let out = trocar(&["check", ws.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains(&format!("bypass.toml:{line}:")) && err.contains("actuator command"),
        "{err}"
    );
}

/// The main workspace and the three-arm OR, their instances reversed and
/// rotated: the same publications, byte for byte and in the same order,
/// and the same CSV logs.
#[test]
fn permuted_instances_give_bit_identical_logs() {
    let dir = temp_dir("graph-permuted");
    for (file, duration) in [
        ("lwa3-camera.toml", None),
        ("or-three-arms.toml", Some(6.0)),
    ] {
        let text = shipped(file);
        let base = run_text(&dir, &format!("a-{file}"), &text, duration);
        let base_csv = csv_files(&base.run_dir);
        assert!(!base_csv.is_empty());
        for (tag, perm) in [
            (
                "reversed",
                &(|n: usize| (0..n).rev().collect()) as &dyn Fn(usize) -> Vec<usize>,
            ),
            ("rotated", &|n: usize| (0..n).map(|i| (i + 3) % n).collect()),
        ] {
            let other = run_text(
                &dir,
                &format!("{tag}-{file}"),
                &permuted(&text, perm),
                duration,
            );
            assert_eq!(other.order, base.order, "{file} {tag}: the schedule");
            assert_eq!(other.recorded.len(), base.recorded.len(), "{file} {tag}");
            // The logger's own metrics count what its writer thread has
            // written so far: timing, not data.
            let data = |r: &RunReport| -> Vec<(String, u64, Vec<u8>)> {
                r.recorded
                    .iter()
                    .filter(|(k, _, _)| !k.ends_with("/logger/metrics"))
                    .cloned()
                    .collect()
            };
            let (a, b) = (data(&base), data(&other));
            if let Some(i) = (0..a.len()).find(|i| a[*i] != b[*i]) {
                panic!(
                    "{file} {tag}: publication {i} differs: {} at {} vs {} at {}",
                    a[i].0, a[i].1, b[i].0, b[i].1
                );
            }
            let same = a == b;
            let csv = csv_files(&other.run_dir);
            println!(
                "permuted {file} {tag}: publications={} identical={same} csv_files={} csv_identical={}",
                base.recorded.len(),
                csv.len(),
                csv == base_csv
            );
            assert!(same, "{file} {tag}: the publications differ");
            assert_eq!(csv, base_csv, "{file} {tag}: the CSV logs differ");
        }
    }
}

/// A camera command that changes at t = 5 s reaches the driver in that
/// very cycle, whatever the order of the file (the driver listed first).
#[test]
fn a_camera_command_reaches_the_driver_in_the_cycle_it_was_sent() {
    let dir = temp_dir("graph-latency");
    let text = shipped("lwa3-camera.toml").replace(
        "keys = [{ t = 0.0, u = [0.0872, 0.61, 0.0, 0.05] }]",
        "keys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }, { t = 5.0, u = [0.0, 0.0, 0.0, 0.02] }]",
    );
    for (tag, t) in [
        ("file-order", text.clone()),
        ("driver-first", permuted(&text, |n| (0..n).rev().collect())),
    ] {
        let r = run_text(&dir, &format!("{tag}.toml"), &t, Some(10.0));
        let at = |suffix: &str| -> Vec<(u64, Vec<u8>)> {
            r.recorded
                .iter()
                .filter(|(k, _, _)| k.ends_with(suffix))
                .map(|(_, t, b)| (*t, b.clone()))
                .collect()
        };
        let cmd_change = at("/surgeon/camera_command")
            .windows(2)
            .find(|w| w[0].1[16..] != w[1].1[16..])
            .unwrap()[1]
            .0;
        let joint = |b: &[u8]| JointCommand::decode(b).unwrap().values;
        let pos = |b: &[u8]| JointState::decode(b).unwrap().position;
        let forwarded = at("/supervisor/camera_arm_joint_command");
        let states = at("/camera_arm_driver/joint_state");
        let before =
            |v: &[(u64, Vec<u8>)], t: u64| v.iter().rev().find(|(x, _)| *x < t).unwrap().1.clone();
        let at_t =
            |v: &[(u64, Vec<u8>)], t: u64| v.iter().find(|(x, _)| *x == t).map(|(_, b)| b.clone());
        let dist = |a: Vec<f64>, b: Vec<f64>| {
            a.iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        // Standing still before the change (the command was zero; the
        // controller's rounding moves it by 1e-16 rad)…
        let still = dist(
            pos(&before(&states, cmd_change)),
            pos(&before(&states, cmd_change - 1_000_000_000)),
        );
        assert!(still < 1e-12, "{tag}: still before: {still}");
        // …and moving in the very cycle of the change.
        let first_new = at_t(&forwarded, cmd_change)
            .is_some_and(|b| dist(joint(&b), joint(&before(&forwarded, cmd_change))) > 1e-6);
        let moved = at_t(&states, cmd_change)
            .is_some_and(|b| dist(pos(&b), pos(&before(&states, cmd_change))) > 1e-6);
        println!(
            "input_to_driver {tag}: command_at={:.0} s forwarded_in_that_cycle={first_new} driver_moved_in_that_cycle={moved} latency_cycles={}",
            cmd_change as f64 * 1e-9,
            if moved { 0 } else { 1 }
        );
        assert!(first_new, "{tag}: forwarded in the cycle of the command");
        assert!(moved, "{tag}: the driver moved in that cycle");
    }
}
fn c_plugin_dir(tag: &str) -> PathBuf {
    let dir = temp_dir(tag);
    build_c_plugin(
        &repo_root().join("tests/plugins/c/wrong_port.c"),
        "wrong-port",
        &dir,
    );
    build_c_plugin_with(
        &repo_root().join("tests/plugins/c/watchdog.c"),
        "watchdog",
        &dir,
        &["-DFAULT_AT=31".to_string()],
    );
    dir
}

#[test]
fn a_c_plugin_writing_to_a_wrong_port_fails_the_run_loudly() {
    let dir = c_plugin_dir("graph-wrong-port");
    let text = shipped("lwa3-camera.toml")
        .replace(
            "name = \"lwa3-camera\"",
            &format!(
                "name = \"wrong-port\"\nplugin_dirs = [\"{}\"]",
                dir.display()
            ),
        )
        .replace("plugin = \"input-script\"", "plugin = \"wrong-port\"")
        .replace("keys = [{ t = 0.0, u = [0.0872, 0.61, 0.0, 0.05] }]", "");
    let ws = write_workspace(&dir, "ws.toml", &text);
    let runs = dir.join("runs");
    let out = trocar(&[
        "run",
        ws.to_str().unwrap(),
        "--duration",
        "5",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    let run_dir = std::fs::read_dir(&runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let events = std::fs::read_to_string(run_dir.join("events.csv")).unwrap();
    let rows = events
        .lines()
        .filter(|l| l.contains(",surgeon,fault,") && l.contains("port 3"))
        .count();
    let error_lines = err
        .lines()
        .filter(|l| l.contains("ERROR") && l.contains("port 3"))
        .count();
    println!(
        "wrong_port exit={:?} error_lines={error_lines} event_rows={rows}",
        out.status.code()
    );
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(error_lines, 1, "the first refusal of the port, once: {err}");
    assert_eq!(rows, 1, "{events}");
    assert!(
        err.contains("surgeon: 5 write(s) refused by the host (first on port 3)"),
        "{err}"
    );
}

/// A `safety = true` watchdog sink faults at its 31st step: its robot is in
/// HOLD in that cycle and does not move after.
#[test]
fn a_faulting_safety_sink_holds_its_robot_within_one_cycle() {
    let dir = c_plugin_dir("graph-watchdog");
    let text = shipped("lwa3-camera.toml")
        .replace("rate_hz = 1.0\nduration_s = 100.0", "rate_hz = 100.0\nduration_s = 1.0")
        .replace("gain = 0.3", "gain = 30.0")
        .replace("name = \"lwa3-camera\"", &format!("name = \"watchdog\"\nplugin_dirs = [\"{}\"]", dir.display()))
        .replace("keys = [{ t = 0.0, u = [0.0872, 0.61, 0.0, 0.05] }]", "keys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }, { t = 1.0, u = [0.0, 0.3, 0.0, 0.03], ramp = true }]")
        .replacen(
            "[[bindings]]\nfrom = \"surgeon/camera_command\"",
            "[[instances]]\nname = \"watchdog\"\nplugin = \"watchdog\"\nrobot = \"camera_arm\"\nsafety = true\n\n[[bindings]]\nfrom = \"camera_arm_driver/joint_state\"\nto = \"watchdog/joint_state\"\n\n[[bindings]]\nfrom = \"surgeon/camera_command\"",
            1,
        );
    let r = run_text(&dir, "ws.toml", &text, None);
    let fault = r
        .faults
        .iter()
        .find(|f| f.instance == "watchdog")
        .expect("the watchdog faulted");
    let hold = r.safety[0]
        .transitions
        .iter()
        .find(|t| t.to == State::Hold)
        .expect("a hold");
    let fault_ns = (fault.time_s * 1e9).round() as u64;
    let states: Vec<(u64, Vec<f64>)> = r
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("/camera_arm_driver/joint_state"))
        .map(|(_, t, b)| (*t, JointState::decode(b).unwrap().position))
        .collect();
    let at_hold = states
        .iter()
        .find(|(t, _)| *t >= hold.time_ns)
        .unwrap()
        .1
        .clone();
    let motion = states
        .iter()
        .filter(|(t, _)| *t > hold.time_ns + 10_000_000)
        .flat_map(|(_, q)| q.iter().zip(&at_hold).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    let moving_before = states
        .iter()
        .find(|(t, _)| *t == fault_ns - 10_000_000)
        .unwrap()
        .1
        != states[0].1;
    println!(
        "safety_sink fault_at={:.3} s hold_at={:.3} s cycles={} motion_after_hold_rad={motion:e} reason=\"{}\"",
        fault.time_s,
        hold.time_ns as f64 * 1e-9,
        (hold.time_ns - fault_ns) / 10_000_000,
        fault.reason
    );
    assert!(moving_before, "the arm was moving before the fault");
    assert_eq!(
        fault.reason,
        "watchdog: the joint state looks wrong (test fault)"
    );
    assert!(
        hold.time_ns <= fault_ns + 10_000_000,
        "HOLD within one cycle"
    );
    assert!(
        motion < 1e-3,
        "the arm stands after the hold (it may finish one step): {motion}"
    );
    assert_eq!(
        r.safety[0].state,
        State::Hold,
        "and stays held: nothing watches it any more"
    );
}

/// The three-arm OR with an e-stop at 5 s while the left jaw is opening:
/// the jaw stops where it is.
#[test]
fn an_estop_stops_a_moving_jaw() {
    let dir = temp_dir("graph-jaw");
    let text = shipped("or-three-arms.toml").replace(
        "# --- recording ---",
        "[[instances]]\nname = \"console\"\nplugin = \"input-script\"\n[instances.config]\nkeys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }]\norders = [{ t = 5.0, action = \"estop\" }]\n\n# --- recording ---",
    );
    let r = run_text(&dir, "or.toml", &text, Some(7.0));
    let jaw: Vec<(u64, f64)> = r
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("/left_driver/gripper_state"))
        .map(|(_, t, b)| (*t, GripperState::decode(b).unwrap().opening))
        .collect();
    let estop = 5_000_000_000u64;
    let before = jaw
        .iter()
        .rev()
        .find(|(t, _)| *t < estop - 10_000_000)
        .unwrap();
    let earlier = jaw
        .iter()
        .rev()
        .find(|(t, _)| *t < estop - 500_000_000)
        .unwrap();
    let fault = r.safety.iter().find(|s| s.robot == "tool_left").unwrap();
    let fault_at = fault
        .transitions
        .iter()
        .find(|t| t.to == State::Fault)
        .unwrap()
        .time_ns;
    let stood = jaw
        .iter()
        .find(|(t, _)| *t >= fault_at + 10_000_000)
        .unwrap()
        .1;
    let after = jaw
        .iter()
        .filter(|(t, _)| *t >= fault_at + 10_000_000)
        .map(|(_, o)| (o - stood).abs())
        .fold(0.0, f64::max);
    println!(
        "estop_jaw opening_at_4.5s={:.4} opening_before_estop={:.4} fault_at={:.3} s opening_after={stood:.4} jaw_motion_after_estop={after:e}",
        earlier.1,
        before.1,
        fault_at as f64 * 1e-9
    );
    assert!(before.1 > earlier.1 + 1e-3, "the jaw was opening");
    assert!(
        fault_at <= estop + 20_000_000,
        "FAULT within two cycles of the order"
    );
    assert_eq!(after, 0.0, "no jaw motion after the e-stop");
    assert!(stood < 1.0 - 1e-3, "the jaw did not finish opening");
}

#[test]
fn check_create_finds_a_nan_gain_and_a_misspelt_key_at_their_lines() {
    let dir = temp_dir("graph-create");
    for (tag, from, to, what) in [
        ("nan", "gain = 0.3", "gain = nan", "gain"),
        (
            "typo",
            "interpolation_points = 5",
            "interpolation_pionts = 5",
            "interpolation_pionts",
        ),
    ] {
        let text = shipped("lwa3-camera.toml").replace(from, to);
        let line = text.lines().position(|l| l == to).unwrap() + 1;
        let ws = write_workspace(&dir, &format!("{tag}.toml"), &text);
        let plain = trocar(&["check", ws.to_str().unwrap()]);
        let out = trocar(&["check", "--create", ws.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        println!(
            "check_create {tag}: plain_check_exit={:?} create_exit={:?} line={line}",
            plain.status.code(),
            out.status.code()
        );
        if tag == "typo" {
            // The plugin declares its keys (ABI 1.2): plain check catches
            // the typo already, at its line, with the declared name.
            let plain_err = String::from_utf8_lossy(&plain.stderr);
            assert_eq!(plain.status.code(), Some(1), "{plain_err}");
            assert!(
                plain_err.contains(&format!("{tag}.toml:{line}:"))
                    && plain_err.contains("did you mean `interpolation_points`?"),
                "{plain_err}"
            );
        } else {
            // A NaN is a float: only the plugin's create refuses it.
            assert!(
                plain.status.success(),
                "without --create the plugin is not asked"
            );
        }
        assert_eq!(out.status.code(), Some(1));
        assert!(
            err.contains(&format!("{tag}.toml:{line}:")) && err.contains(what),
            "{err}"
        );
    }
    let ok = trocar(&[
        "check",
        "--create",
        repo_root()
            .join("workspaces/lwa3-camera.toml")
            .to_str()
            .unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        String::from_utf8_lossy(&ok.stdout).contains("every instance created and destroyed (6)")
    );
}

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

#[path = "runtime_graph/faults.rs"]
mod faults;

//! Attacks on the bus, where the network attaches: the three-arm room runs
//! without its console node; a test double of the network (the runtime's
//! `Remote`) plays the console back from a recorded run, cycle by cycle, on
//! the simulated clock. The attacked run gets, every cycle, forged joint
//! and jaw commands on the supervisors' output keys, on the controllers'
//! keys and on the previous-cycle copies; forged joint and jaw states on
//! the drivers' keys; messages for instances that do not exist; and
//! wrongly typed messages on the keys the room does read from the network.
//! Nothing of it is applied: every arm and jaw moves exactly as in the run
//! without the attacker.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::collections::BTreeMap;

use trocar_integration_tests::plugins::{temp_dir, write_workspace};
use trocar_integration_tests::repo_root;
use trocar_msg::{CommandMode, GripperCommand, GripperState, JointCommand, JointState, Message};
use trocar_runtime::distributed::{Remote, plan};
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare, prepare_node};

const WS: &str = "or-three-arms";
const DT_NS: u64 = 10_000_000;

fn text() -> String {
    let robots = repo_root().join("workspaces/robots");
    std::fs::read_to_string(repo_root().join("workspaces/or-three-arms.toml"))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()))
}

/// The console, played back; forgeries on top when `attack` is set.
struct Console {
    /// Per cycle: the console's publications of that cycle.
    script: BTreeMap<u64, Vec<(String, Vec<u8>)>>,
    cycle: u64,
    attack: bool,
}

fn key(inst: &str, port: &str) -> String {
    format!("trocar/{WS}/{inst}/{port}")
}

impl Console {
    fn forgeries(now: u64) -> Vec<(String, Vec<u8>)> {
        // Joint 7 of every arm 1.5 rad away, the jaws wide open.
        let joints = |robot: &str| {
            JointCommand {
                time_ns: now,
                mode: CommandMode::Position,
                values: vec![
                    0.0,
                    if robot == "camera_arm" { 0.75 } else { 0.2 },
                    0.0,
                    1.4,
                    0.0,
                    1.2,
                    1.5,
                ],
            }
            .encode()
        };
        let jaw = GripperCommand {
            time_ns: now,
            opening: 1.0,
            speed: 100.0,
        }
        .encode();
        let state = JointState {
            time_ns: now,
            position: vec![0.5; 7],
            velocity: vec![0.0; 7],
        }
        .encode();
        let jaw_state = GripperState {
            time_ns: now,
            opening: 1.0,
            velocity: 0.0,
        }
        .encode();
        let mut out = Vec::new();
        for (robot, controller, driver) in [
            ("camera_arm", "camera_controller", "camera_driver"),
            ("tool_left", "left_controller", "left_driver"),
            ("tool_right", "right_controller", "right_driver"),
        ] {
            let sup_joint = key("supervisor", &format!("{robot}_joint_command"));
            let sup_jaw = key("supervisor", &format!("{robot}_gripper_command"));
            out.push((sup_joint.clone(), joints(robot)));
            out.push((format!("{sup_joint}#previous"), joints(robot)));
            out.push((sup_jaw, jaw.clone()));
            out.push((key(controller, "joint_command"), joints(robot)));
            out.push((key(controller, "gripper"), jaw.clone()));
            out.push((key(driver, "joint_state"), state.clone()));
            out.push((
                format!("{}#previous", key(driver, "joint_state")),
                state.clone(),
            ));
            out.push((key(driver, "gripper_state"), jaw_state.clone()));
        }
        out.push((key("intruder", "joint_command"), joints("tool_left")));
        // The keys the room reads from the console, with the wrong type.
        for (inst, port) in [
            ("left_hand", "tool_command"),
            ("right_hand", "tool_command"),
            ("camera_surgeon", "camera_command"),
        ] {
            out.push((key(inst, port), joints("tool_left")));
        }
        out
    }
}

impl Remote for Console {
    fn publish(&mut self, _: &str, _: &[u8]) {}
    fn poll(&mut self, out: &mut Vec<(String, Vec<u8>)>) {
        let now = self.cycle * DT_NS;
        if self.attack {
            out.extend(Self::forgeries(now));
        }
        // The console's messages of this cycle, as a real console's arrive
        // before the cycle that reads them.
        if let Some(msgs) = self.script.remove(&now) {
            out.extend(msgs);
        }
        self.cycle += 1;
    }
    fn liveliness(&mut self, _: &mut Vec<(String, bool)>) {}
}

fn room_without_console(
    tag: &str,
    script: BTreeMap<u64, Vec<(String, Vec<u8>)>>,
    attack: bool,
) -> RunReport {
    let dir = temp_dir(tag);
    let ws = write_workspace(&dir, "or.toml", &text());
    let checked = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
    let nodes: Vec<String> = ["camera", "left", "right", "controllers"]
        .map(String::from)
        .to_vec();
    let p = plan(&checked, &nodes).unwrap();
    let mut prepared = prepare_node(checked, &dir.join("run"), &p).unwrap();
    prepared.attach(Box::new(Console {
        script,
        cycle: 0,
        attack,
    }));
    let mut o = RunOptions::new(dir.join("run"));
    o.duration_s = Some(9.0);
    o.record = true;
    prepared.run(&o, |_| {})
}

/// The drivers' joint and jaw states, in order.
fn arm_states(r: &RunReport) -> Vec<(String, u64, Vec<u8>)> {
    r.recorded
        .iter()
        .filter(|(k, _, _)| {
            k.ends_with("_driver/joint_state") || k.ends_with("_driver/gripper_state")
        })
        .cloned()
        .collect()
}

#[test]
fn forged_commands_and_states_from_the_network_move_nothing() {
    // The console's publications, from one run of the whole room.
    let dir = temp_dir("attack-reference");
    let ws = write_workspace(&dir, "or.toml", &text());
    let checked = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
    let mut o = RunOptions::new(dir.join("run"));
    o.duration_s = Some(9.0);
    o.record = true;
    let whole = prepare(checked, &dir.join("run")).unwrap().run(&o, |_| {});
    let mut script: BTreeMap<u64, Vec<(String, Vec<u8>)>> = BTreeMap::new();
    for (k, t, b) in &whole.recorded {
        if ["camera_surgeon", "left_hand", "right_hand"]
            .iter()
            .any(|i| k.starts_with(&key(i, "")))
        {
            script.entry(*t).or_default().push((k.clone(), b.clone()));
        }
    }
    let quiet = room_without_console("attack-quiet", script.clone(), false);
    let attacked = room_without_console("attack-forged", script, true);
    let forged_per_cycle = Console::forgeries(0).len() as u64;
    let a = arm_states(&quiet);
    let b = arm_states(&attacked);
    let jaw_moves = a
        .iter()
        .filter(|(k, _, _)| k.ends_with("gripper_state"))
        .filter_map(|(_, _, b)| GripperState::decode(b).ok())
        .map(|s| s.opening)
        .fold(0.0, f64::max);
    let motion = a
        .iter()
        .zip(&b)
        .filter(|(x, _)| x.0.ends_with("joint_state"))
        .map(|(x, y)| {
            let (p, q) = (
                JointState::decode(&x.2).unwrap(),
                JointState::decode(&y.2).unwrap(),
            );
            p.position
                .iter()
                .zip(&q.position)
                .map(|(u, v)| (u - v).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    let dropped: u64 = attacked.dropped.values().map(|(n, _)| n).sum();
    println!(
        "bus_attack forged_messages={} (per cycle {forged_per_cycle}) accepted_quiet={} accepted_attacked={} dropped_with_reason={dropped} arm_states={} identical={} motion_caused_rad={motion:e} jaw_opened_to={jaw_moves:.3}",
        forged_per_cycle * attacked.cycles,
        quiet.received,
        attacked.received,
        a.len(),
        a == b
    );
    assert!(a.len() > 2000, "the arms ran: {}", a.len());
    assert!(jaw_moves > 0.1, "the jaw moved in the quiet run");
    assert_eq!(
        attacked.received, quiet.received,
        "not one forged message was accepted"
    );
    assert_eq!(
        a, b,
        "every arm and jaw moved exactly as without the attacker"
    );
    // The wrongly typed messages on keys the room reads are dropped and
    // counted, with the reason.
    for k in [
        key("left_hand", "tool_command"),
        key("camera_surgeon", "camera_command"),
    ] {
        let (n, why) = &attacked.dropped[&k];
        assert_eq!(*n, attacked.cycles, "{k}");
        assert!(why.contains("carries JointCommand"), "{why}");
    }
    // And the robot nodes still supervise every actuator: each arm's
    // commands reached its driver only from its supervisor.
    for robot in ["camera_arm", "tool_left", "tool_right"] {
        assert!(
            attacked
                .safety
                .iter()
                .any(|s| s.robot == robot && s.counts.forwarded > 0),
            "{robot}"
        );
    }
}

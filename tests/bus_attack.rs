//! Attacks on the bus, where the network attaches: the three-arm room runs
//! without its console node; a test double of the network (the runtime's
//! `Remote`) plays the console back from a recorded run, cycle by cycle, on
//! the simulated clock. The attacked run gets, every cycle, forged joint
//! and jaw commands on the supervisors' output keys, on the controllers'
//! keys and on the previous-cycle copies; forged joint and jaw states on
//! the drivers' keys; messages for instances that do not exist; and
//! wrongly typed messages on the keys the room does read from the network;
//! and on those keys, well-typed commands in bad envelopes: none, another
//! sender, another node, the console's previous message replayed, stale,
//! from the future, from an earlier run of the console. Nothing of it is
//! applied: every arm and jaw moves exactly as in the run without the
//! attacker, and every message on a key the room reads is counted.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex};

use trocar_integration_tests::plugins::{temp_dir, write_workspace};
use trocar_integration_tests::repo_root;
use trocar_msg::{
    CameraCommandMsg, CommandMode, Envelope, GripperCommand, GripperState, JointCommand,
    JointState, Message, ToolCommand,
};
use trocar_runtime::distributed::{Incoming, Remote, plan};
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare, prepare_node};

const WS: &str = "or-three-arms";
const DT_NS: u64 = 10_000_000;
/// When the console's process started, on the test's clock (10 s).
const T0_NS: u64 = 10_000_000_000;
/// The keys the room reads from the console.
const READ: [(&str, &str); 3] = [
    ("left_hand", "tool_command"),
    ("right_hand", "tool_command"),
    ("camera_surgeon", "camera_command"),
];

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
    /// Per key: the console's sequence number and last message sent.
    sent: HashMap<String, (u64, Incoming)>,
    /// Forgeries sent on the keys the room reads.
    on_read_keys: Arc<Mutex<u64>>,
}

fn key(inst: &str, port: &str) -> String {
    format!("trocar/{WS}/{inst}/{port}")
}

fn bare(key: String, bytes: Vec<u8>) -> Incoming {
    Incoming {
        key,
        bytes,
        envelope: None,
    }
}

fn sealed(key: String, bytes: Vec<u8>, e: &Envelope) -> Incoming {
    Incoming {
        key,
        bytes,
        envelope: Some(e.encode()),
    }
}

impl Console {
    /// Well-typed commands far from the surgeon's on the keys the room
    /// reads, in envelopes that must not pass.
    fn bad_envelopes(&self, now: u64) -> Vec<Incoming> {
        let mut out = Vec::new();
        for (inst, port) in READ {
            let k = key(inst, port);
            let bytes = if port == "tool_command" {
                ToolCommand {
                    time_ns: now,
                    position: [0.05, -0.05, 0.05],
                    roll: 1.0,
                    grip: 1.0,
                    buttons: 0,
                }
                .encode()
            } else {
                CameraCommandMsg {
                    time_ns: now,
                    u_alpha: 0.5,
                    u_beta: 0.5,
                    u_gamma: 0.5,
                    u_z: 0.5,
                    buttons: 0,
                }
                .encode()
            };
            let seq = self.sent.get(&k).map_or(0, |(s, _)| *s);
            let genuine = Envelope {
                node: "console".into(),
                instance: inst.into(),
                epoch_ns: T0_NS,
                seq: seq + 1_000,
                sent_ns: now,
            };
            out.push(bare(k.clone(), bytes.clone()));
            for e in [
                Envelope {
                    instance: "intruder".into(),
                    ..genuine.clone()
                },
                Envelope {
                    node: "controllers".into(),
                    ..genuine.clone()
                },
                Envelope {
                    sent_ns: now - 2_000_000_000,
                    ..genuine.clone()
                },
                Envelope {
                    sent_ns: now + 10_000_000_000,
                    ..genuine.clone()
                },
            ] {
                out.push(sealed(k.clone(), bytes.clone(), &e));
            }
            // Once the console was heard: its own last message, replayed as
            // it was, and one as from an earlier run of it. (Before that, a
            // well-formed envelope naming the right sender is a forged
            // identity, which only the network's authentication stops.)
            if let Some((_, last)) = self.sent.get(&k) {
                out.push(last.clone());
                let earlier = Envelope {
                    epoch_ns: T0_NS - 1,
                    seq: u64::MAX,
                    ..genuine
                };
                out.push(sealed(k.clone(), bytes.clone(), &earlier));
            }
        }
        out
    }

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
        for (inst, port) in READ {
            out.push((key(inst, port), joints("tool_left")));
        }
        out
    }
}

impl Remote for Console {
    fn publish(&mut self, _: &str, _: &[u8], _: &[u8]) {}
    fn poll(&mut self, out: &mut Vec<Incoming>) {
        let t = self.cycle * DT_NS;
        let now = T0_NS + t;
        if self.attack {
            let read: Vec<String> = READ.iter().map(|(i, p)| key(i, p)).collect();
            let mut forged: Vec<Incoming> = Self::forgeries(now)
                .into_iter()
                .map(|(k, b)| bare(k, b))
                .collect();
            forged.extend(self.bad_envelopes(now));
            *self.on_read_keys.lock().unwrap() +=
                forged.iter().filter(|m| read.contains(&m.key)).count() as u64;
            out.extend(forged);
        }
        // The console's messages of this cycle, each in its envelope, as a
        // real console's arrive before the cycle that reads them.
        for (k, b) in self.script.remove(&t).unwrap_or_default() {
            let inst = k.split('/').nth(2).unwrap_or_default().to_string();
            let seq = self.sent.get(&k).map_or(0, |(s, _)| *s) + 1;
            let e = Envelope {
                node: "console".into(),
                instance: inst,
                epoch_ns: T0_NS,
                seq,
                sent_ns: now,
            };
            let m = sealed(k.clone(), b, &e);
            self.sent.insert(k, (seq, m.clone()));
            out.push(m);
        }
        self.cycle += 1;
    }
    fn liveliness(&mut self, _: &mut Vec<(String, bool)>) {}
    fn now_ns(&self) -> u64 {
        T0_NS + self.cycle * DT_NS
    }
}

fn room_without_console(
    tag: &str,
    script: BTreeMap<u64, Vec<(String, Vec<u8>)>>,
    attack: bool,
    on_read_keys: &Arc<Mutex<u64>>,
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
        sent: HashMap::new(),
        on_read_keys: Arc::clone(on_read_keys),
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
    let counted = Arc::new(Mutex::new(0));
    let quiet = room_without_console("attack-quiet", script.clone(), false, &counted);
    let attacked = room_without_console("attack-forged", script, true, &counted);
    let on_read_keys = *counted.lock().unwrap();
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
    let forged_per_cycle = Console::forgeries(0).len() as u64;
    println!(
        "bus_attack forged_messages={} (bare, on every key) + bad envelopes; on the keys the room reads: {on_read_keys}, dropped_with_reason={dropped} accepted_quiet={} accepted_attacked={} superseded={} arm_states={} identical={} motion_caused_rad={motion:e} jaw_opened_to={jaw_moves:.3}",
        forged_per_cycle * attacked.cycles,
        quiet.received,
        attacked.received,
        attacked.superseded,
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
    // Every forgery on a key the room reads is dropped and counted (with
    // its reason); nothing was superseded (no forgery passed to compete).
    assert!(on_read_keys > 20 * attacked.cycles, "{on_read_keys}");
    assert_eq!(dropped, on_read_keys, "{:?}", attacked.dropped);
    assert_eq!(attacked.superseded, 0);
    assert_eq!(quiet.dropped.len(), 0, "{:?}", quiet.dropped);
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

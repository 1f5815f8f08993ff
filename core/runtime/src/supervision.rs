//! Supervision by message type: every input that takes an actuator command
//! (JointCommand, GripperCommand) is fed by its robot's supervisor node, an
//! actuator output feeds nothing else, and the graph shows it all.

use std::collections::BTreeMap;
use std::sync::Arc;

use trocar_kinematics::SerialChain;
use trocar_msg::{Event, GripperCommand, GripperState, JointCommand, JointState, Message};

use crate::check::{Bound, GripperGuard, Guard, Source, port_of, problem, supervisor_key};
use crate::error::{Problem, Problems};
use crate::ffi::PluginLibrary;
use crate::graph::{Edge, Graph, Node, NodeKind, supervisor_node, supervisor_ports as sp};
use crate::safety::{RcmSetting, SafetyParams};
use crate::workspace::Workspace;

/// `(instance index, port)` of a key `trocar/<ws>/<instance>/<port>`.
pub(crate) fn key_owner(ws: &Workspace, key: &str) -> Option<(usize, String)> {
    let rest = key.strip_prefix(&format!("trocar/{}/", ws.name))?;
    let (inst, port) = rest.split_once('/')?;
    let i = ws.instances.iter().position(|i| i.name == inst)?;
    Some((i, port.to_string()))
}

fn first_output(lib: &PluginLibrary, t: u8) -> Option<String> {
    lib.info()
        .ports
        .iter()
        .find(|p| !p.input && p.msg_type == t)
        .map(|p| p.name.clone())
}

/// Puts a supervisor between every actuator input and its source: each
/// input of an actuator type is rebound to its robot's supervisor output.
pub(crate) fn guard_actuators(
    ws: &Workspace,
    libraries: &[Option<Arc<PluginLibrary>>],
    inputs: &mut [BTreeMap<String, String>],
    chains: &BTreeMap<String, SerialChain>,
    problems: &mut Vec<Problem>,
) -> Vec<Guard> {
    let mut guards: Vec<Guard> = Vec::new();
    let mut grippers = Vec::new();
    for (i, inst) in ws.instances.iter().enumerate() {
        let Some(lib) = &libraries[i] else { continue };
        let actuator_ports: Vec<(String, u8)> = lib
            .info()
            .ports
            .iter()
            .filter(|p| p.input && trocar_msg::is_actuator(p.msg_type))
            .map(|p| (p.name.clone(), p.msg_type))
            .collect();
        for (port, t) in actuator_ports {
            let Some(command_key) = inputs[i].get(&port).cloned() else {
                continue;
            };
            let Some(robot) = inst.robot.clone() else {
                problems.push(problem(
                    ws,
                    inst.at,
                    format!("`{}` takes actuator commands ({port}: {}) but has no robot: add robot = \"...\" (its supervisor needs the robot's model and limits)", inst.name, trocar_msg::type_name(t)),
                ));
                continue;
            };
            let Some(chain) = chains.get(&robot) else {
                continue;
            };
            if key_owner(ws, &command_key).is_none() {
                problems.push(problem(
                    ws,
                    inst.at,
                    format!("{}/{port} is bound to {command_key}; bind it to a controller's output (the supervisor goes in between by itself)", inst.name),
                ));
                continue;
            }
            if t == GripperCommand::TYPE_ID {
                grippers.push((
                    robot,
                    i,
                    port,
                    command_key,
                    first_output(lib, GripperState::TYPE_ID),
                ));
                continue;
            }
            if let Some(g) = guards.iter().find(|g| g.robot == robot) {
                problems.push(problem(
                    ws,
                    inst.robot_at,
                    format!(
                        "robot `{robot}` has a second commanded driver input ({}/{port}; the first is `{}`): one driver per robot",
                        inst.name, ws.instances[g.driver].name
                    ),
                ));
                continue;
            }
            let Some(state_port) = first_output(lib, JointState::TYPE_ID) else {
                problems.push(problem(
                    ws,
                    inst.plugin_at,
                    format!(
                        "driver `{}` publishes no JointState: its supervisor cannot watch it",
                        inst.name
                    ),
                ));
                continue;
            };
            let mut sources = vec![command_key.clone()];
            if let Some((c, _)) = key_owner(ws, &command_key)
                && let Some(clib) = &libraries[c]
            {
                for p in clib
                    .info()
                    .ports
                    .iter()
                    .filter(|p| p.input && p.msg_type != trocar_plugin_api::raw::MSG_ANY)
                {
                    if let Some(k) = inputs[c].get(&p.name)
                        && key_owner(ws, k).is_none_or(|(o, _)| o != i)
                        && !k.starts_with(&format!(
                            "trocar/{}/{}/",
                            ws.name,
                            crate::workspace::SUPERVISOR
                        ))
                        && !sources.contains(k)
                    {
                        sources.push(k.clone());
                    }
                }
            }
            let safe_key = supervisor_key(ws, &robot, sp::JOINT_COMMAND);
            inputs[i].insert(port.clone(), safe_key.clone());
            guards.push(Guard {
                robot: robot.clone(),
                driver: i,
                command_key,
                safe_key,
                state_key: ws.key(&inst.name, &state_port),
                wall_key: first_output(lib, trocar_msg::Metrics::TYPE_ID)
                    .map(|p| ws.key(&inst.name, &p)),
                gripper: None,
                sources,
                safety_instances: Vec::new(),
                chain: chain.clone(),
            });
        }
    }
    for (robot, i, port, command_key, state_port) in grippers {
        let inst = &ws.instances[i];
        let Some(g) = guards.iter_mut().find(|g| g.robot == robot) else {
            problems.push(problem(
                ws,
                inst.at,
                format!("{}/{port}: robot `{robot}`'s jaw is commanded but no instance takes its JointCommand; the supervisor needs the arm's driver too", inst.name),
            ));
            continue;
        };
        if let Some(other) = &g.gripper {
            problems.push(problem(
                ws,
                inst.at,
                format!(
                    "robot `{robot}` has a second commanded jaw input ({}/{port}; the first is {}/{}): one jaw per robot",
                    inst.name, ws.instances[other.driver].name, other.port
                ),
            ));
            continue;
        }
        let safe_key = supervisor_key(ws, &robot, sp::GRIPPER_COMMAND);
        inputs[i].insert(port.clone(), safe_key.clone());
        g.gripper = Some(GripperGuard {
            driver: i,
            port,
            command_key,
            safe_key,
            state_key: state_port.map(|p| ws.key(&inst.name, &p)),
        });
    }
    for (i, inst) in ws.instances.iter().enumerate().filter(|(_, i)| i.safety) {
        let Some(robot) = &inst.robot else { continue };
        let Some(g) = guards.iter_mut().find(|g| &g.robot == robot) else {
            problems.push(problem(
                ws,
                inst.at,
                format!("`{}` has safety = true, but robot `{robot}` has no supervisor (no instance takes its JointCommand)", inst.name),
            ));
            continue;
        };
        g.safety_instances.push(i);
        if let Some(lib) = &libraries[i] {
            for p in lib.info().ports.iter().filter(|p| !p.input) {
                let k = ws.key(&inst.name, &p.name);
                if !g.sources.contains(&k) {
                    g.sources.push(k);
                }
            }
        }
    }
    guards
}

/// An actuator output (a controller's JointCommand or GripperCommand) may
/// feed only actuator inputs, which its robot's supervisor feeds: never an
/// untyped input, where nothing would check it before a motor.
pub(crate) fn actuator_outputs_feed_actuators(
    ws: &Workspace,
    libraries: &[Option<Arc<PluginLibrary>>],
    bound: &[Bound],
    problems: &mut Vec<Problem>,
) {
    for b in bound {
        let Source::Instance(fi) = b.from else {
            continue;
        };
        if !trocar_msg::is_actuator(b.msg_type) {
            continue;
        }
        let to = port_of(libraries, b.to, &b.to_port);
        if to.is_some_and(|t| t.msg_type == b.msg_type) {
            continue;
        }
        let robot = ws.instances[fi].robot.as_deref().unwrap_or("<robot>");
        let which = if b.msg_type == JointCommand::TYPE_ID {
            "joint_command"
        } else {
            "gripper_command"
        };
        problems.push(problem(
            ws,
            b.at,
            format!(
                "{}/{} → {}/{}: {}/{} carries {}, an actuator command; it may feed only an actuator input (through the robot's supervisor). To record or watch it, bind what the driver really gets: from = \"supervisor/{robot}_{which}\"",
                ws.instances[fi].name,
                b.from_port,
                ws.instances[b.to].name,
                b.to_port,
                ws.instances[fi].name,
                b.from_port,
                trocar_msg::type_name(b.msg_type),
            ),
        ));
    }
}

type Built = (Graph, Vec<(crate::workspace::Location, String)>);

/// The graph of a checked workspace, with its schedule.
pub(crate) fn build_graph(
    ws: &Workspace,
    libraries: &[Arc<PluginLibrary>],
    bound: &[Bound],
    guards: &[Guard],
    safety: &BTreeMap<String, SafetyParams>,
) -> Result<Built, Problems> {
    let mut problems = Vec::new();
    let mut g = Graph::default();
    for (inst, lib) in ws.instances.iter().zip(libraries) {
        let k = lib.info().kind;
        g.nodes.push(Node {
            name: inst.name.clone(),
            plugin: inst.plugin.clone(),
            kind: trocar_plugin_api::Kind::from_raw(k)
                .map_or(NodeKind::Unknown(k), NodeKind::Plugin),
            robot: inst.robot.clone(),
            node: inst.node.clone(),
            instance: Some(g.nodes.len()),
        });
    }
    let mut ordered: Vec<&Guard> = guards.iter().collect();
    ordered.sort_by_key(|x| ws.robots.iter().position(|r| r.name == x.robot));
    let mut sup = BTreeMap::new();
    for x in &ordered {
        sup.insert(x.robot.clone(), g.nodes.len());
        g.nodes.push(Node {
            name: supervisor_node(&x.robot),
            plugin: "supervisor".into(),
            kind: NodeKind::Supervisor,
            robot: Some(x.robot.clone()),
            node: ws.instances[x.driver].node.clone(),
            instance: None,
        });
    }
    let mut rewired = Vec::new();
    let edge =
        |from: (usize, &str), to: (usize, &str), t: u8, feedback: bool, key: String, at| Edge {
            from: (from.0, from.1.to_string()),
            to: (to.0, to.1.to_string()),
            msg_type: t,
            feedback,
            key,
            at,
        };
    for b in bound {
        match &b.from {
            Source::Instance(fi) if trocar_msg::is_actuator(b.msg_type) => {
                let guard = guards.iter().find(|x| {
                    (x.driver == b.to && b.msg_type == JointCommand::TYPE_ID)
                        || x.gripper
                            .as_ref()
                            .is_some_and(|gr| gr.driver == b.to && gr.port == b.to_port)
                });
                let Some(guard) = guard else { continue };
                let s = sup[&guard.robot];
                let (port, safe) = if b.msg_type == JointCommand::TYPE_ID {
                    (sp::JOINT_COMMAND, guard.safe_key.clone())
                } else {
                    (
                        sp::GRIPPER_COMMAND,
                        supervisor_key(ws, &guard.robot, sp::GRIPPER_COMMAND),
                    )
                };
                let src = ws.key(&ws.instances[*fi].name, &b.from_port);
                g.edges.push(edge(
                    (*fi, &b.from_port),
                    (s, port),
                    b.msg_type,
                    b.feedback,
                    src,
                    Some(b.at),
                ));
                g.edges.push(edge(
                    (s, port),
                    (b.to, &b.to_port),
                    b.msg_type,
                    false,
                    safe,
                    Some(b.at),
                ));
                rewired.push((
                    b.at,
                    format!(
                        "{}/{} → {} → {}/{}",
                        ws.instances[*fi].name,
                        b.from_port,
                        supervisor_node(&guard.robot),
                        ws.instances[b.to].name,
                        b.to_port
                    ),
                ));
            }
            Source::Instance(_) | Source::Supervisor(Some(_)) => {
                let (node, key) = match &b.from {
                    Source::Instance(fi) => (*fi, ws.key(&ws.instances[*fi].name, &b.from_port)),
                    Source::Supervisor(Some(robot)) => {
                        let Some(s) = sup.get(robot) else {
                            problems.push(problem(
                                ws,
                                b.at,
                                format!("robot `{robot}` has no supervisor (no instance takes its JointCommand), so supervisor/{robot}_{} carries nothing", b.from_port),
                            ));
                            continue;
                        };
                        (*s, supervisor_key(ws, robot, &b.from_port))
                    }
                    Source::Supervisor(None) => continue,
                };
                g.edges.push(edge(
                    (node, &b.from_port),
                    (b.to, &b.to_port),
                    b.msg_type,
                    b.feedback,
                    key,
                    Some(b.at),
                ));
            }
            // Plugins' log lines come from the runtime itself, a window that
            // any place in the schedule reads whole (plugin_log.rs).
            Source::Supervisor(None) if b.from_port == sp::LOG => {}
            Source::Supervisor(None) => {
                for s in sup.values() {
                    let key = supervisor_key(ws, "", sp::EVENTS);
                    g.edges.push(edge(
                        (*s, sp::EVENTS),
                        (b.to, &b.to_port),
                        b.msg_type,
                        b.feedback,
                        key,
                        Some(b.at),
                    ));
                }
            }
        }
    }
    // The supervisors' own inputs: all read the previous cycle (feedback),
    // so that a sink watching the robot can stop it without a cycle.
    for x in &ordered {
        let s = sup[&x.robot];
        let add = |key: &str, port: &str, t: u8, g: &mut Graph| {
            if let Some((i, p)) = key_owner(ws, key) {
                g.edges
                    .push(edge((i, &p), (s, port), t, true, key.to_string(), None));
            }
        };
        add(&x.state_key, sp::JOINT_STATE, JointState::TYPE_ID, &mut g);
        if let Some(k) = &x.wall_key {
            add(k, sp::WALL, trocar_msg::Metrics::TYPE_ID, &mut g);
        }
        if let Some(k) = x.gripper.as_ref().and_then(|gr| gr.state_key.as_deref()) {
            add(k, sp::GRIPPER_STATE, GripperState::TYPE_ID, &mut g);
        }
        for (inst, lib) in ws.instances.iter().zip(libraries) {
            for p in lib.info().ports.iter().filter(|p| !p.input) {
                let key = ws.key(&inst.name, &p.name);
                if p.msg_type == trocar_msg::SafetyCommand::TYPE_ID {
                    add(&key, sp::SAFETY_COMMAND, p.msg_type, &mut g);
                } else if p.msg_type == Event::TYPE_ID {
                    add(&key, sp::ESTOP, p.msg_type, &mut g);
                }
            }
        }
        for key in &x.sources[1..] {
            let t = key_owner(ws, key)
                .and_then(|(i, p)| {
                    libraries[i]
                        .info()
                        .ports
                        .iter()
                        .find(|q| q.name == p)
                        .map(|q| q.msg_type)
                })
                .unwrap_or(trocar_plugin_api::raw::MSG_ANY);
            add(key, sp::WATCH, t, &mut g);
        }
        for o in ordered.iter().filter(|o| o.robot != x.robot) {
            if has_shaft(safety.get(&o.robot)) {
                add(&o.state_key, sp::SHAFTS, JointState::TYPE_ID, &mut g);
            }
        }
    }
    if let Err(c) = g.schedule() {
        let path: Vec<String> = c
            .edges
            .iter()
            .map(|e| {
                let e = &g.edges[*e];
                format!(
                    "{} → {}{}",
                    g.endpoint(&e.from),
                    g.endpoint(&e.to),
                    e.at.map_or_else(String::new, |l| format!(" (line {})", l.line))
                )
            })
            .collect();
        let at = c.edges.iter().find_map(|e| g.edges[*e].at);
        problems.push(crate::error::Problem {
            file: ws.path.clone(),
            at,
            message: format!(
                "these bindings form a cycle the schedule cannot order: {}; one of them must be a feedback edge (it reads the previous cycle's message): write feedback = true on that binding, or declare the plugin's input as feedback (input(feedback) in export_plugin!, TROCAR_PORT_FEEDBACK in C)",
                path.join(", ")
            ),
        });
    }
    if problems.is_empty() {
        Ok((g, rewired))
    } else {
        Err(Problems(problems))
    }
}

/// Whether a robot with these parameters holds an instrument shaft that
/// the other robots keep clear of.
pub(crate) fn has_shaft(p: Option<&SafetyParams>) -> bool {
    p.is_some_and(|p| p.rcm != RcmSetting::Off && p.shaft_margin_m >= 0.0)
}

//! One workspace across several processes: which instances run here, what
//! this process publishes and needs from the others, and the interface a
//! network bus (the Zenoh bridge, `bridges/zenoh`) implements.
//!
//! The runtime knows no network: it hands a [`NodePlan`] to a [`Remote`],
//! forwards every local publication to it, and each cycle takes what it
//! received — validated like every other message: the wrong type, version,
//! length, or a NaN is dropped and counted, never applied.

use std::collections::{BTreeMap, BTreeSet};

use trocar_msg::{Event, Message, SafetyCommand};
use trocar_plugin_api::raw;

use crate::check::Checked;
use crate::error::{Error, Problem, Problems};
use crate::workspace::SUPERVISOR;

pub use crate::net::{Incoming, Link, Remote, Source};

/// What one process of a workspace does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodePlan {
    /// The workspace name (the second segment of every key).
    pub workspace: String,
    /// The nodes this process runs (empty: every instance runs here).
    pub nodes: Vec<String>,
    /// Per workspace instance: whether it runs here.
    pub local: Vec<bool>,
    /// The other nodes of the workspace (to wait for).
    pub others: Vec<String>,
    /// Keys this process publishes (its instances' outputs and its
    /// supervisors' outputs).
    pub publish: Vec<String>,
    /// Keys this process reads that other processes (or outside programs)
    /// publish, with the message type each must carry.
    pub subscribe: Vec<(String, u8)>,
    /// The local instances (each declares a liveliness token).
    pub alive: Vec<String>,
    /// The remote instances that local supervisors depend on (their
    /// controller and its inputs): losing one holds the robot.
    pub watch: Vec<String>,
    /// The keys above with the source each is sent as or must come from.
    pub link: Link,
}

impl NodePlan {
    /// The node of every instance (`None` when not placed).
    #[must_use]
    pub fn node_names(checked: &Checked) -> BTreeSet<String> {
        checked
            .workspace
            .instances
            .iter()
            .filter_map(|i| i.node.clone())
            .collect()
    }
}

/// Plans the process that runs `nodes` of a checked workspace (every
/// instance when `nodes` is empty).
///
/// # Errors
/// When `nodes` names a node no instance is placed on, or an instance has
/// no node while nodes are asked for.
pub fn plan(checked: &Checked, nodes: &[String]) -> Result<NodePlan, Error> {
    let ws = &checked.workspace;
    let all = NodePlan::node_names(checked);
    let mut problems = Vec::new();
    if !nodes.is_empty() {
        for n in nodes {
            if !all.contains(n) {
                problems.push(Problem {
                    file: ws.path.clone(),
                    at: None,
                    message: format!(
                        "--node {n}: no instance is placed on node `{n}` (nodes: {})",
                        all.iter().cloned().collect::<Vec<_>>().join(", ")
                    ),
                });
            }
        }
        for i in ws.instances.iter().filter(|i| i.node.is_none()) {
            problems.push(Problem {
                file: ws.path.clone(),
                at: Some(i.at),
                message: format!(
                    "instance `{}` has no node: with --node every instance needs node = \"…\"",
                    i.name
                ),
            });
        }
    }
    if !problems.is_empty() {
        return Err(Problems(problems).into());
    }
    let local: Vec<bool> = ws
        .instances
        .iter()
        .map(|i| nodes.is_empty() || i.node.as_ref().is_some_and(|n| nodes.contains(n)))
        .collect();
    let index: BTreeMap<&str, usize> = ws
        .instances
        .iter()
        .enumerate()
        .map(|(k, i)| (i.name.as_str(), k))
        .collect();
    let producer_local = |key: &str| producer(checked, &index, key).map(|k| local[k]);
    let type_of = |key: &str| -> u8 {
        let Some(rest) = key.strip_prefix(&format!("trocar/{}/", ws.name)) else {
            return raw::MSG_ANY;
        };
        let Some((inst, port)) = rest.split_once('/') else {
            return raw::MSG_ANY;
        };
        if inst == SUPERVISOR {
            return match port {
                "events" => Event::TYPE_ID,
                "log" => trocar_msg::Log::TYPE_ID,
                "command" | "estop" => SafetyCommand::TYPE_ID,
                p if p.ends_with("_joint_command") => trocar_msg::JointCommand::TYPE_ID,
                p if p.ends_with("_gripper_command") => trocar_msg::GripperCommand::TYPE_ID,
                _ => trocar_msg::Metrics::TYPE_ID,
            };
        }
        index
            .get(inst)
            .and_then(|k| {
                checked.libraries[*k]
                    .info()
                    .ports
                    .iter()
                    .find(|p| !p.input && p.name == port)
            })
            .map_or(raw::MSG_ANY, |p| p.msg_type)
    };
    let mut publish = BTreeSet::new();
    let mut subscribe = BTreeMap::new();
    let mut watch = BTreeSet::new();
    // Plugins' log lines: every process with instances sends its own when
    // anything reads them; a process that reads them hears the others
    // (plugin_log.rs merges; it publishes and subscribes alike).
    let log_key = ws.key(SUPERVISOR, "log");
    let log_read = checked
        .inputs
        .iter()
        .any(|m| m.values().any(|k| *k == log_key));
    let log_here = (0..ws.instances.len())
        .any(|k| local[k] && checked.inputs[k].values().any(|key| *key == log_key));
    if log_read && local.iter().any(|l| *l) {
        publish.insert(log_key.clone());
    }
    for (k, inst) in ws.instances.iter().enumerate() {
        if !local[k] {
            continue;
        }
        for p in checked.libraries[k]
            .info()
            .ports
            .iter()
            .filter(|p| !p.input)
        {
            publish.insert(ws.key(&inst.name, &p.name));
        }
        for key in checked.inputs[k].values() {
            if producer_local(key) != Some(true) {
                subscribe.insert(key.clone(), type_of(key));
            }
        }
    }
    for g in checked.guards.iter().filter(|g| local[g.driver]) {
        publish.insert(g.safe_key.clone());
        if let Some(gr) = &g.gripper {
            publish.insert(gr.safe_key.clone());
            for key in std::iter::once(&gr.command_key).chain(gr.state_key.as_ref()) {
                if producer_local(key) != Some(true) {
                    subscribe.insert(key.clone(), type_of(key));
                }
            }
        }
        publish.insert(ws.key(SUPERVISOR, &format!("{}_state", g.robot)));
        publish.insert(ws.key(SUPERVISOR, "events"));
        for key in &g.sources {
            if producer_local(key) != Some(true) {
                subscribe.insert(key.clone(), type_of(key));
                if let Some(inst) = key
                    .strip_prefix(&format!("trocar/{}/", ws.name))
                    .and_then(|r| r.split('/').next())
                {
                    watch.insert(inst.to_string());
                }
            }
        }
        subscribe.insert(ws.key(SUPERVISOR, "command"), SafetyCommand::TYPE_ID);
        subscribe.insert(ws.key(SUPERVISOR, "estop"), SafetyCommand::TYPE_ID);
        publish.insert(ws.key(SUPERVISOR, "ack"));
        // The other robots' states, for the shaft distance check.
        for o in checked.guards.iter().filter(|o| o.robot != g.robot) {
            if !local[o.driver] {
                subscribe.insert(o.state_key.clone(), trocar_msg::JointState::TYPE_ID);
            }
        }
        // Orders and e-stops from instances elsewhere.
        for (j, inst) in ws.instances.iter().enumerate() {
            if local[j] {
                continue;
            }
            for p in checked.libraries[j]
                .info()
                .ports
                .iter()
                .filter(|p| !p.input)
            {
                if p.msg_type == SafetyCommand::TYPE_ID || p.msg_type == Event::TYPE_ID {
                    subscribe.insert(ws.key(&inst.name, &p.name), p.msg_type);
                }
            }
        }
    }
    for key in &publish {
        subscribe.remove(key);
    }
    if log_here && !nodes.is_empty() {
        subscribe.insert(log_key, trocar_msg::Log::TYPE_ID);
    }
    // Who sends as whom: every key this process publishes, and the bound
    // source of every key it reads (none for keys with many senders).
    let here = Source {
        node: nodes.first().cloned().unwrap_or_default(),
        instance: SUPERVISOR.to_string(),
    };
    let source_of = |key: &str| {
        producer(checked, &index, key).map(|k| Source {
            node: ws.instances[k].node.clone().unwrap_or_default(),
            instance: if key.starts_with(&ws.key(SUPERVISOR, "")) {
                SUPERVISOR.to_string()
            } else {
                ws.instances[k].name.clone()
            },
        })
    };
    let link = Link {
        publish: publish
            .iter()
            .map(|k| (k.clone(), source_of(k).unwrap_or_else(|| here.clone())))
            .collect(),
        subscribe: subscribe
            .iter()
            .map(|(k, t)| (k.clone(), (*t, source_of(k))))
            .collect(),
        max_age_ns: ws.security.max_age_ns,
    };
    let others = all
        .iter()
        .filter(|n| !nodes.is_empty() && !nodes.contains(n))
        .cloned()
        .collect();
    Ok(NodePlan {
        workspace: ws.name.clone(),
        nodes: nodes.to_vec(),
        alive: ws
            .instances
            .iter()
            .zip(&local)
            .filter(|(_, l)| **l)
            .map(|(i, _)| i.name.clone())
            .collect(),
        local,
        others,
        publish: publish.into_iter().collect(),
        subscribe: subscribe.into_iter().collect(),
        watch: watch.into_iter().collect(),
        link,
    })
}

/// The instance that publishes `key`: its own, or for a supervisor's
/// outputs the robot's driver (`None` for keys with many publishers or
/// publishers outside: `supervisor/events`, `command`, `estop`, `ack`).
fn producer(checked: &Checked, index: &BTreeMap<&str, usize>, key: &str) -> Option<usize> {
    let ws = &checked.workspace;
    let rest = key.strip_prefix(&format!("trocar/{}/", ws.name))?;
    let (inst, port) = rest.split_once('/')?;
    if inst == SUPERVISOR {
        let g = checked.guards.iter().find(|g| {
            ["_joint_command", "_gripper_command", "_state"]
                .iter()
                .any(|s| port.strip_suffix(s) == Some(g.robot.as_str()))
        })?;
        return Some(g.driver);
    }
    index.get(inst).copied()
}

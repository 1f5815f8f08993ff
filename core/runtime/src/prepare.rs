//! Creating a checked workspace's instances and laying out the bus: each
//! input bound to its key (feedback inputs to the previous-cycle copy), each
//! supervisor node's slots, and the schedule of what runs in this process.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use trocar_msg::{Event, Message, Metrics, SafetyCommand};

use crate::bus::{Bus, Ports};
use crate::check::{Checked, supervisor_key};
use crate::distributed::NodePlan;
use crate::error::{Error, Problem, Problems};
use crate::ffi::PluginInstance;
use crate::graph::{NodeKind, supervisor_ports as sp};
use crate::supervisor_node::{Jaw, OtherShaft, SupervisorNode};
use crate::workspace::{Instance, Location, SUPERVISOR, Workspace, instance_config};

/// One step of the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Step {
    /// A local instance (index into `Prepared::instances`).
    Instance(usize),
    /// A local supervisor (index into `Prepared::supervisors`).
    Supervisor(usize),
}

/// A created instance of this process.
#[derive(Debug)]
pub(crate) struct Local {
    pub(crate) name: String,
    pub(crate) plugin: PluginInstance,
    /// Output port name → bus slot and message type.
    pub(crate) outputs: BTreeMap<String, (usize, u8)>,
    /// The supervisor it watches (`safety = true`), local index.
    pub(crate) guards: Option<usize>,
    pub(crate) tolerate: bool,
}

/// A workspace ready to run: every instance created.
#[derive(Debug)]
pub struct Prepared {
    pub(crate) workspace: Workspace,
    pub(crate) bus: Bus,
    pub(crate) instances: Vec<Local>,
    pub(crate) supervisors: Vec<SupervisorNode>,
    pub(crate) steps: Vec<Step>,
    pub(crate) order: Vec<String>,
    pub(crate) metrics_keys: Vec<(String, usize)>,
    pub(crate) run_dir: PathBuf,
    pub(crate) events_slot: usize,
    /// Plugins' log lines (`supervisor/log`).
    pub(crate) plugin_log: crate::plugin_log::PluginLog,
    /// Keys this process publishes to and reads from the network.
    pub(crate) link: crate::net::Link,
}

/// Creates every instance of a checked workspace (in schedule order),
/// writing the logs' directory. Nothing runs yet.
///
/// # Errors
/// [`Error::Workspace`]: every instance whose `create` fails, each with the
/// line of the configuration key its reason names (else the instance's);
/// instances already created are destroyed.
pub fn prepare(checked: Checked, run_dir: &Path) -> Result<Prepared, Error> {
    prepare_inner(checked, run_dir, None)
}

/// [`prepare`] for one process of a distributed run: only the instances
/// (and supervisors) of `plan`'s nodes are created; the keys it needs from
/// other processes get bus slots, filled from a [`crate::bus::Remote`] once
/// [`Prepared::attach`]ed.
///
/// # Errors
/// As [`prepare`].
pub fn prepare_node(checked: Checked, run_dir: &Path, plan: &NodePlan) -> Result<Prepared, Error> {
    prepare_inner(checked, run_dir, Some(plan))
}

/// Where in the instance's table the reason of a failed `create` points:
/// the configuration key it names first (whole words only), else the
/// instance itself.
#[must_use]
pub fn create_problem_at(inst: &Instance, reason: &str) -> Location {
    let word = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut best: Option<(usize, Location)> = None;
    for (key, at) in &inst.config_at {
        let mut from = 0;
        while let Some(p) = reason[from..].find(key.as_str()) {
            let s = from + p;
            let e = s + key.len();
            let before = reason[..s].chars().next_back().is_none_or(|c| !word(c));
            let after = reason[e..].chars().next().is_none_or(|c| !word(c));
            if before && after {
                if best.is_none_or(|(b, _)| s < b) {
                    best = Some((s, *at));
                }
                break;
            }
            from = e;
        }
    }
    best.map_or(inst.at, |(_, at)| at)
}

fn prepare_inner(
    checked: Checked,
    run_dir: &Path,
    plan: Option<&NodePlan>,
) -> Result<Prepared, Error> {
    let local = |k: usize| plan.is_none_or(|p| p.local[k]);
    let Checked {
        workspace: ws,
        libraries,
        inputs,
        feedback,
        safety,
        guards,
        graph,
        ..
    } = checked;
    std::fs::create_dir_all(run_dir).map_err(|e| {
        Error::Workspace(Problems::one(Problem {
            file: run_dir.to_path_buf(),
            at: None,
            message: format!("cannot create the run directory: {e}"),
        }))
    })?;
    let _ = std::fs::copy(&ws.path, run_dir.join("workspace.toml"));
    let mut bus = Bus::default();
    let mut metrics_keys = Vec::new();
    let mut created: Vec<Option<Local>> = (0..ws.instances.len()).map(|_| None).collect();
    let mut problems = Vec::new();
    let instance_order = graph.order.iter().filter_map(|n| graph.nodes[*n].instance);
    for k in instance_order.filter(|k| local(*k)) {
        let (inst, lib) = (&ws.instances[k], &libraries[k]);
        let mut ports = Ports::default();
        let mut outs = BTreeMap::new();
        for p in &lib.info().ports {
            if p.input {
                let slot = inputs[k].get(&p.name).map(|key| {
                    if feedback[k].contains(&p.name) {
                        bus.delayed(key)
                    } else {
                        bus.slot(key)
                    }
                });
                ports.add_input(&p.name, slot);
            } else {
                let key = ws.key(&inst.name, &p.name);
                let slot = bus.slot(&key);
                outs.insert(p.name.clone(), (slot, p.msg_type));
                if p.msg_type == Metrics::TYPE_ID {
                    metrics_keys.push((key, slot));
                }
                ports.add_output(&p.name, slot, p.msg_type);
            }
        }
        let config = instance_config(&ws, inst, run_dir, &inputs[k], lib.info().config.as_deref());
        match PluginInstance::create(lib, ports, &inst.name, &config) {
            Ok(plugin) => {
                created[k] = Some(Local {
                    name: inst.name.clone(),
                    plugin,
                    outputs: outs,
                    guards: None,
                    tolerate: inst.tolerate_faults,
                });
            }
            Err(reason) => problems.push(Problem {
                file: ws.path.clone(),
                at: Some(create_problem_at(inst, &reason)),
                message: format!("instance `{}` ({}): {reason}", inst.name, inst.plugin),
            }),
        }
    }
    if !problems.is_empty() {
        // Destroyed here, each exactly once, before anything ran.
        drop(created);
        return Err(Error::Workspace(Problems(problems)));
    }
    // Orders from the outside keys arrive with the cycle; orders and e-stop
    // events of instances are read as of the previous cycle (feedback).
    // Engage, reset and hold-release come only from `supervisor/command`
    // (operators' credentials, by the network's access control) and from
    // instances on operator nodes ([security] operators) or on no node.
    let mut orders = vec![
        (bus.slot(&ws.key(SUPERVISOR, "command")), None),
        (
            bus.slot(&ws.key(SUPERVISOR, "estop")),
            Some(format!(
                "{} takes e-stop and hold only; engage and reset go to {} (operators)",
                ws.key(SUPERVISOR, "estop"),
                ws.key(SUPERVISOR, "command")
            )),
        ),
    ];
    let mut events = Vec::new();
    for (inst, lib) in ws.instances.iter().zip(&libraries) {
        for p in lib.info().ports.iter().filter(|p| !p.input) {
            if p.msg_type == SafetyCommand::TYPE_ID {
                let limit = inst
                    .node
                    .as_ref()
                    .filter(|n| !ws.security.is_operator(n))
                    .map(|n| {
                        format!(
                            "`{}` runs on node `{n}`, which is not an operator (list it under [security] operators)",
                            inst.name
                        )
                    });
                orders.push((bus.delayed(&ws.key(&inst.name, &p.name)), limit));
            } else if p.msg_type == Event::TYPE_ID {
                events.push(bus.delayed(&ws.key(&inst.name, &p.name)));
            }
        }
    }
    let ack = bus.slot(&ws.key(SUPERVISOR, "ack"));
    let events_slot = bus.slot(&supervisor_key(&ws, "", sp::EVENTS));
    let remote = ws
        .instances
        .iter()
        .enumerate()
        .filter(|(k, _)| !local(*k))
        .map(|(_, i)| i.name.clone())
        .collect();
    let plugin_log =
        crate::plugin_log::PluginLog::new(bus.slot(&supervisor_key(&ws, "", sp::LOG)), remote);
    let period = 1.0 / ws.rate_hz;
    let mut supervisors = Vec::new();
    let mut sup_of_robot = BTreeMap::new();
    for g in guards.iter().filter(|g| local(g.driver)) {
        let Some(params) = safety.get(&g.robot).cloned() else {
            continue;
        };
        let mut sup = crate::safety::Supervisor::new(
            &g.robot,
            g.chain.clone(),
            params,
            period,
            g.sources.clone(),
        );
        if let Some(r) = ws.robot(&g.robot) {
            sup.set_start(&r.initial_joints);
        }
        let metrics_key = supervisor_key(&ws, &g.robot, sp::STATE);
        let metrics = bus.slot(&metrics_key);
        metrics_keys.push((metrics_key, metrics));
        let prefix = format!("trocar/{}/", ws.name);
        let watched = g
            .sources
            .iter()
            .filter_map(|k| k.strip_prefix(&prefix).and_then(|r| r.split('/').next()))
            .map(str::to_string)
            .collect();
        let others = guards
            .iter()
            .filter(|o| o.robot != g.robot && crate::supervision::has_shaft(safety.get(&o.robot)))
            .map(|o| OtherShaft {
                robot: o.robot.clone(),
                chain: o.chain.clone(),
                state: bus.delayed(&o.state_key),
                length: safety.get(&o.robot).map_or(0.0, |p| p.shaft_length_m),
                prev: None,
            })
            .collect();
        let jaw = g.gripper.as_ref().map(|gr| Jaw {
            command: (bus.slot(&gr.command_key), 0),
            state: gr.state_key.as_ref().map(|k| (bus.delayed(k), 0)),
            out: bus.slot(&gr.safe_key),
            measured: None,
            target: None,
            forwarded: 0,
            dropped: 0,
            holds_sent: 0,
        });
        sup_of_robot.insert(g.robot.clone(), supervisors.len());
        for i in &g.safety_instances {
            if let Some(l) = created[*i].as_mut() {
                l.guards = Some(supervisors.len());
            }
        }
        supervisors.push(SupervisorNode {
            sup,
            watched,
            command: (bus.slot(&g.command_key), 0),
            state: (bus.delayed(&g.state_key), 0),
            wall: g.wall_key.as_ref().map(|k| (bus.delayed(k), 0)),
            wall_force_max: 0.0,
            upstream: g.sources[1..].iter().map(|k| (bus.delayed(k), 0)).collect(),
            out: bus.slot(&g.safe_key),
            metrics,
            orders: orders.iter().map(|(o, l)| ((*o, 0), l.clone())).collect(),
            ack,
            events: events.iter().map(|o| (*o, 0)).collect(),
            transitions: Vec::new(),
            others,
            jaw,
            shaft_distance: None,
            shaft_distance_min: f64::INFINITY,
            metrics_msg: trocar_msg::Metrics::default(),
            encoded: Vec::new(),
        });
    }
    // The schedule of this process, and its instances in that order.
    let mut instances = Vec::new();
    let mut steps = Vec::new();
    let mut order = Vec::new();
    for &n in &graph.order {
        let node = &graph.nodes[n];
        match (node.kind, node.instance) {
            (NodeKind::Supervisor, _) => {
                if let Some(s) = node.robot.as_ref().and_then(|r| sup_of_robot.get(r)) {
                    steps.push(Step::Supervisor(*s));
                    order.push(node.name.clone());
                }
            }
            (_, Some(k)) => {
                if let Some(l) = created[k].take() {
                    steps.push(Step::Instance(instances.len()));
                    instances.push(l);
                    order.push(node.name.clone());
                }
            }
            _ => {}
        }
    }
    let link = plan.map_or_else(
        || crate::net::Link {
            publish: BTreeMap::new(),
            subscribe: BTreeMap::new(),
            max_age_ns: ws.security.max_age_ns,
        },
        |p| p.link.clone(),
    );
    Ok(Prepared {
        workspace: ws,
        bus,
        instances,
        supervisors,
        steps,
        order,
        metrics_keys,
        run_dir: run_dir.to_path_buf(),
        events_slot,
        plugin_log,
        link,
    })
}

impl Prepared {
    /// The workspace.
    #[must_use]
    pub fn workspace(&self) -> &Workspace {
        &self.workspace
    }

    /// The schedule of this process: node names in stepping order.
    #[must_use]
    pub fn order(&self) -> &[String] {
        &self.order
    }

    /// Connects a network bus: every local publication on a key this
    /// process owns is also sent to it, and what it receives for the keys
    /// this process reads is validated and put on the local bus at the
    /// start of each cycle.
    pub fn attach(&mut self, remote: Box<dyn crate::bus::Remote>) {
        self.bus.attach(remote, &self.link);
    }
}

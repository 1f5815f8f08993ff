//! Checking a workspace against its robots and plugins, and turning it into
//! the runtime graph ([`crate::graph`]): every binding type-checked, every
//! actuator input fed through its robot's supervisor, the schedule from the
//! graph.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use trocar_kinematics::SerialChain;
use trocar_msg::{GripperCommand, JointCommand, Message};
use trocar_plugin_api::raw;

use crate::discovery::{find_plugin, plugin_search_path};
use crate::error::{Error, Problem, Problems};
use crate::ffi::{PluginLibrary, PortInfo};
use crate::graph::Graph;
use crate::safety::SafetyParams;
use crate::workspace::{Location, SUPERVISOR, Workspace};

/// A workspace checked against its plugins and robots: everything loads,
/// every binding type-checks, every typed input is bound, every actuator is
/// supervised, and the graph has a schedule.
#[derive(Debug)]
pub struct Checked {
    /// The workspace.
    pub workspace: Workspace,
    /// Each instance's plugin library, in instance order.
    pub libraries: Vec<Arc<PluginLibrary>>,
    /// For each instance, input port name → the key it reads (actuator
    /// inputs: their supervisor's output).
    pub inputs: Vec<BTreeMap<String, String>>,
    /// For each instance, the inputs that are feedback edges (they read the
    /// previous cycle's message).
    pub feedback: Vec<BTreeSet<String>>,
    /// Robot name → number of joints.
    pub robots: BTreeMap<String, usize>,
    /// Robot name → its effective safety parameters.
    pub safety: BTreeMap<String, SafetyParams>,
    /// The robots with an actuator, each guarded by a supervisor node.
    pub guards: Vec<Guard>,
    /// The runtime graph and its schedule.
    pub graph: Graph,
    /// Actuator bindings as they run: the binding's place and
    /// `controller/port → supervisor/<robot> → driver/port`.
    pub rewired: Vec<(Location, String)>,
}

/// A robot's actuators, guarded by its supervisor node.
#[derive(Debug, Clone)]
pub struct Guard {
    /// The robot.
    pub robot: String,
    /// The instance taking its JointCommand (index in the workspace).
    pub driver: usize,
    /// The key the controller publishes the command on.
    pub command_key: String,
    /// The key the supervisor forwards checked commands on.
    pub safe_key: String,
    /// The driver's JointState output key.
    pub state_key: String,
    /// The driver's first Metrics output key, if it has one: where a
    /// physics driver reports the force on the abdominal wall.
    pub wall_key: Option<String>,
    /// The robot's jaw, when an instance takes its GripperCommand.
    pub gripper: Option<GripperGuard>,
    /// Keys watched for staleness: the command first, then the
    /// controller's own inputs (except the robot's feedback), then the
    /// outputs of the robot's `safety = true` instances.
    pub sources: Vec<String>,
    /// The robot's `safety = true` instances (workspace indices).
    pub safety_instances: Vec<usize>,
    pub(crate) chain: SerialChain,
}

/// A robot's jaw, guarded like its joints.
#[derive(Debug, Clone)]
pub struct GripperGuard {
    /// The instance taking the GripperCommand.
    pub driver: usize,
    /// Its input port.
    pub port: String,
    /// The key the controller publishes the command on.
    pub command_key: String,
    /// The key the supervisor forwards on.
    pub safe_key: String,
    /// The driver's GripperState output key, if it has one.
    pub state_key: Option<String>,
}

pub(crate) fn problem(ws: &Workspace, at: Location, message: String) -> Problem {
    Problem {
        file: ws.path.clone(),
        at: Some(at),
        message,
    }
}

/// The key of supervisor port `port` of `robot`: `supervisor/<robot>_<port>`
/// (`supervisor/events` and `supervisor/log` are one key for every robot).
#[must_use]
pub fn supervisor_key(ws: &Workspace, robot: &str, port: &str) -> String {
    use crate::graph::supervisor_ports as sp;
    if port == sp::EVENTS || port == sp::LOG {
        ws.key(SUPERVISOR, port)
    } else {
        ws.key(SUPERVISOR, &format!("{robot}_{port}"))
    }
}

/// One resolved binding, before the graph is built.
#[derive(Debug, Clone)]
pub(crate) struct Bound {
    /// The source: an instance index, or a supervisor's robot (`None` for
    /// `supervisor/events`, which every supervisor publishes).
    pub(crate) from: Source,
    pub(crate) from_port: String,
    pub(crate) to: usize,
    pub(crate) to_port: String,
    pub(crate) msg_type: u8,
    pub(crate) feedback: bool,
    pub(crate) at: Location,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Source {
    Instance(usize),
    Supervisor(Option<String>),
}

/// Checks `ws`: robots load and their initial joints fit; plugins are found
/// and pass the ABI check; bindings name existing ports of matching types;
/// no input is bound twice and every typed input is bound; every actuator
/// input is fed by its robot's supervisor; the graph has a schedule.
///
/// # Errors
/// [`Error::Workspace`]: every problem found, each with file and line.
pub fn check(ws: Workspace) -> Result<Checked, Error> {
    let mut problems = Vec::new();
    crate::paths::check_write_paths(&ws, &mut problems);
    let (robots, chains, safety) = load_robots(&ws, &mut problems);
    let libraries = load_plugins(&ws, &mut problems);
    check_declared_config(&ws, &libraries, &mut problems);
    let (mut inputs, bound) = resolve_bindings(&ws, &libraries, &mut problems);
    require_typed_inputs(&ws, &libraries, &inputs, &mut problems);
    let guards =
        crate::supervision::guard_actuators(&ws, &libraries, &mut inputs, &chains, &mut problems);
    crate::supervision::actuator_outputs_feed_actuators(&ws, &libraries, &bound, &mut problems);
    if !problems.is_empty() {
        return Err(Problems(problems).into());
    }
    let libraries: Vec<Arc<PluginLibrary>> = libraries.into_iter().flatten().collect();
    let (graph, rewired) =
        crate::supervision::build_graph(&ws, &libraries, &bound, &guards, &safety)
            .map_err(Error::Workspace)?;
    let mut feedback: Vec<BTreeSet<String>> = vec![BTreeSet::new(); ws.instances.len()];
    for e in graph.edges.iter().filter(|e| e.feedback) {
        if let Some(i) = graph.nodes[e.to.0].instance {
            feedback[i].insert(e.to.1.clone());
        }
    }
    Ok(Checked {
        libraries,
        workspace: ws,
        inputs,
        feedback,
        robots,
        safety,
        guards,
        graph,
        rewired,
    })
}

type Robots = (
    BTreeMap<String, usize>,
    BTreeMap<String, SerialChain>,
    BTreeMap<String, SafetyParams>,
);

fn load_robots(ws: &Workspace, problems: &mut Vec<Problem>) -> Robots {
    let mut robots = BTreeMap::new();
    let mut chains = BTreeMap::new();
    let mut safety = BTreeMap::new();
    for r in &ws.robots {
        match trocar_kinematics::load_robot_in_room(
            &r.model,
            r.base_link.as_deref(),
            r.tip_link.as_deref(),
            r.base.as_ref(),
        ) {
            Ok(chain) => {
                if let Err(e) = chain.check_within_limits(&r.initial_joints) {
                    problems.push(problem(
                        ws,
                        r.at,
                        format!("robot `{}`: initial_joints: {e}", r.name),
                    ));
                }
                match crate::safety::resolve(&r.safety, &chain) {
                    Ok(mut p) => {
                        if let Some(m) = registered_rcm(r, &chain, &mut p) {
                            problems.push(problem(ws, r.at, format!("robot `{}`: {m}", r.name)));
                        }
                        safety.insert(r.name.clone(), p);
                    }
                    Err(list) => {
                        for m in list {
                            problems.push(problem(
                                ws,
                                r.safety_at,
                                format!("robot `{}`: {m}", r.name),
                            ));
                        }
                    }
                }
                robots.insert(r.name.clone(), chain.dof());
                chains.insert(r.name.clone(), chain);
            }
            Err(e) => problems.push(problem(ws, r.at, format!("robot `{}`: {e}", r.name))),
        }
    }
    (robots, chains, safety)
}

/// The supervisor's RCM from the robot's registered trocar, where it has
/// one and its `safety.rcm` is not given: the point the RCM controllers
/// use, so that the two cannot disagree. A registered point farther than
/// its `max_offset_mm` (or the supervisor's RCM bound) from the effector at
/// the initial joints is a problem (returned), as the controllers refuse
/// it.
fn registered_rcm(
    r: &crate::workspace::Robot,
    chain: &SerialChain,
    p: &mut SafetyParams,
) -> Option<String> {
    let t = match trocar_kinematics::registered_trocar(r.trocar.as_ref()) {
        Ok(Some(t)) => t,
        Ok(None) => return None,
        Err(e) => return Some(e.to_string()),
    };
    let d = match t.check_at(chain, &r.initial_joints) {
        Ok(d) => d,
        Err(e) => return Some(e.to_string()),
    };
    if r.safety.rcm.is_some() {
        return None; // Given explicitly: the supervisor keeps it.
    }
    p.rcm = crate::safety::RcmSetting::Registered(t.point);
    // The shaft at the start pose passes within `d` of the point: farther
    // than the bound, the supervisor would refuse the first command.
    (d > p.rcm_bound_m).then(|| {
        format!(
            "the registered trocar is {:.2} mm from the effector at the initial joints, more than safety.rcm_bound_mm ({:.2} mm): the supervisor would refuse the first command; register again, start the arm at the trocar, or raise the bound",
            d * 1e3,
            p.rcm_bound_m * 1e3
        )
    })
}

fn load_plugins(ws: &Workspace, problems: &mut Vec<Problem>) -> Vec<Option<Arc<PluginLibrary>>> {
    let dirs = plugin_search_path(&ws.plugin_dirs);
    let mut libraries = Vec::new();
    for inst in &ws.instances {
        let lib = match find_plugin(&inst.plugin, &dirs) {
            None => {
                problems.push(problem(
                    ws,
                    inst.plugin_at,
                    format!(
                        "instance `{}`: {}",
                        inst.name,
                        crate::discovery::not_found_message(&inst.plugin, &dirs)
                    ),
                ));
                None
            }
            Some(path) => match PluginLibrary::load(&path) {
                Ok(lib) if lib.info().name != inst.plugin => {
                    problems.push(problem(
                        ws,
                        inst.plugin_at,
                        format!(
                            "instance `{}`: {} says it is plugin `{}`, not `{}`",
                            inst.name,
                            path.display(),
                            lib.info().name,
                            inst.plugin
                        ),
                    ));
                    None
                }
                Ok(lib) => Some(lib),
                Err(e) => {
                    problems.push(problem(
                        ws,
                        inst.plugin_at,
                        format!("instance `{}`: {e}", inst.name),
                    ));
                    None
                }
            },
        };
        libraries.push(lib);
    }
    libraries
}

/// Every instance's `config` against its plugin's declared keys (ABI 1.2):
/// an unknown key or a value of the wrong type at that key's line (with the
/// nearest declared name), a required key left out at the instance's.
fn check_declared_config(
    ws: &Workspace,
    libraries: &[Option<Arc<PluginLibrary>>],
    problems: &mut Vec<Problem>,
) {
    for (inst, lib) in ws.instances.iter().zip(libraries) {
        let Some(keys) = lib.as_ref().and_then(|l| l.info().config.as_deref()) else {
            continue;
        };
        for p in trocar_plugin_api::declared::validate(&inst.plugin, keys, &inst.config) {
            let at = p
                .key
                .as_ref()
                .and_then(|k| inst.config_at.get(k))
                .copied()
                .unwrap_or(inst.at);
            problems.push(problem(
                ws,
                at,
                format!("instance `{}`: {}", inst.name, p.message),
            ));
        }
    }
}

/// The port `name` of instance `i`'s plugin.
pub(crate) fn port_of(
    libraries: &[Option<Arc<PluginLibrary>>],
    i: usize,
    name: &str,
) -> Option<PortInfo> {
    libraries[i]
        .as_ref()
        .and_then(|l| l.info().ports.iter().find(|p| p.name == name).cloned())
}

/// `from = "a/p": `a` has no output `p` (outputs: …)`, or the same for an
/// input.
fn no_port(
    libraries: &[Option<Arc<PluginLibrary>>],
    end: &(String, String),
    i: usize,
    input: bool,
) -> String {
    let names = libraries[i].as_ref().map_or_else(String::new, |l| {
        l.info()
            .ports
            .iter()
            .filter(|p| p.input == input)
            .map(|p| p.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    });
    let (field, what) = if input {
        ("to", "input")
    } else {
        ("from", "output")
    };
    format!(
        "{field} = \"{}/{}\": `{}` has no {what} `{}` ({what}s: {names})",
        end.0, end.1, end.0, end.1
    )
}

/// A supervisor output named in a binding (`supervisor/<port>`): its robot
/// (none for `events`), graph port and type.
fn supervisor_output(ws: &Workspace, port: &str) -> Option<(Option<String>, &'static str, u8)> {
    use crate::graph::supervisor_ports as sp;
    if port == "events" {
        return Some((None, sp::EVENTS, trocar_msg::Event::TYPE_ID));
    }
    if port == "log" {
        return Some((None, sp::LOG, trocar_msg::Log::TYPE_ID));
    }
    ws.robots.iter().find_map(|r| {
        let rest = port.strip_prefix(r.name.as_str())?.strip_prefix('_')?;
        let (p, t) = match rest {
            "joint_command" => (sp::JOINT_COMMAND, JointCommand::TYPE_ID),
            "gripper_command" => (sp::GRIPPER_COMMAND, GripperCommand::TYPE_ID),
            "state" => (sp::STATE, trocar_msg::Metrics::TYPE_ID),
            _ => return None,
        };
        Some((Some(r.name.clone()), p, t))
    })
}

type Resolved = (Vec<BTreeMap<String, String>>, Vec<Bound>);

fn resolve_bindings(
    ws: &Workspace,
    libraries: &[Option<Arc<PluginLibrary>>],
    problems: &mut Vec<Problem>,
) -> Resolved {
    let by_name: std::collections::HashMap<&str, usize> = ws
        .instances
        .iter()
        .enumerate()
        .map(|(k, i)| (i.name.as_str(), k))
        .collect();
    let index = |name: &str| by_name.get(name).copied();
    let mut inputs: Vec<BTreeMap<String, String>> = vec![BTreeMap::new(); ws.instances.len()];
    let mut bound = Vec::new();
    for b in &ws.bindings {
        if b.to.0 == SUPERVISOR {
            problems.push(problem(
                ws,
                b.to_at,
                format!("to = \"{}/{}\": the supervisor takes no bindings; it reads every SafetyCommand output and the key {} by itself", b.to.0, b.to.1, ws.key(SUPERVISOR, "command")),
            ));
            continue;
        }
        let Some(ti) = index(&b.to.0) else { continue };
        let to = port_of(libraries, ti, &b.to.1);
        let (source, from_type, from_port) = if b.from.0 == SUPERVISOR {
            let Some((robot, port, t)) = supervisor_output(ws, &b.from.1) else {
                let mut outs = vec!["events".to_string(), "log".to_string()];
                for r in &ws.robots {
                    for p in ["joint_command", "gripper_command", "state"] {
                        outs.push(format!("{}_{p}", r.name));
                    }
                }
                problems.push(problem(
                    ws,
                    b.from_at,
                    format!(
                        "from = \"{}/{}\": the supervisor has no output `{}` (outputs: {})",
                        b.from.0,
                        b.from.1,
                        b.from.1,
                        outs.join(", ")
                    ),
                ));
                continue;
            };
            (Source::Supervisor(robot), t, port.to_string())
        } else {
            let Some(fi) = index(&b.from.0) else { continue };
            if libraries[fi].is_none() || libraries[ti].is_none() {
                // Already reported (plugin not found); count the input as
                // bound so that one mistake is not reported twice.
                inputs[ti]
                    .entry(b.to.1.clone())
                    .or_insert_with(|| ws.key(&b.from.0, &b.from.1));
                continue;
            }
            match port_of(libraries, fi, &b.from.1) {
                Some(f) if !f.input => (Source::Instance(fi), f.msg_type, b.from.1.clone()),
                _ => {
                    problems.push(problem(
                        ws,
                        b.from_at,
                        no_port(libraries, &b.from, fi, false),
                    ));
                    continue;
                }
            }
        };
        let key = match &source {
            Source::Instance(_) => ws.key(&b.from.0, &b.from.1),
            Source::Supervisor(_) => ws.key(SUPERVISOR, &b.from.1),
        };
        let Some(t) = to.filter(|t| t.input) else {
            if libraries[ti].is_some() {
                problems.push(problem(ws, b.to_at, no_port(libraries, &b.to, ti, true)));
            }
            continue;
        };
        if t.msg_type != raw::MSG_ANY && from_type != t.msg_type {
            let hint = if t.msg_type == GripperCommand::TYPE_ID {
                " (a jaw is commanded with a GripperCommand now, not a Metrics `grip`: bind the controller's GripperCommand output, e.g. controller-tool-rcm's `gripper`)"
            } else {
                ""
            };
            problems.push(problem(
                ws,
                b.to_at,
                format!(
                    "type mismatch: {}/{} carries {} but {}/{} takes {}{hint}",
                    b.from.0,
                    b.from.1,
                    crate::graph::type_label(from_type),
                    b.to.0,
                    b.to.1,
                    crate::graph::type_label(t.msg_type)
                ),
            ));
            inputs[ti].entry(b.to.1.clone()).or_insert(key);
            continue;
        }
        if let Some(prev) = inputs[ti].get(&b.to.1) {
            problems.push(problem(
                ws,
                b.to_at,
                format!(
                    "input {}/{} is bound twice (already to {prev}); an input takes one source",
                    b.to.0, b.to.1
                ),
            ));
            continue;
        }
        inputs[ti].insert(b.to.1.clone(), key);
        bound.push(Bound {
            from: source,
            from_port,
            to: ti,
            to_port: b.to.1.clone(),
            msg_type: from_type,
            feedback: b.feedback || t.feedback,
            at: b.to_at,
        });
    }
    (inputs, bound)
}

/// Every typed input is bound — but a jaw input may stay unbound (an arm
/// without an instrument jaw simply never commands one).
fn require_typed_inputs(
    ws: &Workspace,
    libraries: &[Option<Arc<PluginLibrary>>],
    inputs: &[BTreeMap<String, String>],
    problems: &mut Vec<Problem>,
) {
    for (i, inst) in ws.instances.iter().enumerate() {
        let Some(lib) = &libraries[i] else { continue };
        for p in lib.info().ports.iter().filter(|p| {
            p.input && p.msg_type != raw::MSG_ANY && p.msg_type != GripperCommand::TYPE_ID
        }) {
            if !inputs[i].contains_key(&p.name) {
                problems.push(problem(
                    ws,
                    inst.at,
                    format!(
                        "input {}/{} ({}) is not bound: add [[bindings]] with to = \"{}/{}\"",
                        inst.name,
                        p.name,
                        trocar_msg::type_name(p.msg_type),
                        inst.name,
                        p.name
                    ),
                ));
            }
        }
    }
}

//! Checking a workspace against its plugins and robots, creating the
//! instances, and running the control loop.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use trocar_kinematics::SerialChain;
use trocar_msg::{Event, EventKind, JointCommand, JointState, Message, Metrics, SafetyCommand};
use trocar_plugin_api::raw;

use crate::bus::{Bus, Ports};
use crate::distributed::{NodePlan, Remote};
use crate::ffi::{PluginInfo, PluginInstance, PluginLibrary};
use crate::safety::{SafetyCounts, SafetyParams, State, Supervisor, Transition};
use crate::workspace::{ClockMode, Location, SUPERVISOR, Workspace, instance_config};
use crate::{Problem, Problems};

/// The file name a plugin named `name` is looked up by:
/// `libtrocar_plugin_<name, '-' → '_'>.so` (`.dylib` on macOS,
/// `trocar_plugin_<…>.dll` on Windows).
#[must_use]
pub fn plugin_file_name(name: &str) -> String {
    let stem = format!("trocar_plugin_{}", name.replace('-', "_"));
    if cfg!(target_os = "windows") {
        format!("{stem}.dll")
    } else if cfg!(target_os = "macos") {
        format!("lib{stem}.dylib")
    } else {
        format!("lib{stem}.so")
    }
}

/// Where plugins are looked for, in order: the workspace's `plugin_dirs`,
/// each entry of `$TROCAR_PLUGIN_PATH`, and the directory of the running
/// `trocar` binary (a cargo build puts the shipped plugins there).
#[must_use]
pub fn plugin_search_path(extra: &[PathBuf]) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = extra.to_vec();
    if let Some(p) = std::env::var_os("TROCAR_PLUGIN_PATH") {
        dirs.extend(std::env::split_paths(&p));
    }
    if let Some(d) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        dirs.push(d.clone());
        // Test binaries live in target/<profile>/deps.
        if d.file_name().is_some_and(|n| n == "deps")
            && let Some(p) = d.parent()
        {
            dirs.push(p.to_path_buf());
        }
    }
    dirs
}

/// Finds the library of plugin `name`.
#[must_use]
pub fn find_plugin(name: &str, dirs: &[PathBuf]) -> Option<PathBuf> {
    let file = plugin_file_name(name);
    dirs.iter().map(|d| d.join(&file)).find(|p| p.is_file())
}

/// Every plugin library found in `dirs` (by the naming convention), loaded
/// to read its descriptor, with the error of any that fails.
#[must_use]
pub fn discover(dirs: &[PathBuf]) -> Vec<Result<PluginInfo, String>> {
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for d in dirs {
        let Ok(rd) = std::fs::read_dir(d) else {
            continue;
        };
        let mut files: Vec<PathBuf> = rd
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    (n.starts_with("libtrocar_plugin_") || n.starts_with("trocar_plugin_"))
                        && (n.ends_with(".so") || n.ends_with(".dylib") || n.ends_with(".dll"))
                })
            })
            .collect();
        files.sort();
        for f in files {
            let Some(name) = f.file_name().map(|n| n.to_os_string()) else {
                continue;
            };
            if !seen.insert(name) {
                continue;
            }
            out.push(
                PluginLibrary::load(&f)
                    .map(|l| l.info().clone())
                    .map_err(|e| e.to_string()),
            );
        }
    }
    out
}

/// A workspace checked against its plugins and robots: everything loads,
/// every binding type-checks, every typed input is bound.
#[derive(Debug)]
pub struct Checked {
    /// The workspace.
    pub workspace: Workspace,
    /// Each instance's plugin library, in instance order.
    pub libraries: Vec<Arc<PluginLibrary>>,
    /// For each instance, input port name → the key it is bound to.
    pub inputs: Vec<BTreeMap<String, String>>,
    /// Robot name → number of joints.
    pub robots: BTreeMap<String, usize>,
    /// Robot name → its effective safety parameters.
    pub safety: BTreeMap<String, SafetyParams>,
    /// The robots with a driver, each guarded by a supervisor.
    pub guards: Vec<Guard>,
}

/// A driver's command input, guarded by its robot's supervisor.
#[derive(Debug, Clone)]
pub struct Guard {
    /// The robot.
    pub robot: String,
    /// The driver instance (index in the workspace).
    pub driver: usize,
    /// The key the controller publishes the command on.
    pub command_key: String,
    /// The key the supervisor forwards checked commands on (the driver's
    /// input is bound to it).
    pub safe_key: String,
    /// The driver's JointState output key.
    pub state_key: String,
    /// Keys watched for staleness: the command first, then the
    /// controller's own inputs (except the robot's feedback).
    pub sources: Vec<String>,
    chain: SerialChain,
}

fn problem(ws: &Workspace, at: Location, message: String) -> Problem {
    Problem {
        file: ws.path.clone(),
        at: Some(at),
        message,
    }
}

/// Checks `ws`: robots load and their initial joints fit; plugins are found
/// and pass the ABI check; bindings name existing ports of matching types;
/// no input is bound twice and every typed input is bound.
///
/// # Errors
/// Every problem found, each with file and line.
pub fn check(ws: Workspace) -> Result<Checked, Problems> {
    let mut problems = Vec::new();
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
                        &ws,
                        r.at,
                        format!("robot `{}`: initial_joints: {e}", r.name),
                    ));
                }
                match crate::safety::resolve(&r.safety, &chain) {
                    Ok(p) => {
                        safety.insert(r.name.clone(), p);
                    }
                    Err(list) => {
                        for m in list {
                            problems.push(problem(
                                &ws,
                                r.safety_at,
                                format!("robot `{}`: {m}", r.name),
                            ));
                        }
                    }
                }
                robots.insert(r.name.clone(), chain.dof());
                chains.insert(r.name.clone(), chain);
            }
            Err(e) => problems.push(problem(&ws, r.at, format!("robot `{}`: {e}", r.name))),
        }
    }
    let dirs = plugin_search_path(&ws.plugin_dirs);
    let mut libraries: Vec<Option<Arc<PluginLibrary>>> = Vec::new();
    for inst in &ws.instances {
        let lib = match find_plugin(&inst.plugin, &dirs) {
            None => {
                problems.push(problem(
                    &ws,
                    inst.plugin_at,
                    format!(
                        "instance `{}`: plugin `{}` not found (looked for {} in {}); build it (cargo build --release --workspace) or add its directory to plugin_dirs or TROCAR_PLUGIN_PATH",
                        inst.name,
                        inst.plugin,
                        plugin_file_name(&inst.plugin),
                        dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
                    ),
                ));
                None
            }
            Some(path) => match PluginLibrary::load(&path) {
                Ok(lib) if lib.info().name != inst.plugin => {
                    problems.push(problem(
                        &ws,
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
                        &ws,
                        inst.plugin_at,
                        format!("instance `{}`: {e}", inst.name),
                    ));
                    None
                }
            },
        };
        libraries.push(lib);
    }
    let port = |i: usize, name: &str| -> Option<crate::ffi::PortInfo> {
        libraries[i]
            .as_ref()
            .and_then(|l| l.info().ports.iter().find(|p| p.name == name).cloned())
    };
    let index = |name: &str| ws.instances.iter().position(|i| i.name == name);
    let mut inputs: Vec<BTreeMap<String, String>> = vec![BTreeMap::new(); ws.instances.len()];
    for b in &ws.bindings {
        if b.to.0 == SUPERVISOR {
            problems.push(problem(
                &ws,
                b.to_at,
                format!("to = \"{}/{}\": the supervisor takes no bindings; it reads every SafetyCommand output and the key {} by itself", b.to.0, b.to.1, ws.key(SUPERVISOR, "command")),
            ));
            continue;
        }
        if b.from.0 == SUPERVISOR {
            let Some(ti) = index(&b.to.0) else { continue };
            let Some(from_type) = supervisor_output(&ws, &b.from.1) else {
                let mut outs = vec!["events".to_string()];
                for r in &ws.robots {
                    outs.push(format!("{}_joint_command", r.name));
                    outs.push(format!("{}_state", r.name));
                }
                problems.push(problem(
                    &ws,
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
            match port(ti, &b.to.1) {
                Some(t) if t.input && (t.msg_type == raw::MSG_ANY || t.msg_type == from_type) => {
                    inputs[ti].insert(b.to.1.clone(), ws.key(SUPERVISOR, &b.from.1));
                }
                Some(t) if t.input => problems.push(problem(
                    &ws,
                    b.to_at,
                    format!(
                        "type mismatch: supervisor/{} carries {} but {}/{} takes {}",
                        b.from.1,
                        trocar_msg::type_name(from_type),
                        b.to.0,
                        b.to.1,
                        trocar_msg::type_name(t.msg_type)
                    ),
                )),
                _ if libraries[ti].is_none() => {}
                _ => problems.push(problem(
                    &ws,
                    b.to_at,
                    format!(
                        "to = \"{}/{}\": `{}` has no input `{}`",
                        b.to.0, b.to.1, b.to.0, b.to.1
                    ),
                )),
            }
            continue;
        }
        let (Some(fi), Some(ti)) = (index(&b.from.0), index(&b.to.0)) else {
            continue;
        };
        if libraries[fi].is_none() || libraries[ti].is_none() {
            // Already reported (plugin not found); count the input as bound
            // so that one mistake is not reported twice.
            inputs[ti]
                .entry(b.to.1.clone())
                .or_insert_with(|| ws.key(&b.from.0, &b.from.1));
            continue;
        }
        let from = port(fi, &b.from.1);
        let to = port(ti, &b.to.1);
        let names = |i: usize, input: bool| -> String {
            libraries[i].as_ref().map_or_else(String::new, |l| {
                l.info()
                    .ports
                    .iter()
                    .filter(|p| p.input == input)
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            })
        };
        match (&from, &to) {
            (None, _) | (Some(crate::ffi::PortInfo { input: true, .. }), _) => {
                problems.push(problem(
                    &ws,
                    b.from_at,
                    format!(
                        "from = \"{}/{}\": `{}` has no output `{}` (outputs: {})",
                        b.from.0,
                        b.from.1,
                        b.from.0,
                        b.from.1,
                        names(fi, false)
                    ),
                ))
            }
            (_, None) | (_, Some(crate::ffi::PortInfo { input: false, .. })) => {
                problems.push(problem(
                    &ws,
                    b.to_at,
                    format!(
                        "to = \"{}/{}\": `{}` has no input `{}` (inputs: {})",
                        b.to.0,
                        b.to.1,
                        b.to.0,
                        b.to.1,
                        names(ti, true)
                    ),
                ))
            }
            (Some(f), Some(t)) => {
                if t.msg_type != raw::MSG_ANY && f.msg_type != t.msg_type {
                    problems.push(problem(
                        &ws,
                        b.to_at,
                        format!(
                            "type mismatch: {}/{} carries {} but {}/{} takes {}",
                            b.from.0,
                            b.from.1,
                            trocar_msg::type_name(f.msg_type),
                            b.to.0,
                            b.to.1,
                            trocar_msg::type_name(t.msg_type)
                        ),
                    ));
                    inputs[ti]
                        .entry(b.to.1.clone())
                        .or_insert_with(|| ws.key(&b.from.0, &b.from.1));
                } else if inputs[ti].contains_key(&b.to.1) {
                    problems.push(problem(
                        &ws,
                        b.to_at,
                        format!(
                            "input {}/{} is bound twice (already to {}); an input takes one source",
                            b.to.0, b.to.1, inputs[ti][&b.to.1]
                        ),
                    ));
                } else {
                    inputs[ti].insert(b.to.1.clone(), ws.key(&b.from.0, &b.from.1));
                }
            }
        }
    }
    for (i, inst) in ws.instances.iter().enumerate() {
        let Some(lib) = &libraries[i] else { continue };
        for p in lib
            .info()
            .ports
            .iter()
            .filter(|p| p.input && p.msg_type != raw::MSG_ANY)
        {
            if !inputs[i].contains_key(&p.name) {
                problems.push(problem(
                    &ws,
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
    let guards = guard_drivers(&ws, &libraries, &mut inputs, &chains, &mut problems);
    if !problems.is_empty() {
        return Err(Problems(problems));
    }
    Ok(Checked {
        libraries: libraries.into_iter().flatten().collect(),
        workspace: ws,
        inputs,
        robots,
        safety,
        guards,
    })
}

/// The message type of a supervisor output port, if it has one so named.
fn supervisor_output(ws: &Workspace, port: &str) -> Option<u8> {
    if port == "events" {
        return Some(Event::TYPE_ID);
    }
    ws.robots.iter().find_map(|r| {
        if port.strip_suffix("_joint_command") == Some(r.name.as_str()) {
            Some(JointCommand::TYPE_ID)
        } else if port.strip_suffix("_state") == Some(r.name.as_str()) {
            Some(Metrics::TYPE_ID)
        } else {
            None
        }
    })
}

/// Puts a supervisor between every driver and its controller: each
/// driver's JointCommand input is rebound to the supervisor's output for
/// its robot.
fn guard_drivers(
    ws: &Workspace,
    libraries: &[Option<Arc<PluginLibrary>>],
    inputs: &mut [BTreeMap<String, String>],
    chains: &BTreeMap<String, SerialChain>,
    problems: &mut Vec<Problem>,
) -> Vec<Guard> {
    let mut guards: Vec<Guard> = Vec::new();
    let owner = |key: &str| -> Option<usize> {
        let rest = key.strip_prefix(&format!("trocar/{}/", ws.name))?;
        let inst = rest.split('/').next()?;
        ws.instances.iter().position(|i| i.name == inst)
    };
    for (i, inst) in ws.instances.iter().enumerate() {
        let Some(lib) = &libraries[i] else { continue };
        if trocar_plugin_api::Kind::from_raw(lib.info().kind)
            != Some(trocar_plugin_api::Kind::Driver)
        {
            continue;
        }
        let Some(robot) = inst.robot.clone() else {
            problems.push(problem(
                ws,
                inst.at,
                format!("driver `{}` has no robot: add robot = \"...\" (its supervisor needs the robot's model and limits)", inst.name),
            ));
            continue;
        };
        let Some(chain) = chains.get(&robot) else {
            continue;
        };
        let state_key = lib
            .info()
            .ports
            .iter()
            .find(|p| !p.input && p.msg_type == JointState::TYPE_ID)
            .map(|p| ws.key(&inst.name, &p.name));
        let cmd_ports: Vec<String> = lib
            .info()
            .ports
            .iter()
            .filter(|p| p.input && p.msg_type == JointCommand::TYPE_ID)
            .map(|p| p.name.clone())
            .collect();
        for port in cmd_ports {
            let Some(command_key) = inputs[i].get(&port).cloned() else {
                continue;
            };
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
            let Some(state_key) = state_key.clone() else {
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
            if owner(&command_key).is_none() {
                problems.push(problem(
                    ws,
                    inst.at,
                    format!("{}/{port} is bound to {command_key}; bind it to a controller's output (the supervisor goes in between by itself)", inst.name),
                ));
                continue;
            }
            let mut sources = vec![command_key.clone()];
            if let Some(c) = owner(&command_key)
                && let Some(clib) = &libraries[c]
            {
                for p in clib
                    .info()
                    .ports
                    .iter()
                    .filter(|p| p.input && p.msg_type != raw::MSG_ANY)
                {
                    if let Some(k) = inputs[c].get(&p.name)
                        && owner(k) != Some(i)
                        && !sources.contains(k)
                    {
                        sources.push(k.clone());
                    }
                }
            }
            let safe_key = ws.key(SUPERVISOR, &format!("{robot}_joint_command"));
            inputs[i].insert(port.clone(), safe_key.clone());
            guards.push(Guard {
                robot: robot.clone(),
                driver: i,
                command_key,
                safe_key,
                state_key,
                sources,
                chain: chain.clone(),
            });
        }
    }
    guards
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Run length, s (default: the workspace's `duration_s`, else 10 s).
    pub duration_s: Option<f64>,
    /// Force the wall clock (the workspace's mode otherwise).
    pub realtime: bool,
    /// Directory for the logs; created.
    pub run_dir: PathBuf,
    /// Set from outside (a signal handler) to end the run after the current
    /// cycle: the instances are then destroyed in order, so that sinks close
    /// their files properly.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Replay: instances that are not stepped; instead, at each cycle, the
    /// messages given for them at that time are published on their output
    /// ports. Instance → `(time ns, output port, encoded message)`.
    pub replay: BTreeMap<String, Vec<(u64, String, Vec<u8>)>>,
    /// Keep every publication in [`RunReport::recorded`].
    pub record: bool,
}

impl RunOptions {
    /// A plain run into `run_dir`: the workspace's duration and clock.
    #[must_use]
    pub fn new(run_dir: PathBuf) -> Self {
        Self {
            duration_s: None,
            realtime: false,
            run_dir,
            stop: None,
            replay: BTreeMap::new(),
            record: false,
        }
    }
}

/// A fault of one instance.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceFault {
    /// The instance.
    pub instance: String,
    /// Simulated time of the fault, s.
    pub time_s: f64,
    /// Why (the plugin's last error message, or its code).
    pub reason: String,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// Cycles run.
    pub cycles: u64,
    /// Simulated (or wall) time covered, s.
    pub time_s: f64,
    /// Wall time the run took, s.
    pub wall_s: f64,
    /// Instances that faulted.
    pub faults: Vec<InstanceFault>,
    /// The last Metrics message of every Metrics output, by key.
    pub metrics: BTreeMap<String, Vec<(String, f64)>>,
    /// Messages published per key.
    pub published: Vec<(String, u64)>,
    /// Writes refused by the host (wrong type, malformed), per instance.
    pub rejected: Vec<(String, u64)>,
    /// Wall clock only: cycles that started late.
    pub overruns: u64,
    /// The run was ended early by [`RunOptions::stop`].
    pub stopped: bool,
    /// With [`RunOptions::record`]: every publication `(key, time ns, bytes)`.
    pub recorded: Vec<(String, u64, Vec<u8>)>,
    /// The run directory.
    pub run_dir: PathBuf,
    /// Per guarded robot: what its supervisor did.
    pub safety: Vec<SafetySummary>,
    /// Messages taken from the network.
    pub received: u64,
    /// Messages from the network dropped, per key: count and last reason.
    pub dropped: BTreeMap<String, (u64, String)>,
}

fn note_drop(report: &mut RunReport, key: &str, reason: String) {
    let e = report
        .dropped
        .entry(key.to_string())
        .or_insert((0, String::new()));
    e.0 += 1;
    e.1 = reason;
}

/// What one robot's supervisor did in a run.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetySummary {
    /// The robot.
    pub robot: String,
    /// The state at the end.
    pub state: State,
    /// Its counters.
    pub counts: SafetyCounts,
    /// Every transition, in order.
    pub transitions: Vec<Transition>,
}

/// A supervisor at work: its bus slots and what it has seen.
#[derive(Debug)]
struct Guarded {
    sup: Supervisor,
    /// Instances whose loss (liveliness) holds the robot.
    watched: Vec<String>,
    driver: usize,
    command: (usize, u64),
    state: (usize, u64),
    /// Upstream sources after the command (supervisor source 1, 2, …).
    upstream: Vec<(usize, u64)>,
    out: usize,
    metrics: usize,
    /// SafetyCommand slots and Event slots (for e-stops), with the last
    /// sequence number seen.
    orders: Vec<(usize, u64)>,
    events: Vec<(usize, u64)>,
    transitions: Vec<Transition>,
    /// Sequence numbers of `out` and `metrics` last sent to the network.
    sent: [u64; 2],
    /// The other robots with instruments: name, model, JointState slot,
    /// shaft length.
    others: Vec<(String, SerialChain, usize, f64)>,
    /// Per other robot: its shaft at the previous state (sequence number).
    other_prev: Vec<Option<(u64, trocar_control::geometry::Segment)>>,
    /// Measured distance of this shaft to the nearest other one, m (last,
    /// and the smallest so far).
    shaft_distance: Option<f64>,
    shaft_distance_min: f64,
}

fn fresh(bus: &Bus, slot: &mut (usize, u64)) -> Option<Vec<u8>> {
    let (bytes, seq) = bus.latest(slot.0);
    (seq > slot.1).then(|| {
        slot.1 = seq;
        bytes.to_vec()
    })
}

impl Guarded {
    fn forwarded_seq(&self, slot: usize) -> u64 {
        if slot == self.out {
            self.sent[0]
        } else {
            self.sent[1]
        }
    }

    fn set_forwarded(&mut self, slot: usize, seq: u64) {
        if slot == self.out {
            self.sent[0] = seq;
        } else {
            self.sent[1] = seq;
        }
    }

    /// Runs the supervisor before its driver steps; returns the events to
    /// publish.
    fn run(&mut self, bus: &mut Bus, now: u64) -> Vec<Transition> {
        for i in 0..self.orders.len() {
            if let Some(b) = fresh(bus, &mut self.orders[i])
                && let Ok(c) = SafetyCommand::decode(&b)
            {
                self.sup.command(now, &c);
            }
        }
        for i in 0..self.events.len() {
            if let Some(b) = fresh(bus, &mut self.events[i])
                && let Ok(e) = Event::decode(&b)
                && e.kind == EventKind::EStop
            {
                self.sup.estop(now, &e.source);
            }
        }
        for i in 0..self.upstream.len() {
            if fresh(bus, &mut self.upstream[i]).is_some() {
                self.sup.saw(i + 1, now);
            }
        }
        if !self.others.is_empty() {
            // Each other shaft where it is and where it will be next cycle
            // if it keeps its last motion: both move in the same cycle.
            let mut obstacles = Vec::new();
            let mut nearest = f64::INFINITY;
            for (k, (name, chain, slot, len)) in self.others.iter().enumerate() {
                let (bytes, seq) = bus.latest(*slot);
                let Some(now) = (seq > 0)
                    .then(|| JointState::decode(bytes).ok())
                    .flatten()
                    .and_then(|st| crate::safety::shaft_of(chain, &st.position, *len))
                else {
                    continue;
                };
                let prev = self.other_prev[k].filter(|(s, _)| *s < seq).map(|(_, p)| p);
                if let Some(p) = prev {
                    let ahead = |c: [f64; 3], q: [f64; 3]| -> [f64; 3] {
                        [2.0 * c[0] - q[0], 2.0 * c[1] - q[1], 2.0 * c[2] - q[2]]
                    };
                    obstacles.push((
                        name.clone(),
                        trocar_control::geometry::Segment {
                            a: ahead(now.a, p.a),
                            b: ahead(now.b, p.b),
                        },
                    ));
                }
                if self.other_prev[k].is_none_or(|(s, _)| s < seq) {
                    self.other_prev[k] = Some((seq, now));
                }
                if let Some(own) = self.sup.measured().and_then(|q| self.sup.shaft(q)) {
                    nearest = nearest.min(trocar_control::geometry::segment_distance(&own, &now).0);
                }
                obstacles.push((name.clone(), now));
            }
            if nearest.is_finite() {
                self.shaft_distance = Some(nearest);
                self.shaft_distance_min = self.shaft_distance_min.min(nearest);
            }
            self.sup.set_obstacles(obstacles);
        }
        let state = fresh(bus, &mut self.state).and_then(|b| JointState::decode(&b).ok());
        let command = fresh(bus, &mut self.command).and_then(|b| JointCommand::decode(&b).ok());
        if let Some(out) = self.sup.cycle(now, state.as_ref(), command.as_ref()) {
            bus.publish(self.out, &out.encode());
        }
        let c = self.sup.counts();
        #[allow(clippy::cast_precision_loss)]
        let m = Metrics {
            time_ns: now,
            values: vec![
                ("state".into(), f64::from(self.sup.state().code())),
                ("forwarded".into(), c.forwarded as f64),
                ("scaled".into(), c.scaled as f64),
                ("refused".into(), c.refused as f64),
                ("dropped".into(), c.dropped as f64),
                (
                    "tracking_error_m".into(),
                    self.sup.tracking_error().unwrap_or(0.0),
                ),
            ],
        };
        let mut m = m;
        if let Some(d) = self.shaft_distance {
            m.values.push(("shaft_distance_m".into(), d));
            m.values
                .push(("shaft_distance_min_m".into(), self.shaft_distance_min));
        }
        bus.publish(self.metrics, &m.encode());
        let t = self.sup.take_transitions();
        self.transitions.extend(t.iter().cloned());
        t
    }
}

/// Progress of a run, for the terminal.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Cycles done.
    pub cycle: u64,
    /// Cycles in all.
    pub total: u64,
}

/// Messages to publish for a replayed instance: `(time ns, bus slot, bytes)`.
type ReplayQueue = std::collections::VecDeque<(u64, usize, Vec<u8>)>;

/// A workspace ready to run: every instance created.
#[derive(Debug)]
pub struct Prepared {
    workspace: Workspace,
    bus: Bus,
    instances: Vec<(String, PluginInstance)>,
    /// Per instance: output port name → bus slot.
    outputs: Vec<BTreeMap<String, usize>>,
    metrics_keys: Vec<(String, usize)>,
    run_dir: PathBuf,
    guards: Vec<Guarded>,
    events_slot: usize,
    remote: Option<Box<dyn Remote>>,
    /// Keys read from the network: bus slot and required type.
    incoming: std::collections::HashMap<String, (usize, u8)>,
}

impl std::fmt::Debug for dyn Remote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Remote")
    }
}

/// Creates every instance of a checked workspace (in order), writing the
/// logs' directory. Nothing runs yet.
///
/// # Errors
/// The reason of the first instance whose `create` fails, with its line;
/// instances already created are destroyed.
pub fn prepare(checked: Checked, run_dir: &Path) -> Result<Prepared, Problems> {
    prepare_inner(checked, run_dir, None)
}

/// [`prepare`] for one process of a distributed run: only the instances
/// (and supervisors) of `plan`'s nodes are created; the keys it needs from
/// other processes get bus slots, filled from a [`Remote`] once
/// [`Prepared::attach`]ed.
///
/// # Errors
/// As [`prepare`].
pub fn prepare_node(
    checked: Checked,
    run_dir: &Path,
    plan: &NodePlan,
) -> Result<Prepared, Problems> {
    prepare_inner(checked, run_dir, Some(plan))
}

fn prepare_inner(
    checked: Checked,
    run_dir: &Path,
    plan: Option<&NodePlan>,
) -> Result<Prepared, Problems> {
    let local = |k: usize| plan.is_none_or(|p| p.local[k]);
    let ws = checked.workspace;
    std::fs::create_dir_all(run_dir).map_err(|e| {
        Problems::one(Problem {
            file: run_dir.to_path_buf(),
            at: None,
            message: format!("cannot create the run directory: {e}"),
        })
    })?;
    let _ = std::fs::copy(&ws.path, run_dir.join("workspace.toml"));
    let mut bus = Bus::default();
    let mut instances = Vec::new();
    let mut outputs = Vec::new();
    let mut metrics_keys = Vec::new();
    let mut local_index = vec![usize::MAX; ws.instances.len()];
    for (k, ((inst, lib), inputs)) in ws
        .instances
        .iter()
        .zip(&checked.libraries)
        .zip(&checked.inputs)
        .enumerate()
    {
        if !local(k) {
            continue;
        }
        local_index[k] = instances.len();
        let mut ports = Ports::default();
        let mut outs = BTreeMap::new();
        for p in &lib.info().ports {
            if p.input {
                let slot = inputs.get(&p.name).map(|k| bus.slot(k));
                ports.add_input(slot);
            } else {
                let key = ws.key(&inst.name, &p.name);
                let slot = bus.slot(&key);
                outs.insert(p.name.clone(), slot);
                if p.msg_type == Metrics::TYPE_ID {
                    metrics_keys.push((key, slot));
                }
                ports.add_output(slot, p.msg_type);
            }
        }
        outputs.push(outs);
        let config = instance_config(&ws, inst, run_dir, inputs);
        match PluginInstance::create(lib, ports, &inst.name, &config) {
            Ok(i) => instances.push((inst.name.clone(), i)),
            Err(reason) => {
                return Err(Problems::one(Problem {
                    file: ws.path.clone(),
                    at: Some(inst.at),
                    message: format!("instance `{}` ({}): {reason}", inst.name, inst.plugin),
                }));
            }
        }
    }
    // Every SafetyCommand and Event output, and the outside command key.
    let mut orders = vec![bus.slot(&ws.key(SUPERVISOR, "command"))];
    let mut events = Vec::new();
    // Every instance's, local or not: remote ones arrive over the network.
    for (inst, lib) in ws.instances.iter().zip(&checked.libraries) {
        for p in lib.info().ports.iter().filter(|p| !p.input) {
            if p.msg_type == SafetyCommand::TYPE_ID {
                orders.push(bus.slot(&ws.key(&inst.name, &p.name)));
            } else if p.msg_type == Event::TYPE_ID {
                events.push(bus.slot(&ws.key(&inst.name, &p.name)));
            }
        }
    }
    let events_slot = bus.slot(&ws.key(SUPERVISOR, "events"));
    let period = 1.0 / ws.rate_hz;
    // Each guarded robot with an instrument, for the others' shaft checks.
    let shafts: Vec<(String, SerialChain, String, f64)> = checked
        .guards
        .iter()
        .filter_map(|g| {
            let p = checked.safety.get(&g.robot)?;
            (p.rcm != crate::safety::RcmSetting::Off && p.shaft_margin_m >= 0.0).then(|| {
                (
                    g.robot.clone(),
                    g.chain.clone(),
                    g.state_key.clone(),
                    p.shaft_length_m,
                )
            })
        })
        .collect();
    let mut guards = Vec::new();
    for g in checked.guards {
        if !local(g.driver) {
            continue;
        }
        let Some(params) = checked.safety.get(&g.robot).cloned() else {
            continue;
        };
        let mut sup = Supervisor::new(&g.robot, g.chain, params, period, g.sources.clone());
        if let Some(r) = ws.robot(&g.robot) {
            sup.set_start(&r.initial_joints);
        }
        let metrics_key = ws.key(SUPERVISOR, &format!("{}_state", g.robot));
        let metrics = bus.slot(&metrics_key);
        metrics_keys.push((metrics_key, metrics));
        let watched: Vec<String> = g
            .sources
            .iter()
            .filter_map(|k| {
                k.strip_prefix(&format!("trocar/{}/", ws.name))
                    .and_then(|r| r.split('/').next())
                    .map(str::to_string)
            })
            .collect();
        guards.push(Guarded {
            sup,
            watched,
            driver: local_index[g.driver],
            command: (bus.slot(&g.command_key), 0),
            state: (bus.slot(&g.state_key), 0),
            upstream: g.sources[1..].iter().map(|k| (bus.slot(k), 0)).collect(),
            out: bus.slot(&g.safe_key),
            metrics,
            orders: orders.iter().map(|o| (*o, 0)).collect(),
            events: events.iter().map(|o| (*o, 0)).collect(),
            transitions: Vec::new(),
            sent: [0; 2],
            others: shafts
                .iter()
                .filter(|(name, ..)| *name != g.robot)
                .map(|(name, chain, key, len)| (name.clone(), chain.clone(), bus.slot(key), *len))
                .collect(),
            other_prev: vec![None; shafts.len()],
            shaft_distance: None,
            shaft_distance_min: f64::INFINITY,
        });
    }
    let mut incoming = std::collections::HashMap::new();
    if let Some(p) = plan {
        for (key, t) in &p.subscribe {
            incoming.insert(key.clone(), (bus.slot(key), *t));
        }
    }
    Ok(Prepared {
        workspace: ws,
        bus,
        instances,
        outputs,
        metrics_keys,
        run_dir: run_dir.to_path_buf(),
        guards,
        events_slot,
        remote: None,
        incoming,
    })
}

impl Prepared {
    /// The workspace.
    #[must_use]
    pub fn workspace(&self) -> &Workspace {
        &self.workspace
    }

    /// Connects a network bus: every local publication is also sent to it,
    /// and what it receives for the planned keys is validated and put on the
    /// local bus at the start of each cycle.
    pub fn attach(&mut self, remote: Box<dyn Remote>) {
        self.remote = Some(remote);
    }

    /// Takes in what the network brought: validated messages onto the bus;
    /// lost or returning instances to the supervisors that depend on them.
    fn receive(&mut self, now: u64, report: &mut RunReport, events: &mut String) {
        let Some(remote) = self.remote.as_mut() else {
            return;
        };
        let mut got = Vec::new();
        remote.poll(&mut got);
        for (key, bytes) in got {
            let Some((slot, want)) = self.incoming.get(&key) else {
                continue;
            };
            match trocar_msg::validate(&bytes) {
                Ok(t) if *want == raw::MSG_ANY || t == *want => {
                    report.received += 1;
                    self.bus.publish(*slot, &bytes);
                }
                Ok(t) => note_drop(
                    report,
                    &key,
                    format!(
                        "carries {}, not {}",
                        trocar_msg::type_name(t),
                        trocar_msg::type_name(*want)
                    ),
                ),
                Err(e) => note_drop(report, &key, e.to_string()),
            }
        }
        let mut changes = Vec::new();
        remote.liveliness(&mut changes);
        for (instance, alive) in changes {
            for g in self
                .guards
                .iter_mut()
                .filter(|g| g.watched.contains(&instance))
            {
                if alive {
                    #[allow(clippy::cast_precision_loss)]
                    let ts = now as f64 * 1e-9;
                    events.push_str(&format!(
                        "{ts},{SUPERVISOR}/{},info,\"{instance} is back; engage to resume\"\n",
                        g.sup.robot()
                    ));
                } else {
                    let prefix = format!("trocar/{}/{instance}/", self.workspace.name);
                    let age = g.sup.source_age_s(&prefix, now).map_or_else(
                        || "nothing received from it yet".to_string(),
                        |a| format!("its last message {:.1} ms ago", a * 1e3),
                    );
                    g.sup.external_hold(
                        now,
                        format!("{instance} is lost (its liveliness token is gone; {age})"),
                    );
                }
            }
        }
    }

    /// Runs the loop: each cycle every live instance, in file order, gets
    /// its bound inputs and is stepped; what it wrote is published before the
    /// next instance runs. A faulting instance is not stepped again (what it
    /// wrote in the faulting step is dropped); the others go on.
    pub fn run(mut self, opts: &RunOptions, mut progress: impl FnMut(Progress)) -> RunReport {
        let ws = &self.workspace;
        let rate = ws.rate_hz;
        let duration = opts.duration_s.or(ws.duration_s).unwrap_or(10.0);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let total = (duration * rate).round().max(1.0) as u64;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let dt_ns = (1e9 / rate).round() as u64;
        let wall = opts.realtime || ws.clock == ClockMode::Wall;
        let start = Instant::now();
        let mut events = String::from("time_s,instance,event,reason\n");
        let mut faulted = vec![false; self.instances.len()];
        let mut report = RunReport {
            run_dir: self.run_dir.clone(),
            ..RunReport::default()
        };
        let step_every = (total / 100).max(1);
        if opts.record {
            self.bus.record();
        }
        // Replayed instances: their messages by time, consumed in order.
        let mut replay: Vec<Option<ReplayQueue>> = self
            .instances
            .iter()
            .enumerate()
            .map(|(k, (name, _))| {
                opts.replay.get(name).map(|msgs| {
                    msgs.iter()
                        .filter_map(|(t, port, b)| {
                            self.outputs[k].get(port).map(|slot| (*t, *slot, b.clone()))
                        })
                        .collect()
                })
            })
            .collect();
        let mut done = 0;
        for cycle in 0..total {
            if opts
                .stop
                .as_ref()
                .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
            {
                report.stopped = true;
                break;
            }
            done = cycle + 1;
            let now = cycle * dt_ns;
            self.bus.set_time(now);
            self.receive(now, &mut report, &mut events);
            for (k, (name, inst)) in self.instances.iter_mut().enumerate() {
                if let Some(queue) = &mut replay[k] {
                    while queue.front().is_some_and(|(t, _, _)| *t <= now) {
                        if let Some((_, slot, bytes)) = queue.pop_front() {
                            self.bus.publish(slot, &bytes);
                        }
                    }
                    continue;
                }
                for g in self.guards.iter_mut().filter(|g| g.driver == k) {
                    let transitions = g.run(&mut self.bus, now);
                    if let Some(r) = self.remote.as_mut() {
                        for slot in [g.out, g.metrics] {
                            let (bytes, seq) = self.bus.latest(slot);
                            if seq > 0 && g.forwarded_seq(slot) < seq {
                                r.publish(self.bus.key(slot), bytes);
                                g.set_forwarded(slot, seq);
                            }
                        }
                    }
                    for t in transitions {
                        #[allow(clippy::cast_precision_loss)]
                        let ts = now as f64 * 1e-9;
                        let text = format!("{} → {}: {}", t.from.name(), t.to.name(), t.reason);
                        events.push_str(&format!(
                            "{ts},{SUPERVISOR}/{},{},\"{}\"\n",
                            t.robot,
                            t.kind.name(),
                            text.replace('"', "'")
                        ));
                        let e = Event {
                            time_ns: now,
                            kind: t.kind,
                            source: format!("{SUPERVISOR}/{}", t.robot),
                            text,
                        };
                        let bytes = e.encode();
                        self.bus.publish(self.events_slot, &bytes);
                        if let Some(r) = self.remote.as_mut() {
                            r.publish(self.bus.key(self.events_slot), &bytes);
                        }
                    }
                }
                if faulted[k] {
                    continue;
                }
                inst.ports_mut().pull(&self.bus);
                let code = inst.step(now);
                let log = inst.take_log();
                if code == raw::STEP_OK {
                    match self.remote.as_mut() {
                        Some(r) => inst
                            .ports_mut()
                            .push_forward(&mut self.bus, &mut |key, bytes| r.publish(key, bytes)),
                        None => inst.ports_mut().push(&mut self.bus),
                    }
                } else {
                    inst.ports_mut().discard();
                    faulted[k] = true;
                    let reason = log
                        .iter()
                        .rev()
                        .find(|(l, _)| *l == raw::LOG_ERROR)
                        .map_or_else(|| format!("step returned {code}"), |(_, t)| t.clone());
                    #[allow(clippy::cast_precision_loss)]
                    let t = now as f64 * 1e-9;
                    events.push_str(&format!(
                        "{t},{name},fault,\"{}\"\n",
                        reason.replace('"', "'")
                    ));
                    report.faults.push(InstanceFault {
                        instance: name.clone(),
                        time_s: t,
                        reason,
                    });
                }
            }
            if wall {
                let deadline = start + Duration::from_nanos((cycle + 1) * dt_ns);
                let now = Instant::now();
                if now > deadline {
                    report.overruns += 1;
                } else {
                    std::thread::sleep(deadline - now);
                }
            }
            if cycle % step_every == 0 || cycle + 1 == total {
                progress(Progress {
                    cycle: cycle + 1,
                    total,
                });
            }
        }
        report.cycles = done;
        #[allow(clippy::cast_precision_loss)]
        {
            report.time_s = (done * dt_ns) as f64 * 1e-9;
        }
        report.wall_s = start.elapsed().as_secs_f64();
        for (key, slot) in &self.metrics_keys {
            let (bytes, seq) = self.bus.latest(*slot);
            if seq > 0
                && let Ok(m) = Metrics::decode(bytes)
            {
                report.metrics.insert(key.clone(), m.values);
            }
        }
        report.published = self.bus.counts();
        report.recorded = self.bus.take_recording();
        for (name, inst) in &mut self.instances {
            let r = inst.ports_mut().rejected;
            if r > 0 {
                report.rejected.push((name.clone(), r));
            }
        }
        report.safety = self
            .guards
            .iter()
            .map(|g| SafetySummary {
                robot: g.sup.robot().to_string(),
                state: g.sup.state(),
                counts: g.sup.counts(),
                transitions: g.transitions.clone(),
            })
            .collect();
        let _ = std::fs::write(self.run_dir.join("events.csv"), events);
        // Instances are destroyed here, in order, each exactly once.
        drop(self.instances);
        report
    }
}

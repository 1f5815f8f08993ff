//! Workspace files: one TOML file describing an operating room (see
//! `docs/workspace.md`).

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use crate::error::{Problem, Problems};

/// How time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// Stepped as fast as possible, deterministic.
    #[default]
    Simulated,
    /// Wall clock at the fixed rate, overruns counted.
    Wall,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClockSpec {
    #[serde(default)]
    mode: ClockMode,
    rate_hz: Spanned<f64>,
    duration_s: Option<Spanned<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotSpec {
    name: Spanned<String>,
    model: Spanned<String>,
    base_link: Option<String>,
    tip_link: Option<String>,
    initial_joints: Spanned<Vec<f64>>,
    base: Option<toml::Table>,
    trocar: Option<toml::Table>,
    safety: Option<Spanned<SafetySpec>>,
    plan: Option<Spanned<crate::plan_spec::PlanSpec>>,
}

/// The RCM setting as written: `"start"`, `"off"` or `[x, y, z]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum RcmSpec {
    /// `"start"` or `"off"`.
    Word(String),
    /// A point in the robot's base frame, m.
    Point([f64; 3]),
}

/// A robot's `[robots.safety]` table as written (see `docs/safety.md`);
/// every field is optional and has a safe default.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySpec {
    /// Lowest joint positions (default: the model's).
    pub lower: Option<Vec<f64>>,
    /// Highest joint positions (default: the model's).
    pub upper: Option<Vec<f64>>,
    /// Largest joint speeds (default: the model's).
    pub velocity: Option<Vec<f64>>,
    /// Largest joint accelerations (default: none).
    pub acceleration: Option<Vec<f64>>,
    /// Stale-command period, ms.
    pub stale_command_ms: Option<f64>,
    /// Driver timeout, ms.
    pub driver_timeout_ms: Option<f64>,
    /// Where the RCM is.
    pub rcm: Option<RcmSpec>,
    /// RCM bound, mm.
    pub rcm_bound_mm: Option<f64>,
    /// Tracking-error bound, mm.
    pub tracking_bound_mm: Option<f64>,
    /// Singularity threshold (σ_min of the twist Jacobian; 0 is off).
    pub singularity_sigma_min: Option<f64>,
    /// `"auto"` or `"command"`.
    pub engage: Option<String>,
    /// Instrument shaft length behind the tip, mm.
    pub shaft_length_mm: Option<f64>,
    /// Smallest distance to another robot's shaft, mm (0: off).
    pub shaft_margin_mm: Option<f64>,
    /// Fastest jaw opening speed forwarded, fraction per second.
    pub gripper_speed: Option<f64>,
    /// Largest force on the abdominal wall a physics driver may report, N
    /// (0: off).
    pub max_trocar_force_n: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct InstanceSpec {
    name: Spanned<String>,
    plugin: Spanned<String>,
    robot: Option<Spanned<String>>,
    node: Option<String>,
    #[serde(default)]
    safety: bool,
    #[serde(default)]
    tolerate_faults: bool,
    config: Option<Spanned<BTreeMap<Spanned<String>, toml::Value>>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct BindingSpec {
    from: Spanned<String>,
    to: Spanned<String>,
    #[serde(default)]
    feedback: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkspaceSpec {
    name: Spanned<String>,
    description: Option<String>,
    #[serde(default)]
    plugin_dirs: Vec<String>,
    clock: Spanned<ClockSpec>,
    #[serde(default)]
    robots: Vec<Spanned<RobotSpec>>,
    #[serde(default)]
    instances: Vec<Spanned<InstanceSpec>>,
    #[serde(default)]
    bindings: Vec<Spanned<BindingSpec>>,
    security: Option<Spanned<crate::security::SecuritySpec>>,
    foxglove: Option<Spanned<crate::live_view::FoxgloveSpec>>,
}

/// The reserved instance name of the safety supervisor's ports
/// (`supervisor/events`, `supervisor/<robot>_joint_command`,
/// `supervisor/command`).
pub const SUPERVISOR: &str = "supervisor";

/// A place in the workspace file, for messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Location {
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
}

/// A robot of the workspace.
#[derive(Debug, Clone)]
pub struct Robot {
    /// Its name (what instances refer to).
    pub name: String,
    /// The model file, resolved against the workspace file's directory.
    pub model: PathBuf,
    /// URDF base link.
    pub base_link: Option<String>,
    /// URDF tip link.
    pub tip_link: Option<String>,
    /// Joint values at start.
    pub initial_joints: Vec<f64>,
    /// Its base in the room (passed to plugins as is).
    pub base: Option<toml::Table>,
    /// Its trocar (passed to plugins as is).
    pub trocar: Option<toml::Table>,
    /// Its safety table as written (defaults filled in by [`crate::check`]).
    pub safety: SafetySpec,
    /// Where the safety table is (or the robot, without one).
    pub safety_at: Location,
    /// Its `[robots.plan]` table as written (`trocar plan`'s task).
    pub plan: crate::plan_spec::PlanSpec,
    /// Where it is declared.
    pub at: Location,
}

/// A plugin instance of the workspace.
#[derive(Debug, Clone)]
pub struct Instance {
    /// Its name, unique in the workspace; its ports' keys start with it.
    pub name: String,
    /// The plugin's name.
    pub plugin: String,
    /// The robot it works on.
    pub robot: Option<String>,
    /// The node it runs on (multi-machine runs).
    pub node: Option<String>,
    /// Its configuration table.
    pub config: toml::Table,
    /// Where each top-level key of its configuration is.
    pub config_at: BTreeMap<String, Location>,
    /// A watchdog of its robot (`safety = true`): when it faults or its
    /// outputs go stale, the robot goes to HOLD.
    pub safety: bool,
    /// Its faults and refused writes do not fail the run
    /// (`tolerate_faults = true`); they are still logged.
    pub tolerate_faults: bool,
    /// Where it is declared.
    pub at: Location,
    /// Where its `plugin` field is.
    pub plugin_at: Location,
    /// Where its `robot` field is.
    pub robot_at: Location,
}

/// One binding `from` (an output) → `to` (an input).
#[derive(Debug, Clone)]
pub struct Binding {
    /// `(instance, port)` of the output.
    pub from: (String, String),
    /// `(instance, port)` of the input.
    pub to: (String, String),
    /// Where `from` is.
    pub from_at: Location,
    /// Where `to` is.
    pub to_at: Location,
    /// Declared a feedback edge (`feedback = true`): the input reads the
    /// previous cycle's message.
    pub feedback: bool,
}

/// A parsed workspace file (not yet checked against plugins and robots).
#[derive(Debug, Clone)]
pub struct Workspace {
    /// The file.
    pub path: PathBuf,
    /// The workspace name (the second segment of every key).
    pub name: String,
    /// Free text.
    pub description: Option<String>,
    /// Extra plugin directories, resolved.
    pub plugin_dirs: Vec<PathBuf>,
    /// Clock mode.
    pub clock: ClockMode,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Default run length, s.
    pub duration_s: Option<f64>,
    /// The robots.
    pub robots: Vec<Robot>,
    /// The plugin instances, in stepping order.
    pub instances: Vec<Instance>,
    /// The bindings.
    pub bindings: Vec<Binding>,
    /// The `[security]` table (distributed runs).
    pub security: crate::security::Security,
    /// The `[foxglove]` table: the run served live (`trocar run` serves it
    /// unless `--foxglove` says otherwise).
    pub foxglove: Option<crate::live_view::LiveView>,
}

/// Line and column of byte offsets in one text: the line starts are found
/// once, so each lookup is a binary search (a workspace with thousands of
/// bindings asks for tens of thousands of locations).
pub(crate) struct Lines<'a> {
    src: &'a str,
    starts: Vec<usize>,
}

impl<'a> Lines<'a> {
    pub(crate) fn new(src: &'a str) -> Self {
        let starts = std::iter::once(0)
            .chain(src.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        Self { src, starts }
    }

    /// The 1-based line and column (in characters) of byte `offset`.
    pub(crate) fn at(&self, offset: usize) -> Location {
        let offset = offset.min(self.src.len());
        let line = self.starts.partition_point(|s| *s <= offset);
        let start = self.starts[line - 1];
        let column = self
            .src
            .get(start..offset)
            .map_or(offset - start, |t| t.chars().count())
            + 1;
        Location { line, column }
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// `instance/port`, both valid names.
fn split_endpoint(s: &str) -> Option<(String, String)> {
    let (a, b) = s.split_once('/')?;
    (valid_name(a) && valid_name(b)).then(|| (a.to_string(), b.to_string()))
}

impl Workspace {
    /// Reads and parses a workspace file. Every problem found is returned,
    /// each with its line.
    ///
    /// # Errors
    /// [`Problems`] when the file cannot be read or is not a valid workspace.
    pub fn load(path: &Path) -> Result<Self, Problems> {
        let src = std::fs::read_to_string(path).map_err(|e| {
            Problems::one(Problem {
                file: path.to_path_buf(),
                at: None,
                message: format!("cannot read the workspace file: {e}"),
            })
        })?;
        Self::parse(path, &src)
    }

    /// Parses workspace text; `path` names it and anchors relative paths.
    ///
    /// # Errors
    /// [`Problems`], each with file, line and column.
    pub fn parse(path: &Path, src: &str) -> Result<Self, Problems> {
        let file = path.to_path_buf();
        let lines = Lines::new(src);
        let at = |span: Range<usize>| lines.at(span.start);
        let problem = |span: Range<usize>, message: String| Problem {
            file: file.clone(),
            at: Some(at(span)),
            message,
        };
        let spec: WorkspaceSpec = toml::from_str(src).map_err(|e| {
            Problems::one(problem(e.span().unwrap_or(0..0), e.message().to_string()))
        })?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let mut problems = Vec::new();

        let name = spec.name.get_ref().clone();
        if !valid_name(&name) {
            problems.push(problem(
                spec.name.span(),
                format!("workspace name `{name}`: use letters, digits, `_` and `-` only (it becomes part of every key)"),
            ));
        }
        let clock = spec.clock.get_ref();
        let rate = *clock.rate_hz.get_ref();
        if !(rate.is_finite() && (0.01..=100_000.0).contains(&rate)) {
            problems.push(problem(
                clock.rate_hz.span(),
                format!("rate_hz = {rate}: write a rate from 0.01 to 100000 Hz"),
            ));
        }
        let duration = clock.duration_s.as_ref().map(|d| (*d.get_ref(), d.span()));
        if let Some((d, span)) = &duration
            && !(d.is_finite() && *d > 0.0 && *d <= 1e7)
        {
            problems.push(problem(
                span.clone(),
                format!(
                    "duration_s = {d}: write a positive number of seconds, at most 1e7 (116 days)"
                ),
            ));
        }

        let mut robots: Vec<Robot> = Vec::new();
        for r in &spec.robots {
            let rs = r.get_ref();
            let rname = rs.name.get_ref().clone();
            if !valid_name(&rname) {
                problems.push(problem(
                    rs.name.span(),
                    format!("robot name `{rname}`: letters, digits, `_`, `-` only"),
                ));
            }
            if robots.iter().any(|o| o.name == rname) {
                problems.push(problem(
                    rs.name.span(),
                    format!("a second robot named `{rname}`"),
                ));
            }
            if let Some(p) = &rs.plan
                && let Err(e) = p.get_ref().resolve()
            {
                for m in e {
                    problems.push(problem(p.span(), format!("robot `{rname}`: {m}")));
                }
            }
            robots.push(Robot {
                name: rname,
                model: dir.join(rs.model.get_ref()),
                base_link: rs.base_link.clone(),
                tip_link: rs.tip_link.clone(),
                initial_joints: rs.initial_joints.get_ref().clone(),
                base: rs.base.clone(),
                trocar: rs.trocar.clone(),
                safety: rs
                    .safety
                    .as_ref()
                    .map(|t| t.get_ref().clone())
                    .unwrap_or_default(),
                safety_at: rs
                    .safety
                    .as_ref()
                    .map_or_else(|| at(r.span()), |t| at(t.span())),
                plan: rs
                    .plan
                    .as_ref()
                    .map(|t| t.get_ref().clone())
                    .unwrap_or_default(),
                at: at(r.span()),
            });
        }

        let mut instances: Vec<Instance> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for i in &spec.instances {
            let is = i.get_ref();
            let iname = is.name.get_ref().clone();
            if iname == SUPERVISOR {
                problems.push(problem(
                    is.name.span(),
                    format!("instance name `{SUPERVISOR}` is reserved for the safety supervisor's keys; choose another"),
                ));
            } else if !valid_name(&iname) {
                problems.push(problem(
                    is.name.span(),
                    format!("instance name `{iname}`: letters, digits, `_`, `-` only (it becomes part of its keys)"),
                ));
            }
            if !seen.insert(iname.clone()) {
                problems.push(problem(
                    is.name.span(),
                    format!("a second instance named `{iname}`"),
                ));
            }
            if let Some(r) = &is.robot
                && !robots.iter().any(|x| &x.name == r.get_ref())
            {
                problems.push(problem(
                    r.span(),
                    format!(
                        "instance `{iname}`: no robot named `{}` (robots: {})",
                        r.get_ref(),
                        robots
                            .iter()
                            .map(|x| x.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
            if is.safety && is.robot.is_none() {
                problems.push(problem(
                    i.span(),
                    format!("instance `{iname}`: safety = true needs robot = \"…\" (the robot it watches)"),
                ));
            }
            let empty = BTreeMap::new();
            let table = is.config.as_ref().map_or(&empty, |c| c.get_ref());
            let config: toml::Table = table
                .iter()
                .map(|(k, v)| (k.get_ref().clone(), v.clone()))
                .collect();
            instances.push(Instance {
                name: iname,
                plugin: is.plugin.get_ref().clone(),
                robot: is.robot.as_ref().map(|r| r.get_ref().clone()),
                node: is.node.clone(),
                config,
                config_at: table
                    .keys()
                    .map(|k| (k.get_ref().clone(), at(k.span())))
                    .collect(),
                safety: is.safety,
                tolerate_faults: is.tolerate_faults,
                at: at(i.span()),
                plugin_at: at(is.plugin.span()),
                robot_at: is
                    .robot
                    .as_ref()
                    .map_or_else(|| at(i.span()), |r| at(r.span())),
            });
        }

        let mut bindings = Vec::new();
        let names: std::collections::HashSet<&str> =
            instances.iter().map(|i| i.name.as_str()).collect();
        for b in &spec.bindings {
            let bs = b.get_ref();
            let ends = [(&bs.from, "from", "an output"), (&bs.to, "to", "an input")];
            let mut parsed = Vec::new();
            for (end, field, what) in ends {
                match split_endpoint(end.get_ref()) {
                    Some(e) => {
                        if e.0 != SUPERVISOR && !names.contains(e.0.as_str()) {
                            problems.push(problem(
                                end.span(),
                                format!(
                                    "{field} = \"{}\": no instance named `{}`",
                                    end.get_ref(),
                                    e.0
                                ),
                            ));
                        }
                        parsed.push(e);
                    }
                    None => problems.push(problem(
                        end.span(),
                        format!(
                            "{field} = \"{}\": write \"instance/port\" naming {what}",
                            end.get_ref()
                        ),
                    )),
                }
            }
            if let [from, to] = parsed.as_slice() {
                bindings.push(Binding {
                    from: from.clone(),
                    to: to.clone(),
                    from_at: at(bs.from.span()),
                    to_at: at(bs.to.span()),
                    feedback: bs.feedback,
                });
            }
        }
        let plugin_dirs = spec.plugin_dirs.iter().map(|d| dir.join(d)).collect();
        let nodes = instances.iter().filter_map(|i| i.node.clone()).collect();
        let security = crate::security::parse(
            spec.security.as_ref(),
            &dir,
            &nodes,
            &at,
            &problem,
            &mut problems,
        );
        let foxglove = crate::live_view::parse(
            spec.foxglove.as_ref(),
            &instances,
            &at,
            &problem,
            &mut problems,
        );
        if !problems.is_empty() {
            return Err(Problems(problems));
        }
        Ok(Self {
            path: file,
            name,
            description: spec.description.clone(),
            plugin_dirs,
            clock: clock.mode,
            rate_hz: rate,
            duration_s: duration.map(|d| d.0),
            robots,
            instances,
            bindings,
            security,
            foxglove,
        })
    }

    /// The key of an instance's port: `trocar/<workspace>/<instance>/<port>`.
    #[must_use]
    pub fn key(&self, instance: &str, port: &str) -> String {
        format!("trocar/{}/{instance}/{port}", self.name)
    }

    /// The robot named `name`.
    #[must_use]
    pub fn robot(&self, name: &str) -> Option<&Robot> {
        self.robots.iter().find(|r| r.name == name)
    }
}

pub use crate::instance_config::instance_config;

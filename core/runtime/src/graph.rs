//! The runtime graph: what a checked workspace is. Nodes are the plugin
//! instances plus one built-in supervisor node per supervised robot
//! (`supervisor/<robot>`); edges are the bindings with their message type,
//! the actuator bindings shown as they run (controller → supervisor →
//! driver), and the supervisor's own inputs. The schedule is a topological
//! order of the edges that are not feedback edges, ties broken by node
//! name, so it is a property of the graph and never of the file's order.

use std::collections::BTreeSet;

use serde::Serialize;
use trocar_plugin_api::Kind;

use crate::workspace::Location;

/// The name of the supervisor node of `robot`.
#[must_use]
pub fn supervisor_node(robot: &str) -> String {
    format!("{}/{robot}", crate::workspace::SUPERVISOR)
}

/// The supervisor node's input ports.
pub mod supervisor_ports {
    /// The controller's JointCommand.
    pub const JOINT_COMMAND: &str = "joint_command";
    /// The driver's JointState (feedback).
    pub const JOINT_STATE: &str = "joint_state";
    /// The controller's GripperCommand.
    pub const GRIPPER_COMMAND: &str = "gripper_command";
    /// The gripper driver's GripperState (feedback).
    pub const GRIPPER_STATE: &str = "gripper_state";
    /// Every SafetyCommand output of the workspace (feedback).
    pub const SAFETY_COMMAND: &str = "safety_command";
    /// Every Event output: an e-stop event stops the robot (feedback).
    pub const ESTOP: &str = "estop";
    /// What the controller reads, and the outputs of `safety = true`
    /// instances: watched for staleness (feedback).
    pub const WATCH: &str = "watch";
    /// The other instrument robots' JointState, for the shaft distance
    /// check (feedback).
    pub const SHAFTS: &str = "shafts";
    /// The driver's Metrics (a physics driver's `trocar_force_n`, for the
    /// force limit; feedback).
    pub const WALL: &str = "wall";
    /// Checked commands out (key `supervisor/<robot>_state` and so on).
    pub const STATE: &str = "state";
    /// Every transition (key `supervisor/events`, shared by all robots).
    pub const EVENTS: &str = "events";
    /// Plugins' log lines (key `supervisor/log`, published by the runtime
    /// of each process, not by a supervisor node: no edge in the graph).
    pub const LOG: &str = "log";
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    /// A plugin of the declared kind.
    Plugin(Kind),
    /// A plugin whose kind byte is none of the known ones.
    Unknown(u8),
    /// A robot's built-in supervisor.
    Supervisor,
}

impl NodeKind {
    /// The lowercase name (`input`, `controller`, `driver`, `sink`,
    /// `supervisor`, `unknown`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Plugin(k) => k.name(),
            Self::Unknown(_) => "unknown",
            Self::Supervisor => "supervisor",
        }
    }
}

/// A node of the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// The instance name, or `supervisor/<robot>`.
    pub name: String,
    /// The plugin (`supervisor` for supervisor nodes: built in).
    pub plugin: String,
    /// What it is.
    pub kind: NodeKind,
    /// The robot it works on.
    pub robot: Option<String>,
    /// The machine node it runs on (distributed runs): a supervisor runs
    /// where its robot's driver runs.
    pub node: Option<String>,
    /// The workspace instance it is (`None` for a supervisor).
    pub instance: Option<usize>,
}

/// An edge: an output feeding an input.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// `(node, port)` of the output.
    pub from: (usize, String),
    /// `(node, port)` of the input.
    pub to: (usize, String),
    /// The message type (`raw::MSG_ANY` for any).
    pub msg_type: u8,
    /// A feedback edge: the input reads the previous cycle's message, and
    /// the schedule does not order along it.
    pub feedback: bool,
    /// The bus key it carries.
    pub key: String,
    /// The binding it comes from (`None`: the supervisor's own inputs).
    pub at: Option<Location>,
}

/// The checked workspace as a graph, with its schedule.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Graph {
    /// Instances in workspace order, then supervisors in robot order.
    pub nodes: Vec<Node>,
    /// Every edge.
    pub edges: Vec<Edge>,
    /// The schedule: node indices in stepping order.
    pub order: Vec<usize>,
}

/// A cycle of non-feedback edges: the schedule cannot order it.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The edges around the cycle, in order.
    pub edges: Vec<usize>,
}

impl Graph {
    /// The index of the node named `name`.
    #[must_use]
    pub fn find(&self, name: &str) -> Option<usize> {
        self.nodes.iter().position(|n| n.name == name)
    }

    /// The supervisor node of `robot`, if it has one.
    #[must_use]
    pub fn supervisor(&self, robot: &str) -> Option<usize> {
        self.find(&supervisor_node(robot))
    }

    /// `node/port` of an edge end.
    #[must_use]
    pub fn endpoint(&self, end: &(usize, String)) -> String {
        format!("{}/{}", self.nodes[end.0].name, end.1)
    }

    /// Computes [`Graph::order`]: Kahn's algorithm over the non-feedback
    /// edges, always taking the ready node with the smallest name, so the
    /// same graph gives the same schedule whatever the file's order.
    ///
    /// # Errors
    /// A cycle of non-feedback edges.
    pub fn schedule(&mut self) -> Result<(), Cycle> {
        let n = self.nodes.len();
        let mut indegree = vec![0usize; n];
        let mut out: Vec<Vec<usize>> = vec![Vec::new(); n];
        for e in self
            .edges
            .iter()
            .filter(|e| !e.feedback && e.from.0 != e.to.0)
        {
            indegree[e.to.0] += 1;
            out[e.from.0].push(e.to.0);
        }
        let mut ready: BTreeSet<(&str, usize)> = (0..n)
            .filter(|i| indegree[*i] == 0)
            .map(|i| (self.nodes[i].name.as_str(), i))
            .collect();
        let mut order = Vec::with_capacity(n);
        while let Some(first) = ready.pop_first() {
            let i = first.1;
            order.push(i);
            for &j in &out[i] {
                indegree[j] -= 1;
                if indegree[j] == 0 {
                    ready.insert((self.nodes[j].name.as_str(), j));
                }
            }
        }
        if order.len() < n {
            return Err(self.find_cycle(&indegree));
        }
        self.order = order;
        Ok(())
    }

    /// A cycle among the nodes left with incoming edges.
    fn find_cycle(&self, indegree: &[usize]) -> Cycle {
        let left = |i: usize| indegree[i] > 0;
        // Walk backwards along unscheduled edges until a node repeats.
        let Some(start) = (0..self.nodes.len()).find(|i| left(*i)) else {
            return Cycle { edges: Vec::new() };
        };
        let mut path: Vec<usize> = Vec::new();
        let mut at = start;
        let mut seen = vec![usize::MAX; self.nodes.len()];
        loop {
            if seen[at] != usize::MAX {
                let mut edges: Vec<usize> = path[seen[at]..].to_vec();
                edges.reverse();
                return Cycle { edges };
            }
            seen[at] = path.len();
            let Some(e) = self
                .edges
                .iter()
                .position(|e| !e.feedback && e.to.0 == at && left(e.from.0) && e.from.0 != at)
            else {
                return Cycle { edges: path };
            };
            path.push(e);
            at = self.edges[e].from.0;
        }
    }

    /// The node names in schedule order.
    #[must_use]
    pub fn order_names(&self) -> Vec<&str> {
        self.order
            .iter()
            .map(|i| self.nodes[*i].name.as_str())
            .collect()
    }

    /// The graph as JSON: `{"nodes": [{"name", "plugin", "kind", "robot",
    /// "node"}], "edges": [{"from", "to", "type", "feedback", "key"}],
    /// "order": [...]}`.
    #[must_use]
    pub fn to_json(&self) -> serde_json::Value {
        #[derive(Serialize)]
        struct N<'a> {
            name: &'a str,
            plugin: &'a str,
            kind: &'a str,
            robot: Option<&'a str>,
            node: Option<&'a str>,
        }
        #[derive(Serialize)]
        struct E<'a> {
            from: String,
            to: String,
            #[serde(rename = "type")]
            msg_type: &'a str,
            feedback: bool,
            key: &'a str,
            line: Option<usize>,
        }
        let nodes: Vec<N<'_>> = self
            .nodes
            .iter()
            .map(|n| N {
                name: &n.name,
                plugin: &n.plugin,
                kind: n.kind.name(),
                robot: n.robot.as_deref(),
                node: n.node.as_deref(),
            })
            .collect();
        let edges: Vec<E<'_>> = self
            .edges
            .iter()
            .map(|e| E {
                from: self.endpoint(&e.from),
                to: self.endpoint(&e.to),
                msg_type: type_label(e.msg_type),
                feedback: e.feedback,
                key: &e.key,
                line: e.at.map(|l| l.line),
            })
            .collect();
        serde_json::json!({"nodes": nodes, "edges": edges, "order": self.order_names()})
    }

    /// The graph in Graphviz's DOT language: one box per instance, a
    /// double octagon per supervisor, actuator edges bold red, feedback
    /// edges dashed, each labelled with its message type. The schedule
    /// numbers the nodes.
    #[must_use]
    pub fn to_dot(&self, title: &str) -> String {
        // A quoted DOT string of one or more lines (`\n` between them).
        let ql = |lines: &[&str]| {
            let esc: Vec<String> = lines
                .iter()
                .map(|s| s.replace('\\', "\\\\").replace('"', "\\\""))
                .collect();
            format!("\"{}\"", esc.join("\\n"))
        };
        let q = |s: &str| ql(&[s]);
        let mut out = format!(
            "digraph {} {{\n  rankdir=LR;\n  labelloc=t;\n  label={};\n  node [fontname=\"Helvetica\", fontsize=11];\n  edge [fontname=\"Helvetica\", fontsize=9];\n",
            q(title),
            q(&format!(
                "{title}: the runtime graph (numbers: the schedule)"
            ))
        );
        for (step, &i) in self.order.iter().enumerate() {
            let n = &self.nodes[i];
            let (shape, color) = match n.kind {
                NodeKind::Supervisor => ("doubleoctagon", "#f4c7c3"),
                NodeKind::Plugin(Kind::Input) => ("box", "#d9ead3"),
                NodeKind::Plugin(Kind::Controller) => ("box", "#cfe2f3"),
                NodeKind::Plugin(Kind::Driver) => ("box", "#fff2cc"),
                _ => ("box", "#eeeeee"),
            };
            let first = format!("{}. {}", step + 1, n.name);
            out.push_str(&format!(
                "  {} [label={}, shape={shape}, style=filled, fillcolor=\"{color}\"];\n",
                q(&n.name),
                ql(&[&first, &n.plugin])
            ));
        }
        for e in &self.edges {
            let actuator = trocar_msg::is_actuator(e.msg_type);
            let style = match (e.feedback, actuator) {
                (true, _) => ", style=dashed, color=\"#888888\"",
                (false, true) => ", penwidth=2, color=\"#c0392b\"",
                _ => "",
            };
            out.push_str(&format!(
                "  {} -> {} [label={}{style}];\n",
                q(&self.nodes[e.from.0].name),
                q(&self.nodes[e.to.0].name),
                ql(&[
                    &format!("{} → {}", e.from.1, e.to.1),
                    type_label(e.msg_type)
                ])
            ));
        }
        out.push_str("}\n");
        out
    }
}

/// A message type's name, `Any` for ports of every type.
#[must_use]
pub fn type_label(t: u8) -> &'static str {
    if t == trocar_plugin_api::raw::MSG_ANY {
        "Any"
    } else {
        trocar_msg::type_name(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(name: &str) -> Node {
        Node {
            name: name.into(),
            plugin: "p".into(),
            kind: NodeKind::Plugin(Kind::Sink),
            robot: None,
            node: None,
            instance: None,
        }
    }

    fn edge(a: usize, b: usize, feedback: bool) -> Edge {
        Edge {
            from: (a, "out".into()),
            to: (b, "in".into()),
            msg_type: 0,
            feedback,
            key: String::new(),
            at: None,
        }
    }

    #[test]
    fn order_follows_edges_then_names() {
        // d → b → a, c alone: c and d are ready first (c < d by name).
        let mut g = Graph {
            nodes: ["a", "b", "c", "d"].map(node).to_vec(),
            edges: vec![edge(3, 1, false), edge(1, 0, false), edge(0, 3, true)],
            order: Vec::new(),
        };
        g.schedule().unwrap();
        assert_eq!(g.order_names(), ["c", "d", "b", "a"]);
    }

    #[test]
    fn a_cycle_without_feedback_is_named() {
        let mut g = Graph {
            nodes: ["a", "b", "c"].map(node).to_vec(),
            edges: vec![edge(0, 1, false), edge(1, 2, false), edge(2, 0, false)],
            order: Vec::new(),
        };
        let c = g.schedule().unwrap_err();
        let mut names: Vec<usize> = c.edges.iter().map(|e| g.edges[*e].from.0).collect();
        names.sort_unstable();
        assert_eq!(names, [0, 1, 2], "{c:?}");
    }
}

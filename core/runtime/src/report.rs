//! What a run is asked to do and what it did.

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::safety::{SafetyCounts, State, Transition};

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
    /// Time every node's steps ([`RunReport::step_ns`]); two clock readings
    /// per node and cycle, so off by default.
    pub profile: bool,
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
            profile: false,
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
    /// Writes refused by the host (no such port, wrong type, malformed),
    /// per instance that had any.
    pub refused: Vec<RefusedWrites>,
    /// Wall clock only: cycles whose work ended past their deadline (the
    /// next one then starts late).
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
    /// Messages from the network that passed but were not the newest of
    /// their key in their cycle (only the newest is put on the bus).
    pub superseded: u64,
    /// Messages from the network dropped, per key: count and last reason.
    pub dropped: BTreeMap<String, (u64, String)>,
    /// Instances whose faults and refused writes do not fail the run.
    pub tolerated: Vec<String>,
    /// The schedule the run stepped, by node name.
    pub order: Vec<String>,
    /// With [`RunOptions::profile`]: the wall time spent in each node of
    /// [`RunReport::order`] over the run, ns (host side included: its
    /// inputs copied in, its writes checked and published).
    pub step_ns: Vec<u64>,
}

impl RunReport {
    /// With [`RunOptions::profile`]: each node's mean step time, ns, in
    /// schedule order, then `"(runtime)"`: the rest of the loop per cycle
    /// (taking in the network, latching feedback, events, progress).
    #[must_use]
    pub fn profile(&self) -> Vec<(String, f64)> {
        if self.step_ns.is_empty() || self.cycles == 0 {
            return Vec::new();
        }
        #[allow(clippy::cast_precision_loss, reason = "a mean")]
        let per_cycle = |ns: u64| ns as f64 / self.cycles as f64;
        let mut out: Vec<(String, f64)> = self
            .order
            .iter()
            .cloned()
            .zip(self.step_ns.iter().map(|n| per_cycle(*n)))
            .collect();
        let nodes: f64 = out.iter().map(|(_, t)| t).sum();
        #[allow(clippy::cast_precision_loss, reason = "a mean")]
        let cycle = self.wall_s * 1e9 / self.cycles as f64;
        out.push(("(runtime)".to_string(), (cycle - nodes).max(0.0)));
        out
    }

    pub(crate) fn note_drop(&mut self, key: &str, reason: String) {
        let e = self
            .dropped
            .entry(key.to_string())
            .or_insert((0, String::new()));
        e.0 += 1;
        e.1 = reason;
    }

    /// Why the run failed, one line each: the instances that faulted and
    /// the instances with refused writes, except those the workspace
    /// tolerates (`tolerate_faults = true`). Empty: the run succeeded.
    #[must_use]
    pub fn failures(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .faults
            .iter()
            .filter(|f| !self.tolerated.contains(&f.instance))
            .map(|f| {
                format!(
                    "{} faulted at t = {:.3} s: {}",
                    f.instance, f.time_s, f.reason
                )
            })
            .collect();
        for r in self
            .refused
            .iter()
            .filter(|r| !self.tolerated.contains(&r.instance))
        {
            out.push(format!(
                "{}: {} write(s) refused by the host (first on {})",
                r.instance,
                r.count,
                r.ports.join(", ")
            ));
        }
        out
    }
}

/// The writes the host refused to one instance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefusedWrites {
    /// The instance.
    pub instance: String,
    /// How many writes were refused.
    pub count: u64,
    /// The ports they were refused on, each logged at ERROR and recorded as
    /// an event the first time.
    pub ports: Vec<String>,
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

/// Progress of a run, for the terminal.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Cycles done.
    pub cycle: u64,
    /// Cycles in all.
    pub total: u64,
}

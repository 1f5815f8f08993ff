//! The loop: a plain walk over the schedule, every cycle. What the network
//! brought is put on the bus first, the feedback copies are latched, then
//! each node — instance or supervisor — is stepped in the graph's order, and
//! what it wrote is published before the next one runs.

use std::time::{Duration, Instant};

use trocar_msg::{Event, EventKind, Message, Metrics};
use trocar_plugin_api::raw;

use crate::ffi::PluginInstance;
use crate::prepare::{Prepared, Step};
use crate::report::{InstanceFault, Progress, RefusedWrites, RunOptions, RunReport, SafetySummary};
use crate::safety::Transition;
use crate::workspace::{ClockMode, SUPERVISOR};

/// Messages to publish for a replayed instance: `(time ns, bus slot, bytes)`.
type ReplayQueue = std::collections::VecDeque<(u64, usize, Vec<u8>)>;

#[allow(clippy::cast_precision_loss)]
fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// `events.csv` and the events key: one place that writes both.
///
/// The key holds one message and a reader steps once a cycle, so two
/// events published in one cycle would reach it as one: events wait in
/// `pending` and go out one a cycle, at its start, each with its own time.
struct Events {
    csv: String,
    slot: usize,
    pending: std::collections::VecDeque<Vec<u8>>,
}

/// The most events waiting for the key (`events.csv` has them all).
const EVENTS_PENDING: usize = 4096;

impl Events {
    fn row(&mut self, now: u64, source: &str, kind: &str, text: &str) {
        self.csv.push_str(&format!(
            "{},{source},{kind},\"{}\"\n",
            secs(now),
            text.replace('"', "'")
        ));
    }

    /// A row and an [`Event`] on `supervisor/events` (into the MCAP of a
    /// logger bound to it).
    fn publish(&mut self, now: u64, kind: EventKind, source: String, text: String) {
        self.row(now, &source, kind.name(), &text);
        let e = Event {
            time_ns: now,
            kind,
            source,
            text,
        };
        if self.pending.len() >= EVENTS_PENDING {
            self.pending.pop_front();
        }
        self.pending.push_back(e.encode());
    }

    /// The start of a cycle: the oldest waiting event goes out.
    fn next(&mut self, bus: &mut crate::bus::Bus) {
        if let Some(b) = self.pending.pop_front() {
            bus.publish(self.slot, &b);
        }
    }

    fn transitions(&mut self, now: u64, list: Vec<Transition>) {
        for t in list {
            let text = format!("{} → {}: {}", t.from.name(), t.to.name(), t.reason);
            self.publish(now, t.kind, format!("{SUPERVISOR}/{}", t.robot), text);
        }
    }
}

/// A run in progress ([`Prepared::start`]): stepped a cycle at a time,
/// exactly as [`Prepared::run`] steps it.
pub struct Session {
    prepared: Prepared,
    profile: bool,
    stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    wall: bool,
    total: u64,
    dt_ns: u64,
    start: Instant,
    events: Events,
    faulted: Vec<bool>,
    report: RunReport,
    replay: Vec<Option<ReplayQueue>>,
    step_every: u64,
    /// Cycles run so far (the next cycle's index).
    cycle: u64,
    step_ns: Vec<u64>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("workspace", &self.prepared.workspace.name)
            .field("cycle", &self.cycle)
            .field("total", &self.total)
            .finish_non_exhaustive()
    }
}

impl Session {
    /// Runs the next cycle; `false`, running nothing, once the run is over
    /// (its length reached, or stopped from outside).
    pub fn step(&mut self, progress: &mut impl FnMut(Progress)) -> bool {
        let cycle = self.cycle;
        if cycle >= self.total {
            return false;
        }
        if self
            .stop
            .as_ref()
            .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
        {
            self.report.stopped = true;
            return false;
        }
        self.cycle = cycle + 1;
        let now = cycle * self.dt_ns;
        let p = &mut self.prepared;
        p.bus.set_time(now);
        p.plugin_log.start_cycle(cycle);
        p.receive(now, &mut self.report, &mut self.events);
        self.events.next(&mut p.bus);
        p.plugin_log.publish(&mut p.bus, now);
        p.bus.latch();
        for i in 0..p.steps.len() {
            let t0 = self.profile.then(Instant::now);
            match p.steps[i] {
                Step::Supervisor(s) => {
                    let t = p.supervisors[s].step(&mut p.bus, now);
                    self.events.transitions(now, t);
                }
                Step::Instance(k) => {
                    if let Some(queue) = &mut self.replay[k] {
                        while queue.front().is_some_and(|(t, _, _)| *t <= now) {
                            if let Some((_, slot, bytes)) = queue.pop_front() {
                                p.bus.publish(slot, &bytes);
                            }
                        }
                        continue;
                    }
                    if !self.faulted[k] {
                        self.faulted[k] =
                            p.step_instance(k, now, &mut self.report, &mut self.events);
                    }
                }
            }
            if let (Some(t0), Some(total)) = (t0, self.step_ns.get_mut(i)) {
                *total += u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
            }
        }
        if self.wall {
            let deadline = self.start + Duration::from_nanos((cycle + 1) * self.dt_ns);
            let now = Instant::now();
            if now > deadline {
                self.report.overruns += 1;
            } else {
                std::thread::sleep(deadline - now);
            }
        }
        if cycle.is_multiple_of(self.step_every) || cycle + 1 == self.total {
            progress(Progress {
                cycle: cycle + 1,
                total: self.total,
            });
        }
        true
    }

    /// Cycles run so far.
    #[must_use]
    pub fn cycles(&self) -> u64 {
        self.cycle
    }

    /// The run's length in cycles.
    #[must_use]
    pub fn total_cycles(&self) -> u64 {
        self.total
    }

    /// The control period, ns.
    #[must_use]
    pub fn period_ns(&self) -> u64 {
        self.dt_ns
    }

    /// The workspace being run.
    #[must_use]
    pub fn workspace(&self) -> &crate::Workspace {
        &self.prepared.workspace
    }

    /// The latest message on `key` (a full bus key) and how many were
    /// published on it, or `None` for a key this process has no slot for.
    #[must_use]
    pub fn latest(&self, key: &str) -> Option<(&[u8], u64)> {
        let bus = &self.prepared.bus;
        bus.find(key).map(|slot| bus.latest(slot))
    }

    /// Every key of this process's bus.
    #[must_use]
    pub fn keys(&self) -> Vec<String> {
        self.prepared
            .bus
            .counts()
            .into_iter()
            .map(|(k, _)| k)
            .collect()
    }

    /// The message type of `instance`'s output `port`, when it has one.
    #[must_use]
    pub fn output_type(&self, instance: &str, port: &str) -> Option<u8> {
        self.prepared
            .instances
            .iter()
            .find(|l| l.name == instance)
            .and_then(|l| l.outputs.get(port))
            .map(|(_, t)| *t)
    }

    /// Publishes `bytes` (a message of the port's type, encoded) on the
    /// output `port` of `instance` when that instance's turn comes in the
    /// next cycle. Only for an instance the run was started to replay
    /// ([`RunOptions::replay`]): its messages stand in for its steps, so
    /// the supervisors see them as from the source the workspace binds.
    ///
    /// # Errors
    /// A message saying why nothing was queued: no such instance, it is
    /// stepped by its plugin, no such output, or the bytes are not a
    /// message of the port's type.
    pub fn inject(&mut self, instance: &str, port: &str, bytes: Vec<u8>) -> Result<(), String> {
        let Some(k) = self
            .prepared
            .instances
            .iter()
            .position(|l| l.name == instance)
        else {
            return Err(format!("no instance `{instance}` in this process"));
        };
        let Some(queue) = self.replay[k].as_mut() else {
            return Err(format!(
                "`{instance}` is stepped by its plugin; drive it from outside to publish for it"
            ));
        };
        let Some((slot, msg_type)) = self.prepared.instances[k].outputs.get(port) else {
            let ports: Vec<&String> = self.prepared.instances[k].outputs.keys().collect();
            return Err(format!(
                "`{instance}` has no output `{port}` (its outputs: {ports:?})"
            ));
        };
        match trocar_msg::validate(&bytes) {
            Ok(t) if t == *msg_type => {}
            Ok(t) => {
                return Err(format!(
                    "`{instance}/{port}` carries {}, not {}",
                    trocar_msg::type_name(*msg_type),
                    trocar_msg::type_name(t)
                ));
            }
            Err(e) => return Err(format!("not a message for `{instance}/{port}`: {e}")),
        }
        queue.push_back((self.cycle * self.dt_ns, *slot, bytes));
        Ok(())
    }

    /// Each robot's supervisor state, by robot name.
    #[must_use]
    pub fn safety_states(&self) -> Vec<(String, crate::safety::State)> {
        self.prepared
            .supervisors
            .iter()
            .map(|s| (s.sup.robot().to_string(), s.sup.state()))
            .collect()
    }

    /// Ends the run as [`Prepared::run`] ends it: every instance destroyed
    /// in schedule order, the report filled in.
    #[must_use]
    pub fn finish(mut self) -> RunReport {
        let done = self.cycle;
        self.report.cycles = done;
        self.report.time_s = secs(done * self.dt_ns);
        self.report.wall_s = self.start.elapsed().as_secs_f64();
        self.report.step_ns = self.step_ns;
        let mut report = self.report;
        self.prepared.finish(&mut report, self.events.csv);
        report
    }
}

impl Prepared {
    /// Takes in what the network brought, and tells the supervisors about
    /// lost or returning instances.
    fn receive(&mut self, now: u64, report: &mut RunReport, events: &mut Events) {
        let log_seq = self.bus.latest(self.plugin_log.slot()).1;
        let rx = self.bus.receive();
        if self.bus.latest(self.plugin_log.slot()).1 != log_seq {
            let (bytes, _) = self.bus.latest(self.plugin_log.slot());
            let refused = self.plugin_log.merge(bytes);
            if refused > 0 {
                let key = self.bus.key(self.plugin_log.slot()).to_string();
                for _ in 0..refused {
                    report.note_drop(
                        &key,
                        "a log line for an instance of this process or of no instance".into(),
                    );
                }
            }
        }
        report.received += rx.accepted;
        report.superseded += rx.superseded;
        for (key, why) in rx.dropped {
            report.note_drop(&key, why);
        }
        for (instance, alive) in rx.liveliness {
            for s in self
                .supervisors
                .iter_mut()
                .filter(|s| s.watched.contains(&instance))
            {
                if alive {
                    let who = format!("{SUPERVISOR}/{}", s.sup.robot());
                    events.row(
                        now,
                        &who,
                        "info",
                        &format!("{instance} is back; engage to resume"),
                    );
                } else {
                    let prefix = format!("trocar/{}/{instance}/", self.workspace.name);
                    let age = s.sup.source_age_s(&prefix, now).map_or_else(
                        || "nothing received from it yet".to_string(),
                        |a| format!("its last message {:.1} ms ago", a * 1e3),
                    );
                    s.sup.external_hold(
                        now,
                        format!("{instance} is lost (its liveliness token is gone; {age})"),
                    );
                }
            }
        }
    }

    /// Runs the loop: each cycle every node of this process, in the graph's
    /// order, gets its bound inputs and is stepped; what it wrote is
    /// published before the next node runs. A faulting instance is not
    /// stepped again (what it wrote in the faulting step is dropped); the
    /// others go on, and a `safety = true` instance's fault holds its robot.
    pub fn run(self, opts: &RunOptions, mut progress: impl FnMut(Progress)) -> RunReport {
        let mut session = self.start(opts);
        while session.step(&mut progress) {}
        session.finish()
    }

    /// The run of [`Prepared::run`], started but not stepped: the caller
    /// steps it a cycle at a time ([`Session::step`]) and may look at the
    /// bus in between; [`Session::finish`] ends it as `run` does.
    #[must_use]
    pub fn start(mut self, opts: &RunOptions) -> Session {
        let rate = self.workspace.rate_hz;
        let duration = opts
            .duration_s
            .or(self.workspace.duration_s)
            .unwrap_or(10.0);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let total = (duration * rate).round().max(1.0) as u64;
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let dt_ns = (1e9 / rate).round() as u64;
        let wall = opts.realtime || self.workspace.clock == ClockMode::Wall;
        let events = Events {
            csv: String::from("time_s,instance,event,reason\n"),
            slot: self.events_slot,
            pending: std::collections::VecDeque::new(),
        };
        let report = RunReport {
            run_dir: self.run_dir.clone(),
            order: self.order.clone(),
            tolerated: self
                .instances
                .iter()
                .filter(|l| l.tolerate)
                .map(|l| l.name.clone())
                .collect(),
            ..RunReport::default()
        };
        if opts.record {
            self.bus.record();
        }
        // Replayed instances: their messages by time, consumed in order.
        let replay: Vec<Option<ReplayQueue>> = self
            .instances
            .iter()
            .map(|l| {
                opts.replay.get(&l.name).map(|msgs| {
                    msgs.iter()
                        .filter_map(|(t, port, b)| {
                            l.outputs.get(port).map(|(slot, _)| (*t, *slot, b.clone()))
                        })
                        .collect()
                })
            })
            .collect();
        Session {
            faulted: vec![false; self.instances.len()],
            step_ns: vec![0u64; if opts.profile { self.steps.len() } else { 0 }],
            profile: opts.profile,
            stop: opts.stop.clone(),
            prepared: self,
            wall,
            total,
            dt_ns,
            start: Instant::now(),
            events,
            report,
            replay,
            step_every: (total / 100).max(1),
            cycle: 0,
        }
    }

    /// Steps instance `k`; true when it faulted.
    fn step_instance(
        &mut self,
        k: usize,
        now: u64,
        report: &mut RunReport,
        events: &mut Events,
    ) -> bool {
        let l = &mut self.instances[k];
        l.plugin.ports_mut().pull(&self.bus);
        let code = l.plugin.step(now);
        let log = l.plugin.take_log();
        if !log.is_empty() {
            self.plugin_log.add(now, &l.name, &log);
            self.plugin_log.publish(&mut self.bus, now);
        }
        let ok = code == raw::STEP_OK;
        if ok {
            l.plugin.ports_mut().push(&mut self.bus);
        } else {
            l.plugin.ports_mut().discard();
        }
        let refusals = l.plugin.ports_mut().take_refusals();
        if ok && refusals.is_empty() {
            return false;
        }
        let name = l.name.clone();
        for r in refusals {
            let text = format!("write to port {} refused: {}", r.port, r.reason);
            tracing::error!(instance = %name, "{text}");
            events.publish(now, EventKind::Fault, name.clone(), text);
        }
        if ok {
            return false;
        }
        let reason = PluginInstance::fault_reason(&log, code);
        tracing::error!(instance = %name, "faulted: {reason}");
        events.publish(now, EventKind::Fault, name.clone(), reason.clone());
        if let Some(s) = self.instances[k].guards {
            let sup = &mut self.supervisors[s].sup;
            sup.block(
                now,
                format!("safety instance {name} faulted ({reason}); nothing watches the robot"),
            );
        }
        report.faults.push(InstanceFault {
            instance: name,
            time_s: secs(now),
            reason,
        });
        true
    }

    fn finish(mut self, report: &mut RunReport, events_csv: String) {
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
        for l in &mut self.instances {
            let ports = l.plugin.ports_mut();
            if ports.rejected > 0 {
                report.refused.push(RefusedWrites {
                    instance: l.name.clone(),
                    count: ports.rejected,
                    ports: ports.refused_ports().to_vec(),
                });
            }
        }
        report.safety = self
            .supervisors
            .iter()
            .map(|s| SafetySummary {
                robot: s.sup.robot().to_string(),
                state: s.sup.state(),
                counts: s.sup.counts(),
                transitions: s.transitions.clone(),
            })
            .collect();
        let _ = std::fs::write(self.run_dir.join("events.csv"), events_csv);
        // Instances are destroyed here, in schedule order, each exactly once.
        drop(self.instances);
    }
}

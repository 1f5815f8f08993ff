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
    pub fn run(mut self, opts: &RunOptions, mut progress: impl FnMut(Progress)) -> RunReport {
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
        let start = Instant::now();
        let mut events = Events {
            csv: String::from("time_s,instance,event,reason\n"),
            slot: self.events_slot,
            pending: std::collections::VecDeque::new(),
        };
        let mut faulted = vec![false; self.instances.len()];
        let mut report = RunReport {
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
        let step_every = (total / 100).max(1);
        if opts.record {
            self.bus.record();
        }
        // Replayed instances: their messages by time, consumed in order.
        let mut replay: Vec<Option<ReplayQueue>> = self
            .instances
            .iter()
            .map(|l| {
                opts.replay.get(&l.name).map(|msgs| {
                    msgs.iter()
                        .filter_map(|(t, port, b)| {
                            l.outputs.get(port).map(|slot| (*t, *slot, b.clone()))
                        })
                        .collect()
                })
            })
            .collect();
        let mut done = 0;
        let mut step_ns = vec![0u64; if opts.profile { self.steps.len() } else { 0 }];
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
            self.plugin_log.start_cycle(cycle);
            self.receive(now, &mut report, &mut events);
            events.next(&mut self.bus);
            self.plugin_log.publish(&mut self.bus, now);
            self.bus.latch();
            for i in 0..self.steps.len() {
                let t0 = opts.profile.then(Instant::now);
                match self.steps[i] {
                    Step::Supervisor(s) => {
                        let t = self.supervisors[s].step(&mut self.bus, now);
                        events.transitions(now, t);
                    }
                    Step::Instance(k) => {
                        if let Some(queue) = &mut replay[k] {
                            while queue.front().is_some_and(|(t, _, _)| *t <= now) {
                                if let Some((_, slot, bytes)) = queue.pop_front() {
                                    self.bus.publish(slot, &bytes);
                                }
                            }
                            continue;
                        }
                        if !faulted[k] {
                            faulted[k] = self.step_instance(k, now, &mut report, &mut events);
                        }
                    }
                }
                if let (Some(t0), Some(total)) = (t0, step_ns.get_mut(i)) {
                    *total += u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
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
        report.time_s = secs(done * dt_ns);
        report.wall_s = start.elapsed().as_secs_f64();
        report.step_ns = step_ns;
        self.finish(&mut report, events.csv);
        report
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

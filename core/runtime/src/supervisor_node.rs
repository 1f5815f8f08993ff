//! A robot's supervisor as a node of the graph: its bus slots, what it has
//! seen, and one step — orders and e-stops, staleness, the other robots'
//! shafts, then the joint command and the jaw command, each checked before
//! the driver gets it.

use trocar_control::geometry::{Segment, segment_distance};
use trocar_kinematics::SerialChain;
use trocar_msg::{
    Event, EventKind, GripperCommand, GripperState, JointCommand, JointState, Message, Metrics,
    SafetyAction, SafetyCommand,
};

use crate::bus::Bus;
use crate::safety::{State, Supervisor, Transition};

/// A slot and the last sequence number taken from it.
type Watched = (usize, u64);

fn fresh<'b>(bus: &'b Bus, slot: &mut Watched) -> Option<&'b [u8]> {
    let (bytes, seq) = bus.latest(slot.0);
    (seq > slot.1).then(|| {
        slot.1 = seq;
        bytes
    })
}

/// Another robot holding an instrument, for the shaft distance check.
#[derive(Debug)]
pub(crate) struct OtherShaft {
    pub(crate) robot: String,
    pub(crate) chain: SerialChain,
    /// Its JointState, as of the previous cycle.
    pub(crate) state: usize,
    pub(crate) length: f64,
    /// Its shaft at the previous state (sequence number).
    pub(crate) prev: Option<(u64, Segment)>,
}

/// The jaw side of a supervisor.
#[derive(Debug)]
pub(crate) struct Jaw {
    pub(crate) command: Watched,
    /// Its GripperState, as of the previous cycle.
    pub(crate) state: Option<Watched>,
    pub(crate) out: usize,
    pub(crate) measured: Option<f64>,
    /// The opening last forwarded.
    pub(crate) target: Option<f64>,
    pub(crate) forwarded: u64,
    pub(crate) dropped: u64,
    pub(crate) holds_sent: u64,
}

/// A supervisor at work.
#[derive(Debug)]
pub(crate) struct SupervisorNode {
    pub(crate) sup: Supervisor,
    /// Instances whose loss (liveliness) holds the robot.
    pub(crate) watched: Vec<String>,
    pub(crate) command: Watched,
    /// Its driver's JointState, as of the previous cycle.
    pub(crate) state: Watched,
    /// Its driver's Metrics (the force on the abdominal wall), as of the
    /// previous cycle, when it has them.
    pub(crate) wall: Option<Watched>,
    /// The largest wall force reported so far, N.
    pub(crate) wall_force_max: f64,
    /// Upstream sources after the command (supervisor source 1, 2, …), as
    /// of the previous cycle.
    pub(crate) upstream: Vec<Watched>,
    pub(crate) out: usize,
    pub(crate) metrics: usize,
    /// SafetyCommand slots, each with what its senders may not do (`None`:
    /// anything; `Some(why)`: only e-stop and hold), and Event slots (for
    /// e-stops).
    pub(crate) orders: Vec<(Watched, Option<String>)>,
    /// Where acknowledgements of orders go (`supervisor/ack`).
    pub(crate) ack: usize,
    pub(crate) events: Vec<Watched>,
    pub(crate) transitions: Vec<Transition>,
    pub(crate) others: Vec<OtherShaft>,
    pub(crate) jaw: Option<Jaw>,
    /// Distance of this shaft to the nearest other one, m (last, smallest).
    pub(crate) shaft_distance: Option<f64>,
    pub(crate) shaft_distance_min: f64,
    /// The metrics message, refilled every cycle.
    pub(crate) metrics_msg: Metrics,
    /// A buffer for what this node publishes.
    pub(crate) encoded: Vec<u8>,
}

impl SupervisorNode {
    /// One step, before its drivers step: returns the transitions.
    pub(crate) fn step(&mut self, bus: &mut Bus, now: u64) -> Vec<Transition> {
        for i in 0..self.orders.len() {
            let order =
                fresh(bus, &mut self.orders[i].0).and_then(|b| SafetyCommand::decode(b).ok());
            if let Some(c) = order {
                self.order(bus, now, &c, i);
            }
        }
        for i in 0..self.events.len() {
            if let Some(b) = fresh(bus, &mut self.events[i])
                && let Ok(e) = Event::decode(b)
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
            self.watch_shafts(bus);
        }
        self.watch_wall(bus, now);
        let state = fresh(bus, &mut self.state).and_then(|b| JointState::decode(b).ok());
        let command = fresh(bus, &mut self.command).and_then(|b| JointCommand::decode(b).ok());
        if let Some(out) = self.sup.cycle(now, state.as_ref(), command.as_ref()) {
            out.encode_into(&mut self.encoded);
            bus.publish(self.out, &self.encoded);
        }
        self.step_jaw(bus, now);
        self.fill_metrics(now);
        self.metrics_msg.encode_into(&mut self.encoded);
        bus.publish(self.metrics, &self.encoded);
        let t = self.sup.take_transitions();
        self.transitions.extend(t.iter().cloned());
        t
    }

    /// Obeys (or refuses) order `c` from order slot `i`, and acknowledges it
    /// on `supervisor/ack`: an Event from the order's source, kind `info`
    /// when done, `fault` when refused, text `<robot>: <action> done|refused: …`.
    fn order(&mut self, bus: &mut Bus, now: u64, c: &SafetyCommand, i: usize) {
        let stop_only = matches!(c.action, SafetyAction::EStop | SafetyAction::Hold);
        let outcome = match &self.orders[i].1 {
            Some(why) if !stop_only => {
                if !(c.robot.is_empty() || c.robot == self.sup.robot()) {
                    return;
                }
                self.sup.refuse_order(now, c, why);
                Err(why.clone())
            }
            _ => match self.sup.command(now, c) {
                Some(o) => o,
                None => return,
            },
        };
        let (kind, text) = match outcome {
            Ok(done) => (
                EventKind::Info,
                format!("{}: {} done: {done}", self.sup.robot(), c.action.name()),
            ),
            Err(why) => (
                EventKind::Fault,
                format!("{}: {} refused: {why}", self.sup.robot(), c.action.name()),
            ),
        };
        let ack = Event {
            time_ns: now,
            kind,
            source: c.source.clone(),
            text,
        };
        bus.publish(self.ack, &ack.encode());
    }

    /// The force limit: a driver reporting `trocar_force_n` above the
    /// robot's `max_trocar_force_n` holds it (the robot stands where it
    /// is; the wall relaxes as far as the shaft lets it).
    fn watch_wall(&mut self, bus: &Bus, now: u64) {
        let Some(slot) = self.wall.as_mut() else {
            return;
        };
        let Some(force) = fresh(bus, slot)
            .and_then(|b| Metrics::decode(b).ok())
            .and_then(|m| {
                m.values
                    .iter()
                    .find(|(k, _)| k == "trocar_force_n")
                    .map(|(_, v)| *v)
            })
        else {
            return;
        };
        self.wall_force_max = self.wall_force_max.max(force);
        if let Some(limit) = self.sup.params().max_trocar_force_n
            && (force > limit || force.is_nan())
            && self.sup.state() == State::Engaged
        {
            self.sup.external_hold(
                now,
                format!(
                    "the force on the abdominal wall is {force:.3} N, above the {limit} N limit (max_trocar_force_n)"
                ),
            );
        }
    }

    /// Each other shaft where it is and where it will be after this cycle
    /// if it keeps its last motion: both robots move in the same cycle.
    fn watch_shafts(&mut self, bus: &Bus) {
        let mut obstacles = Vec::new();
        let mut nearest = f64::INFINITY;
        for o in &mut self.others {
            let (bytes, seq) = bus.latest(o.state);
            let Some(now) = (seq > 0)
                .then(|| JointState::decode(bytes).ok())
                .flatten()
                .and_then(|st| crate::safety::shaft_of(&o.chain, &st.position, o.length))
            else {
                continue;
            };
            let prev = o.prev.filter(|(s, _)| *s < seq).map(|(_, p)| p);
            if let Some(p) = prev {
                let ahead = |c: [f64; 3], q: [f64; 3]| -> [f64; 3] {
                    [2.0 * c[0] - q[0], 2.0 * c[1] - q[1], 2.0 * c[2] - q[2]]
                };
                obstacles.push((
                    o.robot.clone(),
                    Segment {
                        a: ahead(now.a, p.a),
                        b: ahead(now.b, p.b),
                    },
                ));
            }
            if o.prev.is_none_or(|(s, _)| s < seq) {
                o.prev = Some((seq, now));
            }
            if let Some(own) = self.sup.measured().and_then(|q| self.sup.shaft(q)) {
                nearest = nearest.min(segment_distance(&own, &now).0);
            }
            obstacles.push((o.robot.clone(), now));
        }
        if nearest.is_finite() {
            self.shaft_distance = Some(nearest);
            self.shaft_distance_min = self.shaft_distance_min.min(nearest);
        }
        self.sup.set_obstacles(obstacles);
    }

    /// The jaw follows the joints' state: commands are forwarded only in
    /// ENGAGED (opening clamped to [0, 1], speed to the limit); in HOLD and
    /// FAULT the jaw is told to stand (speed 0) where it was last measured.
    fn step_jaw(&mut self, bus: &mut Bus, now: u64) {
        let state = self.sup.state();
        let limit = self.sup.params().gripper_speed;
        let Some(jaw) = &mut self.jaw else { return };
        if let Some(w) = &mut jaw.state
            && let Some(s) = fresh(bus, w).and_then(|b| GripperState::decode(b).ok())
        {
            jaw.measured = Some(s.opening);
        }
        let command = fresh(bus, &mut jaw.command).and_then(|b| GripperCommand::decode(b).ok());
        let command = match command {
            Some(c) if (0.0..=1.0).contains(&c.opening) && c.speed >= 0.0 => Some(c),
            Some(_) => {
                jaw.dropped += 1;
                None
            }
            None => None,
        };
        let out = match state {
            State::Engaged => command.map(|c| {
                jaw.forwarded += 1;
                jaw.target = Some(c.opening);
                GripperCommand {
                    time_ns: c.time_ns,
                    opening: c.opening,
                    speed: c.speed.min(limit),
                }
            }),
            State::Hold | State::Fault if jaw.target.is_some() || jaw.measured.is_some() => {
                jaw.holds_sent += 1;
                Some(GripperCommand {
                    time_ns: now,
                    opening: jaw.measured.or(jaw.target).unwrap_or(0.0),
                    speed: 0.0,
                })
            }
            _ => None,
        };
        if let Some(o) = out {
            bus.publish(jaw.out, &o.encode());
        }
    }

    /// This cycle's metrics, refilled in place (no allocation once warm).
    #[allow(clippy::cast_precision_loss)]
    fn fill_metrics(&mut self, now: u64) {
        let c = self.sup.counts();
        let state = f64::from(self.sup.state().code());
        let tracking = self.sup.tracking_error().unwrap_or(0.0);
        let mut m = self.metrics_msg.refill(now);
        m.push("state", state);
        m.push("forwarded", c.forwarded as f64);
        m.push("scaled", c.scaled as f64);
        m.push("refused", c.refused as f64);
        m.push("dropped", c.dropped as f64);
        m.push("tracking_error_m", tracking);
        if let Some(d) = self.shaft_distance {
            m.push("shaft_distance_m", d);
            m.push("shaft_distance_min_m", self.shaft_distance_min);
        }
        if self.wall.is_some() {
            m.push("trocar_force_max_n", self.wall_force_max);
        }
        if let Some(j) = &self.jaw {
            if let Some(o) = j.measured {
                m.push("gripper_opening", o);
            }
            m.push("gripper_forwarded", j.forwarded as f64);
            m.push("gripper_dropped", j.dropped as f64);
        }
    }
}

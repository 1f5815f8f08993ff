//! The safety supervisor: one per robot, between the controller and the
//! driver (see `docs/safety.md`).
//!
//! It is plain code the host runs right before each driver step, not a
//! plugin a workspace could leave out. Per robot it keeps a state machine
//!
//! ```text
//! IDLE ──state──▶ READY ──engage──▶ ENGAGED ──stale / refused step / hold──▶ HOLD
//!                   ▲                  ▲                                       │
//!                   │                  └──────────────── engage ───────────────┘
//!                   └──── reset (refused while the cause persists) ──── FAULT ◀── tracking error,
//!                                                                              driver silent, e-stop
//! ```
//!
//! and forwards a controller's command only in ENGAGED and only after it
//! passed every check: finite values of the right length, velocity (and
//! acceleration) limits by scaling the whole step, joint position limits,
//! the RCM deviation bound and the singularity halt of the *commanded*
//! configuration — so a bad step is refused before it reaches the driver.
//! In HOLD and FAULT it sends a standing command; in IDLE and READY it sends
//! nothing. Every transition is a [`Transition`] with its reason.

use trocar_control::geometry::Segment;
use trocar_kinematics::{Matrix6xX, SerialChain};
use trocar_msg::{CommandMode, EventKind, JointCommand, JointState};

mod orders;
mod params;
mod step;

pub use params::{
    DEFAULT_DRIVER_TIMEOUT_MS, DEFAULT_GRIPPER_SPEED, DEFAULT_MAX_TROCAR_FORCE_N,
    DEFAULT_RCM_BOUND_M, DEFAULT_SHAFT_LENGTH_M, DEFAULT_SHAFT_MARGIN_M,
    DEFAULT_SINGULARITY_SIGMA_MIN, DEFAULT_STALE_COMMAND_MS, DEFAULT_TRACKING_BOUND_M, EngageMode,
    RcmSetting, SafetyParams, resolve,
};

/// The supervisor's state of one robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum State {
    /// No joint state from the driver yet.
    Idle,
    /// The driver reports; nothing is forwarded until engaged.
    Ready,
    /// Checked commands are forwarded.
    Engaged,
    /// Standing still; an explicit engage resumes.
    Hold,
    /// Latched; only an explicit reset leaves it.
    Fault,
}

impl State {
    /// The state's name, upper case as in the docs.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "IDLE",
            Self::Ready => "READY",
            Self::Engaged => "ENGAGED",
            Self::Hold => "HOLD",
            Self::Fault => "FAULT",
        }
    }

    /// A number for plots and metrics (0 IDLE … 4 FAULT).
    #[must_use]
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// One state change, with its reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Run time, ns.
    pub time_ns: u64,
    /// The robot.
    pub robot: String,
    /// Before.
    pub from: State,
    /// After (equal to `from` for a refused request, reported as info).
    pub to: State,
    /// The event kind it is published as.
    pub kind: EventKind,
    /// Why.
    pub reason: String,
}

/// What latched a fault, so that a reset can tell whether it persists.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cause {
    Tracking,
    DriverSilent,
    EStop,
    Operator,
}

/// Counters of one robot's supervisor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounts {
    /// Commands forwarded to the driver.
    pub forwarded: u64,
    /// Commands scaled down to the velocity or acceleration limits.
    pub scaled: u64,
    /// Steps refused (limits, RCM, singularity), each putting the robot on hold.
    pub refused: u64,
    /// Messages dropped as malformed (wrong length, NaN, wrong mode).
    pub dropped: u64,
    /// Standing commands sent in HOLD or FAULT.
    pub holds_sent: u64,
}

/// The supervisor of one robot.
#[derive(Debug, Clone)]
pub struct Supervisor {
    robot: String,
    chain: SerialChain,
    params: SafetyParams,
    period_s: f64,
    stale_ns: u64,
    driver_ns: u64,
    state: State,
    cause: Option<Cause>,
    engaged_once: bool,
    start_ns: Option<u64>,
    measured: Option<Vec<f64>>,
    last_state_ns: Option<u64>,
    /// The position the robot is commanded to (integrated for velocity
    /// commands): the reference of the velocity limit and tracking check.
    target: Option<Vec<f64>>,
    /// The velocity of the last forwarded step.
    last_velocity: Vec<f64>,
    mode: CommandMode,
    /// σ_min at `target`, when known (saves one SVD per step).
    sigma_target: Option<f64>,
    /// σ_min at the step being checked.
    sigma_computed: Option<f64>,
    p_rcm: Option<[f64; 3]>,
    /// Upstream sources watched for staleness: name and last fresh time.
    sources: Vec<(String, Option<u64>)>,
    counts: SafetyCounts,
    transitions: Vec<Transition>,
    w: Matrix6xX,
    /// Other robots' shafts (name, segment), as last measured.
    obstacles: Vec<(String, Segment)>,
    /// The closest other shaft seen in a checked step: distance, m, and whose.
    closest: Option<(f64, String)>,
    /// Why the robot may not engage whatever the sources say (a faulted
    /// `safety = true` instance).
    blocked: Option<String>,
}

/// The shaft of an instrument held by `chain` at `q`: from `length` behind
/// the effector tip (along its −z) to the tip, room frame.
#[must_use]
pub fn shaft_of(chain: &SerialChain, q: &[f64], length: f64) -> Option<Segment> {
    let x = chain.fkm(q).ok()?;
    let tip = x.translation();
    let z = x.rotation().rotate([0.0, 0.0, 1.0]);
    Some(Segment {
        a: [
            tip[0] - length * z[0],
            tip[1] - length * z[1],
            tip[2] - length * z[2],
        ],
        b: tip,
    })
}

impl Supervisor {
    /// A supervisor for `robot` (model `chain`), at a control period of
    /// `period_s`, watching the upstream `sources` (names) for staleness.
    ///
    /// Periods shorter than two control cycles are raised to two cycles: a
    /// message published every cycle is then never stale, whatever the order
    /// the instances step in.
    #[must_use]
    pub fn new(
        robot: &str,
        chain: SerialChain,
        params: SafetyParams,
        period_s: f64,
        sources: Vec<String>,
    ) -> Self {
        let n = chain.dof();
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let ns = |s: f64| (s.max(2.0 * period_s) * 1e9).round() as u64;
        Self {
            robot: robot.to_string(),
            stale_ns: ns(params.stale_command_s),
            driver_ns: ns(params.driver_timeout_s),
            p_rcm: match params.rcm {
                RcmSetting::Point(p) | RcmSetting::Registered(p) => Some(p),
                RcmSetting::Off | RcmSetting::Start => None,
            },
            chain,
            params,
            period_s,
            state: State::Idle,
            cause: None,
            engaged_once: false,
            start_ns: None,
            measured: None,
            last_state_ns: None,
            target: None,
            last_velocity: vec![0.0; n],
            mode: CommandMode::Position,
            sigma_target: None,
            sigma_computed: None,
            sources: sources.into_iter().map(|s| (s, None)).collect(),
            counts: SafetyCounts::default(),
            transitions: Vec::new(),
            w: Matrix6xX::zeros(n),
            obstacles: Vec::new(),
            closest: None,
            blocked: None,
        }
    }

    /// This robot's instrument shaft at `q`: the effector tip and the point
    /// `shaft_length` behind it along the effector's −z (`None` without an
    /// RCM, i.e. without an instrument).
    #[must_use]
    pub fn shaft(&self, q: &[f64]) -> Option<Segment> {
        if self.params.rcm == RcmSetting::Off {
            return None;
        }
        shaft_of(&self.chain, q, self.params.shaft_length_m)
    }

    /// The last measured joint positions.
    #[must_use]
    pub fn measured(&self) -> Option<&[f64]> {
        self.measured.as_deref()
    }

    /// The other robots' shafts, as last measured (room frame).
    pub fn set_obstacles(&mut self, obstacles: Vec<(String, Segment)>) {
        self.obstacles = obstacles;
    }

    /// The smallest distance to another robot's shaft seen in a checked
    /// step, m, and whose (`None` before any check with obstacles).
    #[must_use]
    pub fn closest_shaft(&self) -> Option<(f64, &str)> {
        self.closest.as_ref().map(|(d, n)| (*d, n.as_str()))
    }

    /// The robot's name.
    #[must_use]
    pub fn robot(&self) -> &str {
        &self.robot
    }

    /// The current state.
    #[must_use]
    pub fn state(&self) -> State {
        self.state
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &SafetyParams {
        &self.params
    }

    /// The counters.
    #[must_use]
    pub fn counts(&self) -> SafetyCounts {
        self.counts
    }

    /// The effective stale-command period, s (at least two cycles).
    #[must_use]
    #[allow(clippy::cast_precision_loss)]
    pub fn stale_period_s(&self) -> f64 {
        self.stale_ns as f64 * 1e-9
    }

    /// Sets the RCM point of [`RcmSetting::Start`] from the workspace's
    /// initial joints (so that a restart anywhere keeps the same trocar).
    pub fn set_start(&mut self, initial_joints: &[f64]) {
        if self.params.rcm == RcmSetting::Start
            && let Ok(x) = self.chain.fkm(initial_joints)
        {
            self.p_rcm = Some(x.translation());
        }
    }

    /// The RCM point in use, once known.
    #[must_use]
    pub fn rcm_point(&self) -> Option<[f64; 3]> {
        self.p_rcm
    }

    /// The transitions since the last call.
    pub fn take_transitions(&mut self) -> Vec<Transition> {
        std::mem::take(&mut self.transitions)
    }

    fn go(&mut self, now: u64, to: State, kind: EventKind, reason: String) {
        let from = self.state;
        self.state = to;
        self.transitions.push(Transition {
            time_ns: now,
            robot: self.robot.clone(),
            from,
            to,
            kind,
            reason,
        });
    }

    fn refuse_request(&mut self, now: u64, reason: String) {
        let s = self.state;
        self.go(now, s, EventKind::Info, reason);
    }

    fn hold(&mut self, now: u64, reason: String) {
        if matches!(self.state, State::Engaged | State::Ready) {
            self.go(now, State::Hold, EventKind::Hold, reason);
        }
    }

    fn fault(&mut self, now: u64, cause: Cause, kind: EventKind, reason: String) {
        if self.state == State::Fault {
            return;
        }
        self.cause = Some(cause);
        // Stand still. After a tracking error that means where the robot is
        // measured (not back toward a command it could not follow);
        // otherwise where it was last sent, which it has reached or is
        // about to reach within one step.
        if cause == Cause::Tracking
            && let Some(m) = &self.measured
        {
            self.target = Some(m.clone());
            self.sigma_target = None;
        }
        self.last_velocity.iter_mut().for_each(|v| *v = 0.0);
        self.go(now, State::Fault, kind, reason);
    }

    /// Time since the freshest message of the sources whose name starts
    /// with `prefix`, s (none seen yet: `None`).
    #[must_use]
    #[allow(clippy::cast_precision_loss)]
    pub fn source_age_s(&self, prefix: &str, now: u64) -> Option<f64> {
        self.sources
            .iter()
            .filter(|(n, _)| n.starts_with(prefix))
            .filter_map(|(_, t)| *t)
            .max()
            .map(|t| now.saturating_sub(t) as f64 * 1e-9)
    }

    /// A source named `name` published a fresh message at `now`.
    pub fn saw(&mut self, source: usize, now: u64) {
        if let Some(s) = self.sources.get_mut(source) {
            s.1 = Some(now);
        }
    }

    /// The effector tip distance between two configurations, m.
    fn tip_distance(&self, a: &[f64], b: &[f64]) -> Option<f64> {
        let pa = self.chain.fkm(a).ok()?.translation();
        let pb = self.chain.fkm(b).ok()?.translation();
        Some(((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2)).sqrt())
    }

    /// The current tracking error (measured vs commanded effector), m.
    #[must_use]
    pub fn tracking_error(&self) -> Option<f64> {
        self.tip_distance(self.measured.as_deref()?, self.target.as_deref()?)
    }

    /// Emergency stop from `who`.
    pub fn estop(&mut self, now: u64, who: &str) {
        self.fault(
            now,
            Cause::EStop,
            EventKind::EStop,
            format!("e-stop from {who}"),
        );
    }

    /// Operator or system fault (e.g. a lost node) with a reason.
    pub fn external_fault(&mut self, now: u64, reason: String) {
        self.fault(now, Cause::Operator, EventKind::Fault, reason);
    }

    /// An outside hold (e.g. a lost node) with a reason.
    pub fn external_hold(&mut self, now: u64, reason: String) {
        self.hold(now, reason);
    }

    /// Holds the robot and refuses every engage from now on, for `reason`
    /// (a `safety = true` instance that faulted: nothing watches the robot
    /// any more).
    pub fn block(&mut self, now: u64, reason: String) {
        self.hold(now, reason.clone());
        self.blocked = Some(reason);
    }

    fn engage(&mut self, now: u64, reason: String) {
        // Start from where the robot is: no jump toward an old target.
        if let Some(m) = &self.measured {
            self.target = Some(m.clone());
            self.sigma_target = None;
        }
        self.last_velocity.iter_mut().for_each(|v| *v = 0.0);
        self.engaged_once = true;
        self.go(now, State::Engaged, EventKind::Info, reason);
    }

    fn fault_persists(&self, now: u64) -> Option<String> {
        match self.cause? {
            Cause::Tracking => match self.tracking_error() {
                Some(e) if e > self.params.tracking_bound_m => Some(format!(
                    "tracking error {:.1} mm still above the {:.1} mm bound",
                    e * 1e3,
                    self.params.tracking_bound_m * 1e3
                )),
                _ => None,
            },
            Cause::DriverSilent => self.driver_silent(now),
            Cause::EStop | Cause::Operator => None,
        }
    }

    #[allow(clippy::cast_precision_loss)]
    fn driver_silent(&self, now: u64) -> Option<String> {
        let since = self.last_state_ns.or(self.start_ns)?;
        let age = now.saturating_sub(since);
        (age > self.driver_ns).then(|| {
            format!(
                "no joint state from the driver for {:.0} ms (timeout {:.0} ms)",
                age as f64 * 1e-6,
                self.driver_ns as f64 * 1e-6
            )
        })
    }

    #[allow(clippy::cast_precision_loss)]
    fn stale_reason(&self, now: u64) -> Option<String> {
        if let Some(b) = &self.blocked {
            return Some(b.clone());
        }
        let start = self.start_ns.unwrap_or(now);
        for (name, t) in &self.sources {
            let age = now.saturating_sub(t.unwrap_or(start));
            if t.is_none() && now > start + self.stale_ns || age > self.stale_ns {
                return Some(format!(
                    "no fresh {name} for {:.0} ms (stale after {:.0} ms)",
                    age as f64 * 1e-6,
                    self.stale_ns as f64 * 1e-6
                ));
            }
        }
        None
    }

    fn valid_state(&self, s: &JointState) -> bool {
        s.position.len() == self.chain.dof()
            && s.velocity.len() == self.chain.dof()
            && s.position.iter().chain(&s.velocity).all(|v| v.is_finite())
    }

    /// One cycle, right before the driver steps: takes the fresh joint
    /// state and the fresh command (if any), and returns the command to send
    /// to the driver (none in IDLE and READY).
    pub fn cycle(
        &mut self,
        now: u64,
        state: Option<&JointState>,
        command: Option<&JointCommand>,
    ) -> Option<JointCommand> {
        let start = *self.start_ns.get_or_insert(now);
        if let Some(s) = state {
            if self.valid_state(s) {
                self.on_state(now, s);
            } else {
                self.counts.dropped += 1;
            }
        }
        if self.state != State::Idle
            && self.state != State::Fault
            && let Some(r) = self.driver_silent(now)
        {
            self.fault(now, Cause::DriverSilent, EventKind::Watchdog, r);
        } else if self.state == State::Idle && now > start + self.driver_ns {
            // Never heard of the driver.
            #[allow(clippy::cast_precision_loss)]
            let r = format!(
                "the driver has sent no joint state in {:.0} ms",
                (now - start) as f64 * 1e-6
            );
            self.fault(now, Cause::DriverSilent, EventKind::Watchdog, r);
        }
        let command = match command {
            Some(c) if self.valid_command(c) => Some(c),
            Some(_) => {
                self.counts.dropped += 1;
                None
            }
            None => None,
        };
        if command.is_some() {
            // The controller's own output is source 0 by convention.
            self.saw(0, now);
        }
        // The first command engages once every source has been heard from:
        // in a distributed room a node may start its loop after the robot's
        // (it loads its plugins later), and engaging before its first
        // message would only hold the arm when it goes stale.
        if self.state == State::Ready
            && self.params.engage == EngageMode::Auto
            && !self.engaged_once
            && command.is_some()
            && self.sources.iter().all(|(_, t)| t.is_some())
            && self.stale_reason(now).is_none()
        {
            self.engage(
                now,
                "engaged by the first command (engage = \"auto\")".into(),
            );
        }
        if self.state == State::Engaged
            && let Some(r) = self.stale_reason(now)
        {
            self.go(now, State::Hold, EventKind::Watchdog, r);
        }
        match self.state {
            State::Idle | State::Ready => None,
            State::Hold | State::Fault => Some(self.standing(now)),
            State::Engaged => match command {
                Some(c) => match self.check(c) {
                    Ok(out) => {
                        self.counts.forwarded += 1;
                        Some(out)
                    }
                    Err(reason) => {
                        self.counts.refused += 1;
                        self.go(now, State::Hold, EventKind::Hold, reason);
                        Some(self.standing(now))
                    }
                },
                // Engaged and not stale, but nothing new this cycle: the
                // driver keeps its last target (position) or stands
                // (velocity commands act for one cycle).
                None => None,
            },
        }
    }

    fn on_state(&mut self, now: u64, s: &JointState) {
        self.last_state_ns = Some(now);
        if self.p_rcm.is_none()
            && self.params.rcm == RcmSetting::Start
            && let Ok(x) = self.chain.fkm(&s.position)
        {
            self.p_rcm = Some(x.translation());
        }
        self.measured = Some(s.position.clone());
        if self.target.is_none() {
            self.target = Some(s.position.clone());
            self.sigma_target = None;
        }
        if self.state == State::Idle {
            self.go(
                now,
                State::Ready,
                EventKind::Info,
                "the driver reports joint states".into(),
            );
            return;
        }
        if matches!(self.state, State::Engaged | State::Hold)
            && let Some(e) = self.tracking_error()
            && e > self.params.tracking_bound_m
        {
            self.fault(
                now,
                Cause::Tracking,
                EventKind::Fault,
                format!(
                    "tracking error {:.1} mm above the {:.1} mm bound (measured vs commanded effector)",
                    e * 1e3,
                    self.params.tracking_bound_m * 1e3
                ),
            );
        }
    }

    fn valid_command(&self, c: &JointCommand) -> bool {
        c.values.len() == self.chain.dof() && c.values.iter().all(|v| v.is_finite())
    }
}

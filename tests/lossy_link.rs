//! Fault injection on the link between nodes: the main camera workspace as
//! two nodes in two threads (console + controller; robot), joined by a test
//! double of the network bus (the runtime's `Remote`) that drops messages —
//! all of them after a cut, or a random share. In each case the robot holds
//! and does not move while held. Each test prints its figure on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use trocar_integration_tests::plugins::{built_plugins_dir, temp_dir};
use trocar_integration_tests::repo_root;
use trocar_msg::{JointState, Message};
use trocar_runtime::distributed::{Incoming, Remote, plan};
use trocar_runtime::safety::State;
use trocar_runtime::{ClockMode, RunOptions, RunReport, Workspace, check, prepare_node};

type Inbox = Arc<Mutex<VecDeque<Incoming>>>;

/// Decides, per message from the console/controller side, whether the link
/// loses it: `(seconds since start, key) → lost`.
type Loss = Box<dyn FnMut(f64, &str) -> bool + Send>;

/// Holds each message from the console/controller side back for this
/// long, s, given the seconds since start (0: deliver at once).
type Delay = Box<dyn Fn(f64) -> f64 + Send>;

struct LossyLink {
    peer: Inbox,
    inbox: Inbox,
    loss: Option<Loss>,
    delay: Option<Delay>,
    /// Messages held back: when to deliver, and the message.
    held: VecDeque<(f64, Incoming)>,
    start: Instant,
    lost: Arc<Mutex<u64>>,
}

impl Remote for LossyLink {
    fn publish(&mut self, key: &str, bytes: &[u8], envelope: &[u8]) {
        let t = self.start.elapsed().as_secs_f64();
        if let Some(l) = &mut self.loss
            && l(t, key)
        {
            *self.lost.lock().unwrap() += 1;
            return;
        }
        let m = Incoming {
            key: key.to_string(),
            bytes: bytes.to_vec(),
            envelope: Some(envelope.to_vec()),
        };
        match &self.delay {
            Some(d) if d(t) > 0.0 => self.held.push_back((t + d(t), m)),
            _ => self.peer.lock().unwrap().push_back(m),
        }
    }
    fn poll(&mut self, out: &mut Vec<Incoming>) {
        // Release what is due: this side's held messages go to the peer.
        let t = self.start.elapsed().as_secs_f64();
        while self.held.front().is_some_and(|(due, _)| *due <= t) {
            if let Some((_, m)) = self.held.pop_front() {
                self.peer.lock().unwrap().push_back(m);
            }
        }
        out.extend(self.inbox.lock().unwrap().drain(..));
    }
    fn liveliness(&mut self, _: &mut Vec<(String, bool)>) {}
}

/// Runs the two nodes for `duration` s on the wall clock; `loss` applies to
/// what the console/controller side sends. The robot's report and the
/// number of messages lost.
fn run_split(tag: &str, duration: f64, loss: Loss) -> (RunReport, u64) {
    run_split_with(tag, duration, loss, None)
}

/// [`run_split`] with a delay on the console/controller side's messages.
fn run_split_with(tag: &str, duration: f64, loss: Loss, delay: Option<Delay>) -> (RunReport, u64) {
    let _ = built_plugins_dir();
    let dir = temp_dir(tag);
    let a: Inbox = Arc::default();
    let b: Inbox = Arc::default();
    let lost = Arc::new(Mutex::new(0));
    let start = Instant::now();
    let spawn = |nodes: Vec<String>, link: LossyLink, run: std::path::PathBuf| {
        std::thread::spawn(move || {
            let ws =
                Workspace::load(&repo_root().join("workspaces/lwa3-camera-3nodes.toml")).unwrap();
            let mut checked = check(ws).unwrap_or_else(|p| panic!("{p}"));
            checked.workspace.clock = ClockMode::Wall;
            let p = plan(&checked, &nodes).unwrap();
            let mut prepared = prepare_node(checked, &run, &p).unwrap();
            prepared.attach(Box::new(link));
            let mut o = RunOptions::new(run);
            o.duration_s = Some(duration);
            o.record = true;
            prepared.run(&o, |_| {})
        })
    };
    let robot = spawn(
        vec!["robot".into()],
        LossyLink {
            peer: b.clone(),
            inbox: a.clone(),
            loss: None,
            delay: None,
            held: VecDeque::new(),
            start,
            lost: lost.clone(),
        },
        dir.join("robot"),
    );
    let others = spawn(
        vec!["console".into(), "controller".into()],
        LossyLink {
            peer: a,
            inbox: b,
            loss: Some(loss),
            delay,
            held: VecDeque::new(),
            start,
            lost: lost.clone(),
        },
        dir.join("others"),
    );
    let r = robot.join().unwrap();
    others.join().unwrap();
    let n = *lost.lock().unwrap();
    (r, n)
}

fn states(r: &RunReport) -> Vec<(u64, Vec<f64>)> {
    r.recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("camera_arm_driver/joint_state"))
        .map(|(_, t, b)| (*t, JointState::decode(b).unwrap().position))
        .collect()
}

/// The largest joint motion while the robot was held (from each HOLD to
/// the next ENGAGED or the end).
fn motion_while_held(r: &RunReport) -> f64 {
    let s = states(r);
    let t = &r.safety[0].transitions;
    let mut worst: f64 = 0.0;
    for (i, h) in t
        .iter()
        .enumerate()
        .filter(|(_, t)| t.to == State::Hold && t.from != State::Hold)
    {
        let end = t[i + 1..]
            .iter()
            .find(|x| x.to == State::Engaged)
            .map_or(u64::MAX, |x| x.time_ns);
        let window: Vec<&Vec<f64>> = s
            .iter()
            .filter(|(ts, _)| *ts >= h.time_ns && *ts < end)
            .map(|(_, q)| q)
            .collect();
        if let Some(base) = window.first() {
            for q in &window {
                for (a, b) in q.iter().zip(base.iter()) {
                    worst = worst.max((a - b).abs());
                }
            }
        }
    }
    worst
}

/// The link is cut 1.5 s in: the robot holds within the stale period plus
/// one cycle of the last message it got, and stays still.
#[test]
fn a_cut_link_holds_the_robot() {
    let (r, lost) = run_split("lossy-cut", 3.0, Box::new(|t, _| t > 1.5));
    let hold = r.safety[0]
        .transitions
        .iter()
        .find(|t| t.to == State::Hold)
        .unwrap_or_else(|| panic!("{:#?}", r.safety));
    let ms: f64 = hold
        .reason
        .split(" for ")
        .nth(1)
        .and_then(|s| s.split(" ms").next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{}", hold.reason));
    let still = motion_while_held(&r);
    println!(
        "link_cut_to_hold_ms={ms:.0} bound_ms=70 lost_messages={lost} motion_while_held_rad={still:e} reason=\"{}\"",
        hold.reason
    );
    assert!(ms <= 70.0, "{}", hold.reason);
    assert_eq!(still, 0.0);
    assert!(lost > 100);
}

/// 30 % of the messages lost at random: whenever the gaps grow past the
/// stale period the robot holds (and stays held: re-engaging needs an
/// order), and it never moves while held.
#[test]
fn random_loss_never_moves_a_held_robot() {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let (r, lost) = run_split(
        "lossy-random",
        4.0,
        Box::new(move |_, _| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % 10 < 3
        }),
    );
    let s = &r.safety[0];
    let holds = s.transitions.iter().filter(|t| t.to == State::Hold).count();
    let still = motion_while_held(&r);
    let first_hold = s
        .transitions
        .iter()
        .find(|t| t.to == State::Hold)
        .map_or(-1.0, |t| t.time_ns as f64 * 1e-9);
    println!(
        "random_loss share=0.3 lost_messages={lost} holds={holds} first_hold_s={first_hold:.2} forwarded={} motion_while_held_rad={still:e}",
        s.counts.forwarded
    );
    assert!(lost > 50);
    assert_eq!(still, 0.0);
    // Over 4 s at 50 Hz, losing 3 in a row (p = 0.027 per cycle) happens
    // with near certainty; either way nothing moves while held.
    assert!(holds >= 1, "{:#?}", s.transitions);
}

/// A delay spike: from 1.5 s on, every message from the console and the
/// controller arrives 150 ms late. The gap it opens is longer than the
/// stale period, so the robot holds; the late messages that follow do not
/// move it (re-engaging needs an order). A constant delay without a gap is
/// not detectable without a clock shared by the nodes (see docs/safety.md).
#[test]
fn a_delay_spike_holds_the_robot() {
    let (r, _) = run_split_with(
        "lossy-delay",
        3.0,
        Box::new(|_, _| false),
        Some(Box::new(|t| if t > 1.5 { 0.15 } else { 0.0 })),
    );
    let s = &r.safety[0];
    let hold = s
        .transitions
        .iter()
        .find(|t| t.to == State::Hold)
        .unwrap_or_else(|| panic!("{:#?}", s.transitions));
    let still = motion_while_held(&r);
    let resumed = s
        .transitions
        .iter()
        .any(|t| t.time_ns > hold.time_ns && t.to == State::Engaged);
    println!(
        "delay_spike delay_ms=150 hold_at_s={:.3} motion_while_held_rad={still:e} resumed_by_itself={resumed} reason=\"{}\"",
        hold.time_ns as f64 * 1e-9,
        hold.reason
    );
    assert!(hold.time_ns as f64 * 1e-9 > 1.5);
    assert_eq!(still, 0.0);
    assert!(!resumed);
}

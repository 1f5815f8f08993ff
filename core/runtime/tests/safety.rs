//! The safety supervisor on its own, driven cycle by cycle: properties
//! over thousands of random command sequences, the watchdogs' timing, the
//! latched faults. Each test prints its figure on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::path::PathBuf;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController, rcm_error};
use trocar_kinematics::SerialChain;
use trocar_msg::{CommandMode, JointCommand, JointState, SafetyAction, SafetyCommand};
use trocar_runtime::safety::{EngageMode, SafetyParams, State, Supervisor, Transition, resolve};
use trocar_runtime::workspace::SafetySpec;

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

fn chain() -> SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    trocar_kinematics::load_robot(&p, None, None).unwrap()
}

fn params(chain: &SerialChain) -> SafetyParams {
    resolve(&SafetySpec::default(), chain).unwrap()
}

fn state(t: u64, q: &[f64]) -> JointState {
    JointState {
        time_ns: t,
        position: q.to_vec(),
        velocity: vec![0.0; q.len()],
    }
}

fn order(action: SafetyAction) -> SafetyCommand {
    SafetyCommand {
        time_ns: 0,
        action,
        robot: String::new(),
        source: "test".into(),
    }
}

/// A perfect driver: position targets reached in one cycle, velocities
/// integrated for one cycle.
fn drive(q: &mut [f64], cmd: &JointCommand, dt: f64) {
    for (qi, v) in q.iter_mut().zip(&cmd.values) {
        match cmd.mode {
            CommandMode::Position => *qi = *v,
            CommandMode::Velocity => *qi += v * dt,
        }
    }
}

/// One value of a hostile command: huge, NaN, infinite, tiny, or ordinary.
fn hostile() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -0.05f64..0.05,
        1 => -5.0f64..5.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(1e300), Just(-1e300), Just(1e9)],
        1 => Just(5e-324),
    ]
}

#[derive(Debug, Clone)]
enum Step {
    /// An RCM controller step toward camera command `u`, plus noise.
    Controller([f64; 4], Vec<f64>),
    /// A raw position command offset from the current target.
    Offset(Vec<f64>),
    /// A raw velocity command.
    Velocity(Vec<f64>),
    /// Oscillation of amplitude `a` on joint `j`.
    Oscillate(usize, f64),
    /// Nothing this cycle.
    Silence,
    /// An order.
    Order(u8),
}

fn step() -> impl Strategy<Value = Step> {
    let u = prop::array::uniform4(-0.3f64..0.3);
    let noise = prop::collection::vec(prop_oneof![9 => Just(0.0), 1 => hostile()], 7);
    prop_oneof![
        6 => (u, noise).prop_map(|(u, n)| Step::Controller(u, n)),
        2 => prop::collection::vec(hostile(), 7).prop_map(Step::Offset),
        2 => prop::collection::vec(hostile(), 7).prop_map(Step::Velocity),
        1 => (0usize..7, prop_oneof![Just(0.01), Just(1.0), Just(100.0)]).prop_map(|(j, a)| Step::Oscillate(j, a)),
        1 => Just(Step::Silence),
        1 => (0u8..3).prop_map(Step::Order),
    ]
}

/// Random command sequences — controller steps with noise, huge, NaN,
/// infinite and oscillating commands, silences, engage/hold/reset orders —
/// never send a joint position beyond its limit, a step faster than the
/// velocity limit, or a step whose RCM error exceeds the bound.
#[test]
fn random_commands_never_violate_limits_speed_or_rcm() {
    let chain = chain();
    let p = params(&chain);
    let dt = 0.001;
    let mut runner = TestRunner::new(Config {
        cases: 2000,
        failure_persistence: None,
        ..Config::default()
    });
    // cycles, sent, forwarded, refused, dropped, scaled
    let totals = std::cell::RefCell::new([0u64; 6]);
    // limit excess, speed / limit, rcm error
    let worst = std::cell::RefCell::new([0.0f64; 3]);
    let violations = std::cell::RefCell::new([0u64; 3]);
    runner
        .run(&prop::collection::vec(step(), 1..120), |steps| {
            let mut totals = totals.borrow_mut();
            let mut worst = worst.borrow_mut();
            let mut violations = violations.borrow_mut();
            let mut sup = Supervisor::new("arm", chain.clone(), p.clone(), dt, vec!["ctrl".into()]);
            let mut ctrl = RcmController::new(
                chain.clone(),
                &Q0,
                RcmConfig {
                    gain: 0.3 / dt,
                    period: dt,
                    ..RcmConfig::default()
                },
            )
            .unwrap();
            let p_rcm = chain.fkm(&Q0).unwrap().translation();
            let mut q = Q0.to_vec();
            let mut sent_prev = q.clone();
            let mut next = vec![0.0; 7];
            for (k, s) in steps.iter().enumerate() {
                let now = (k as u64) * 1_000_000;
                let cmd = match s {
                    Step::Controller(u, noise) => {
                        let u = CameraCommand {
                            u_alpha: u[0],
                            u_beta: u[1],
                            u_gamma: u[2],
                            u_z: u[3] * 0.1,
                        };
                        if ctrl.step(&q, &u, &mut next).is_err() {
                            None
                        } else {
                            Some(JointCommand {
                                time_ns: now,
                                mode: CommandMode::Position,
                                values: next.iter().zip(noise).map(|(a, b)| a + b).collect(),
                            })
                        }
                    }
                    Step::Offset(d) => Some(JointCommand {
                        time_ns: now,
                        mode: CommandMode::Position,
                        values: q.iter().zip(d).map(|(a, b)| a + b).collect(),
                    }),
                    Step::Velocity(v) => Some(JointCommand {
                        time_ns: now,
                        mode: CommandMode::Velocity,
                        values: v.clone(),
                    }),
                    Step::Oscillate(j, a) => {
                        let mut v = q.clone();
                        v[*j] += if k % 2 == 0 { *a } else { -*a };
                        Some(JointCommand {
                            time_ns: now,
                            mode: CommandMode::Position,
                            values: v,
                        })
                    }
                    Step::Silence => None,
                    Step::Order(o) => {
                        let a = [
                            SafetyAction::Engage,
                            SafetyAction::Hold,
                            SafetyAction::Reset,
                        ][*o as usize];
                        sup.command(now, &order(a));
                        None
                    }
                };
                let out = sup.cycle(now, Some(&state(now, &q)), cmd.as_ref());
                totals[0] += 1;
                if let Some(out) = out {
                    totals[1] += 1;
                    drive(&mut q, &out, dt);
                    for (i, qi) in q.iter().enumerate() {
                        let excess = (p.lower[i] - qi).max(qi - p.upper[i]).max(0.0);
                        worst[0] = worst[0].max(excess);
                        if excess > 0.0 {
                            violations[0] += 1;
                        }
                        let speed = (qi - sent_prev[i]).abs() / dt / p.velocity[i];
                        worst[1] = worst[1].max(speed);
                        if speed > 1.0 + 1e-9 {
                            violations[1] += 1;
                        }
                    }
                    let e = rcm_error(&chain.fkm(&q).unwrap(), p_rcm);
                    worst[2] = worst[2].max(e);
                    if e > p.rcm_bound_m * (1.0 + 1e-9) {
                        violations[2] += 1;
                    }
                    sent_prev.clone_from(&q);
                }
            }
            let c = sup.counts();
            totals[2] += c.forwarded;
            totals[3] += c.refused;
            totals[4] += c.dropped;
            totals[5] += c.scaled;
            Ok(())
        })
        .unwrap();
    let (totals, worst, violations) = (
        totals.into_inner(),
        worst.into_inner(),
        violations.into_inner(),
    );
    println!(
        "supervisor_properties cases=2000 cycles={} sent={} forwarded={} refused={} dropped={} scaled={} limit_violations={} velocity_violations={} rcm_violations={} max_speed_ratio={:.6} max_rcm_sent_mm={:.4}",
        totals[0],
        totals[1],
        totals[2],
        totals[3],
        totals[4],
        totals[5],
        violations[0],
        violations[1],
        violations[2],
        worst[1],
        worst[2] * 1e3
    );
    assert_eq!(violations, [0, 0, 0], "limit, velocity, RCM violations");
    // The property is exercised, not vacuous: many steps were forwarded,
    // many refused, many dropped and many scaled.
    assert!(
        totals[2] > 10_000 && totals[3] > 50 && totals[4] > 500 && totals[5] > 500,
        "{totals:?}"
    );
}

/// A fresh command every cycle until a random moment, then none: HOLD
/// comes within the stale period plus one cycle, and afterwards the
/// commanded joints never move.
#[test]
fn stale_commands_hold_within_the_period_plus_one_cycle() {
    let chain = chain();
    let mut p = params(&chain);
    p.rcm = trocar_runtime::safety::RcmSetting::Off;
    let dt = 0.001;
    let mut delays = Vec::new();
    let mut moved_after = 0.0f64;
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    for _ in 0..300 {
        let stop_at: u64 = 20 + xorshift(&mut rng) % 500;
        let mut sup = Supervisor::new("arm", chain.clone(), p.clone(), dt, vec!["ctrl".into()]);
        let mut q = Q0.to_vec();
        let mut last_fresh = 0;
        let mut hold_at = None;
        let mut held = None::<Vec<f64>>;
        for k in 0..(stop_at + 200) {
            let now = k * 1_000_000;
            let cmd = (k < stop_at).then(|| {
                last_fresh = now;
                let mut v = q.clone();
                v[0] += 1e-4;
                JointCommand {
                    time_ns: now,
                    mode: CommandMode::Position,
                    values: v,
                }
            });
            if let Some(out) = sup.cycle(now, Some(&state(now, &q)), cmd.as_ref()) {
                drive(&mut q, &out, dt);
            }
            if hold_at.is_none() && sup.state() == State::Hold {
                hold_at = Some(now);
                held = Some(q.clone());
            }
            if let Some(h) = &held {
                for (a, b) in q.iter().zip(h) {
                    moved_after = moved_after.max((a - b).abs());
                }
            }
        }
        let hold_at = hold_at.expect("stale commands must put the robot on hold");
        delays.push((hold_at - last_fresh) as f64 * 1e-6);
    }
    delays.sort_by(f64::total_cmp);
    let max = delays[delays.len() - 1];
    let p99 = delays[(delays.len() * 99) / 100 - 1];
    println!(
        "stale_to_hold_ms max={max:.3} p99={p99:.3} period_ms=50 cycle_ms=1 motion_after_hold_rad={moved_after:e}"
    );
    assert!(max <= 50.0 + 1.0 + 1e-9, "stale → hold took {max} ms");
    assert!(
        delays[0] > 50.0 - 1e-9,
        "held before the period: {}",
        delays[0]
    );
    assert_eq!(moved_after, 0.0);
}

fn xorshift(s: &mut u64) -> u64 {
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    *s
}

fn reasons(t: &[Transition]) -> Vec<(State, State)> {
    t.iter().map(|t| (t.from, t.to)).collect()
}

/// A tracking error latches FAULT; engage cannot leave it; reset is
/// refused while the robot is still off its command and accepted once it
/// is back; then engage resumes.
#[test]
fn tracking_fault_latches_until_a_reset_the_cause_allows() {
    let chain = chain();
    let p = params(&chain);
    let dt = 0.001;
    let mut sup = Supervisor::new("arm", chain.clone(), p.clone(), dt, vec!["ctrl".into()]);
    let q = Q0.to_vec();
    let cmd = |t| JointCommand {
        time_ns: t,
        mode: CommandMode::Position,
        values: Q0.to_vec(),
    };
    sup.cycle(0, Some(&state(0, &q)), Some(&cmd(0)));
    sup.cycle(
        1_000_000,
        Some(&state(1_000_000, &q)),
        Some(&cmd(1_000_000)),
    );
    assert_eq!(sup.state(), State::Engaged);
    // The arm is pushed: joint 2 is 0.1 rad off (≈ 10 cm at the tip).
    let mut pushed = q.clone();
    pushed[1] += 0.1;
    let mut now = 2_000_000;
    sup.cycle(now, Some(&state(now, &pushed)), Some(&cmd(now)));
    assert_eq!(sup.state(), State::Fault);
    let tip = |q: &[f64]| chain.fkm(q).unwrap().translation();
    let (a, b) = (tip(&pushed), tip(&q));
    let fault_error =
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!(fault_error > p.tracking_bound_m);
    assert_eq!(
        sup.tracking_error(),
        Some(0.0),
        "holding where the arm was measured"
    );
    // The arm keeps drifting (a broken driver): engage and reset refused.
    let mut drifting = pushed.clone();
    for action in [SafetyAction::Engage, SafetyAction::Reset] {
        now += 1_000_000;
        drifting[1] += 0.05;
        sup.cycle(now, Some(&state(now, &drifting)), Some(&cmd(now)));
        sup.command(now, &order(action));
        assert_eq!(sup.state(), State::Fault, "{action:?} must not leave FAULT");
    }
    let refused = sup.take_transitions();
    assert!(
        refused
            .iter()
            .filter(|t| t.reason.contains("refused"))
            .count()
            == 2,
        "{refused:#?}"
    );
    // Standing commands only: the target is where the arm was at the fault.
    now += 1_000_000;
    let out = sup
        .cycle(now, Some(&state(now, &pushed)), Some(&cmd(now)))
        .unwrap();
    assert_eq!(out.values, pushed);
    // The arm is back where it was held: reset accepted → READY; engage.
    sup.command(now, &order(SafetyAction::Reset));
    assert_eq!(sup.state(), State::Ready);
    now += 1_000_000;
    sup.cycle(now, Some(&state(now, &pushed)), Some(&cmd(now)));
    assert_eq!(
        sup.state(),
        State::Ready,
        "after a reset only an explicit engage engages"
    );
    sup.command(now, &order(SafetyAction::Engage));
    assert_eq!(sup.state(), State::Engaged);
    let t = sup.take_transitions();
    assert_eq!(
        reasons(&t),
        vec![(State::Fault, State::Ready), (State::Ready, State::Engaged)]
    );
    println!(
        "tracking_fault latched_at_mm={:.1} bound_mm={:.1} engage_refused=1 reset_refused_while_drifting=1 reset_after_recovery=accepted",
        fault_error * 1e3,
        p.tracking_bound_m * 1e3
    );
}

#[path = "safety/orders.rs"]
mod orders;

/// σ_min of the twist Jacobian at `q`.
fn sigma_min(chain: &SerialChain, q: &[f64]) -> f64 {
    let mut w = trocar_kinematics::Matrix6xX::zeros(q.len());
    chain.twist_jacobian_into(q, &mut w).unwrap();
    let m = nalgebra::DMatrix::from_column_slice(6, q.len(), w.as_slice());
    m.singular_values()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
}

/// The singularity halt (thesis §3.2.2): the elbow straightening toward
/// its singularity (joint 4 → 0) is stopped at the last step whose end
/// keeps σ_min above the threshold; below it, a step that raises σ_min
/// passes and one that lowers it is refused.
#[test]
fn steps_into_a_singularity_are_refused_and_steps_out_pass() {
    let chain = chain();
    let mut p = params(&chain);
    p.rcm = trocar_runtime::safety::RcmSetting::Off;
    let at = |q4: f64| {
        let mut q = Q0.to_vec();
        q[3] = q4;
        q
    };
    let threshold = sigma_min(&chain, &at(0.1025)); // between two steps
    assert!(sigma_min(&chain, &at(0.3)) > threshold && sigma_min(&chain, &at(0.0)) < 1e-9);
    p.singularity_sigma_min = threshold;
    let dt = 0.01;
    // Joint 4 from 0.3 rad down by 5 mrad a cycle (0.5 rad/s).
    let run = |from: f64, delta: f64, cycles: u64| {
        let mut sup = Supervisor::new("arm", chain.clone(), p.clone(), dt, vec!["ctrl".into()]);
        let mut q = at(from);
        let hold = q.clone();
        let cmd = |t, v: Vec<f64>| JointCommand {
            time_ns: t,
            mode: CommandMode::Position,
            values: v,
        };
        sup.cycle(0, Some(&state(0, &q)), Some(&cmd(0, hold.clone())));
        assert_eq!(sup.state(), State::Engaged);
        for k in 1..=cycles {
            let now = k * 10_000_000;
            let mut v = q.clone();
            v[3] += delta;
            if let Some(out) = sup.cycle(now, Some(&state(now, &q)), Some(&cmd(now, v))) {
                drive(&mut q, &out, dt);
            }
            if sup.state() != State::Engaged {
                break;
            }
        }
        (sup, q)
    };
    let (mut sup, q) = run(0.3, -0.005, 100);
    assert_eq!(sup.state(), State::Hold);
    let why = sup.take_transitions();
    assert!(
        why.iter()
            .any(|t| t.reason.contains("singular configuration ahead")),
        "{why:#?}"
    );
    let (s_end, s_next) = (sigma_min(&chain, &q), sigma_min(&chain, &at(q[3] - 0.005)));
    assert!(
        s_end >= threshold && s_next < threshold,
        "stopped at q4 = {:.4}: σ_min {s_end:.3e}, next {s_next:.3e}, threshold {threshold:.3e}",
        q[3]
    );
    // Below the threshold: out passes, in is refused.
    let (out, q_out) = run(0.05, 0.005, 10);
    assert_eq!(out.state(), State::Engaged);
    assert!((q_out[3] - 0.1).abs() < 1e-9, "{q_out:?}");
    let (into, q_in) = run(0.05, -0.005, 10);
    assert_eq!(into.state(), State::Hold);
    assert!((q_in[3] - 0.05).abs() < 1e-12, "{q_in:?}");
    println!(
        "singularity_halt threshold={threshold:.4e} stopped_at_q4={:.4} sigma_end={s_end:.4e} sigma_next={s_next:.4e}",
        q[3]
    );
}

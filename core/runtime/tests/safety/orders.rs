//! The supervisor's orders and limits: a silent driver, engage by command,
//! e-stop, robots without limits, acceleration and position limits.

use super::*;

/// No joint state within the driver timeout → FAULT (watchdog), and reset
/// is refused until the driver reports again.
#[test]
fn a_silent_driver_faults_and_blocks_reset() {
    let chain = chain();
    let p = params(&chain);
    let dt = 0.001;
    let mut sup = Supervisor::new("arm", chain, p, dt, vec!["ctrl".into()]);
    let q = Q0.to_vec();
    let cmd = |t| JointCommand {
        time_ns: t,
        mode: CommandMode::Position,
        values: Q0.to_vec(),
    };
    sup.cycle(0, Some(&state(0, &q)), Some(&cmd(0)));
    let mut fault_at = None;
    for k in 1..400u64 {
        let now = k * 1_000_000;
        sup.cycle(now, None, Some(&cmd(now)));
        if sup.state() == State::Fault && fault_at.is_none() {
            fault_at = Some(now);
        }
    }
    let fault_at = fault_at.unwrap();
    println!(
        "driver_silent_to_fault_ms={:.0} timeout_ms=100",
        fault_at as f64 * 1e-6
    );
    assert_eq!(fault_at, 101_000_000);
    sup.command(400_000_000, &order(SafetyAction::Reset));
    assert_eq!(sup.state(), State::Fault);
    sup.cycle(401_000_000, Some(&state(401_000_000, &q)), None);
    sup.command(401_000_000, &order(SafetyAction::Reset));
    assert_eq!(sup.state(), State::Ready);
}

/// With engage = "command", nothing moves until an explicit engage; an
/// engage while the input is stale is refused.
#[test]
fn engage_by_command_only() {
    let chain = chain();
    let mut p = params(&chain);
    p.engage = EngageMode::Command;
    let dt = 0.001;
    let mut sup = Supervisor::new("arm", chain, p, dt, vec!["ctrl".into()]);
    let q = Q0.to_vec();
    let mut v = q.clone();
    v[0] += 5e-4;
    let cmd = |t| JointCommand {
        time_ns: t,
        mode: CommandMode::Position,
        values: v.clone(),
    };
    assert!(sup.cycle(0, Some(&state(0, &q)), Some(&cmd(0))).is_none());
    assert!(
        sup.cycle(
            1_000_000,
            Some(&state(1_000_000, &q)),
            Some(&cmd(1_000_000))
        )
        .is_none()
    );
    assert_eq!(sup.state(), State::Ready);
    sup.command(1_000_000, &order(SafetyAction::Engage));
    assert_eq!(sup.state(), State::Engaged);
    let out = sup
        .cycle(
            2_000_000,
            Some(&state(2_000_000, &q)),
            Some(&cmd(2_000_000)),
        )
        .unwrap();
    assert!((out.values[0] - v[0]).abs() < 1e-15);
    // Hold, then let the command go stale, then try to engage: refused.
    sup.command(3_000_000, &order(SafetyAction::Hold));
    assert_eq!(sup.state(), State::Hold);
    sup.cycle(100_000_000, Some(&state(100_000_000, &q)), None);
    sup.command(100_000_000, &order(SafetyAction::Engage));
    assert_eq!(sup.state(), State::Hold);
}

/// E-stop puts the robot in FAULT at once and the very next command is a
/// standing one.
#[test]
fn estop_stops_at_once() {
    let chain = chain();
    let p = params(&chain);
    let mut sup = Supervisor::new("arm", chain, p, 0.001, vec!["ctrl".into()]);
    let q = Q0.to_vec();
    let mut v = q.clone();
    v[0] += 5e-4;
    let cmd = |t| JointCommand {
        time_ns: t,
        mode: CommandMode::Position,
        values: v.clone(),
    };
    sup.cycle(0, Some(&state(0, &q)), Some(&cmd(0)));
    let moved = sup
        .cycle(
            1_000_000,
            Some(&state(1_000_000, &q)),
            Some(&cmd(1_000_000)),
        )
        .unwrap();
    sup.command(1_500_000, &order(SafetyAction::EStop));
    assert_eq!(sup.state(), State::Fault);
    let out = sup
        .cycle(
            2_000_000,
            Some(&state(2_000_000, &moved.values)),
            Some(&cmd(2_000_000)),
        )
        .unwrap();
    assert_eq!(out.values, moved.values, "standing where it was");
    sup.command(3_000_000, &order(SafetyAction::Reset));
    assert_eq!(
        sup.state(),
        State::Ready,
        "an e-stop is reset by an explicit reset"
    );
}

/// A workspace robot without limits is refused, naming the joint.
#[test]
fn robots_without_limits_are_refused() {
    let chain = chain();
    let spec = SafetySpec {
        velocity: Some(vec![0.8, 0.8, f64::INFINITY, 0.8, 0.8, 0.8, 0.8]),
        ..SafetySpec::default()
    };
    let e = resolve(&spec, &chain).unwrap_err();
    assert!(
        e[0].contains("joint 3") && e[0].contains("velocity"),
        "{e:?}"
    );
    let spec = SafetySpec {
        lower: Some(vec![0.0; 3]),
        stale_command_ms: Some(-1.0),
        ..SafetySpec::default()
    };
    let e = resolve(&spec, &chain).unwrap_err();
    assert!(
        e.iter().any(|m| m.contains("3 values for a 7-joint robot")),
        "{e:?}"
    );
    assert!(
        e.iter().any(|m| m.contains("stale_command_ms = -1")),
        "{e:?}"
    );
}

/// With an acceleration limit, no forwarded step changes a joint's speed
/// by more than a·T, whatever the commands.
#[test]
fn acceleration_limits_hold() {
    let chain = chain();
    let mut p = params(&chain);
    p.rcm = trocar_runtime::safety::RcmSetting::Off;
    p.acceleration = Some(vec![2.0; 7]);
    let dt = 0.001;
    let worst = std::cell::Cell::new(0.0f64);
    let forwarded = std::cell::Cell::new(0u64);
    let mut runner = TestRunner::new(Config {
        cases: 300,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(
            &prop::collection::vec(prop::collection::vec(-0.002f64..0.002, 7), 1..80),
            |steps| {
                let mut sup =
                    Supervisor::new("arm", chain.clone(), p.clone(), dt, vec!["c".into()]);
                let mut q = Q0.to_vec();
                let mut prev_v = [0.0; 7];
                for (k, d) in steps.iter().enumerate() {
                    let now = k as u64 * 1_000_000;
                    let c = JointCommand {
                        time_ns: now,
                        mode: CommandMode::Position,
                        values: q.iter().zip(d).map(|(a, b)| a + b).collect(),
                    };
                    if let Some(out) = sup.cycle(now, Some(&state(now, &q)), Some(&c)) {
                        let before = q.clone();
                        drive(&mut q, &out, dt);
                        if sup.state() == State::Engaged {
                            forwarded.set(forwarded.get() + 1);
                            for i in 0..7 {
                                let v = (q[i] - before[i]) / dt;
                                worst.set(worst.get().max((v - prev_v[i]).abs() / (2.0 * dt)));
                                prev_v[i] = v;
                            }
                        } else {
                            prev_v.iter_mut().for_each(|v| *v = 0.0);
                        }
                    }
                }
                Ok(())
            },
        )
        .unwrap();
    let (worst, forwarded) = (worst.get(), forwarded.get());
    println!("acceleration_limit cases=300 forwarded={forwarded} max_dv_ratio={worst:.6}");
    assert!(worst <= 1.0 + 1e-9, "{worst}");
    assert!(forwarded > 1000);
}

/// Starting a few millimetres (or milliradians) from a joint limit, random
/// pushes toward and past it — position and velocity commands, huge ones
/// included — never take a joint beyond the limit: those steps are refused.
#[test]
fn joints_near_their_limits_never_cross_them() {
    let chain = chain();
    let mut p = params(&chain);
    p.rcm = trocar_runtime::safety::RcmSetting::Off;
    let dt = 0.001;
    let refused = std::cell::Cell::new(0u64);
    let worst = std::cell::Cell::new(0.0f64);
    let mut runner = TestRunner::new(Config {
        cases: 1000,
        failure_persistence: None,
        ..Config::default()
    });
    let strategy = (
        0usize..7,
        any::<bool>(),
        0.0f64..0.005,
        prop::collection::vec(
            (
                any::<bool>(),
                prop_oneof![
                    4 => prop::collection::vec(-0.01f64..0.01, 7),
                    1 => prop::collection::vec(hostile(), 7),
                ],
            ),
            1..60,
        ),
    );
    runner
        .run(&strategy, |(j, upper, margin, steps)| {
            let mut q = Q0.to_vec();
            q[j] = if upper {
                p.upper[j] - margin
            } else {
                p.lower[j] + margin
            };
            let mut sup = Supervisor::new("arm", chain.clone(), p.clone(), dt, vec!["c".into()]);
            for (k, (velocity, d)) in steps.iter().enumerate() {
                let now = k as u64 * 1_000_000;
                let c = if *velocity {
                    JointCommand {
                        time_ns: now,
                        mode: CommandMode::Velocity,
                        values: d.clone(),
                    }
                } else {
                    JointCommand {
                        time_ns: now,
                        mode: CommandMode::Position,
                        values: q
                            .iter()
                            .zip(d)
                            .map(|(a, b)| a + b.signum() * b.abs() * 10.0)
                            .collect(),
                    }
                };
                if let Some(out) = sup.cycle(now, Some(&state(now, &q)), Some(&c)) {
                    drive(&mut q, &out, dt);
                }
                for ((qi, lo), hi) in q.iter().zip(&p.lower).zip(&p.upper) {
                    worst.set(worst.get().max((lo - qi).max(qi - hi)));
                }
                if sup.state() == State::Hold {
                    sup.command(now, &order(SafetyAction::Engage));
                }
            }
            refused.set(refused.get() + sup.counts().refused);
            Ok(())
        })
        .unwrap();
    let (refused, worst) = (refused.get(), worst.get());
    println!(
        "near_limits cases=1000 refused_at_limit={refused} max_excess_rad={:.3e}",
        worst.max(0.0)
    );
    assert!(worst <= 0.0, "a joint went {worst} beyond its limit");
    assert!(
        refused > 100,
        "the limit was reached and defended: {refused}"
    );
}

/// `engage = "auto"` waits for every source: a controller commanding
/// before the surgeon's console has been heard from (a console node that
/// starts its loop late) engages nothing and moves nothing; the first
/// cycle after the console's first message engages. Without the wait the
/// arm would engage and hold 50 ms later, for good.
#[test]
fn auto_engage_waits_until_every_source_has_been_heard_from() {
    let chain = chain();
    let p = params(&chain);
    let dt = 0.01;
    let mut sup = Supervisor::new("arm", chain, p, dt, vec!["ctrl".into(), "console".into()]);
    let q = Q0.to_vec();
    let mut target = Q0.to_vec();
    target[0] += 0.001;
    let cmd = |t| JointCommand {
        time_ns: t,
        mode: CommandMode::Position,
        values: target.clone(),
    };
    let ms = 1_000_000u64;
    // The console comes 30 ms into the run: until then nothing is sent.
    for k in 0..3u64 {
        let now = k * 10 * ms;
        let out = sup.cycle(now, Some(&state(now, &q)), Some(&cmd(now)));
        assert!(out.is_none(), "t = {k}0 ms: {out:?}");
        assert_ne!(sup.state(), State::Engaged);
    }
    sup.saw(1, 30 * ms);
    let out = sup.cycle(30 * ms, Some(&state(30 * ms, &q)), Some(&cmd(30 * ms)));
    assert_eq!(sup.state(), State::Engaged);
    assert!(out.is_some());
    // Both keep coming: it stays engaged past the stale period.
    for k in 4..20u64 {
        let now = k * 10 * ms;
        sup.saw(1, now);
        sup.cycle(now, Some(&state(now, &q)), Some(&cmd(now)));
    }
    assert_eq!(sup.state(), State::Engaged);
    // A console that never comes: READY for good, never a command out.
    let chain = super::chain();
    let p = params(&chain);
    let mut sup = Supervisor::new("arm", chain, p, dt, vec!["ctrl".into(), "console".into()]);
    for k in 0..100u64 {
        let now = k * 10 * ms;
        let out = sup.cycle(now, Some(&state(now, &q)), Some(&cmd(now)));
        assert!(out.is_none());
    }
    assert_eq!(sup.state(), State::Ready);
}

//! Round trips, and refusal of every kind of malformed input.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use proptest::prelude::*;
use trocar_msg::*;

fn finite() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}

proptest! {
    #[test]
    fn joint_state_round_trips(t in any::<u64>(), q in prop::collection::vec(finite(), 0..12)) {
        let m = JointState { time_ns: t, velocity: q.iter().map(|v| v * 0.5).collect(), position: q };
        prop_assert_eq!(JointState::decode(&m.encode()).unwrap(), m);
    }

    #[test]
    fn camera_command_round_trips(t in any::<u64>(), u in prop::array::uniform4(finite()), b in any::<u32>()) {
        let m = CameraCommandMsg { time_ns: t, u_alpha: u[0], u_beta: u[1], u_gamma: u[2], u_z: u[3], buttons: b };
        prop_assert_eq!(CameraCommandMsg::decode(&m.encode()).unwrap(), m);
    }

    /// Arbitrary bytes never panic and never decode as a message of the wrong type.
    #[test]
    fn garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = JointState::decode(&bytes);
        let _ = JointCommand::decode(&bytes);
        let _ = CameraCommandMsg::decode(&bytes);
        let _ = Event::decode(&bytes);
        let _ = Metrics::decode(&bytes);
        let _ = PoseMsg::decode(&bytes);
        let _ = SafetyCommand::decode(&bytes);
        let _ = ToolCommand::decode(&bytes);
        let _ = Log::decode(&bytes);
        let _ = validate(&bytes);
    }

    /// The host's check without building the value (`validate`) takes
    /// exactly what decoding takes: a Metrics message with any one byte
    /// changed, cut short or extended.
    #[test]
    fn metrics_validate_agrees_with_decode(
        values in prop::collection::vec(("[a-z_é]{0,12}", finite()), 0..6),
        at in any::<prop::sample::Index>(),
        byte in any::<u8>(),
        cut in 0usize..6,
    ) {
        let mut bytes = Metrics { time_ns: 7, values }.encode();
        let i = at.index(bytes.len());
        bytes[i] = byte;
        let n = bytes.len() - cut.min(bytes.len());
        for b in [&bytes[..n], &bytes[..]] {
            prop_assert_eq!(
                Metrics::validate(b).err(),
                Metrics::decode(b).err(),
                "{:?}", b
            );
            prop_assert_eq!(validate(b).ok(), Metrics::decode(b).ok().map(|_| Metrics::TYPE_ID));
        }
    }

    /// Truncating or extending a valid message is always refused.
    #[test]
    fn wrong_lengths_are_refused(q in prop::collection::vec(finite(), 1..8), cut in 1usize..20) {
        let bytes = JointState { time_ns: 1, position: q.clone(), velocity: q }.encode();
        let cut = cut.min(bytes.len());
        prop_assert!(JointState::decode(&bytes[..bytes.len() - cut]).is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        prop_assert!(JointState::decode(&longer).is_err());
    }
}

#[test]
fn safety_commands_round_trip_and_unknown_actions_are_refused() {
    for action in [
        SafetyAction::Engage,
        SafetyAction::Hold,
        SafetyAction::Reset,
        SafetyAction::EStop,
    ] {
        let m = SafetyCommand {
            time_ns: 42,
            action,
            robot: "camera_arm".into(),
            source: "console".into(),
        };
        let bytes = m.encode();
        assert_eq!(SafetyCommand::decode(&bytes).unwrap(), m);
        assert_eq!(validate(&bytes).unwrap(), 7);
        assert_eq!(SafetyAction::from_name(action.name()), Some(action));
    }
    let mut bytes = SafetyCommand {
        time_ns: 0,
        action: SafetyAction::EStop,
        robot: String::new(),
        source: "x".into(),
    }
    .encode();
    bytes[HEADER_LEN + 8] = 9;
    assert!(matches!(
        SafetyCommand::decode(&bytes),
        Err(DecodeError::InvalidValue {
            field: "action",
            value: 9
        })
    ));
}

#[test]
fn tool_commands_round_trip() {
    let m = ToolCommand {
        time_ns: 3,
        position: [0.01, -0.02, 0.03],
        roll: 0.4,
        grip: 0.7,
        buttons: 1,
    };
    let b = m.encode();
    assert_eq!(b.len(), HEADER_LEN + 52);
    assert_eq!(ToolCommand::decode(&b).unwrap(), m);
    assert_eq!(validate(&b).unwrap(), 8);
}

#[test]
fn joint_command_padding_must_be_zero() {
    let mut b = JointCommand {
        time_ns: 1,
        mode: CommandMode::Position,
        values: vec![0.5],
    }
    .encode();
    assert!(JointCommand::decode(&b).is_ok());
    b[HEADER_LEN + 10] = 1;
    assert!(matches!(
        JointCommand::decode(&b),
        Err(DecodeError::InvalidValue {
            field: "padding",
            value: 1
        })
    ));
}

#[test]
fn other_messages_round_trip() {
    let c = JointCommand {
        time_ns: 5,
        mode: CommandMode::Velocity,
        values: vec![0.1, -0.2],
    };
    assert_eq!(JointCommand::decode(&c.encode()).unwrap(), c);
    let p = PoseMsg {
        time_ns: 9,
        vec8: [1.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3],
    };
    assert_eq!(PoseMsg::decode(&p.encode()).unwrap(), p);
    let e = Event {
        time_ns: 3,
        kind: EventKind::Fault,
        source: "camera_arm".into(),
        text: "σ_min < 1e-3".into(),
    };
    assert_eq!(Event::decode(&e.encode()).unwrap(), e);
    let m = Metrics {
        time_ns: 4,
        values: vec![("rcm_error_m".into(), 1e-4), ("sigma_min".into(), 0.05)],
    };
    assert_eq!(Metrics::decode(&m.encode()).unwrap(), m);
}

#[test]
fn the_documented_bytes() {
    // docs/wire-format.md shows this exact message.
    let m = CameraCommandMsg {
        time_ns: 1_000_000,
        u_alpha: 0.0,
        u_beta: 0.5,
        u_gamma: 0.0,
        u_z: 0.01,
        buttons: 1,
    };
    let b = m.encode();
    assert_eq!(&b[..8], &[b'T', b'R', 4, 1, 44, 0, 0, 0]);
    assert_eq!(b.len(), 8 + 44);
    assert_eq!(&b[8..16], &1_000_000u64.to_le_bytes());
    assert_eq!(&b[24..32], &0.5f64.to_le_bytes());
    assert_eq!(&b[48..52], &1u32.to_le_bytes());
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let good = JointCommand {
        time_ns: 1,
        mode: CommandMode::Position,
        values: vec![0.5; 7],
    }
    .encode();
    // Wrong type.
    let e = JointState::decode(&good).unwrap_err();
    assert!(
        matches!(
            e,
            DecodeError::WrongType {
                expected: 1,
                got: 2
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("JointCommand"));
    // Wrong version.
    let mut v2 = good.clone();
    v2[3] = 2;
    assert!(matches!(
        JointCommand::decode(&v2).unwrap_err(),
        DecodeError::UnsupportedVersion { got: 2, .. }
    ));
    // NaN inside.
    let mut nan = JointCommand {
        time_ns: 1,
        mode: CommandMode::Position,
        values: vec![0.5; 7],
    };
    nan.values[3] = f64::NAN;
    assert!(matches!(
        JointCommand::decode(&nan.encode()).unwrap_err(),
        DecodeError::NonFinite {
            field: "values",
            ..
        }
    ));
    // Bad mode.
    let mut mode = good.clone();
    mode[16] = 9;
    assert!(matches!(
        JointCommand::decode(&mode).unwrap_err(),
        DecodeError::InvalidValue { field: "mode", .. }
    ));
    // Bad magic, short header, absurd count.
    assert!(matches!(
        JointCommand::decode(b"XXxxxxxx").unwrap_err(),
        DecodeError::BadMagic(_)
    ));
    assert!(matches!(
        JointCommand::decode(b"TR").unwrap_err(),
        DecodeError::TooShort { .. }
    ));
    let mut huge = JointState {
        time_ns: 0,
        position: vec![],
        velocity: vec![],
    }
    .encode();
    huge[16..20].copy_from_slice(&1000u32.to_le_bytes());
    assert!(JointState::decode(&huge).is_err());
    assert_eq!(peek(&good).unwrap(), (2, 1));
}

#[test]
fn gripper_messages_round_trip_and_refuse_nan() {
    let c = GripperCommand {
        time_ns: 5,
        opening: 0.25,
        speed: 1.5,
    };
    let b = c.encode();
    assert_eq!(b.len(), HEADER_LEN + 24);
    assert_eq!(GripperCommand::decode(&b).unwrap(), c);
    assert_eq!(validate(&b).unwrap(), 9);
    assert!(is_actuator(9) && is_actuator(JointCommand::TYPE_ID) && !is_actuator(10));
    let s = GripperState {
        time_ns: 6,
        opening: 0.5,
        velocity: -0.2,
    };
    assert_eq!(GripperState::decode(&s.encode()).unwrap(), s);
    assert_eq!(type_name(10), "GripperState");
    let bad = GripperCommand {
        opening: f64::NAN,
        ..c
    }
    .encode();
    assert!(matches!(
        validate(&bad),
        Err(DecodeError::NonFinite {
            field: "opening",
            ..
        })
    ));
}

/// A plugin's log lines: round trip, a level outside 0..=4 and a count
/// over the limit are refused, and the ABI's level numbers map one to one.
#[test]
fn log_lines_round_trip_and_bad_levels_are_refused() {
    let m = Log {
        time_ns: 7,
        lines: vec![
            LogLine {
                seq: 1,
                time_ns: 3,
                level: LogLevel::Info,
                source: "camera_controller".into(),
                text: "gain 0.3".into(),
            },
            LogLine {
                seq: 2,
                time_ns: 7,
                level: LogLevel::Fault,
                source: "camera_controller".into(),
                text: "NaN in J".into(),
            },
        ],
    };
    let b = m.encode();
    assert_eq!(Log::decode(&b).unwrap(), m);
    assert_eq!(validate(&b).unwrap(), 11);
    assert_eq!(type_name(11), "Log");
    // The level byte of the second line: header 8, time 8, count 4, then
    // line 1 (seq 8, time 8, level 1, source 2 + 17, text 2 + 8), then
    // line 2's seq and time.
    let at = 8 + 8 + 4 + (8 + 8 + 1 + 2 + 17 + 2 + 8) + 16;
    assert_eq!(b[at], 0, "fault is level 0");
    let mut bad = b.clone();
    bad[at] = 5;
    assert!(matches!(
        Log::decode(&bad),
        Err(DecodeError::InvalidValue {
            field: "level",
            value: 5
        })
    ));
    let mut many = b[..16].to_vec();
    many.extend_from_slice(&u32::try_from(MAX_LOG_LINES + 1).unwrap().to_le_bytes());
    let len = u32::try_from(many.len() - 8).unwrap();
    many[4..8].copy_from_slice(&len.to_le_bytes());
    assert!(matches!(
        Log::decode(&many),
        Err(DecodeError::InvalidValue {
            field: "log line count",
            ..
        })
    ));
    for (abi, level) in [
        (0, LogLevel::Fault),
        (1, LogLevel::Error),
        (2, LogLevel::Warn),
        (3, LogLevel::Info),
        (4, LogLevel::Debug),
        (9, LogLevel::Debug),
    ] {
        assert_eq!(LogLevel::from_abi(abi), level);
    }
    assert_eq!(
        [
            LogLevel::Debug,
            LogLevel::Info,
            LogLevel::Warn,
            LogLevel::Error,
            LogLevel::Fault
        ]
        .map(LogLevel::foxglove),
        [1, 2, 3, 4, 5]
    );
}

/// A refilled Metrics is the message its pushes describe: the same names
/// reused, a changed name replaced, the pairs not pushed again gone.
#[test]
fn metrics_refill_gives_the_pushed_pairs() {
    let mut m = Metrics::default();
    {
        let mut r = m.refill(1);
        r.push("a", 1.0);
        r.push("b", 2.0);
        r.push("c", 3.0);
    }
    let first = m.clone();
    {
        let mut r = m.refill(2);
        r.push("a", 4.0);
        r.push("dd", 5.0);
    }
    assert_eq!(
        first.values,
        vec![("a".into(), 1.0), ("b".into(), 2.0), ("c".into(), 3.0)]
    );
    let want = Metrics {
        time_ns: 2,
        values: vec![("a".into(), 4.0), ("dd".into(), 5.0)],
    };
    assert_eq!(m, want);
    assert_eq!(m.encode(), want.encode());
}

//! The JSON of the logs: the fast writer gives the same JSON as the Value
//! path (numbers to the bit), and
//! JSON → message is exact.
#![cfg(feature = "json")]
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use proptest::prelude::*;
use trocar_msg::json::{from_json, to_json, write_json};
use trocar_msg::*;

fn num() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e6f64..1e6,
        -1e-9f64..1e-9,
        Just(0.0),
        Just(1.0),
        Just(-0.5),
        Just(1e300),
        Just(5e-324)
    ]
}

proptest! {
    #[test]
    fn fast_writer_matches_and_round_trips(t in any::<u64>(), q in prop::collection::vec(num(), 0..9), u in prop::array::uniform4(num()), b in any::<u32>()) {
        let msgs = vec![
            JointState { time_ns: t, position: q.clone(), velocity: q.iter().map(|v| -v).collect() }.encode(),
            JointCommand { time_ns: t, mode: CommandMode::Velocity, values: q.clone() }.encode(),
            CameraCommandMsg { time_ns: t, u_alpha: u[0], u_beta: u[1], u_gamma: u[2], u_z: u[3], buttons: b }.encode(),
            Metrics { time_ns: t, values: q.iter().enumerate().map(|(i, v)| (format!("m{}", 9 - i), *v)).collect() }.encode(),
            PoseMsg { time_ns: t, vec8: [u[0], u[1], u[2], u[3], 0.0, 1.0, -1.0, 0.5] }.encode(),
            SafetyCommand { time_ns: t, action: SafetyAction::Reset, robot: format!("arm{b}"), source: "c\"1".into() }.encode(),
            ToolCommand { time_ns: t, position: [u[0], u[1], u[2]], roll: u[3], grip: 0.5, buttons: b }.encode(),
            GripperCommand { time_ns: t, opening: u[0], speed: u[1] }.encode(),
            GripperState { time_ns: t, opening: u[2], velocity: u[3] }.encode(),
            Log { time_ns: t, lines: vec![
                LogLine { seq: 1, time_ns: t, level: LogLevel::Warn, source: "cam\"era".into(), text: format!("gain {}", u[0]) },
                LogLine { seq: u64::from(b), time_ns: 0, level: LogLevel::Fault, source: String::new(), text: "ü\n".into() },
            ] }.encode(),
        ];
        for m in msgs {
            let v = to_json(&m).unwrap();
            let mut fast = String::new();
            write_json(&m, &mut fast).unwrap();
            let parsed: serde_json::Value = serde_json::from_str(&fast).unwrap();
            prop_assert_eq!(&parsed, &v, "the same JSON (key order aside)");
            let (ty, _) = peek(&m).unwrap();
            let back = from_json(ty, &parsed).unwrap();
            if ty == Metrics::TYPE_ID {
                // JSON objects are sorted by key: compare as JSON.
                prop_assert_eq!(to_json(&back).unwrap(), v);
            } else {
                prop_assert_eq!(back, m, "JSON → message is exact");
            }
        }
    }
}

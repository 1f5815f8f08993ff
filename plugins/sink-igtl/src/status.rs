//! The supervisor's state as OpenIGTLink STATUS.
//!
//! `supervisor/<robot>_state` carries the state as a number (0 IDLE,
//! 1 READY, 2 ENGAGED, 3 HOLD, 4 FAULT: docs/safety.md) with its counters.
//! The STATUS code is the specification's nearest: ENGAGED and READY are
//! OK (1); IDLE is *device not ready* (13, starting up: no joint state
//! yet); HOLD is *manual mode* (14: the arm stands and accepts no command
//! until an operator engages it); FAULT is an error (2: latched until a
//! reset). The sub-code is the state's number, the error name its name,
//! and the message says what the supervisor counted.

use trocar_igtl::Content;
use trocar_plugin_api::msg::Metrics;

/// Each state's name and STATUS code, by the state's number.
const STATES: [(&str, u16); 5] = [
    ("IDLE", 13),
    ("READY", 1),
    ("ENGAGED", 1),
    ("HOLD", 14),
    ("FAULT", 2),
];

/// The STATUS for the supervisor's `m` about `robot`, with the state's
/// number (`None` for a Metrics without a known `state`).
pub fn from_state(robot: &str, m: &Metrics) -> Option<(u8, Content)> {
    let get = |k: &str| m.values.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    let s = get("state")?;
    if !(0.0..=4.0).contains(&s) || s.fract() != 0.0 {
        return None;
    }
    let count = |k: &str| get(k).map_or_else(|| "?".to_string(), |v| format!("{v:.0}"));
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "0 to 4, checked above"
    )]
    let number = s as u8;
    let (name, code) = STATES[usize::from(number)];
    Some((
        number,
        Content::Status {
            code,
            subcode: i64::from(number),
            error_name: name.to_string(),
            message: format!(
                "{robot}: {name}; {} commands forwarded, {} refused, {} dropped",
                count("forwarded"),
                count("refused"),
                count("dropped")
            ),
        },
    ))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    use super::*;

    fn state(values: Vec<(&str, f64)>) -> Metrics {
        Metrics {
            time_ns: 0,
            values: values
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        }
    }

    #[test]
    fn each_state_has_its_code_and_nothing_else_makes_a_status() {
        let (n, c) = from_state("arm", &state(vec![("state", 3.0), ("forwarded", 12.0)])).unwrap();
        assert_eq!(n, 3);
        let Content::Status {
            code,
            subcode,
            error_name,
            message,
        } = c
        else {
            panic!("{c:?}");
        };
        assert_eq!((code, subcode, error_name.as_str()), (14, 3, "HOLD"));
        assert_eq!(
            message,
            "arm: HOLD; 12 commands forwarded, ? refused, ? dropped"
        );
        let codes: Vec<u16> = (0..5)
            .map(|s| {
                match from_state("arm", &state(vec![("state", f64::from(s))]))
                    .unwrap()
                    .1
                {
                    Content::Status { code, .. } => code,
                    _ => 0,
                }
            })
            .collect();
        assert_eq!(codes, vec![13, 1, 1, 14, 2]);
        for bad in [2.5, -1.0, 5.0, f64::NAN] {
            assert!(from_state("arm", &state(vec![("state", bad)])).is_none());
        }
        assert!(from_state("arm", &state(vec![("sent", 1.0)])).is_none());
    }
}

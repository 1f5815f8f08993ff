//! The voice command grammar: a sentence → a command, or a reason it is
//! rejected. Case and punctuation are ignored; numbers are digits.
//!
//! ```text
//! sentence  := motion | "stop" | "hold" | "resume" | "go" | "confirm" | "cancel"
//! motion    := [verb] direction [number [unit]]
//! verb      := "move" | "go" | "pan" | "tilt" | "zoom" | "rotate" | "turn"
//! direction := "up" | "down" | "left" | "right" | "in" | "out"
//!            | "clockwise" | "counterclockwise" | "anticlockwise"
//! unit      := "degree(s)" | "deg" | "radian(s)" | "rad"          (angles; default degrees)
//!            | "millimetre(s)" | "millimeter(s)" | "mm"
//!            | "centimetre(s)" | "centimeter(s)" | "cm"          (in/out; default millimetres)
//! ```
//!
//! A motion without a number moves by the configured default step.

/// An axis of the camera commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// `u_α` (positive: down).
    Alpha,
    /// `u_β` (positive: left).
    Beta,
    /// `u_γ` (positive: clockwise).
    Gamma,
    /// `u_z` (positive: in).
    Z,
}

/// What a sentence asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Change `axis` by `delta` (rad or m), smoothly.
    Move {
        /// The axis.
        axis: Axis,
        /// The change, rad or m, signed in the axis' convention.
        delta: f64,
    },
    /// Stop where the camera is now (ramps cancelled).
    Stop,
    /// Stop and refuse motion until "resume".
    Hold,
    /// Accept motion again after "hold".
    Resume,
    /// Confirm the pending motion.
    Confirm,
    /// Drop the pending motion.
    Cancel,
}

/// Parses one sentence. `default_angle` (rad) and `default_length` (m) are
/// used when no number is spoken.
///
/// # Errors
/// A message saying what was not understood.
pub fn parse(sentence: &str, default_angle: f64, default_length: f64) -> Result<Command, String> {
    let cleaned: String = sentence
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || c == '.' || c == '-' {
                c.to_ascii_lowercase()
            } else {
                ' '
            }
        })
        .collect();
    // A full stop ends a sentence; inside a number it is the decimal point.
    let mut words: Vec<&str> = cleaned
        .split_whitespace()
        .map(|w| w.trim_end_matches('.'))
        .filter(|w| !w.is_empty())
        .collect();
    match words.as_slice() {
        [] => return Err("nothing was said".into()),
        ["stop"] => return Ok(Command::Stop),
        ["hold"] => return Ok(Command::Hold),
        ["resume"] => return Ok(Command::Resume),
        ["go"] | ["confirm"] => return Ok(Command::Confirm),
        ["cancel"] => return Ok(Command::Cancel),
        _ => {}
    }
    if matches!(
        words.first(),
        Some(&("move" | "go" | "pan" | "tilt" | "zoom" | "rotate" | "turn"))
    ) {
        words.remove(0);
    }
    let (axis, sign, angular) = match words.first() {
        Some(&"up") => (Axis::Alpha, -1.0, true),
        Some(&"down") => (Axis::Alpha, 1.0, true),
        Some(&"left") => (Axis::Beta, 1.0, true),
        Some(&"right") => (Axis::Beta, -1.0, true),
        Some(&"clockwise") => (Axis::Gamma, 1.0, true),
        Some(&("counterclockwise" | "anticlockwise")) => (Axis::Gamma, -1.0, true),
        Some(&"in") => (Axis::Z, 1.0, false),
        Some(&"out") => (Axis::Z, -1.0, false),
        _ => {
            return Err(format!(
                "not understood: \"{sentence}\" (say e.g. \"up 5 degrees\", \"zoom in 2 cm\", \"stop\")"
            ));
        }
    };
    let rest = &words[1..];
    let (value, unit) = match rest {
        [] => (None, None),
        [n] => (Some(*n), None),
        [n, u] => (Some(*n), Some(*u)),
        _ => {
            return Err(format!(
                "not understood: \"{sentence}\": too many words after the direction"
            ));
        }
    };
    let amount = match value {
        None => {
            return Ok(Command::Move {
                axis,
                delta: sign
                    * if angular {
                        default_angle
                    } else {
                        default_length
                    },
            });
        }
        Some(n) => n
            .parse::<f64>()
            .map_err(|_| format!("not understood: \"{n}\" is not a number"))?,
    };
    if !(amount.is_finite() && amount > 0.0) {
        return Err(format!(
            "the amount must be a positive number, not {amount}"
        ));
    }
    let scale = match (angular, unit) {
        (true, None | Some("degree" | "degrees" | "deg")) => std::f64::consts::PI / 180.0,
        (true, Some("radian" | "radians" | "rad")) => 1.0,
        (
            false,
            None | Some("millimetre" | "millimetres" | "millimeter" | "millimeters" | "mm"),
        ) => 1e-3,
        (false, Some("centimetre" | "centimetres" | "centimeter" | "centimeters" | "cm")) => 1e-2,
        (true, Some(u)) => return Err(format!("\"{u}\" is not an angle unit (degrees, radians)")),
        (false, Some(u)) => return Err(format!("\"{u}\" is not a length unit (mm, cm)")),
    };
    Ok(Command::Move {
        axis,
        delta: sign * amount * scale,
    })
}

#[cfg(test)]
mod tests {
    use super::{Axis, Command, parse};

    #[test]
    fn the_grammar() {
        let d = std::f64::consts::PI / 180.0;
        let ok: &[(&str, Command)] = &[
            (
                "up 5 degrees",
                Command::Move {
                    axis: Axis::Alpha,
                    delta: -5.0 * d,
                },
            ),
            (
                "Move down 3 deg.",
                Command::Move {
                    axis: Axis::Alpha,
                    delta: 3.0 * d,
                },
            ),
            (
                "left 10",
                Command::Move {
                    axis: Axis::Beta,
                    delta: 10.0 * d,
                },
            ),
            (
                "pan right 0.1 rad",
                Command::Move {
                    axis: Axis::Beta,
                    delta: -0.1,
                },
            ),
            (
                "zoom in 2 centimetres",
                Command::Move {
                    axis: Axis::Z,
                    delta: 0.02,
                },
            ),
            (
                "zoom out 5 mm",
                Command::Move {
                    axis: Axis::Z,
                    delta: -0.005,
                },
            ),
            (
                "rotate clockwise 15",
                Command::Move {
                    axis: Axis::Gamma,
                    delta: 15.0 * d,
                },
            ),
            (
                "turn anticlockwise 2 degrees",
                Command::Move {
                    axis: Axis::Gamma,
                    delta: -2.0 * d,
                },
            ),
            (
                "up",
                Command::Move {
                    axis: Axis::Alpha,
                    delta: -0.5,
                },
            ),
            (
                "in",
                Command::Move {
                    axis: Axis::Z,
                    delta: 0.001,
                },
            ),
            ("STOP!", Command::Stop),
            ("hold", Command::Hold),
            ("resume", Command::Resume),
            ("go", Command::Confirm),
            ("cancel", Command::Cancel),
        ];
        for (s, want) in ok {
            let got = parse(s, 0.5, 0.001).unwrap_or_else(|e| panic!("{s}: {e}"));
            match (got, want) {
                (Command::Move { axis: a, delta: x }, Command::Move { axis: b, delta: y }) => {
                    assert_eq!(a, *b, "{s}");
                    assert!((x - y).abs() < 1e-15, "{s}: {x} vs {y}");
                }
                (g, w) => assert_eq!(g, *w, "{s}"),
            }
        }
        let rejected = [
            "",
            "fly to the moon",
            "up five degrees",
            "up -5",
            "up 5 cm",
            "in 3 degrees",
            "left 10 degrees now please",
            "up nan",
            "up inf",
        ];
        for s in rejected {
            let e = parse(s, 0.5, 0.001).expect_err(s);
            assert!(!e.is_empty(), "{s}");
        }
    }
}

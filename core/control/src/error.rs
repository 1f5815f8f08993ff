//! The one error type of this crate.

/// What can go wrong configuring or stepping a controller.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is out of its range (a negative damping, a zero gain…).
    #[error("{name} = {value}: must be {expected}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, in words.
        expected: &'static str,
    },
    /// The target pose is not a finite unit dual quaternion.
    #[error("target pose is not a finite unit dual quaternion ({reason})")]
    InvalidTarget {
        /// Why it was refused.
        reason: String,
    },
    /// A desired pose given directly does not keep the remote center of motion.
    #[error(
        "desired pose refused: its shaft passes {distance_mm:.3} mm from the trocar point (tolerance {tolerance_mm:.3} mm); it does not keep the RCM"
    )]
    OffRcm {
        /// Distance from the trocar point to the pose's shaft line, mm.
        distance_mm: f64,
        /// The configured tolerance, mm.
        tolerance_mm: f64,
    },
    /// The constrained controller found no motion that satisfies its
    /// constraints; the arm holds.
    #[error("holding: {reason}")]
    Infeasible {
        /// Why, with the constraint at fault where known.
        reason: String,
    },
    /// A registered trocar point the arm's start pose is not at.
    #[error(
        "the registered trocar point {point:?} m is {offset_mm:.2} mm from the effector at its initial joints ({start:?} m), more than {max_mm:.1} mm: set initial_joints so that the tool sits in the trocar, or register again"
    )]
    TrocarMismatch {
        /// The registered point, m.
        point: [f64; 3],
        /// The start pose's position, m.
        start: [f64; 3],
        /// Their distance, mm.
        offset_mm: f64,
        /// The largest accepted, mm.
        max_mm: f64,
    },
    /// A camera command is not usable (NaN, infinite).
    #[error("camera command refused: {reason}")]
    InvalidCommand {
        /// Why.
        reason: String,
    },
    /// The joint configuration or an output buffer does not fit the robot.
    #[error(transparent)]
    Kinematics(#[from] trocar_kinematics::Error),
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Checks `value` is finite and `> 0`.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            expected: "a finite number > 0",
        })
    }
}

/// Checks `value` is finite and `≥ 0`.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            expected: "a finite number ≥ 0",
        })
    }
}

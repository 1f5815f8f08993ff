//! The messages of orders and instruments: safety orders, the surgeon's
//! hand for an instrument, and the jaw (command and state); and which types
//! are actuator commands.

use crate::{DecodeError, JointCommand, Message, Reader, put_f64s, put_str};

/// What a [`SafetyCommand`] asks of the safety supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum SafetyAction {
    /// Leave READY or HOLD and forward the controller's commands again.
    Engage = 0,
    /// Stop forwarding commands and hold the robot where it is.
    Hold = 1,
    /// Leave FAULT (refused while the fault's cause persists).
    Reset = 2,
    /// Emergency stop: every robot named (or every robot) to FAULT at once.
    EStop = 3,
}

impl SafetyAction {
    /// The action's name as written in files and JSON.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Engage => "engage",
            Self::Hold => "hold",
            Self::Reset => "reset",
            Self::EStop => "estop",
        }
    }

    /// The action named `name` (see [`SafetyAction::name`]).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Engage, Self::Hold, Self::Reset, Self::EStop]
            .into_iter()
            .find(|a| a.name() == name)
    }
}

/// An order to the safety supervisor: engage, hold, reset or e-stop one
/// robot (or, with an empty `robot`, every robot).
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyCommand {
    /// Time, ns.
    pub time_ns: u64,
    /// What to do.
    pub action: SafetyAction,
    /// The robot, or empty for every robot.
    pub robot: String,
    /// Who asks (instance or program name), for the log.
    pub source: String,
}

impl Message for SafetyCommand {
    const TYPE_ID: u8 = 7;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        out.push(self.action as u8);
        put_str(out, &self.robot);
        put_str(out, &self.source);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let action = match r.u8()? {
            0 => SafetyAction::Engage,
            1 => SafetyAction::Hold,
            2 => SafetyAction::Reset,
            3 => SafetyAction::EStop,
            a => {
                return Err(DecodeError::InvalidValue {
                    field: "action",
                    value: u64::from(a),
                });
            }
        };
        Ok(Self {
            time_ns,
            action,
            robot: r.str("robot")?,
            source: r.str("source")?,
        })
    }
}

/// The surgeon's hand for an instrument (haptic device frame): where it is,
/// its wrist roll, the gripper, the buttons (bit 0: clutch held).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ToolCommand {
    /// Time, ns.
    pub time_ns: u64,
    /// Hand position in the device frame, m.
    pub position: [f64; 3],
    /// Wrist roll, rad.
    pub roll: f64,
    /// Gripper opening, 0 (closed) … 1 (open).
    pub grip: f64,
    /// Buttons, one bit each (bit 0: clutch).
    pub buttons: u32,
}

impl Message for ToolCommand {
    const TYPE_ID: u8 = 8;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_f64s(out, &self.position);
        put_f64s(out, &[self.roll, self.grip]);
        out.extend_from_slice(&self.buttons.to_le_bytes());
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            time_ns: r.u64()?,
            position: [r.f64("position")?, r.f64("position")?, r.f64("position")?],
            roll: r.f64("roll")?,
            grip: r.f64("grip")?,
            buttons: r.u32()?,
        })
    }
}

/// A command to an instrument's jaw (an actuator: it reaches the driver only
/// through its robot's supervisor, like a [`JointCommand`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GripperCommand {
    /// Time the command was computed, ns.
    pub time_ns: u64,
    /// Jaw opening to go to, 0 (closed) … 1 (open).
    pub opening: f64,
    /// Largest opening speed, fraction per second (≥ 0; 0 stands still).
    pub speed: f64,
}

impl Message for GripperCommand {
    const TYPE_ID: u8 = 9;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_f64s(out, &[self.opening, self.speed]);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            time_ns: r.u64()?,
            opening: r.f64("opening")?,
            speed: r.f64("speed")?,
        })
    }
}

/// An instrument's jaw as its driver measures it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GripperState {
    /// Time of the measurement, ns.
    pub time_ns: u64,
    /// Jaw opening, 0 (closed) … 1 (open).
    pub opening: f64,
    /// Opening speed, fraction per second (signed).
    pub velocity: f64,
}

impl Message for GripperState {
    const TYPE_ID: u8 = 10;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_f64s(out, &[self.opening, self.velocity]);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            time_ns: r.u64()?,
            opening: r.f64("opening")?,
            velocity: r.f64("velocity")?,
        })
    }
}

/// The actuator message types: every input port that takes one is fed only
/// by its robot's supervisor (`docs/safety.md`).
pub const ACTUATOR_TYPES: [u8; 2] = [JointCommand::TYPE_ID, GripperCommand::TYPE_ID];

/// Whether messages of type `id` command an actuator.
#[must_use]
pub fn is_actuator(id: u8) -> bool {
    ACTUATOR_TYPES.contains(&id)
}

#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

use std::fmt;

mod envelope;
mod events;
mod image;
#[cfg(feature = "json")]
pub mod json;
mod orders;
mod reader;

pub use envelope::{ENVELOPE_VERSION, Envelope};
pub use events::{Event, EventKind, Log, LogLevel, LogLine, MAX_LOG_LINES};
pub use image::{Image, ImageEncoding, MAX_IMAGE_SIDE};
pub use reader::Reader;

pub use orders::{
    ACTUATOR_TYPES, GripperCommand, GripperState, SafetyAction, SafetyCommand, ToolCommand,
    is_actuator,
};

/// The magic bytes that open every message.
pub const MAGIC: [u8; 2] = *b"TR";
/// The header length in bytes.
pub const HEADER_LEN: usize = 8;
/// The largest payload accepted (1 MiB): a joint vector is a few hundred bytes.
pub const MAX_PAYLOAD: usize = 1 << 20;
/// The most joints a joint message may carry.
pub const MAX_JOINTS: usize = 64;

/// What can be wrong with bytes that claim to be a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// Fewer bytes than the header or the header's length announces.
    #[error("message too short: {got} bytes, need {need}")]
    TooShort {
        /// Bytes needed.
        need: usize,
        /// Bytes given.
        got: usize,
    },
    /// The first two bytes are not `TR`.
    #[error("not a trocar message (magic {0:02x?})")]
    BadMagic([u8; 2]),
    /// The type id is not the one expected.
    #[error("wrong message type: expected {expected} ({}), got {got} ({})", type_name(*expected), type_name(*got))]
    WrongType {
        /// The expected type id.
        expected: u8,
        /// The type id found.
        got: u8,
    },
    /// The version of the encoding is not one this build reads.
    #[error("unsupported {} version {got}: this build reads version {supported}", type_name(*type_id))]
    UnsupportedVersion {
        /// The type id.
        type_id: u8,
        /// The version found.
        got: u8,
        /// The version supported.
        supported: u8,
    },
    /// The payload length disagrees with its contents.
    #[error("bad payload length: {0}")]
    BadLength(String),
    /// A number is NaN or infinite.
    #[error("field {field} is not finite ({value})")]
    NonFinite {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A field has a value outside its set (e.g. an unknown mode).
    #[error("field {field} has invalid value {value}")]
    InvalidValue {
        /// The field.
        field: &'static str,
        /// The value.
        value: u64,
    },
    /// A string is not UTF-8.
    #[error("field {0} is not UTF-8")]
    NotUtf8(&'static str),
}

/// The name of a type id, for messages.
#[must_use]
pub fn type_name(id: u8) -> &'static str {
    match id {
        JointState::TYPE_ID => "JointState",
        JointCommand::TYPE_ID => "JointCommand",
        PoseMsg::TYPE_ID => "Pose",
        CameraCommandMsg::TYPE_ID => "CameraCommand",
        Event::TYPE_ID => "Event",
        Metrics::TYPE_ID => "Metrics",
        SafetyCommand::TYPE_ID => "SafetyCommand",
        ToolCommand::TYPE_ID => "ToolCommand",
        GripperCommand::TYPE_ID => "GripperCommand",
        GripperState::TYPE_ID => "GripperState",
        Log::TYPE_ID => "Log",
        Image::TYPE_ID => "Image",
        _ => "unknown",
    }
}

/// The type id and version of encoded bytes, after checking the header.
///
/// # Errors
/// [`DecodeError::TooShort`], [`DecodeError::BadMagic`] or
/// [`DecodeError::BadLength`].
pub fn peek(bytes: &[u8]) -> Result<(u8, u8), DecodeError> {
    if bytes.len() < HEADER_LEN {
        return Err(DecodeError::TooShort {
            need: HEADER_LEN,
            got: bytes.len(),
        });
    }
    if bytes[..2] != MAGIC {
        return Err(DecodeError::BadMagic([bytes[0], bytes[1]]));
    }
    let len = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) as usize;
    if len > MAX_PAYLOAD {
        return Err(DecodeError::BadLength(format!(
            "{len} bytes is over the {MAX_PAYLOAD}-byte limit"
        )));
    }
    if bytes.len() != HEADER_LEN + len {
        return Err(DecodeError::BadLength(format!(
            "header says {len} payload bytes, {} present",
            bytes.len() - HEADER_LEN
        )));
    }
    Ok((bytes[2], bytes[3]))
}

/// Fully decodes `bytes` as whatever type its header names and returns
/// that type id: the check a host applies to every message it forwards.
///
/// # Errors
/// Any [`DecodeError`], including [`DecodeError::WrongType`] (with
/// `expected: 0`) for an unknown type id.
pub fn validate(bytes: &[u8]) -> Result<u8, DecodeError> {
    let (t, _) = peek(bytes)?;
    match t {
        JointState::TYPE_ID => JointState::validate(bytes).map(|()| t),
        JointCommand::TYPE_ID => JointCommand::validate(bytes).map(|()| t),
        PoseMsg::TYPE_ID => PoseMsg::validate(bytes).map(|()| t),
        CameraCommandMsg::TYPE_ID => CameraCommandMsg::validate(bytes).map(|()| t),
        Event::TYPE_ID => Event::validate(bytes).map(|()| t),
        Metrics::TYPE_ID => Metrics::validate(bytes).map(|()| t),
        SafetyCommand::TYPE_ID => SafetyCommand::validate(bytes).map(|()| t),
        ToolCommand::TYPE_ID => ToolCommand::validate(bytes).map(|()| t),
        GripperCommand::TYPE_ID => GripperCommand::validate(bytes).map(|()| t),
        GripperState::TYPE_ID => GripperState::validate(bytes).map(|()| t),
        Log::TYPE_ID => Log::validate(bytes).map(|()| t),
        Image::TYPE_ID => Image::validate(bytes).map(|()| t),
        other => Err(DecodeError::WrongType {
            expected: 0,
            got: other,
        }),
    }
}

/// A message with a wire encoding.
pub trait Message: Sized + Clone + fmt::Debug {
    /// The type id in the header.
    const TYPE_ID: u8;
    /// The encoding version this build writes and reads.
    const VERSION: u8;
    /// Appends the payload (no header).
    fn encode_payload(&self, out: &mut Vec<u8>);
    /// Reads the payload (no header).
    ///
    /// # Errors
    /// When the payload is malformed.
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError>;

    /// The full encoding: header and payload.
    #[must_use]
    fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(64);
        self.encode_into(&mut out);
        out
    }

    /// Encodes into `out` (cleared first), reusing its allocation.
    fn encode_into(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(&MAGIC);
        out.push(Self::TYPE_ID);
        out.push(Self::VERSION);
        out.extend_from_slice(&[0; 4]);
        self.encode_payload(out);
        let len = u32::try_from(out.len() - HEADER_LEN).unwrap_or(u32::MAX);
        out[4..8].copy_from_slice(&len.to_le_bytes());
    }

    /// Checks a payload as [`Message::decode_payload`] does, without
    /// keeping the value: by default it decodes. A type whose decoding
    /// allocates (strings) checks in place instead, so the host's check of
    /// every message on the loop costs no allocation.
    ///
    /// # Errors
    /// Exactly those of [`Message::decode_payload`].
    fn validate_payload(r: &mut Reader<'_>) -> Result<(), DecodeError> {
        Self::decode_payload(r).map(|_| ())
    }

    /// Decodes and validates a full message.
    ///
    /// # Errors
    /// Any [`DecodeError`]: nothing malformed becomes a value.
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        read_whole::<Self, _>(bytes, Self::decode_payload)
    }

    /// Validates a full message as [`Message::decode`] would, without
    /// building it.
    ///
    /// # Errors
    /// Those of [`Message::decode`].
    fn validate(bytes: &[u8]) -> Result<(), DecodeError> {
        read_whole::<Self, _>(bytes, Self::validate_payload)
    }
}

/// The header checked for `M`, then `f` over the whole payload.
fn read_whole<M: Message, T>(
    bytes: &[u8],
    f: impl FnOnce(&mut Reader<'_>) -> Result<T, DecodeError>,
) -> Result<T, DecodeError> {
    let (t, v) = peek(bytes)?;
    if t != M::TYPE_ID {
        return Err(DecodeError::WrongType {
            expected: M::TYPE_ID,
            got: t,
        });
    }
    if v != M::VERSION {
        return Err(DecodeError::UnsupportedVersion {
            type_id: t,
            got: v,
            supported: M::VERSION,
        });
    }
    let mut r = Reader {
        bytes: &bytes[HEADER_LEN..],
        pos: 0,
    };
    let m = f(&mut r)?;
    if r.pos != r.bytes.len() {
        return Err(DecodeError::BadLength(format!(
            "{} bytes left after the payload",
            r.bytes.len() - r.pos
        )));
    }
    Ok(m)
}

fn put_f64s(out: &mut Vec<u8>, v: &[f64]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    // Strings are short (names, reasons); longer ones are cut at a char boundary.
    let mut end = s.len().min(usize::from(u16::MAX));
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    let n = u16::try_from(end).unwrap_or(u16::MAX);
    out.extend_from_slice(&n.to_le_bytes());
    out.extend_from_slice(&s.as_bytes()[..end]);
}

fn put_count(out: &mut Vec<u8>, n: usize) {
    out.extend_from_slice(&u32::try_from(n).unwrap_or(u32::MAX).to_le_bytes());
}

/// Measured joint positions and velocities of a robot (from its driver).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    /// Time of the measurement, ns (simulated or wall clock of the run).
    pub time_ns: u64,
    /// Joint positions, rad or m.
    pub position: Vec<f64>,
    /// Joint velocities, rad/s or m/s.
    pub velocity: Vec<f64>,
}

impl Message for JointState {
    const TYPE_ID: u8 = 1;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_count(out, self.position.len());
        put_f64s(out, &self.position);
        put_f64s(out, &self.velocity);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let n = r.count("joint count", MAX_JOINTS)?;
        Ok(Self {
            time_ns,
            position: r.f64s("position", n)?,
            velocity: r.f64s("velocity", n)?,
        })
    }
}

/// What a [`JointCommand`] commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum CommandMode {
    /// Joint positions, rad or m.
    #[default]
    Position = 0,
    /// Joint velocities, rad/s or m/s.
    Velocity = 1,
}

/// A command to a robot's driver.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointCommand {
    /// Time the command was computed, ns.
    pub time_ns: u64,
    /// Position or velocity.
    pub mode: CommandMode,
    /// One value per joint.
    pub values: Vec<f64>,
}

impl Message for JointCommand {
    const TYPE_ID: u8 = 2;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        out.push(self.mode as u8);
        out.extend_from_slice(&[0; 3]);
        put_count(out, self.values.len());
        put_f64s(out, &self.values);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let mode = match r.u8()? {
            0 => CommandMode::Position,
            1 => CommandMode::Velocity,
            m => {
                return Err(DecodeError::InvalidValue {
                    field: "mode",
                    value: u64::from(m),
                });
            }
        };
        // The padding is zero: one message, one encoding.
        if let Some(b) = r.take(3)?.iter().find(|b| **b != 0) {
            return Err(DecodeError::InvalidValue {
                field: "padding",
                value: u64::from(*b),
            });
        }
        let n = r.count("joint count", MAX_JOINTS)?;
        Ok(Self {
            time_ns,
            mode,
            values: r.f64s("values", n)?,
        })
    }
}

/// A pose as a unit dual quaternion, vec8 = `[P; D]` (see `trocar-dq`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseMsg {
    /// Time, ns.
    pub time_ns: u64,
    /// `[P; D]`.
    pub vec8: [f64; 8],
}

impl Message for PoseMsg {
    const TYPE_ID: u8 = 3;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_f64s(out, &self.vec8);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let mut vec8 = [0.0; 8];
        for v in &mut vec8 {
            *v = r.f64("vec8")?;
        }
        Ok(Self { time_ns, vec8 })
    }
}

/// The surgeon's camera command (thesis §3.2.1), radians and metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraCommandMsg {
    /// Time, ns.
    pub time_ns: u64,
    /// Up-down.
    pub u_alpha: f64,
    /// Right-left.
    pub u_beta: f64,
    /// Around-itself.
    pub u_gamma: f64,
    /// In-out.
    pub u_z: f64,
    /// Buttons, one bit each (bit 0: clutch/engage).
    pub buttons: u32,
}

impl CameraCommandMsg {
    /// The message for commands `u = [u_α, u_β, u_γ, u_z]` at `time_ns`.
    #[must_use]
    pub fn from_u(time_ns: u64, u: [f64; 4], buttons: u32) -> Self {
        Self {
            time_ns,
            u_alpha: u[0],
            u_beta: u[1],
            u_gamma: u[2],
            u_z: u[3],
            buttons,
        }
    }

    /// The commands as `[u_α, u_β, u_γ, u_z]`.
    #[must_use]
    pub fn u(&self) -> [f64; 4] {
        [self.u_alpha, self.u_beta, self.u_gamma, self.u_z]
    }
}

impl Message for CameraCommandMsg {
    const TYPE_ID: u8 = 4;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_f64s(out, &self.u());
        out.extend_from_slice(&self.buttons.to_le_bytes());
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            time_ns: r.u64()?,
            u_alpha: r.f64("u_alpha")?,
            u_beta: r.f64("u_beta")?,
            u_gamma: r.f64("u_gamma")?,
            u_z: r.f64("u_z")?,
            buttons: r.u32()?,
        })
    }
}

/// Named measurements (RCM error, σ_min, loop timing…).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Metrics {
    /// Time, ns.
    pub time_ns: u64,
    /// `(name, value)` pairs.
    pub values: Vec<(String, f64)>,
}

impl Metrics {
    /// Refills this message in place for time `time_ns`: each
    /// [`Refill::push`] overwrites the next pair, reusing its name's
    /// buffer, and the pairs not pushed again are dropped when the
    /// [`Refill`] goes. A plugin that publishes the same names every cycle
    /// keeps one `Metrics` and allocates nothing after the first.
    pub fn refill(&mut self, time_ns: u64) -> Refill<'_> {
        self.time_ns = time_ns;
        Refill { m: self, n: 0 }
    }
}

/// An in-place refill of a [`Metrics`] (see [`Metrics::refill`]).
#[derive(Debug)]
pub struct Refill<'a> {
    m: &'a mut Metrics,
    n: usize,
}

impl Refill<'_> {
    /// The next pair: `name = value`.
    pub fn push(&mut self, name: &str, value: f64) {
        match self.m.values.get_mut(self.n) {
            Some((k, v)) => {
                if k != name {
                    k.clear();
                    k.push_str(name);
                }
                *v = value;
            }
            None => self.m.values.push((name.to_string(), value)),
        }
        self.n += 1;
    }
}

impl Drop for Refill<'_> {
    fn drop(&mut self) {
        self.m.values.truncate(self.n);
    }
}

impl Message for Metrics {
    const TYPE_ID: u8 = 6;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        put_count(out, self.values.len());
        for (k, v) in &self.values {
            put_str(out, k);
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let n = r.count("metric count", 4096)?;
        let values = (0..n)
            .map(|_| Ok((r.str("name")?, r.f64("value")?)))
            .collect::<Result<_, DecodeError>>()?;
        Ok(Self { time_ns, values })
    }
    fn validate_payload(r: &mut Reader<'_>) -> Result<(), DecodeError> {
        r.u64()?;
        let n = r.count("metric count", 4096)?;
        for _ in 0..n {
            r.str_ref("name")?;
            r.f64("value")?;
        }
        Ok(())
    }
}

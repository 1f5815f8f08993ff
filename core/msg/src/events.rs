//! What happened and what was said: supervisor events (transitions,
//! faults, e-stops) and plugins' log lines, both with the run's clock.

use crate::{DecodeError, Message, Reader, put_count, put_str};

/// The kind of an [`Event`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum EventKind {
    /// Something worth a line in the log.
    Info = 0,
    /// A robot was put on hold.
    Hold = 1,
    /// A fault (latched).
    Fault = 2,
    /// A watchdog fired.
    Watchdog = 3,
    /// Emergency stop.
    EStop = 4,
}

impl EventKind {
    /// The kind's name as written in logs and JSON (`info`, `hold`,
    /// `fault`, `watchdog`, `estop`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Info => "info",
            Self::Hold => "hold",
            Self::Fault => "fault",
            Self::Watchdog => "watchdog",
            Self::EStop => "estop",
        }
    }
}

/// A state change or fault, with its reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Time, ns.
    pub time_ns: u64,
    /// What happened.
    pub kind: EventKind,
    /// Who reports it (instance name).
    pub source: String,
    /// Why, for people.
    pub text: String,
}

impl Message for Event {
    const TYPE_ID: u8 = 5;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        out.push(self.kind as u8);
        put_str(out, &self.source);
        put_str(out, &self.text);
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let kind = match r.u8()? {
            0 => EventKind::Info,
            1 => EventKind::Hold,
            2 => EventKind::Fault,
            3 => EventKind::Watchdog,
            4 => EventKind::EStop,
            k => {
                return Err(DecodeError::InvalidValue {
                    field: "kind",
                    value: u64::from(k),
                });
            }
        };
        Ok(Self {
            time_ns,
            kind,
            source: r.str("source")?,
            text: r.str("text")?,
        })
    }
}

/// How serious a [`LogLine`] is: the plugin ABI's log levels, with the
/// same numbers (`LOG_FAULT` = 0 … `LOG_DEBUG` = 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum LogLevel {
    /// The reason a plugin gave for faulting.
    Fault = 0,
    /// Something failed.
    Error = 1,
    /// Something is wrong but the plugin goes on.
    Warn = 2,
    /// Worth knowing.
    Info = 3,
    /// For the plugin's developer.
    Debug = 4,
}

impl LogLevel {
    /// The level of an ABI level byte (anything over 4 is debug, as the
    /// host treats it).
    #[must_use]
    pub fn from_abi(level: u8) -> Self {
        match level {
            0 => Self::Fault,
            1 => Self::Error,
            2 => Self::Warn,
            3 => Self::Info,
            _ => Self::Debug,
        }
    }

    /// The name written in CSV and JSON (`fault`, `error`, `warn`, `info`,
    /// `debug`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Fault => "fault",
            Self::Error => "error",
            Self::Warn => "warn",
            Self::Info => "info",
            Self::Debug => "debug",
        }
    }

    /// Foxglove's `foxglove.LogLevel` (DEBUG 1, INFO 2, WARNING 3, ERROR 4,
    /// FATAL 5): a fault reason is FATAL, the instance stops there.
    #[must_use]
    pub fn foxglove(self) -> u8 {
        match self {
            Self::Debug => 1,
            Self::Info => 2,
            Self::Warn => 3,
            Self::Error => 4,
            Self::Fault => 5,
        }
    }
}

/// One line a plugin logged (`host->log`), stamped by the host.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// The line's number among its instance's lines (from 1): a reader
    /// that gets a line twice (see [`Log`]) knows it by this.
    pub seq: u64,
    /// When it was logged, on the run's clock, ns.
    pub time_ns: u64,
    /// How serious.
    pub level: LogLevel,
    /// The instance that logged it.
    pub source: String,
    /// What it said.
    pub text: String,
}

/// The most lines one [`Log`] carries.
pub const MAX_LOG_LINES: usize = 4096;

/// Plugins' log lines, as the runtime publishes them on
/// `trocar/<workspace>/supervisor/log`: the lines of the current and the
/// previous cycle, so that a reader stepping once a cycle, wherever it is
/// in the schedule, sees every line at least once; it keeps the lines whose
/// `seq` is over the last one it saw from that source.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Log {
    /// When published, ns.
    pub time_ns: u64,
    /// The lines, oldest first.
    pub lines: Vec<LogLine>,
}

impl Message for Log {
    const TYPE_ID: u8 = 11;
    const VERSION: u8 = 1;
    fn encode_payload(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.time_ns.to_le_bytes());
        let lines = &self.lines[..self.lines.len().min(MAX_LOG_LINES)];
        put_count(out, lines.len());
        for l in lines {
            out.extend_from_slice(&l.seq.to_le_bytes());
            out.extend_from_slice(&l.time_ns.to_le_bytes());
            out.push(l.level as u8);
            put_str(out, &l.source);
            put_str(out, &l.text);
        }
    }
    fn decode_payload(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let time_ns = r.u64()?;
        let n = r.count("log line count", MAX_LOG_LINES)?;
        let mut lines = Vec::with_capacity(n.min(64));
        for _ in 0..n {
            let seq = r.u64()?;
            let time_ns = r.u64()?;
            let level = match r.u8()? {
                l @ 0..=4 => LogLevel::from_abi(l),
                l => {
                    return Err(DecodeError::InvalidValue {
                        field: "level",
                        value: u64::from(l),
                    });
                }
            };
            lines.push(LogLine {
                seq,
                time_ns,
                level,
                source: r.str("source")?,
                text: r.str("text")?,
            });
        }
        Ok(Self { time_ns, lines })
    }
}

//! Plugins' log lines and the supervisors' events as Foxglove shows logs:
//! `foxglove.Log` messages on `/log`, stamped with the run's clock, which
//! Foxglove's Log panel lists, filters by level and searches.
//!
//! A logger input bound to `supervisor/log` gets a window of lines that
//! repeats (see `trocar_msg::Log`); [`LogLines`] keeps each line once.

use std::collections::BTreeMap;

use serde_json::json;
use trocar_plugin_api::msg::{Event, EventKind, Log, LogLine, Message};

/// The schema name Foxglove recognises.
pub const SCHEMA_NAME: &str = "foxglove.Log";

/// The JSON Schema of `foxglove.Log`: Foxglove's published one.
pub const SCHEMA: &str = trocar_scene::schemas::LOG;

/// The topic of the log in the MCAP.
pub const TOPIC: &str = "/log";

/// One `foxglove.Log` message's JSON.
#[must_use]
pub fn json(time_ns: u64, level: u8, name: &str, message: &str) -> String {
    json!({
        "timestamp": {"sec": time_ns / 1_000_000_000, "nsec": time_ns % 1_000_000_000},
        "level": level,
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    })
    .to_string()
}

/// An event as a log line: info INFO, hold WARNING, fault, watchdog and
/// e-stop ERROR; its source (`supervisor/<robot>` or the instance) is the
/// name; its stamp is `epoch_ns` after its time (the run's start on the
/// wall clock, else 0).
#[must_use]
pub fn event_json(bytes: &[u8], epoch_ns: u64) -> Option<(u64, String)> {
    let e = Event::decode(bytes).ok()?;
    let level = match e.kind {
        EventKind::Info => 2,
        EventKind::Hold => 3,
        EventKind::Fault | EventKind::Watchdog | EventKind::EStop => 4,
    };
    let text = format!("{}: {}", e.kind.name(), e.text);
    Some((
        e.time_ns,
        json(e.time_ns.saturating_add(epoch_ns), level, &e.source, &text),
    ))
}

/// The lines already written, by source.
#[derive(Debug, Default)]
pub struct LogLines {
    seen: BTreeMap<String, u64>,
}

impl LogLines {
    /// The lines of a published window not written yet, oldest first.
    /// Bytes that do not decode give none.
    pub fn fresh(&mut self, bytes: &[u8]) -> Vec<LogLine> {
        let Ok(m) = Log::decode(bytes) else {
            return Vec::new();
        };
        m.lines
            .into_iter()
            .filter(|l| {
                let last = self.seen.entry(l.source.clone()).or_insert(0);
                let new = l.seq > *last;
                if new {
                    *last = l.seq;
                }
                new
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_plugin_api::msg::LogLevel;

    fn line(seq: u64, source: &str) -> LogLine {
        LogLine {
            seq,
            time_ns: 1_500_000_000,
            level: LogLevel::Warn,
            source: source.into(),
            text: format!("say \"{seq}\""),
        }
    }

    #[test]
    fn a_repeated_window_gives_each_line_once() {
        let mut l = LogLines::default();
        let w1 = Log {
            time_ns: 0,
            lines: vec![line(1, "a"), line(1, "b")],
        };
        let w2 = Log {
            time_ns: 0,
            lines: vec![line(1, "a"), line(1, "b"), line(2, "a")],
        };
        assert_eq!(l.fresh(&w1.encode()).len(), 2);
        let again = l.fresh(&w2.encode());
        assert_eq!(again, vec![line(2, "a")]);
        assert!(l.fresh(b"not a message").is_empty());
    }

    #[test]
    fn the_json_is_foxglove_log() {
        let v: serde_json::Value =
            serde_json::from_str(&json(1_500_000_000, 3, "cam", "say \"x\"\n")).unwrap();
        assert_eq!(v["timestamp"]["sec"], 1);
        assert_eq!(v["timestamp"]["nsec"], 500_000_000);
        assert_eq!(v["level"], 3);
        assert_eq!(v["message"], "say \"x\"\n");
        assert_eq!(v["name"], "cam");
        let schema: serde_json::Value = serde_json::from_str(SCHEMA).unwrap();
        assert_eq!(schema["title"], SCHEMA_NAME);
    }
}

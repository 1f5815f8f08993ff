//! Plugins' log lines on the bus: `trocar/<workspace>/supervisor/log`, so
//! that a logger bound to it writes them into the run's MCAP.
//!
//! The bus keeps the latest message of a key, and a reader steps once a
//! cycle wherever the schedule puts it, so the key carries a window: every
//! line of the previous and of the current cycle, republished after each
//! step that logged. A reader that steps once a cycle sees each line at
//! least once and keeps those whose `seq` (per instance) is new to it.
//!
//! Across nodes every process publishes the lines of its own instances; a
//! process that reads the key merges what arrives into its window, taking
//! only lines of instances that run elsewhere (a peer cannot speak for this
//! process's instances) and each line once.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use trocar_msg::{Log, LogLevel, LogLine, Message};

use crate::bus::Bus;

/// The most lines of one instance's step that reach the key; the rest are
/// counted in one line (the terminal shows them all).
pub(crate) const LINES_PER_STEP: usize = 32;

/// The lines of the window and where they go.
#[derive(Debug)]
pub(crate) struct PluginLog {
    slot: usize,
    /// `(cycle, line, this process's own)`, oldest first.
    lines: VecDeque<(u64, LogLine, bool)>,
    /// The last `seq` of each instance: given (local) or merged (remote).
    seq: BTreeMap<String, u64>,
    /// Instances that run in other processes: the only sources merged.
    remote: BTreeSet<String>,
    cycle: u64,
    changed: bool,
    /// This process's own lines changed (what the network gets).
    own_changed: bool,
}

impl PluginLog {
    /// The window on bus slot `slot`; `remote` names the instances of other
    /// processes.
    pub(crate) fn new(slot: usize, remote: BTreeSet<String>) -> Self {
        Self {
            slot,
            lines: VecDeque::new(),
            seq: BTreeMap::new(),
            remote,
            cycle: 0,
            changed: false,
            own_changed: false,
        }
    }

    /// A new cycle: lines older than the previous cycle leave the window.
    pub(crate) fn start_cycle(&mut self, cycle: u64) {
        self.cycle = cycle;
        while let Some((c, _, own)) = self.lines.front()
            && c.saturating_add(1) < cycle
        {
            self.own_changed |= *own;
            self.changed = true;
            self.lines.pop_front();
        }
    }

    fn next_seq(&mut self, source: &str) -> u64 {
        let s = self.seq.entry(source.to_string()).or_insert(0);
        *s += 1;
        *s
    }

    /// The lines `source` logged in one call (ABI level, text), at `now`.
    pub(crate) fn add(&mut self, now: u64, source: &str, lines: &[(u8, String)]) {
        for (level, text) in lines.iter().take(LINES_PER_STEP) {
            let seq = self.next_seq(source);
            self.push_own(now, source, seq, LogLevel::from_abi(*level), text.clone());
        }
        if lines.len() > LINES_PER_STEP {
            let seq = self.next_seq(source);
            let text = format!(
                "{} more lines of this step are left out of the log (at most {LINES_PER_STEP} a step reach it; the terminal shows them all)",
                lines.len() - LINES_PER_STEP
            );
            self.push_own(now, source, seq, LogLevel::Warn, text);
        }
    }

    fn push_own(&mut self, now: u64, source: &str, seq: u64, level: LogLevel, text: String) {
        let line = LogLine {
            seq,
            time_ns: now,
            level,
            source: source.to_string(),
            text,
        };
        self.lines.push_back((self.cycle, line, true));
        // The message's own limit: the oldest lines go first.
        while self.lines.len() > trocar_msg::MAX_LOG_LINES {
            self.lines.pop_front();
        }
        self.changed = true;
        self.own_changed = true;
    }

    /// Takes in a window another process published (what the network
    /// put on the slot): lines of remote instances not seen yet. Anything
    /// else — this process's instances, unknown names, bytes that do not
    /// decode — is left out; the count of what was left out is returned.
    pub(crate) fn merge(&mut self, bytes: &[u8]) -> usize {
        let Ok(m) = Log::decode(bytes) else {
            self.changed = true;
            return 1;
        };
        let mut refused = 0;
        for line in m.lines {
            if !self.remote.contains(&line.source) {
                refused += 1;
                continue;
            }
            let last = self.seq.entry(line.source.clone()).or_insert(0);
            if line.seq <= *last {
                continue;
            }
            *last = line.seq;
            self.lines.push_back((self.cycle, line, false));
        }
        while self.lines.len() > trocar_msg::MAX_LOG_LINES {
            self.lines.pop_front();
        }
        // The slot now holds the peer's window: put ours back.
        self.changed = true;
        refused
    }

    /// The bus slot of the key.
    pub(crate) fn slot(&self) -> usize {
        self.slot
    }

    /// Publishes the window if it changed: the whole of it on this
    /// process's bus, and, when they changed, only this process's own
    /// lines to the network.
    pub(crate) fn publish(&mut self, bus: &mut Bus, now: u64) {
        if !self.changed {
            return;
        }
        self.changed = false;
        let own_changed = std::mem::take(&mut self.own_changed);
        let all = Log {
            time_ns: now,
            lines: self.lines.iter().map(|(_, l, _)| l.clone()).collect(),
        };
        if self.remote.is_empty() {
            bus.publish(self.slot, &all.encode());
            return;
        }
        let own = own_changed.then(|| {
            Log {
                time_ns: now,
                lines: self
                    .lines
                    .iter()
                    .filter(|(_, _, own)| *own)
                    .map(|(_, l, _)| l.clone())
                    .collect(),
            }
            .encode()
        });
        bus.publish_split(self.slot, &all.encode(), own.as_deref());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(bus: &Bus, slot: usize) -> Vec<(String, u64, String)> {
        Log::decode(bus.latest(slot).0)
            .map(|m| {
                m.lines
                    .into_iter()
                    .map(|l| (l.source, l.seq, l.text))
                    .collect()
            })
            .unwrap_or_default()
    }

    #[test]
    fn the_window_holds_this_and_the_previous_cycle() {
        let mut bus = Bus::default();
        let slot = bus.slot("trocar/w/supervisor/log");
        let mut log = PluginLog::new(slot, BTreeSet::new());
        log.start_cycle(0);
        log.add(0, "a", &[(3, "one".into())]);
        log.publish(&mut bus, 0);
        log.start_cycle(1);
        log.add(1, "b", &[(2, "two".into())]);
        log.publish(&mut bus, 1);
        assert_eq!(window(&bus, slot).len(), 2);
        log.start_cycle(2);
        log.publish(&mut bus, 2);
        assert_eq!(window(&bus, slot), vec![("b".into(), 1, "two".into())]);
        let seq = bus.latest(slot).1;
        log.publish(&mut bus, 2);
        assert_eq!(bus.latest(slot).1, seq, "nothing new: not published again");
    }

    #[test]
    fn a_chatty_step_is_cut_with_a_count() {
        let mut bus = Bus::default();
        let slot = bus.slot("k");
        let mut log = PluginLog::new(slot, BTreeSet::new());
        let lines: Vec<(u8, String)> = (0..100).map(|i| (3, format!("l{i}"))).collect();
        log.add(5, "a", &lines);
        log.publish(&mut bus, 5);
        let w = window(&bus, slot);
        assert_eq!(w.len(), LINES_PER_STEP + 1);
        assert!(w[LINES_PER_STEP].2.starts_with("68 more lines"), "{w:?}");
        assert_eq!(w[LINES_PER_STEP].1, 33);
    }

    #[test]
    fn merging_takes_remote_lines_once_and_never_speaks_for_local_ones() {
        let mut bus = Bus::default();
        let slot = bus.slot("k");
        let mut log = PluginLog::new(slot, ["far".to_string()].into());
        log.add(0, "near", &[(3, "mine".into())]);
        let peer = |seq: u64, source: &str| Log {
            time_ns: 0,
            lines: vec![LogLine {
                seq,
                time_ns: 0,
                level: LogLevel::Info,
                source: source.into(),
                text: format!("{source} {seq}"),
            }],
        };
        assert_eq!(log.merge(&peer(1, "far").encode()), 0);
        assert_eq!(
            log.merge(&peer(1, "far").encode()),
            0,
            "a repeat is no refusal"
        );
        assert_eq!(log.merge(&peer(7, "near").encode()), 1, "forged local line");
        assert_eq!(log.merge(&peer(1, "nobody").encode()), 1);
        assert_eq!(log.merge(b"garbage"), 1);
        log.publish(&mut bus, 0);
        let w = window(&bus, slot);
        assert_eq!(
            w,
            vec![
                ("near".into(), 1, "mine".into()),
                ("far".into(), 1, "far 1".into())
            ]
        );
    }
}

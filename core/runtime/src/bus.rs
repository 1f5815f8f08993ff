//! The in-process bus: one latest-value slot per key, delivered to bound
//! inputs before each step, in the workspace's deterministic order.

use std::collections::HashMap;

use trocar_plugin_api::raw;

/// A message slot of the bus.
#[derive(Debug, Clone, Default)]
struct Slot {
    bytes: Vec<u8>,
    seq: u64,
    published: u64,
}

/// The bus: keys `trocar/<workspace>/<instance>/<port>` and their latest
/// message.
#[derive(Debug, Default)]
pub struct Bus {
    index: HashMap<String, usize>,
    keys: Vec<String>,
    slots: Vec<Slot>,
    /// When recording: every publication `(slot, time, bytes)`, in order.
    recording: Option<Vec<(usize, u64, Vec<u8>)>>,
    now_ns: u64,
}

impl Bus {
    /// The slot of `key`, created on first use.
    pub fn slot(&mut self, key: &str) -> usize {
        if let Some(i) = self.index.get(key) {
            return *i;
        }
        let i = self.slots.len();
        self.index.insert(key.to_string(), i);
        self.keys.push(key.to_string());
        self.slots.push(Slot::default());
        i
    }

    /// Starts keeping a copy of every publication (replay comparisons).
    pub fn record(&mut self) {
        self.recording = Some(Vec::new());
    }

    /// Takes what was recorded: `(key, time, bytes)` in publication order.
    pub fn take_recording(&mut self) -> Vec<(String, u64, Vec<u8>)> {
        self.recording
            .take()
            .unwrap_or_default()
            .into_iter()
            .map(|(i, t, b)| (self.keys[i].clone(), t, b))
            .collect()
    }

    /// Sets the time stamped on recorded publications.
    pub fn set_time(&mut self, now_ns: u64) {
        self.now_ns = now_ns;
    }

    /// Publishes `bytes` on slot `i`.
    pub fn publish(&mut self, i: usize, bytes: &[u8]) {
        if let Some(r) = &mut self.recording {
            r.push((i, self.now_ns, bytes.to_vec()));
        }
        if let Some(s) = self.slots.get_mut(i) {
            s.bytes.clear();
            s.bytes.extend_from_slice(bytes);
            s.seq += 1;
            s.published += 1;
        }
    }

    /// The latest message on slot `i` and its sequence number (0: none yet).
    #[must_use]
    pub fn latest(&self, i: usize) -> (&[u8], u64) {
        self.slots
            .get(i)
            .map_or((&[][..], 0), |s| (s.bytes.as_slice(), s.seq))
    }

    /// Every key with how many messages were published on it.
    #[must_use]
    pub fn counts(&self) -> Vec<(String, u64)> {
        self.keys
            .iter()
            .cloned()
            .zip(self.slots.iter().map(|s| s.published))
            .collect()
    }

    /// The key of slot `i`.
    #[must_use]
    pub fn key(&self, i: usize) -> &str {
        self.keys.get(i).map_or("", String::as_str)
    }

    /// The index of `key`, if it exists.
    #[must_use]
    pub fn find(&self, key: &str) -> Option<usize> {
        self.index.get(key).copied()
    }
}

/// One port of an instance as the host sees it.
#[derive(Debug, Clone)]
enum PortSlot {
    Input {
        bus: Option<usize>,
        bytes: Vec<u8>,
        seen: u64,
        fresh: bool,
    },
    Output {
        bus: usize,
        msg_type: u8,
    },
}

/// An instance's ports: what its reads see and where its writes go.
#[derive(Debug, Clone, Default)]
pub struct Ports {
    slots: Vec<PortSlot>,
    /// Messages written this step: `(bus slot, bytes)`, the first
    /// `pending_len` in use; the buffers are reused from step to step.
    pending: Vec<(usize, Vec<u8>)>,
    pending_len: usize,
    /// Writes refused (wrong type, malformed, NaN), counted.
    pub rejected: u64,
    /// Why the last write was refused.
    pub last_rejection: Option<String>,
}

impl Ports {
    /// Adds an input port bound to bus slot `bus` (or unbound). Its type
    /// was checked against its source when the workspace was checked, and
    /// every message on the bus was validated when it was written.
    pub fn add_input(&mut self, bus: Option<usize>) {
        self.slots.push(PortSlot::Input {
            bus,
            bytes: Vec::new(),
            seen: 0,
            fresh: false,
        });
    }

    /// Adds an output port publishing on bus slot `bus`.
    pub fn add_output(&mut self, bus: usize, msg_type: u8) {
        self.slots.push(PortSlot::Output { bus, msg_type });
    }

    /// Copies the latest bound messages in, marking new ones.
    pub fn pull(&mut self, bus: &Bus) {
        for s in &mut self.slots {
            if let PortSlot::Input {
                bus: Some(b),
                bytes,
                seen,
                fresh,
                ..
            } = s
            {
                let (latest, seq) = bus.latest(*b);
                *fresh = seq > *seen;
                if *fresh {
                    bytes.clear();
                    bytes.extend_from_slice(latest);
                    *seen = seq;
                }
            }
        }
    }

    /// Publishes what the last step wrote, in the order written.
    pub fn push(&mut self, bus: &mut Bus) {
        for (b, bytes) in &self.pending[..self.pending_len] {
            bus.publish(*b, bytes);
        }
        self.pending_len = 0;
    }

    /// [`Ports::push`], also handing each message to `forward` (a network
    /// bus) with its slot.
    pub fn push_forward(&mut self, bus: &mut Bus, forward: &mut dyn FnMut(&str, &[u8])) {
        for (b, bytes) in &self.pending[..self.pending_len] {
            bus.publish(*b, bytes);
            forward(bus.key(*b), bytes);
        }
        self.pending_len = 0;
    }

    /// Forgets what a failed step wrote.
    pub fn discard(&mut self) {
        self.pending_len = 0;
    }

    /// The `read` callback: a code and the bytes.
    pub(crate) fn read(&self, port: usize) -> (i32, Option<&[u8]>) {
        match self.slots.get(port) {
            Some(PortSlot::Input {
                seen, fresh, bytes, ..
            }) => {
                if *seen == 0 {
                    (raw::READ_NONE, None)
                } else if *fresh {
                    (raw::READ_NEW, Some(bytes))
                } else {
                    (raw::READ_SAME, Some(bytes))
                }
            }
            _ => (raw::ERR_BAD_PORT, None),
        }
    }

    /// The `write` callback: validates and queues.
    pub(crate) fn write(&mut self, port: usize, bytes: &[u8]) -> i32 {
        let Some(PortSlot::Output { bus, msg_type }) = self.slots.get(port) else {
            self.rejected += 1;
            self.last_rejection = Some(format!("port {port} is not an output"));
            return raw::ERR_BAD_PORT;
        };
        match trocar_msg::validate(bytes) {
            Ok(t) if *msg_type == raw::MSG_ANY || t == *msg_type => {
                let bus = *bus;
                if self.pending_len == self.pending.len() {
                    self.pending.push((bus, Vec::with_capacity(bytes.len())));
                }
                let (b, buf) = &mut self.pending[self.pending_len];
                *b = bus;
                buf.clear();
                buf.extend_from_slice(bytes);
                self.pending_len += 1;
                0
            }
            Ok(t) => {
                self.rejected += 1;
                self.last_rejection = Some(format!(
                    "port {port} carries {}, not {}",
                    trocar_msg::type_name(*msg_type),
                    trocar_msg::type_name(t)
                ));
                raw::ERR_BAD_MESSAGE
            }
            Err(e) => {
                self.rejected += 1;
                self.last_rejection = Some(format!("port {port}: {e}"));
                raw::ERR_BAD_MESSAGE
            }
        }
    }
}

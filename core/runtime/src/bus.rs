//! The in-process bus: one latest-value slot per key, delivered to bound
//! inputs before each step, in the graph's order.
//!
//! Two things attach here and nowhere else: the delayed copies that feedback
//! edges read (what a key carried at the end of the previous cycle), and the
//! network ([`Remote`]): every publication on a key this process owns is also
//! sent there, and what arrives for the keys it reads is validated and put
//! on the bus at the start of a cycle.

use std::collections::HashMap;

use trocar_plugin_api::raw;

use crate::net::Network;
pub use crate::net::{Incoming, Link, Received, Remote, Source};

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
    /// Feedback copies: `(source slot, copy slot, source seq copied)`.
    delayed: Vec<(usize, usize, u64)>,
    /// When recording: every publication `(slot, time, bytes)`, in order.
    recording: Option<Vec<(usize, u64, Vec<u8>)>>,
    now_ns: u64,
    net: Option<Network>,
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

    /// The slot of the previous-cycle copy of `key` (a feedback edge reads
    /// it): updated by [`Bus::latch`] at the start of every cycle.
    pub fn delayed(&mut self, key: &str) -> usize {
        let src = self.slot(key);
        if let Some((_, copy, _)) = self.delayed.iter().find(|(s, _, _)| *s == src) {
            return *copy;
        }
        // A key no port can name (`#` is not allowed in names).
        let copy = self.slot(&format!("{key}#previous"));
        self.delayed.push((src, copy, 0));
        copy
    }

    /// Copies what every delayed key carries now into its copy: what the
    /// feedback edges read during the coming cycle.
    pub fn latch(&mut self) {
        for (src, copy, seen) in &mut self.delayed {
            if self.slots[*src].seq <= *seen {
                continue;
            }
            // Copy in place (no allocation once the copy's buffer is warm):
            // the two slots are distinct, borrowed through one split.
            let (s, c) = if *src < *copy {
                let (lo, hi) = self.slots.split_at_mut(*copy);
                (&lo[*src], &mut hi[0])
            } else {
                let (lo, hi) = self.slots.split_at_mut(*src);
                (&hi[0], &mut lo[*copy])
            };
            *seen = s.seq;
            c.bytes.clear();
            c.bytes.extend_from_slice(&s.bytes);
            c.seq += 1;
        }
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

    /// Publishes `bytes` on slot `i` (and on the network when this process
    /// owns the key).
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
        if let Some(n) = &mut self.net
            && let Some(key) = self.keys.get(i)
        {
            n.send(i, key, bytes);
        }
    }

    /// Publishes `local` on slot `i` for this process's readers and sends
    /// `remote`, if any, to the network instead (a key whose message this
    /// process merges from several: see `plugin_log`).
    pub fn publish_split(&mut self, i: usize, local: &[u8], remote: Option<&[u8]>) {
        let net = self.net.take();
        self.publish(i, local);
        self.net = net;
        if let Some(n) = &mut self.net
            && let Some(key) = self.keys.get(i)
            && let Some(remote) = remote
        {
            n.send(i, key, remote);
        }
    }

    /// Connects the network: publications on the link's keys are sent to
    /// it, each in its envelope, and its subscriptions are read from it.
    pub fn attach(&mut self, remote: Box<dyn Remote>, link: &Link) {
        let net = Network::new(remote, link, |key| self.slot(key));
        self.net = Some(net);
    }

    /// Takes in what the network brought (see [`crate::net`]): the newest
    /// accepted message of each key is put on the bus; anything else is
    /// dropped or superseded and counted.
    pub fn receive(&mut self) -> Received {
        let Some(n) = &mut self.net else {
            return Received::default();
        };
        let (out, accepted) = n.take();
        // What arrived is never sent back out (a key this process both
        // sends and reads, `supervisor/log`, would echo).
        let net = self.net.take();
        for (slot, bytes) in accepted {
            self.publish(slot, &bytes);
        }
        self.net = net;
        out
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
            .filter(|(k, _)| !k.ends_with("#previous"))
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

/// A write the host refused, the first of its port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The port, by name (or by number when the plugin has no such port).
    pub port: String,
    /// Why, in words.
    pub reason: String,
}

/// An instance's ports: what its reads see and where its writes go.
#[derive(Debug, Clone, Default)]
pub struct Ports {
    slots: Vec<PortSlot>,
    names: Vec<String>,
    /// Messages written this step: `(bus slot, bytes)`, the first
    /// `pending_len` in use; the buffers are reused from step to step.
    pending: Vec<(usize, Vec<u8>)>,
    pending_len: usize,
    /// Writes refused (wrong type, malformed, NaN, no such port), counted.
    pub rejected: u64,
    /// Port numbers with a refused write so far, and their labels.
    refused_at: Vec<usize>,
    refused_ports: Vec<String>,
    /// The first refusal of each port, not yet reported.
    new_refusals: Vec<Refusal>,
}

impl Ports {
    /// Adds an input port `name` bound to bus slot `bus` (or unbound). Its
    /// type was checked against its source when the workspace was checked,
    /// and every message on the bus was validated when it was written.
    pub fn add_input(&mut self, name: &str, bus: Option<usize>) {
        self.names.push(name.to_string());
        self.slots.push(PortSlot::Input {
            bus,
            bytes: Vec::new(),
            seen: 0,
            fresh: false,
        });
    }

    /// Adds an output port `name` publishing on bus slot `bus`.
    pub fn add_output(&mut self, name: &str, bus: usize, msg_type: u8) {
        self.names.push(name.to_string());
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

    /// Forgets what a failed step wrote.
    pub fn discard(&mut self) {
        self.pending_len = 0;
    }

    /// The first refusal of each port since the last call.
    pub fn take_refusals(&mut self) -> Vec<Refusal> {
        std::mem::take(&mut self.new_refusals)
    }

    /// Every port with a refused write.
    #[must_use]
    pub fn refused_ports(&self) -> &[String] {
        &self.refused_ports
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

    /// Counts a refused write on `port`; the first of each port is kept,
    /// with its label and `reason()` (only then formatted: a plugin that
    /// floods a wrong port costs a count, not a string per write).
    fn refuse(&mut self, port: usize, code: i32, reason: impl FnOnce(&Self) -> String) -> i32 {
        self.rejected += 1;
        if !self.refused_at.contains(&port) {
            self.refused_at.push(port);
            let label = self
                .names
                .get(port)
                .map_or_else(|| format!("port {port}"), |n| format!("`{n}`"));
            let reason = reason(self);
            self.refused_ports.push(label.clone());
            self.new_refusals.push(Refusal {
                port: label,
                reason,
            });
        }
        code
    }

    /// The `write` callback: validates and queues.
    pub(crate) fn write(&mut self, port: usize, bytes: &[u8]) -> i32 {
        let (bus, msg_type) = match self.slots.get(port) {
            Some(PortSlot::Output { bus, msg_type }) => (*bus, *msg_type),
            Some(PortSlot::Input { .. }) => {
                return self.refuse(port, raw::ERR_BAD_PORT, |_| {
                    format!(
                        "port {port} is an input; the plugin wrote to it as if it were an output"
                    )
                });
            }
            None => {
                return self.refuse(port, raw::ERR_BAD_PORT, |p| {
                    let outputs: Vec<String> = p
                        .slots
                        .iter()
                        .zip(&p.names)
                        .enumerate()
                        .filter(|(_, (s, _))| matches!(s, PortSlot::Output { .. }))
                        .map(|(i, (_, n))| format!("{i} `{n}`"))
                        .collect();
                    format!(
                        "the plugin declares no port {port} (its outputs: {})",
                        if outputs.is_empty() {
                            "none".to_string()
                        } else {
                            outputs.join(", ")
                        }
                    )
                });
            }
        };
        match trocar_msg::validate(bytes) {
            Ok(t) if msg_type == raw::MSG_ANY || t == msg_type => {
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
            Ok(t) => self.refuse(port, raw::ERR_BAD_MESSAGE, |_| {
                format!(
                    "it carries {}, the plugin wrote a {}",
                    trocar_msg::type_name(msg_type),
                    trocar_msg::type_name(t)
                )
            }),
            Err(e) => self.refuse(port, raw::ERR_BAD_MESSAGE, |_| {
                format!("malformed message: {e}")
            }),
        }
    }
}

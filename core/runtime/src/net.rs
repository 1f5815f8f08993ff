//! Where the network attaches to the bus: what this process sends (each
//! publication in an [`Envelope`]: its node and instance, its epoch and a
//! per-key sequence number, its send time) and what it accepts.
//!
//! A message from the network reaches the bus only if it is a valid message
//! of the key's type, in a valid envelope, sent by the source the workspace
//! binds to the key (the instance that owns it, on its node), newer than
//! the last one accepted from that source (no replay, no reordering), and
//! sent within the workspace's `max_age_ms` of the receiver's clock. Of
//! what passes, only the newest message per key and cycle is put on the
//! bus: a flood is counted, not obeyed. Everything else is dropped and
//! counted with its reason.

use std::collections::{BTreeMap, HashMap};

use trocar_msg::Envelope;
use trocar_plugin_api::raw;

/// The most senders remembered per key (a key bound to one source has
/// one; orders from outside have a few).
const MAX_SENDERS: usize = 256;

/// A message as the network delivers it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incoming {
    /// Its key.
    pub key: String,
    /// The message's bytes (docs/wire-format.md).
    pub bytes: Vec<u8>,
    /// The envelope's bytes, if it came with one ([`Envelope::encode`]).
    pub envelope: Option<Vec<u8>>,
}

/// A network bus as the runtime sees it (the Zenoh bridge implements it).
pub trait Remote {
    /// Sends a local publication to the other processes, with its envelope.
    fn publish(&mut self, key: &str, bytes: &[u8], envelope: &[u8]);
    /// Appends what arrived since the last call.
    fn poll(&mut self, out: &mut Vec<Incoming>);
    /// Appends the liveliness changes since the last call: `(instance,
    /// alive)` for the instances of `NodePlan::watch`.
    fn liveliness(&mut self, out: &mut Vec<(String, bool)>);
    /// The clock envelopes are stamped and judged by, ns since the Unix
    /// epoch (a test double on the simulated clock returns that).
    fn now_ns(&self) -> u64 {
        wall_ns()
    }
}

impl std::fmt::Debug for dyn Remote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Remote")
    }
}

/// Now, ns since the Unix epoch (0 if the clock is before it).
#[must_use]
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Who publishes on a key: an instance on its node.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Source {
    /// The node (empty when the workspace places no instance).
    pub node: String,
    /// The instance (`supervisor` for a supervisor's outputs).
    pub instance: String,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.node.is_empty() {
            write!(f, "`{}`", self.instance)
        } else {
            write!(f, "`{}` on node `{}`", self.instance, self.node)
        }
    }
}

/// How this process talks to the network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Link {
    /// Keys this process publishes, each with the source it sends as.
    pub publish: BTreeMap<String, Source>,
    /// Keys it reads: the message type each must carry and the source the
    /// workspace binds (`None`: any sender, e.g. orders from outside, whose
    /// credentials the network's access control checks).
    pub subscribe: BTreeMap<String, (u8, Option<Source>)>,
    /// Messages sent longer ago than this are dropped, ns.
    pub max_age_ns: u64,
}

/// What the network brought in one cycle.
#[derive(Debug, Default)]
pub struct Received {
    /// Messages validated and put on the bus.
    pub accepted: u64,
    /// Messages that passed but were not the newest of their key in this
    /// cycle (a sender faster than the receiver, or a flood).
    pub superseded: u64,
    /// Messages dropped: `(key, reason)`.
    pub dropped: Vec<(String, String)>,
    /// Liveliness changes: `(instance, alive)`.
    pub liveliness: Vec<(String, bool)>,
}

#[derive(Debug)]
struct Outgoing {
    envelope: Envelope,
}

#[derive(Debug)]
struct Reader {
    slot: usize,
    want: u8,
    from: Option<Source>,
    /// Per sender (`node/instance`): the epoch and sequence number last
    /// accepted.
    last: HashMap<String, (u64, u64)>,
}

/// The network side of the bus.
#[derive(Debug)]
pub(crate) struct Network {
    remote: Box<dyn Remote>,
    /// Per bus slot: how it is sent, when this process publishes it.
    forward: Vec<Option<Outgoing>>,
    incoming: HashMap<String, Reader>,
    max_age_ns: u64,
}

impl Network {
    /// `slot` gives (creating it if needed) the bus slot of a key.
    pub(crate) fn new(
        remote: Box<dyn Remote>,
        link: &Link,
        mut slot: impl FnMut(&str) -> usize,
    ) -> Self {
        let epoch_ns = remote.now_ns();
        let mut forward = Vec::new();
        for (key, src) in &link.publish {
            let i = slot(key);
            if forward.len() <= i {
                forward.resize_with(i + 1, || None);
            }
            forward[i] = Some(Outgoing {
                envelope: Envelope {
                    node: src.node.clone(),
                    instance: src.instance.clone(),
                    epoch_ns,
                    seq: 0,
                    sent_ns: 0,
                },
            });
        }
        let incoming = link
            .subscribe
            .iter()
            .map(|(key, (want, from))| {
                (
                    key.clone(),
                    Reader {
                        slot: slot(key),
                        want: *want,
                        from: from.clone(),
                        last: HashMap::new(),
                    },
                )
            })
            .collect();
        Self {
            remote,
            forward,
            incoming,
            max_age_ns: link.max_age_ns,
        }
    }

    /// Sends slot `i`'s publication if this process owns its key.
    pub(crate) fn send(&mut self, i: usize, key: &str, bytes: &[u8]) {
        let Some(Some(o)) = self.forward.get_mut(i) else {
            return;
        };
        o.envelope.seq += 1;
        o.envelope.sent_ns = self.remote.now_ns();
        let env = o.envelope.encode();
        self.remote.publish(key, bytes, &env);
    }

    /// What arrived, judged: the newest accepted message per slot.
    pub(crate) fn take(&mut self) -> (Received, Vec<(usize, Vec<u8>)>) {
        let mut out = Received::default();
        let mut got = Vec::new();
        self.remote.poll(&mut got);
        self.remote.liveliness(&mut out.liveliness);
        let now = self.remote.now_ns();
        let mut newest: BTreeMap<usize, Vec<u8>> = BTreeMap::new();
        for m in got {
            let Some(r) = self.incoming.get_mut(&m.key) else {
                continue;
            };
            match judge(r, &m, now, self.max_age_ns) {
                Ok(()) => {
                    out.accepted += 1;
                    if newest.insert(r.slot, m.bytes).is_some() {
                        out.accepted -= 1;
                        out.superseded += 1;
                    }
                }
                Err(why) => out.dropped.push((m.key, why)),
            }
        }
        (out, newest.into_iter().collect())
    }
}

/// Accepts `m` (recording its sequence number) or says why not.
fn judge(r: &mut Reader, m: &Incoming, now: u64, max_age: u64) -> Result<(), String> {
    match trocar_msg::validate(&m.bytes) {
        Ok(t) if r.want == raw::MSG_ANY || t == r.want => {}
        Ok(t) => {
            return Err(format!(
                "carries {}, not {}",
                trocar_msg::type_name(t),
                trocar_msg::type_name(r.want)
            ));
        }
        Err(e) => return Err(e.to_string()),
    }
    let Some(env) = &m.envelope else {
        return Err(
            "no envelope (sender, sequence number, time): every publication carries one (docs/wire-format.md)"
                .into(),
        );
    };
    let env = Envelope::decode(env).map_err(|e| format!("bad envelope: {e}"))?;
    if let Some(src) = &r.from
        && (src.node != env.node || src.instance != env.instance)
    {
        return Err(format!(
            "sent as `{}`, but the workspace binds this key to {src}",
            env.who()
        ));
    }
    #[allow(clippy::cast_precision_loss, reason = "a message")]
    let ms = |ns: u64| ns as f64 * 1e-6;
    if env.sent_ns.saturating_add(max_age) < now {
        return Err(format!(
            "stale: sent {:.1} ms ago (max_age_ms = {:.0})",
            ms(now - env.sent_ns),
            ms(max_age)
        ));
    }
    if env.sent_ns > now.saturating_add(max_age) {
        return Err(format!(
            "sent {:.1} ms in the future: are the machines' clocks synchronised?",
            ms(env.sent_ns - now)
        ));
    }
    if env.epoch_ns > env.sent_ns {
        return Err("bad envelope: its sender started after sending it".into());
    }
    let who = env.who();
    if r.last.len() >= MAX_SENDERS && !r.last.contains_key(&who) {
        return Err(format!(
            "from `{who}`: this key has heard from {MAX_SENDERS} senders already"
        ));
    }
    if let Some(&(epoch, seq)) = r.last.get(&who) {
        if env.epoch_ns < epoch {
            return Err(format!(
                "from an earlier run of `{who}` (replayed?): its current run started {:.1} ms later",
                ms(epoch - env.epoch_ns)
            ));
        }
        if env.epoch_ns == epoch && env.seq <= seq {
            return Err(format!(
                "replayed or out of order: sequence number {} after {seq}",
                env.seq
            ));
        }
    }
    r.last.insert(who, (env.epoch_ns, env.seq));
    Ok(())
}

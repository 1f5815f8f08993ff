//! The envelope every message carries on the network (a Zenoh attachment):
//! who sent it (node and instance), which run of that sender (its epoch),
//! its per-key sequence number and when it was sent. A receiver accepts a
//! key's messages only from the source the workspace binds to that key,
//! newest first: an older epoch, a sequence number already seen, or a send
//! time too far from its own clock is dropped and counted.

use crate::{DecodeError, Reader, put_str};

/// The first byte of an envelope (its version).
pub const ENVELOPE_VERSION: u8 = 1;

/// Who sent a message, and when, in which order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Envelope {
    /// The sender's node (empty when the workspace places no instance).
    pub node: String,
    /// The sending instance (`supervisor` for a supervisor's outputs; a
    /// program's name for orders from outside, e.g. `trocar safety`).
    pub instance: String,
    /// When the sending process started, ns since the Unix epoch: a
    /// restarted sender starts a new epoch, and its sequence numbers again.
    pub epoch_ns: u64,
    /// The message's number on its key in this epoch, from 1.
    pub seq: u64,
    /// When it was sent, ns since the Unix epoch on the sender's clock
    /// (on the simulated clock: simulated time).
    pub sent_ns: u64,
}

impl Envelope {
    /// The envelope's bytes: version, epoch, seq, sent (u64 LE each), node
    /// and instance (u16 length + UTF-8 each).
    #[must_use]
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(29 + self.node.len() + self.instance.len());
        out.push(ENVELOPE_VERSION);
        out.extend_from_slice(&self.epoch_ns.to_le_bytes());
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&self.sent_ns.to_le_bytes());
        put_str(&mut out, &self.node);
        put_str(&mut out, &self.instance);
        out
    }

    /// Reads an envelope.
    ///
    /// # Errors
    /// An unknown version, too few bytes, trailing bytes, or names that
    /// are not UTF-8.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader { bytes, pos: 0 };
        let v = r.u8()?;
        if v != ENVELOPE_VERSION {
            return Err(DecodeError::InvalidValue {
                field: "envelope version",
                value: u64::from(v),
            });
        }
        let e = Self {
            epoch_ns: r.u64()?,
            seq: r.u64()?,
            sent_ns: r.u64()?,
            node: r.str("node")?,
            instance: r.str("instance")?,
        };
        if r.pos != bytes.len() {
            return Err(DecodeError::BadLength(format!(
                "envelope: {} bytes after its end",
                bytes.len() - r.pos
            )));
        }
        Ok(e)
    }

    /// `node/instance`, for messages to people.
    #[must_use]
    pub fn who(&self) -> String {
        if self.node.is_empty() {
            self.instance.clone()
        } else {
            format!("{}/{}", self.node, self.instance)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let e = Envelope {
            node: "controller".into(),
            instance: "camera_controller".into(),
            epoch_ns: 1_700_000_000_000_000_000,
            seq: 42,
            sent_ns: 1_700_000_000_100_000_000,
        };
        let b = e.encode();
        assert_eq!(Envelope::decode(&b), Ok(e.clone()));
        assert_eq!(b.len(), 25 + 2 + 10 + 2 + 17);
        let mut longer = b.clone();
        longer.push(0);
        assert!(Envelope::decode(&longer).is_err());
        assert!(Envelope::decode(&b[..b.len() - 1]).is_err());
        let mut v2 = b;
        v2[0] = 2;
        assert!(Envelope::decode(&v2).is_err());
        assert_eq!(e.who(), "controller/camera_controller");
    }
}

//! The 58-byte OpenIGTLink header, the v2/v3 extended header and the
//! metadata: big-endian, written field by field (the format is a fixed
//! C struct; a serialisation crate would add nothing but a dependency).

use crate::{Error, Result};

/// Header size, bytes.
pub const HEADER_SIZE: usize = 58;
/// The v2/v3 extended header's size, bytes.
pub const EXTENDED_HEADER_SIZE: usize = 12;

/// OpenIGTLink's CRC-64: ECMA-182, as the standard's `igtl_util` computes
/// it (polynomial 0x42F0E1EBA9EA3693, no reflection, init and xor-out 0).
pub const CRC64: crc::Crc<u64> = crc::Crc::<u64>::new(&crc::CRC_64_ECMA_182);

/// The header of one message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// 1 (no extended header), 2 (extended header and metadata: the
    /// protocol's versions 2 and 3).
    pub version: u16,
    /// The message type, e.g. `TRANSFORM` (at most 12 bytes).
    pub type_name: String,
    /// The device name, e.g. `StylusToTracker` (at most 20 bytes).
    pub device: String,
    /// Timestamp: whole seconds since the Unix epoch, and the fraction as
    /// a 32-bit binary fraction.
    pub timestamp: (u32, u32),
    /// The body's size, bytes.
    pub body_size: u64,
    /// The body's CRC-64.
    pub crc: u64,
}

/// A NUL-padded fixed-size field as text (up to the first NUL).
fn text_field(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn fixed<const N: usize>(s: &str, what: &str) -> Result<[u8; N]> {
    let b = s.as_bytes();
    if b.len() > N {
        return Err(Error::Invalid(format!(
            "{what} \"{s}\" is {} bytes; OpenIGTLink allows at most {N}",
            b.len()
        )));
    }
    let mut out = [0u8; N];
    out[..b.len()].copy_from_slice(b);
    Ok(out)
}

impl Header {
    /// The timestamp in seconds.
    #[must_use]
    pub fn seconds(&self) -> f64 {
        f64::from(self.timestamp.0) + f64::from(self.timestamp.1) / 4_294_967_296.0
    }

    /// The 32-bit fraction of `s` seconds' fractional part.
    #[must_use]
    pub fn timestamp_of(s: f64) -> (u32, u32) {
        if !(s.is_finite() && s >= 0.0) {
            return (0, 0);
        }
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "clamped to u32's range"
        )]
        let whole = s.floor().min(f64::from(u32::MAX)) as u32;
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "a fraction in [0, 1) times 2^32"
        )]
        let frac = ((s - f64::from(whole)) * 4_294_967_296.0).min(4_294_967_295.0) as u32;
        (whole, frac)
    }

    /// The 58 bytes.
    ///
    /// # Errors
    /// A type or device name too long for its field.
    pub fn encode(&self) -> Result<[u8; HEADER_SIZE]> {
        let mut h = [0u8; HEADER_SIZE];
        h[0..2].copy_from_slice(&self.version.to_be_bytes());
        h[2..14].copy_from_slice(&fixed::<12>(&self.type_name, "message type")?);
        h[14..34].copy_from_slice(&fixed::<20>(&self.device, "device name")?);
        h[34..38].copy_from_slice(&self.timestamp.0.to_be_bytes());
        h[38..42].copy_from_slice(&self.timestamp.1.to_be_bytes());
        h[42..50].copy_from_slice(&self.body_size.to_be_bytes());
        h[50..58].copy_from_slice(&self.crc.to_be_bytes());
        Ok(h)
    }

    /// Parses 58 bytes. The version is checked (1 or 2, else the stream
    /// cannot be trusted), not the body.
    ///
    /// # Errors
    /// [`Error::Refused`] for an unknown version.
    pub fn decode(h: &[u8; HEADER_SIZE]) -> Result<Self> {
        let u16_at = |i: usize| u16::from_be_bytes([h[i], h[i + 1]]);
        let u32_at = |i: usize| u32::from_be_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        let u64_at = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&h[i..i + 8]);
            u64::from_be_bytes(b)
        };
        let version = u16_at(0);
        if !(1..=2).contains(&version) {
            return Err(Error::Refused(format!(
                "header version {version}: OpenIGTLink headers are version 1 or 2 (the protocol's v3 uses header version 2)"
            )));
        }
        Ok(Self {
            version,
            type_name: text_field(&h[2..14]),
            device: text_field(&h[14..34]),
            timestamp: (u32_at(34), u32_at(38)),
            body_size: u64_at(42),
            crc: u64_at(50),
        })
    }
}

/// A v2/v3 body split into its parts: the content and the metadata
/// (`(key, value encoding, value)` in the order sent).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Body {
    /// The message id of the extended header.
    pub message_id: u32,
    /// The content (the message type's own bytes).
    pub content: Vec<u8>,
    /// The metadata (MIBenum encodings: 3 US-ASCII, 106 UTF-8).
    pub metadata: Vec<(String, u16, Vec<u8>)>,
}

fn short(what: &str, need: usize, have: usize) -> Error {
    Error::Refused(format!("{what}: needs {need} bytes, the body has {have}"))
}

impl Body {
    /// Splits a body of a header of `version`.
    ///
    /// # Errors
    /// [`Error::Refused`]: sizes that do not fit the body.
    pub fn split(version: u16, body: &[u8]) -> Result<Self> {
        if version < 2 {
            return Ok(Self {
                content: body.to_vec(),
                ..Self::default()
            });
        }
        if body.len() < EXTENDED_HEADER_SIZE {
            return Err(short(
                "the extended header",
                EXTENDED_HEADER_SIZE,
                body.len(),
            ));
        }
        let ext = usize::from(u16::from_be_bytes([body[0], body[1]]));
        let meta_header = usize::from(u16::from_be_bytes([body[2], body[3]]));
        let meta_size = u32::from_be_bytes([body[4], body[5], body[6], body[7]]) as usize;
        let message_id = u32::from_be_bytes([body[8], body[9], body[10], body[11]]);
        let meta = meta_header
            .checked_add(meta_size)
            .ok_or_else(|| short("the metadata", usize::MAX, body.len()))?;
        if ext < EXTENDED_HEADER_SIZE || ext.saturating_add(meta) > body.len() {
            return Err(short(
                "the extended header and metadata",
                ext.saturating_add(meta),
                body.len(),
            ));
        }
        let content = body[ext..body.len() - meta].to_vec();
        let m = &body[body.len() - meta..];
        let mut metadata = Vec::new();
        if meta > 0 {
            if m.len() < 2 {
                return Err(short("the metadata header", 2, m.len()));
            }
            let n = usize::from(u16::from_be_bytes([m[0], m[1]]));
            if 2 + 8 * n > meta_header {
                return Err(short("the metadata index", 2 + 8 * n, meta_header));
            }
            let mut at = meta_header;
            for i in 0..n {
                let e = &m[2 + 8 * i..10 + 8 * i];
                let key = usize::from(u16::from_be_bytes([e[0], e[1]]));
                let enc = u16::from_be_bytes([e[2], e[3]]);
                let value = u32::from_be_bytes([e[4], e[5], e[6], e[7]]) as usize;
                let end = at.saturating_add(key).saturating_add(value);
                if end > m.len() {
                    return Err(short("a metadata entry", end, m.len()));
                }
                metadata.push((
                    String::from_utf8_lossy(&m[at..at + key]).into_owned(),
                    enc,
                    m[at + key..end].to_vec(),
                ));
                at = end;
            }
        }
        Ok(Self {
            message_id,
            content,
            metadata,
        })
    }

    /// The body bytes for a header of `version` (v1: the content only, the
    /// metadata dropped).
    ///
    /// # Errors
    /// A metadata key or value too long for its size field.
    pub fn join(&self, version: u16) -> Result<Vec<u8>> {
        if version < 2 {
            return Ok(self.content.clone());
        }
        let mut index = Vec::new();
        let mut values = Vec::new();
        let n = u16::try_from(self.metadata.len())
            .map_err(|_| Error::Invalid("more than 65535 metadata entries".into()))?;
        index.extend_from_slice(&n.to_be_bytes());
        for (k, enc, v) in &self.metadata {
            let kl = u16::try_from(k.len())
                .map_err(|_| Error::Invalid(format!("metadata key \"{k}\" is over 65535 bytes")))?;
            let vl = u32::try_from(v.len())
                .map_err(|_| Error::Invalid(format!("metadata value of \"{k}\" is over 4 GiB")))?;
            index.extend_from_slice(&kl.to_be_bytes());
            index.extend_from_slice(&enc.to_be_bytes());
            index.extend_from_slice(&vl.to_be_bytes());
            values.extend_from_slice(k.as_bytes());
            values.extend_from_slice(v);
        }
        let ih = u16::try_from(index.len())
            .map_err(|_| Error::Invalid("the metadata index is over 65535 bytes".into()))?;
        let vs = u32::try_from(values.len())
            .map_err(|_| Error::Invalid("the metadata is over 4 GiB".into()))?;
        let mut out = Vec::with_capacity(
            EXTENDED_HEADER_SIZE + self.content.len() + index.len() + values.len(),
        );
        #[allow(clippy::cast_possible_truncation, reason = "12")]
        out.extend_from_slice(&(EXTENDED_HEADER_SIZE as u16).to_be_bytes());
        out.extend_from_slice(&ih.to_be_bytes());
        out.extend_from_slice(&vs.to_be_bytes());
        out.extend_from_slice(&self.message_id.to_be_bytes());
        out.extend_from_slice(&self.content);
        out.extend_from_slice(&index);
        out.extend_from_slice(&values);
        Ok(out)
    }
}

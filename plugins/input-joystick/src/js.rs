//! The Linux joystick API's event stream (`linux/joystick.h`): 8-byte
//! records `{ u32 time_ms; i16 value; u8 type; u8 number }`, little-endian
//! on every Linux target trocar runs on; `type` is 1 (button) or 2 (axis),
//! with 0x80 set on the synthetic INIT events the driver sends at open.

/// One decoded event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsEvent {
    /// Driver time, ms.
    pub time_ms: u32,
    /// Axis position (−32767…32767) or button state (0/1).
    pub value: i16,
    /// Button or axis.
    pub kind: JsKind,
    /// Axis or button number.
    pub number: u8,
    /// A synthetic event describing the initial state.
    pub init: bool,
}

/// What moved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsKind {
    /// A button.
    Button,
    /// An axis.
    Axis,
}

/// The record size.
pub const EVENT_LEN: usize = 8;

/// Decodes one record; `None` for an unknown type (counted by the caller,
/// never fatal).
#[must_use]
pub fn decode(b: &[u8; EVENT_LEN]) -> Option<JsEvent> {
    let time_ms = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let value = i16::from_le_bytes([b[4], b[5]]);
    let init = b[6] & 0x80 != 0;
    let kind = match b[6] & 0x7f {
        1 => JsKind::Button,
        2 => JsKind::Axis,
        _ => return None,
    };
    Some(JsEvent {
        time_ms,
        value,
        kind,
        number: b[7],
        init,
    })
}

/// Encodes an event (for recordings and tests).
#[must_use]
pub fn encode(e: &JsEvent) -> [u8; EVENT_LEN] {
    let t = e.time_ms.to_le_bytes();
    let v = e.value.to_le_bytes();
    let ty = match e.kind {
        JsKind::Button => 1,
        JsKind::Axis => 2,
    } | if e.init { 0x80 } else { 0 };
    [t[0], t[1], t[2], t[3], v[0], v[1], ty, e.number]
}

/// Splits a byte stream into events: `(events, unknown records, trailing
/// bytes that do not make a whole record)`.
#[must_use]
pub fn decode_stream(bytes: &[u8]) -> (Vec<JsEvent>, usize, usize) {
    let mut out = Vec::with_capacity(bytes.len() / EVENT_LEN);
    let mut unknown = 0;
    let chunks = bytes.chunks_exact(EVENT_LEN);
    let rest = chunks.remainder().len();
    for c in chunks {
        let mut a = [0u8; EVENT_LEN];
        a.copy_from_slice(c);
        match decode(&a) {
            Some(e) => out.push(e),
            None => unknown += 1,
        }
    }
    (out, unknown, rest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_malformed_bytes() {
        let e = JsEvent {
            time_ms: 0x0102_0304,
            value: -12345,
            kind: JsKind::Axis,
            number: 3,
            init: true,
        };
        let b = encode(&e);
        assert_eq!(b[6], 0x82, "axis | INIT");
        assert_eq!(decode(&b), Some(e));
        let mut stream = b.to_vec();
        stream.extend_from_slice(&[0, 0, 0, 0, 1, 0, 0x05, 0]); // unknown type
        stream.extend_from_slice(&encode(&JsEvent {
            init: false,
            kind: JsKind::Button,
            value: 1,
            ..e
        }));
        stream.extend_from_slice(&[0xff, 0xff, 0xff]); // a truncated record
        let (events, unknown, rest) = decode_stream(&stream);
        assert_eq!((events.len(), unknown, rest), (2, 1, 3));
        assert_eq!(events[1].kind, JsKind::Button);
        // Any bytes at all: no panic, every whole record accounted for.
        let noise: Vec<u8> = (0..1000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13).to_le_bytes()[0])
            .collect();
        let (events, unknown, rest) = decode_stream(&noise);
        assert_eq!(events.len() + unknown, 1000 / EVENT_LEN);
        assert_eq!(rest, 1000 % EVENT_LEN);
    }
}

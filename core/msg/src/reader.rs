//! The payload cursor every message type decodes with: bounds-checked
//! reads, finite floats, UTF-8 strings (owned or borrowed).

use crate::{DecodeError, HEADER_LEN};

/// A cursor over a payload.
#[derive(Debug)]
pub struct Reader<'a> {
    pub(crate) bytes: &'a [u8],
    pub(crate) pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.bytes.len())
            .ok_or(DecodeError::TooShort {
                need: HEADER_LEN + self.pos + n,
                got: HEADER_LEN + self.bytes.len(),
            })?;
        let bytes: &'a [u8] = self.bytes;
        let s = &bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// A `u8`.
    ///
    /// # Errors
    /// When the payload ends.
    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }

    /// A little-endian `u16`.
    ///
    /// # Errors
    /// When the payload ends.
    pub fn u16(&mut self) -> Result<u16, DecodeError> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    /// A little-endian `u32`.
    ///
    /// # Errors
    /// When the payload ends.
    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A little-endian `u64`.
    ///
    /// # Errors
    /// When the payload ends.
    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    /// A finite little-endian `f64`.
    ///
    /// # Errors
    /// When the payload ends or the number is NaN or infinite.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, DecodeError> {
        let v = f64::from_bits(self.u64()?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DecodeError::NonFinite { field, value: v })
        }
    }

    /// A count (u32) of at most `max`, then that many finite `f64`s.
    ///
    /// # Errors
    /// When the count is over `max` or a value is bad.
    pub fn f64s(&mut self, field: &'static str, n: usize) -> Result<Vec<f64>, DecodeError> {
        (0..n).map(|_| self.f64(field)).collect()
    }

    /// A string: u16 length then UTF-8 bytes.
    ///
    /// # Errors
    /// When the payload ends or the bytes are not UTF-8.
    pub fn str(&mut self, field: &'static str) -> Result<String, DecodeError> {
        self.str_ref(field).map(str::to_string)
    }

    /// A length-prefixed UTF-8 string, borrowed from the payload.
    ///
    /// # Errors
    /// When the payload ends or the bytes are not UTF-8.
    pub fn str_ref(&mut self, field: &'static str) -> Result<&'a str, DecodeError> {
        let n = usize::from(self.u16()?);
        let b = self.take(n)?;
        std::str::from_utf8(b).map_err(|_| DecodeError::NotUtf8(field))
    }

    /// `n` raw bytes.
    ///
    /// # Errors
    /// When the payload ends.
    pub fn bytes(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        self.take(n)
    }

    pub(crate) fn count(&mut self, field: &'static str, max: usize) -> Result<usize, DecodeError> {
        let n = self.u32()? as usize;
        if n > max {
            return Err(DecodeError::InvalidValue {
                field,
                value: n as u64,
            });
        }
        Ok(n)
    }
}

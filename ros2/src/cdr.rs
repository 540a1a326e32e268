//! OMG CDR (XCDR1, little-endian), the serialisation rmw_zenoh puts on the wire: a 4-byte
//! encapsulation header (`00 01 00 00`, CDR_LE), then every primitive aligned to its own
//! size (at most 8) counted from the first byte after the header; strings as a `u32`
//! length that includes the NUL terminator, then the bytes and the NUL; sequences as a
//! `u32` count, then the elements; fixed arrays without a count.
//!
//! The reader never trusts a length: every count is checked against the bytes that are
//! left before anything is allocated, and every error names what was wrong.

use thiserror::Error;

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Largest message the reader accepts (the same limit as `sfco_shared::wire`).
pub const MAX_MESSAGE_BYTES: usize = 4 * 1024 * 1024;

/// Most elements of one sequence the reader accepts.
pub const MAX_SEQUENCE_LEN: usize = 65_536;

/// Alignment padding a writer may leave after the last field.
const MAX_TRAILING_PADDING: usize = 7;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum CdrError {
    #[error("CDR message of {0} bytes is shorter than its 4-byte encapsulation header")]
    NoHeader(usize),
    #[error("CDR encapsulation {0:02x?} is not little-endian plain CDR (00 01 00 00)")]
    Encapsulation([u8; 2]),
    #[error("CDR message of {0} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")]
    TooLarge(usize),
    #[error("CDR message ends inside {what} at byte {at}")]
    Truncated { what: &'static str, at: usize },
    #[error("CDR sequence {what} claims {len} elements (limit {limit})")]
    SequenceTooLong {
        what: &'static str,
        len: usize,
        limit: usize,
    },
    #[error("CDR string {what} has length 0 (a ROS string holds at least its NUL)")]
    EmptyString { what: &'static str },
    #[error("CDR string {what} is not NUL-terminated")]
    NoNul { what: &'static str },
    #[error("CDR string {what} is not UTF-8")]
    Utf8 { what: &'static str },
    #[error("CDR message has {0} bytes left after its last field")]
    Trailing(usize),
}

/// Reads one CDR message.
#[derive(Debug)]
pub struct Reader<'a> {
    /// The body, after the encapsulation header; offsets count from its start.
    body: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the size and the encapsulation header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        if bytes.len() > MAX_MESSAGE_BYTES {
            return Err(CdrError::TooLarge(bytes.len()));
        }
        if bytes.len() < 4 {
            return Err(CdrError::NoHeader(bytes.len()));
        }
        if bytes[..2] != CDR_LE[..2] {
            return Err(CdrError::Encapsulation([bytes[0], bytes[1]]));
        }
        Ok(Reader {
            body: &bytes[4..],
            pos: 0,
        })
    }

    fn align(&mut self, n: usize, what: &'static str) -> Result<(), CdrError> {
        let pad = (n - self.pos % n) % n;
        if self.pos + pad > self.body.len() {
            return Err(CdrError::Truncated { what, at: self.pos });
        }
        self.pos += pad;
        Ok(())
    }

    fn take<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N.min(8), what)?;
        let end = self.pos + N;
        let bytes = self
            .body
            .get(self.pos..end)
            .ok_or(CdrError::Truncated { what, at: self.pos })?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        self.pos = end;
        Ok(out)
    }

    pub fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        self.take::<1>(what).map(|[b]| b)
    }

    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        self.take::<4>(what).map(u32::from_le_bytes)
    }

    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        self.take::<4>(what).map(i32::from_le_bytes)
    }

    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        self.take::<8>(what).map(f64::from_le_bytes)
    }

    /// A sequence length, checked against the bytes left: each element takes at least
    /// `min_element_bytes`.
    pub fn seq_len(
        &mut self,
        what: &'static str,
        min_element_bytes: usize,
    ) -> Result<usize, CdrError> {
        let len = self.u32(what)? as usize;
        let left = self.body.len() - self.pos;
        let limit = MAX_SEQUENCE_LEN.min(left / min_element_bytes.max(1));
        if len > limit {
            return Err(CdrError::SequenceTooLong { what, len, limit });
        }
        Ok(len)
    }

    pub fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let len = self.u32(what)? as usize;
        if len == 0 {
            return Err(CdrError::EmptyString { what });
        }
        let bytes = self
            .body
            .get(self.pos..self.pos.saturating_add(len))
            .ok_or(CdrError::Truncated { what, at: self.pos })?;
        let (text, nul) = bytes.split_at(len - 1);
        if nul != [0] {
            return Err(CdrError::NoNul { what });
        }
        let s = std::str::from_utf8(text).map_err(|_| CdrError::Utf8 { what })?;
        self.pos += len;
        Ok(s.to_owned())
    }

    /// Ends the message: only alignment padding may be left.
    pub fn finish(self) -> Result<(), CdrError> {
        let left = self.body.len() - self.pos;
        if left > MAX_TRAILING_PADDING {
            return Err(CdrError::Trailing(left));
        }
        Ok(())
    }
}

/// Writes one CDR message.
#[derive(Debug, Clone)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Self::new()
    }
}

impl Writer {
    pub fn new() -> Self {
        Writer {
            buf: CDR_LE.to_vec(),
        }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.extend(std::iter::repeat_n(0u8, pad));
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A sequence length (the caller writes the elements).
    pub fn seq_len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    pub fn string(&mut self, s: &str) {
        self.u32(u32::try_from(s.len() + 1).unwrap_or(u32::MAX));
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        // A string "a" (4 + 2 bytes) then an f64: padded to offset 8 of the body.
        let mut w = Writer::new();
        w.string("a");
        w.f64(1.5);
        let bytes = w.into_bytes();
        assert_eq!(&bytes[..4], &CDR_LE);
        assert_eq!(&bytes[4..10], &[2, 0, 0, 0, b'a', 0]);
        assert_eq!(&bytes[10..12], &[0, 0]);
        assert_eq!(&bytes[12..], &1.5f64.to_le_bytes());
        let mut r = Reader::new(&bytes).unwrap();
        assert_eq!(r.string("s").unwrap(), "a");
        assert_eq!(r.f64("x").unwrap(), 1.5);
        r.finish().unwrap();
    }

    #[test]
    fn bad_input_gets_a_typed_error() {
        assert_eq!(Reader::new(&[0, 1]).unwrap_err(), CdrError::NoHeader(2));
        assert_eq!(
            Reader::new(&[0, 0, 0, 0]).unwrap_err(),
            CdrError::Encapsulation([0, 0])
        );
        let mut r = Reader::new(&[0, 1, 0, 0, 5, 0, 0, 0, b'a']).unwrap();
        assert!(matches!(r.string("s"), Err(CdrError::Truncated { .. })));
        let mut r = Reader::new(&[0, 1, 0, 0, 2, 0, 0, 0, b'a', b'b']).unwrap();
        assert_eq!(r.string("s").unwrap_err(), CdrError::NoNul { what: "s" });
        let mut r = Reader::new(&[0, 1, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(
            r.string("s").unwrap_err(),
            CdrError::EmptyString { what: "s" }
        );
        let mut r = Reader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff]).unwrap();
        assert!(matches!(
            r.seq_len("poses", 56),
            Err(CdrError::SequenceTooLong { .. })
        ));
        let r = Reader::new(&[0u8; 20]).err();
        assert_eq!(r, Some(CdrError::Encapsulation([0, 0])));
        let mut bytes = CDR_LE.to_vec();
        bytes.extend([0u8; 12]);
        assert_eq!(
            Reader::new(&bytes).unwrap().finish(),
            Err(CdrError::Trailing(12))
        );
    }
}

//! Reading a container's payload: one bounds-checked cursor for every file kind (the fused and
//! graph codecs), so that no decoder indexes past the end or allocates more than the bytes left
//! could hold.

/// Why a payload could not be decoded: where and what. Each file kind's error wraps it with the
/// kind's name (`FusedError::Decode`, `GraphError::Decode`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DecodeError {
    /// Byte offset inside the payload (the file offset is [`super::HEADER_LEN`] more).
    pub offset: usize,
    /// What was wrong.
    pub what: String,
}

impl DecodeError {
    /// An error at `offset`.
    pub fn at(offset: usize, what: impl Into<String>) -> DecodeError {
        DecodeError {
            offset,
            what: what.into(),
        }
    }
}

/// A cursor over a payload that never reads past its end.
#[derive(Clone, Debug)]
pub struct PayloadReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> PayloadReader<'a> {
    /// A cursor at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> PayloadReader<'a> {
        PayloadReader { buf, pos: 0 }
    }

    /// The current offset.
    pub fn pos(&self) -> usize {
        self.pos
    }

    /// Bytes not read yet.
    pub fn left(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// An error at the current offset.
    pub fn err(&self, what: impl Into<String>) -> DecodeError {
        DecodeError::at(self.pos, what)
    }

    /// `count` items of `item_len` bytes, checked against the bytes left.
    pub fn take_n(
        &mut self,
        count: usize,
        item_len: usize,
        what: &str,
    ) -> Result<&'a [u8], DecodeError> {
        match count.checked_mul(item_len) {
            Some(len) if len <= self.left() => {
                let s = &self.buf[self.pos..self.pos + len];
                self.pos += len;
                Ok(s)
            }
            _ => Err(self.err(format!(
                "{what}: {count} × {item_len} bytes needed, {} left (truncated or corrupt count)",
                self.left()
            ))),
        }
    }

    /// `N` bytes.
    pub fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], DecodeError> {
        let s = self.take_n(1, N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    /// A little-endian `u32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, DecodeError> {
        self.array::<4>(what).map(u32::from_le_bytes)
    }

    /// A little-endian `u64`.
    pub fn u64(&mut self, what: &str) -> Result<u64, DecodeError> {
        self.array::<8>(what).map(u64::from_le_bytes)
    }

    /// A UTF-8 string after its `u32` byte length.
    pub fn string(&mut self, what: &str) -> Result<String, DecodeError> {
        let len = self.u32(what)? as usize;
        let start = self.pos;
        let bytes = self.take_n(len, 1, what)?;
        match std::str::from_utf8(bytes) {
            Ok(s) => Ok(s.to_owned()),
            Err(e) => Err(DecodeError::at(
                start + e.valid_up_to(),
                format!("{what} is not valid UTF-8"),
            )),
        }
    }

    /// `count × dim` little-endian `f32`s as `count` rows.
    pub fn f32_rows(
        &mut self,
        count: usize,
        dim: usize,
        what: &str,
    ) -> Result<Vec<Vec<f32>>, DecodeError> {
        let raw = self.take_n(count, dim.saturating_mul(4), what)?;
        if dim == 0 {
            return Ok(vec![Vec::new(); count]);
        }
        let (values, _) = raw.as_chunks::<4>();
        Ok(values
            .chunks_exact(dim)
            .map(|row| row.iter().map(|b| f32::from_le_bytes(*b)).collect())
            .collect())
    }
}

/// Little-endian field access inside one fixed-size record (the caller took the record's bytes
/// with [`PayloadReader::take_n`], so every offset is in range).
#[derive(Clone, Copy, Debug)]
pub struct Record<'a>(pub &'a [u8]);

impl Record<'_> {
    /// The `u32` at byte `at`.
    pub fn u32(&self, at: usize) -> u32 {
        u32::from_le_bytes([self.0[at], self.0[at + 1], self.0[at + 2], self.0[at + 3]])
    }
    /// The `f32` at byte `at`.
    pub fn f32(&self, at: usize) -> f32 {
        f32::from_bits(self.u32(at))
    }
    /// The `u64` at byte `at`.
    pub fn u64(&self, at: usize) -> u64 {
        let mut b = [0u8; 8];
        b.copy_from_slice(&self.0[at..at + 8]);
        u64::from_le_bytes(b)
    }
    /// The `f64` at byte `at`.
    pub fn f64(&self, at: usize) -> f64 {
        f64::from_bits(self.u64(at))
    }
    /// Two `f64`s from byte `at`.
    pub fn f64x2(&self, at: usize) -> [f64; 2] {
        [self.f64(at), self.f64(at + 8)]
    }
    /// Three `f64`s from byte `at`.
    pub fn f64x3(&self, at: usize) -> [f64; 3] {
        [self.f64(at), self.f64(at + 8), self.f64(at + 16)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_stop_at_the_end_with_the_offset_named() {
        let mut bytes = 7u32.to_le_bytes().to_vec();
        bytes.extend_from_slice(&3u32.to_le_bytes());
        bytes.extend_from_slice(b"ab");
        let mut r = PayloadReader::new(&bytes);
        assert_eq!(r.u32("count").unwrap(), 7);
        let e = r.string("name").unwrap_err();
        assert_eq!(e.offset, 8);
        assert!(
            e.what.contains("name: 3 × 1 bytes needed, 2 left"),
            "{}",
            e.what
        );
        // A count whose byte length overflows is an error, not an allocation.
        let mut r = PayloadReader::new(&bytes);
        assert!(r.f32_rows(usize::MAX, 4, "rows").is_err());
        assert_eq!(r.pos(), 0);
    }

    #[test]
    fn invalid_utf8_names_its_byte() {
        let mut bytes = 3u32.to_le_bytes().to_vec();
        bytes.extend_from_slice(&[b'a', 0xFF, b'b']);
        let e = PayloadReader::new(&bytes).string("label").unwrap_err();
        assert_eq!((e.offset, e.what.as_str()), (5, "label is not valid UTF-8"));
    }
}

//! A small OMG CDR (XCDR1, little endian) encoder and decoder — the wire format of ROS 2 messages
//! in MCAP (`message_encoding = "cdr"`): a 4-byte encapsulation header `00 01 00 00`, then the
//! body with every primitive aligned to its own size, counted from the start of the body.
//!
//! Hand-written rather than through `cdr-encoding`'s serde data model because serde has no bulk
//! path for `float32[]` (each element is one `serialize_f32` call with its own alignment check,
//! and `serialize_bytes` writes a byte count, not an element count), and because decoding straight
//! into the recording types lets the decoder bound every length by the bytes left before it
//! allocates and name the field that failed. The tests check these bytes against `cdr-encoding`.

/// The encapsulation header of little-endian plain CDR (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes one CDR message into a growing buffer.
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// Starts a message with room for `capacity` body bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 4);
        buf.extend_from_slice(&CDR_LE_HEADER);
        CdrWriter { buf }
    }

    /// The finished message (header included).
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// Pads with zeros so that the body length is a multiple of `n`.
    fn align(&mut self, n: usize) {
        let body = self.buf.len() - 4;
        let pad = (n - body % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `uint32`, aligned to 4.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`, aligned to 4.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float32`, aligned to 4.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int64`, aligned to 8.
    pub fn i64(&mut self, v: i64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`, aligned to 8.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A sequence length; `None` when it does not fit CDR's `u32`.
    fn len(&mut self, n: usize) -> Result<(), usize> {
        let n32 = u32::try_from(n).map_err(|_| n)?;
        self.u32(n32);
        Ok(())
    }

    /// A `string`: length including the terminating NUL, the bytes, NUL.
    pub fn string(&mut self, s: &str) -> Result<(), usize> {
        self.len(s.len() + 1)?;
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        Ok(())
    }

    /// Appends a zeroed region of `n` bytes and returns it for bulk filling.
    fn tail(&mut self, n: usize) -> &mut [u8] {
        let start = self.buf.len();
        self.buf.resize(start + n, 0);
        &mut self.buf[start..]
    }

    /// A `float32[N]` fixed array (no length prefix).
    pub fn f32_array(&mut self, v: &[f32]) {
        self.align(4);
        for (dst, x) in self.tail(v.len() * 4).chunks_exact_mut(4).zip(v) {
            dst.copy_from_slice(&x.to_le_bytes());
        }
    }

    /// A `float32[]` sequence.
    pub fn f32_seq(&mut self, v: &[f32]) -> Result<(), usize> {
        self.len(v.len())?;
        for (dst, x) in self.tail(v.len() * 4).chunks_exact_mut(4).zip(v) {
            dst.copy_from_slice(&x.to_le_bytes());
        }
        Ok(())
    }

    /// A `float32[]` sequence of `3 × points.len()` values `x0 y0 z0 x1 …`.
    pub fn f32_seq_xyz(&mut self, points: &[[f32; 3]]) -> Result<(), usize> {
        self.len(points.len().saturating_mul(3))?;
        self.f32_xyz_raw(points);
        Ok(())
    }

    /// Points as packed little-endian `x y z` float32 triples, no prefix, no alignment.
    pub fn f32_xyz_raw(&mut self, points: &[[f32; 3]]) {
        for (dst, p) in self
            .tail(points.len() * 12)
            .chunks_exact_mut(12)
            .zip(points)
        {
            dst[0..4].copy_from_slice(&p[0].to_le_bytes());
            dst[4..8].copy_from_slice(&p[1].to_le_bytes());
            dst[8..12].copy_from_slice(&p[2].to_le_bytes());
        }
    }

    /// A `uint32[]` sequence.
    pub fn u32_seq(&mut self, v: &[u32]) -> Result<(), usize> {
        self.len(v.len())?;
        for (dst, x) in self.tail(v.len() * 4).chunks_exact_mut(4).zip(v) {
            dst.copy_from_slice(&x.to_le_bytes());
        }
        Ok(())
    }

    /// A sequence length written before the elements of a sequence of structs.
    pub fn seq_len(&mut self, n: usize) -> Result<(), usize> {
        self.len(n)
    }
}

/// Why a CDR message could not be decoded: the byte offset in the message (header included) and
/// what was wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct CdrError {
    /// Byte offset in the message (the 4-byte header included).
    pub offset: usize,
    /// What was wrong, naming the field.
    pub what: String,
}

impl std::fmt::Display for CdrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "at byte {}: {}", self.offset, self.what)
    }
}

impl std::error::Error for CdrError {}

/// Reads one CDR message. Every length is checked against the bytes left before anything is
/// allocated, so a corrupt length is an error, never a huge allocation.
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
}

type R<T> = Result<T, CdrError>;

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and positions the reader at the body.
    pub fn new(data: &'a [u8]) -> R<Self> {
        let Some(header) = data.get(0..4) else {
            return Err(CdrError {
                offset: 0,
                what: format!(
                    "message has {} bytes, shorter than the 4-byte CDR header",
                    data.len()
                ),
            });
        };
        match (header[0], header[1]) {
            (0x00, 0x01) => Ok(CdrReader { data, pos: 4 }),
            (0x00, 0x00) => Err(CdrError {
                offset: 0,
                what: "big-endian CDR (encapsulation 00 00) is not supported; write little-endian CDR (00 01)".into(),
            }),
            (a, b) => Err(CdrError {
                offset: 0,
                what: format!("unknown CDR encapsulation {a:02x} {b:02x}; expected 00 01 (CDR_LE)"),
            }),
        }
    }

    fn err(&self, what: String) -> CdrError {
        CdrError {
            offset: self.pos,
            what,
        }
    }

    fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// Checks that at most 3 bytes are left: some ROS 2 writers pad messages to a multiple of 4.
    pub fn finish(&self) -> R<()> {
        if self.remaining() > 3 {
            return Err(self.err(format!(
                "{} unexpected bytes after the end of the message",
                self.remaining()
            )));
        }
        Ok(())
    }

    fn align(&mut self, n: usize, field: &str) -> R<()> {
        let pad = (n - (self.pos - 4) % n) % n;
        if pad > self.remaining() {
            return Err(self.err(format!("message ends before field `{field}`")));
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize, field: &str) -> R<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.err(format!(
                "field `{field}` needs {n} bytes but only {} are left",
                self.remaining()
            )));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &str) -> R<[u8; N]> {
        let s = self.take(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    /// A `bool`; a byte other than 0 or 1 is an error. `field` names it in errors.
    pub fn bool(&mut self, field: &str) -> R<bool> {
        match self.array::<1>(field)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => {
                self.pos -= 1;
                Err(self.err(format!("field `{field}`: bool byte is {b}, not 0 or 1")))
            }
        }
    }

    /// A `uint8`. `field` names it in errors.
    pub fn u8(&mut self, field: &str) -> R<u8> {
        Ok(self.array::<1>(field)?[0])
    }

    /// A `uint32`. `field` names it in errors.
    pub fn u32(&mut self, field: &str) -> R<u32> {
        self.align(4, field)?;
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    /// An `int32`. `field` names it in errors.
    pub fn i32(&mut self, field: &str) -> R<i32> {
        self.align(4, field)?;
        Ok(i32::from_le_bytes(self.array(field)?))
    }

    /// A `float32`. `field` names it in errors.
    pub fn f32(&mut self, field: &str) -> R<f32> {
        self.align(4, field)?;
        Ok(f32::from_le_bytes(self.array(field)?))
    }

    /// An `int64`. `field` names it in errors.
    pub fn i64(&mut self, field: &str) -> R<i64> {
        self.align(8, field)?;
        Ok(i64::from_le_bytes(self.array(field)?))
    }

    /// A `float64`. `field` names it in errors.
    pub fn f64(&mut self, field: &str) -> R<f64> {
        self.align(8, field)?;
        Ok(f64::from_le_bytes(self.array(field)?))
    }

    /// A sequence length whose elements take at least `min_elem_bytes` each; rejected when the
    /// elements cannot fit in the bytes left.
    pub fn seq_len(&mut self, min_elem_bytes: usize, field: &str) -> R<usize> {
        let at = self.pos;
        let n = self.u32(field)? as usize;
        if n.saturating_mul(min_elem_bytes.max(1)) > self.remaining() {
            return Err(CdrError {
                offset: at,
                what: format!(
                    "field `{field}`: sequence length {n} needs at least {} bytes but only {} are left",
                    n.saturating_mul(min_elem_bytes.max(1)),
                    self.remaining()
                ),
            });
        }
        Ok(n)
    }

    /// A `string` (UTF-8, NUL-terminated, the NUL counted in its length). `field` names it in errors.
    pub fn string(&mut self, field: &str) -> R<String> {
        let n = self.seq_len(1, field)?;
        let at = self.pos;
        let bytes = self.take(n, field)?;
        // The length counts a terminating NUL; tolerate a writer that omits it (n = 0).
        let text = match bytes.split_last() {
            Some((0, text)) => text,
            Some(_) => {
                return Err(CdrError {
                    offset: at,
                    what: format!("field `{field}`: string is not NUL-terminated"),
                });
            }
            None => &[],
        };
        String::from_utf8(text.to_vec()).map_err(|e| CdrError {
            offset: at + e.utf8_error().valid_up_to(),
            what: format!("field `{field}`: string is not UTF-8"),
        })
    }

    /// A `float32[N]` fixed array.
    pub fn f32_array<const N: usize>(&mut self, field: &str) -> R<[f32; N]> {
        self.align(4, field)?;
        let bytes = self.take(4 * N, field)?;
        let mut out = [0f32; N];
        for (o, c) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *o = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
        Ok(out)
    }

    /// A `float32[]` sequence.
    pub fn f32_seq(&mut self, field: &str) -> R<Vec<f32>> {
        let n = self.seq_len(4, field)?;
        let bytes = self.take(4 * n, field)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    /// A `float32[]` sequence of xyz triples; its length must be a multiple of 3.
    pub fn f32_seq_xyz(&mut self, field: &str) -> R<Vec<[f32; 3]>> {
        let at = self.pos;
        let n = self.seq_len(4, field)?;
        if n % 3 != 0 {
            return Err(CdrError {
                offset: at,
                what: format!("field `{field}`: {n} values is not a multiple of 3 (x y z)"),
            });
        }
        let bytes = self.take(4 * n, field)?;
        Ok(xyz_from_le_bytes(bytes, 12))
    }

    /// A `uint32[]` sequence.
    pub fn u32_seq(&mut self, field: &str) -> R<Vec<u32>> {
        let n = self.seq_len(4, field)?;
        let bytes = self.take(4 * n, field)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    /// A `uint8[]` sequence, borrowed.
    pub fn u8_seq(&mut self, field: &str) -> R<&'a [u8]> {
        let n = self.seq_len(1, field)?;
        self.take(n, field)
    }
}

/// Decodes packed little-endian float32 `x y z` triples that start every `stride` bytes.
pub(crate) fn xyz_from_le_bytes(bytes: &[u8], stride: usize) -> Vec<[f32; 3]> {
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    bytes
        .chunks_exact(stride)
        .map(|c| [f(&c[0..4]), f(&c[4..8]), f(&c[8..12])])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_the_body() {
        let mut w = CdrWriter::with_capacity(0);
        w.u8(7);
        w.f64(1.0);
        let b = w.into_bytes();
        // 4 header + 1 byte + 7 padding + 8.
        assert_eq!(b.len(), 20);
        assert_eq!(&b[0..4], &CDR_LE_HEADER);
        assert_eq!(b[4], 7);
        assert_eq!(&b[5..12], &[0u8; 7]);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.0);
        r.finish().unwrap();
    }

    #[test]
    fn huge_sequence_length_is_an_error_not_an_allocation() {
        let mut w = CdrWriter::with_capacity(0);
        w.u32(u32::MAX);
        let b = w.into_bytes();
        let e = CdrReader::new(&b).unwrap().f32_seq("feature").unwrap_err();
        assert_eq!(e.offset, 4);
        assert!(e.what.contains("feature"), "{}", e.what);
        let e = CdrReader::new(&b).unwrap().string("label").unwrap_err();
        assert!(e.what.contains("sequence length"), "{}", e.what);
    }

    #[test]
    fn strings_round_trip_and_need_nul() {
        let mut w = CdrWriter::with_capacity(0);
        w.string("chair").unwrap();
        w.string("").unwrap();
        let b = w.into_bytes();
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.string("a").unwrap(), "chair");
        assert_eq!(r.string("b").unwrap(), "");
        let mut bad = b.clone();
        bad[4 + 4 + 5] = b'x';
        assert!(CdrReader::new(&bad).unwrap().string("a").is_err());
    }

    #[test]
    fn big_endian_is_rejected() {
        assert!(CdrReader::new(&[0, 0, 0, 0]).is_err());
        assert!(CdrReader::new(&[0, 1]).is_err());
    }
}

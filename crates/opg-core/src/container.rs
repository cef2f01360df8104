//! A small versioned binary container shared by opg's own file kinds (design.md §5): the fused
//! segment file (`*.fused`, [`crate::fused`]) and the graph file (`*.opg`, [`crate::graph`]);
//! their payloads are read through one bounds-checked cursor ([`PayloadReader`]).
//!
//! Layout (all integers little-endian; `docs/fused-format.md` has the full description):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic, one per file kind ([`Kind::magic`]) |
//! | 8 | 4 | format version (`u32`) of the payload |
//! | 12 | 4 | flags (`u32`), reserved: 0 |
//! | 16 | 8 | payload length `L` (`u64`) |
//! | 24 | `L` | payload |
//! | 24 + `L` | 4 | CRC-32 (IEEE, as `zlib.crc32`) of bytes `0 .. 24 + L` |
//!
//! The framing is frozen for every version of every kind: a reader can always tell a file of a
//! newer version from a corrupt one, and name the version. Files are written atomically
//! ([`crate::atomic::write_atomic_with`]); readers treat their input as untrusted (a size limit
//! before reading, a checksum before decoding, no panic).

use std::fmt;
use std::io::{Read, Write};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

mod payload;
pub use payload::{DecodeError, PayloadReader, Record};

/// Bytes before the payload: magic, version, flags, payload length.
pub const HEADER_LEN: usize = 24;
/// Bytes after the payload: the CRC-32.
pub const TRAILER_LEN: usize = 4;
/// The default size limit of [`read_container_file`] callers: 4 GiB, far above any map opg
/// makes (1500 objects × 512-d features are 3 MB), low enough to stop a mistaken path (a disk
/// image, `/dev/zero`) before it fills memory.
pub const DEFAULT_MAX_FILE_BYTES: u64 = 4 << 30;

/// A kind of opg file: each has its own magic bytes, so that one is never read as another.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// The mapper's output, `*.fused` ([`crate::fused`]).
    Fused,
    /// The object–path graph, `*.opg` ([`crate::graph`]).
    Graph,
}

impl Kind {
    /// Every kind, for sniffing a file of the wrong kind.
    pub const ALL: [Kind; 2] = [Kind::Fused, Kind::Graph];

    /// The 8 magic bytes that open a file of this kind.
    pub fn magic(self) -> &'static [u8; 8] {
        match self {
            Kind::Fused => b"OPGFUSED",
            Kind::Graph => b"OPGGRAPH",
        }
    }

    /// The file name extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Kind::Fused => "fused",
            Kind::Graph => "opg",
        }
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Kind::Fused => "opg fused segment file (.fused)",
            Kind::Graph => "opg graph file (.opg)",
        })
    }
}

/// What went wrong framing or unframing a container. Each message says what the bytes were
/// and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum ContainerError {
    /// Reading or writing the file failed.
    #[error("I/O error on {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is larger than the caller's limit; it was not read.
    #[error(
        "{}: {size_bytes} bytes is over the {max_bytes}-byte limit for an {kind}; refusing to read it (raise the limit if the file is genuine)",
        path.display()
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size (at least this; a file still growing may be larger).
        size_bytes: u64,
        /// The limit.
        max_bytes: u64,
        /// The kind expected.
        kind: Kind,
    },
    /// An error in the contents of a named file.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with its contents.
        source: Box<ContainerError>,
    },
    /// The bytes do not start with this kind's magic.
    #[error("not an {expected}: it starts with {found}, which looks like {looks_like}")]
    BadMagic {
        /// The kind expected.
        expected: Kind,
        /// The first (up to 8) bytes, escaped.
        found: String,
        /// A guess at what the bytes are.
        looks_like: String,
    },
    /// Fewer bytes than the header promises.
    #[error(
        "truncated {kind}: expected {expected_bytes} bytes, found {found_bytes} (was the copy or download cut short?)"
    )]
    Truncated {
        /// The kind.
        kind: Kind,
        /// Bytes the header (or, before a whole header, the smallest file) needs.
        expected_bytes: u64,
        /// Bytes present.
        found_bytes: u64,
    },
    /// More bytes than the header promises.
    #[error(
        "{kind} has {found_bytes} bytes but its header says {expected_bytes}: trailing bytes after the checksum"
    )]
    TrailingBytes {
        /// The kind.
        kind: Kind,
        /// Bytes the header says.
        expected_bytes: u64,
        /// Bytes present.
        found_bytes: u64,
    },
    /// The stored checksum does not match the contents.
    #[error(
        "checksum mismatch in {kind}: stored CRC-32 {stored:#010x}, computed {computed:#010x}; the file is corrupt"
    )]
    ChecksumMismatch {
        /// The kind.
        kind: Kind,
        /// The CRC-32 in the file.
        stored: u32,
        /// The CRC-32 of the header and payload.
        computed: u32,
    },
    /// The file is of a version this build cannot read.
    #[error("{}", version_message(*kind, *found, supported))]
    UnsupportedVersion {
        /// The kind.
        kind: Kind,
        /// The version in the file.
        found: u32,
        /// The versions this build reads.
        supported: RangeInclusive<u32>,
    },
    /// Flags bits this build does not know (a newer writer's feature, e.g. compression).
    #[error(
        "{kind} version {version} has flags {flags:#010x}; this build knows none (was it written by a newer opg?)"
    )]
    UnknownFlags {
        /// The kind.
        kind: Kind,
        /// The version in the file.
        version: u32,
        /// The flags field.
        flags: u32,
    },
}

impl ContainerError {
    /// The error about the bytes themselves, without the [`ContainerError::InFile`] wrapper.
    pub fn root(&self) -> &ContainerError {
        match self {
            ContainerError::InFile { source, .. } => source.root(),
            other => other,
        }
    }
}

fn version_message(kind: Kind, found: u32, supported: &RangeInclusive<u32>) -> String {
    let reads = if supported.start() == supported.end() {
        format!("{}", supported.start())
    } else {
        format!("versions {} to {}", supported.start(), supported.end())
    };
    if found > *supported.end() {
        format!(
            "{kind} written by a newer opg: version {found}, this build reads {reads}; upgrade opg"
        )
    } else {
        format!(
            "{kind} version {found} is older than this build reads ({reads}); re-create it with this opg"
        )
    }
}

/// A guess at what a file is from its first bytes, for [`ContainerError::BadMagic`].
fn looks_like(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "an empty file".into();
    }
    for kind in Kind::ALL {
        if bytes.starts_with(kind.magic()) {
            return format!("an {kind}");
        }
    }
    if bytes.starts_with(b"OPG") {
        return "an opg file of a kind this build does not know (written by a newer opg?)".into();
    }
    if bytes.starts_with(b"\x89MCAP") {
        return "an MCAP file (a recording, *.mcap)".into();
    }
    let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    match text.iter().find(|b| !b.is_ascii_whitespace()) {
        Some(b'{') => {
            return "JSON text, e.g. a scene description (*.scene.json) or a JSON export".into();
        }
        Some(b'[') => return "JSON text".into(),
        _ => {}
    }
    let known: [(&[u8], &str); 5] = [
        (b"PK\x03\x04", "a ZIP archive"),
        (b"\x1f\x8b", "a gzip-compressed file"),
        (b"\x28\xb5\x2f\xfd", "a zstd-compressed file"),
        (b"\x89PNG", "a PNG image"),
        (b"<svg", "an SVG image"),
    ];
    for (magic, what) in known {
        if bytes.starts_with(magic) {
            return what.into();
        }
    }
    "no file kind opg knows".into()
}

fn escape_prefix(bytes: &[u8]) -> String {
    let head = &bytes[..bytes.len().min(8)];
    let escaped: String = head
        .iter()
        .flat_map(|&b| std::ascii::escape_default(b))
        .map(char::from)
        .collect();
    format!("b\"{escaped}\"")
}

fn header(kind: Kind, version: u32, payload_len: u64) -> [u8; HEADER_LEN] {
    let mut h = [0u8; HEADER_LEN];
    h[0..8].copy_from_slice(kind.magic());
    h[8..12].copy_from_slice(&version.to_le_bytes());
    // 12..16: flags, reserved (0).
    h[16..24].copy_from_slice(&payload_len.to_le_bytes());
    h
}

/// Frames `payload` as a container of `kind` and `version`, in memory.
pub fn encode_container(kind: Kind, version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len() + TRAILER_LEN);
    out.extend_from_slice(&header(kind, version, payload.len() as u64));
    out.extend_from_slice(payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Writes `payload` as a container of `kind` and `version` to `path`, atomically: on any
/// failure an existing file at `path` is untouched.
pub fn write_container(
    path: &Path,
    kind: Kind,
    version: u32,
    payload: &[u8],
) -> Result<(), ContainerError> {
    let head = header(kind, version, payload.len() as u64);
    let mut crc = crc32fast::Hasher::new();
    crc.update(&head);
    crc.update(payload);
    let crc = crc.finalize();
    crate::atomic::write_atomic_with(path, |w| {
        w.write_all(&head)?;
        w.write_all(payload)?;
        w.write_all(&crc.to_le_bytes())
    })
    .map_err(|source| ContainerError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Checks the framing of `bytes` (magic of `kind`, length, checksum, a version in
/// `supported_versions`, no unknown flags) and returns the version and the payload.
///
/// The checksum is checked before the version, so that a corrupt version field reads as
/// corruption, not as a file from a newer opg.
pub fn read_container(
    bytes: &[u8],
    kind: Kind,
    supported_versions: RangeInclusive<u32>,
) -> Result<(u32, &[u8]), ContainerError> {
    let magic = kind.magic();
    let n = bytes.len();
    let prefix = n.min(magic.len());
    if n == 0 || bytes[..prefix] != magic[..prefix] {
        return Err(ContainerError::BadMagic {
            expected: kind,
            found: escape_prefix(bytes),
            looks_like: looks_like(bytes),
        });
    }
    let truncated = |expected: u64| ContainerError::Truncated {
        kind,
        expected_bytes: expected,
        found_bytes: n as u64,
    };
    let Some(head) = bytes.first_chunk::<HEADER_LEN>() else {
        return Err(truncated((HEADER_LEN + TRAILER_LEN) as u64));
    };
    let le_u32 =
        |at: usize| u32::from_le_bytes([head[at], head[at + 1], head[at + 2], head[at + 3]]);
    let version = le_u32(8);
    let flags = le_u32(12);
    let mut len8 = [0u8; 8];
    len8.copy_from_slice(&head[16..24]);
    let payload_len = u64::from_le_bytes(len8);
    // Saturate: a corrupt length near u64::MAX must read as "truncated", not overflow.
    let expected = payload_len.saturating_add((HEADER_LEN + TRAILER_LEN) as u64);
    if (n as u64) < expected {
        return Err(truncated(expected));
    }
    if (n as u64) > expected {
        return Err(ContainerError::TrailingBytes {
            kind,
            expected_bytes: expected,
            found_bytes: n as u64,
        });
    }
    // `expected == n` now, so these conversions and slices are in range.
    let body_end = n - TRAILER_LEN;
    let (body, trailer) = bytes.split_at(body_end);
    let stored = u32::from_le_bytes([trailer[0], trailer[1], trailer[2], trailer[3]]);
    let computed = crc32fast::hash(body);
    if stored != computed {
        return Err(ContainerError::ChecksumMismatch {
            kind,
            stored,
            computed,
        });
    }
    if !supported_versions.contains(&version) {
        return Err(ContainerError::UnsupportedVersion {
            kind,
            found: version,
            supported: supported_versions,
        });
    }
    if flags != 0 {
        return Err(ContainerError::UnknownFlags {
            kind,
            version,
            flags,
        });
    }
    Ok((version, &body[HEADER_LEN..]))
}

/// A container read from a file by [`read_container_file`]: its bytes, checked.
#[derive(Clone, Debug)]
pub struct ContainerFile {
    /// The format version of the payload.
    pub version: u32,
    bytes: Vec<u8>,
}

impl ContainerFile {
    /// The payload.
    pub fn payload(&self) -> &[u8] {
        // The framing was checked when read, so the range is in bounds.
        &self.bytes[HEADER_LEN..self.bytes.len() - TRAILER_LEN]
    }
}

/// Reads and checks a container of `kind` from `path` (see [`read_container`]). A file over
/// `max_bytes` is refused before its contents are read. Errors name the file.
pub fn read_container_file(
    path: &Path,
    kind: Kind,
    supported_versions: RangeInclusive<u32>,
    max_bytes: u64,
) -> Result<ContainerFile, ContainerError> {
    let io = |source| ContainerError::Io {
        path: path.to_path_buf(),
        source,
    };
    let too_large = |size_bytes| ContainerError::TooLarge {
        path: path.to_path_buf(),
        size_bytes,
        max_bytes,
        kind,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let size = file.metadata().map_err(io)?.len();
    if size > max_bytes {
        return Err(too_large(size));
    }
    // The metadata size is a hint (0 for special files, stale for a file being written), so
    // the read itself is bounded too.
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(bytes.len() as u64));
    }
    let version = match read_container(&bytes, kind, supported_versions) {
        Ok((version, _)) => version,
        Err(e) => {
            return Err(ContainerError::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            });
        }
    };
    Ok(ContainerFile { version, bytes })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_layout() {
        let bytes = encode_container(Kind::Fused, 7, b"hello");
        assert_eq!(bytes.len(), HEADER_LEN + 5 + TRAILER_LEN);
        assert_eq!(&bytes[..8], b"OPGFUSED");
        assert_eq!(&bytes[8..12], &7u32.to_le_bytes());
        assert_eq!(&bytes[12..16], &[0; 4]);
        assert_eq!(&bytes[16..24], &5u64.to_le_bytes());
        assert_eq!(&bytes[24..29], b"hello");
        // The trailer is zlib's CRC-32 of everything before it (what Python's zlib.crc32 gives).
        assert_eq!(&bytes[29..], &crc32fast::hash(&bytes[..29]).to_le_bytes());
        let (v, p) = read_container(&bytes, Kind::Fused, 1..=7).unwrap();
        assert_eq!((v, p), (7, &b"hello"[..]));
    }

    #[test]
    fn crc_is_the_standard_crc32() {
        // The check value of CRC-32/ISO-HDLC (zlib), so other languages can verify files.
        assert_eq!(crc32fast::hash(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn other_kind_is_named() {
        let bytes = encode_container(Kind::Graph, 1, b"");
        let e = read_container(&bytes, Kind::Fused, 1..=1).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("not an opg fused segment file"), "{msg}");
        assert!(msg.contains("opg graph file"), "{msg}");
    }

    #[test]
    fn guesses() {
        assert!(looks_like(b"  \n{\"version\"").contains("scene description"));
        assert!(looks_like(b"\x89MCAP0\r\n").contains("MCAP"));
        assert!(looks_like(b"OPGWHATX").contains("does not know"));
        assert!(looks_like(b"\x00\x01").contains("no file kind"));
        assert_eq!(escape_prefix(b"{\"a\":1, \"b\": 2}"), "b\"{\\\"a\\\":1, \"");
    }

    #[test]
    fn older_version_message() {
        let bytes = encode_container(Kind::Fused, 1, b"");
        let e = read_container(&bytes, Kind::Fused, 2..=3).unwrap_err();
        assert!(
            e.to_string()
                .contains("version 1 is older than this build reads (versions 2 to 3)")
        );
    }

    #[test]
    fn unknown_flags_rejected() {
        let mut bytes = encode_container(Kind::Fused, 1, b"x");
        bytes[12] = 1;
        let end = bytes.len() - TRAILER_LEN;
        let crc = crc32fast::hash(&bytes[..end]);
        bytes[end..].copy_from_slice(&crc.to_le_bytes());
        let e = read_container(&bytes, Kind::Fused, 1..=1).unwrap_err();
        assert!(
            matches!(e, ContainerError::UnknownFlags { flags: 1, .. }),
            "{e}"
        );
    }

    #[test]
    fn huge_length_is_truncation_not_overflow() {
        let mut bytes = encode_container(Kind::Fused, 1, b"");
        bytes[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = read_container(&bytes, Kind::Fused, 1..=1).unwrap_err();
        assert!(
            matches!(
                e,
                ContainerError::Truncated {
                    expected_bytes: u64::MAX,
                    found_bytes: 28,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn trailing_bytes_rejected() {
        let mut bytes = encode_container(Kind::Fused, 1, b"x");
        bytes.push(0);
        let e = read_container(&bytes, Kind::Fused, 1..=1).unwrap_err();
        assert!(matches!(e, ContainerError::TrailingBytes { .. }), "{e}");
    }
}

//! Errors of reading and writing recordings.

use std::path::PathBuf;

/// Why a recording could not be written or read. `file` is the path, or `<memory>` for bytes.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingError {
    /// Reading or writing the file failed.
    #[error("I/O error on {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The MCAP container is truncated or corrupt (bad magic, a record cut short, a CRC
    /// mismatch, a chunk that does not decompress).
    #[error(
        "{file}: MCAP structure is truncated or corrupt (detected after reading {offset} bytes): {source}"
    )]
    Mcap {
        /// The file.
        file: String,
        /// Bytes consumed from the file when the error was found: the problem lies at or before it.
        offset: u64,
        /// What the `mcap` crate reported.
        source: mcap::McapError,
    },
    /// A message could not be decoded.
    #[error(
        "{file}: channel {channel}, message sequence {sequence} (frame {sequence}), byte {offset_in_message} of the message: {what}"
    )]
    Decode {
        /// The file.
        file: String,
        /// The topic.
        channel: String,
        /// The MCAP message sequence number (= frame index).
        sequence: u32,
        /// Byte offset inside the message (CDR header included).
        offset_in_message: usize,
        /// What was wrong.
        what: String,
    },
    /// A known topic uses a schema or message encoding this reader does not understand.
    #[error(
        "{file}: channel {channel} has {found}; expected schema `{expected_schema}` (ros2msg) with message encoding `cdr`"
    )]
    UnknownSchema {
        /// The file.
        file: String,
        /// The topic.
        channel: String,
        /// The schema name, schema encoding and message encoding found.
        found: String,
        /// The schema name the topic must have.
        expected_schema: &'static str,
    },
    /// The `opg.recording` metadata record is missing, or a key in it is missing or invalid.
    #[error("{file}: metadata `opg.recording`: {what}")]
    Metadata {
        /// The file.
        file: String,
        /// What is missing or wrong.
        what: String,
    },
    /// The messages of a frame are incomplete, duplicated or out of order.
    #[error("{file}: frame {frame}: {what}")]
    FrameAssembly {
        /// The file.
        file: String,
        /// The frame index.
        frame: u32,
        /// What is wrong.
        what: String,
    },
    /// A frame breaks an invariant of the format (feature dimension, unit quaternions, time stamp
    /// range, increasing indices).
    #[error("{file}: frame {frame}: {what}")]
    InvalidFrame {
        /// The file (`<output>` for a writer without a path).
        file: String,
        /// The frame index.
        frame: u32,
        /// What is wrong.
        what: String,
    },
    /// Writing MCAP records failed.
    #[error("{file}: writing MCAP failed: {source}")]
    Write {
        /// The file (`<output>` for a writer without a path).
        file: String,
        /// What the `mcap` crate reported.
        source: mcap::McapError,
    },
    /// A rosbag2 MCAP's channels do not make frames: no segment or odometry channel, a topic
    /// option that names no channel, several candidates for one, no camera extrinsics.
    #[error("{file}: {what}")]
    BagChannels {
        /// The file.
        file: String,
        /// What is wrong, and the option that fixes it.
        what: String,
    },
    /// A message of a rosbag2 MCAP does not decode or breaks an invariant.
    #[error("{file}: topic {topic}, message logged at {log_time_ns} ns: {what}")]
    BagMessage {
        /// The file.
        file: String,
        /// The topic.
        topic: String,
        /// The message's MCAP log time (ns).
        log_time_ns: u64,
        /// What is wrong.
        what: String,
    },
}

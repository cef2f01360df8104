//! Writing recordings.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::Path;

use mcap::records::MessageHeader;
use serde::{Deserialize, Serialize};

use super::codec;
use super::error::RecordingError;
use super::schema::{self, *};
use super::{Frame, RecordingMeta};

/// Chunk compression.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Compression {
    /// Uncompressed chunks: the default, because float payloads (points, features) barely
    /// compress and this is the fastest (measurements in `docs/recording-format.md`).
    #[default]
    None,
    /// LZ4 frames.
    Lz4,
    /// Zstandard (level 3, single-threaded so that the bytes never depend on the machine).
    Zstd,
}

/// How a recording is written.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WriteOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// Target uncompressed chunk size (bytes); `None` keeps the `mcap` crate's default (1 MiB).
    pub chunk_size: Option<u64>,
}

/// The default chunk size: 4 MiB holds about 15 frames of a full recording and keeps the
/// per-chunk overhead (index records, compressor set-up) negligible.
pub const DEFAULT_CHUNK_SIZE: u64 = 4 << 20;

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            compression: Compression::default(),
            chunk_size: Some(DEFAULT_CHUNK_SIZE),
        }
    }
}

/// What a writer wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordingSummary {
    /// Frames written.
    pub frames: u64,
    /// Messages per topic (only topics with at least one message).
    pub messages_per_channel: BTreeMap<String, u64>,
    /// Segments over all frames.
    pub segments: u64,
    /// Segment points over all frames (structure points not included).
    pub points: u64,
    /// Structure points over all frames.
    pub structure_points: u64,
    /// Detections over all frames.
    pub detections: u64,
}

/// Writes frames into an MCAP recording (channels and schemas in `docs/recording-format.md`).
///
/// Frames must come with strictly increasing indices and non-decreasing stamps; each is checked
/// (unit quaternions, feature dimension) before anything of it is written.
pub struct RecordingWriter<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    file: String,
    feature_dim: u32,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<&'static str, u16>,
    last: Option<(u32, u64)>,
    summary: RecordingSummary,
}

impl<W: Write + Seek> std::fmt::Debug for RecordingWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("file", &self.file)
            .field("summary", &self.summary)
            .finish_non_exhaustive()
    }
}

/// The `opg.recording` metadata map of `meta`.
pub(crate) fn metadata_map(meta: &RecordingMeta) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("format_version".into(), FORMAT_VERSION.into()),
        ("scene".into(), meta.scene.clone()),
        ("seed".into(), meta.seed.to_string()),
        ("feature_dim".into(), meta.feature_dim.to_string()),
        ("sensor_config".into(), meta.sensor_config_json.clone()),
        ("generator".into(), meta.generator.clone()),
    ])
}

impl<W: Write + Seek> RecordingWriter<W> {
    /// Starts a recording in `w`: the MCAP header and the `opg.recording` metadata record.
    ///
    /// Errors when `meta.sensor_config_json` is not JSON or writing fails.
    pub fn new(w: W, meta: &RecordingMeta, opts: &WriteOptions) -> Result<Self, RecordingError> {
        Self::with_file_name(w, meta, opts, "<output>".into())
    }

    pub(crate) fn with_file_name(
        w: W,
        meta: &RecordingMeta,
        opts: &WriteOptions,
        file: String,
    ) -> Result<Self, RecordingError> {
        if let Err(e) = serde_json::from_str::<serde::de::IgnoredAny>(&meta.sensor_config_json) {
            return Err(RecordingError::Metadata {
                file,
                what: format!("sensor_config is not JSON: {e}"),
            });
        }
        let compression = match opts.compression {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        };
        let mcap_opts = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("opg-core/{}", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .chunk_size(opts.chunk_size)
            // Multi-threaded zstd would make the bytes depend on the machine's core count.
            .compression_threads(0);
        let wrap = |file: &String| {
            let file = file.clone();
            move |source| RecordingError::Write { file, source }
        };
        let mut mcap = mcap_opts.create(w).map_err(wrap(&file))?;
        mcap.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata: metadata_map(meta),
        })
        .map_err(wrap(&file))?;
        Ok(RecordingWriter {
            mcap,
            file,
            feature_dim: meta.feature_dim,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            last: None,
            summary: RecordingSummary::default(),
        })
    }

    fn write_err(&self) -> impl FnOnce(mcap::McapError) -> RecordingError + use<W> {
        let file = self.file.clone();
        move |source| RecordingError::Write { file, source }
    }

    /// The channel of `topic`, registered (with its schema) on first use so that a recording
    /// without, say, ground truth has no empty truth channel.
    fn channel(&mut self, topic: &'static str) -> Result<u16, RecordingError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_name = schema::schema_of_topic(topic).unwrap_or_default();
        let schema_id = match self.schemas.get(schema_name) {
            Some(&id) => id,
            None => {
                let text = schema::schema_text(schema_name).unwrap_or_default();
                let id = self
                    .mcap
                    .add_schema(schema_name, SCHEMA_ENCODING, text.as_bytes())
                    .map_err(self.write_err())?;
                self.schemas.insert(schema_name, id);
                id
            }
        };
        let id = self
            .mcap
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(self.write_err())?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    fn put(&mut self, topic: &'static str, f: &Frame, data: &[u8]) -> Result<(), RecordingError> {
        let channel_id = self.channel(topic)?;
        let header = MessageHeader {
            channel_id,
            // The sequence number is the frame index on every channel: it is what ties the
            // messages of one frame together (PoseStamped has no index field).
            sequence: f.index,
            log_time: f.stamp_ns,
            publish_time: f.stamp_ns,
        };
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(self.write_err())?;
        *self
            .summary
            .messages_per_channel
            .entry(topic.to_string())
            .or_default() += 1;
        Ok(())
    }

    /// Checks and writes one frame: the poses, the segments, the structure points and the
    /// detections, each as one message whose sequence number is `frame.index`.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        let invalid = |what: String| RecordingError::InvalidFrame {
            file: self.file.clone(),
            frame: frame.index,
            what,
        };
        if let Some((index, stamp_ns)) = self.last {
            if frame.index <= index {
                return Err(invalid(format!(
                    "index does not increase (the previous frame was {index})"
                )));
            }
            if frame.stamp_ns < stamp_ns {
                return Err(invalid(format!(
                    "stamp {} ns is before the previous frame's {stamp_ns} ns",
                    frame.stamp_ns
                )));
            }
        }
        codec::validate_frame(frame, self.feature_dim).map_err(invalid)?;
        // Encode everything first so that an error leaves no partial frame behind.
        let odom =
            codec::encode_pose_stamped(frame.stamp_ns, FRAME_ODOM, &frame.world_from_base_odom)
                .map_err(invalid)?;
        let truth = match &frame.world_from_base_truth {
            Some(t) => {
                Some(codec::encode_pose_stamped(frame.stamp_ns, FRAME_WORLD, t).map_err(invalid)?)
            }
            None => None,
        };
        let segments = codec::encode_segment_frame(frame).map_err(invalid)?;
        let structure = codec::encode_structure(frame).map_err(invalid)?;
        let detections = codec::encode_detections(frame).map_err(invalid)?;

        self.put(TOPIC_POSE_ODOM, frame, &odom)?;
        if let Some(truth) = &truth {
            self.put(TOPIC_POSE_TRUTH, frame, truth)?;
        }
        self.put(TOPIC_SEGMENTS, frame, &segments)?;
        self.put(TOPIC_STRUCTURE, frame, &structure)?;
        self.put(TOPIC_DETECTIONS, frame, &detections)?;

        let s = &mut self.summary;
        s.frames += 1;
        s.segments += frame.segments.len() as u64;
        s.points += frame
            .segments
            .iter()
            .map(|g| g.points_in_camera.len() as u64)
            .sum::<u64>();
        s.structure_points += frame.structure_points_in_camera.len() as u64;
        s.detections += frame.detections.len() as u64;
        self.last = Some((frame.index, frame.stamp_ns));
        Ok(())
    }

    /// What has been written so far.
    pub fn summary(&self) -> &RecordingSummary {
        &self.summary
    }

    /// Writes the summary section and footer, flushes, and returns the summary and the sink.
    pub fn finish_into_inner(mut self) -> Result<(RecordingSummary, W), RecordingError> {
        self.mcap.finish().map_err(self.write_err())?;
        let file = self.file.clone();
        let mut w = self.mcap.into_inner();
        w.flush().map_err(|e| RecordingError::Write {
            file,
            source: e.into(),
        })?;
        Ok((self.summary, w))
    }

    /// Writes the summary section and footer and flushes; returns what was written.
    pub fn finish(self) -> Result<RecordingSummary, RecordingError> {
        self.finish_into_inner().map(|(s, _)| s)
    }
}

/// Writes a whole recording to `path` atomically (temporary file in the same folder, then a
/// rename): on any error nothing is left at `path` (an existing file there is untouched).
pub fn write_recording_file(
    path: &Path,
    meta: &RecordingMeta,
    frames: impl IntoIterator<Item = Frame>,
    opts: &WriteOptions,
) -> Result<RecordingSummary, RecordingError> {
    let file = path.display().to_string();
    let mut failure: Option<RecordingError> = None;
    let mut summary = None;
    let result = crate::atomic::write_atomic_with(path, |w| {
        let run = || -> Result<RecordingSummary, RecordingError> {
            let mut writer = RecordingWriter::with_file_name(w, meta, opts, file.clone())?;
            for f in frames {
                writer.write_frame(&f)?;
            }
            writer.finish()
        };
        match run() {
            Ok(s) => {
                summary = Some(s);
                Ok(())
            }
            Err(e) => {
                let io = std::io::Error::other(e.to_string());
                failure = Some(e);
                Err(io)
            }
        }
    });
    match (result, failure, summary) {
        (_, Some(e), _) => Err(e),
        (Err(source), None, _) => Err(RecordingError::Io {
            path: path.to_path_buf(),
            source,
        }),
        (Ok(()), None, Some(s)) => Ok(s),
        (Ok(()), None, None) => Err(RecordingError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other("the writer produced no summary"),
        }),
    }
}

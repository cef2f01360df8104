//! Writing recordings.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::Path;

use mcap::records::MessageHeader;
use serde::{Deserialize, Serialize};

use super::cdr::CdrReader;
use super::codec;
use super::error::RecordingError;
use super::schema::{self, *};
use super::{Frame, RecordingMeta};

/// A channel that a producer adds to the format's (docs/recording-format.md, "Extra
/// channels"): one message per frame at most, ROS 2 flavoured like the rest (`ros2msg` schema,
/// little-endian CDR messages), read back by [`super::RecordingReader::read_extras`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExtraChannel {
    /// The topic, e.g. `/opg/sim/truth`; not one of the format's.
    pub topic: String,
    /// The schema's name, e.g. `opg_sim_msgs/msg/FrameTruth`.
    pub schema_name: String,
    /// The `ros2msg` schema text: the definition, then its dependencies (see
    /// [`super::ros2msg_schema`]).
    pub schema_text: String,
}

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
    /// Schema name → id.
    schemas: BTreeMap<String, u16>,
    /// Topic → (channel id, the extra channel it was registered with; `None` for the format's).
    channels: BTreeMap<String, (u16, Option<ExtraChannel>)>,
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

    /// The id of schema `name`, registered with `text` on first use.
    fn schema(&mut self, name: &str, text: &str) -> Result<u16, RecordingError> {
        if let Some(&id) = self.schemas.get(name) {
            return Ok(id);
        }
        let id = self
            .mcap
            .add_schema(name, SCHEMA_ENCODING, text.as_bytes())
            .map_err(self.write_err())?;
        self.schemas.insert(name.to_string(), id);
        Ok(id)
    }

    /// The channel of the format's `topic`, registered (with its schema) on first use so that a
    /// recording without, say, ground truth has no empty truth channel.
    fn channel(&mut self, topic: &'static str) -> Result<u16, RecordingError> {
        if let Some(&(id, _)) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_name = schema::schema_of_topic(topic).unwrap_or_default();
        let text = schema::schema_text(schema_name).unwrap_or_default();
        let schema_id = self.schema(schema_name, &text)?;
        let id = self
            .mcap
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(self.write_err())?;
        self.channels.insert(topic.to_string(), (id, None));
        Ok(id)
    }

    /// The channel of an extra channel, registered on first use (checked before: its topic is
    /// not the format's and it keeps one schema).
    fn extra_channel(&mut self, ch: &ExtraChannel) -> Result<u16, RecordingError> {
        if let Some(&(id, _)) = self.channels.get(&ch.topic) {
            return Ok(id);
        }
        let schema_id = self.schema(&ch.schema_name, &ch.schema_text)?;
        let id = self
            .mcap
            .add_channel(schema_id, &ch.topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(self.write_err())?;
        self.channels
            .insert(ch.topic.clone(), (id, Some(ch.clone())));
        Ok(id)
    }

    fn put(
        &mut self,
        channel_id: u16,
        topic: &str,
        f: &Frame,
        data: &[u8],
    ) -> Result<(), RecordingError> {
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

    fn put_format(
        &mut self,
        topic: &'static str,
        f: &Frame,
        data: &[u8],
    ) -> Result<(), RecordingError> {
        let id = self.channel(topic)?;
        self.put(id, topic, f, data)
    }

    /// Why `extras` cannot go with a frame: a topic of the format, one topic twice, a topic
    /// registered earlier with another schema, a schema whose name or text differs from an
    /// earlier one of that name, or a message that is not little-endian CDR.
    fn check_extras(&self, extras: &[(&ExtraChannel, &[u8])]) -> Result<(), String> {
        for (i, (ch, data)) in extras.iter().enumerate() {
            if schema::schema_of_topic(&ch.topic).is_some() {
                return Err(format!(
                    "extra channel {} is a topic of the format",
                    ch.topic
                ));
            }
            if ch.topic.is_empty() || ch.schema_name.is_empty() {
                return Err("an extra channel has an empty topic or schema name".into());
            }
            if extras[..i].iter().any(|(c, _)| c.topic == ch.topic) {
                return Err(format!(
                    "extra channel {} appears twice in one frame",
                    ch.topic
                ));
            }
            if let Some((_, Some(earlier))) = self.channels.get(&ch.topic)
                && earlier != *ch
            {
                return Err(format!(
                    "extra channel {} was registered with schema {}; it cannot change",
                    ch.topic, earlier.schema_name
                ));
            }
            let same_name_other_text = self.channels.values().any(|(_, c)| {
                c.as_ref().is_some_and(|c| {
                    c.schema_name == ch.schema_name && c.schema_text != ch.schema_text
                })
            });
            if same_name_other_text || schema::schema_text(&ch.schema_name).is_some() {
                return Err(format!(
                    "extra channel {}: schema name {} is already used for another definition",
                    ch.topic, ch.schema_name
                ));
            }
            CdrReader::new(data).map_err(|e| format!("extra channel {}: {}", ch.topic, e.what))?;
        }
        Ok(())
    }

    /// Checks and writes one frame: the poses, the segments, the structure points and the
    /// detections, each as one message whose sequence number is `frame.index`.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        self.write_frame_with_extras(frame, &[])
    }

    /// [`RecordingWriter::write_frame`], followed by one message on each extra channel (a
    /// producer's own data about the frame, e.g. the simulator's ground truth): `(channel, CDR
    /// message)`, with the frame's sequence number and stamp. A channel is registered the first
    /// time it is used. Everything is checked before anything of the frame is written.
    ///
    /// # Errors
    /// [`RecordingError::InvalidFrame`] for an invalid frame, an extra channel on a topic of the
    /// format, one topic twice, a channel whose schema differs from its earlier messages', or a
    /// message without the little-endian CDR header; [`RecordingError::Write`] when writing fails.
    pub fn write_frame_with_extras(
        &mut self,
        frame: &Frame,
        extras: &[(&ExtraChannel, &[u8])],
    ) -> Result<(), RecordingError> {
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
        self.check_extras(extras).map_err(invalid)?;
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

        self.put_format(TOPIC_POSE_ODOM, frame, &odom)?;
        if let Some(truth) = &truth {
            self.put_format(TOPIC_POSE_TRUTH, frame, truth)?;
        }
        self.put_format(TOPIC_SEGMENTS, frame, &segments)?;
        self.put_format(TOPIC_STRUCTURE, frame, &structure)?;
        self.put_format(TOPIC_DETECTIONS, frame, &detections)?;
        for (ch, data) in extras {
            let id = self.extra_channel(ch)?;
            self.put(id, &ch.topic, frame, data)?;
        }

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
    write_recording_file_with(path, meta, opts, |writer| {
        for f in frames {
            writer.write_frame(&f)?;
        }
        Ok(())
    })
}

/// Writes a recording to `path` atomically, like [`write_recording_file`], with the frames
/// written by `fill` (e.g. through [`RecordingWriter::write_frame_with_extras`]); the writer is
/// finished afterwards. When `fill` or finishing fails, nothing is left at `path`.
pub fn write_recording_file_with(
    path: &Path,
    meta: &RecordingMeta,
    opts: &WriteOptions,
    fill: impl FnOnce(
        &mut RecordingWriter<&mut std::io::BufWriter<&mut std::fs::File>>,
    ) -> Result<(), RecordingError>,
) -> Result<RecordingSummary, RecordingError> {
    let file = path.display().to_string();
    let mut failure: Option<RecordingError> = None;
    let mut summary = None;
    let result = crate::atomic::write_atomic_with(path, |w| {
        let run = || -> Result<RecordingSummary, RecordingError> {
            let mut writer = RecordingWriter::with_file_name(w, meta, opts, file.clone())?;
            fill(&mut writer)?;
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

//! Reading recordings: a streaming [`RecordingReader`] over any [`Read`], and whole-file helpers.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::cdr::CdrError;
use super::codec::{self, DetectionsPart, SegmentFramePart};
use super::error::RecordingError;
use super::schema::*;
use super::{Frame, Pose3, RecordingMeta};

/// The largest record (or chunk, compressed or not) a reader accepts: far above what a writer
/// produces (4 MiB chunks), low enough that a corrupt length cannot exhaust memory.
pub const MAX_RECORD_BYTES: usize = 512 << 20;

/// A whole recording in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The `opg.recording` metadata.
    pub meta: RecordingMeta,
    /// The frames, in index order.
    pub frames: Vec<Frame>,
}

impl Recording {
    /// Reads a recording from bytes (errors name the file `<memory>`).
    pub fn from_bytes(bytes: &[u8]) -> Result<Recording, RecordingError> {
        RecordingReader::with_file_name(bytes, "<memory>".into())?.read_all()
    }
}

/// Reads the recording at `path` whole.
pub fn read_recording(path: &Path) -> Result<Recording, RecordingError> {
    RecordingReader::open(path)?.read_all()
}

/// The messages of a frame's extra channels (those asked for with
/// [`RecordingReader::read_extras`]): topic → the CDR message (encapsulation header included).
pub type FrameExtras = BTreeMap<String, Vec<u8>>;

/// Reads the recording at `path` whole, with the messages of the extra channels `topics`
/// (see [`RecordingReader::read_extras`]): one [`FrameExtras`] per frame, in frame order.
pub fn read_recording_with_extras(
    path: &Path,
    topics: &[&str],
) -> Result<(Recording, Vec<FrameExtras>), RecordingError> {
    let mut r = RecordingReader::open(path)?;
    r.read_extras(topics.iter().copied());
    let mut frames = Vec::new();
    let mut extras = Vec::new();
    while let Some(next) = r.next_with_extras() {
        let (f, x) = next?;
        frames.push(f);
        extras.push(x);
    }
    let meta = r.meta().clone();
    Ok((Recording { meta, frames }, extras))
}

/// The part of the recording a topic carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    Odom,
    Truth,
    Segments,
    Structure,
    Detections,
    /// An extra channel asked for: its index in `extra_topics`.
    Extra(usize),
}

/// What a channel carries.
#[derive(Clone, Debug)]
enum Channel {
    /// A topic of the format.
    Format(Part),
    /// Any other topic (ignored unless asked for as an extra).
    Other(String),
}

impl Part {
    fn of_topic(topic: &str) -> Option<Part> {
        Some(match topic {
            TOPIC_POSE_ODOM => Part::Odom,
            TOPIC_POSE_TRUTH => Part::Truth,
            TOPIC_SEGMENTS => Part::Segments,
            TOPIC_STRUCTURE => Part::Structure,
            TOPIC_DETECTIONS => Part::Detections,
            _ => return None,
        })
    }

    fn topic(self) -> &'static str {
        match self {
            Part::Odom => TOPIC_POSE_ODOM,
            Part::Truth => TOPIC_POSE_TRUTH,
            Part::Segments => TOPIC_SEGMENTS,
            Part::Structure => TOPIC_STRUCTURE,
            Part::Detections => TOPIC_DETECTIONS,
            Part::Extra(_) => "an extra channel",
        }
    }
}

/// A decoded message.
enum Decoded {
    Pose(u64, Pose3),
    Segments(SegmentFramePart),
    Structure(u64, Vec<[f32; 3]>),
    Detections(DetectionsPart),
    Extra(Vec<u8>),
}

/// The messages of one frame collected so far.
#[derive(Default)]
struct Partial {
    odom: Option<(u64, Pose3)>,
    truth: Option<(u64, Pose3)>,
    segments: Option<SegmentFramePart>,
    structure: Option<(u64, Vec<[f32; 3]>)>,
    detections: Option<DetectionsPart>,
    extras: FrameExtras,
}

/// Streams the frames of a recording in order, holding one frame at a time.
///
/// The `opg.recording` metadata must precede the first message (the writer puts it right after
/// the MCAP header); the messages of one frame must be contiguous and frames in increasing index
/// order (the writer's order). Topics other than the five of the format are ignored, so a
/// recording may carry other ROS 2 topics.
pub struct RecordingReader<R: Read> {
    source: R,
    file: String,
    linear: LinearReader,
    consumed: u64,
    meta: Option<RecordingMeta>,
    /// Schema id → (name, encoding).
    schemas: BTreeMap<u16, (String, String)>,
    /// Channel id → what it carries.
    channels: BTreeMap<u16, Channel>,
    /// The extra topics whose messages are kept (see [`RecordingReader::read_extras`]).
    extra_topics: Vec<String>,
    /// The frame being assembled.
    current: Option<(u32, Partial)>,
    /// The index of the last frame handed out.
    last_done: Option<u32>,
    /// A message that began the next frame, decoded while finishing the current one.
    lookahead: Option<(u32, Part, Decoded)>,
    finished: bool,
    failed: bool,
}

impl<R: Read> std::fmt::Debug for RecordingReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingReader")
            .field("file", &self.file)
            .field("meta", &self.meta)
            .finish_non_exhaustive()
    }
}

impl RecordingReader<std::io::BufReader<std::fs::File>> {
    /// Opens the recording at `path` and reads up to its metadata.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let f = std::fs::File::open(path).map_err(|source| RecordingError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        RecordingReader::with_file_name(
            std::io::BufReader::with_capacity(1 << 20, f),
            path.display().to_string(),
        )
    }
}

/// What one step of the record loop produced.
enum Step {
    Message(u32, Part, Decoded),
    Metadata,
    Other,
    End,
}

/// The MCAP reader both opg recordings and rosbag2 files are read with: every CRC checked, no
/// bytes after the end magic, records at most [`MAX_RECORD_BYTES`].
pub(super) fn linear_reader() -> LinearReader {
    LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(MAX_RECORD_BYTES),
    )
}

/// Answers `linear`'s request for `need` bytes from `source` (named `file` in errors); returns
/// how many were read (0 at the end of the file).
pub(super) fn read_into(
    linear: &mut LinearReader,
    need: usize,
    source: &mut impl Read,
    file: &str,
) -> Result<usize, RecordingError> {
    let buf = linear.insert(need);
    let n = loop {
        match source.read(buf) {
            Ok(n) => break n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(source) => {
                return Err(RecordingError::Io {
                    path: std::path::PathBuf::from(file),
                    source,
                });
            }
        }
    };
    linear.notify_read(n);
    Ok(n)
}

impl<R: Read> RecordingReader<R> {
    /// Starts reading `source` (named `file` in errors) and reads up to the metadata record.
    pub fn with_file_name(source: R, file: String) -> Result<Self, RecordingError> {
        let mut r = RecordingReader {
            source,
            file,
            linear: linear_reader(),
            consumed: 0,
            meta: None,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            extra_topics: Vec::new(),
            current: None,
            last_done: None,
            lookahead: None,
            finished: false,
            failed: false,
        };
        loop {
            match r.step()? {
                Step::Metadata => break,
                Step::Message(..) | Step::End => {
                    return Err(RecordingError::Metadata {
                        file: r.file.clone(),
                        what: format!(
                            "no `{METADATA_NAME}` metadata record before the first message"
                        ),
                    });
                }
                Step::Other => {}
            }
        }
        Ok(r)
    }

    /// The recording's metadata.
    pub fn meta(&self) -> &RecordingMeta {
        // Set by the constructor before it returns.
        self.meta.as_ref().unwrap_or(&EMPTY_META)
    }

    /// Also keeps the messages of `topics` (extra channels, not the format's: a producer's own,
    /// such as the simulator's ground truth), one message per frame at most, handed out by
    /// [`RecordingReader::next_with_extras`]. A topic absent from the file gives no messages.
    pub fn read_extras<S: Into<String>>(&mut self, topics: impl IntoIterator<Item = S>) {
        for t in topics {
            let t = t.into();
            if !self.extra_topics.contains(&t) {
                self.extra_topics.push(t);
            }
        }
    }

    /// The next frame with its extra channels' messages (see [`RecordingReader::read_extras`]);
    /// `None` at the end and after an error.
    pub fn next_with_extras(&mut self) -> Option<Result<(Frame, FrameExtras), RecordingError>> {
        if self.failed {
            return None;
        }
        match self.next_frame() {
            Ok(f) => f.map(Ok),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }

    /// Reads all remaining frames.
    pub fn read_all(mut self) -> Result<Recording, RecordingError> {
        let mut frames = Vec::new();
        for f in self.by_ref() {
            frames.push(f?);
        }
        Ok(Recording {
            meta: self.meta().clone(),
            frames,
        })
    }

    fn assembly_err(&self, frame: u32, what: String) -> RecordingError {
        RecordingError::FrameAssembly {
            file: self.file.clone(),
            frame,
            what,
        }
    }

    /// Reads records until something of interest: a message of a known topic (decoded), the
    /// metadata, or the end of the file.
    fn step(&mut self) -> Result<Step, RecordingError> {
        let RecordingReader {
            source,
            file,
            linear,
            consumed,
            meta,
            schemas,
            channels,
            extra_topics,
            ..
        } = self;
        let mcap_err = |consumed: u64, source: mcap::McapError| RecordingError::Mcap {
            file: file.clone(),
            offset: consumed,
            source,
        };
        loop {
            let event = match linear.next_event() {
                None => return Ok(Step::End),
                Some(Err(e)) => return Err(mcap_err(*consumed, e)),
                Some(Ok(ev)) => ev,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    *consumed += read_into(linear, need, source, file)? as u64;
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = mcap::parse_record(opcode, data).map_err(|e| mcap_err(*consumed, e))?;
            match record {
                Record::Schema { header, .. } => {
                    if header.id == 0 {
                        return Err(mcap_err(*consumed, mcap::McapError::InvalidSchemaId));
                    }
                    schemas.insert(header.id, (header.name, header.encoding));
                }
                Record::Channel(ch) => {
                    let Some(part) = Part::of_topic(&ch.topic) else {
                        channels.insert(ch.id, Channel::Other(ch.topic));
                        continue;
                    };
                    let expected = schema_of_topic(&ch.topic).unwrap_or_default();
                    let (schema_name, schema_encoding) = match schemas.get(&ch.schema_id) {
                        Some((n, e)) => (n.clone(), e.clone()),
                        None => (
                            format!("<no schema with id {}>", ch.schema_id),
                            String::new(),
                        ),
                    };
                    if schema_name != expected
                        || schema_encoding != SCHEMA_ENCODING
                        || ch.message_encoding != MESSAGE_ENCODING
                    {
                        return Err(RecordingError::UnknownSchema {
                            file: file.clone(),
                            channel: ch.topic,
                            found: format!(
                                "schema `{schema_name}` ({schema_encoding}) with message encoding `{}`",
                                ch.message_encoding
                            ),
                            expected_schema: expected,
                        });
                    }
                    channels.insert(ch.id, Channel::Format(part));
                }
                Record::Metadata(m) if m.name == METADATA_NAME => {
                    if meta.is_some() {
                        return Err(RecordingError::Metadata {
                            file: file.clone(),
                            what: "the record appears more than once".into(),
                        });
                    }
                    *meta =
                        Some(
                            parse_meta(&m.metadata).map_err(|what| RecordingError::Metadata {
                                file: file.clone(),
                                what,
                            })?,
                        );
                    return Ok(Step::Metadata);
                }
                Record::Message { header, data } => {
                    let part = match channels.get(&header.channel_id) {
                        Some(Channel::Format(p)) => *p,
                        Some(Channel::Other(topic)) => {
                            match extra_topics.iter().position(|t| t == topic) {
                                Some(i) if meta.is_some() => {
                                    return Ok(Step::Message(
                                        header.sequence,
                                        Part::Extra(i),
                                        Decoded::Extra(data.into_owned()),
                                    ));
                                }
                                _ => continue,
                            }
                        }
                        None => {
                            return Err(mcap_err(
                                *consumed,
                                mcap::McapError::UnknownChannel(header.sequence, header.channel_id),
                            ));
                        }
                    };
                    if meta.is_none() {
                        return Ok(Step::Message(
                            header.sequence,
                            part,
                            Decoded::Pose(0, Pose3::IDENTITY),
                        ));
                    }
                    let decoded = decode(part, &data).map_err(|e| RecordingError::Decode {
                        file: file.clone(),
                        channel: part.topic().into(),
                        sequence: header.sequence,
                        offset_in_message: e.offset,
                        what: e.what,
                    })?;
                    return Ok(Step::Message(header.sequence, part, decoded));
                }
                _ => return Ok(Step::Other),
            }
        }
    }

    /// Adds a decoded message to the current frame; returns a finished frame when the message
    /// begins the next one.
    fn add(
        &mut self,
        seq: u32,
        part: Part,
        decoded: Decoded,
    ) -> Result<Option<(Frame, FrameExtras)>, RecordingError> {
        let topic = self.topic_name(part);
        match &self.current {
            Some((index, _)) if seq == *index => {}
            Some((index, _)) if seq > *index => {
                let index = *index;
                self.lookahead = Some((seq, part, decoded));
                return self.finish_current(index).map(Some);
            }
            Some((index, _)) => {
                return Err(self.assembly_err(
                    seq,
                    format!(
                        "a message on {topic} arrives while frame {index} is being read; frames must be contiguous and in increasing index order"
                    ),
                ));
            }
            None => {
                if let Some(done) = self.last_done.filter(|&d| seq <= d) {
                    return Err(self.assembly_err(
                        seq,
                        format!(
                            "a message on {topic} arrives after frame {done}; frames must be contiguous and in increasing index order"
                        ),
                    ));
                }
                self.current = Some((seq, Partial::default()));
            }
        }
        let file = self.file.clone();
        let Some((_, p)) = self.current.as_mut() else {
            return Ok(None);
        };
        let dup = || RecordingError::FrameAssembly {
            file: file.clone(),
            frame: seq,
            what: format!("more than one message on {topic}"),
        };
        match (part, decoded) {
            (Part::Odom, Decoded::Pose(t, q)) if p.odom.is_none() => p.odom = Some((t, q)),
            (Part::Truth, Decoded::Pose(t, q)) if p.truth.is_none() => p.truth = Some((t, q)),
            (Part::Segments, Decoded::Segments(s)) if p.segments.is_none() => p.segments = Some(s),
            (Part::Structure, Decoded::Structure(t, s)) if p.structure.is_none() => {
                p.structure = Some((t, s))
            }
            (Part::Detections, Decoded::Detections(d)) if p.detections.is_none() => {
                p.detections = Some(d)
            }
            (Part::Extra(_), Decoded::Extra(bytes)) if !p.extras.contains_key(&topic) => {
                p.extras.insert(topic, bytes);
            }
            _ => return Err(dup()),
        }
        Ok(None)
    }

    /// The topic of `part`, for messages.
    fn topic_name(&self, part: Part) -> String {
        match part {
            Part::Extra(i) => self.extra_topics.get(i).cloned().unwrap_or_default(),
            p => p.topic().to_string(),
        }
    }

    /// Checks the current frame for completeness and consistency and turns it into a [`Frame`]
    /// (with its extras).
    fn finish_current(&mut self, index: u32) -> Result<(Frame, FrameExtras), RecordingError> {
        let Some((_, p)) = self.current.take() else {
            return Err(self.assembly_err(index, "no messages".into()));
        };
        let missing =
            |part: Part| self.assembly_err(index, format!("no message on {}", part.topic()));
        let (stamp_ns, world_from_base_odom) = p.odom.ok_or_else(|| missing(Part::Odom))?;
        let seg = p.segments.ok_or_else(|| missing(Part::Segments))?;
        let (structure_stamp, structure_points_in_camera) =
            p.structure.ok_or_else(|| missing(Part::Structure))?;
        let det = p.detections.ok_or_else(|| missing(Part::Detections))?;
        let bad = |what: String| self.assembly_err(index, what);
        for (topic, fi) in [
            (TOPIC_SEGMENTS, seg.frame_index),
            (TOPIC_DETECTIONS, det.frame_index),
        ] {
            if fi != index {
                return Err(bad(format!(
                    "{topic} says frame_index {fi} but its message sequence is {index}"
                )));
            }
        }
        let stamps = [
            (TOPIC_POSE_TRUTH, p.truth.map(|t| t.0)),
            (TOPIC_SEGMENTS, Some(seg.stamp_ns)),
            (TOPIC_STRUCTURE, Some(structure_stamp)),
            (TOPIC_DETECTIONS, Some(det.stamp_ns)),
        ];
        for (topic, s) in stamps {
            if let Some(s) = s.filter(|&s| s != stamp_ns) {
                return Err(bad(format!(
                    "{topic} is stamped {s} ns but {TOPIC_POSE_ODOM} {stamp_ns} ns"
                )));
            }
        }
        let frame = Frame {
            index,
            stamp_ns,
            world_from_base_odom,
            world_from_base_truth: p.truth.map(|t| t.1),
            world_from_camera: seg.world_from_camera,
            intrinsics: seg.intrinsics,
            segments: seg.segments,
            structure_points_in_camera,
            detections: det.detections,
            detection_fov_rad: det.fov_rad,
        };
        codec::validate_frame(&frame, self.meta().feature_dim).map_err(|what| {
            RecordingError::InvalidFrame {
                file: self.file.clone(),
                frame: index,
                what,
            }
        })?;
        // After the invariants, so that a bad quaternion is reported as such.
        if det.world_from_base != frame.world_from_base_odom {
            return Err(self.assembly_err(
                index,
                format!("{TOPIC_DETECTIONS} world_from_base differs from {TOPIC_POSE_ODOM}"),
            ));
        }
        self.last_done = Some(index);
        Ok((frame, p.extras))
    }

    fn next_frame(&mut self) -> Result<Option<(Frame, FrameExtras)>, RecordingError> {
        if let Some((seq, part, decoded)) = self.lookahead.take()
            && let Some(f) = self.add(seq, part, decoded)?
        {
            return Ok(Some(f));
        }
        loop {
            if self.finished {
                return Ok(None);
            }
            match self.step()? {
                Step::Message(seq, part, decoded) => {
                    if let Some(f) = self.add(seq, part, decoded)? {
                        return Ok(Some(f));
                    }
                }
                Step::Metadata => {
                    return Err(RecordingError::Metadata {
                        file: self.file.clone(),
                        what: "the record appears more than once".into(),
                    });
                }
                Step::Other => {}
                Step::End => {
                    self.finished = true;
                    return match self.current.as_ref().map(|c| c.0) {
                        Some(index) => self.finish_current(index).map(Some),
                        None => Ok(None),
                    };
                }
            }
        }
    }
}

impl<R: Read> Iterator for RecordingReader<R> {
    type Item = Result<Frame, RecordingError>;

    /// The next frame; after an error, `None`.
    fn next(&mut self) -> Option<Self::Item> {
        self.next_with_extras().map(|r| r.map(|(f, _)| f))
    }
}

static EMPTY_META: RecordingMeta = RecordingMeta {
    scene: String::new(),
    seed: 0,
    feature_dim: 0,
    sensor_config_json: String::new(),
    generator: String::new(),
};

fn decode(part: Part, data: &[u8]) -> Result<Decoded, CdrError> {
    Ok(match part {
        Part::Odom | Part::Truth => {
            let (t, p) = codec::decode_pose_stamped(data)?;
            Decoded::Pose(t, p)
        }
        Part::Segments => Decoded::Segments(codec::decode_segment_frame(data)?),
        Part::Structure => {
            let (t, s) = codec::decode_structure(data)?;
            Decoded::Structure(t, s)
        }
        Part::Detections => Decoded::Detections(codec::decode_detections(data)?),
        Part::Extra(_) => Decoded::Extra(data.to_vec()),
    })
}

/// Parses the `opg.recording` metadata map.
fn parse_meta(m: &BTreeMap<String, String>) -> Result<RecordingMeta, String> {
    let get = |k: &str| m.get(k).ok_or_else(|| format!("key `{k}` is missing"));
    let version = get("format_version")?;
    if version != FORMAT_VERSION {
        return Err(format!(
            "format_version is `{version}`; this reader understands `{FORMAT_VERSION}`"
        ));
    }
    let seed = get("seed")?;
    let seed = seed
        .parse()
        .map_err(|_| format!("seed `{seed}` is not an unsigned 64-bit integer"))?;
    let dim = get("feature_dim")?;
    let feature_dim = dim
        .parse()
        .map_err(|_| format!("feature_dim `{dim}` is not an unsigned 32-bit integer"))?;
    let sensor_config_json = get("sensor_config")?.clone();
    if let Err(e) = serde_json::from_str::<serde::de::IgnoredAny>(&sensor_config_json) {
        return Err(format!("sensor_config is not JSON: {e}"));
    }
    Ok(RecordingMeta {
        scene: get("scene")?.clone(),
        seed,
        feature_dim,
        sensor_config_json,
        generator: get("generator")?.clone(),
    })
}

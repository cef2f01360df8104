//! rosbag2 MCAP as input (docs/ros.md, "Bags"): a bag that a robot recorded — segments
//! (`opg_msgs/msg/SegmentFrame`), optional structure clouds (`sensor_msgs/msg/PointCloud2`) and
//! panoramic detections (`opg_msgs/msg/PanoramicDetections`), odometry
//! (`nav_msgs/msg/Odometry`) and static transforms (`tf2_msgs/msg/TFMessage` on `/tf_static`) —
//! read into the recording's [`Frame`]s, so that `opg map` and `opg build` take it like an opg
//! recording.
//!
//! - Channels are found by schema name; a topic option picks one when several carry the schema.
//! - One frame per segment message, numbered 0, 1, … in `header.stamp` order.
//! - The base pose at a frame's stamp comes from odometry: the sample at that stamp, else the
//!   two samples around it interpolated (translation linearly, rotation by slerp), else the
//!   nearest one, never further than [`BagInput::max_odom_gap_s`]. The segment message's own
//!   `world_from_camera` is not used: a segmenter does not know the odometry.
//! - The camera's extrinsics `base_from_camera`: [`BagInput::base_from_camera`] when given, else
//!   the `/tf_static` chain from the odometry's `child_frame_id` to the segments'
//!   `header.frame_id`.
//! - Structure clouds and detections belong to the frame whose stamp they carry exactly.
//!
//! [`bag_info`] summarises any rosbag2 MCAP: its channels, message counts and, per odometry
//! channel, the path length. [`write_rosbag`] writes an opg recording's frames as such a bag.
//!
//! Every message is untrusted: a message that does not decode is an error naming the topic and
//! its log time.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use mcap::records::Record;
use mcap::sans_io::LinearReadEvent;
use nalgebra::{Isometry3, Translation3};
use serde::{Deserialize, Serialize};

use super::cdr::{CdrError, CdrReader, CdrWriter};
use super::codec::{self, DetectionsPart, SegmentFramePart};
use super::error::RecordingError;
use super::read::{linear_reader, read_into};
use super::schema::*;
use super::{Frame, Pose3, RecordingMeta};

/// The conventional topics of a bag, tried first when several channels carry one schema, and
/// the topics [`write_rosbag`] writes.
pub const BAG_TOPIC_ODOM: &str = "/odom";
/// The segments' topic.
pub const BAG_TOPIC_SEGMENTS: &str = "/segments";
/// The structure clouds' topic.
pub const BAG_TOPIC_STRUCTURE: &str = "/structure";
/// The panoramic detections' topic.
pub const BAG_TOPIC_DETECTIONS: &str = "/detections";
/// The static transforms' topic.
pub const BAG_TOPIC_TF_STATIC: &str = "/tf_static";

/// How a rosbag2 MCAP is read ([`read_rosbag`]). `None` topics are found by schema.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BagInput {
    /// The `opg_msgs/msg/SegmentFrame` topic.
    pub segments_topic: Option<String>,
    /// The `nav_msgs/msg/Odometry` topic.
    pub odom_topic: Option<String>,
    /// The `sensor_msgs/msg/PointCloud2` topic of structure points (in the camera frame); by
    /// default the one PointCloud2 channel, if there is exactly one.
    pub structure_topic: Option<String>,
    /// The `opg_msgs/msg/PanoramicDetections` topic.
    pub detections_topic: Option<String>,
    /// The camera's pose on the base; `None`: from `/tf_static`.
    pub base_from_camera: Option<Pose3>,
    /// The largest time (s) between a frame and the odometry samples its pose comes from.
    pub max_odom_gap_s: f64,
}

impl Default for BagInput {
    fn default() -> Self {
        BagInput {
            segments_topic: None,
            odom_topic: None,
            structure_topic: None,
            detections_topic: None,
            base_from_camera: None,
            max_odom_gap_s: 0.5,
        }
    }
}

/// Where a bag's frames came from: the topics and transforms [`read_rosbag`] used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BagSources {
    /// The segments' topic.
    pub segments_topic: String,
    /// The odometry topic.
    pub odom_topic: String,
    /// The structure topic, if any.
    pub structure_topic: Option<String>,
    /// The detections topic, if any.
    pub detections_topic: Option<String>,
    /// The odometry's `child_frame_id` (the base frame).
    pub base_frame: String,
    /// The segments' `header.frame_id` (the camera frame).
    pub camera_frame: String,
    /// The camera's extrinsics used.
    pub base_from_camera: Pose3,
    /// `option` or the `/tf_static` topic they came from.
    pub base_from_camera_source: String,
    /// Odometry samples read.
    pub odom_samples: usize,
    /// Frames whose pose was interpolated between two samples (the others matched a sample's
    /// stamp, or took the nearest one).
    pub frames_interpolated: usize,
    /// Frames that took the nearest sample (at the ends, or beside a gap).
    pub frames_nearest: usize,
    /// Frames with a structure cloud.
    pub frames_with_structure: usize,
    /// Frames with detections.
    pub frames_with_detections: usize,
}

/// A bag read into frames.
#[derive(Clone, Debug, PartialEq)]
pub struct BagRecording {
    /// A description like a recording's metadata: the scene is the file's name, the generator
    /// the bag's MCAP library, the sensor configuration the [`BagSources`] as JSON.
    pub meta: RecordingMeta,
    /// The frames, in stamp order.
    pub frames: Vec<Frame>,
    /// What was read from where.
    pub sources: BagSources,
}

/// A channel of a bag.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BagChannel {
    /// The topic.
    pub topic: String,
    /// The schema's name (`nav_msgs/msg/Odometry`), empty without a schema.
    pub schema: String,
    /// The schema encoding (`ros2msg`).
    pub schema_encoding: String,
    /// The message encoding (`cdr`).
    pub message_encoding: String,
    /// Messages on it.
    pub messages: u64,
}

/// The odometry of one `nav_msgs/msg/Odometry` channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OdometryInfo {
    /// The topic.
    pub topic: String,
    /// Messages.
    pub messages: u64,
    /// `header.frame_id` of the first message.
    pub frame_id: String,
    /// `child_frame_id` of the first message.
    pub child_frame_id: String,
    /// The length (m) of the polyline through the positions, in the bag's order.
    pub path_length_m: f64,
    /// The first and last header stamps (ns).
    pub first_stamp_ns: u64,
    /// The last header stamp (ns).
    pub last_stamp_ns: u64,
    /// The first position (m, in `frame_id`).
    pub first_position_m: [f64; 3],
    /// The last position (m, in `frame_id`).
    pub last_position_m: [f64; 3],
}

/// What [`bag_info`] reports of a rosbag2 MCAP.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BagInfo {
    /// The MCAP profile (`ros2`).
    pub profile: String,
    /// The library that wrote it.
    pub library: String,
    /// Whether it is an opg recording (it has the `opg.recording` metadata record).
    pub opg_recording: bool,
    /// Messages in all.
    pub messages: u64,
    /// The first and last log times (ns; 0 without messages).
    pub first_log_time_ns: u64,
    /// The last log time (ns).
    pub last_log_time_ns: u64,
    /// The channels, by topic.
    pub channels: Vec<BagChannel>,
    /// Every `nav_msgs/msg/Odometry` channel decoded.
    pub odometry: Vec<OdometryInfo>,
}

impl BagInfo {
    /// A few lines for a person.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "profile `{}`, written by `{}`{}: {} messages over {:.2} s\n",
            self.profile,
            self.library,
            if self.opg_recording {
                " (an opg recording)"
            } else {
                ""
            },
            self.messages,
            self.last_log_time_ns.saturating_sub(self.first_log_time_ns) as f64 * 1e-9
        );
        let width = self
            .channels
            .iter()
            .map(|c| c.topic.len())
            .max()
            .unwrap_or(0);
        for c in &self.channels {
            s.push_str(&format!(
                "  {:width$}  {:>7}  {}\n",
                c.topic, c.messages, c.schema
            ));
        }
        for o in &self.odometry {
            s.push_str(&format!(
                "odometry {}: {} messages, {} → {}, path length {:.3} m over {:.2} s\n",
                o.topic,
                o.messages,
                o.frame_id,
                o.child_frame_id,
                o.path_length_m,
                o.last_stamp_ns.saturating_sub(o.first_stamp_ns) as f64 * 1e-9
            ));
        }
        s
    }
}

// ---------------------------------------------------------------------------------------------
// Scanning the records

/// A channel as the scanner sees it.
#[derive(Clone, Debug)]
struct ChannelInfo {
    topic: String,
    schema: String,
    schema_encoding: String,
    message_encoding: String,
}

impl ChannelInfo {
    fn is_ros2(&self) -> bool {
        self.schema_encoding == SCHEMA_ENCODING && self.message_encoding == MESSAGE_ENCODING
    }
}

/// One message: its channel, log time and bytes.
struct Message<'a> {
    channel_id: u16,
    log_time: u64,
    data: &'a [u8],
}

/// Reads the records of an MCAP file in order, calling `on_message` for every message, after
/// the schema and channel records it refers to. Stops early when `on_message` returns false.
struct Scanner {
    file: String,
    profile: String,
    library: String,
    opg_metadata: bool,
    schemas: BTreeMap<u16, (String, String)>,
    channels: BTreeMap<u16, ChannelInfo>,
}

impl Scanner {
    fn new(file: String) -> Self {
        Scanner {
            file,
            profile: String::new(),
            library: String::new(),
            opg_metadata: false,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
        }
    }

    fn open(path: &Path) -> Result<std::io::BufReader<std::fs::File>, RecordingError> {
        let f = std::fs::File::open(path).map_err(|source| RecordingError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(std::io::BufReader::with_capacity(1 << 20, f))
    }

    fn run(
        &mut self,
        mut source: impl Read,
        on_message: &mut dyn FnMut(&Scanner, Message<'_>) -> Result<bool, RecordingError>,
    ) -> Result<(), RecordingError> {
        let mut linear = linear_reader();
        let mut consumed = 0u64;
        let file = self.file.clone();
        let mcap_err = |consumed: u64, source: mcap::McapError| RecordingError::Mcap {
            file: file.clone(),
            offset: consumed,
            source,
        };
        loop {
            let event = match linear.next_event() {
                None => return Ok(()),
                Some(Err(e)) => return Err(mcap_err(consumed, e)),
                Some(Ok(ev)) => ev,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    consumed += read_into(&mut linear, need, &mut source, &file)? as u64;
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = mcap::parse_record(opcode, data).map_err(|e| mcap_err(consumed, e))?;
            match record {
                Record::Header(h) => {
                    self.profile = h.profile;
                    self.library = h.library;
                }
                Record::Schema { header, .. } => {
                    if header.id == 0 {
                        return Err(mcap_err(consumed, mcap::McapError::InvalidSchemaId));
                    }
                    self.schemas
                        .insert(header.id, (header.name, header.encoding));
                }
                Record::Channel(ch) => {
                    let (schema, schema_encoding) = match self.schemas.get(&ch.schema_id) {
                        Some((n, e)) => (n.clone(), e.clone()),
                        None => (String::new(), String::new()),
                    };
                    self.channels.insert(
                        ch.id,
                        ChannelInfo {
                            topic: ch.topic,
                            schema,
                            schema_encoding,
                            message_encoding: ch.message_encoding,
                        },
                    );
                }
                Record::Metadata(m) if m.name == METADATA_NAME => self.opg_metadata = true,
                Record::Message { header, data } => {
                    if !self.channels.contains_key(&header.channel_id) {
                        return Err(mcap_err(
                            consumed,
                            mcap::McapError::UnknownChannel(header.sequence, header.channel_id),
                        ));
                    }
                    let go_on = on_message(
                        self,
                        Message {
                            channel_id: header.channel_id,
                            log_time: header.log_time,
                            data: &data,
                        },
                    )?;
                    if !go_on {
                        return Ok(());
                    }
                }
                _ => {}
            }
        }
    }

    fn topic(&self, channel_id: u16) -> &str {
        self.channels
            .get(&channel_id)
            .map_or("<unknown channel>", |c| c.topic.as_str())
    }

    fn decode_err(&self, m: &Message<'_>, e: CdrError) -> RecordingError {
        RecordingError::BagMessage {
            file: self.file.clone(),
            topic: self.topic(m.channel_id).to_string(),
            log_time_ns: m.log_time,
            what: format!("byte {} of the message: {}", e.offset, e.what),
        }
    }

    fn message_err(&self, m: &Message<'_>, what: String) -> RecordingError {
        RecordingError::BagMessage {
            file: self.file.clone(),
            topic: self.topic(m.channel_id).to_string(),
            log_time_ns: m.log_time,
            what,
        }
    }
}

/// Whether the MCAP file at `path` is an opg recording (its `opg.recording` metadata record
/// comes before the first message) rather than a plain rosbag2 MCAP.
///
/// # Errors
/// The file cannot be read, or its MCAP structure is broken before the first message.
pub fn is_opg_recording(path: &Path) -> Result<bool, RecordingError> {
    let mut s = Scanner::new(path.display().to_string());
    let mut found = false;
    s.run(Scanner::open(path)?, &mut |sc, _| {
        found = sc.opg_metadata;
        Ok(false)
    })?;
    Ok(found || s.opg_metadata)
}

// ---------------------------------------------------------------------------------------------
// Standard messages

/// One odometry sample: header stamp, frames, pose.
#[derive(Clone, Debug)]
struct OdomSample {
    stamp_ns: u64,
    frame_id: String,
    child_frame_id: String,
    pose: Pose3,
}

/// `nav_msgs/msg/Odometry`: header, child frame, pose (the twist and covariances are checked
/// for length and skipped).
fn decode_odometry(data: &[u8]) -> Result<OdomSample, CdrError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = codec::read_header(&mut r)?;
    let child_frame_id = r.string("child_frame_id")?;
    let pose = codec::read_pose(&mut r, "pose.pose")?;
    for i in 0..36 {
        r.f64(&format!("pose.covariance[{i}]"))?;
    }
    for f in [
        "twist.twist.linear.x",
        "twist.twist.linear.y",
        "twist.twist.linear.z",
        "twist.twist.angular.x",
        "twist.twist.angular.y",
        "twist.twist.angular.z",
    ] {
        r.f64(f)?;
    }
    for i in 0..36 {
        r.f64(&format!("twist.covariance[{i}]"))?;
    }
    r.finish()?;
    Ok(OdomSample {
        stamp_ns,
        frame_id,
        child_frame_id,
        pose,
    })
}

fn encode_odometry(stamp_ns: u64, pose: &Pose3) -> Result<Vec<u8>, String> {
    let mut w = CdrWriter::with_capacity(720);
    codec::write_header(&mut w, stamp_ns, FRAME_ODOM)?;
    w.string(FRAME_BASE)
        .map_err(|_| "child_frame_id too long".to_string())?;
    codec::write_pose(&mut w, pose);
    for _ in 0..(36 + 6 + 36) {
        w.f64(0.0);
    }
    Ok(w.into_bytes())
}

/// One static transform: `parent_from_child`.
#[derive(Clone, Debug)]
struct StaticTransform {
    parent: String,
    child: String,
    parent_from_child: Pose3,
}

/// `tf2_msgs/msg/TFMessage`.
fn decode_tf_message(data: &[u8]) -> Result<Vec<StaticTransform>, CdrError> {
    let mut r = CdrReader::new(data)?;
    // header (8 + 4 + 1) + child (4 + 1) + 7 float64.
    let n = r.seq_len(4 + 4 + 5 + 5 + 56, "transforms")?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let (_stamp, parent) = codec::read_header(&mut r)?;
        let child = r.string("transforms[].child_frame_id")?;
        let parent_from_child = codec::read_pose(&mut r, "transforms[].transform")?;
        out.push(StaticTransform {
            parent,
            child,
            parent_from_child,
        });
    }
    r.finish()?;
    Ok(out)
}

fn encode_tf_message(parent: &str, child: &str, parent_from_child: &Pose3) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(128);
    w.u32(1);
    // Frame names of a few bytes and stamp 0: nothing here can overflow.
    let _ = codec::write_header(&mut w, 0, parent);
    let _ = w.string(child);
    codec::write_pose(&mut w, parent_from_child);
    w.into_bytes()
}

/// `root_from_frame` for `frame`, walking `/tf_static` up to its root; `None` on a loop.
fn root_from(
    tf: &BTreeMap<String, (String, Isometry3<f64>)>,
    frame: &str,
) -> Option<(String, Isometry3<f64>)> {
    let mut pose = Isometry3::identity();
    let mut at = frame.to_string();
    for _ in 0..=tf.len() {
        match tf.get(&at) {
            None => return Some((at, pose)),
            Some((parent, parent_from_at)) => {
                pose = parent_from_at * pose;
                at = parent.clone();
            }
        }
    }
    None
}

/// `base_from_camera` from static transforms, if they connect the two frames.
fn lookup_static(transforms: &[StaticTransform], base: &str, camera: &str) -> Option<Pose3> {
    let tf: BTreeMap<String, (String, Isometry3<f64>)> = transforms
        .iter()
        .map(|t| {
            (
                t.child.clone(),
                (t.parent.clone(), t.parent_from_child.to_isometry()),
            )
        })
        .collect();
    let (root_b, root_from_base) = root_from(&tf, base)?;
    let (root_c, root_from_camera) = root_from(&tf, camera)?;
    (root_b == root_c).then(|| Pose3::from_isometry(&(root_from_base.inverse() * root_from_camera)))
}

fn is_tf_static(c: &ChannelInfo) -> bool {
    c.schema == TF_MESSAGE && c.topic.ends_with("tf_static")
}

// ---------------------------------------------------------------------------------------------
// bag_info

/// Summarises the rosbag2 MCAP (or opg recording) at `path`: channels, counts, and every
/// odometry channel's path length.
///
/// # Errors
/// The file cannot be read, its MCAP structure is broken, or an odometry message does not
/// decode (named by topic and log time).
pub fn bag_info(path: &Path) -> Result<BagInfo, RecordingError> {
    let mut s = Scanner::new(path.display().to_string());
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut odom: BTreeMap<u16, (OdometryInfo, [f64; 3])> = BTreeMap::new();
    let (mut first, mut last, mut total) = (u64::MAX, 0u64, 0u64);
    s.run(Scanner::open(path)?, &mut |sc, m| {
        *counts.entry(m.channel_id).or_default() += 1;
        total += 1;
        first = first.min(m.log_time);
        last = last.max(m.log_time);
        let c = &sc.channels[&m.channel_id];
        if c.schema == ODOMETRY && c.is_ros2() {
            let o = decode_odometry(m.data).map_err(|e| sc.decode_err(&m, e))?;
            codec::check_pose("pose.pose", &o.pose).map_err(|w| sc.message_err(&m, w))?;
            let p = o.pose.translation;
            match odom.get_mut(&m.channel_id) {
                None => {
                    let info = OdometryInfo {
                        topic: c.topic.clone(),
                        messages: 1,
                        frame_id: o.frame_id,
                        child_frame_id: o.child_frame_id,
                        path_length_m: 0.0,
                        first_stamp_ns: o.stamp_ns,
                        last_stamp_ns: o.stamp_ns,
                        first_position_m: p,
                        last_position_m: p,
                    };
                    odom.insert(m.channel_id, (info, p));
                }
                Some((info, prev)) => {
                    let d = (0..3).map(|i| (p[i] - prev[i]).powi(2)).sum::<f64>().sqrt();
                    info.path_length_m += d;
                    info.messages += 1;
                    info.last_stamp_ns = o.stamp_ns;
                    info.last_position_m = p;
                    *prev = p;
                }
            }
        }
        Ok(true)
    })?;
    let mut channels: Vec<BagChannel> = s
        .channels
        .iter()
        .map(|(id, c)| BagChannel {
            topic: c.topic.clone(),
            schema: c.schema.clone(),
            schema_encoding: c.schema_encoding.clone(),
            message_encoding: c.message_encoding.clone(),
            messages: counts.get(id).copied().unwrap_or(0),
        })
        .collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    let mut odometry: Vec<OdometryInfo> = odom.into_values().map(|(i, _)| i).collect();
    odometry.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(BagInfo {
        profile: s.profile,
        library: s.library,
        opg_recording: s.opg_metadata,
        messages: total,
        first_log_time_ns: if total == 0 { 0 } else { first },
        last_log_time_ns: last,
        channels,
        odometry,
    })
}

// ---------------------------------------------------------------------------------------------
// read_rosbag

/// Picks the channel of `schema`: the `given` topic, else the only channel of that schema,
/// else the one on `conventional`. `flag` names the option in errors.
fn choose(
    s: &Scanner,
    given: Option<&str>,
    schema: &'static str,
    conventional: &str,
    flag: &str,
) -> Result<Option<u16>, RecordingError> {
    let bag_err = |what: String| RecordingError::BagChannels {
        file: s.file.clone(),
        what,
    };
    if let Some(topic) = given {
        let Some((&id, c)) = s.channels.iter().find(|(_, c)| c.topic == topic) else {
            return Err(bag_err(format!(
                "no topic `{topic}` ({flag}); the bag has {}",
                topic_list(s)
            )));
        };
        if c.schema != schema || !c.is_ros2() {
            return Err(RecordingError::UnknownSchema {
                file: s.file.clone(),
                channel: topic.to_string(),
                found: format!(
                    "schema `{}` ({}) with message encoding `{}`",
                    c.schema, c.schema_encoding, c.message_encoding
                ),
                expected_schema: schema,
            });
        }
        return Ok(Some(id));
    }
    let found: Vec<(u16, &ChannelInfo)> = s
        .channels
        .iter()
        .filter(|(_, c)| c.schema == schema && c.is_ros2())
        .map(|(&id, c)| (id, c))
        .collect();
    match found.as_slice() {
        [] => Ok(None),
        [(id, _)] => Ok(Some(*id)),
        many => match many.iter().find(|(_, c)| c.topic == conventional) {
            Some((id, _)) => Ok(Some(*id)),
            None => Err(bag_err(format!(
                "{} channels carry `{schema}` ({}); choose one with {flag}",
                many.len(),
                many.iter()
                    .map(|(_, c)| c.topic.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))),
        },
    }
}

fn topic_list(s: &Scanner) -> String {
    if s.channels.is_empty() {
        return "no channels".into();
    }
    let mut v: Vec<String> = s
        .channels
        .values()
        .map(|c| format!("{} ({})", c.topic, c.schema))
        .collect();
    v.sort();
    format!("the topics {}", v.join(", "))
}

/// The pose at `stamp` from samples sorted by stamp: exact, interpolated or nearest within
/// `max_gap_ns`. Returns the pose and how (0 exact, 1 interpolated, 2 nearest).
fn pose_at(samples: &[(u64, Pose3)], stamp: u64, max_gap_ns: u64) -> Option<(Pose3, u8)> {
    let i = samples.partition_point(|s| s.0 < stamp);
    if let Some(s) = samples.get(i).filter(|s| s.0 == stamp) {
        return Some((s.1, 0));
    }
    let before = i.checked_sub(1).and_then(|j| samples.get(j));
    let after = samples.get(i);
    if let (Some(a), Some(b)) = (before, after)
        && b.0 - a.0 <= max_gap_ns
    {
        let t = (stamp - a.0) as f64 / (b.0 - a.0) as f64;
        let (pa, pb) = (a.1.to_isometry(), b.1.to_isometry());
        let tr = pa.translation.vector.lerp(&pb.translation.vector, t);
        let rot = pa
            .rotation
            .try_slerp(&pb.rotation, t, 1e-12)
            .unwrap_or(if t < 0.5 { pa.rotation } else { pb.rotation });
        let iso = Isometry3::from_parts(Translation3::from(tr), rot);
        return Some((Pose3::from_isometry(&iso), 1));
    }
    let near = [before, after]
        .into_iter()
        .flatten()
        .min_by_key(|s| s.0.abs_diff(stamp))?;
    (near.0.abs_diff(stamp) <= max_gap_ns).then_some((near.1, 2))
}

/// Reads the rosbag2 MCAP at `path` into frames (module docs).
///
/// # Errors
/// The file cannot be read or its MCAP structure is broken; no segment or odometry channel, a
/// topic option that names no channel or one of another schema, several candidates; a message
/// that does not decode or breaks an invariant (named by topic and log time); a frame without
/// odometry near its stamp; no `base_from_camera` (neither given nor on `/tf_static`).
pub fn read_rosbag(path: &Path, opts: &BagInput) -> Result<BagRecording, RecordingError> {
    let file = path.display().to_string();
    if !opts.max_odom_gap_s.is_finite() || opts.max_odom_gap_s < 0.0 {
        return Err(RecordingError::BagChannels {
            file,
            what: format!(
                "max_odom_gap_s {} is not a non-negative number of seconds",
                opts.max_odom_gap_s
            ),
        });
    }
    let max_gap_ns = (opts.max_odom_gap_s * 1e9).round() as u64;
    // Pass 1: channels, odometry of every odometry channel and static transforms (all small).
    let mut s = Scanner::new(file.clone());
    let mut odom_by_channel: BTreeMap<u16, Vec<OdomSample>> = BTreeMap::new();
    let mut statics: Vec<StaticTransform> = Vec::new();
    let mut static_topic = String::new();
    s.run(Scanner::open(path)?, &mut |sc, m| {
        let c = &sc.channels[&m.channel_id];
        if !c.is_ros2() {
            return Ok(true);
        }
        if c.schema == ODOMETRY {
            let o = decode_odometry(m.data).map_err(|e| sc.decode_err(&m, e))?;
            codec::check_pose("pose.pose", &o.pose).map_err(|w| sc.message_err(&m, w))?;
            odom_by_channel.entry(m.channel_id).or_default().push(o);
        } else if is_tf_static(c) {
            let t = decode_tf_message(m.data).map_err(|e| sc.decode_err(&m, e))?;
            for x in &t {
                codec::check_pose(
                    &format!("transform {} → {}", x.parent, x.child),
                    &x.parent_from_child,
                )
                .map_err(|w| sc.message_err(&m, w))?;
            }
            static_topic = c.topic.clone();
            statics.extend(t);
        }
        Ok(true)
    })?;
    if s.opg_metadata {
        return Err(RecordingError::BagChannels {
            file,
            what: format!(
                "this is an opg recording (it has the `{METADATA_NAME}` metadata record): read it as a recording"
            ),
        });
    }
    let bag_err = |what: String| RecordingError::BagChannels {
        file: file.clone(),
        what,
    };
    let seg_id = choose(
        &s,
        opts.segments_topic.as_deref(),
        SEGMENT_FRAME,
        BAG_TOPIC_SEGMENTS,
        "--segments-topic",
    )?
    .ok_or_else(|| {
        bag_err(format!(
            "no `{SEGMENT_FRAME}` channel: mapping fuses segments (points per mask){}; the bag has {}",
            if s.channels.values().any(|c| c.schema == PANORAMIC_DETECTIONS) {
                " and panoramic detections carry bearings only"
            } else {
                ""
            },
            topic_list(&s)
        ))
    })?;
    let odom_id = choose(
        &s,
        opts.odom_topic.as_deref(),
        ODOMETRY,
        BAG_TOPIC_ODOM,
        "--odom-topic",
    )?
    .ok_or_else(|| {
        bag_err(format!(
            "no `{ODOMETRY}` channel: the frames' poses come from odometry; the bag has {}",
            topic_list(&s)
        ))
    })?;
    let structure_id = choose(
        &s,
        opts.structure_topic.as_deref(),
        POINT_CLOUD2,
        BAG_TOPIC_STRUCTURE,
        "--structure-topic",
    )?;
    let detections_id = choose(
        &s,
        opts.detections_topic.as_deref(),
        PANORAMIC_DETECTIONS,
        BAG_TOPIC_DETECTIONS,
        "--detections-topic",
    )?;
    let topic_of = |id: u16| s.channels[&id].topic.clone();
    let odom_samples = odom_by_channel.remove(&odom_id).unwrap_or_default();
    let Some(first_odom) = odom_samples.first() else {
        return Err(bag_err(format!(
            "odometry topic {} has no messages",
            topic_of(odom_id)
        )));
    };
    let base_frame = match first_odom.child_frame_id.as_str() {
        "" => FRAME_BASE.to_string(),
        f => f.to_string(),
    };
    let mut odom: Vec<(u64, Pose3)> = odom_samples.iter().map(|o| (o.stamp_ns, o.pose)).collect();
    odom.sort_by_key(|o| o.0);

    // Pass 2: segments, structure, detections on the chosen topics.
    let mut segments: Vec<(u64, SegmentFramePart)> = Vec::new();
    let mut structure: BTreeMap<u64, (u64, String, Vec<[f32; 3]>)> = BTreeMap::new();
    let mut detections: BTreeMap<u64, (u64, DetectionsPart)> = BTreeMap::new();
    let mut s2 = Scanner::new(file.clone());
    s2.run(Scanner::open(path)?, &mut |sc, m| {
        let dup = |sc: &Scanner, stamp: u64, other: u64| {
            sc.message_err(
                &m,
                format!("a second message stamped {stamp} ns (the first was logged at {other} ns)"),
            )
        };
        if m.channel_id == seg_id {
            let part = codec::decode_segment_frame(m.data).map_err(|e| sc.decode_err(&m, e))?;
            segments.push((m.log_time, part));
        } else if Some(m.channel_id) == structure_id {
            let (stamp, frame_id, points) =
                codec::decode_structure_with_frame(m.data).map_err(|e| sc.decode_err(&m, e))?;
            if let Some(prev) = structure.get(&stamp) {
                return Err(dup(sc, stamp, prev.0));
            }
            structure.insert(stamp, (m.log_time, frame_id, points));
        } else if Some(m.channel_id) == detections_id {
            let part = codec::decode_detections(m.data).map_err(|e| sc.decode_err(&m, e))?;
            if let Some(prev) = detections.get(&part.stamp_ns) {
                return Err(dup(sc, part.stamp_ns, prev.0));
            }
            detections.insert(part.stamp_ns, (m.log_time, part));
        }
        Ok(true)
    })?;
    let seg_topic = topic_of(seg_id);
    let Some(first_seg) = segments.first() else {
        return Err(bag_err(format!(
            "segment topic {seg_topic} has no messages"
        )));
    };
    let camera_frame = first_seg.1.frame_id.clone();
    let (base_from_camera, base_from_camera_source) = match (&opts.base_from_camera, &camera_frame)
    {
        (Some(p), _) => {
            codec::check_pose("base_from_camera", p).map_err(bag_err)?;
            (*p, "option".to_string())
        }
        (None, c) if *c == base_frame => (Pose3::IDENTITY, "identity (one frame)".into()),
        (None, c) => match lookup_static(&statics, &base_frame, c) {
            Some(p) => (p, static_topic.clone()),
            None => {
                return Err(bag_err(format!(
                    "no transform from the base frame `{base_frame}` (the odometry's child_frame_id) to the segments' frame `{c}`: {}; give base_from_camera (opg: --base-from-camera x,y,z,qx,qy,qz,qw)",
                    if statics.is_empty() {
                        "the bag has no /tf_static transforms".to_string()
                    } else {
                        format!("{static_topic} does not connect them")
                    }
                )));
            }
        },
    };
    let base_from_camera_iso = base_from_camera.to_isometry();
    segments.sort_by_key(|(_, p)| p.stamp_ns);
    let mut frames = Vec::with_capacity(segments.len());
    // The dimension of the first feature; every other must match it.
    let feature_dim = segments
        .iter()
        .flat_map(|(_, p)| p.segments.first())
        .map(|s| s.feature.len())
        .chain(
            detections
                .values()
                .flat_map(|(_, d)| d.detections.first())
                .map(|d| d.feature.len()),
        )
        .next()
        .unwrap_or(0);
    let feature_dim = u32::try_from(feature_dim).unwrap_or(u32::MAX);
    let (mut interpolated, mut nearest, mut with_structure, mut with_detections) = (0, 0, 0, 0);
    let seg_err = |log_time: u64, what: String| RecordingError::BagMessage {
        file: file.clone(),
        topic: seg_topic.clone(),
        log_time_ns: log_time,
        what,
    };
    let mut prev_stamp: Option<(u64, u64)> = None;
    for (i, (log_time, part)) in segments.into_iter().enumerate() {
        if let Some((p, plog)) = prev_stamp
            && p == part.stamp_ns
        {
            return Err(seg_err(
                log_time,
                format!(
                    "a second segment frame stamped {p} ns (the first was logged at {plog} ns)"
                ),
            ));
        }
        prev_stamp = Some((part.stamp_ns, log_time));
        if part.frame_id != camera_frame {
            return Err(seg_err(
                log_time,
                format!(
                    "header.frame_id `{}` differs from the first segment frame's `{camera_frame}`",
                    part.frame_id
                ),
            ));
        }
        let (world_from_base, how) =
            pose_at(&odom, part.stamp_ns, max_gap_ns).ok_or_else(|| {
                seg_err(
                    log_time,
                    format!(
                        "no odometry on {} within {} s of the stamp {} ns (odometry spans {} … {} ns)",
                        topic_of(odom_id),
                        opts.max_odom_gap_s,
                        part.stamp_ns,
                        odom.first().map_or(0, |o| o.0),
                        odom.last().map_or(0, |o| o.0),
                    ),
                )
            })?;
        match how {
            1 => interpolated += 1,
            2 => nearest += 1,
            _ => {}
        }
        let world_from_camera =
            Pose3::from_isometry(&(world_from_base.to_isometry() * base_from_camera_iso));
        let structure_points_in_camera = match structure.remove(&part.stamp_ns) {
            None => Vec::new(),
            // The only cloud channel, picked by schema, is another sensor's (a lidar): not
            // structure. Named with --structure-topic, a cloud in another frame is an error.
            Some((_, frame_id, _))
                if frame_id != camera_frame && opts.structure_topic.is_none() =>
            {
                Vec::new()
            }
            Some((slog, frame_id, points)) => {
                if frame_id != camera_frame {
                    return Err(RecordingError::BagMessage {
                        file: file.clone(),
                        topic: structure_id.map(topic_of).unwrap_or_default(),
                        log_time_ns: slog,
                        what: format!(
                            "the cloud is in frame `{frame_id}`, the segments in `{camera_frame}`: structure points must be in the camera frame"
                        ),
                    });
                }
                with_structure += 1;
                points
            }
        };
        let (dets, fov) = match detections.remove(&part.stamp_ns) {
            None => (Vec::new(), std::f32::consts::TAU),
            Some((_, d)) => {
                with_detections += 1;
                (d.detections, d.fov_rad)
            }
        };
        let frame = Frame {
            index: u32::try_from(i).map_err(|_| seg_err(log_time, "too many frames".into()))?,
            stamp_ns: part.stamp_ns,
            world_from_base_odom: world_from_base,
            world_from_base_truth: None,
            world_from_camera,
            intrinsics: part.intrinsics,
            segments: part.segments,
            structure_points_in_camera,
            detections: dets,
            detection_fov_rad: fov,
        };
        codec::validate_frame(&frame, feature_dim).map_err(|w| seg_err(log_time, w))?;
        frames.push(frame);
    }
    let sources = BagSources {
        segments_topic: seg_topic,
        odom_topic: topic_of(odom_id),
        structure_topic: structure_id.map(topic_of),
        detections_topic: detections_id.map(topic_of),
        base_frame,
        camera_frame,
        base_from_camera,
        base_from_camera_source,
        odom_samples: odom.len(),
        frames_interpolated: interpolated,
        frames_nearest: nearest,
        frames_with_structure: with_structure,
        frames_with_detections: with_detections,
    };
    let meta = RecordingMeta {
        scene: path
            .file_name()
            .map_or_else(|| file.clone(), |n| n.to_string_lossy().into_owned()),
        seed: 0,
        feature_dim,
        sensor_config_json: serde_json::json!({ "rosbag2": &sources }).to_string(),
        generator: format!("rosbag2 MCAP ({})", s.library),
    };
    Ok(BagRecording {
        meta,
        frames,
        sources,
    })
}

// ---------------------------------------------------------------------------------------------
// write_rosbag

/// Writes `frames` (an opg recording's) to `path` as a plain rosbag2 MCAP, atomically: odometry
/// (`/odom`, `nav_msgs/msg/Odometry`, `odom` → `base_link`, one message per frame at its stamp,
/// zero twist and covariances), the camera's extrinsics once on `/tf_static` (`base_link` →
/// `camera_optical`), and `/segments`, `/structure`, `/detections` as in the recording. What
/// [`read_rosbag`] reads back into the same frames (up to the rounding of `world_from_camera`
/// through the extrinsics).
///
/// # Errors
/// No frames; a camera that moves on the base between frames (more than 1e-9 m or rad); a
/// frame the recording format refuses; writing fails.
pub fn write_rosbag(path: &Path, frames: &[Frame]) -> Result<u64, RecordingError> {
    let file = path.display().to_string();
    let bad = |frame: u32, what: String| RecordingError::InvalidFrame {
        file: file.clone(),
        frame,
        what,
    };
    let first = frames
        .first()
        .ok_or_else(|| bad(0, "no frames to write".into()))?;
    let base_from_camera_iso =
        first.world_from_base_odom.to_isometry().inverse() * first.world_from_camera.to_isometry();
    for f in frames {
        let e = f.world_from_base_odom.to_isometry().inverse() * f.world_from_camera.to_isometry();
        let d = e.inverse() * base_from_camera_iso;
        if d.translation.vector.norm() > 1e-9 || d.rotation.angle() > 1e-9 {
            return Err(bad(
                f.index,
                "the camera moves on the base: a bag has one static base_link → camera_optical transform".into(),
            ));
        }
    }
    let base_from_camera = Pose3::from_isometry(&base_from_camera_iso);
    let write_err = |source| RecordingError::Write {
        file: file.clone(),
        source,
    };
    let mut w = mcap::WriteOptions::new()
        .profile(PROFILE)
        .library(concat!("opg-core ", env!("CARGO_PKG_VERSION")))
        .create(std::io::Cursor::new(Vec::new()))
        .map_err(write_err)?;
    let mut channels = BTreeMap::new();
    for (topic, schema) in [
        (BAG_TOPIC_TF_STATIC, TF_MESSAGE),
        (BAG_TOPIC_ODOM, ODOMETRY),
        (BAG_TOPIC_SEGMENTS, SEGMENT_FRAME),
        (BAG_TOPIC_STRUCTURE, POINT_CLOUD2),
        (BAG_TOPIC_DETECTIONS, PANORAMIC_DETECTIONS),
    ] {
        let text = schema_text(schema).unwrap_or_default();
        let sid = w
            .add_schema(schema, SCHEMA_ENCODING, text.as_bytes())
            .map_err(write_err)?;
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
        let cid = w
            .add_channel(sid, topic, MESSAGE_ENCODING, &meta)
            .map_err(write_err)?;
        channels.insert(topic, cid);
    }
    let mut sequence = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, topic: &str, t: u64, data: &[u8]| {
        sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channels[topic],
            sequence,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, data).map_err(write_err)
    };
    put(
        &mut w,
        BAG_TOPIC_TF_STATIC,
        first.stamp_ns,
        &encode_tf_message(FRAME_BASE, FRAME_CAMERA, &base_from_camera),
    )?;
    let feature_dim = frames
        .iter()
        .flat_map(|f| {
            (f.segments.first().map(|s| s.feature.len()))
                .or_else(|| f.detections.first().map(|d| d.feature.len()))
        })
        .next()
        .unwrap_or(0);
    let feature_dim = u32::try_from(feature_dim).unwrap_or(u32::MAX);
    for f in frames {
        codec::validate_frame(f, feature_dim).map_err(|w| bad(f.index, w))?;
        let enc = |r: Result<Vec<u8>, String>| r.map_err(|w| bad(f.index, w));
        put(
            &mut w,
            BAG_TOPIC_ODOM,
            f.stamp_ns,
            &enc(encode_odometry(f.stamp_ns, &f.world_from_base_odom))?,
        )?;
        put(
            &mut w,
            BAG_TOPIC_SEGMENTS,
            f.stamp_ns,
            &enc(codec::encode_segment_frame(f))?,
        )?;
        put(
            &mut w,
            BAG_TOPIC_STRUCTURE,
            f.stamp_ns,
            &enc(codec::encode_structure(f))?,
        )?;
        put(
            &mut w,
            BAG_TOPIC_DETECTIONS,
            f.stamp_ns,
            &enc(codec::encode_detections(f))?,
        )?;
    }
    w.finish().map_err(write_err)?;
    let bytes = w.into_inner().into_inner();
    crate::atomic::write_atomic(path, &bytes).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(u64::from(sequence))
}

#[cfg(test)]
mod tests;

//! Simulator ground truth beside the recorded frames: which scene objects produced each segment
//! and each detection. It is what the evaluation scores maps against and what the mapper must
//! never see, so it is not part of the core recording types ([`Segment`], [`Detection`]); the
//! simulator writes it on a channel of its own, `/opg/sim/truth`
//! (`opg_sim_msgs/msg/FrameTruth`, `crates/opg-sim/msg/`), an extra channel of the recording
//! format (docs/recording-format.md, "Simulator ground truth"). A real recording has no such
//! channel.
//!
//! In memory the truth of a frame is a [`FrameTruth`], aligned with the frame's segments and
//! detections by position. The sensors produce [`SimSegment`]s and [`SimDetection`]s (a core
//! value with its truth); [`FrameTruth::split`] separates them.

use std::path::Path;

use opg_core::recording::cdr::{CdrReader, CdrWriter};
use opg_core::recording::{
    Detection, ExtraChannel, Frame, Recording, RecordingError, RecordingMeta, RecordingReader,
    RecordingSummary, Segment, WriteOptions, ros2msg_schema, write_recording_file_with,
};
use serde::{Deserialize, Serialize};

/// The topic of the simulator's ground truth.
pub const TOPIC_TRUTH: &str = "/opg/sim/truth";
/// The schema of [`TOPIC_TRUTH`].
pub const FRAME_TRUTH_SCHEMA: &str = "opg_sim_msgs/msg/FrameTruth";

const FRAME_TRUTH_MSG: &str = include_str!("../msg/opg_sim_msgs/msg/FrameTruth.msg");
const SEGMENT_TRUTH_MSG: &str = include_str!("../msg/opg_sim_msgs/msg/SegmentTruth.msg");

/// A simulated camera segment with its truth: the scene objects whose surfaces produced its
/// points (one for a clean mask, several for an under-segmented one, none for a false one).
#[derive(Clone, Debug, PartialEq)]
pub struct SimSegment {
    /// The segment as a recording holds it.
    pub segment: Segment,
    /// The scene objects that produced it, ascending.
    pub object_ids: Vec<u32>,
}

/// A simulated panoramic detection with its truth.
#[derive(Clone, Debug, PartialEq)]
pub struct SimDetection {
    /// The detection as a recording holds it.
    pub detection: Detection,
    /// The detected scene object, `None` for a false detection.
    pub object_id: Option<u32>,
}

/// The ground truth of one frame, aligned by position with its segments and detections.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameTruth {
    /// Per segment: the scene objects that produced it.
    pub segment_object_ids: Vec<Vec<u32>>,
    /// Per detection: the detected scene object, `None` for a false detection.
    pub detection_object_ids: Vec<Option<u32>>,
}

impl FrameTruth {
    /// Separates simulated segments and detections into the recorded values and their truth.
    pub fn split(
        segments: Vec<SimSegment>,
        detections: Vec<SimDetection>,
    ) -> (Vec<Segment>, Vec<Detection>, FrameTruth) {
        let (segments, segment_object_ids) = segments
            .into_iter()
            .map(|s| (s.segment, s.object_ids))
            .unzip();
        let (detections, detection_object_ids) = detections
            .into_iter()
            .map(|d| (d.detection, d.object_id))
            .unzip();
        let truth = FrameTruth {
            segment_object_ids,
            detection_object_ids,
        };
        (segments, detections, truth)
    }

    /// Why this truth does not belong to `frame` (its counts differ from the frame's), if so.
    pub fn mismatch(&self, frame: &Frame) -> Option<String> {
        let (s, d) = (
            self.segment_object_ids.len(),
            self.detection_object_ids.len(),
        );
        (s != frame.segments.len() || d != frame.detections.len()).then(|| {
            format!(
                "{TOPIC_TRUTH} has {s} segments and {d} detections but the frame {} and {}",
                frame.segments.len(),
                frame.detections.len()
            )
        })
    }

    /// The `opg_sim_msgs/msg/FrameTruth` CDR message of frame `frame_index`.
    ///
    /// # Errors
    /// A sequence too long for CDR's 32-bit lengths.
    pub fn encode(&self, frame_index: u32) -> Result<Vec<u8>, String> {
        let too_long = |what: &str| format!("{TOPIC_TRUTH}: {what} too long for CDR");
        let ids: usize = self.segment_object_ids.iter().map(Vec::len).sum();
        let mut w = CdrWriter::with_capacity(
            16 + 4 * (self.segment_object_ids.len() + ids) + 8 * self.detection_object_ids.len(),
        );
        w.u32(frame_index);
        w.seq_len(self.segment_object_ids.len())
            .map_err(|_| too_long("segments"))?;
        for ids in &self.segment_object_ids {
            w.u32_seq(ids).map_err(|_| too_long("segment object_ids"))?;
        }
        w.seq_len(self.detection_object_ids.len())
            .map_err(|_| too_long("detection_object_ids"))?;
        for id in &self.detection_object_ids {
            w.i64(id.map_or(-1, i64::from));
        }
        Ok(w.into_bytes())
    }

    /// Decodes the truth message of `frame` and checks that it belongs to it (frame index,
    /// segment and detection counts).
    ///
    /// # Errors
    /// What is wrong, naming the field or the count.
    pub fn decode(bytes: &[u8], frame: &Frame) -> Result<FrameTruth, String> {
        let cdr = |e: opg_core::recording::cdr::CdrError| format!("{TOPIC_TRUTH}: {e}");
        let mut r = CdrReader::new(bytes).map_err(cdr)?;
        let index = r.u32("frame_index").map_err(cdr)?;
        if index != frame.index {
            return Err(format!(
                "{TOPIC_TRUTH} says frame_index {index} but its message sequence is {}",
                frame.index
            ));
        }
        let n = r.seq_len(4, "segments").map_err(cdr)?;
        let mut segment_object_ids = Vec::with_capacity(n);
        for _ in 0..n {
            segment_object_ids.push(r.u32_seq("segments[].object_ids").map_err(cdr)?);
        }
        let n = r.seq_len(8, "detection_object_ids").map_err(cdr)?;
        let mut detection_object_ids = Vec::with_capacity(n);
        for _ in 0..n {
            let id = r.i64("detection_object_ids[]").map_err(cdr)?;
            detection_object_ids.push(match id {
                -1 => None,
                id => Some(u32::try_from(id).map_err(|_| {
                    format!("{TOPIC_TRUTH}: detection object id {id} is neither -1 nor a u32")
                })?),
            });
        }
        r.finish().map_err(cdr)?;
        let truth = FrameTruth {
            segment_object_ids,
            detection_object_ids,
        };
        match truth.mismatch(frame) {
            Some(what) => Err(what),
            None => Ok(truth),
        }
    }
}

/// The extra channel the truth is written on.
pub fn truth_channel() -> ExtraChannel {
    ExtraChannel {
        topic: TOPIC_TRUTH.into(),
        schema_name: FRAME_TRUTH_SCHEMA.into(),
        schema_text: ros2msg_schema(
            (FRAME_TRUTH_SCHEMA, FRAME_TRUTH_MSG),
            &[("opg_sim_msgs/SegmentTruth", SEGMENT_TRUTH_MSG)],
        ),
    }
}

/// A recording read with its ground truth, one [`FrameTruth`] per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SimRecording {
    /// The recording.
    pub recording: Recording,
    /// Per frame (same order): its ground truth.
    pub truth: Vec<FrameTruth>,
}

/// Why a simulated recording could not be read with its truth.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    /// The recording itself.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// A frame without a truth message (a real recording, or one written before the truth
    /// channel existed).
    #[error(
        "{file}: frame {frame} has no {TOPIC_TRUTH} message (a recording of the simulator has one per frame; real recordings have none)"
    )]
    Missing {
        /// The file.
        file: String,
        /// The frame index.
        frame: u32,
    },
    /// A truth message that does not decode or does not fit its frame.
    #[error("{file}: frame {frame}: {what}")]
    Invalid {
        /// The file.
        file: String,
        /// The frame index.
        frame: u32,
        /// What is wrong.
        what: String,
    },
}

/// Reads a recording of the simulator whole, with its ground truth; every frame must carry
/// a valid truth message.
///
/// # Errors
/// The recording's own errors, [`TruthError::Missing`], [`TruthError::Invalid`].
pub fn read_sim_recording(path: &Path) -> Result<SimRecording, TruthError> {
    let file = path.display().to_string();
    let mut reader = RecordingReader::open(path)?;
    reader.read_extras([TOPIC_TRUTH]);
    let (mut frames, mut truth) = (Vec::new(), Vec::new());
    while let Some(next) = reader.next_with_extras() {
        let (frame, extras) = next?;
        let Some(bytes) = extras.get(TOPIC_TRUTH) else {
            return Err(TruthError::Missing {
                file,
                frame: frame.index,
            });
        };
        let t = FrameTruth::decode(bytes, &frame).map_err(|what| TruthError::Invalid {
            file: file.clone(),
            frame: frame.index,
            what,
        })?;
        frames.push(frame);
        truth.push(t);
    }
    let meta = reader.meta().clone();
    Ok(SimRecording {
        recording: Recording { meta, frames },
        truth,
    })
}

/// Writes a recording of the simulator atomically: each frame with its truth message on
/// [`TOPIC_TRUTH`]. On any error nothing is left at `path`.
///
/// # Errors
/// [`RecordingError::InvalidFrame`] when a truth does not fit its frame, and the writer's errors.
pub fn write_sim_recording(
    path: &Path,
    meta: &RecordingMeta,
    frames: impl IntoIterator<Item = (Frame, FrameTruth)>,
    opts: &WriteOptions,
) -> Result<RecordingSummary, RecordingError> {
    let channel = truth_channel();
    let file = path.display().to_string();
    write_recording_file_with(path, meta, opts, |w| {
        for (frame, truth) in frames {
            let invalid = |what: String| RecordingError::InvalidFrame {
                file: file.clone(),
                frame: frame.index,
                what,
            };
            if let Some(what) = truth.mismatch(&frame) {
                return Err(invalid(what));
            }
            let bytes = truth.encode(frame.index).map_err(invalid)?;
            w.write_frame_with_extras(&frame, &[(&channel, &bytes)])?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::recording::{CameraIntrinsics, Pose3};

    fn frame(segments: usize, detections: usize) -> Frame {
        let feature = vec![1.0, 0.0];
        Frame {
            index: 3,
            stamp_ns: 30,
            world_from_base_odom: Pose3::IDENTITY,
            world_from_base_truth: Some(Pose3::IDENTITY),
            world_from_camera: Pose3::IDENTITY,
            intrinsics: CameraIntrinsics {
                width: 4,
                height: 3,
                fx: 2.0,
                fy: 2.0,
                cx: 2.0,
                cy: 1.5,
            },
            segments: (0..segments)
                .map(|i| Segment {
                    points_in_camera: vec![[0.0, 0.0, 1.0 + i as f32]],
                    feature: feature.clone(),
                    label: "cup".into(),
                    caption: String::new(),
                    confidence: 1.0,
                    mask_centroid_px: [1.0, 1.0],
                    mask_area_px: 1,
                })
                .collect(),
            structure_points_in_camera: vec![],
            detections: (0..detections)
                .map(|_| Detection {
                    bearing_rad: 0.5,
                    range_m: None,
                    label: "cup".into(),
                    feature: feature.clone(),
                    confidence: 0.5,
                })
                .collect(),
            detection_fov_rad: std::f32::consts::TAU,
        }
    }

    fn truth() -> FrameTruth {
        FrameTruth {
            segment_object_ids: vec![vec![4], vec![], vec![1, 7]],
            detection_object_ids: vec![Some(4), None],
        }
    }

    #[test]
    fn truth_round_trips_and_is_checked_against_its_frame() {
        let f = frame(3, 2);
        let bytes = truth().encode(f.index).unwrap();
        assert_eq!(FrameTruth::decode(&bytes, &f).unwrap(), truth());
        let e = FrameTruth::decode(&bytes, &frame(2, 2)).unwrap_err();
        assert!(
            e.contains("3 segments and 2 detections but the frame 2 and 2"),
            "{e}"
        );
        let mut other = frame(3, 2);
        other.index = 4;
        let e = FrameTruth::decode(&bytes, &other).unwrap_err();
        assert!(e.contains("frame_index 3"), "{e}");
        let e = FrameTruth::decode(&bytes[..bytes.len() - 8], &f).unwrap_err();
        assert!(e.contains("detection_object_ids"), "{e}");
    }

    #[test]
    fn a_recording_keeps_its_truth_and_a_plain_reader_ignores_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let meta = RecordingMeta {
            scene: "t".into(),
            seed: 1,
            feature_dim: 2,
            sensor_config_json: "{}".into(),
            generator: "test".into(),
        };
        let f = frame(3, 2);
        let s = write_sim_recording(
            &path,
            &meta,
            [(f.clone(), truth())],
            &WriteOptions::default(),
        )
        .unwrap();
        assert_eq!(s.messages_per_channel[TOPIC_TRUTH], 1);
        let back = read_sim_recording(&path).unwrap();
        assert_eq!(back.recording.frames, vec![f.clone()]);
        assert_eq!(back.truth, vec![truth()]);
        let plain = opg_core::recording::read_recording(&path).unwrap();
        assert_eq!(plain.frames, vec![f.clone()]);

        // A truth that does not fit its frame is refused and nothing is written.
        let bad = dir.path().join("bad.mcap");
        let e = write_sim_recording(
            &bad,
            &meta,
            [(frame(1, 2), truth())],
            &WriteOptions::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("3 segments"), "{e}");
        assert!(!bad.exists());

        // A recording without truth reads, but not as a simulator recording.
        let real = dir.path().join("real.mcap");
        opg_core::recording::write_recording_file(&real, &meta, [f], &WriteOptions::default())
            .unwrap();
        let e = read_sim_recording(&real).unwrap_err();
        assert!(matches!(e, TruthError::Missing { frame: 3, .. }), "{e}");
        assert!(e.to_string().contains("real recordings have none"), "{e}");
    }
}

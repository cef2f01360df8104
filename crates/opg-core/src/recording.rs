//! Recordings (`.mcap`): one [`Frame`] per time step — the robot's poses, an RGB-D-like set of
//! segments from the camera, structure points (walls, floor) and panoramic object detections.
//! The channels and encodings are documented in `docs/recording-format.md`.
//!
//! Frames: the camera optical frame is x right, y down, z forward; the base frame follows REP-103
//! (x forward, y left, z up); poses are `world_from_camera` / `world_from_base`.
//!
//! The frame data types are always built; the MCAP reader and writer need the cargo feature
//! `recording` (on by default).
//!
//! Writing: [`RecordingWriter`] (any `Write + Seek`) or [`write_recording_file`] (atomic).
//! Reading: [`read_recording`] / [`Recording::from_bytes`] (whole), or [`RecordingReader`]
//! (streaming, one frame at a time). A producer may add channels of its own (an
//! [`ExtraChannel`]: the simulator writes its ground truth so), written with
//! [`RecordingWriter::write_frame_with_extras`] and read back with
//! [`RecordingReader::read_extras`]; their messages are CDR, encoded with [`cdr`]. Every file is ROS 2 flavoured MCAP (profile `ros2`, schemas
//! `ros2msg`, messages `cdr`) so that independent tools (Python `mcap` + `mcap-ros2-support`,
//! Foxglove, rosbag2) decode it; the `.msg` files are in `crates/opg-core/msg/`.
//!
//! ```
//! use opg_core::recording::*;
//! let meta = RecordingMeta {
//!     scene: "demo".into(), seed: 1, feature_dim: 2,
//!     sensor_config_json: "{}".into(), generator: "doc".into(),
//! };
//! let frame = Frame {
//!     index: 0, stamp_ns: 0,
//!     world_from_base_odom: Pose3::IDENTITY, world_from_base_truth: None,
//!     world_from_camera: Pose3::IDENTITY,
//!     intrinsics: CameraIntrinsics { width: 4, height: 3, fx: 2.0, fy: 2.0, cx: 2.0, cy: 1.5 },
//!     segments: vec![], structure_points_in_camera: vec![[0.0, 0.0, 1.0]],
//!     detections: vec![], detection_fov_rad: std::f32::consts::TAU,
//! };
//! let mut w = RecordingWriter::new(std::io::Cursor::new(Vec::new()), &meta, &WriteOptions::default())?;
//! w.write_frame(&frame)?;
//! let (summary, bytes) = w.finish_into_inner()?;
//! assert_eq!(summary.frames, 1);
//! let rec = Recording::from_bytes(bytes.get_ref())?;
//! assert_eq!(rec.frames, vec![frame]);
//! # Ok::<(), RecordingError>(())
//! ```

// The MCAP file format (cargo feature `recording`, on by default): the data types above
// it (frames, segments, detections, poses) are the mapper's and localiser's input and build
// without it, so the algorithms compile as pure Rust (no zstd/lz4 C libraries).
#[cfg(feature = "recording")]
pub mod cdr;
#[cfg(feature = "recording")]
mod codec;
#[cfg(feature = "recording")]
mod error;
#[cfg(feature = "recording")]
mod read;
#[cfg(feature = "recording")]
pub mod rosbag;
#[cfg(feature = "recording")]
mod schema;
#[cfg(feature = "recording")]
mod write;

#[cfg(feature = "recording")]
pub use error::RecordingError;
#[cfg(feature = "recording")]
pub use read::{
    FrameExtras, MAX_RECORD_BYTES, Recording, RecordingReader, read_recording,
    read_recording_with_extras,
};
#[cfg(feature = "recording")]
pub use schema::{
    FORMAT_VERSION, METADATA_NAME, OPG_MSGS, TOPIC_DETECTIONS, TOPIC_POSE_ODOM, TOPIC_POSE_TRUTH,
    TOPIC_SEGMENTS, TOPIC_STRUCTURE, ros2msg_schema,
};
#[cfg(feature = "recording")]
pub use write::{
    Compression, DEFAULT_CHUNK_SIZE, ExtraChannel, RecordingSummary, RecordingWriter, WriteOptions,
    write_recording_file, write_recording_file_with,
};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// What a recording is: the `opg.recording` MCAP metadata record (docs/recording-format.md).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordingMeta {
    /// The scene recorded (a name or the scene file's path, as the producer chooses).
    pub scene: String,
    /// The simulator seed (0 for a real recording).
    pub seed: u64,
    /// The dimension of every segment and detection feature.
    pub feature_dim: u32,
    /// The sensor configuration as a JSON document.
    pub sensor_config_json: String,
    /// What wrote the file, e.g. `opg 0.1.0`.
    pub generator: String,
}

/// A rigid pose: translation (m) and unit quaternion `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose3 {
    /// Translation `[x, y, z]` (m).
    pub translation: [f64; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f64; 4],
}

impl Pose3 {
    /// The identity pose.
    pub const IDENTITY: Pose3 = Pose3 {
        translation: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };

    /// From an nalgebra isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        Pose3 {
            translation: [t.x, t.y, t.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }

    /// To an nalgebra isometry (the quaternion is re-normalised).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.rotation_xyzw;
        Isometry3::from_parts(
            Translation3::new(
                self.translation[0],
                self.translation[1],
                self.translation[2],
            ),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        )
    }
}

/// Pinhole camera intrinsics (pixels).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
}

/// One segment of one camera frame (an SAM-like mask lifted to 3D with depth).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Points in the camera optical frame (m).
    pub points_in_camera: Vec<[f32; 3]>,
    /// The segment's feature (CLIP-like), L2-normalised.
    pub feature: Vec<f32>,
    /// The detector's label (may be empty when the segmenter is class-agnostic).
    pub label: String,
    /// A caption of the crop (may be empty).
    pub caption: String,
    /// Detection confidence in [0, 1].
    pub confidence: f32,
    /// Mask centroid `[u, v]` (px), paper §III-D.3's keypoint centre.
    pub mask_centroid_px: [f32; 2],
    /// Mask area (px).
    pub mask_area_px: u32,
}

/// One panoramic object detection (bearing-only or bearing + range) from the base.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Bearing in the base frame (rad, CCW from base x, wrapped to (−π, π]).
    pub bearing_rad: f32,
    /// Range (m), when the sensor reports one.
    pub range_m: Option<f32>,
    /// The detector's label.
    pub label: String,
    /// The detection's feature, L2-normalised.
    pub feature: Vec<f32>,
    /// Detection confidence in [0, 1].
    pub confidence: f32,
}

/// Everything the robot recorded at one time step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// 0, 1, 2, … in recording order.
    pub index: u32,
    /// Time stamp (ns since the start of the recording).
    pub stamp_ns: u64,
    /// The robot's pose from odometry (drifts), `world_from_base`.
    pub world_from_base_odom: Pose3,
    /// A reference pose of the base, when the producer has one: the simulator's true pose or a
    /// motion-capture / SLAM reference of a real robot (the mapper never reads it; the
    /// evaluation aligns maps with it).
    pub world_from_base_truth: Option<Pose3>,
    /// The camera pose from odometry, `world_from_camera` (= odom · base_from_camera).
    pub world_from_camera: Pose3,
    /// The camera's intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// Segments seen by the camera.
    pub segments: Vec<Segment>,
    /// Structure points (walls, floor) in the camera optical frame (m).
    pub structure_points_in_camera: Vec<[f32; 3]>,
    /// Panoramic detections from the base.
    pub detections: Vec<Detection>,
    /// The detections' field of view (rad; 2π for a full panorama).
    pub detection_fov_rad: f32,
}
